//! Text, CSV, NumPy `.npy` and `.npz` throughput: writing and reading a realistic stream (time-ordered,
//! random pixels on a 1280×720 sensor, 0–6 µs apart; 4 million events for `.npy`/`.npz`, 2 million for text
//! and CSV), through a file in an in-memory temporary folder (`/dev/shm`, see `common/formats.rs`: this measures encoding and decoding, not
//! the disk: each write makes a new file, the old one being removed outside the timing). Throughput is in
//! events per second (criterion's "elements").
//!
//! Reads pass the sensor size, so `.npy` and CSV (which record none) are read in one pass; without it their
//! readers first scan the file for the largest x and y. `.npz` is written stored (numpy.savez's layout),
//! which includes copying the spooled events into the archive at finish.

#[path = "common/formats.rs"]
mod shared;

use chromadvs::formats::{SinkOptions, SourceOptions, StreamInfo};
use chromadvs::sensor::Cfa;
use chromadvs::EventBatch;
use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use std::path::Path;

const W: u16 = 1280;
const H: u16 = 720;

/// The stream, from a fixed-seed generator.
fn events(n: usize) -> EventBatch {
    shared::random_stream(n, W, H, 1_700_000_000_000_000, 6)
}

fn info() -> StreamInfo {
    let mut i = StreamInfo::new(W as usize, H as usize, Cfa::parse("RG/GB").unwrap());
    i.sensor_name = "bench".into();
    i
}

fn write(path: &Path, ev: &EventBatch) {
    shared::write_stream(path, &SinkOptions::default(), &info(), ev);
}

/// Reads the whole file, the sensor size given; returns the count.
fn read(path: &Path) -> usize {
    let opts = SourceOptions {
        sensor_size: Some((W as usize, H as usize)),
        ..Default::default()
    };
    shared::read_count(path, &opts)
}

fn bench(c: &mut Criterion) {
    let dir = shared::bench_dir();
    for (name, n) in [
        ("npy", 4_000_000),
        ("npz", 4_000_000),
        ("txt", 2_000_000),
        ("csv", 2_000_000),
    ] {
        let ev = events(n);
        let path = dir.path().join(format!("bench.{name}"));
        let mut g = c.benchmark_group(format!("formats_{name}"));
        g.throughput(Throughput::Elements(n as u64));
        g.sample_size(10);
        // The previous iteration's file is removed outside the timing, so each write makes a new file
        // (rather than also timing the file system freeing the old one when the rename replaces it).
        g.bench_function("write", |b| {
            b.iter_batched(
                || {
                    let _ = std::fs::remove_file(&path);
                },
                |()| write(&path, &ev),
                BatchSize::PerIteration,
            )
        });
        // The last timed write left its file, and SinkOptions::default() refuses to replace one.
        let _ = std::fs::remove_file(&path);
        write(&path, &ev);
        g.bench_function("read", |b| b.iter(|| assert_eq!(read(&path), n)));
        g.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
