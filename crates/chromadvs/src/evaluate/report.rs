//! The results of `chromadvs eval`, per frame and overall, as serde structs (the `--json` output).
//!
//! JSON layout: `{"truth": DIR, "recon": DIR, "overall": {...}, "frames": [{...}, ...]}`. Both the
//! overall object and each frame carry `mse`, `psnr`, `ssim` and `delta_e00_mean`; with `--checker`
//! also `patches` (24 entries in chart order) and `patches_delta_e00_mean`; with `--raw`
//! `max_abs_log_error` and `mean_abs_log_error`; with `--fit-luma` `luma_fit` (`gain`, `offset`,
//! `mse`, `psnr`, `ssim`). Keys of options not asked for are absent.
//!
//! Units and definitions:
//! - `mse`, `psnr`, `ssim`: on the BT.601 luma of the sRGB frames, 0..=1 (EVREAL's grey frames).
//!   `psnr` is in dB for a data range of 1.0 and is `null` when it is infinite (MSE = 0).
//! - `delta_e00_mean`: mean over the pixels of the per-pixel CIEDE2000 (CIELAB relative to D65).
//! - `*_log_error`: log units of L = ln(I + ε).
//!
//! Overall values: `mse`, `ssim`, `delta_e00_mean`, `patches_delta_e00_mean` and
//! `mean_abs_log_error` are means over the matched frames (EVREAL averages its scores per frame);
//! `max_abs_log_error` is the largest over the frames; `psnr` is that of the overall `mse`
//! (`10 · log10(1 / mse)`), so that one perfect frame (often the first, when the reconstruction
//! starts from the true frame) does not make it infinite. A patch's overall `delta_e00` is its mean
//! over the frames in which it could be measured.

use serde::{Deserialize, Serialize};

use super::mse::psnr_from_mse;

/// One ColorChecker patch in one frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PatchReport {
    /// Patch number, 1 ("dark skin") to 24 ("black 2"), row by row.
    pub index: usize,
    /// Patch name.
    pub name: String,
    /// CIEDE2000 of the truth and reconstruction patch means; null when the patch has no pixels.
    pub delta_e00: Option<f64>,
    /// CIELAB (D65) of the truth patch mean.
    pub truth_lab: Option<[f64; 3]>,
    /// CIELAB (D65) of the reconstruction patch mean.
    pub recon_lab: Option<[f64; 3]>,
    /// Pixels averaged.
    pub pixels: usize,
}

/// One ColorChecker patch over all matched frames.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PatchSummary {
    /// Patch number, 1 to 24.
    pub index: usize,
    /// Patch name.
    pub name: String,
    /// Mean ΔE00 over the frames where the patch was measured; null if it never was.
    pub delta_e00: Option<f64>,
    /// Frames in which the patch was measured.
    pub frames: usize,
}

/// With `--fit-luma`: the luma metrics after the least-squares gain and offset ([`super::fit`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LumaFit {
    /// The gain a (per frame; overall: the mean over the frames).
    pub gain: f64,
    /// The offset b (per frame; overall: the mean over the frames).
    pub offset: f64,
    /// MSE of the fitted luma (overall: the mean over the frames).
    pub mse: f64,
    /// PSNR of that MSE, dB; null when infinite.
    pub psnr: Option<f64>,
    /// SSIM of the fitted luma (overall: the mean over the frames).
    pub ssim: f64,
}

/// The metrics of one matched frame pair.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrameReport {
    /// Reconstruction frame index (line of its `timestamps.txt`, from 0).
    pub recon_index: usize,
    /// Truth frame index it was matched with.
    pub truth_index: usize,
    /// Reconstruction frame time, seconds.
    pub t_s: f64,
    /// Truth frame time, seconds.
    pub truth_t_s: f64,
    /// Mean squared error of the luma planes.
    pub mse: f64,
    /// PSNR of the luma planes, dB (data range 1.0); null when infinite.
    pub psnr: Option<f64>,
    /// SSIM of the luma planes (EVREAL's settings).
    pub ssim: f64,
    /// Mean per-pixel CIEDE2000.
    pub delta_e00_mean: f64,
    /// With `--checker`: the 24 patches.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub patches: Option<Vec<PatchReport>>,
    /// With `--checker`: mean ΔE00 of the measured patches; null if none could be measured.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub patches_delta_e00_mean: Option<f64>,
    /// With `--raw`: max |ΔL|, log units.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_abs_log_error: Option<f64>,
    /// With `--raw`: mean |ΔL|, log units.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mean_abs_log_error: Option<f64>,
    /// With `--fit-luma`: the luma metrics after this frame's gain and offset fit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub luma_fit: Option<LumaFit>,
}

/// The metrics over all matched frames.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OverallReport {
    /// Frames in the truth folder.
    pub truth_frames: usize,
    /// Frames in the reconstruction folder.
    pub recon_frames: usize,
    /// Reconstruction frames matched with a truth frame (the frames scored).
    pub frames_matched: usize,
    /// Reconstruction frames not scored: no truth frame within the tolerance, or their truth frame
    /// went to a nearer reconstruction frame (matching is one to one).
    pub frames_unmatched: usize,
    /// Matching tolerance, seconds.
    pub tolerance_s: f64,
    /// Mean of the frames' MSE.
    pub mse: f64,
    /// PSNR of the overall MSE, dB; null when infinite.
    pub psnr: Option<f64>,
    /// Mean of the frames' SSIM.
    pub ssim: f64,
    /// Mean of the frames' mean ΔE00.
    pub delta_e00_mean: f64,
    /// With `--checker`: each patch's mean ΔE00.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub patches: Option<Vec<PatchSummary>>,
    /// With `--checker`: mean over the frames of their `patches_delta_e00_mean`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub patches_delta_e00_mean: Option<f64>,
    /// With `--raw`: the largest max |ΔL| of the frames, log units.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_abs_log_error: Option<f64>,
    /// With `--raw`: mean of the frames' mean |ΔL|, log units.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mean_abs_log_error: Option<f64>,
    /// With `--fit-luma`: means over the frames of their fitted metrics (PSNR: that of the mean
    /// fitted MSE).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub luma_fit: Option<LumaFit>,
}

