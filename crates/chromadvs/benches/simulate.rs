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
const FRAMES: usize = 24;

#[path = "common/scene.rs"]
mod scene;

/// The shared natural-looking scene (smooth colour fields and texture panning 1 px per frame),
/// 8-bit sRGB at 240 fps.
fn frames() -> Vec<Frame> {
    (0..FRAMES)
        .map(|k| Frame {
            t_s: k as f64 / 240.0,
            width: W,
            height: H,
            pixels: Pixels::Rgb8(scene::frame(k, W, H)),
        })
        .collect()
}

/// One pass plays the frames forward then backward (ping-pong), so consecutive frames always
/// differ by a one-pixel pan and the simulator stays in steady state across iterations.
fn ping_pong() -> Vec<usize> {
    (1..FRAMES).chain((0..FRAMES - 1).rev()).collect()
}

fn bench(c: &mut Criterion) {
    let frames = frames();
    let mut g = c.benchmark_group("simulate_1280x720");
    let order = ping_pong();
    g.throughput(Throughput::Elements((order.len() * W * H) as u64));
    g.sample_size(10);
    // `ideal_no_events`: thresholds of 5 log units, which the scene never crosses, so only the
    // per-pixel pass (photocurrent, brightness, threshold test) is timed.
    for (name, typical, quiet) in [
        ("ideal", false, false),
        ("typical_realism", true, false),
        ("ideal_no_events", false, true),
    ] {
        let mut sensor = preset("davis346-color").unwrap().with_size(W, H);
        if typical {
            sensor.pixel = sensor.pixel.with_typical_realism();
        }
        if quiet {
            sensor.pixel.theta_on = 5.0;
            sensor.pixel.theta_off = 5.0;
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
        let mut t = 0.0;
        let mut probe_events = None;
        g.bench_function(name, |b| {
            b.iter(|| {
                for &k in &order {
                    t += 1.0 / 240.0;
                    frames[k].t_s = t;
                    out.clear();
                    sim.process_frame(&frames[k], &mut out, &mut aps).unwrap();
                }
                probe_events.get_or_insert(sim.counts().total());
            })
        });
        eprintln!(
            "{name}: {:.4} events per pixel per frame",
            probe_events.unwrap_or(0) as f64 / (order.len() * W * H) as f64
        );
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
