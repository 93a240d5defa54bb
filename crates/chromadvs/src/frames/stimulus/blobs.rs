//! `stimulus:blobs` (paper Fig. 2A, right): three colour blobs (red, green, blue) with Gaussian
//! edges, circling the frame centre over a dark grey background.
//!
//! Geometry is in units of the frame's shorter side `s = min(width, height)` so blobs stay round
//! in any aspect ratio.

use std::f64::consts::PI;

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

/// RGB in 0..=1 at pixel position (`px`, `py`) (in pixels, continuous) of a `width` × `height`
/// frame at time `t_s`: the background with the three blobs composited over it in order.
pub fn rgb(px: f64, py: f64, width: usize, height: usize, t_s: f64) -> [f64; 3] {
    let s = width.min(height) as f64;
    let mut out = [BACKGROUND; 3];
    for (k, colour) in COLOURS.iter().enumerate() {
        let (cx, cy) = centre(k, width, height, t_s);
        let d = ((px - cx).powi(2) + (py - cy).powi(2)).sqrt() / s;
        let a = opacity(d);
        for c in 0..3 {
            out[c] = out[c] * (1.0 - a) + colour[c] * a;
        }
    }
    out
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
}