/// The whole result of an evaluation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalReport {
    /// Truth folder, as given.
    pub truth: String,
    /// Reconstruction folder, as given.
    pub recon: String,
    /// Over all matched frames.
    pub overall: OverallReport,
    /// Each matched frame, in reconstruction order.
    pub frames: Vec<FrameReport>,
}

/// PSNR as reported: None stands for +∞.
pub fn finite_psnr(mse: f64) -> Option<f64> {
    let p = psnr_from_mse(mse);
    p.is_finite().then_some(p)
}

/// Mean of the values, None for none.
fn mean(values: impl Iterator<Item = f64>) -> Option<f64> {
    let (s, n) = values.fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    (n > 0).then(|| s / n as f64)
}

impl OverallReport {
    /// Aggregates the frame reports (see the module documentation for the definitions).
    /// `frames` must not be empty.
    pub fn from_frames(
        frames: &[FrameReport],
        truth_frames: usize,
        recon_frames: usize,
        tolerance_s: f64,
    ) -> OverallReport {
        let mse = mean(frames.iter().map(|f| f.mse)).unwrap_or(0.0);
        let checker = frames.first().is_some_and(|f| f.patches.is_some());
        let raw = frames.first().is_some_and(|f| f.max_abs_log_error.is_some());
        let fits: Vec<&LumaFit> = frames.iter().filter_map(|f| f.luma_fit.as_ref()).collect();
        let luma_fit = (!fits.is_empty()).then(|| {
            let m = |g: fn(&LumaFit) -> f64| mean(fits.iter().map(|f| g(f))).unwrap_or(0.0);
            let mse = m(|f| f.mse);
            LumaFit {
                gain: m(|f| f.gain),
                offset: m(|f| f.offset),
                mse,
                psnr: finite_psnr(mse),
                ssim: m(|f| f.ssim),
            }
        });
        let patches = checker.then(|| {
            (0..24)
                .map(|i| {
                    let list = || frames.iter().filter_map(|f| f.patches.as_ref()?.get(i)?.delta_e00);
                    let first = frames.iter().find_map(|f| f.patches.as_ref()?.get(i));
                    PatchSummary {
                        index: i + 1,
                        name: first.map(|p| p.name.clone()).unwrap_or_default(),
                        delta_e00: mean(list()),
                        frames: list().count(),
                    }
                })
                .collect()
        });
        OverallReport {
            truth_frames,
            recon_frames,
            frames_matched: frames.len(),
            frames_unmatched: recon_frames.saturating_sub(frames.len()),
            tolerance_s,
            mse,
            psnr: finite_psnr(mse),
            ssim: mean(frames.iter().map(|f| f.ssim)).unwrap_or(0.0),
            delta_e00_mean: mean(frames.iter().map(|f| f.delta_e00_mean)).unwrap_or(0.0),
            patches,
            patches_delta_e00_mean: if checker {
                mean(frames.iter().filter_map(|f| f.patches_delta_e00_mean))
            } else {
                None
            },
            max_abs_log_error: raw.then(|| frames.iter().filter_map(|f| f.max_abs_log_error).fold(0.0, f64::max)),
            mean_abs_log_error: if raw {
                mean(frames.iter().filter_map(|f| f.mean_abs_log_error))
            } else {
                None
            },
            luma_fit,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(mse: f64, ssim: f64) -> FrameReport {
        FrameReport {
            recon_index: 0,
            truth_index: 0,
            t_s: 0.0,
            truth_t_s: 0.0,
            mse,
            psnr: finite_psnr(mse),
            ssim,
            delta_e00_mean: 2.0 * mse,
            patches: None,
            patches_delta_e00_mean: None,
            max_abs_log_error: Some(mse),
            mean_abs_log_error: Some(mse / 2.0),
            luma_fit: None,
        }
    }

    #[test]
    fn aggregation_and_json_keys() {
        let frames = [frame(0.0, 1.0), frame(0.02, 0.8)];
        let o = OverallReport::from_frames(&frames, 10, 3, 1e-3);
        assert_eq!((o.frames_matched, o.frames_unmatched), (2, 1));
        assert!((o.mse - 0.01).abs() < 1e-15);
        assert!((o.psnr.unwrap() - 20.0).abs() < 1e-9);
        assert!((o.ssim - 0.9).abs() < 1e-15);
        assert_eq!(o.max_abs_log_error, Some(0.02));
        assert_eq!(o.mean_abs_log_error, Some(0.005));
        assert!(o.patches.is_none());
        let r = EvalReport {
            truth: "t".into(),
            recon: "r".into(),
            overall: o,
            frames: frames.to_vec(),
        };
        let v: serde_json::Value = serde_json::to_value(&r).unwrap();
        for key in [
            "mse",
            "psnr",
            "ssim",
            "delta_e00_mean",
            "max_abs_log_error",
            "mean_abs_log_error",
        ] {
            assert!(
                v["overall"].get(key).is_some() && v["frames"][0].get(key).is_some(),
                "{key}"
            );
        }
        assert!(v["frames"][0]["psnr"].is_null(), "an infinite PSNR is null");
        assert!(v["overall"].get("patches").is_none());
        let back: EvalReport = serde_json::from_value(v).unwrap();
        assert_eq!(back, r);
    }
}
