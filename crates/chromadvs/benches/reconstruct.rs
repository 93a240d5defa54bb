//! Reconstruction speed at 346 × 260 (davis346-color), events from the simulated moving ColorChecker
//! held in memory, no file output:
//!
//! * `naive_frames`: the whole naive method per output frame (2 ms bins: binning, integration,
//!   exponentiation, Malvar demosaicking, grey-world balance, sRGB encoding); elements = frames.
//! * `naive_integration_frames`: binning and integration only (the mosaic log frame), per frame.
//! * `dct_poisson_channel_set`: one exact DCT Poisson solve of every CFA sub-lattice of a frame (four
//!   173 × 130 solves); elements = channel sets.
//! * `poisson_frames`: the computational method's whole per-frame work with its defaults
//!   (5 iterations, each a solve per sub-lattice), rendering excluded.
//! * `complementary_events`: the complementary filter's per-event update; elements = events.

use chromadvs::reconstruct::binning::{Binner, EventConsumer, TimeGrid};
use chromadvs::reconstruct::colour::{Renderer, WhiteBalance};
use chromadvs::reconstruct::complementary::{Anchor, Complementary};
use chromadvs::reconstruct::demosaic::{DemosaicMethod, Demosaicker};
use chromadvs::reconstruct::integrate::{uniform_log, Integrator};
use chromadvs::reconstruct::poisson::{DctPoisson, PoissonOptions, PoissonState};
use chromadvs::reconstruct::thresholds::Thresholds;
use chromadvs::{EventBatch, Result};
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use std::ops::Range;

#[path = "common/recon.rs"]
mod recon;
use recon::{checker_events, H, W};

const BIN_US: i64 = 2000;
/// Simulated duration, s: 100 bins of 2 ms.
const DURATION_S: f64 = 0.2;

/// Integrates and, unless `render` is off, renders every frame to sRGB.
struct Naive {
    it: Integrator,
    renderer: Option<Renderer>,
    rgb: Vec<u8>,
    frames: u64,
}

impl EventConsumer for Naive {
    fn events(&mut self, b: &EventBatch, r: Range<usize>) -> Result<()> {
        self.it.add(b, r);
        Ok(())
    }

    fn frame(&mut self, _index: u64, _t_us: i64) -> Result<()> {
        if let Some(r) = &mut self.renderer {
            r.srgb(&self.it.log, &mut self.rgb);
        }
        self.frames += 1;
        Ok(())
    }
}

fn bench(c: &mut Criterion) {
    let (model, ev) = checker_events(DURATION_S, 1000.0);
    let bins = (DURATION_S * 1e6) as u64 / BIN_US as u64;
    eprintln!("{} events over {bins} bins of 2 ms at {W}x{H}", ev.len());
    let init = uniform_log(&model, 0.5);
    let mut g = c.benchmark_group("reconstruct_346x260");
    g.sample_size(10);

    for (name, render) in [("naive_frames", true), ("naive_integration_frames", false)] {
        g.throughput(Throughput::Elements(bins + 1));
        g.bench_function(name, |b| {
            b.iter(|| {
                let renderer = render.then(|| {
                    let d = Demosaicker::new(DemosaicMethod::Malvar, &model.cfa, W, H).unwrap();
                    Renderer::new(&model, d, WhiteBalance::Paper, None)
                });
                let mut n = Naive {
                    it: Integrator::new(init.clone(), Thresholds::nominal(&model), W),
                    renderer,
                    rgb: Vec::new(),
                    frames: 0,
                };
                let mut binner = Binner::new(TimeGrid::new(0, BIN_US as f64).unwrap(), i64::MAX);
                binner.push(&ev, &mut n).unwrap();
                binner.finish(Some(bins as i64 * BIN_US), &mut n).unwrap();
                n.frames
            })
        });
    }

    // One channel set: the four Bayer sub-lattices of a frame.
    let (nx, ny) = (W / 2, H / 2);
    let mut solvers: Vec<DctPoisson> = (0..4).map(|_| DctPoisson::new(nx, ny)).collect();
    let div: Vec<f32> = (0..nx * ny).map(|k| ((k * 7919) % 13) as f32 * 0.01 - 0.06).collect();
    let i0 = vec![0.3f32; nx * ny];
    let mut outs = vec![vec![0.0f32; nx * ny]; 4];
    g.throughput(Throughput::Elements(1));
    g.bench_function("dct_poisson_channel_set", |b| {
        b.iter(|| {
            use rayon::prelude::*;
            solvers
                .par_iter_mut()
                .zip(outs.par_iter_mut())
                .for_each(|(s, o)| s.solve(&div, &i0, 0.2, o));
        })
    });

    let mut state = PoissonState::new(
        &model,
        init.clone(),
        Thresholds::nominal(&model),
        &PoissonOptions::default(),
        BIN_US as f64,
    )
    .unwrap();
    state.events(&ev, 0..ev.len());
    g.bench_function("poisson_frames", |b| b.iter(|| state.frame(0).len()));

    g.throughput(Throughput::Elements(ev.len() as u64));
    let mut cf = Complementary::new(
        &model,
        init.clone(),
        Thresholds::nominal(&model),
        0.5,
        Anchor::Median,
        0,
    );
    g.bench_function("complementary_events", |b| b.iter(|| cf.events(&ev, 0..ev.len())));
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
