//! The per-pixel complementary filter of Scheerlinck, Barnes and Mahony ("Continuous-time intensity
//! estimation using event cameras", ACCV 2018), run on the colour mosaic: each pixel fuses its events
//! (the high-pass part) with an anchor frame (the low-pass part), so errors from noise, threshold
//! mismatch and lost events are forgotten at the cutoff rate instead of accumulating.
//!
//! Per pixel, with anchor L_A and α = 2π f_c (`--cutoff-hz`):
//!
//! * between events, L relaxes towards the anchor: L(t) = L_A + (L(t₀) − L_A) · e^{−α (t − t₀)};
//! * an event adds its step: L ← L + θ_ON (ON) or L − θ_OFF (OFF).
//!
//! The anchor ([`Anchor`], `--anchor`): by default the spatial median of the estimate itself
//! (refreshed at every frame), so no frame is needed and a pixel whose events went wrong relaxes back
//! to its neighbours; or the initial frame, Scheerlinck's pure-event high-pass filter; or, with
//! `--init aps`, every APS frame of the file from the middle of its exposure, Scheerlinck's
//! complementary filter proper. With f_c = 0 the filter is the naive integrator. The state is three
//! numbers per pixel; each event costs one exponential.

use super::model::ReconSensor;
use super::simd::multiversion;
use super::thresholds::Thresholds;
use crate::error::{Error, Result};
use crate::event::EventBatch;
use crate::simulate::fastmath;
use rayon::prelude::*;
use std::ops::Range;

/// Default cutoff frequency f_c, Hz.
pub const DEFAULT_CUTOFF_HZ: f64 = 0.5;

/// What the filter relaxes towards (`--anchor`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Anchor {
    /// The spatial median of the current estimate over each pixel's 3 × 3 same-channel
    /// neighbourhood, refreshed every frame: isolated errors (noise events, a mismatched pixel's
    /// drift) are forgotten while structure shared by neighbours stays. No frame needed.
    Median,
    /// The initial frame (`--init`): Scheerlinck's high-pass filter, which forgets everything, the
    /// scene's static content included, that the events since the start do not renew.
    Init,
    /// The file's APS frames, each from the middle of its exposure: Scheerlinck's complementary
    /// filter proper (needs `--init aps`).
    Frames,
}

impl Anchor {
    /// Parses `median`, `init` or `frames`.
    pub fn parse(s: &str) -> Result<Anchor> {
        match s.trim().to_ascii_lowercase().as_str() {
            "median" => Ok(Anchor::Median),
            "init" => Ok(Anchor::Init),
            "frames" | "aps" => Ok(Anchor::Frames),
            _ => Err(Error::param("--anchor", format!("'{s}' (use median, init or frames)"))),
        }
    }

    /// The name as written on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Anchor::Median => "median",
            Anchor::Init => "init",
            Anchor::Frames => "frames",
        }
    }
}

multiversion! {
    /// o = L_A + (L − L_A) · e^{−α (t − t_last)} elementwise: each pixel relaxed to time `t_us`.
    fn relax_row(log: &[f32], t_last: &[i64], anchor: &[f32], t_us: i64, a: f32, o: &mut [f32]) {
        for (((o, &l), &tl), &la) in o.iter_mut().zip(log).zip(t_last).zip(anchor) {
            let dt = (t_us - tl).max(0) as f32;
            *o = la + (l - la) * fastmath::exp(-a * dt);
        }
    }
}

/// Median of 9 values by a 19-exchange sorting network (Paeth).
#[inline(always)]
fn median9(mut p: [f32; 9]) -> f32 {
    let mut s = |a: usize, b: usize| {
        if p[a] > p[b] {
            p.swap(a, b);
        }
    };
    s(1, 2);
    s(4, 5);
    s(7, 8);
    s(0, 1);
    s(3, 4);
    s(6, 7);
    s(1, 2);
    s(4, 5);
    s(7, 8);
    s(0, 3);
    s(5, 8);
    s(4, 7);
    s(3, 6);
    s(1, 4);
    s(2, 5);
    s(4, 7);
    s(4, 2);
    s(6, 4);
    s(4, 2);
    p[4]
}

