//! The network's input: the events of one output frame as a voxel grid per CFA channel.
//!
//! The mosaic is split 2 × 2 (space to depth) into four half-resolution planes in a fixed channel
//! order, R, G, B, X, where X is the tile's second G (Bayer) or its W pixel (RGBW); so plane `c` at
//! half-resolution pixel (u, v) holds the one pixel of channel c in the tile at (2u, 2v). Each plane
//! has [`BINS`] time bins over the frame's window [t₀, t₁] with E2VID's bilinear weights: an event at
//! time t, τ = (t − t₀)/(t₁ − t₀) · (B − 1), adds (1 − frac τ) of its value to bin ⌊τ⌋ and frac τ to
//! the next. An event's value is its brightness step in log units, +θ_ON or −θ_OFF of its channel
//! (the nominal thresholds the reconstruction knows), so a bin sums log-brightness change and the
//! same scene gives the same input whatever the thresholds. One more plane is constant: 1 for an
//! RGBW sensor (X is W), 0 for Bayer.
//!
//! The half-resolution planes are padded with zeros to a multiple of [`PAD`] on each side, the size
//! the network's two stride-2 levels need; the output is cropped back.
//!
//! Layout of the tensor: (1, [`INPUT_CHANNELS`], rows, cols), channel `c · BINS + b` for plane c and
//! bin b, then the flag plane, row-major.

use crate::error::{Error, Result};
use crate::event::EventBatch;
use crate::reconstruct::model::ReconSensor;
use crate::sensor::Channel;
use std::ops::Range;

/// Time bins per frame window.
pub const BINS: usize = 5;
/// CFA planes (R, G, B, X).
pub const PLANES: usize = 4;
/// Input channels: every plane's bins and the RGBW flag plane.
pub const INPUT_CHANNELS: usize = PLANES * BINS + 1;
/// The half-resolution size is padded to a multiple of this.
pub const PAD: usize = 4;
/// Bound on one voxel's value, log units: a hot pixel firing every few microseconds cannot push the
/// network outside the range it was trained on.
pub const VOXEL_LIMIT: f32 = 10.0;

/// How the 2 × 2 CFA tile maps onto the network's planes.
#[derive(Clone, Debug, PartialEq)]
pub struct PlaneLayout {
    /// Plane (0 R, 1 G, 2 B, 3 X) of tile position `x % 2 + 2 · (y % 2)`.
    pub plane_of: [usize; 4],
    /// Tile position of each plane (the inverse of `plane_of`).
    pub position_of: [usize; 4],
    /// True when X is a W pixel.
    pub rgbw: bool,
}

impl PlaneLayout {
    /// The layout of a 2 × 2 tile holding R, G, B and a second G or a W; an error for any other CFA.
    pub fn new(model: &ReconSensor) -> Result<PlaneLayout> {
        let cfa = &model.cfa;
        let bad = || {
            Error::param(
                "--method learned",
                format!("needs a 2x2 CFA with R, G, B and a second G (Bayer) or W (RGBW); the sensor's CFA is {cfa}"),
            )
        };
        if cfa.tile_width() != 2 || cfa.tile_height() != 2 {
            return Err(bad());
        }
        let chans: Vec<Channel> = (0..4).map(|p| cfa.channel_at(p % 2, p / 2)).collect();
        let count = |c: Channel| chans.iter().filter(|&&x| x == c).count();
        let rgbw = count(Channel::W) == 1;
        let bayer = count(Channel::G) == 2;
        if count(Channel::R) != 1 || count(Channel::B) != 1 || !(rgbw || bayer) {
            return Err(bad());
        }
        let mut plane_of = [0usize; 4];
        let mut seen_g = false;
        for (p, &c) in chans.iter().enumerate() {
            plane_of[p] = match c {
                Channel::R => 0,
                Channel::B => 2,
                Channel::W => 3,
                Channel::G if !seen_g => {
                    seen_g = true;
                    1
                }
                Channel::G => 3,
            };
        }
        let mut position_of = [0usize; 4];
        for (p, &k) in plane_of.iter().enumerate() {
            position_of[k] = p;
        }
        Ok(PlaneLayout {
            plane_of,
            position_of,
            rgbw,
        })
    }
}

