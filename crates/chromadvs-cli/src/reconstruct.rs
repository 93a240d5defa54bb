//! `chromadvs reconstruct` and `chromadvs calibrate-color`: flags → the library's
//! [`ReconstructOptions`] / [`CalibrateOptions`], then the library runs them.

use crate::{print_stderr, print_stdout, CliError};
use chromadvs::config::{load_sensor, parse_size};
use chromadvs::formats::SourceOptions;
use chromadvs::io::atomic::write_atomic;
use chromadvs::io::output::Outputs;
use chromadvs::reconstruct::calibrate::{read_ccm, write_ccm};
use chromadvs::reconstruct::pipeline::FrameTimes;
use chromadvs::reconstruct::{
    calibrate, reconstruct, CalibrateOptions, Ccm, ReconSensor, ReconstructChoices, ReconstructOptions, Spelling,
};
use clap::Args;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::path::PathBuf;

const AFTER_HELP: &str = "\
OUT is a folder (frames/NNNNNN.png in sRGB, log/NNNNNN.npy with the reconstructed mosaic log
brightness before demosaicking, timestamps.txt: the layout of simulate --save-frames), an animated
.gif, or a video (.mp4, .mkv, .mov, .avi) written through the system ffmpeg.

Methods (default complementary from a mid-grey start: the best we have for events alone; a
known start, --init FILE or --init aps, gives more):
  naive          the paper's direct integration (Sec. III.A): bin, scale by the thresholds,
                 integrate from --init, exponentiate, undo each channel's QE, demosaic, white
                 balance
  poisson        the paper's computational approach (Sec. III.B): events without a neighbour
                 within --support-ms are dropped, then per CFA sub-lattice the gradient is
                 cleaned (--shrink), integrated by a DCT Poisson solve (screened by --screen),
                 re-derived and blended (--iterations, --blend)
  complementary  per-pixel complementary filter (Scheerlinck et al. 2018): events high-passed
                 at --cutoff-hz, relaxing towards --anchor (the spatial median of the estimate by
                 default, the APS frames with --init aps)
  learned        a small recurrent network trained on chromadvs' own simulated events (RGGB
                 and RGBW 2x2 CFAs): colour frames from events alone, no initial frame (so no
                 --init); it outputs sRGB itself (--demosaic, --white-balance, --ccm do not apply)

The CFA and thresholds come from the event file's header; --sensor fills in what it lacks, and
--theta-on/--theta-off override it. Frames are at T0 + k * bin (each time rounded to the µs on its
own, so 33.3666667 ms bins do not drift), T0 the last multiple of the bin before the first event (or
--start), so they line up with simulated ground truth; or at the times of --frame-times FILE. Frame
k holds every event with T(k-1) < t <= T(k); events at or before T0 precede the initial frame.

Denoising: --denoise LIST runs the filters of `chromadvs filter` on the events first (hot pixels
found by a first pass are also masked in the frames: filled from their same-channel neighbours).