/// The median of each pixel's 3 × 3 neighbourhood of samples `tile` apart (its own CFA channel), with
/// the neighbourhood mirrored at the borders.
pub fn median3x3(src: &[f32], w: usize, h: usize, tile: (usize, usize), out: &mut [f32]) {
    let (tw, th) = tile;
    out.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        // Rows of the same channel above and below, mirrored inside the frame.
        let up = if y >= th {
            y - th
        } else if y + th < h {
            y + th
        } else {
            y
        };
        let down = if y + th < h {
            y + th
        } else if y >= th {
            y - th
        } else {
            y
        };
        let rows = [
            &src[up * w..(up + 1) * w],
            &src[y * w..(y + 1) * w],
            &src[down * w..(down + 1) * w],
        ];
        for (x, o) in row.iter_mut().enumerate() {
            let left = if x >= tw {
                x - tw
            } else if x + tw < w {
                x + tw
            } else {
                x
            };
            let right = if x + tw < w {
                x + tw
            } else if x >= tw {
                x - tw
            } else {
                x
            };
            let mut v = [0.0f32; 9];
            for (r, line) in rows.iter().enumerate() {
                v[3 * r] = line[left];
                v[3 * r + 1] = line[x];
                v[3 * r + 2] = line[right];
            }
            *o = median9(v);
        }
    });
}

/// The filter's per-pixel state.
#[derive(Clone, Debug)]
pub struct Complementary {
    width: usize,
    /// L at each pixel's last update, log units.
    log: Vec<f32>,
    /// Time of each pixel's last update, µs.
    t_last: Vec<i64>,
    /// The anchor L_A.
    anchor: Vec<f32>,
    thresholds: Thresholds,
    /// α in 1/µs.
    alpha_per_us: f32,
    out: Vec<f32>,
    anchor_kind: Anchor,
    tile: (usize, usize),
    height: usize,
}

impl Complementary {
    /// A filter starting at `init` (also the first anchor) at time `t0_us`, with cutoff `cutoff_hz`
    /// and the given kind of anchor.
    pub fn new(
        model: &ReconSensor,
        init: Vec<f32>,
        thresholds: Thresholds,
        cutoff_hz: f64,
        anchor: Anchor,
        t0_us: i64,
    ) -> Complementary {
        let n = model.pixels();
        Complementary {
            width: model.width,
            log: init.clone(),
            t_last: vec![t0_us; n],
            anchor: init,
            thresholds,
            alpha_per_us: (std::f64::consts::TAU * cutoff_hz * 1e-6) as f32,
            out: vec![0.0; n],
            anchor_kind: anchor,
            tile: (model.cfa.tile_width(), model.cfa.tile_height()),
            height: model.height,
        }
    }

    /// Applies events `range` of `batch`.
    #[inline]
    pub fn events(&mut self, batch: &EventBatch, range: Range<usize>) {
        let w = self.width;
        let a = self.alpha_per_us;
        let (on, off) = (&self.thresholds.on, &self.thresholds.off);
        let (ts, xs, ys, ps) = (
            &batch.t[range.clone()],
            &batch.x[range.clone()],
            &batch.y[range.clone()],
            &batch.p[range],
        );
        for (((&t, &x), &y), &p) in ts.iter().zip(xs).zip(ys).zip(ps) {
            let k = y as usize * w + x as usize;
            if k >= self.log.len() {
                continue;
            }
            let dt = (t - self.t_last[k]).max(0) as f32;
            let decay = fastmath::exp(-a * dt);
            let la = self.anchor[k];
            let step = if p { on[k] } else { -off[k] };
            self.log[k] = la + (self.log[k] - la) * decay + step;
            self.t_last[k] = t;
        }
    }

    /// L of every pixel at `t_us` (every event before it applied).
    pub fn frame(&mut self, t_us: i64) -> &[f32] {
        let a = self.alpha_per_us;
        let w = self.width;
        let (log, t_last, anchor) = (&self.log, &self.t_last, &self.anchor);
        self.out.par_chunks_mut(w * 16).enumerate().for_each(|(c, o)| {
            let r = c * w * 16..c * w * 16 + o.len();
            relax_row(&log[r.clone()], &t_last[r.clone()], &anchor[r], t_us, a, o);
        });
        if self.anchor_kind == Anchor::Median {
            // Bring every pixel to t with the old anchor, then anchor it to the median of its 3 × 3
            // same-channel neighbourhood (samples one CFA tile apart).
            self.log.copy_from_slice(&self.out);
            self.t_last.iter_mut().for_each(|t| *t = (*t).max(t_us));
            median3x3(&self.out, self.width, self.height, self.tile, &mut self.anchor);
        }
        &self.out
    }

