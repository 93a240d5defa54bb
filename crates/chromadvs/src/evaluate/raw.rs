//! `--raw`: the reconstructed mosaic log brightness L = ln(I + ε) (`log/NNNNNN.npy`, before
//! demosaicing and colour balance) against the simulator's true L: the largest and the mean
//! absolute difference over all pixels, in log units (the units of the thresholds θ, so an error
//! of one θ is one event's worth of brightness).

use std::path::Path;

use super::folder::LogPlane;
use crate::error::{Error, Result};

/// Absolute log-brightness errors of one frame, log units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LogError {
    /// max |L_recon − L_truth| over the pixels.
    pub max_abs: f64,
    /// mean |L_recon − L_truth| over the pixels.
    pub mean_abs: f64,
}

/// Compares two log planes of the same shape. Errors name the file on a shape mismatch or a
/// non-finite value (a NaN or infinity in a reconstruction is a bug to see, not to average).
pub fn compare_log(truth: &LogPlane, recon: &LogPlane, truth_path: &Path, recon_path: &Path) -> Result<LogError> {
    if (truth.width, truth.height) != (recon.width, recon.height) {
        return Err(Error::format(
            recon_path,
            "shape",
            format!(
                "{}x{} log plane, but the truth {} is {}x{}",
                recon.width,
                recon.height,
                truth_path.display(),
                truth.width,
                truth.height
            ),
        ));
    }
    let mut max_abs = 0.0f64;
    let mut sum = 0.0f64;
    for (i, (&t, &r)) in truth.data.iter().zip(&recon.data).enumerate() {
        if !r.is_finite() || !t.is_finite() {
            let (path, v) = if r.is_finite() {
                (truth_path, t)
            } else {
                (recon_path, r)
            };
            return Err(Error::format(
                path,
                format!("pixel (x {}, y {})", i % truth.width.max(1), i / truth.width.max(1)),
                format!("log brightness {v} is not finite"),
            ));
        }
        let d = (r as f64 - t as f64).abs();
        max_abs = max_abs.max(d);
        sum += d;
    }
    let n = truth.data.len().max(1) as f64;
    Ok(LogError {
        max_abs,
        mean_abs: sum / n,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plane(w: usize, h: usize, f: impl Fn(usize) -> f32) -> LogPlane {
        LogPlane {
            width: w,
            height: h,
            data: (0..w * h).map(f).collect(),
        }
    }

    #[test]
    fn known_errors() {
        let t = plane(4, 2, |i| -3.0 + 0.1 * i as f32);
        assert_eq!(
            compare_log(&t, &t, Path::new("a"), Path::new("b")).unwrap().max_abs,
            0.0
        );
        // Pixel 0 off by 0.5, pixel 3 by −0.25: max 0.5, mean 0.75 / 8.
        let mut r = t.clone();
        r.data[0] += 0.5;
        r.data[3] -= 0.25;
        let e = compare_log(&t, &r, Path::new("a"), Path::new("b")).unwrap();
        assert!(
            (e.max_abs - 0.5).abs() < 1e-6 && (e.mean_abs - 0.75 / 8.0).abs() < 1e-6,
            "{e:?}"
        );
    }

    #[test]
    fn shape_and_nan_errors() {
        let t = plane(4, 2, |_| 0.0);
        let e = compare_log(&t, &plane(2, 4, |_| 0.0), Path::new("t.npy"), Path::new("r.npy")).unwrap_err();
        assert!(e.to_string().contains("r.npy") && e.to_string().contains("4x2"), "{e}");
        let e = compare_log(
            &t,
            &plane(4, 2, |i| if i == 5 { f32::NAN } else { 0.0 }),
            Path::new("t"),
            Path::new("r.npy"),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("r.npy") && e.contains("x 1, y 1"), "{e}");
    }
}
