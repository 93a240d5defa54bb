//! `chromadvs filter`: event denoising, one event file to another (any format), streaming.

use crate::{print_stderr, print_stdout, CliError};
use chromadvs::config::{load_sensor, parse_size};
use chromadvs::denoise::{filter_file, DenoiseOptions, FilterOptions, HotOptions, Neighbourhood};
use chromadvs::formats::{SinkOptions, SourceOptions};
use chromadvs::io::output::Outputs;
use clap::Args;
use std::path::PathBuf;
use std::time::Instant;

const AFTER_HELP: &str = "\
Filters (--method, run in the order given):
  hot         hot pixels: a pixel firing --hot-factor times more than its second-busiest
              same-channel neighbour (+1) and at least --hot-min-hz loses all its events (needs a
              first pass)
  refractory  events within --refractory-ms of the same pixel's last kept event are removed
  activity    background activity (spatio-temporal correlation): an event is kept when
              --ba-support of its neighbours fired an event of the same polarity (--ba-polarity
              any: of either) within --ba-window-ms before it (alias: ba)
  default = hot,activity; all = hot,refractory,activity; none

On a colour sensor a pixel's neighbours are, by default, the nearest pixels of its own CFA channel
(two pixels away on a Bayer mosaic); --ba-neighbours adjacent uses the 8 adjacent pixels instead.
The input's metadata and APS frames are kept where the output format holds them. With --labels
(written by `chromadvs simulate --noise-labels`), the fractions of signal kept and noise removed
are reported.

Examples:
  chromadvs filter events.aedat4 -o clean.aedat4
  chromadvs filter events.h5 -o clean.raw --method hot,refractory,activity --ba-window-ms 5
  chromadvs filter events.txt -o clean.txt --labels labels.npy --json

An existing OUT is an error unless --overwrite is given; OUT may never be IN. OUT is written under a
temporary name and renamed into place when complete.

Exit status: 0 success, 2 bad usage or parameter, 1 input/output/format error, 128+N stopped by
signal N (130 for SIGINT).";

#[derive(Args, Debug)]
#[command(after_help = AFTER_HELP)]
pub struct FilterArgs {
    /// Event file to read.
    #[arg(value_name = "IN")]
    input: PathBuf,
    /// Event file to write.
    #[arg(short, long, value_name = "OUT")]
    output: PathBuf,
    /// Filters, in order: hot, refractory, activity, or default, all, none.
    #[arg(long, value_name = "LIST", default_value = "default")]
    method: String,
    #[command(flatten)]
    filters: DenoiseFlags,
    /// The simulator's per-event noise labels of IN (simulate --noise-labels): score the filters.
    #[arg(long, value_name = "FILE.npy")]
    labels: Option<PathBuf>,
    /// Output format, overriding OUT's extension.
    #[arg(long, value_name = "F")]
    format: Option<String>,
    /// Input format, overriding detection.
    #[arg(long, value_name = "F")]
    input_format: Option<String>,
    /// Sensor size WxH, for inputs whose header has none.
    #[arg(long, value_name = "WxH")]
    sensor_size: Option<String>,
    /// Sensor preset or TOML whose CFA to assume when the input records none.
    #[arg(long, value_name = "NAME|FILE.toml")]
    sensor: Option<String>,
    /// Compression where the output format has a choice.
    #[arg(long, value_name = "C")]
    compression: Option<String>,
    /// Print the report as JSON on stdout.
    #[arg(long)]
    json: bool,
    /// No summary.
    #[arg(short, long)]
    quiet: bool,
    /// Replace OUT if it exists.
    #[arg(long)]
    overwrite: bool,
}

/// Milliseconds to whole µs, checked.
pub fn ms_to_us(ms: f64, flag: &str) -> Result<i64, CliError> {
    if !(ms > 0.0 && ms.is_finite() && ms < 1e9) {
        return Err(chromadvs::Error::param(flag, format!("{ms} (must be > 0 ms)")).into());
    }
    Ok(((ms * 1000.0).round() as i64).max(1))
}

