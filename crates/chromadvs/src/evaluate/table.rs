//! The human-readable form of an [`EvalReport`]: a header saying what was matched, optional
//! per-frame rows, the overall row, and with `--checker` the per-patch ΔE00 table.

use std::fmt::Write;

use super::report::EvalReport;

/// PSNR for the table: "inf" for an infinite one.
fn psnr_text(p: Option<f64>) -> String {
    p.map_or_else(|| "inf".to_string(), |v| format!("{v:.2}"))
}

fn opt_text(v: Option<f64>, decimals: usize) -> String {
    v.map_or_else(|| "-".to_string(), |v| format!("{v:.decimals$}"))
}

/// Renders the report as a text table; `per_frame` adds one row per matched frame.
pub fn render_table(r: &EvalReport, per_frame: bool) -> String {
    let o = &r.overall;
    let raw = o.max_abs_log_error.is_some();
    let checker = o.patches.is_some();
    let mut s = String::new();
    let _ = writeln!(s, "truth: {} ({} frames)", r.truth, o.truth_frames);
    let _ = writeln!(s, "recon: {} ({} frames)", r.recon, o.recon_frames);
    let _ = writeln!(
        s,
        "matched {} of {} reconstruction frames to a truth frame within {} ms ({} unmatched)",
        o.frames_matched,
        o.recon_frames,
        o.tolerance_s * 1e3,
        o.frames_unmatched
    );
    let _ = writeln!(
        s,
        "MSE, PSNR (dB, data range 1) and SSIM (EVREAL: Gaussian σ 1.5) on BT.601 luma; ΔE00 per pixel, Lab D65"
    );
    let _ = writeln!(s);
    let mut head = format!(
        "{:<8} {:>11} {:>11} {:>8} {:>8} {:>8}",
        "frame", "t (s)", "MSE", "PSNR", "SSIM", "ΔE00"
    );
    if checker {
        let _ = write!(head, " {:>9}", "patchΔE00");
    }
    if raw {
        let _ = write!(head, " {:>9} {:>9}", "max|ΔL|", "mean|ΔL|");
    }
    let _ = writeln!(s, "{head}");
    let row = |s: &mut String, label: &str, t: String, mse: f64, psnr, ssim: f64, de: f64, pde, mx, mn| {
        let _ = write!(
            s,
            "{label:<8} {t:>11} {mse:>11.6} {:>8} {ssim:>8.5} {de:>8.4}",
            psnr_text(psnr)
        );
        if checker {
            let _ = write!(s, " {:>9}", opt_text(pde, 4));
        }
        if raw {
            let _ = write!(s, " {:>9} {:>9}", opt_text(mx, 5), opt_text(mn, 5));
        }
        let _ = writeln!(s);
    };
    if per_frame {
        for f in &r.frames {
            row(
                &mut s,
                &f.recon_index.to_string(),
                format!("{:.6}", f.t_s),
                f.mse,
                f.psnr,
                f.ssim,
                f.delta_e00_mean,
                f.patches_delta_e00_mean,
                f.max_abs_log_error,
                f.mean_abs_log_error,
            );
        }
    }
    row(
        &mut s,
        "overall",
        String::new(),
        o.mse,
        o.psnr,
        o.ssim,
        o.delta_e00_mean,
        o.patches_delta_e00_mean,
        o.max_abs_log_error,
        o.mean_abs_log_error,
    );
    if let Some(f) = &o.luma_fit {
        let _ = writeln!(
            s,
            "after a per-frame gain/offset fit of luma (mean gain {:.4}, offset {:.4}): MSE {:.6}, PSNR {}, SSIM {:.5}",
            f.gain,
            f.offset,
            f.mse,
            psnr_text(f.psnr),
            f.ssim
        );
    }
    if let Some(patches) = &o.patches {
        let _ = writeln!(s);
        let _ = writeln!(s, "{:>2} {:<16} {:>8} {:>7}", "#", "patch", "ΔE00", "frames");
        for p in patches {
            let _ = writeln!(
                s,
                "{:>2} {:<16} {:>8} {:>7}",
                p.index,
                p.name,
                opt_text(p.delta_e00, 3),
                p.frames
            );
        }
        let _ = writeln!(s, "   {:<16} {:>8}", "mean", opt_text(o.patches_delta_e00_mean, 3));
    }
    s
}
