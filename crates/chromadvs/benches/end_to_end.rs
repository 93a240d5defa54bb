//! End-to-end throughput: a folder of 8-bit RGB PNG frames on disk → [`FolderSource`] (parallel
//! read-ahead decoding) → [`Simulator`] (davis346-color resized to 1280×720, default config) →
//! [`simulate::run::run`] into a [`CountingSink`]. Everything the `chromadvs simulate DIR --fps 240
//! --format null` command does except argument parsing. Throughput is in input pixels per second
//! (criterion's "elements"): frames × 1280 × 720.
//!
//! The frames (default 48; set `CHROMADVS_BENCH_FRAMES=N` for quick checks) are written once at
//! setup into a temporary folder with the `image` crate's default PNG compression: a smooth textured
//! colour scene panning about one pixel per frame (`benches/common/scene.rs`). The page cache holds
//! them after the first pass, so this times decoding and simulation, not the disk.

#[path = "common/scene.rs"]
mod scene;

use chromadvs::formats::CountingSink;
use chromadvs::frames::folder::FolderSource;
use chromadvs::sensor::presets::preset;
use chromadvs::simulate::{run::run, SimulationConfig, Simulator};
use criterion::{criterion_group, criterion_main, Criterion, SamplingMode, Throughput};

const W: usize = 1280;
const H: usize = 720;
const FPS: f64 = 240.0;

fn frame_count() -> usize {
    match std::env::var("CHROMADVS_BENCH_FRAMES") {
        Ok(s) => match s.trim().parse::<usize>() {
            Ok(n) if n >= 2 => n,
            _ => panic!("CHROMADVS_BENCH_FRAMES must be a whole number >= 2, got '{s}'"),
        },
        Err(_) => 48,
    }
}

/// One whole run: open the folder, build the simulator, simulate every frame into a counting sink.
/// Returns the events made.
fn run_once(dir: &std::path::Path) -> u64 {
    let sensor = preset("davis346-color").expect("davis346-color preset").with_size(W, H);
    let mut sim = Simulator::new(sensor, SimulationConfig::default()).expect("simulator");
    let mut source = FolderSource::open(dir, Some(FPS)).expect("frame folder");
    let summary = run(
        &mut source,
        &mut sim,
        Box::new(CountingSink::default()),
        None,
        None,
        &mut |_| {},
    )
    .expect("end-to-end run");
    summary.counts.total()
}

fn bench(c: &mut Criterion) {
    let n = frame_count();
    let tmp = tempfile::tempdir().expect("temporary folder");
    let t0 = std::time::Instant::now();
    scene::write_folder(tmp.path(), n, W, H).expect("writing PNG frames");
    let bytes: u64 = std::fs::read_dir(tmp.path())
        .unwrap()
        .filter_map(|e| e.ok()?.metadata().ok())
        .map(|m| m.len())
        .sum();
    eprintln!(
        "end_to_end: wrote {n} PNG frames of {W}x{H} ({:.1} MB, {:.2} MB per frame) in {:.1} s",
        bytes as f64 / 1e6,
        bytes as f64 / 1e6 / n as f64,
        t0.elapsed().as_secs_f64()
    );

    // A first run warms the page cache and gives the event rate to print once.
    let events = run_once(tmp.path());
    eprintln!(
        "end_to_end: {events} events, {:.4} events per pixel per frame ({} frames, davis346-color {W}x{H}, {FPS} fps)",
        events as f64 / (n * W * H) as f64,
        n
    );

    let mut g = c.benchmark_group("end_to_end_png_1280x720");
    g.throughput(Throughput::Elements((n * W * H) as u64));
    // One iteration is a whole run (about half a second for 48 frames): flat sampling, 10 samples.
    g.sampling_mode(SamplingMode::Flat);
    g.sample_size(10);
    g.bench_function("folder_to_counting_sink", |b| {
        b.iter(|| {
            let e = run_once(tmp.path());
            assert_eq!(e, events, "the same folder must give the same events");
            e
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
