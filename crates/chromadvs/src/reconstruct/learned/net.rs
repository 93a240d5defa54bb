//! The trained network (ChromaNet) on tract: one step per output frame, the recurrent state carried
//! from step to step.
//!
//! The model is one step of the network as ONNX, embedded in the library ([`MODEL_ONNX`], written by
//! `training/train.py export`): inputs `voxels` (1, 21, rows, cols), `h2` (1, 32, rows/2, cols/2)
//! and `h3` (1, 40, rows/4, cols/4); outputs `tiles` (1, 12, rows, cols), sRGB in [0, 1] for each
//! pixel of each 2 × 2 tile, and the new `h2`, `h3`. tract optimises it once for the sensor's padded
//! size; its matrix products run on a pool of `threads` threads.
//!
//! Why tract: a well-kept pure-Rust inference engine with its own vectorised kernels (FMA, AVX-512)
//! and an ONNX loader, so the default build needs only cargo and nothing is downloaded.

use super::voxel::INPUT_CHANNELS;
use crate::error::{Error, Result};
use std::sync::Arc;
use tract_linalg::multithread::{multithread_tract_scope, Executor};
use tract_onnx::prelude::*;

/// The trained weights and graph of one network step (ONNX).
pub static MODEL_ONNX: &[u8] = include_bytes!("chromanet.onnx");

/// Channels of the state at 1/4 and 1/8 of the sensor's resolution.
pub const STATE_CHANNELS: [usize; 2] = [32, 40];

type Plan = SimplePlan<TypedFact, Box<dyn TypedOp>, Graph<TypedFact, Box<dyn TypedOp>>>;

fn tract_error(what: &str, e: impl std::fmt::Display) -> Error {
    Error::External(format!("learned reconstruction: {what}: {e}"))
}

/// The network for one input size, with its recurrent state.
pub struct Network {
    plan: Plan,
    cols: usize,
    rows: usize,
    state: [Tensor; 2],
    executor: Executor,
    tiles: Vec<f32>,
}

impl Network {
    /// The embedded model for inputs of `cols` × `rows` tiles (multiples of 4), run on `threads`
    /// threads, with a zero state.
    pub fn new(cols: usize, rows: usize, threads: usize) -> Result<Network> {
        Network::from_onnx(MODEL_ONNX, cols, rows, threads)
    }

    /// A model from ONNX bytes (tests).
    pub fn from_onnx(bytes: &[u8], cols: usize, rows: usize, threads: usize) -> Result<Network> {
        if !cols.is_multiple_of(4) || !rows.is_multiple_of(4) || cols == 0 || rows == 0 {
            return Err(Error::param(
                "--method learned",
                format!("input of {cols}x{rows} tiles (must be positive multiples of 4)"),
            ));
        }
        let fact = |c: usize, r: usize, w: usize| f32::fact([1, c, r, w]).into();
        let [s2, s3] = STATE_CHANNELS;
        let plan = tract_onnx::onnx()
            .model_for_read(&mut std::io::Cursor::new(bytes))
            .and_then(|m| m.with_input_fact(0, fact(INPUT_CHANNELS, rows, cols)))
            .and_then(|m| m.with_input_fact(1, fact(s2, rows / 2, cols / 2)))
            .and_then(|m| m.with_input_fact(2, fact(s3, rows / 4, cols / 4)))
            .and_then(|m| m.into_optimized())
            .and_then(|m| m.into_runnable())
            .map_err(|e| tract_error("loading the model", e))?;
        let executor = if threads > 1 {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .thread_name(|i| format!("chromanet-{i}"))
                .build()
                .map_err(|e| tract_error("thread pool", e))?;
            Executor::MultiThread(Arc::new(pool))
        } else {
            Executor::SingleThread
        };
        Ok(Network {
            plan,
            cols,
            rows,
            state: [
                Tensor::zero::<f32>(&[1, s2, rows / 2, cols / 2]).map_err(|e| tract_error("state", e))?,
                Tensor::zero::<f32>(&[1, s3, rows / 4, cols / 4]).map_err(|e| tract_error("state", e))?,
            ],
            executor,
            tiles: Vec::new(),
        })
    }

    /// Runs `f` on the network's own threads (one thread: here), so work between steps uses the
    /// threads that just ran the step instead of a second pool competing with them for the cores.
    pub fn install<R: Send>(&self, f: impl FnOnce() -> R + Send) -> R {
        match &self.executor {
            Executor::MultiThread(pool) => pool.install(f),
            _ => f(),
        }
    }

    /// The tile planes of the last [`Network::step`] (empty before the first).
    pub fn tiles(&self) -> &[f32] {
        &self.tiles
    }

    /// Input size (cols, rows) in tiles.
    pub fn size(&self) -> (usize, usize) {
        (self.cols, self.rows)
    }

    /// One step: `voxels` (the [`VoxelGrid`](super::voxel::VoxelGrid) tensor) in, the 12 tile
    /// planes out (channel 3 · p + c, p = x % 2 + 2 · (y % 2) the pixel's place in its tile, c its
    /// colour), each `rows` × `cols`. The state moves on.
    pub fn step(&mut self, voxels: &[f32]) -> Result<&[f32]> {
        let input = Tensor::from_shape(&[1, INPUT_CHANNELS, self.rows, self.cols], voxels)
            .map_err(|e| tract_error("input", e))?;
        let [h2, h3] = std::mem::take(&mut self.state);
        let plan = &self.plan;
        let mut out = multithread_tract_scope(self.executor.clone(), || {
            plan.run(tvec!(input.into(), h2.into(), h3.into()))
        })
        .map_err(|e| tract_error("running the network", e))?;
        if out.len() != 3 {
            return Err(tract_error(
                "running the network",
                format!("{} outputs, expected 3", out.len()),
            ));
        }
        let h3 = out.pop().map(|t| t.into_tensor()).unwrap_or_default();
        let h2 = out.pop().map(|t| t.into_tensor()).unwrap_or_default();
        self.state = [h2, h3];
        let tiles = out.pop().map(|t| t.into_tensor()).unwrap_or_default();
        let view = tiles.as_slice::<f32>().map_err(|e| tract_error("output", e))?;
        if view.len() != 12 * self.rows * self.cols {
            return Err(tract_error(
                "output",
                format!("{} values, expected {}", view.len(), 12 * self.rows * self.cols),
            ));
        }
        self.tiles.clear();
        self.tiles.extend_from_slice(view);
        Ok(&self.tiles)
    }
}
