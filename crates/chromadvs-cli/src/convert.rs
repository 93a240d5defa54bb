//! `chromadvs convert`: one event file to another format, optionally cut to a time window.

use crate::{print_stderr, report_warning, CliError};
use chromadvs::config::{load_sensor, parse_size};
use chromadvs::formats::{convert, ConvertOptions, ConvertReport, SinkOptions, SourceOptions};
use chromadvs::io::output::Outputs;
use clap::Args;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

const AFTER_HELP: &str = "\
The input format is detected from the file's content; the output format comes from OUT's extension
(.txt .csv .aedat4 .raw (EVT 3.0) .dat .h5 .npy .npz) or --format (txt, csv, aedat2, aedat3,
aedat4, evt2, evt3, dat, h5, h5-v2e, h5-dsec, npy, npz). A .aedat output needs --format aedat2 or
aedat3.

Examples:
  chromadvs convert recording.raw events.h5
  chromadvs convert recording.aedat4 events.txt --start-us 1000000 --end-us 2000000
  chromadvs convert gen3.raw out.aedat --format aedat2
  chromadvs convert old.raw events.npy --sensor-size 640x480
  chromadvs convert events.txt events.h5 --format h5-dsec

An existing output is an error unless --overwrite is given; the output is written under a temporary
name and renamed into place when complete. OUT may never be IN.

Exit status: 0 success, 2 bad usage or parameter, 1 input/output/format error, 128+N stopped by
signal N (130 for SIGINT).";

#[derive(Args, Debug)]
#[command(after_help = AFTER_HELP)]
pub struct ConvertArgs {
    /// Event file to read.
    #[arg(value_name = "IN")]
    input: PathBuf,
    /// Event file to write.
    #[arg(value_name = "OUT")]
    output: PathBuf,
    /// Keep events at or after this time, µs.
    #[arg(long, value_name = "T", allow_hyphen_values = true)]
    start_us: Option<i64>,
    /// Keep events before this time, µs.
    #[arg(long, value_name = "T", allow_hyphen_values = true)]
    end_us: Option<i64>,
    /// Output format, overriding OUT's extension.
    #[arg(long, value_name = "F")]
    format: Option<String>,
    /// Input format, overriding detection.
    #[arg(long, value_name = "F")]
    input_format: Option<String>,
    /// Sensor size WxH, for inputs whose header has none (or a wrong one).
    #[arg(long, value_name = "WxH")]
    sensor_size: Option<String>,
    /// Sensor preset or TOML whose CFA to assume when the input records none.
    #[arg(long, value_name = "NAME|FILE.toml")]
    sensor: Option<String>,
    /// ROS bag / MCAP topic to read (default: the one event topic).
    #[arg(long, value_name = "NAME")]
    topic: Option<String>,
    /// ROS bag / MCAP `sensor_msgs/Image` topic read as APS frames (default: the one image topic; `none`:
    /// no frames).
    #[arg(long, value_name = "NAME")]
    frames_topic: Option<String>,
    /// Compression where the output format has a choice: aedat4 lz4|zstd|none; h5 gzip|none|blosc-zstd.
    #[arg(long, value_name = "C")]
    compression: Option<String>,
    /// ROS bag / MCAP output: events per message by time (33ms, 1000us) and/or count (5000ev), e.g.
    /// 10ms,5000ev [default: 33.333ms, rpg_dvs_ros' 30 messages/s].
    #[arg(long, value_name = "W")]
    message_window: Option<String>,
    /// No progress bar and no summary (warnings about what was dropped are still printed).
    #[arg(short, long)]
    quiet: bool,
    /// Replace OUT if it exists.
    #[arg(long)]
    overwrite: bool,
}

pub fn run(args: ConvertArgs) -> Result<(), CliError> {
    let sensor_size = args
        .sensor_size
        .as_deref()
        .map(|s| parse_size(s, "--sensor-size"))
        .transpose()?;
    let sensor = args.sensor.as_deref().map(load_sensor).transpose()?;
    let in_format = crate::parse_format(args.input_format.as_deref())?;
    let out_format = crate::parse_format(args.format.as_deref())?;
    let opts = ConvertOptions {
        source: SourceOptions {
            format: in_format,
            sensor_size,
            limits: crate::budget(),
            topic: args.topic.clone(),
            frames_topic: args.frames_topic.clone(),
            ..Default::default()
        }
        .assume_sensor(sensor.as_ref()),
        sink: SinkOptions {
            format: out_format,
            compression: crate::parse_compression(args.compression.as_deref(), &args.output, out_format)?,
            outputs: Outputs::new(args.overwrite),
            message_split: args
                .message_window
                .as_deref()
                .map(chromadvs::formats::ros::sink::MessageSplit::parse)
                .transpose()?,
        },
        start_us: args.start_us,
        end_us: args.end_us,
    };
    let pb = event_progress(args.quiet);
    let start = Instant::now();
    let bar = pb.clone();
    let result = convert(&args.input, &args.output, &opts, &mut |n| {
        bar.set_message(format!("{n} events read"))
    });
    pb.finish_and_clear();
    let r = result?;
    warn_unheld(&r, &args.output);
    if !args.quiet {
        let wall = start.elapsed().as_secs_f64();
        let mut msg = format!(
            "{} ({}) -> {} ({}): {} of {} events written",
            args.input.display(),
            r.input_format,
            args.output.display(),
            r.output_format,
            r.events_written,
            r.events_read
        );
        if r.frames_written > 0 {
            msg.push_str(&format!(", {} frames", r.frames_written));
        }
        if r.imu_written > 0 {
            msg.push_str(&format!(", {} IMU samples", r.imu_written));
        }
        if r.triggers_written > 0 {
            msg.push_str(&format!(", {} triggers", r.triggers_written));
        }
        msg.push_str(&format!(
            " in {wall:.2} s ({:.1} M events/s)\n",
            r.events_read as f64 / wall.max(1e-9) / 1e6
        ));
        print_stderr(&msg);
    }
    Ok(())
}

/// A spinner on stderr counting events read, hidden with `quiet` or when stderr is not a terminal.
pub fn event_progress(quiet: bool) -> ProgressBar {
    if quiet || !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::with_draw_target(None, ProgressDrawTarget::stderr());
    if let Ok(style) = ProgressStyle::with_template("{spinner} [{elapsed_precise}] {msg}") {
        pb.set_style(style);
    }
    pb
}

/// Warns (also under --quiet) what `output`'s format cannot record and what was not carried over.
pub fn warn_unheld(r: &ConvertReport, output: &Path) {
    for w in &r.warnings {
        report_warning(w);
    }
    if !r.dropped.is_empty() {
        report_warning(&format!(
            "{}: not carried over: {}",
            output.display(),
            r.dropped.join(", ")
        ));
    }
}
