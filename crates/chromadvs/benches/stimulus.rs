//! Built-in stimuli against reading the same frames from PNG (issue 14: "make every stimulus at
//! least as fast as reading the same frames from PNG"), in one run, alternating.
//!
//! For each stimulus, its frames at 256 × 256 (0.2 s at 1000 fps, 201 frames) are first written as
//! the 16-bit PNGs that `simulate --save-frames` writes (`simulate::run::write_png`, default
//! compression). Then, in `CHROMADVS_BENCH_ROUNDS` rounds (default 5), the two sources are timed
//! one after the other, their order swapped every round, so that a change of the machine's load
//! hits both alike:
//! * `frames`: every frame from the source's `next_frame` (the stimulus renders it; the
//!   [`FolderSource`] decodes it with its default parallel read-ahead);
//! * `simulate`: the same into [`simulate::run::run`] with the default sensor (sdavis192 at
//!   256 × 256, ideal pixels) and a [`CountingSink`]: what `chromadvs simulate SOURCE --format null`
//!   does.
//!
//! Printed per stimulus and measure: the median and range of the rounds, in Mpixel/s (frames ×
//! 256 × 256 per second), and the ratio of the medians (stimulus / PNG, ≥ 1 meets the target).
//! Run with `cargo bench --bench stimulus`.

use std::path::Path;
use std::time::Instant;

use chromadvs::formats::CountingSink;
use chromadvs::frames::folder::FolderSource;
use chromadvs::frames::stimulus::{StimulusSource, STIMULUS_NAMES};
use chromadvs::frames::FrameSource;
use chromadvs::sensor::presets::preset;
use chromadvs::simulate::{run, SimulationConfig, Simulator};

const W: usize = 256;
const H: usize = 256;
const DURATION_S: f64 = 0.2;
const FPS: f64 = 1000.0;

fn stimulus(name: &str) -> StimulusSource {
    StimulusSource::new(name, W, H, DURATION_S, FPS).expect("stimulus")
}

fn png(dir: &Path) -> FolderSource {
    FolderSource::open(dir, Some(FPS)).expect("PNG folder")
}

/// Every frame of `src`, dropped; returns the frame count.
fn frames(src: &mut dyn FrameSource) -> usize {
    let mut n = 0;
    while let Some(f) = src.next_frame().expect("frame") {
        std::hint::black_box(&f);
        n += 1;
    }
    n
}

/// Events of the last [`simulate`] call.
static EVENTS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// Every frame of `src` through the simulator into a counting sink; returns the frame count.
fn simulate(src: &mut dyn FrameSource) -> usize {
    let sensor = preset("sdavis192").expect("sdavis192").with_size(W, H);
    let mut sim = Simulator::new(sensor, SimulationConfig::default()).expect("simulator");
    let summary = run::run(
        src,
        &mut sim,
        Box::new(CountingSink::default()),
        None,
        None,
        &mut |_| {},
    )
    .expect("run");
    EVENTS.store(summary.counts.total(), std::sync::atomic::Ordering::Relaxed);
    sim.frames() as usize
}

/// Mpixel/s of one call of `f`.
fn rate(f: impl FnOnce() -> usize) -> f64 {
    let t0 = Instant::now();
    let n = f();
    (n * W * H) as f64 / t0.elapsed().as_secs_f64() / 1e6
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

fn summary(v: &mut [f64]) -> (f64, String) {
    let m = median(v);
    (m, format!("{m:7.1} [{:.1}-{:.1}]", v[0], v[v.len() - 1]))
}

fn main() {
    // `cargo bench` passes `--bench`; a filter word (e.g. `cargo bench --bench stimulus blobs`)
    // selects stimuli by name.
    let filter: Vec<String> = std::env::args().skip(1).filter(|a| !a.starts_with("--")).collect();
    let rounds: usize = std::env::var("CHROMADVS_BENCH_ROUNDS")
        .ok()
        .map(|s| s.trim().parse().expect("CHROMADVS_BENCH_ROUNDS must be a whole number"))
        .unwrap_or(5)
        .max(1);
    // For profiling one side: CHROMADVS_BENCH_ONLY=stimulus or png times only that source.
    let only = std::env::var("CHROMADVS_BENCH_ONLY").ok();
    println!(
        "stimulus vs its PNGs, {W}x{H}, {} frames, {rounds} rounds; Mpixel/s median [min-max]",
        stimulus("rainbow").len_hint().unwrap()
    );
    println!(
        "{:<13} {:<9} {:>22} {:>22} {:>7}",
        "stimulus", "measure", "stimulus", "PNG", "ratio"
    );
    for &name in STIMULUS_NAMES {
        if !filter.is_empty() && !filter.iter().any(|f| name.contains(f.as_str())) {
            continue;
        }
        let tmp = tempfile::tempdir().expect("temporary folder");
        let mut src = stimulus(name);
        let mut i = 0;
        while let Some(f) = src.next_frame().expect("frame") {
            run::write_png(&tmp.path().join(format!("{i:06}.png")), &f).expect("writing PNG");
            i += 1;
        }
        // Warm the page cache and both code paths.
        frames(&mut png(tmp.path()));
        frames(&mut stimulus(name));
        for (measure, f) in [
            ("frames", frames as fn(&mut dyn FrameSource) -> usize),
            ("simulate", simulate),
        ] {
            let (mut s, mut p) = (Vec::new(), Vec::new());
            for r in 0..rounds {
                let mut one = |stim: bool| {
                    if only
                        .as_deref()
                        .is_some_and(|o| o != if stim { "stimulus" } else { "png" })
                    {
                        return;
                    }
                    if stim {
                        s.push(rate(|| f(&mut stimulus(name))));
                    } else {
                        p.push(rate(|| f(&mut png(tmp.path()))));
                    }
                };
                one(r % 2 == 0);
                one(r % 2 == 1);
            }
            if only.is_some() {
                continue;
            }
            let ((ms, ts), (mp, tp)) = (summary(&mut s), summary(&mut p));
            println!("{name:<13} {measure:<9} {ts:>22} {tp:>22} {:>7.2}", ms / mp);
            if measure == "simulate" {
                simulate(&mut stimulus(name));
                let e = EVENTS.load(std::sync::atomic::Ordering::Relaxed);
                simulate(&mut png(tmp.path()));
                let p = EVENTS.load(std::sync::atomic::Ordering::Relaxed);
                println!("{name:<13} {:<9} {e:>22} {p:>22}", "events");
            }
        }
    }
}