Colour: the sensor model's channel crosstalk (what each channel sees of the other primaries) is
undone first (--crosstalk undo, the default; keep is the paper's pipeline as written); then
--white-balance paper applies grey world (Eq. 2) and, with W pixels, the W scaling (Eq. 3); --ccm
FILE applies a matrix from calibrate-color after it. --ccm sensor is the crosstalk inverse, which
the default already applies (with --crosstalk keep: after the white balance, as before).

Examples:
  chromadvs reconstruct events.txt -o recon/
  chromadvs reconstruct noisy.aedat4 -o recon/ --denoise default
  chromadvs reconstruct events.txt -o recon.gif --method poisson --auto-thresholds
  chromadvs reconstruct events.txt -o recon/ --init truth/log/000000.npy \\
      --white-balance none --ccm sensor
  chromadvs reconstruct video.aedat4 -o recon/ --frame-times truth/timestamps.txt
  chromadvs reconstruct rec.aedat4 -o rec.mp4 --method complementary --init aps --cutoff-hz 1
  chromadvs reconstruct old.txt -o recon/ --sensor davis346-color --theta-on 0.2 --theta-off 0.2

Outputs: an existing output (a file, or a folder with content) is an error unless --overwrite is
given; a folder is replaced only when it holds nothing but an earlier reconstruction's files. OUT
and --summary-json are built under temporary names and renamed into place together when the run
succeeded.

Exit status: 0 success, 2 bad usage or parameter, 1 input/output/format error, 128+N stopped by
signal N (130 for SIGINT).";

/// Options of `chromadvs reconstruct`.
#[derive(Args, Debug)]
#[command(after_help = AFTER_HELP, allow_negative_numbers = true)]
pub struct ReconstructArgs {
    /// Event file (any format chromadvs reads).
    #[arg(value_name = "EVENTS")]
    events: PathBuf,

    /// Output: a folder, a .gif, or a video (.mp4 .mkv .mov .avi).
    #[arg(short = 'o', long = "output", value_name = "OUT")]
    output: PathBuf,

    /// naive, poisson, complementary or learned [default: the best method for events alone,
    /// complementary].
    #[arg(long, value_name = "M")]
    method: Option<String>,

    /// Bin length, ms: one output frame per bin (need not be a whole number of µs) [default: 2].
    #[arg(long, value_name = "MS")]
    bin_ms: Option<f64>,

    /// One output frame at each time of FILE (seconds, one per line, e.g. a truth timestamps.txt),
    /// events binned between them, instead of --bin-ms.
    #[arg(long, value_name = "FILE", conflicts_with = "bin_ms")]
    frame_times: Option<PathBuf>,

    /// Time of the initial frame, s [default: the bin holding the first event; with --init aps the
    /// middle of the first APS exposure].
    #[arg(long, value_name = "S")]
    start: Option<f64>,

    /// Reconstruct up to this time, s [default: the last event].
    #[arg(long, value_name = "S")]
    end: Option<f64>,

    /// Balance ON and OFF per pixel so that its net change over the recording is zero (a first pass
    /// counts events).
    #[arg(long)]
    auto_thresholds: bool,

    /// Manual correction factor on theta_off (after --auto-thresholds).
    #[arg(long, value_name = "F", default_value_t = 1.0)]
    balance: f64,

    /// Initial frame: white, gray, aps (the file's first APS frame), or FILE (a .npy log mosaic, e.g.
    /// truth/log/000000.npy, or an image) [default: gray, the guess for events alone].
    #[arg(long, value_name = "white|gray|FILE|aps")]
    init: Option<String>,

    /// Denoise the events first: a filter list as for `chromadvs filter --method` (hot, refractory,
    /// activity; default = hot,activity; none) [default: none].
    #[arg(long, value_name = "LIST")]
    denoise: Option<String>,

    // The --denoise filters' settings, as for `chromadvs filter`.
    #[command(flatten)]
    denoise_flags: crate::filter::DenoiseFlags,

    /// bilinear, malvar (Bayer) or rgbw (RGBW 2x2) [default: malvar for Bayer, rgbw for RGBW, else
    /// bilinear].
    #[arg(long, value_name = "D")]
    demosaic: Option<String>,

    /// paper (grey world, Eq. 2, then W scaling, Eq. 3), grey-world, or none [default: paper; not
    /// for learned].
    #[arg(long, value_name = "WB")]
    white_balance: Option<String>,

    /// undo (default): invert the sensor model's channel crosstalk before the white balance; keep:
    /// the paper's monochromatic assumption as written.
    #[arg(long, value_name = "undo|keep", default_value = "undo")]
    crosstalk: String,

    /// Colour-correction matrix: a TOML file from calibrate-color, or 'sensor' for the model's exact
    /// crosstalk inverse (already applied by default, see --crosstalk).
    #[arg(long, value_name = "FILE|sensor")]
    ccm: Option<String>,

    /// poisson: solve / re-derive / blend rounds.
    #[arg(long, value_name = "N")]
    iterations: Option<usize>,

    /// poisson: weight of the re-derived gradient against the noisy one, 0..1.
    #[arg(long, value_name = "B")]
    blend: Option<f64>,

    /// poisson: screening weight lambda of the screened Poisson equation (0: plain Poisson).
    #[arg(long, value_name = "LAMBDA")]
    screen: Option<f64>,

    /// poisson: soft threshold of the gradient cleaning, in thresholds (0: none).
    #[arg(long, value_name = "K")]
    shrink: Option<f64>,

    /// poisson: support window of the time-surface noise test, ms (0: keep every event) [default:
    /// two output frame intervals, at least 10 ms].
    #[arg(long, value_name = "MS")]
    support_ms: Option<f64>,

    /// complementary: cutoff frequency, Hz (0: no forgetting, the naive integrator).
    #[arg(long, value_name = "HZ")]
    cutoff_hz: Option<f64>,

    /// complementary: what it relaxes towards: median, init or frames (APS frames, needs --init aps).
    #[arg(long, value_name = "A")]
    anchor: Option<String>,

    /// Sensor preset or TOML for what the file does not record (CFA, thresholds, QE).
    #[arg(long, value_name = "NAME|FILE.toml")]
    sensor: Option<String>,

    /// ON threshold, log units (overrides the file's).
    #[arg(long, value_name = "LOG")]
    theta_on: Option<f64>,

    /// OFF threshold, log units (overrides the file's).
    #[arg(long, value_name = "LOG")]
    theta_off: Option<f64>,

    /// Input format, overriding detection.
    #[arg(long, value_name = "F")]
    format: Option<String>,

    /// Sensor size WxH, for inputs whose header has none.
    #[arg(long, value_name = "WxH")]
    sensor_size: Option<String>,

    /// ROS bag / MCAP topic to read (default: the one event topic).
    #[arg(long, value_name = "NAME")]
    topic: Option<String>,
    /// ROS bag / MCAP `sensor_msgs/Image` topic read as APS frames (default: the one image topic; `none`:
    /// no frames).
    #[arg(long, value_name = "NAME")]
    frames_topic: Option<String>,

    /// GIF / video playback rate, frames/s [default: real time, at most 50].
    #[arg(long, value_name = "F")]
    playback_fps: Option<f64>,

    /// GIF / video magnification (nearest neighbour).
    #[arg(long, value_name = "N", default_value_t = 1)]
    scale: usize,

    /// No progress bar and no summary (errors are still printed).
    #[arg(short, long)]
    quiet: bool,

    /// Also write the run summary as JSON to FILE (committed with OUT).
    #[arg(long, value_name = "FILE")]
    summary_json: Option<PathBuf>,

    /// Replace existing outputs (OUT, the summary JSON).
    #[arg(long)]
    overwrite: bool,
}

impl ReconstructArgs {
    fn options(&self) -> Result<ReconstructOptions, CliError> {
        let sensor = self.sensor.as_deref().map(load_sensor).transpose()?;
        let choices = ReconstructChoices {
            method: self.method.clone(),
            bin_ms: self.bin_ms,
            frame_times: self.frame_times.clone().map(FrameTimes::File),
            start_s: self.start,
            end_s: self.end,
            init: self.init.clone(),
            white_balance: self.white_balance.clone(),
            demosaic: self.demosaic.clone(),
            crosstalk: Some(self.crosstalk.clone()),
            ccm_given: self.ccm.is_some(),
            cutoff_hz: self.cutoff_hz,
            anchor: self.anchor.clone(),
            denoise: Some(
                self.denoise_flags
                    .options(self.denoise.as_deref().unwrap_or("none"), "--denoise")?,
            ),
            iterations: self.iterations,
            blend: self.blend,
            screen: self.screen,
            shrink: self.shrink,
            support_ms: self.support_ms,
            auto_thresholds: self.auto_thresholds,
            balance: Some(self.balance),
            sensor: sensor.clone(),
            theta_on: self.theta_on,
            theta_off: self.theta_off,
        };
        Ok(ReconstructOptions {
            source: SourceOptions {
                format: crate::parse_format(self.format.as_deref())?,
                sensor_size: self
                    .sensor_size
                    .as_deref()
                    .map(|s| parse_size(s, "--sensor-size"))
                    .transpose()?,
                cfa: sensor.map(|s| s.cfa),
                limits: crate::budget(),
                topic: self.topic.clone(),
                frames_topic: self.frames_topic.clone(),
                ..Default::default()
            },
            playback_fps: self.playback_fps,
            scale: self.scale,
            outputs: Outputs::new(self.overwrite),
            ..choices.options(Spelling::Cli)?
        })
    }
}

fn spinner(hidden: bool) -> ProgressBar {
    if hidden {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::with_draw_target(None, ProgressDrawTarget::stderr());
    if let Ok(style) = ProgressStyle::with_template("{spinner} [{elapsed_precise}] {msg}") {
        pb.set_style(style);
    }
    pb
}

/// Resolves `--ccm sensor` against the file's own sensor model (which needs the file opened).
fn sensor_ccm(args: &ReconstructArgs, opts: &ReconstructOptions) -> Result<Ccm, CliError> {
    let src = chromadvs::formats::open_source(&args.events, &opts.source)?;
    let model = ReconSensor::resolve(src.info(), &opts.sensor)?;
    Ok(Ccm::from_sensor(&model)?)
}

pub fn run_reconstruct(args: ReconstructArgs) -> Result<(), CliError> {
    let mut opts = args.options()?;
    opts.ccm = match args.ccm.as_deref() {
        None => None,
        // The default pipeline undoes the crosstalk already (before the white balance).
        Some(s) if s.eq_ignore_ascii_case("sensor") && opts.undo_crosstalk => None,
        Some(s) if s.eq_ignore_ascii_case("sensor") => Some(sensor_ccm(&args, &opts)?),
        Some(path) => Some(read_ccm(std::path::Path::new(path))?),
    };
    if let Some(path) = &args.summary_json {
        opts.outputs.check_file(path)?;
    }
    let pb = spinner(args.quiet || !std::io::stderr().is_terminal());
    let bar = pb.clone();
    // The frames and the summary are committed together: a summary that cannot be written leaves no OUT.
    let result = opts.outputs.clone().commit_together(|outputs| {
        opts.outputs = outputs.clone();
        let report = reconstruct(&args.events, &args.output, &opts, &mut |p| {
            if let Some(w) = &p.warning {
                if !args.quiet {
                    bar.suspend(|| print_stderr(&format!("note: {w}\n")));
                }
                return;
            }
            if p.frames % 16 == 0 {
                bar.set_message(format!("{} frames, {} events", p.frames, p.events));
            }
        })?;
        if let Some(path) = &args.summary_json {
            let json = serde_json::to_string_pretty(&report)
                .map_err(|e| chromadvs::Error::External(format!("summary as JSON: {e}")))?;
            write_atomic(path, format!("{json}\n").as_bytes(), outputs)?;
        }
        Ok(report)
    });
    pb.finish_and_clear();
    let report = result?;
    if !args.quiet {
        print_stderr(&format!(
            "{} -> {}\n{}",
            args.events.display(),
            args.output.display(),
            report.to_text()
        ));
    }
    Ok(())
}

const CALIBRATE_AFTER_HELP: &str = "\
RECON_DIR is a reconstruction folder (frames/NNNNNN.png, timestamps.txt) of the ColorChecker:
chromadvs simulate stimulus:checker ... then chromadvs reconstruct ... -o RECON_DIR. Each frame's 24
patch rectangles follow the stimulus's moving layout at that frame's time, or are fixed by --patches
FILE (24 lines 'x0 y0 x1 y1', end-exclusive pixels) for a recording of a real chart. The 3x3 matrix
that maps the reconstructed linear RGB patch means to the chart's reference colours in least squares
is written as TOML; apply it with reconstruct --ccm FILE and the same --white-balance.

Examples:
  chromadvs simulate stimulus:checker --size 128x96 --save-frames truth/ -o checker.txt
  chromadvs reconstruct checker.txt -o recon/ --init truth/log/000000.npy
  chromadvs calibrate-color recon/ -o ccm.toml
  chromadvs reconstruct checker.txt -o corrected/ --init truth/log/000000.npy --ccm ccm.toml

Exit status: 0 success, 2 bad usage or parameter, 1 input/output/format error.";

/// Options of `chromadvs calibrate-color`.
#[derive(Args, Debug)]
#[command(after_help = CALIBRATE_AFTER_HELP)]
pub struct CalibrateArgs {
    /// Reconstruction folder of the ColorChecker.
    #[arg(value_name = "RECON_DIR")]
    recon_dir: PathBuf,

    /// The matrix file to write (TOML).
    #[arg(short = 'o', long = "output", value_name = "CCM.toml")]
    output: PathBuf,

    /// Ignore frames before this time, s.
    #[arg(long, value_name = "S", default_value_t = 0.0)]
    skip: f64,

    /// Fixed patch rectangles: 24 lines 'x0 y0 x1 y1' (for a real chart).
    #[arg(long, value_name = "FILE")]
    patches: Option<PathBuf>,

    /// Print the fit report as JSON on stdout.
    #[arg(long)]
    json: bool,

    /// No summary.
    #[arg(short, long)]
    quiet: bool,

    /// Replace the matrix file if it exists.
    #[arg(long)]
    overwrite: bool,
}

pub fn run_calibrate(args: CalibrateArgs) -> Result<(), CliError> {
    if !(args.skip.is_finite() && args.skip >= 0.0) {
        return Err(chromadvs::Error::param("--skip", format!("{} (must be >= 0)", args.skip)).into());
    }
    let report = calibrate(
        &args.recon_dir,
        &CalibrateOptions {
            skip_s: args.skip,
            patches: args.patches.clone(),
        },
    )?;
    write_ccm(
        &args.output,
        &report.ccm,
        Some(&report),
        Some(&args.recon_dir.display().to_string()),
        &Outputs::new(args.overwrite),
    )?;
    if args.json {
        let json = serde_json::to_string_pretty(&report)
            .map_err(|e| chromadvs::Error::External(format!("report as JSON: {e}")))?;
        print_stdout(&format!("{json}\n"))?;
    }
    if !args.quiet {
        let m = report.ccm.0;
        let mut s = format!(
            "{}: {} patch samples from {} frames; RMS linear error {:.4} -> {:.4}\nmatrix (rows R, G, B):\n",
            args.output.display(),
            report.samples,
            report.frames,
            report.rms_before,
            report.rms_after
        );
        for row in m {
            s.push_str(&format!("  [{:9.5} {:9.5} {:9.5}]\n", row[0], row[1], row[2]));
        }
        print_stderr(&s);
    }
    Ok(())
}
