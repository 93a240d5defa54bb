//! `stimulus:blobs` (paper Fig. 2A, right): three colour blobs (red, green, blue) with Gaussian
//! edges, circling the frame centre over a dark grey background.
//!
//! Geometry is in units of the frame's shorter side `s = min(width, height)` so blobs stay round
//! in any aspect ratio.

use std::f64::consts::PI;
use std::sync::OnceLock;

/// Background grey level (fraction of full scale, all three channels).
pub const BACKGROUND: f64 = 0.25;
/// Blob colours, in drawing order (later blobs are drawn over earlier ones).
pub const COLOURS: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
/// Radius of each blob's solid core, in units of the shorter frame side.
pub const CORE_RADIUS: f64 = 0.12;
/// Standard deviation of the Gaussian edge outside the core, in units of the shorter side.
pub const EDGE_SIGMA: f64 = 0.04;
/// Radius of the circular trajectory of the blob centres, in units of the shorter side.
pub const ORBIT_RADIUS: f64 = 0.25;
/// Revolutions per second of the trajectory (counter-clockwise on screen).
pub const ORBIT_HZ: f64 = 1.0;

/// Centre of blob `k` (0 = red, 1 = green, 2 = blue) at time `t_s`, in pixels (x, y) for a
/// `width` × `height` frame. The three blobs are 120° apart on the same circle.
pub fn centre(k: usize, width: usize, height: usize, t_s: f64) -> (f64, f64) {
    let s = width.min(height) as f64;
    let phase = 2.0 * PI * (ORBIT_HZ * t_s + k as f64 / 3.0);
    (
        width as f64 / 2.0 + ORBIT_RADIUS * s * phase.cos(),
        height as f64 / 2.0 - ORBIT_RADIUS * s * phase.sin(),
    )
}

/// Opacity (0..=1) of a blob at distance `d` (in units of the shorter side) from its centre: 1 in
/// the core, then a Gaussian fall-off.
pub fn opacity(d: f64) -> f64 {
    if d <= CORE_RADIUS {
        1.0
    } else {
        let e = (d - CORE_RADIUS) / EDGE_SIGMA;
        (-0.5 * e * e).exp()
    }
}

/// Edge width, in σ, beyond which a blob is taken as fully transparent (its opacity there is below
/// e^(−40.5) ≈ 2.6·10⁻¹⁸, less than half an f64 step of any value it would change).
pub const EDGE_SIGMAS: f64 = 9.0;
/// Entries of the table of the Gaussian edge over 0..[`EDGE_SIGMAS`] σ.
const EDGE_TABLE: usize = 1 << 14;
/// Bound on the table's error: linear interpolation with step h errs by at most h²/8 · max|f''|,
/// and f(e) = e^(−e²/2) has |f''| ≤ 1 (at e = 0), so h = 9/16384 σ gives 3.8·10⁻⁸, below half an
/// f32 step of the values it blends (6·10⁻⁸ relative).
pub const EDGE_TABLE_ERROR: f64 = (EDGE_SIGMAS / EDGE_TABLE as f64) * (EDGE_SIGMAS / EDGE_TABLE as f64) / 8.0;

/// [`opacity`] from a table (linear interpolation between 16,385 samples of the Gaussian edge),
/// within [`EDGE_TABLE_ERROR`] of it: rendering needs 16 samples per pixel per blob, and `exp` for
/// each made the blobs 100 times slower to render than a PNG is to read.
pub fn opacity_fast(d: f64) -> f64 {
    if d <= CORE_RADIUS {
        return 1.0;
    }
    let e = (d - CORE_RADIUS) / EDGE_SIGMA;
    if e >= EDGE_SIGMAS {
        return 0.0;
    }
    static TABLE: OnceLock<Vec<f64>> = OnceLock::new();
    let t = TABLE.get_or_init(|| {
        (0..=EDGE_TABLE)
            .map(|i| {
                let e = i as f64 * EDGE_SIGMAS / EDGE_TABLE as f64;
                (-0.5 * e * e).exp()
            })
            .collect()
    });
    let x = e * (EDGE_TABLE as f64 / EDGE_SIGMAS);
    let i = x as usize;
    let f = x - i as f64;
    t[i] + f * (t[i + 1] - t[i])
}

/// The blobs at one instant: their centres, computed once for a whole frame.
#[derive(Clone, Copy, Debug)]
pub struct BlobFrame {
    centres: [(f64, f64); 3],
    /// The shorter frame side, pixels.
    side: f64,
}

impl BlobFrame {
    /// The blobs of a `width` × `height` frame at `t_s`.
    pub fn at(width: usize, height: usize, t_s: f64) -> BlobFrame {
        BlobFrame {
            centres: std::array::from_fn(|k| centre(k, width, height, t_s)),
            side: width.min(height) as f64,
        }
    }

    /// RGB at pixel position (`px`, `py`): see [`rgb`].
    #[inline]
    pub fn rgb(&self, px: f64, py: f64) -> [f64; 3] {
        let mut out = [BACKGROUND; 3];
        for (colour, &(cx, cy)) in COLOURS.iter().zip(&self.centres) {
            let d = ((px - cx) * (px - cx) + (py - cy) * (py - cy)).sqrt() / self.side;
            let a = opacity_fast(d);
            if a == 0.0 {
                continue;
            }
            for c in 0..3 {
                out[c] = out[c] * (1.0 - a) + colour[c] * a;
            }
        }
        out
    }
}

/// RGB in 0..=1 at pixel position (`px`, `py`) (in pixels, continuous) of a `width` × `height`
/// frame at time `t_s`: the background with the three blobs composited over it in order (the
/// edges from [`opacity_fast`]).
pub fn rgb(px: f64, py: f64, width: usize, height: usize, t_s: f64) -> [f64; 3] {
    BlobFrame::at(width, height, t_s).rgb(px, py)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cores_show_pure_colours() {
        for (k, colour) in COLOURS.iter().enumerate() {
            let (cx, cy) = centre(k, 64, 48, 0.3);
            let v = rgb(cx, cy, 64, 48, 0.3);
            for (a, b) in v.iter().zip(colour) {
                assert!((a - b).abs() < 1e-6, "blob {k}: {v:?}");
            }
        }
        // Frame corner is background.
        let v = rgb(0.5, 0.5, 64, 48, 0.0);
        assert!(v.iter().all(|&c| (c - BACKGROUND).abs() < 1e-3), "{v:?}");
    }

    /// The table follows the Gaussian edge within the interpolation bound h²/8 (3.8·10⁻⁸), and
    /// beyond 9 σ the edge is below 3·10⁻¹⁸.
    #[test]
    fn tabled_edge_follows_the_gaussian() {
        let mut worst: f64 = 0.0;
        for i in 0..200_000 {
            let d = CORE_RADIUS - 0.01 + i as f64 * 0.6 / 200_000.0;
            worst = worst.max((opacity_fast(d) - opacity(d)).abs());
        }
        assert!(worst <= EDGE_TABLE_ERROR * (1.0 + 1e-6), "{worst} > {EDGE_TABLE_ERROR}");
        const { assert!(EDGE_TABLE_ERROR < 4e-8) };
        assert!(opacity(CORE_RADIUS + EDGE_SIGMAS * EDGE_SIGMA) < 3e-18);
    }
}
