//! `--fit-luma`: the luma metrics again after a per-frame gain and offset fit of the reconstruction's
//! luma to the truth's, for methods whose output is known only up to an affine map of intensity
//! (learned networks, events-only reconstructions from a guessed start).
//!
//! For each frame pair the gain a and offset b minimise Σ (a · r + b − t)² over the pixels (ordinary
//! least squares of truth luma t on reconstruction luma r): a = cov(r, t) / var(r), b = mean(t) −
//! a · mean(r); a constant reconstruction gets a = 0, b = mean(t). The fitted plane a · r + b is not
//! clipped, so the fit is exactly the least-squares one; MSE, PSNR and SSIM are then computed on it
//! with the same definitions and settings as the raw metrics. Colour (ΔE00) is not refitted.

/// The least-squares gain and offset mapping `recon` onto `truth` (equal lengths).
pub fn gain_offset(truth: &[f64], recon: &[f64]) -> (f64, f64) {
    debug_assert_eq!(truth.len(), recon.len());
    let n = truth.len().max(1) as f64;
    let mr = recon.iter().sum::<f64>() / n;
    let mt = truth.iter().sum::<f64>() / n;
    let (mut srr, mut srt) = (0.0, 0.0);
    for (&t, &r) in truth.iter().zip(recon) {
        srr += (r - mr) * (r - mr);
        srt += (r - mr) * (t - mt);
    }
    // Below this the reconstruction is flat to rounding: no gain can be fitted.
    if srr <= 1e-12 * n {
        return (0.0, mt);
    }
    let a = srt / srr;
    (a, mt - a * mr)
}

/// `recon` mapped by `a · r + b`.
pub fn apply(recon: &[f64], (a, b): (f64, f64)) -> Vec<f64> {
    recon.iter().map(|&r| a * r + b).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_affine_copy_is_fitted_exactly() {
        let truth: Vec<f64> = (0..100).map(|k| (k as f64 * 0.37).sin() * 0.4 + 0.5).collect();
        // recon = (truth − 0.1) / 3: the fit must recover a = 3, b = 0.1 and the truth itself.
        let recon: Vec<f64> = truth.iter().map(|t| (t - 0.1) / 3.0).collect();
        let (a, b) = gain_offset(&truth, &recon);
        assert!((a - 3.0).abs() < 1e-12 && (b - 0.1).abs() < 1e-12, "{a} {b}");
        let fitted = apply(&recon, (a, b));
        assert!(fitted.iter().zip(&truth).all(|(f, t)| (f - t).abs() < 1e-12));
    }

    #[test]
    fn the_fit_minimises_the_squared_error() {
        let truth = [0.1, 0.4, 0.35, 0.9, 0.6];
        let recon = [0.2, 0.1, 0.5, 0.7, 0.3];
        let (a, b) = gain_offset(&truth, &recon);
        let err = |a: f64, b: f64| -> f64 { truth.iter().zip(&recon).map(|(t, r)| (a * r + b - t).powi(2)).sum() };
        let best = err(a, b);
        for (da, db) in [(1e-3, 0.0), (-1e-3, 0.0), (0.0, 1e-3), (0.0, -1e-3)] {
            assert!(err(a + da, b + db) > best);
        }
        // A flat reconstruction: the truth's mean.
        let (a, b) = gain_offset(&truth, &[0.3; 5]);
        assert!(a == 0.0 && (b - 0.47).abs() < 1e-15, "{a} {b}");
    }
}
