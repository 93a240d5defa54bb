//! DV AEDAT 4.0 throughput: writing and reading 4 million events of a realistic stream (time-ordered,
//! random pixels on a 1280×720 sensor, 0–6 µs apart, Unix-time timestamps) with each compression the
//! writer offers (LZ4, the default; Zstandard; none), through a file in an in-memory temporary folder (`/dev/shm`, see
//! `common/formats.rs`: this measures encoding, compression and decoding, not the disk). Packets are compressed and decompressed
//! on the rayon pool. Throughput is in events per second (criterion's "elements").

#[path = "common/formats.rs"]
mod shared;

use chromadvs::formats::{SourceOptions, StreamInfo};
use chromadvs::sensor::Cfa;
use chromadvs::EventBatch;
use criterion::{criterion_group, criterion_main, Criterion, Throughput};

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

fn bench(c: &mut Criterion) {
    let ev = events();
    let dir = shared::bench_dir();
    let mut g = c.benchmark_group("formats_aedat4");
    g.throughput(Throughput::Elements(EVENTS as u64));
    g.sample_size(10);
    for compression in ["lz4", "zstd", "none"] {
        let path = dir.path().join(format!("bench_{compression}.aedat4"));
        let opts = shared::sink_options("aedat4", Some(compression));
        let write = || shared::write_stream(&path, &opts, &info(), &ev);
        let read = || shared::read_count(&path, &SourceOptions::default());
        g.bench_function(format!("{compression}_write"), |b| b.iter(write));
        write();
        assert_eq!(read(), EVENTS);
        let size = std::fs::metadata(&path).unwrap().len();
        eprintln!(
            "aedat4 {compression}: {size} bytes, {:.2} bytes per event",
            size as f64 / EVENTS as f64
        );
        g.bench_function(format!("{compression}_read"), |b| b.iter(read));
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
