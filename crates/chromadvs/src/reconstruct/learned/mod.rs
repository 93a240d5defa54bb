//! `--method learned`: a small recurrent convolutional network, trained on chromadvs' own simulated
//! events, that turns each output frame's events into a colour frame, from a blind start.
//!
//! | file | job |
//! |---|---|
//! | [`voxel`] | the input: per-CFA-channel voxel grids of the mosaic at half resolution |
//! | [`net`] | the trained network (ChromaNet, embedded ONNX) run by tract, its state carried over |
//! | `chromanet.onnx`, `MODEL_CARD.md` | the trained weights (embedded with `include_bytes!`) and their model card |
//!
//! Per frame: the window's events become the voxel tensor, one network step maps it (and the state
//! of the frames before) to sRGB for the four pixels of every 2 × 2 tile, cropped to the sensor.
//! The output is display sRGB: the network learned the tone and colour of the training scenes, so
//! no white balance, demosaicking or colour matrix follows. The mosaic log brightness written beside
//! the frames (for `eval --raw`) is the predicted colour seen through the sensor model,
//! L = ln(Σ_k w_ck v_k + ε) with v the linear values of the prediction.
//!
//! The network is trained by `training/train.sh` (PyTorch on CPU, data from
//! `training/datagen`); the library only runs it. Memory is the state and one frame's buffers: it
//! does not grow with the recording.

pub mod net;
pub mod voxel;

use super::model::ReconSensor;
use crate::error::Result;
use crate::event::EventBatch;
use crate::sensor::srgb_to_linear;
use net::Network;
use rayon::prelude::*;
use std::ops::Range;
use voxel::VoxelGrid;

/// The learned method's per-stream state.
pub struct LearnedState {
    voxel: VoxelGrid,
    net: Network,
    width: usize,
    /// End of the previous frame window, µs.
    prev_us: Option<i64>,
    /// Spectral weights of the channel at each tile position, for the log mosaic.
    weights: [[f32; 3]; 4],
    log_eps: f32,
    /// sRGB of the last frame, interleaved, 8 bits.
    rgb: Vec<u8>,
    /// Mosaic log brightness of the last frame.
    log: Vec<f32>,
    /// sRGB code → linear value.
    to_linear: [f32; 256],
}

impl LearnedState {
    /// The state for `model`'s sensor, running the network on `threads` threads.
    pub fn new(model: &ReconSensor, threads: usize) -> Result<LearnedState> {
        let voxel = VoxelGrid::new(model)?;
        let (cols, rows) = voxel.size();
        let net = Network::new(cols, rows, threads)?;
        let weights = std::array::from_fn(|p| {
            let ch = model.cfa.channel_at(p % 2, p / 2).index();
            model.weights[ch].map(|w| w as f32)
        });
        Ok(LearnedState {
            voxel,
            net,
            width: model.width,
            prev_us: None,
            weights,
            log_eps: model.log_eps as f32,
            rgb: vec![0; model.width * model.height * 3],
            log: vec![0.0; model.width * model.height],
            to_linear: std::array::from_fn(|i| srgb_to_linear(i as f32 / 255.0)),
        })
    }

    /// Events `r` of `b`, all in the current frame window.
    pub fn events(&mut self, b: &EventBatch, r: Range<usize>) {
        self.voxel.push(b, r);
    }

    /// Ends the window at `t_us` (the first window, with no events before it, is the blind start)
    /// and computes its frame: [`LearnedState::rgb`] and [`LearnedState::log`].
    pub fn frame(&mut self, t_us: i64) -> Result<()> {
        let t0 = self.prev_us.unwrap_or(t_us);
        self.prev_us = Some(t_us);
        let (cols, rows) = self.net.size();
        self.net.step(self.voxel.build(t0, t_us))?;
        let net = &self.net;
        let crop = Crop {
            tiles: net.tiles(),
            plane: cols * rows,
            cols,
            weights: &self.weights,
            log_eps: self.log_eps,
            to_linear: &self.to_linear,
        };
        // Rows are independent: spread over the network's threads (a few ms per frame on one at
        // 346 × 260); on its own pool, as a second pool's idle workers would spin against it.
        let w = self.width;
        let (rgb, log) = (&mut self.rgb, &mut self.log);
        net.install(|| {
            rgb.par_chunks_mut(3 * w)
                .zip(log.par_chunks_mut(w))
                .enumerate()
                .for_each(|(y, (rgb, log))| crop.row(y, rgb, log))
        });
        Ok(())
    }

    /// The last frame as interleaved 8-bit sRGB.
    pub fn rgb(&self) -> &[u8] {
        &self.rgb
    }

    /// The last frame's mosaic log brightness (the prediction through the sensor model).
    pub fn log(&self) -> &[f32] {
        &self.log
    }
}

/// The network's tile planes cropped to the sensor, one row at a time.
struct Crop<'a> {
    tiles: &'a [f32],
    /// Values per tile plane (cols × rows).
    plane: usize,
    cols: usize,
    weights: &'a [[f32; 3]; 4],
    log_eps: f32,
    to_linear: &'a [f32; 256],
}

impl Crop<'_> {
    /// Row `y`: its interleaved 8-bit sRGB into `rgb` and its mosaic log brightness into `log`.
    fn row(&self, y: usize, rgb: &mut [u8], log: &mut [f32]) {
        let tile_row = (y >> 1) * self.cols;
        for (x, (px, l_out)) in rgb.chunks_exact_mut(3).zip(log.iter_mut()).enumerate() {
            let p = (x & 1) + 2 * (y & 1);
            let at = tile_row + (x >> 1);
            let mut lin = [0.0f32; 3];
            for (c, l) in lin.iter_mut().enumerate() {
                let v = self.tiles[(3 * p + c) * self.plane + at];
                // Nearest code, halves up: `+ 0.5` and truncation, not `round` (a library call
                // per value on baseline x86-64, 3 % of a frame's profile).
                let code = (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8;
                px[c] = code;
                *l = self.to_linear[code as usize];
            }
            let w = &self.weights[p];
            let current = w[0] * lin[0] + w[1] * lin[1] + w[2] * lin[2];
            *l_out = (current + self.log_eps).ln();
        }
    }
}

#[cfg(test)]
mod tests;
