//! AEDAT 2.0 and AEDAT 3.1 throughput: writing and reading 4 million events of a realistic stream
//! (time-ordered, random pixels on a 346×260 colour DAVIS, 0–6 µs apart, in batches of 65536), through a
//! 32 MB file in an in-memory temporary folder (`/dev/shm`, see `common/formats.rs`: this measures encoding,
//! decoding and the kernel's copies, not the disk). Throughput is in events per second (criterion's "elements").

#[path = "common/formats.rs"]
mod shared;

use chromadvs::formats::{SourceOptions, StreamInfo};
use chromadvs::sensor::Cfa;
use chromadvs::EventBatch;
use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};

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

fn bench(c: &mut Criterion) {
    let ev = shared::cut(&events());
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
                |out| shared::write_batches(&out, &shared::sink_options(format, None), &info(), &ev),
                BatchSize::PerIteration,
            )
        });
        let _ = std::fs::remove_file(dir.path().join(format!("w{format}{k}.aedat")));
        shared::write_batches(&path, &shared::sink_options(format, None), &info(), &ev);
        let read = || shared::read_count(&path, &SourceOptions::default());
        assert_eq!(read(), EVENTS);
        g.bench_function(format!("{format}_read"), |b| b.iter(read));
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
