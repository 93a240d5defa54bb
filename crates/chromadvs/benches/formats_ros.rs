//! ROS 1 bag and MCAP throughput, through a file in an in-memory temporary folder (`/dev/shm`, see
//! `common/formats.rs`: this measures encoding and decoding, not the disk). Streams:
//!
//! * `bag_*`, `mcap_dvs_*`, `mcap_evt3_*`: 4 million events, time-ordered, uniformly random pixels on a
//!   1280×720 sensor, 0–4 µs apart, written as `dvs_msgs/EventArray` in a ROS 1 bag, as
//!   `dvs_msgs/msg/EventArray` (CDR) in MCAP, and as `event_camera_msgs/msg/EventPacket` `evt3` in MCAP
//!   (random pixels are EVT 3.0's worst case), uncompressed chunks, messages at 1/30 s windows;
//! * `real_mcap_evt3_*`: the real evt3 recording `../shared/data/real/ros/evt3_640x480.bag` (343,474
//!   events) decoded, repeated 12 times end to end (4.1 million events), written and read as evt3 MCAP.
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

fn info(w: usize, h: usize) -> StreamInfo {
    StreamInfo::new(w, h, Cfa::mono())
}

/// Writes the stream in batches of 65536 events, as `convert` does.
fn write(path: &Path, format: &str, ev: &EventBatch, info: &StreamInfo) {
    let opts = SinkOptions {
        format: Some(format.parse().unwrap()),
        compression: None,
        outputs: chromadvs::io::output::Outputs::new(true),
        message_split: None,
    };
    let _ = std::fs::remove_file(path);
    let mut sink = create_sink(path, &opts, info).unwrap();
    for start in (0..ev.len()).step_by(1 << 16) {
        let end = ev.len().min(start + (1 << 16));
        sink.write_batch(&ev.slice(start..end)).unwrap();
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
    let ev = shared::random_stream(EVENTS, W, H, 1_000_000, 4);
    let dir = shared::bench_dir();
    let mut g = c.benchmark_group("formats_ros");
    g.throughput(Throughput::Elements(EVENTS as u64));
    g.sample_size(10);
    let i = info(W as usize, H as usize);
    for (name, format, ext) in [
        ("bag", "bag", "bag"),
        ("mcap_dvs", "mcap-dvs", "mcap"),
        ("mcap_evt3", "mcap", "mcap"),
    ] {
        let path = dir.path().join(format!("bench_{name}.{ext}"));
        g.bench_function(format!("{name}_write"), |b| b.iter(|| write(&path, format, &ev, &i)));
        write(&path, format, &ev, &i);
        assert_eq!(read(&path), EVENTS);
        g.bench_function(format!("{name}_read"), |b| b.iter(|| read(&path)));
    }
    let real = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../shared/data/real/ros/evt3_640x480.bag"
    ));
    if real.exists() {
        let one = read_all(open_source(real, &SourceOptions::default()).unwrap().as_mut()).unwrap();
        let span = one.t[one.len() - 1] - one.t[0] + 1;
        let mut ev = EventBatch::with_capacity(12 * one.len());
        for k in 0..12 {
            ev.t.extend(one.t.iter().map(|&t| t + k * span));
            ev.x.extend_from_slice(&one.x);
            ev.y.extend_from_slice(&one.y);
            ev.p.extend_from_slice(&one.p);
        }
        let i = info(640, 480);
        g.throughput(Throughput::Elements(ev.len() as u64));
        let path = dir.path().join("real_evt3.mcap");
        g.bench_function("real_mcap_evt3_write", |b| b.iter(|| write(&path, "mcap", &ev, &i)));
        write(&path, "mcap", &ev, &i);
        assert_eq!(read(&path), ev.len());
        g.bench_function("real_mcap_evt3_read", |b| b.iter(|| read(&path)));
    } else {
        eprintln!("{} not found: the real-stream cases are skipped", real.display());
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
