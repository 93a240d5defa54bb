//! Speed of `--method learned` at 346 × 260 (davis346-color), events of the simulated moving
//! ColorChecker held in memory, one output frame per 33.3 ms window (30 frames/s video):
//!
//! * `learned_frames`: the whole method per output frame: the window's voxel grid, one network
//!   step (tract, all cores), cropping to sRGB and the log mosaic; elements = frames. The network
//!   is loaded before the clock starts; `model_load` times that, once per run.
//! * `network_step`: the network step alone, on one and on all threads.
//! * `baseline_step`: the same for another ONNX export of the network (e.g. an earlier graph of the
//!   same weights), when `CHROMADVS_BENCH_ONNX` names one: a before/after in one run.
//!
//! The baseline in the same run: FireNet in PyTorch (`scripts/bench_firenet.py`, 16 channels, 38 k
//! parameters, full resolution) on full-resolution 5-bin voxel grids of the same windows, on 1 and
//! 2 threads, when `CHROMADVS_BENCH_TORCH` names a Python with PyTorch (e.g. `.venv-train/bin/python`
//! made by `training/train.sh`); otherwise the run says it skipped it.

use chromadvs::io::npy::write_npy_f32;
use chromadvs::reconstruct::binning::{Binner, EventConsumer, TimeGrid};
use chromadvs::reconstruct::learned::net::Network;
use chromadvs::reconstruct::learned::voxel::{VoxelGrid, BINS};
use chromadvs::reconstruct::learned::LearnedState;
use chromadvs::{EventBatch, Result};
use criterion::{criterion_group, BatchSize, Criterion, Throughput};
use std::ops::Range;

#[path = "common/recon.rs"]
mod recon;
use recon::{checker_events, H, W};

const BIN_US: i64 = 33_333;
/// Simulated duration, s: 30 windows.
const DURATION_S: f64 = 1.0;

struct Learned {
    state: LearnedState,
    frames: u64,
}

impl EventConsumer for Learned {
    fn events(&mut self, b: &EventBatch, r: Range<usize>) -> Result<()> {
        self.state.events(b, r);
        Ok(())
    }

    fn frame(&mut self, _index: u64, t_us: i64) -> Result<()> {
        self.state.frame(t_us)?;
        self.frames += 1;
        Ok(())
    }
}

/// Full-resolution 5-bin voxel grids (FireNet's input) of the same windows.
struct FullVoxels {
    out: Vec<f32>,
    pending: EventBatch,
    prev: i64,
}

impl EventConsumer for FullVoxels {
    fn events(&mut self, b: &EventBatch, r: Range<usize>) -> Result<()> {
        for i in r {
            self.pending.t.push(b.t[i]);
            self.pending.x.push(b.x[i]);
            self.pending.y.push(b.y[i]);
            self.pending.p.push(b.p[i]);
        }
        Ok(())
    }

    fn frame(&mut self, index: u64, t_us: i64) -> Result<()> {
        let t0 = if index == 0 { t_us } else { self.prev };
        let mut v = vec![0.0f32; BINS * W * H];
        let e = &self.pending;
        for i in 0..e.len() {
            let tau = ((e.t[i] - t0) as f64 / (t_us - t0).max(1) as f64 * (BINS - 1) as f64).clamp(0.0, 4.0);
            let b0 = (tau as usize).min(BINS - 2);
            let f = (tau - b0 as f64) as f32;
            let px = e.y[i] as usize * W + e.x[i] as usize;
            let s = if e.p[i] { 1.0 } else { -1.0 };
            v[b0 * W * H + px] += s * (1.0 - f);
            v[(b0 + 1) * W * H + px] += s * f;
        }
        self.out.extend(v);
        self.pending.clear();
        self.prev = t_us;
        Ok(())
    }
}

fn bench(c: &mut Criterion) {
    let (model, ev) = checker_events(DURATION_S, 300.0);
    let windows = (DURATION_S * 1e6) as i64 / BIN_US;
    eprintln!("{} events over {windows} windows of 33.3 ms at {W}x{H}", ev.len());
    let threads = rayon::current_num_threads();
    let mut g = c.benchmark_group("learned_346x260");
    g.sample_size(10);
    g.throughput(Throughput::Elements(windows as u64 + 1));
    // Per frame in a running reconstruction: the network is loaded before the clock starts
    // (`model_load` times that once-per-run cost).
    g.bench_function("learned_frames", |b| {
        b.iter_batched(
            || Learned {
                state: LearnedState::new(&model, threads).unwrap(),
                frames: 0,
            },
            |mut l| {
                let mut binner = Binner::new(TimeGrid::new(0, BIN_US as f64).unwrap(), i64::MAX);
                binner.push(&ev, &mut l).unwrap();
                binner.finish(Some(windows * BIN_US), &mut l).unwrap();
                l.frames
            },
            BatchSize::PerIteration,
        )
    });
    g.throughput(Throughput::Elements(1));
    g.bench_function("model_load", |b| b.iter(|| LearnedState::new(&model, threads).is_ok()));
    let mut grid = VoxelGrid::new(&model).unwrap();
    grid.push(&ev, 0..ev.len().min(200_000));
    let voxels = grid.build(0, BIN_US).to_vec();
    let (cols, rows) = grid.size();
    g.throughput(Throughput::Elements(1));
    for n in [1, threads] {
        let mut net = Network::new(cols, rows, n).unwrap();
        g.bench_function(format!("network_step_{n}_threads"), |b| {
            b.iter(|| net.step(&voxels).unwrap().len())
        });
    }
    if let Some(path) = std::env::var_os("CHROMADVS_BENCH_ONNX") {
        let bytes = std::fs::read(&path).unwrap();
        for n in [1, threads] {
            let mut net = Network::from_onnx(&bytes, cols, rows, n).unwrap();
            g.bench_function(format!("baseline_step_{n}_threads"), |b| {
                b.iter(|| net.step(&voxels).unwrap().len())
            });
        }
    }
    g.finish();

    // The baseline, same windows, same run.
    let mut full = FullVoxels {
        out: Vec::new(),
        pending: EventBatch::default(),
        prev: 0,
    };
    let mut binner = Binner::new(TimeGrid::new(0, BIN_US as f64).unwrap(), i64::MAX);
    binner.push(&ev, &mut full).unwrap();
    binner.finish(Some(windows * BIN_US), &mut full).unwrap();
    firenet(&full.out, full.out.len() / (BINS * W * H), threads);
}

fn firenet(voxels: &[f32], frames: usize, threads: usize) {
    let Some(python) = std::env::var_os("CHROMADVS_BENCH_TORCH") else {
        eprintln!("FireNet baseline skipped: set CHROMADVS_BENCH_TORCH to a Python with PyTorch (e.g. .venv-train/bin/python)");
        return;
    };
    let dir = std::env::temp_dir().join(format!("chromadvs-bench-firenet-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("voxels.npy");
    write_npy_f32(&path, &[frames, BINS, H, W], voxels).unwrap();
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../../scripts/bench_firenet.py");
    let out = std::process::Command::new(python)
        .arg(script)
        .arg(&path)
        .args(["1".to_string(), threads.to_string()])
        .output();
    let _ = std::fs::remove_dir_all(&dir);
    match out {
        Ok(o) if o.status.success() => eprint!("{}", String::from_utf8_lossy(&o.stdout)),
        Ok(o) => eprintln!("FireNet baseline failed: {}", String::from_utf8_lossy(&o.stderr)),
        Err(e) => eprintln!("FireNet baseline failed to start: {e}"),
    }
}

criterion_group!(benches, bench);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
}
