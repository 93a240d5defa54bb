//! Helpers shared by the format tests (test builds only): the real recordings in `../shared/data/real/`,
//! faery's column digests, stream metadata using every header field, and round trips through a writer
//! and back through format detection, written in given batches and read in bounded ones.

use crate::event::EventBatch;
use crate::formats::{create_sink, EventSink, EventSource, Format, SinkOptions, StreamInfo};
use crate::sensor::Cfa;
use std::path::{Path, PathBuf};

/// A batch from `(t, x, y, on)` tuples.
pub(crate) use crate::event::batch_of as batch;

/// The folder of real recordings, `../shared/data/real/` beside the repository.
pub(crate) fn real_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real")
}

/// The path of the real recording `name`, or None (with a note) when it is absent.
pub(crate) fn real_path(name: &str) -> Option<PathBuf> {
    let p = real_dir().join(name);
    if p.exists() {
        Some(p)
    } else {
        crate::test_skips::skip(&format!("skipping: {} not found", p.display()));
        None
    }
}

/// The bytes of the real recording `name`, or None (with a note) when it is absent.
pub(crate) fn real_sample(name: &str) -> Option<Vec<u8>> {
    let p = real_dir().join(name);
    match std::fs::read(&p) {
        Ok(b) => Some(b),
        Err(_) => {
            crate::test_skips::skip(&format!("skipping: {} not found", p.display()));
            None
        }
    }
}

/// faery's SHA3-224 digests of the t (u64 LE), x, y (u16 LE) and on (u8) columns.
pub(crate) fn digests(b: &EventBatch) -> [String; 4] {
    use sha3::{Digest, Sha3_224};
    let mut d = [Sha3_224::new(), Sha3_224::new(), Sha3_224::new(), Sha3_224::new()];
    for i in 0..b.len() {
        d[0].update((b.t[i] as u64).to_le_bytes());
        d[1].update(b.x[i].to_le_bytes());
        d[2].update(b.y[i].to_le_bytes());
        d[3].update([b.p[i] as u8]);
    }
    d.map(|h| h.finalize().iter().map(|b| format!("{b:02x}")).collect())
}

/// Stream metadata using every field our header lines carry.
pub(crate) fn rich_info(w: usize, h: usize) -> StreamInfo {
    let mut info = StreamInfo::new(w, h, Cfa::parse("RG/BW").unwrap());
    info.sensor_name = "test sensor".into();
    info.theta_on = 0.25;
    info.theta_off = 0.3;
    info.params = vec![("seed".into(), "7".into()), ("a=b".into(), "x\ny".into())];
    info
}

/// A writer's `create` function.
pub(crate) type Create = fn(&Path, &StreamInfo, &SinkOptions) -> crate::Result<Box<dyn EventSink>>;

/// `events` cut at the (sorted) offsets `cuts`: the batches a writer is given.
pub(crate) fn split_at(events: &EventBatch, cuts: &[usize]) -> Vec<EventBatch> {
    let mut batches = Vec::with_capacity(cuts.len() + 1);
    let mut from = 0;
    for &c in cuts.iter().chain([&events.len()]) {
        batches.push(events.slice(from..c));
        from = c;
    }
    batches
}

/// Writes `batches` to `path` through [`create_sink`] with `opts` and finishes the file.
pub(crate) fn write_with(
    path: &Path,
    opts: &SinkOptions,
    info: &StreamInfo,
    batches: &[EventBatch],
) -> crate::Result<()> {
    let mut sink = create_sink(path, opts, info)?;
    for b in batches {
        sink.write_batch(b)?;
    }
    sink.finish()
}

/// Writes `batches` to `path` in `format` (its default compression).
pub(crate) fn write_as(path: &Path, format: Format, info: &StreamInfo, batches: &[EventBatch]) -> crate::Result<()> {
    let opts = SinkOptions {
        format: Some(format),
        ..Default::default()
    };
    write_with(path, &opts, info, batches)
}

/// Reads `src` to the end asking for at most `max` events a call, checking that no call gives more.
pub(crate) fn read_in_batches(src: &mut dyn EventSource, max: usize) -> EventBatch {
    let mut back = EventBatch::default();
    loop {
        let n = src.read_batch(&mut back, max).unwrap();
        assert!(n <= max, "read_batch gave {n} events when asked for at most {max}");
        if n == 0 {
            return back;
        }
    }
}
