//! `chromadvs render`: event frames from an event file, as PNG frames, a GIF or a video.

use crate::{print_stderr, CliError};
use chromadvs::config::{load_sensor, parse_size};
use chromadvs::formats::SourceOptions;
use chromadvs::io::output::Outputs;
use chromadvs::rendering::{render, RenderMode, RenderOptions, Window};
use clap::Args;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Instant;

const AFTER_HELP: &str = "\
Modes: histogram (ON white, OFF black, no event grey: the paper's DVS 2D histogram), color (an ON
event in its CFA channel's colour R, G, B or W, every OFF event black), time-surface (exp(-dt/tau)
since each pixel's last event, brighter for ON, darker for OFF). Colours follow the CFA recorded in
the file (else --sensor). OUT is a folder (frames/NNNNNN.png, counts/NNNNNN.npy with the ON and OFF
count of every pixel, timestamps.txt), a .gif, or an .mp4 through the system ffmpeg.

Examples:
  chromadvs render events.txt -o frames/ --mode histogram --bin-ms 10
  chromadvs render events.aedat4 -o events.gif --mode color --scale 4
  chromadvs render recording.raw -o ts.mp4 --mode time-surface --window events \\
      --events-per-frame 20000

An existing output (a file, or a folder with content) is an error unless --overwrite is given; a
folder is replaced only when it holds nothing but an earlier render's files. The output is built
under a temporary name and renamed into place when complete.

Exit status: 0 success, 2 bad usage or parameter, 1 input/output/format error, 128+N stopped by
signal N (130 for SIGINT).";

#[derive(Args, Debug)]
#[command(after_help = AFTER_HELP)]
pub struct RenderArgs {
    /// Event file.
    #[arg(value_name = "EVENTS")]
    events: PathBuf,
    /// Output folder, .gif or .mp4.
    #[arg(short = 'o', long = "output", value_name = "OUT")]
    output: PathBuf,
    /// histogram, color or time-surface.
    #[arg(long, default_value = "histogram")]
    mode: String,
    /// Accumulate by `time` (windows of --bin-ms) or by `events` (--events-per-frame per frame).
    #[arg(long, default_value = "time", value_name = "time|events")]
    window: String,
    /// Window length for --window time, milliseconds, at least 0.001 (1 µs, the time resolution of events).
    #[arg(long, default_value_t = 10.0, value_name = "MS")]
    bin_ms: f64,
    /// Events per frame for --window events.
    #[arg(long, default_value_t = 10_000, value_name = "N")]
    events_per_frame: usize,
    /// Time-surface decay constant, milliseconds [default: the window length, or 10 ms].
    #[arg(long, value_name = "MS")]
    tau_ms: Option<f64>,
    /// Nearest-neighbour magnification for GIF and video.
    #[arg(long, default_value_t = 1, value_name = "K")]
    scale: usize,
    /// Playback rate of GIF and video, frames per second.
    #[arg(long, default_value_t = 25.0, value_name = "FPS")]
    playback_fps: f64,
    /// Sensor size WxH, for files whose header has none.
    #[arg(long, value_name = "WxH")]
    sensor_size: Option<String>,
    /// Sensor preset or TOML whose CFA to use when the file records none.
    #[arg(long, value_name = "NAME|FILE.toml")]
    sensor: Option<String>,
    /// ROS bag / MCAP topic to read (default: the one event topic).
    #[arg(long, value_name = "NAME")]
    topic: Option<String>,
    /// No progress bar and no summary.
    #[arg(short, long)]
    quiet: bool,
    /// Replace OUT if it exists.
    #[arg(long)]
    overwrite: bool,
}

pub fn run(args: RenderArgs) -> Result<(), CliError> {
    let window = match args.window.as_str() {
        "time" => {
            if !(args.bin_ms.is_finite() && args.bin_ms * 1000.0 >= 0.5 && args.bin_ms <= 1e12) {
                return Err(chromadvs::Error::param(
                    "--bin-ms",
                    format!(
                        "{} (must be at least 0.001 ms: 1 µs is the time resolution of events)",
                        args.bin_ms
                    ),
                )
                .into());
            }
            Window::Time {
                bin_us: (args.bin_ms * 1000.0).round() as i64,
            }
        }
        "events" => Window::Events {
            count: args.events_per_frame,
        },
        other => {
            return Err(chromadvs::Error::param("--window", format!("'{other}' (use time or events)")).into());
        }
    };
    let opts = RenderOptions {
        mode: RenderMode::parse(&args.mode)?,
        window,
        tau_us: args.tau_ms.map(|ms| ms * 1000.0),
        scale: args.scale,
        playback_fps: args.playback_fps,
        source: SourceOptions {
            sensor_size: args
                .sensor_size
                .as_deref()
                .map(|s| parse_size(s, "--sensor-size"))
                .transpose()?,
            limits: crate::budget(),
            topic: args.topic.clone(),
            // Rendering uses events only: a file's image topics are not read.
            frames_topic: Some("none".into()),
            ..Default::default()
        }
        .assume_sensor(args.sensor.as_deref().map(load_sensor).transpose()?.as_ref()),
        outputs: Outputs::new(args.overwrite),
    };
    let pb = if args.quiet || !std::io::stderr().is_terminal() {
        ProgressBar::hidden()
    } else {
        let pb = ProgressBar::with_draw_target(None, ProgressDrawTarget::stderr());
        if let Ok(style) = ProgressStyle::with_template("{spinner} [{elapsed_precise}] {msg}") {
            pb.set_style(style);
        }
        pb
    };
    let start = Instant::now();
    let bar = pb.clone();
    let result = render(&args.events, &args.output, &opts, &mut |n| {
        bar.set_message(format!("{n} events"))
    });
    pb.finish_and_clear();
    let r = result?;
    if !args.quiet {
        print_stderr(&format!(
            "{}: {} events -> {} frames of {}x{} in {} ({:.2} s)\n",
            args.events.display(),
            r.events,
            r.frames,
            r.width,
            r.height,
            args.output.display(),
            start.elapsed().as_secs_f64()
        ));
    }
    Ok(())
}
