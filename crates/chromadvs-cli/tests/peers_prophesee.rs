//! Peer tests for Prophesee EVT 2.0, EVT 3.0 and DAT against faery 0.7.1 (the only maintained
//! reader and writer of all three in the peer environment; expelliarmus is not installed): files our library
//! writes are decoded by faery and must give the same events one by one, and files faery writes (with and
//! without its `% t0` / `% T0` offset) must decode to the events faery was given. Also checks faery's reading
//! of the real EVT 3.0 sample against ours. The scripts are `scripts/peers/prophesee_faery_*.py`.
//!
//! What faery cannot do, and so is not asked of it: its EVT 3.0 writer and reader lose time beyond 2^24 µs
//! (16.8 s) when no `% t0` brings the times under it (it only counts a wrap on a TIME_HIGH drop of more than
//! 4094, and its own writer steps by 1024), so faery-written EVT 3.0 files here span less than 16.8 s after
//! t0. Its EVT readers clamp time to be non-decreasing, so the streams given to it are time-ordered.

mod common;

use common::assert_same;

use chromadvs::formats::{create_sink, open_source, read_all, SinkOptions, SourceOptions, StreamInfo};
use chromadvs::sensor::Cfa;
use chromadvs::EventBatch;
use std::path::Path;

/// A time-ordered random stream (fixed seed): steps of 0 to `max_dt` µs (0 often, so EVT 3.0 vectors form),
/// runs of neighbouring pixels on one row, and pixels on the sensor's last row and column.
fn stream(n: usize, w: u16, h: u16, t0: i64, max_dt: u32, seed: u64) -> EventBatch {
    let mut next = common::lcg(seed);
    let mut b = EventBatch::with_capacity(n);
    let (mut t, mut x, mut y) = (t0, 0u16, 0u16);
    for _ in 0..n {
        if !next().is_multiple_of(3) {
            t += (next() % (max_dt + 1)) as i64;
        }
        match next() % 10 {
            0 => x = w - 1,
            1 => y = h - 1,
            2..=4 if x + 2 < w => x += 1 + (next() % 2) as u16,
            _ => {
                x = (next() % w as u32) as u16;
                y = (next() % h as u32) as u16;
            }
        }
        b.t.push(t);
        b.x.push(x);
        b.y.push(y);
        b.p.push(next().is_multiple_of(2));
    }
    b
}

fn write(path: &Path, format: &str, info: &StreamInfo, events: &EventBatch) {
    let opts = SinkOptions {
        format: Some(format.parse().unwrap()),
        compression: None,
        // Tests write the same path more than once.
        outputs: chromadvs::io::output::Outputs::new(true),
        message_split: None,
    };
    let mut sink = create_sink(path, &opts, info).unwrap();
    // Several batches, as a streaming producer would send them.
    for c in (0..events.len()).step_by(4099) {
        let end = (c + 4099).min(events.len());
        let part = events.slice(c..end);
        sink.write_batch(&part).unwrap();
    }
    sink.finish().unwrap();
}

/// Packed 13-byte records (t u64, x u16, y u16, on u8), the scripts' exchange format.
fn pack(b: &EventBatch) -> Vec<u8> {
    let mut v = Vec::with_capacity(b.len() * 13);
    for i in 0..b.len() {
        v.extend_from_slice(&(b.t[i] as u64).to_le_bytes());
        v.extend_from_slice(&b.x[i].to_le_bytes());
        v.extend_from_slice(&b.y[i].to_le_bytes());
        v.push(b.p[i] as u8);
    }
    v
}

fn unpack(bytes: &[u8]) -> EventBatch {
    assert_eq!(bytes.len() % 13, 0);
    let mut b = EventBatch::with_capacity(bytes.len() / 13);
    for c in bytes.chunks_exact(13) {
        b.t.push(u64::from_le_bytes(c[0..8].try_into().unwrap()) as i64);
        b.x.push(u16::from_le_bytes([c[8], c[9]]));
        b.y.push(u16::from_le_bytes([c[10], c[11]]));
        b.p.push(c[12] != 0);
    }
    b
}

fn faery_read(py: &Path, file: &Path, dir: &Path) -> EventBatch {
    let out = dir.join("faery_read.bin");
    let json = common::run_peer(
        py,
        "prophesee_faery_read.py",
        &[file.to_str().unwrap(), out.to_str().unwrap()],
    );
    let b = unpack(&std::fs::read(&out).unwrap());
    assert!(json.contains(&format!("\"n\": {}", b.len())), "{json}");
    b
}

fn ours_read(file: &Path) -> (EventBatch, StreamInfo) {
    let mut src = open_source(file, &SourceOptions::default()).unwrap();
    let b = read_all(src.as_mut()).unwrap();
    (b, src.info().clone())
}

