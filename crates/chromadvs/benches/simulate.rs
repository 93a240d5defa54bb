//! Simulator throughput at 1280×720 with frames already in memory: the ideal model and every
//! non-ideality on (`--realism typical`). Throughput is reported in input pixels per second
//! (criterion's "elements"), i.e. sensor pixels × frames.

use chromadvs::frames::{Frame, Pixels};
use chromadvs::sensor::presets::preset;
use chromadvs::sensor::InputGamma;
use chromadvs::simulate::{SimulationConfig, Simulator};

use chromadvs::EventBatch;
use criterion::{criterion_group, criterion_main, Criterion, Throughput};

const W: usize = 1280;
const H: usize = 720;
const FRAMES: usize = 16;

/// A smooth colour scene panning one pixel per frame, 8-bit sRGB, 240 fps: about 0.05 events per
/// pixel per frame, as for real video at that frame rate.
fn frames() -> Vec<Frame> {
    (0..FRAMES)
        .map(|k| {
            let mut p = Vec::with_capacity(W * H * 3);
            for y in 0..H {
                for x in 0..W {
                    let u = (x + k) as f32 * 0.02;
                    let v = (y + k) as f32 * 0.015;
                    p.push((128.0 + 100.0 * u.sin()) as u8);
                    p.push((128.0 + 100.0 * (u + v).cos()) as u8);
                    p.push((128.0 + 100.0 * v.sin()) as u8);
                }
            }
            Frame {
                t_s: k as f64 / 240.0,
                width: W,
                height: H,
                pixels: Pixels::Rgb8(p),
            }
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let frames = frames();
    let mut g = c.benchmark_group("simulate_1280x720");
    g.throughput(Throughput::Elements((FRAMES * W * H) as u64));
    g.sample_size(10);
    for (name, typical) in [("ideal", false), ("typical_realism", true)] {
        let mut sensor = preset("davis346-color").unwrap().with_size(W, H);
        if typical {
            sensor.pixel = sensor.pixel.with_typical_realism();
        }
        let cfg = SimulationConfig {
            input_gamma: InputGamma::Srgb,
            seed: 1,
            ..SimulationConfig::default()
        };
        // One simulator in steady state: each iteration feeds the same 16 frames again, later in time
        // (the scene loops), so only frame processing is timed, not set-up.
        let mut sim = Simulator::new(sensor.clone(), cfg.clone()).unwrap();
        let mut frames = frames.clone();
        let mut out = EventBatch::default();
        let mut aps = Vec::new();
        sim.process_frame(&frames[0], &mut out, &mut aps).unwrap();
        let period = FRAMES as f64 / 240.0;
        let mut probe_events = None;
        g.bench_function(name, |b| {
            b.iter(|| {
                for f in frames.iter_mut() {
                    f.t_s += period;
                    out.clear();
                    sim.process_frame(f, &mut out, &mut aps).unwrap();
                }
                probe_events.get_or_insert(sim.counts().total());
            })
        });
        eprintln!(
            "{name}: {:.3} events per pixel per frame",
            probe_events.unwrap_or(0) as f64 / (FRAMES * W * H) as f64
        );
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
