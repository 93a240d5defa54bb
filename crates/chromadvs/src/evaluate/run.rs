//! The evaluation driver: opens the truth and reconstruction folders, pairs their frames by time,
//! and scores each pair (frame pairs in parallel; each worker holds only its own two frames, so
//! memory does not grow with the recording's length beyond the small per-frame results).

use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};

use rayon::prelude::*;

use super::checker::measure_patches;
use super::ciede2000::mean_delta_e00_srgb;
use super::fit;
use super::folder::FrameFolder;
use super::matching::{match_by_time, FramePair, DEFAULT_TOLERANCE_S};
use super::mse::mse;
use super::raw::compare_log;
use super::report::{finite_psnr, EvalReport, FrameReport, LumaFit, OverallReport};
use super::ssim::ssim;
use crate::error::{Error, Result};
use crate::frames::stimulus::checker::Motion;

/// What to evaluate and how.
#[derive(Clone, Debug)]
pub struct EvalOptions {
    /// The truth folder (`simulate --save-frames`).
    pub truth: PathBuf,
    /// The reconstruction folder (same layout).
    pub recon: PathBuf,
    /// Also score the 24 ColorChecker patches, for truth from `stimulus:checker`
    /// ([`Motion::Oscillate`]) or `stimulus:checker-wave` ([`Motion::Wave`]).
    pub checker: Option<Motion>,
    /// Also compare `log/NNNNNN.npy` mosaic log brightness.
    pub raw: bool,
    /// Frame matching tolerance, seconds.
    pub tolerance_s: f64,
    /// Patch margin in pixels for `checker`; None: [`super::checker::MARGIN_FRACTION`] of the patch.
    pub checker_margin: Option<usize>,
    /// Also score the luma after a per-frame gain and offset fit ([`super::fit`]).
    pub fit_luma: bool,
}

impl EvalOptions {
    /// Options with the defaults: no checker, no raw, 1 ms tolerance.
    pub fn new(truth: impl Into<PathBuf>, recon: impl Into<PathBuf>) -> EvalOptions {
        EvalOptions {
            truth: truth.into(),
            recon: recon.into(),
            checker: None,
            raw: false,
            tolerance_s: DEFAULT_TOLERANCE_S,
            checker_margin: None,
            fit_luma: false,
        }
    }
}

/// Runs the evaluation. `progress(done, total)` is called after each scored frame pair (from
/// worker threads). Errors: a missing or malformed folder, a frame of another size than its truth
/// frame, frames too small for SSIM (< 11 × 11), or no reconstruction frame within the tolerance
/// of a truth frame.
pub fn evaluate(opts: &EvalOptions, progress: &(dyn Fn(usize, usize) + Sync)) -> Result<EvalReport> {
    if !(opts.tolerance_s.is_finite() && opts.tolerance_s >= 0.0) {
        return Err(Error::param(
            "--tolerance-ms",
            format!("{} ms: must be a finite number ≥ 0", opts.tolerance_s * 1e3),
        ));
    }
    let truth = FrameFolder::open(&opts.truth, "--truth")?;
    let recon = FrameFolder::open(&opts.recon, "--recon")?;
    let pairs = match_by_time(&truth.times, &recon.times, opts.tolerance_s);
    if pairs.is_empty() {
        let span = |t: &[f64]| format!("{:.6}..{:.6} s", t[0], t[t.len() - 1]);
        return Err(Error::format(
            recon.dir.join("timestamps.txt"),
            "frame times",
            format!(
                "no frame matched: no reconstruction frame ({}) lies within {} ms of a truth frame ({} in {}); \
                 check the folders or widen --tolerance-ms",
                span(&recon.times),
                opts.tolerance_s * 1e3,
                opts.truth.display(),
                span(&truth.times)
            ),
        ));
    }
    let done = AtomicUsize::new(0);
    let total = pairs.len();
    let frames = pairs
        .par_iter()
        .map(|&p| {
            let r = score_pair(&truth, &recon, p, opts);
            progress(done.fetch_add(1, Ordering::Relaxed) + 1, total);
            r
        })
        .collect::<Result<Vec<_>>>()?;
    let overall = OverallReport::from_frames(&frames, truth.times.len(), recon.times.len(), opts.tolerance_s);
    Ok(EvalReport {
        truth: opts.truth.display().to_string(),
        recon: opts.recon.display().to_string(),
        overall,
        frames,
    })
}

/// Scores one frame pair.
fn score_pair(truth: &FrameFolder, recon: &FrameFolder, p: FramePair, opts: &EvalOptions) -> Result<FrameReport> {
    let t = truth.read_frame(p.truth)?;
    let r = recon.read_frame(p.recon)?;
    if (t.width, t.height) != (r.width, r.height) {
        return Err(Error::format(
            recon.frame_path(p.recon),
            format!("frame {}", p.recon),
            format!(
                "size mismatch: {}x{}, but the truth frame {} is {}x{}",
                r.width,
                r.height,
                truth.frame_path(p.truth).display(),
                t.width,
                t.height
            ),
        ));
    }
    let (yt, yr) = (t.luma(), r.luma());
    let frame_mse = mse(&yt, &yr);
    let frame_ssim = ssim(&yt, &yr, t.width, t.height)
        .map_err(|e| Error::format(truth.frame_path(p.truth), format!("frame {}", p.truth), e.to_string()))?;
    let mut report = FrameReport {
        recon_index: p.recon,
        truth_index: p.truth,
        t_s: recon.times[p.recon],
        truth_t_s: truth.times[p.truth],
        mse: frame_mse,
        psnr: finite_psnr(frame_mse),
        ssim: frame_ssim,
        delta_e00_mean: mean_delta_e00_srgb(&t.data, &r.data),
        patches: None,
        patches_delta_e00_mean: None,
        max_abs_log_error: None,
        mean_abs_log_error: None,
        luma_fit: None,
    };
    if opts.fit_luma {
        let (a, b) = fit::gain_offset(&yt, &yr);
        let fitted = fit::apply(&yr, (a, b));
        let fit_mse = mse(&yt, &fitted);
        report.luma_fit = Some(LumaFit {
            gain: a,
            offset: b,
            mse: fit_mse,
            psnr: finite_psnr(fit_mse),
            ssim: ssim(&yt, &fitted, t.width, t.height)
                .map_err(|e| Error::format(truth.frame_path(p.truth), format!("frame {}", p.truth), e.to_string()))?,
        });
    }
    if let Some(motion) = opts.checker {
        let patches = measure_patches(&t, &r, motion, truth.times[p.truth], opts.checker_margin);
        let measured: Vec<f64> = patches.iter().filter_map(|q| q.delta_e00).collect();
        report.patches_delta_e00_mean =
            (!measured.is_empty()).then(|| measured.iter().sum::<f64>() / measured.len() as f64);
        report.patches = Some(patches);
    }
    if opts.raw {
        let lt = truth.read_log(p.truth)?;
        let lr = recon.read_log(p.recon)?;
        let e = compare_log(&lt, &lr, &truth.log_path(p.truth), &recon.log_path(p.recon))?;
        report.max_abs_log_error = Some(e.max_abs);
        report.mean_abs_log_error = Some(e.mean_abs);
    }
    Ok(report)
}