/// The filters' settings, shared with `reconstruct --denoise`.
#[derive(Args, Debug, Clone)]
pub struct DenoiseFlags {
    /// Background-activity window, ms.
    #[arg(long, value_name = "MS", default_value_t = chromadvs::denoise::activity::DEFAULT_WINDOW_US as f64 / 1000.0)]
    ba_window_ms: f64,
    /// Background-activity neighbours: same-channel or adjacent.
    #[arg(long, value_name = "N", default_value = "same-channel")]
    ba_neighbours: String,
    /// Background-activity support: neighbours that must have fired within the window (1 to 8).
    #[arg(long, value_name = "K", default_value_t = chromadvs::denoise::activity::DEFAULT_SUPPORT)]
    ba_support: usize,
    /// Background-activity polarity: same (only a neighbour's event of the same polarity
    /// supports) or any.
    #[arg(long, value_name = "P", default_value = "same")]
    ba_polarity: String,
    /// Refractory period, ms.
    #[arg(long, value_name = "MS", default_value_t = chromadvs::denoise::refractory::DEFAULT_PERIOD_US as f64 / 1000.0)]
    refractory_ms: f64,
    /// Hot-pixel factor over the second-busiest same-channel neighbour.
    #[arg(long, value_name = "K", default_value_t = chromadvs::denoise::hot::DEFAULT_FACTOR)]
    hot_factor: f64,
    /// Lowest event rate of a hot pixel, Hz.
    #[arg(long, value_name = "HZ", default_value_t = chromadvs::denoise::hot::DEFAULT_MIN_RATE_HZ)]
    hot_min_hz: f64,
}

impl DenoiseFlags {
    /// The options for the filter list `method` (named `flag` in errors).
    pub fn options(&self, method: &str, flag: &str) -> Result<DenoiseOptions, CliError> {
        let same_polarity = match self.ba_polarity.trim().to_ascii_lowercase().as_str() {
            "any" => false,
            "same" => true,
            other => {
                return Err(chromadvs::Error::param("--ba-polarity", format!("'{other}' (use any or same)")).into())
            }
        };
        Ok(DenoiseOptions {
            filters: DenoiseOptions::parse_filters(method, flag)?,
            window_us: ms_to_us(self.ba_window_ms, "--ba-window-ms")?,
            neighbourhood: Neighbourhood::parse(&self.ba_neighbours)?,
            support: self.ba_support,
            same_polarity,
            refractory_us: ms_to_us(self.refractory_ms, "--refractory-ms")?,
            hot: HotOptions {
                factor: self.hot_factor,
                min_rate_hz: self.hot_min_hz,
            },
        })
    }
}

pub fn run(args: FilterArgs) -> Result<(), CliError> {
    let sensor_size = args
        .sensor_size
        .as_deref()
        .map(|s| parse_size(s, "--sensor-size"))
        .transpose()?;
    let cfa = args.sensor.as_deref().map(load_sensor).transpose()?.map(|s| s.cfa);
    let in_format = crate::parse_format(args.input_format.as_deref())?;
    let out_format = crate::parse_format(args.format.as_deref())?;
    let opts = FilterOptions {
        source: SourceOptions {
            format: in_format,
            sensor_size,
            cfa,
            limits: crate::budget(),
            ..Default::default()
        },
        sink: SinkOptions {
            format: out_format,
            compression: crate::parse_compression(args.compression.as_deref(), &args.output, out_format)?,
            outputs: Outputs::new(args.overwrite),
            ..Default::default()
        },
        denoise: args.filters.options(&args.method, "--method")?,
        labels: args.labels.clone(),
    };
    let start = Instant::now();
    let pb = crate::convert::event_progress(args.quiet);
    let bar = pb.clone();
    let result = filter_file(&args.input, &args.output, &opts, &mut |n| {
        bar.set_message(format!("{n} events read"))
    });
    pb.finish_and_clear();
    let r = result?;
    let wall = start.elapsed().as_secs_f64();
    crate::convert::warn_unheld(&r.convert, &args.output);
    if args.json {
        let text = serde_json::to_string_pretty(&r).map_err(|e| chromadvs::Error::param("--json", e.to_string()))?;
        print_stdout(&format!("{text}\n"))?;
    }
    if !args.quiet {
        let c = &r.convert;
        let mut msg = format!(
            "{} ({}) -> {} ({}): {} of {} events kept; {}",
            args.input.display(),
            c.input_format,
            args.output.display(),
            c.output_format,
            c.events_written,
            c.events_read,
            r.denoise.filters
        );
        for s in &r.denoise.removed {
            msg.push_str(&format!("; {} removed {}", s.filter, s.events));
        }
        if r.denoise.hot_pixels > 0 {
            msg.push_str(&format!("; {} hot pixels", r.denoise.hot_pixels));
        }
        for (n, what) in [
            (c.frames_written, "APS frames"),
            (c.imu_written, "IMU samples"),
            (c.triggers_written, "triggers"),
        ] {
            if n > 0 {
                msg.push_str(&format!("; {n} {what} carried"));
            }
        }
        msg.push_str(&format!(
            " in {wall:.2} s ({:.1} M events/s)\n",
            c.events_read as f64 / wall.max(1e-9) / 1e6
        ));
        if let Some(l) = &r.labels {
            msg.push_str(&l.to_text());
            msg.push('\n');
        }
        print_stderr(&msg);
    }
    Ok(())
}
