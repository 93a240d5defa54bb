//! Runs the simulator on the benchmark scene for profiling (`valgrind --tool=callgrind`):
//! `cargo run --release --example profile_sim -- [FRAMES] [WxH]`.

use chromadvs::frames::{Frame, Pixels};
use chromadvs::sensor::presets::preset;
use chromadvs::simulate::{SimulationConfig, Simulator};
use chromadvs::EventBatch;

#[path = "../benches/common/scene.rs"]
mod scene;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(12);
    let (w, h) = args
        .get(2)
        .and_then(|s| s.split_once('x'))
        .and_then(|(a, b)| Some((a.parse().ok()?, b.parse().ok()?)))
        .unwrap_or((640usize, 360usize));
    let frames: Vec<Frame> = (0..n)
        .map(|k| Frame {
            t_s: k as f64 / 240.0,
            width: w,
            height: h,
            pixels: Pixels::Rgb8(scene::frame(k, w, h)),
        })
        .collect();
    let sensor = preset("davis346-color").unwrap().with_size(w, h);
    let mut sim = Simulator::new(sensor, SimulationConfig::default()).unwrap();
    let (mut out, mut aps) = (EventBatch::default(), Vec::new());
    let start = std::time::Instant::now();
    for f in &frames {
        out.clear();
        sim.process_frame(f, &mut out, &mut aps).unwrap();
    }
    let s = start.elapsed().as_secs_f64();
    eprintln!(
        "{} events, {:.4} ev/px/frame, {:.1} Mpixel/s",
        sim.counts().total(),
        sim.counts().total() as f64 / ((n - 1) * w * h) as f64,
        ((n - 1) * w * h) as f64 / s / 1e6
    );
}
