//! `chromadvs simulate INPUT -o OUT [options]`: flags → [`SimulateOptions`], then the library runs it.

use crate::{print_stderr, report_warning, CliError};
use chromadvs::config::{Primaries, SimulateOptions};
use clap::Args;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::path::PathBuf;

const AFTER_HELP: &str = "\
INPUT is one of:
  stimulus:rainbow | stimulus:blobs | stimulus:checker | stimulus:checker-wave
                                                      built-in analytic stimuli
  DIR        a folder of images (PNG 8/16-bit, TIFF, JPEG, EXR, HDR), natural sort order;
             frame times from --fps or DIR/timestamps.txt (one time in seconds per line)
  CUBES      a folder of hyperspectral .npy cubes (H x W x bands, float) with wavelengths.txt
             (band centres, nm): radiance, or reflectance lit by --illuminant
  FILE.gif   an animated GIF (frame delays give the times)
  FILE       any other file is read as video through the system ffmpeg program

Sensor size:
  Stimuli are rendered at 32x32 (the paper's size) unless --size WxH is given (--resize sensor
  renders them at the sensor's own size, e.g. 188x192); the sensor takes the stimulus size. Files
  are never resampled unless --resize is given: without it the sensor takes the input's size (the
  summary says so). --resize WxH resamples the input to WxH (the sensor takes that size); --resize
  sensor resamples it to the sensor's size; --resize-fit crop|pad keeps the aspect ratio.

