//! HDF5 throughput: writing and reading a realistic stream (time-ordered, random pixels on a 1280×720
//! sensor, 0–6 µs apart, 4 million events) in each layout and compression — `h5` uncompressed (target
//! ≥ 100 M events/s both ways), `h5` with gzip (shuffle + deflate level 4), `h5` with Blosc-zstd,
//! `h5-v2e` gzip and `h5-dsec` with its default Blosc-zstd — through a file in an in-memory temporary folder
//! (`/dev/shm`, see `common/formats.rs`: this measures encoding and decoding, not the disk; the previous output is deleted before
//! each timed write). Throughput is in events per second (criterion's "elements").

#[path = "common/formats.rs"]
mod shared;

use chromadvs::formats::{create_sink, open_source, SinkOptions, SourceOptions, StreamInfo};
use chromadvs::sensor::Cfa;
use chromadvs::EventBatch;
use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use std::path::Path;

const W: u16 = 1280;
const H: u16 = 720;
const N: usize = 4_000_000;

/// The stream, from a fixed-seed generator; times start at 0 so that every layout can hold them.
fn events(n: usize) -> EventBatch {
    shared::random_stream(n, W, H, 0, 6)
}

fn info() -> StreamInfo {
    let mut i = StreamInfo::new(W as usize, H as usize, Cfa::parse("RG/GB").unwrap());
    i.sensor_name = "bench".into();
    i
}

/// Writes the stream in batches of 65536 events, as `convert` does.
fn write(path: &Path, opts: &SinkOptions, ev: &EventBatch) {
    let mut sink = create_sink(path, opts, &info()).unwrap();
    let mut batch = EventBatch::with_capacity(1 << 16);
    for start in (0..ev.len()).step_by(1 << 16) {
        let end = ev.len().min(start + (1 << 16));
        batch.clear();
        batch.t.extend_from_slice(&ev.t[start..end]);
        batch.x.extend_from_slice(&ev.x[start..end]);
        batch.y.extend_from_slice(&ev.y[start..end]);
        batch.p.extend_from_slice(&ev.p[start..end]);
        sink.write_batch(&batch).unwrap();
    }
    sink.finish().unwrap();
}

/// Reads the whole file in batches of 65536 events; returns the count.
fn read(path: &Path) -> usize {
    let mut src = open_source(path, &SourceOptions::default()).unwrap();
    let mut batch = EventBatch::with_capacity(1 << 16);
    let mut n = 0;
    loop {
        batch.clear();
        let k = src.read_batch(&mut batch, 1 << 16).unwrap();
        if k == 0 {
            return n;
        }
        n += k;
    }
}

fn bench(c: &mut Criterion) {
    let dir = shared::bench_dir();
    let ev = events(N);
    for (name, format, compression) in [
        ("h5_none", "h5", "none"),
        ("h5_gzip", "h5", "gzip"),
        ("h5_blosc_zstd", "h5", "blosc-zstd"),
        ("h5_v2e_gzip", "h5-v2e", "gzip"),
        ("h5_dsec_blosc_zstd", "h5-dsec", "blosc-zstd"),
    ] {
        let opts = SinkOptions {
            format: Some(format.parse().unwrap()),
            compression: Some(chromadvs::formats::Compression::parse(compression, format.parse().unwrap()).unwrap()),
            outputs: chromadvs::io::output::Outputs::new(true),
            message_split: None,
        };
        let path = dir.path().join(format!("{name}.h5"));
        let mut g = c.benchmark_group(format!("formats_{name}"));
        g.throughput(Throughput::Elements(N as u64));
        g.sample_size(10);
        // The previous file is removed outside the timing: replacing an existing file by rename makes
        // ext4 flush the new one to disk (auto_da_alloc), which would measure the disk, not the writer.
        g.bench_function("write", |b| {
            b.iter_batched(
                || {
                    let _ = std::fs::remove_file(&path);
                },
                |()| write(&path, &opts, &ev),
                BatchSize::PerIteration,
            )
        });
        write(&path, &opts, &ev);
        g.bench_function("read", |b| b.iter(|| assert_eq!(read(&path), N)));
        g.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
