//! `chromadvs plot`: QE curves (Fig. 3 of the paper) and single-pixel traces, as SVG or PNG.

use crate::{print_stderr, CliError};
use chromadvs::config::{load_sensor, parse_size};
use chromadvs::formats::SourceOptions;
use chromadvs::io::output::Outputs;
use chromadvs::rendering::{pixel_trace_plot, qe_plot, PixelTraceOptions};
use clap::{Args, Subcommand};
use std::path::PathBuf;

const AFTER_HELP: &str = "\
The extension of -o picks SVG (.svg) or PNG (.png).

Examples:
  chromadvs plot qe -o qe.svg                         the SDAVIS192 curves (Fig. 3)
  chromadvs plot qe --sensor davis346-color -o qe.png
  chromadvs simulate stimulus:rainbow -o ev.txt --save-frames truth
  chromadvs plot pixel ev.txt --x 0 --y 0 --truth truth -o pixel.svg";

#[derive(Args, Debug)]
#[command(after_help = AFTER_HELP)]
pub struct PlotArgs {
    #[command(subcommand)]
    what: PlotWhat,
    /// Replace the output file if it exists.
    #[arg(long, global = true)]
    overwrite: bool,
}

#[derive(Subcommand, Debug)]
enum PlotWhat {
    /// A sensor's spectral quantum efficiency per CFA channel against wavelength.
    #[command(after_help = AFTER_HELP)]
    Qe {
        /// Sensor preset or TOML [default: sdavis192].
        #[arg(long, value_name = "NAME|FILE.toml", default_value = "sdavis192")]
        sensor: String,
        /// Output .svg or .png.
        #[arg(short = 'o', long = "output", value_name = "FILE")]
        output: PathBuf,
    },
    /// One pixel's events, the reference level they imply and (with --truth) its true brightness over time.
    #[command(after_help = AFTER_HELP)]
    Pixel {
        /// Event file.
        #[arg(value_name = "EVENTS")]
        events: PathBuf,
        /// Column of the pixel (0 at the left).
        #[arg(long)]
        x: usize,
        /// Row of the pixel (0 at the top).
        #[arg(long)]
        y: usize,
        /// The simulator's --save-frames folder, for the true brightness.
        #[arg(long, value_name = "DIR")]
        truth: Option<PathBuf>,
        /// ON threshold, log units, when the file records none.
        #[arg(long, value_name = "T")]
        theta_on: Option<f64>,
        /// OFF threshold, log units, when the file records none.
        #[arg(long, value_name = "T")]
        theta_off: Option<f64>,
        /// Sensor size WxH, for event files whose header has none.
        #[arg(long, value_name = "WxH")]
        sensor_size: Option<String>,
        /// Output .svg or .png.
        #[arg(short = 'o', long = "output", value_name = "FILE")]
        output: PathBuf,
    },
}

pub fn run(args: PlotArgs) -> Result<(), CliError> {
    let outputs = Outputs::new(args.overwrite);
    let output = match args.what {
        PlotWhat::Qe { sensor, output } => {
            qe_plot(&load_sensor(&sensor)?).save(&output, &outputs)?;
            output
        }
        PlotWhat::Pixel {
            events,
            x,
            y,
            truth,
            theta_on,
            theta_off,
            sensor_size,
            output,
        } => {
            let opts = PixelTraceOptions {
                x,
                y,
                truth,
                theta_on,
                theta_off,
                source: SourceOptions {
                    sensor_size: sensor_size
                        .as_deref()
                        .map(|s| parse_size(s, "--sensor-size"))
                        .transpose()?,
                    limits: crate::budget(),
                    ..Default::default()
                },
            };
            pixel_trace_plot(&events, &opts)?.save(&output, &outputs.protect(&events))?;
            output
        }
    };
    print_stderr(&format!("wrote {}\n", output.display()));
    Ok(())
}