/// Half-resolution size padded to [`PAD`]: (cols, rows) for a sensor of `width` × `height`.
pub fn padded_half(width: usize, height: usize) -> (usize, usize) {
    let up = |n: usize| n.div_ceil(2).div_ceil(PAD) * PAD;
    (up(width), up(height))
}

/// The events of the current frame window, turned into the network's input at the window's end.
pub struct VoxelGrid {
    layout: PlaneLayout,
    width: usize,
    height: usize,
    cols: usize,
    rows: usize,
    /// Event value by tile position and polarity: [position][ON = 1].
    value: [[f32; 2]; 4],
    /// The window's events, held until its end time is known.
    pending: EventBatch,
    tensor: Vec<f32>,
}

impl VoxelGrid {
    /// A grid for `model` (its CFA must suit [`PlaneLayout::new`]).
    pub fn new(model: &ReconSensor) -> Result<VoxelGrid> {
        let layout = PlaneLayout::new(model)?;
        let (cols, rows) = padded_half(model.width, model.height);
        let value = std::array::from_fn(|p| {
            let ch = model.cfa.channel_at(p % 2, p / 2).index();
            [-(model.theta_off[ch] as f32), model.theta_on[ch] as f32]
        });
        Ok(VoxelGrid {
            layout,
            width: model.width,
            height: model.height,
            cols,
            rows,
            value,
            pending: EventBatch::default(),
            tensor: vec![0.0; INPUT_CHANNELS * cols * rows],
        })
    }

    /// The plane layout.
    pub fn layout(&self) -> &PlaneLayout {
        &self.layout
    }

    /// Padded half-resolution size (cols, rows).
    pub fn size(&self) -> (usize, usize) {
        (self.cols, self.rows)
    }

    /// Holds events `r` of `b` for the current window. Events outside the sensor are skipped.
    pub fn push(&mut self, b: &EventBatch, r: Range<usize>) {
        let p = &mut self.pending;
        p.t.extend_from_slice(&b.t[r.clone()]);
        p.x.extend_from_slice(&b.x[r.clone()]);
        p.y.extend_from_slice(&b.y[r.clone()]);
        p.p.extend_from_slice(&b.p[r]);
    }

    /// Events held for the current window.
    pub fn pending(&self) -> usize {
        self.pending.len()
    }

