//! What the format benchmarks share: the stream they time, the loops that write and read it (batches of
//! 65536 events, as `convert` passes them), and the temporary folder they write to, in memory
//! (`/dev/shm`) where there is one, so a benchmark measures encoding and decoding, not the disk (on ext4
//! a file replaced by rename also starts its write-back, which would dominate). Shared by `#[path]`
//! include.

#![allow(dead_code)]

use chromadvs::formats::{create_sink, open_source, Compression, SinkOptions, SourceOptions, StreamInfo};
use chromadvs::EventBatch;
use std::path::Path;

/// Events per batch written and read: what `convert` passes.
pub const BATCH: usize = 1 << 16;

/// Options writing `format` (a `--format` name) with `compression` (a `--compression` name; `None`: the
/// format's default), allowed to replace an existing file.
pub fn sink_options(format: &str, compression: Option<&str>) -> SinkOptions {
    let format = format.parse().unwrap();
    SinkOptions {
        format: Some(format),
        compression: compression.map(|c| Compression::parse(c, format).unwrap()),
        outputs: chromadvs::io::output::Outputs::new(true),
        message_split: None,
    }
}

/// Writes `ev` to `path` in batches of [`BATCH`] events copied into one reused batch, as `convert` does.
pub fn write_stream(path: &Path, opts: &SinkOptions, info: &StreamInfo, ev: &EventBatch) {
    let mut sink = create_sink(path, opts, info).unwrap();
    let mut batch = EventBatch::with_capacity(BATCH);
    for start in (0..ev.len()).step_by(BATCH) {
        batch.clear();
        batch.extend_from(ev, start..ev.len().min(start + BATCH));
        sink.write_batch(&batch).unwrap();
    }
    sink.finish().unwrap();
}

/// Writes batches already cut (see [`cut`]) to `path`.
pub fn write_batches(path: &Path, opts: &SinkOptions, info: &StreamInfo, batches: &[EventBatch]) {
    let mut sink = create_sink(path, opts, info).unwrap();
    for b in batches {
        sink.write_batch(b).unwrap();
    }
    sink.finish().unwrap();
}

/// `ev` cut into batches of [`BATCH`] events.
pub fn cut(ev: &EventBatch) -> Vec<EventBatch> {
    (0..ev.len())
        .step_by(BATCH)
        .map(|start| ev.slice(start..ev.len().min(start + BATCH)))
        .collect()
}

/// Reads the whole of `path` in batches of [`BATCH`] events; returns the count.
pub fn read_count(path: &Path, opts: &SourceOptions) -> usize {
    let mut src = open_source(path, opts).unwrap();
    let mut batch = EventBatch::with_capacity(BATCH);
    let mut n = 0;
    loop {
        batch.clear();
        let k = src.read_batch(&mut batch, BATCH).unwrap();
        if k == 0 {
            return n;
        }
        n += k;
    }
}

/// `one` repeated `copies` times end to end, each copy shifted by the recording's span plus 1 µs.
pub fn repeated(one: &EventBatch, copies: i64) -> EventBatch {
    let span = one.t[one.len() - 1] - one.t[0] + 1;
    let mut ev = EventBatch::with_capacity(copies as usize * one.len());
    for k in 0..copies {
        ev.t.extend(one.t.iter().map(|&t| t + k * span));
        ev.x.extend_from_slice(&one.x);
        ev.y.extend_from_slice(&one.y);
        ev.p.extend_from_slice(&one.p);
    }
    ev
}

/// A fresh temporary folder, in memory where possible.
pub fn bench_dir() -> tempfile::TempDir {
    let shm = Path::new("/dev/shm");
    if shm.is_dir() {
        tempfile::tempdir_in(shm).expect("temporary folder in /dev/shm")
    } else {
        tempfile::tempdir().expect("temporary folder")
    }
}

/// `n` time-ordered events at uniformly random pixels of a `w × h` sensor from a fixed-seed xorshift
/// generator, the first after `t0` µs and each 0 to `max_step_us` µs after the one before: the format
/// benchmarks' stream.
pub fn random_stream(n: usize, w: u16, h: u16, t0: i64, max_step_us: u64) -> chromadvs::EventBatch {
    let mut s = 0x2545_F491_4F6C_DD1Du64;
    let mut next = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        s
    };
    let mut b = chromadvs::EventBatch::with_capacity(n);
    let mut t = t0;
    for _ in 0..n {
        let r = next();
        t += (r % (max_step_us + 1)) as i64;
        b.t.push(t);
        b.x.push(((r >> 8) % w as u64) as u16);
        b.y.push(((r >> 24) % h as u64) as u16);
        b.p.push((r >> 40) & 1 == 1);
    }
    b
}
