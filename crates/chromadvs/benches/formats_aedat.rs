//! AEDAT 2.0 and AEDAT 3.1 throughput: writing and reading 4 million events of a realistic stream
//! (time-ordered, random pixels on a 346×260 colour DAVIS, 0–6 µs apart, in batches of 65536), through a
//! 32 MB file in an in-memory temporary folder (`/dev/shm`, see `common/formats.rs`: this measures encoding,
//! decoding and the kernel's copies, not the disk). Throughput is in events per second (criterion's "elements").

#[path = "common/formats.rs"]
mod shared;

use chromadvs::formats::{create_sink, open_source, SinkOptions, SourceOptions, StreamInfo};
use chromadvs::sensor::Cfa;
use chromadvs::EventBatch;
use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use std::path::Path;

const EVENTS: usize = 4_000_000;
const W: u16 = 346;
const H: u16 = 260;

/// The stream, from a fixed-seed generator.
fn events() -> EventBatch {
    shared::random_stream(EVENTS, W, H, 1_000_000, 6)
}

fn info() -> StreamInfo {
    let mut i = StreamInfo::new(W as usize, H as usize, Cfa::parse("RG/GB").unwrap());
    i.sensor_name = "davis346-color".into();
    i
}

/// The stream cut into batches of 65536 events, as `convert` passes them.
fn batches(ev: &EventBatch) -> Vec<EventBatch> {
    (0..ev.len())
        .step_by(1 << 16)
        .map(|start| {
            let end = ev.len().min(start + (1 << 16));
            ev.slice(start..end)
        })
        .collect()
}

/// Writes the batches to `path` (through a temporary file and a rename, as every sink does).
fn write(path: &Path, format: &str, batches: &[EventBatch]) {
    let opts = SinkOptions {
        format: Some(format.parse().unwrap()),
        compression: None,
        outputs: chromadvs::io::output::Outputs::new(true),
        message_split: None,
    };
    let mut sink = create_sink(path, &opts, &info()).unwrap();
    for b in batches {
        sink.write_batch(b).unwrap();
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
    let ev = batches(&events());
    let dir = shared::bench_dir();
    let mut g = c.benchmark_group("formats_aedat");
    g.throughput(Throughput::Elements(EVENTS as u64));
    g.sample_size(10);
    for format in ["aedat2", "aedat3"] {
        let path = dir.path().join(format!("bench_{format}.aedat"));
        // Each iteration writes a new file, as a conversion does; removing the previous one is set-up, not
        // timed (replacing an existing file makes ext4 flush it to disk during the rename).
        let mut k = 0u64;
        g.bench_function(format!("{format}_write"), |b| {
            b.iter_batched(
                || {
                    let _ = std::fs::remove_file(dir.path().join(format!("w{format}{k}.aedat")));
                    k += 1;
                    dir.path().join(format!("w{format}{k}.aedat"))
                },
                |out| write(&out, format, &ev),
                BatchSize::PerIteration,
            )
        });
        let _ = std::fs::remove_file(dir.path().join(format!("w{format}{k}.aedat")));
        write(&path, format, &ev);
        assert_eq!(read(&path), EVENTS);
        g.bench_function(format!("{format}_read"), |b| b.iter(|| read(&path)));
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
