//! Prophesee EVT 2.0, EVT 3.0 and DAT throughput, through a file in an in-memory temporary folder
//! (`/dev/shm`, see `common/formats.rs`: this measures encoding and decoding, not the disk). Two streams:
//!
//! * `*_write`, `*_read`: 4 million events, time-ordered, uniformly random pixels on a 1280×720 sensor,
//!   0–4 µs apart: the worst case for EVT 3.0, whose vectors and shared row and time words never apply;
//! * `real_*`: the real Gen4.1 recording `../shared/data/real/gen41_evt3.raw` (335,128 events) decoded,
//!   then repeated 12 times end to end (4.0 million events) and written and read in each format: the
//!   spatial and temporal locality of a real sensor's output.
//!
//! Throughput is in events per second (criterion's "elements").

#[path = "common/formats.rs"]
mod shared;

use chromadvs::formats::{create_sink, open_source, read_all, SinkOptions, SourceOptions, StreamInfo};
use chromadvs::sensor::Cfa;
use chromadvs::EventBatch;
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use std::path::Path;

const EVENTS: usize = 4_000_000;
const W: u16 = 1280;
const H: u16 = 720;

/// The stream, from a fixed-seed generator.
fn events() -> EventBatch {
    shared::random_stream(EVENTS, W, H, 1_000_000, 4)
}

fn info() -> StreamInfo {
    let mut i = StreamInfo::new(W as usize, H as usize, Cfa::mono());
    i.sensor_name = "prophesee-imx636".into();
    i
}

/// Writes the stream in batches of 65536 events, as `convert` does.
fn write(path: &Path, format: &str, ev: &EventBatch) {
    let opts = SinkOptions {
        format: Some(format.parse().unwrap()),
        compression: None,
        outputs: chromadvs::io::output::Outputs::new(true),
        message_split: None,
    };
    // A fresh file each time, as a conversion writes one.
    let _ = std::fs::remove_file(path);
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
    let mut g = c.benchmark_group("formats_prophesee");
    g.throughput(Throughput::Elements(EVENTS as u64));
    g.sample_size(10);
    for (format, ext) in [("evt2", "raw"), ("evt3", "raw"), ("dat", "dat")] {
        let path = dir.path().join(format!("bench_{format}.{ext}"));
        g.bench_function(format!("{format}_write"), |b| b.iter(|| write(&path, format, &ev)));
        write(&path, format, &ev);
        assert_eq!(read(&path), EVENTS);
        g.bench_function(format!("{format}_read"), |b| b.iter(|| read(&path)));
    }
    // The real recording, repeated: each copy shifted by the recording's span plus 1 µs.
    let real = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../shared/data/real/gen41_evt3.raw"
    ));
    if real.exists() {
        let opts = SourceOptions {
            sensor_size: Some((W as usize, H as usize)),
            ..SourceOptions::default()
        };
        let one = read_all(open_source(real, &opts).unwrap().as_mut()).unwrap();
        let span = one.t[one.len() - 1] - one.t[0] + 1;
        let mut ev = EventBatch::with_capacity(12 * one.len());
        for k in 0..12 {
            ev.t.extend(one.t.iter().map(|&t| t + k * span));
            ev.x.extend_from_slice(&one.x);
            ev.y.extend_from_slice(&one.y);
            ev.p.extend_from_slice(&one.p);
        }
        g.throughput(Throughput::Elements(ev.len() as u64));
        for (format, ext) in [("evt2", "raw"), ("evt3", "raw"), ("dat", "dat")] {
            let path = dir.path().join(format!("real_{format}.{ext}"));
            g.bench_function(format!("real_{format}_write"), |b| b.iter(|| write(&path, format, &ev)));
            write(&path, format, &ev);
            assert_eq!(read(&path), ev.len());
            g.bench_function(format!("real_{format}_read"), |b| b.iter(|| read(&path)));
        }
    } else {
        eprintln!("{} not found: the real-stream cases are skipped", real.display());
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