/// Streams for our writer: small times, one crossing the format's wrap, Unix-epoch µs.
fn our_cases(format: &str) -> Vec<(&'static str, EventBatch)> {
    let wrap_start = match format {
        "evt2" => (1i64 << 34) - 300_000,
        "evt3" => (1i64 << 24) - 300_000,
        _ => (1i64 << 32) - 300_000,
    };
    let mut long = stream(30_000, 1280, 720, wrap_start, 40, 3);
    // A 40 s gap (more than two EVT 3.0 periods) in the middle.
    for t in &mut long.t[15_000..] {
        *t += 40_000_000;
    }
    vec![
        ("small times", stream(60_000, 1280, 720, 1_000, 6, 1)),
        ("across the wrap, with a gap", long),
        ("unix epoch", stream(20_000, 1280, 720, 1_700_000_000_123_456, 9, 2)),
    ]
}

#[test]
fn faery_reads_what_we_write() {
    let Some(py) = common::peer_python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let mut info = StreamInfo::new(1280, 720, Cfa::parse("RG/GB").unwrap());
    info.sensor_name = "prophesee test".into();
    info.theta_on = 0.2;
    info.params = vec![("seed".into(), "1".into())];
    for (format, ext) in [("evt2", "raw"), ("evt3", "raw"), ("dat", "dat")] {
        for (case, events) in our_cases(format) {
            let path = dir.path().join(format!("ours_{format}.{ext}"));
            write(&path, format, &info, &events);
            let theirs = faery_read(&py, &path, dir.path());
            assert_same(&format!("faery reading our {format} ({case})"), &theirs, &events);
            let (back, info2) = ours_read(&path);
            assert_same(&format!("our {format} ({case})"), &back, &events);
            assert_eq!(info2, info);
        }
    }
}

#[test]
fn we_read_what_faery_writes() {
    let Some(py) = common::peer_python() else { return };
    let dir = tempfile::tempdir().unwrap();
    for (version, ext, format) in [("evt2", "raw", "evt2"), ("evt3", "raw", "evt3"), ("dat2", "dat", "dat")] {
        let cases = [
            // Without t0, faery's EVT 3.0 only holds times under 2^24 µs; DAT under 2^32.
            ("zero_t0=False", "0", stream(50_000, 640, 480, 20_000, 20, 5)),
            (
                "zero_t0=True, unix epoch",
                "1",
                stream(50_000, 640, 480, 1_700_000_000_000_000, 20, 6),
            ),
            ("zero_t0=True, small", "1", stream(3_000, 640, 480, 123, 3, 7)),
        ];
        for (case, zero_t0, events) in cases {
            let packed = dir.path().join("in.bin");
            std::fs::write(&packed, pack(&events)).unwrap();
            let path = dir.path().join(format!("faery_{version}.{ext}"));
            common::run_peer(
                &py,
                "prophesee_faery_write.py",
                &[
                    packed.to_str().unwrap(),
                    "640",
                    "480",
                    version,
                    zero_t0,
                    path.to_str().unwrap(),
                ],
            );
            let mut src = open_source(&path, &SourceOptions::default()).unwrap();
            assert_eq!(src.format(), format);
            assert_eq!((src.info().width, src.info().height), (640, 480));
            assert!(src.info().cfa.is_mono());
            let back = read_all(src.as_mut()).unwrap();
            assert_same(&format!("our reading of faery's {version} ({case})"), &back, &events);
        }
    }
}

#[test]
fn faery_and_we_agree_on_the_real_samples() {
    let Some(py) = common::peer_python() else { return };
    let dir = tempfile::tempdir().unwrap();
    // EVT 2.0 (Gen3): identical, times included.
    if let Some(p) = common::real_sample("gen3_evt2.raw") {
        let (ours, info) = ours_read(&p);
        assert_eq!((info.width, info.height), (640, 480));
        assert_same("gen3_evt2.raw", &ours, &faery_read(&py, &p, dir.path()));
    }
    // EVT 3.0 (Gen4.1): x, y and polarity are identical. faery keeps the larger time base at each TIME_LOW
    // word, so where the stream's TIME_LOW steps back (811 then 800 in the same time-high) its times stay
    // up to 11 µs later than the encoded ones we return, and never earlier.
    if let Some(p) = common::real_sample("gen41_evt3.raw") {
        let (ours, info) = ours_read(&p);
        assert_eq!((info.width, info.height), (1280, 720));
        let theirs = faery_read(&py, &p, dir.path());
        assert_eq!(ours.len(), theirs.len());
        assert_eq!((&ours.x, &ours.y, &ours.p), (&theirs.x, &theirs.y, &theirs.p));
        let late: Vec<i64> = ours.t.iter().zip(&theirs.t).map(|(a, b)| b - a).collect();
        assert!(
            late.iter().all(|&d| (0..=16).contains(&d)),
            "faery's times differ by more than the TIME_LOW steps"
        );
        assert!(late.contains(&0) && late.iter().any(|&d| d > 0));
        assert_eq!(
            (ours.t[0], *ours.t.last().unwrap(), *theirs.t.last().unwrap()),
            (11_718_656, 11_727_457, 11_727_467)
        );
    }
}