    /// The tensor of the window [`t0_us`, `t1_us`] from the events held since the last call, which
    /// are then dropped.
    pub fn build(&mut self, t0_us: i64, t1_us: i64) -> &[f32] {
        self.tensor.fill(0.0);
        let plane = self.cols * self.rows;
        let span = (t1_us - t0_us).max(1) as f64;
        let scale = (BINS - 1) as f64 / span;
        let e = &self.pending;
        for i in 0..e.len() {
            let (x, y) = (e.x[i] as usize, e.y[i] as usize);
            if x >= self.width || y >= self.height {
                continue;
            }
            let pos = (x & 1) + 2 * (y & 1);
            let v = self.value[pos][e.p[i] as usize];
            let tau = ((e.t[i] - t0_us) as f64 * scale).clamp(0.0, (BINS - 1) as f64);
            let b0 = (tau as usize).min(BINS - 2);
            let frac = (tau - b0 as f64) as f32;
            let at = (y >> 1) * self.cols + (x >> 1);
            let base = self.layout.plane_of[pos] * BINS * plane + b0 * plane + at;
            self.tensor[base] += v * (1.0 - frac);
            self.tensor[base + plane] += v * frac;
        }
        for v in &mut self.tensor[..PLANES * BINS * plane] {
            *v = v.clamp(-VOXEL_LIMIT, VOXEL_LIMIT);
        }
        let flag = if self.layout.rgbw { 1.0 } else { 0.0 };
        self.tensor[PLANES * BINS * plane..].fill(flag);
        self.pending.clear();
        &self.tensor
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensor::{presets::preset, Cfa};

    fn model(cfa: &str, w: usize, h: usize) -> ReconSensor {
        let mut s = preset("davis346-color").unwrap().with_size(w, h);
        s.cfa = Cfa::parse(cfa).unwrap();
        s.pixel.theta_on = 0.3;
        s.pixel.theta_off = 0.2;
        ReconSensor::from_sensor(&s, 1e-3)
    }

    use crate::event::batch_of as batch;

    #[test]
    fn layouts_of_the_supported_tiles() {
        let bayer = PlaneLayout::new(&model("RG/GB", 8, 8)).unwrap();
        assert_eq!(bayer.plane_of, [0, 1, 3, 2]);
        assert!(!bayer.rgbw);
        let rgbw = PlaneLayout::new(&model("RG/BW", 8, 8)).unwrap();
        assert_eq!(rgbw.plane_of, [0, 1, 2, 3]);
        assert!(rgbw.rgbw);
        let bggr = PlaneLayout::new(&model("BG/GR", 8, 8)).unwrap();
        assert_eq!(bggr.plane_of, [2, 1, 3, 0]);
        for l in [bayer, rgbw, bggr] {
            for p in 0..4 {
                assert_eq!(l.position_of[l.plane_of[p]], p);
            }
        }
        for bad in ["W", "RG/GG", "RGB/GBR", "RW/WB"] {
            let e = PlaneLayout::new(&model(bad, 12, 12)).unwrap_err().to_string();
            assert!(e.contains("--method learned"), "{e}");
        }
    }

    #[test]
    fn padding_covers_odd_sizes() {
        assert_eq!(padded_half(346, 260), (176, 132));
        assert_eq!(padded_half(176, 144), (88, 72));
        assert_eq!(padded_half(188, 192), (96, 96));
        assert_eq!(padded_half(3, 1), (4, 4));
    }

    #[test]
    fn events_land_in_their_plane_and_bins_with_bilinear_weights() {
        let m = model("RG/GB", 10, 6);
        let mut g = VoxelGrid::new(&m).unwrap();
        let (cols, rows) = g.size();
        let plane = cols * rows;
        // Window 1000..2000 µs: τ = (t − 1000)/1000 · 4.
        // R pixel (2, 0) ON at τ = 1.5; B pixel (3, 1) OFF at τ = 4 (the window's end); G2 (0, 1) ON
        // at τ = 0; one event outside the sensor.
        let b = batch(&[
            (1000, 0, 1, true),
            (1375, 2, 0, true),
            (2000, 3, 1, false),
            (1500, 20, 1, true),
        ]);
        g.push(&b, 0..b.len());
        assert_eq!(g.pending(), 4);
        let t = g.build(1000, 2000).to_vec();
        let at = |c: usize, bin: usize, u: usize, v: usize| t[(c * BINS + bin) * plane + v * cols + u];
        assert!((at(0, 1, 1, 0) - 0.15).abs() < 1e-6);
        assert!((at(0, 2, 1, 0) - 0.15).abs() < 1e-6);
        assert!((at(2, 4, 1, 0) + 0.2).abs() < 1e-6);
        assert!((at(3, 0, 0, 0) - 0.3).abs() < 1e-6);
        let total: f32 = t[..PLANES * BINS * plane].iter().sum();
        assert!((total - (0.3 + 0.3 - 0.2)).abs() < 1e-6, "{total}");
        assert!(t[PLANES * BINS * plane..].iter().all(|&v| v == 0.0));
        // The events were used up.
        assert_eq!(g.pending(), 0);
        assert!(g.build(2000, 3000)[..PLANES * BINS * plane].iter().all(|&v| v == 0.0));
    }

    #[test]
    fn rgbw_flag_and_limit() {
        let m = model("RG/BW", 4, 4);
        let mut g = VoxelGrid::new(&m).unwrap();
        let (cols, rows) = g.size();
        let plane = cols * rows;
        let ev: Vec<_> = (0..100).map(|_| (0, 1u16, 1u16, true)).collect();
        let b = batch(&ev);
        g.push(&b, 0..b.len());
        let t = g.build(0, 1000).to_vec();
        // 100 ON events of W (θ 0.3) in bin 0 make 30, held at the limit.
        assert_eq!(t[3 * BINS * plane], VOXEL_LIMIT);
        assert!(t[PLANES * BINS * plane..].iter().all(|&v| v == 1.0));
    }
}
