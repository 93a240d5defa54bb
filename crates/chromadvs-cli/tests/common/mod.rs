//! Shared helpers for the end-to-end and peer tests.
#![allow(dead_code)]

use chromadvs::EventBatch;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The `chromadvs` binary under test.
pub fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_chromadvs"))
}

/// Runs the binary with `args`.
pub fn run(args: &[&str]) -> Output {
    bin().args(args).output().expect("the chromadvs binary runs")
}

/// Asserts success, showing stderr otherwise.
pub fn ok(o: &Output) {
    assert!(
        o.status.success(),
        "exit {:?}, stderr:\n{}",
        o.status.code(),
        String::from_utf8_lossy(&o.stderr)
    );
}

/// The repository root.
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// `../shared/data/real/NAME`, or None (with a note) when the shared folder is absent.
pub fn real_sample(name: &str) -> Option<PathBuf> {
    let p = repo_root().join("../shared/data/real").join(name);
    if p.exists() {
        Some(p)
    } else {
        chromadvs::test_skips::skip(&format!("skipping: {} not found", p.display()));
        None
    }
}

/// The Python interpreter with the peer packages ([`chromadvs::test_skips::peer_python`]).
pub fn peer_python() -> Option<PathBuf> {
    chromadvs::test_skips::peer_python(
        "skipping peer test: no Python with the peer packages (run .ci/run or set CHROMADVS_PEER_PYTHON)",
    )
}

/// Runs `scripts/peers/SCRIPT` with the peer Python and `args`; panics with its output on failure.
/// Returns its stdout.
pub fn run_peer(python: &Path, script: &str, args: &[&str]) -> String {
    let path = repo_root().join("scripts/peers").join(script);
    let o = Command::new(python)
        .arg(&path)
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(
        o.status.success(),
        "{script} {args:?} failed (exit {:?}):\nstdout:\n{}\nstderr:\n{}",
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// A 64-bit linear congruential generator (Knuth's MMIX constants) giving 31-bit draws: a fixed,
/// dependency-free sequence for test data.
pub fn lcg(seed: u64) -> impl FnMut() -> u32 {
    let mut s = seed;
    move || {
        s = s
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (s >> 33) as u32
    }
}

/// A time-ordered random stream (fixed seed) with pixels biased to the sensor's edges.
pub fn stream(n: usize, w: u16, h: u16, t0: i64, seed: u64) -> EventBatch {
    let mut next = lcg(seed);
    let mut b = EventBatch::with_capacity(n);
    let mut t = t0;
    for _ in 0..n {
        t += (next() % 7) as i64;
        let pick = |r: u32, side: u16| match r % 10 {
            0 => 0,
            1 => side - 1,
            _ => (r / 10 % side as u32) as u16,
        };
        b.t.push(t);
        b.x.push(pick(next(), w));
        b.y.push(pick(next(), h));
        b.p.push(next().is_multiple_of(2));
    }
    b
}

/// The columns the peer script wrote.
pub fn columns(dir: &Path) -> EventBatch {
    let bytes = |name: &str| std::fs::read(dir.join(name)).unwrap();
    EventBatch {
        t: bytes("t.i64")
            .chunks_exact(8)
            .map(|c| i64::from_le_bytes(c.try_into().unwrap()))
            .collect(),
        x: bytes("x.u16")
            .chunks_exact(2)
            .map(|c| u16::from_le_bytes([c[0], c[1]]))
            .collect(),
        y: bytes("y.u16")
            .chunks_exact(2)
            .map(|c| u16::from_le_bytes([c[0], c[1]]))
            .collect(),
        p: bytes("p.u8").iter().map(|&v| v != 0).collect(),
    }
}

/// The first index where two streams differ, for a readable failure.
pub fn assert_same(what: &str, got: &EventBatch, want: &EventBatch) {
    assert_eq!(got.len(), want.len(), "{what}: event count");
    if let Some(i) = (0..got.len()).find(|&i| got.get(i) != want.get(i)) {
        panic!("{what}: event {i} is {:?}, expected {:?}", got.get(i), want.get(i));
    }
}

/// A path as `&str`, for argument lists.
pub fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Writes an AEDAT 4 file on an 8 × 5 mono sensor holding 300 events (pixel (i % 8, i % 5) at
/// 1000 + 10 i µs), 40 IMU samples every 70 µs and 7 triggers every 300 µs, and returns them.
pub fn aedat4_with_side_streams(
    path: &Path,
) -> (
    EventBatch,
    Vec<chromadvs::formats::ImuSample>,
    Vec<chromadvs::formats::Trigger>,
) {
    use chromadvs::formats::{create_sink, ImuSample, SinkOptions, StreamInfo, Trigger};
    let mut b = EventBatch::default();
    for i in 0..300i64 {
        b.t.push(1000 + 10 * i);
        b.x.push((i % 8) as u16);
        b.y.push((i % 5) as u16);
        b.p.push(i % 2 == 0);
    }
    let imu: Vec<ImuSample> = (0..40)
        .map(|k| ImuSample {
            t_us: 1000 + 70 * k,
            temperature_c: 30.0 + k as f32 * 0.125,
            accel_g: [0.5, -1.0, k as f32],
            gyro_dps: [1.5, 2.5, -3.5],
            mag_ut: [0.0, 0.25, 7.0],
        })
        .collect();
    let triggers: Vec<Trigger> = (0..7)
        .map(|k| Trigger {
            t_us: 1500 + 300 * k,
            kind: (k % 3 + 1) as i8,
        })
        .collect();
    let mut sink = create_sink(path, &SinkOptions::default(), &StreamInfo::mono(8, 5)).unwrap();
    sink.write_batch(&b).unwrap();
    sink.write_imu(&imu).unwrap();
    sink.write_triggers(&triggers).unwrap();
    sink.finish().unwrap();
    (b, imu, triggers)
}
