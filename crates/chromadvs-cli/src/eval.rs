//! `chromadvs eval --truth DIR --recon DIR [--json] [--checker [STIMULUS]] [--raw]`: flags → [`EvalOptions`],
//! then the library scores the reconstruction and this file prints the table or the JSON.

use crate::{print_stderr, print_stdout, CliError};
use chromadvs::evaluate::{evaluate, render_table, EvalOptions};
use chromadvs::frames::stimulus::checker::Motion;
use chromadvs::io::atomic::write_atomic;
use chromadvs::io::output::Outputs;
use clap::Args;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Instant;

const AFTER_HELP: &str = "\
Both folders have the layout of `simulate --save-frames DIR` (and `reconstruct -o DIR`):
DIR/frames/NNNNNN.png (sRGB), DIR/log/NNNNNN.npy (float32 HxW mosaic log brightness
L = ln(I + eps)) and DIR/timestamps.txt (one time in seconds per line). Each reconstruction frame
is paired with the truth frame nearest in time if within --tolerance-ms (default 1 ms, as in
EVREAL); the others are not scored.

Metrics, per frame and overall (overall: mean over the frames; PSNR: that of the mean MSE):
  mse, psnr       of the BT.601 luma 0.299 R' + 0.587 G' + 0.114 B' of the sRGB frames (EVREAL's
                  grey frames); PSNR in dB for a data range of 1.0, null in JSON when infinite
  ssim            of the same luma, as EVREAL: skimage structural_similarity with a Gaussian
                  window of sigma 1.5, population covariance, data range 1.0
  delta_e00_mean  mean per-pixel CIEDE2000, CIELAB relative to the D65 white of sRGB
  --checker [S]   patches: CIEDE2000 of the 24 ColorChecker patches of S = checker (default) or
                  checker-wave (the stimulus the truth came from), from the mean colour (linear
                  light) inside each patch, shrunk by a margin, at the time of the truth frame;
                  a patch is scored only in frames where it is wholly in view
  --raw           max_abs_log_error, mean_abs_log_error: |L_recon - L_truth| of log/NNNNNN.npy,
                  log units
  --fit-luma      luma_fit: gain a, offset b, and mse, psnr, ssim of a * Y_recon + b, (a, b) the
                  least-squares fit to Y_truth in each frame (not clipped); colour is not refitted

Examples:
  chromadvs simulate stimulus:checker --size 64x64 --save-frames truth/ -o events.txt
  chromadvs reconstruct events.txt -o recon/ --method naive --init truth/frames/000000.png
  chromadvs eval --truth truth/ --recon recon/ --checker --raw
  chromadvs simulate stimulus:checker-wave --size 120x80 --save-frames wt/ -o w.txt
  chromadvs reconstruct w.txt -o wr/ --method naive --init white
  chromadvs eval --truth wt/ --recon wr/ --checker checker-wave
  chromadvs eval --truth truth/ --recon recon/ --json > scores.json
  chromadvs eval --truth truth/ --recon recon/ --per-frame --json-out scores.json

Exit status: 0 success, 2 bad usage or parameter, 1 input/output/format error.";

/// Options of `chromadvs eval`.
#[derive(Args, Debug)]
#[command(after_help = AFTER_HELP, allow_negative_numbers = true)]
pub struct EvalArgs {
    /// Ground-truth folder (written by `simulate --save-frames`).
    #[arg(long, value_name = "DIR")]
    truth: PathBuf,
    /// Reconstruction folder, same layout.
    #[arg(long, value_name = "DIR")]
    recon: PathBuf,
    /// Print the results as JSON on stdout instead of the table.
    #[arg(long)]
    json: bool,
    /// Also write the JSON results to FILE.
    #[arg(long, value_name = "FILE")]
    json_out: Option<PathBuf>,
    /// Score the 24 ColorChecker patches of the truth's stimulus: checker or checker-wave.
    #[arg(long, value_name = "STIMULUS", num_args = 0..=1, default_missing_value = "checker")]
    checker: Option<String>,
    /// Compare the mosaic log brightness log/NNNNNN.npy before demosaicing.
    #[arg(long)]
    raw: bool,
    /// Largest time difference between paired frames, milliseconds.
    #[arg(long, value_name = "MS", default_value_t = 1.0)]
    tolerance_ms: f64,
    /// Pixels to leave out at each patch edge with --checker [default: 15% of the patch].
    #[arg(long, value_name = "PX")]
    checker_margin: Option<usize>,
    /// Also score the luma after a per-frame least-squares gain and offset fit to the truth (for
    /// outputs known only up to an affine map of intensity, e.g. from a guessed start).
    #[arg(long)]
    fit_luma: bool,
    /// Add one table row per frame (the JSON always has every frame).
    #[arg(long)]
    per_frame: bool,
    /// No progress bar and no closing summary on stderr.
    #[arg(short, long)]
    quiet: bool,
    /// Replace the --json-out file if it exists.
    #[arg(long)]
    overwrite: bool,
}

pub fn run(args: EvalArgs) -> Result<(), CliError> {
    if let Some(path) = &args.json_out {
        // Before the scoring, not after it.
        Outputs::new(args.overwrite).check_file(path)?;
    }
    let checker = args.checker.as_deref().map(Motion::from_stimulus).transpose()?;
    let opts = EvalOptions {
        checker,
        raw: args.raw,
        tolerance_s: args.tolerance_ms * 1e-3,
        checker_margin: args.checker_margin,
        fit_luma: args.fit_luma,
        ..EvalOptions::new(&args.truth, &args.recon)
    };
    let pb = if args.quiet || !std::io::stderr().is_terminal() {
        ProgressBar::hidden()
    } else {
        let pb = ProgressBar::with_draw_target(Some(0), ProgressDrawTarget::stderr());
        if let Ok(style) = ProgressStyle::with_template("{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} frames") {
            pb.set_style(style);
        }
        pb
    };
    let start = Instant::now();
    let bar = pb.clone();
    let result = evaluate(&opts, &move |done, total| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    });
    pb.finish_and_clear();
    let report = result?;
    let json = || {
        serde_json::to_string_pretty(&report)
            .map(|s| format!("{s}\n"))
            .map_err(|e| chromadvs::Error::External(format!("eval results as JSON: {e}")))
    };
    if let Some(path) = &args.json_out {
        write_atomic(path, json()?.as_bytes(), &Outputs::new(args.overwrite))?;
    }
    if args.json {
        print_stdout(&json()?)?;
    } else {
        print_stdout(&render_table(&report, args.per_frame))?;
    }
    if !args.quiet {
        let wall = start.elapsed().as_secs_f64();
        let n = report.overall.frames_matched;
        print_stderr(&format!(
            "scored {n} frame pairs in {wall:.2} s ({:.1} pairs/s)\n",
            n as f64 / wall.max(1e-9)
        ));
    }
    Ok(())
}
