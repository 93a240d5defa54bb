//! Mean squared error and peak signal-to-noise ratio of two equally sized planes.
//!
//! PSNR uses a data range (peak) of 1.0, the full scale of the frames:
//! `PSNR = 10 · log10(1 / MSE)` dB, infinite when the planes are equal (MSE = 0). This is
//! `skimage.metrics.peak_signal_noise_ratio(..., data_range=1.0)`; MSE is
//! `skimage.metrics.mean_squared_error`, the plain mean over all samples.

/// Mean of the squared differences of `a` and `b` (equal lengths); 0 for empty planes.
pub fn mse(a: &[f64], b: &[f64]) -> f64 {
    debug_assert_eq!(a.len(), b.len());
    if a.is_empty() {
        return 0.0;
    }
    let sum: f64 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum();
    sum / a.len() as f64
}

/// PSNR in dB for data range 1.0 from an MSE: `10 · log10(1 / mse)`, `f64::INFINITY` for 0.
pub fn psnr_from_mse(mse: f64) -> f64 {
    if mse <= 0.0 {
        f64::INFINITY
    } else {
        -10.0 * mse.log10()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_values() {
        let a = [0.0, 0.5, 1.0, 0.25];
        let b = [0.1, 0.4, 0.9, 0.35];
        // Every difference is ±0.1, so MSE = 0.01 and PSNR = 20 dB.
        assert!((mse(&a, &b) - 0.01).abs() < 1e-15);
        assert!((psnr_from_mse(mse(&a, &b)) - 20.0).abs() < 1e-9);
        assert_eq!(mse(&a, &a), 0.0);
        assert_eq!(psnr_from_mse(0.0), f64::INFINITY);
        // A difference of one 8-bit step everywhere: 20 · log10(255) = 48.1308 dB.
        let c: Vec<f64> = a.iter().map(|v| v + 1.0 / 255.0).collect();
        assert!((psnr_from_mse(mse(&a, &c)) - 48.130803608679).abs() < 1e-9);
    }
}
