//! Event denoising speed at 346 × 260 (davis346-color), events in memory, no file I/O: a moving
//! ColorChecker with `--realism typical` pixels (0.2 s, seed 1), filtered batch by batch (64 Ki
//! events, as `chromadvs filter` reads them) by each filter and by the default chain
//! (hot,activity); elements = events. The pool has as many threads as rayon starts (all cores).

use chromadvs::denoise::{DenoiseOptions, Denoiser, FilterKind, PixelCounts};
use chromadvs::frames::stimulus::StimulusSource;
use chromadvs::frames::FrameSource;
use chromadvs::sensor::presets::preset;
use chromadvs::simulate::{SimulationConfig, Simulator};
use chromadvs::EventBatch;
use criterion::{criterion_group, criterion_main, Criterion, Throughput};

const W: usize = 346;
const H: usize = 260;
const BATCH: usize = 1 << 16;

fn events() -> (chromadvs::sensor::Sensor, EventBatch) {
    let mut sensor = preset("davis346-color").unwrap();
    sensor.pixel = sensor.pixel.with_typical_realism();
    let cfg = SimulationConfig {
        seed: 1,
        ..SimulationConfig::default()
    };
    let mut sim = Simulator::new(sensor.clone(), cfg).unwrap();
    let mut src = StimulusSource::new("checker", W, H, 0.2, 1000.0).unwrap();
    let mut out = EventBatch::default();
    let mut aps = Vec::new();
    while let Some(f) = src.next_frame().unwrap() {
        sim.process_frame(&f, &mut out, &mut aps).unwrap();
    }
    sim.finish(&mut out);
    (sensor, out)
}

fn batches(all: &EventBatch) -> Vec<EventBatch> {
    (0..all.len())
        .step_by(BATCH)
        .map(|a| {
            let mut b = EventBatch::with_capacity(BATCH);
            b.extend_from(all, a..(a + BATCH).min(all.len()));
            b
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let (sensor, all) = events();
    let parts = batches(&all);
    let mut counts = PixelCounts::new(W, H);
    counts.add(&all, i64::MIN, i64::MAX);
    let mut g = c.benchmark_group("denoise");
    g.throughput(Throughput::Elements(all.len() as u64));
    g.sample_size(20);
    let chains: [(&str, Vec<FilterKind>); 4] = [
        ("activity_events", vec![FilterKind::Activity]),
        ("refractory_events", vec![FilterKind::Refractory]),
        ("hot_events", vec![FilterKind::Hot]),
        ("default_chain_events", chromadvs::denoise::DEFAULT_FILTERS.to_vec()),
    ];
    for (name, filters) in chains {
        let opts = DenoiseOptions {
            filters,
            ..DenoiseOptions::default()
        };
        g.bench_function(name, |b| {
            let mut kept = EventBatch::with_capacity(BATCH);
            b.iter(|| {
                let mut d = Denoiser::new(&opts, W, H, &sensor.cfa, Some(&counts)).unwrap();
                let mut n = 0;
                for p in &parts {
                    kept.clear();
                    d.filter(p, &mut kept);
                    n += kept.len();
                }
                n
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
