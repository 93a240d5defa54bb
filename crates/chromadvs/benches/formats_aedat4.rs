//! DV AEDAT 4.0 throughput: writing and reading 4 million events of a realistic stream (time-ordered,
//! random pixels on a 1280×720 sensor, 0–6 µs apart, Unix-time timestamps) with each compression the
//! writer offers (LZ4, the default; Zstandard; none), through a file in an in-memory temporary folder (`/dev/shm`, see
//! `common/formats.rs`: this measures encoding, compression and decoding, not the disk). Packets are compressed and decompressed
//! on the rayon pool. Throughput is in events per second (criterion's "elements").

#[path = "common/formats.rs"]
mod shared;

use chromadvs::formats::{create_sink, open_source, SinkOptions, SourceOptions, StreamInfo};
use chromadvs::sensor::Cfa;
use chromadvs::EventBatch;
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use std::path::Path;

const EVENTS: usize = 4_000_000;
const W: u16 = 1280;
const H: u16 = 720;

/// The stream, from a fixed-seed generator.
fn events() -> EventBatch {
    shared::random_stream(EVENTS, W, H, 1_700_000_000_000_000, 6)
}

fn info() -> StreamInfo {
    let mut i = StreamInfo::new(W as usize, H as usize, Cfa::parse("RG/GB").unwrap());
    i.sensor_name = "chromadvs-1280x720".into();
    i
}

/// Writes the stream in batches of 65536 events, as `convert` does.
fn write(path: &Path, compression: &str, ev: &EventBatch) {
    let opts = SinkOptions {
        format: Some("aedat4".parse().unwrap()),
        compression: Some(
            chromadvs::formats::Compression::parse(compression, chromadvs::formats::Format::Aedat4).unwrap(),
        ),
        outputs: chromadvs::io::output::Outputs::new(true),
        message_split: None,
    };
    let mut sink = create_sink(path, &opts, &info()).unwrap();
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
    let ev = events();
    let dir = shared::bench_dir();
    let mut g = c.benchmark_group("formats_aedat4");
    g.throughput(Throughput::Elements(EVENTS as u64));
    g.sample_size(10);
    for compression in ["lz4", "zstd", "none"] {
        let path = dir.path().join(format!("bench_{compression}.aedat4"));
        g.bench_function(format!("{compression}_write"), |b| {
            b.iter(|| write(&path, compression, &ev))
        });
        write(&path, compression, &ev);
        assert_eq!(read(&path), EVENTS);
        let size = std::fs::metadata(&path).unwrap().len();
        eprintln!(
            "aedat4 {compression}: {size} bytes, {:.2} bytes per event",
            size as f64 / EVENTS as f64
        );
        g.bench_function(format!("{compression}_read"), |b| b.iter(|| read(&path)));
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