    /// Makes `anchor` the new anchor from `t_us` on (every pixel first relaxes to `t_us` towards the
    /// old one).
    pub fn set_anchor(&mut self, anchor: &[f32], t_us: i64) {
        let a = self.alpha_per_us;
        for k in 0..self.log.len() {
            let dt = (t_us - self.t_last[k]).max(0) as f32;
            let la = self.anchor[k];
            self.log[k] = la + (self.log[k] - la) * fastmath::exp(-a * dt);
            self.t_last[k] = self.t_last[k].max(t_us);
        }
        self.anchor.copy_from_slice(anchor);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::event::{Event, Polarity};
    use crate::sensor::presets::preset;

    fn setup(cutoff: f64) -> (ReconSensor, Complementary) {
        let m = ReconSensor::from_sensor(&preset("mono").unwrap().with_size(2, 1), 1e-3);
        let th = Thresholds::nominal(&m);
        let c = Complementary::new(&m, vec![0.0; 2], th, cutoff, Anchor::Init, 0);
        (m, c)
    }

    fn on_at(t: i64) -> EventBatch {
        [Event {
            t,
            x: 0,
            y: 0,
            p: Polarity::On,
        }]
        .into_iter()
        .collect()
    }

    #[test]
    fn an_event_decays_with_the_cutoff_time_constant() {
        let fc = 2.0;
        let (_, mut c) = setup(fc);
        c.events(&on_at(0), 0..1);
        // After one time constant 1/(2π f_c) the step has decayed to 1/e.
        let tau_us = (1e6 / (std::f64::consts::TAU * fc)).round() as i64;
        let l = c.frame(tau_us)[0];
        assert!((l as f64 - 0.2 / std::f64::consts::E).abs() < 1e-4, "{l}");
        assert_eq!(c.frame(tau_us)[1], 0.0);
    }

    #[test]
    fn zero_cutoff_is_the_naive_integrator() {
        let (_, mut c) = setup(0.0);
        c.events(&on_at(5), 0..1);
        c.events(&on_at(1_000_000), 0..1);
        assert!((c.frame(5_000_000)[0] - 0.4).abs() < 1e-6);
    }

    #[test]
    fn median_of_nine_matches_sorting() {
        let mut x = 12345u32;
        for _ in 0..200 {
            let v: [f32; 9] = std::array::from_fn(|_| {
                x = x.wrapping_mul(1_103_515_245).wrapping_add(12345);
                (x >> 16) as f32
            });
            let mut s = v;
            s.sort_by(|a, b| a.total_cmp(b));
            assert_eq!(median9(v), s[4]);
        }
    }

    #[test]
    fn the_median_anchor_forgets_an_isolated_error_but_keeps_an_edge() {
        let s = preset("davis346-color").unwrap().with_size(12, 12);
        let m = ReconSensor::from_sensor(&s, 1e-3);
        // An edge at x = 6 and one pixel off by a whole threshold.
        let mut init: Vec<f32> = (0..144).map(|k| if k % 12 >= 6 { -1.0 } else { 0.0 }).collect();
        init[4 * 12 + 2] += 0.2;
        let mut c = Complementary::new(&m, init, Thresholds::nominal(&m), 2.0, Anchor::Median, 0);
        c.frame(0);
        let f = c.frame(5_000_000).to_vec();
        assert!(f[4 * 12 + 2].abs() < 1e-3, "outlier kept: {}", f[4 * 12 + 2]);
        assert!(
            (f[4 * 12 + 5]).abs() < 1e-6 && (f[4 * 12 + 6] + 1.0).abs() < 1e-6,
            "edge moved"
        );
    }

    #[test]
    fn a_new_anchor_pulls_towards_it() {
        let (_, mut c) = setup(1.0);
        c.set_anchor(&[1.0, -1.0], 0);
        // Long after, every pixel sits at the anchor.
        let f = c.frame(60_000_000);
        assert!((f[0] - 1.0).abs() < 1e-5 && (f[1] + 1.0).abs() < 1e-5);
    }
}