Parameter layers (later wins): --sensor preset or FILE.toml, then --qe, then --realism, then the
individual pixel flags. Per-channel overrides in a sensor TOML ([channel.R] ...) still apply on top.
Every option can also be set in --config FILE.toml (keys are the long flag names with '_' for '-',
e.g. theta_on = 0.3, plus input = \"...\" and output = \"...\"); flags given on the command line
override the file; relative paths in the file are relative to the file's folder.

Examples:
  chromadvs simulate stimulus:checker -o events.txt
  chromadvs simulate stimulus:rainbow --size 64x64 --duration 2 -o rainbow.txt
  chromadvs simulate frames/ --fps 240 -o events.txt
  chromadvs simulate clip.mp4 --resize sensor --realism typical --seed 7 -o events.txt
  chromadvs simulate clip.mp4 --sensor mono --input-gamma linear --theta-on 0.3 -o events.txt
  chromadvs simulate stimulus:blobs --sensor my_sensor.toml --save-frames truth/ -o events.txt
  chromadvs simulate stimulus:checker --aps-fps 50 --aps-dir aps/ -o events.txt
  chromadvs simulate --config run.toml

Outputs: an existing output (file or folder) is an error unless --overwrite is given; every output
is written under a temporary name beside it and all are renamed into place together when the run
succeeded. On SIGINT, SIGTERM or SIGHUP the run stops and removes what it wrote.

Exit status: 0 success, 2 bad usage or parameter, 1 input/output/format error, 128+N stopped by
signal N (130 for SIGINT).";

#[derive(Args, Debug)]
#[command(after_help = AFTER_HELP, allow_negative_numbers = true)]
pub struct SimulateArgs {
    /// stimulus:NAME, an image folder, a .gif or a video file (see below).
    #[arg(value_name = "INPUT")]
    input: Option<String>,

    /// Event file to write; the extension picks the format (.txt .csv .aedat4 .raw .dat .h5 .npy .npz).
    #[arg(short = 'o', long = "output", value_name = "OUT")]
    output: Option<PathBuf>,

    /// Read options from a TOML file; flags given here override it.
    #[arg(long, value_name = "FILE.toml")]
    config: Option<PathBuf>,

    /// Output format, overriding the extension of OUT: txt, csv, aedat2, aedat3, aedat4, evt2, evt3, dat,
    /// h5, h5-v2e, h5-dsec, npy, npz, null (count only).
    #[arg(long, value_name = "F")]
    format: Option<String>,

    /// Compression where the format has a choice: aedat4 lz4|zstd|none; h5 gzip|none|blosc-zstd.
    #[arg(long, value_name = "C")]
    compression: Option<String>,

    /// ROS bag / MCAP output: events per message by time (33ms, 1000us) and/or count (5000ev), e.g.
    /// 10ms,5000ev [default: 33.333ms, rpg_dvs_ros' 30 messages/s].
    #[arg(long, value_name = "W")]
    message_window: Option<String>,

    /// Sensor preset (sdavis192, davis346-color, mono) or a sensor TOML file [default: sdavis192].
    #[arg(long, value_name = "NAME|FILE.toml")]
    sensor: Option<String>,

    /// QE curves CSV replacing the sensor's (columns wavelength_nm, then R, G, B and/or W).
    #[arg(long, value_name = "FILE")]
    qe: Option<PathBuf>,

    /// IR-cut (hot mirror) filter in front of the sensor: 50 % transmission at NM nm, 10-90 % over 20 nm.
    #[arg(long, value_name = "NM")]
    ir_cut: Option<f64>,

    /// Render stimulus:checker or checker-wave from reflectance spectra under d65, a, led or e
    /// (or light a cube folder's reflectances) instead of three primaries.
    #[arg(long, value_name = "d65|a|led|e")]
    illuminant: Option<String>,

    /// ideal: the sensor's own parameters; typical: every non-ideality on [default: ideal].
    #[arg(long, value_name = "ideal|typical")]
    realism: Option<String>,

    /// ON threshold θ_ON, log units, at least 0.01 (1 % contrast, the floor of real pixels; it also bounds
    /// the events per pixel and frame) [default: the sensor's; sdavis192 0.25].
    #[arg(long, value_name = "LOG")]
    theta_on: Option<f64>,

    /// OFF threshold θ_OFF, log units, at least 0.01 [default: the sensor's; sdavis192 0.2].
    #[arg(long, value_name = "LOG")]
    theta_off: Option<f64>,

    /// Per-pixel threshold mismatch σ for both ON and OFF, log units (frozen fixed pattern).
    #[arg(long, value_name = "LOG")]
    sigma_theta: Option<f64>,

    /// Per-pixel ON threshold mismatch σ, log units (wins over --sigma-theta).
    #[arg(long, value_name = "LOG")]
    sigma_theta_on: Option<f64>,

    /// Per-pixel OFF threshold mismatch σ, log units (wins over --sigma-theta).
    #[arg(long, value_name = "LOG")]
    sigma_theta_off: Option<f64>,

    /// Refractory period after each event, µs; crossings inside it are lost.
    #[arg(long, value_name = "US")]
    refractory_us: Option<f64>,

    /// Photoreceptor low-pass cutoff at full-scale light, Hz (scales with intensity; 0 = off).
    #[arg(long, value_name = "HZ")]
    cutoff_hz: Option<f64>,

    /// Mean leak-event rate per pixel, Hz.
    #[arg(long, value_name = "HZ")]
    leak_hz: Option<f64>,

    /// Per-pixel spread of the leak rate, decades (σ of log10 rate).
    #[arg(long, value_name = "DEC")]
    leak_spread_decades: Option<f64>,

    /// Shot-noise event rate of a pixel in the dark, Hz.
    #[arg(long, value_name = "HZ")]
    shot_hz: Option<f64>,

    /// Fraction of hot pixels, 0..1.
    #[arg(long, value_name = "FRAC")]
    hot_pixel_fraction: Option<f64>,

    /// Event rate of a hot pixel, Hz.
    #[arg(long, value_name = "HZ")]
    hot_pixel_hz: Option<f64>,

    /// ε in L = ln(I + ε) [default: 0.001].
    #[arg(long, value_name = "EPS")]
    log_eps: Option<f64>,

    /// srgb: decode the sRGB curve first (ordinary images, video); linear: values are linear light
    /// [default: srgb].
    #[arg(long, value_name = "srgb|linear")]
    input_gamma: Option<String>,

    /// Seed of every random draw; equal seeds give identical output on any thread count [default: 0].
    #[arg(long, value_name = "N")]
    seed: Option<u64>,

    /// Wavelengths of the input's R, G, B primaries, nm [default: 650,510,470].
    #[arg(long, value_name = "R,G,B")]
    primaries_nm: Option<String>,

    /// Frame rate: image folders (instead of timestamps.txt) and stimuli [stimulus default: 1000].
    #[arg(long, value_name = "F")]
    fps: Option<f64>,

    /// Resample the input to WxH, or to the sensor's size with 'sensor'.
    #[arg(long, value_name = "WxH|sensor")]
    resize: Option<String>,

    /// How --resize treats another aspect ratio: stretch each axis (noted in the summary), or keep
    /// the aspect ratio and crop the overflow or pad with black [default: stretch].
    #[arg(long, value_name = "stretch|crop|pad")]
    resize_fit: Option<String>,

    /// Stimulus size [default: 32x32, the paper's].
    #[arg(long, value_name = "WxH")]
    size: Option<String>,

    /// Stimulus length in seconds [default: 1]; for files, simulate only the first S seconds.
    #[arg(long, value_name = "S")]
    duration: Option<f64>,

    /// Worker threads, at most 4 per core [default: all cores].
    #[arg(long, value_name = "N")]
    threads: Option<usize>,

    /// Write the ground truth: DIR/frames/NNNNNN.png, DIR/log/NNNNNN.npy, DIR/timestamps.txt.
    #[arg(long, value_name = "DIR")]
    save_frames: Option<PathBuf>,

    /// Write what made each event to FILE.npy, one byte per event in the event file's order:
    /// 0 signal, 1 shot noise, 2 leak, 3 hot pixel (for `chromadvs filter --labels`).
    #[arg(long, value_name = "FILE.npy")]
    noise_labels: Option<PathBuf>,

    /// APS (intensity) frame rate, frames/s [default with --aps-dir: 25].
    #[arg(long, value_name = "F")]
    aps_fps: Option<f64>,

    /// APS exposure time, µs, at most one frame period [default: 10000].
    #[arg(long, value_name = "US")]
    aps_exposure_us: Option<f64>,

    /// APS read noise σ, digital numbers of the 10-bit ADC [default: 2].
    #[arg(long, value_name = "DN")]
    aps_read_noise: Option<f64>,

    /// Write APS frames as 16-bit grey PNG (raw mosaic) plus timestamps.txt into DIR.
    #[arg(long, value_name = "DIR")]
    aps_dir: Option<PathBuf>,

    /// No progress bar and no summary (errors are still printed).
    #[arg(short, long)]
    quiet: bool,

    /// Also write the run summary as JSON to FILE (committed with the other outputs).
    #[arg(long, value_name = "FILE")]
    summary_json: Option<PathBuf>,

    /// Replace existing outputs (event file, folders, summary); without it an existing output is an error.
    #[arg(long)]
    overwrite: bool,
}

impl SimulateArgs {
    /// The options given on the command line (unset flags stay `None`).
    fn options(&self) -> SimulateOptions {
        SimulateOptions {
            input: self.input.clone(),
            output: self.output.clone(),
            format: self.format.clone(),
            compression: self.compression.clone(),
            message_window: self.message_window.clone(),
            sensor: self.sensor.clone(),
            qe: self.qe.clone(),
            ir_cut_nm: self.ir_cut,
            illuminant: self.illuminant.clone(),
            realism: self.realism.clone(),
            theta_on: self.theta_on,
            theta_off: self.theta_off,
            sigma_theta: self.sigma_theta,
            sigma_theta_on: self.sigma_theta_on,
            sigma_theta_off: self.sigma_theta_off,
            refractory_us: self.refractory_us,
            cutoff_hz: self.cutoff_hz,
            leak_hz: self.leak_hz,
            leak_spread_decades: self.leak_spread_decades,
            shot_hz: self.shot_hz,
            hot_pixel_fraction: self.hot_pixel_fraction,
            hot_pixel_hz: self.hot_pixel_hz,
            log_eps: self.log_eps,
            input_gamma: self.input_gamma.clone(),
            seed: self.seed,
            primaries_nm: self.primaries_nm.clone().map(Primaries::Text),
            fps: self.fps,
            resize: self.resize.clone(),
            resize_fit: self.resize_fit.clone(),
            size: self.size.clone(),
            duration: self.duration,
            threads: self.threads,
            save_frames: self.save_frames.clone(),
            noise_labels: self.noise_labels.clone(),
            aps_fps: self.aps_fps,
            aps_exposure_us: self.aps_exposure_us,
            aps_read_noise: self.aps_read_noise,
            aps_dir: self.aps_dir.clone(),
            quiet: self.quiet.then_some(true),
            summary_json: self.summary_json.clone(),
            overwrite: self.overwrite.then_some(true),
        }
    }
}

fn progress_bar(total: Option<u64>, hidden: bool) -> ProgressBar {
    if hidden {
        return ProgressBar::hidden();
    }
    let (pb, template) = match total {
        Some(n) => (
            ProgressBar::with_draw_target(Some(n), ProgressDrawTarget::stderr()),
            "{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} frames, {msg} (eta {eta})",
        ),
        None => (
            ProgressBar::with_draw_target(None, ProgressDrawTarget::stderr()),
            "{spinner} [{elapsed_precise}] {pos} frames, {msg}",
        ),
    };
    if let Ok(style) = ProgressStyle::with_template(template) {
        pb.set_style(style);
    }
    pb
}

pub fn run(args: SimulateArgs) -> Result<(), CliError> {
    let flags = args.options();
    let opts = match &args.config {
        Some(path) => SimulateOptions::load(path)?.overlay(flags),
        None => flags,
    };
    let quiet = opts.quiet.unwrap_or(false);
    let prepared = opts.prepare_with(&crate::budget())?;
    for w in &prepared.warnings {
        report_warning(w);
    }
    let total = prepared.source.len_hint().map(|n| n as u64);
    let pb = progress_bar(total, quiet || !std::io::stderr().is_terminal());
    let bar = pb.clone();
    let result = prepared.run(&mut move |p| {
        bar.set_position(p.frames);
        bar.set_message(format!("{} events", p.events));
    });
    pb.finish_and_clear();
    let report = result?;
    if !quiet {
        print_stderr(&report.to_text());
    }
    Ok(())
}
