//! Every decoder against truncated and corrupted input: the real recordings in `../shared/data/real/` and
//! files our own writers produce, cut at many offsets and mutated at random (seeded, so reproducible). Each
//! decode must either fail with an error or give events that all lie on the sensor; a panic fails the test.

use super::fuzzing::{checked_decode, Mutator, Outcome};
use super::{create_sink, open_input, read_all, Input, SinkOptions, SourceOptions, StreamInfo};
use crate::error::Error;
use crate::event::EventBatch;
use crate::limits::Limits;
use crate::sensor::Cfa;

use super::test_support::real_dir;

/// Cuts: every offset in the first 256 bytes (headers), then `spread` offsets evenly over the rest.
fn cut_offsets(len: usize, spread: usize) -> Vec<usize> {
    let mut v: Vec<usize> = (0..len.min(256)).collect();
    for k in 0..spread {
        v.push(256.min(len) + (len.saturating_sub(256)) * k / spread.max(1));
    }
    v.push(len.saturating_sub(1));
    v.sort_unstable();
    v.dedup();
    v
}

fn hammer(name: &str, bytes: &[u8], opts: &SourceOptions, seed: u64, cuts: usize, mutations: usize) {
    let check = |what: String, data: Vec<u8>| {
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| checked_decode(name, data, opts)));
        match r {
            Ok(Ok(_)) => {}
            Ok(Err(violation)) => panic!("{name}, {what}: {violation}"),
            Err(_) => panic!("{name}, {what}: the decoder panicked"),
        }
    };
    for at in cut_offsets(bytes.len(), cuts) {
        check(format!("truncated at byte {at}"), bytes[..at].to_vec());
    }
    let mut m = Mutator::new(seed);
    for k in 0..mutations {
        check(format!("mutation {k} (seed {seed})"), m.mutate(bytes));
    }
}

/// Fewer iterations in debug builds, where decoding is many times slower.
fn scale(n: usize) -> usize {
    if cfg!(debug_assertions) {
        n / 8
    } else {
        n
    }
}

#[test]
fn real_recordings_decode_then_survive_truncation_and_corruption() {
    let samples = [
        ("dvxplorer_sample.aedat4", 111_954u64),
        ("gen3_evt2.raw", 521_252),
        ("gen41_evt3.raw", 219_596),
        ("ncars_sample.dat", 2_009),
        ("ros/evt3_640x480.bag", 343_474),
        ("ros/libcaer_cmp_davis346/test_events_2_0.mcap", 571_266),
        ("ros/libcaer_rollover/libcaer_rollover_0.db3", 334_331),
    ];
    let dir = real_dir();
    if !dir.exists() {
        crate::test_skips::skip(&format!("skipping: {} not found", dir.display()));
        return;
    }
    for (i, (name, count)) in samples.iter().enumerate() {
        let bytes = std::fs::read(dir.join(name)).unwrap();
        let opts = SourceOptions::default();
        assert_eq!(
            checked_decode(name, bytes.clone(), &opts).unwrap(),
            Outcome::Events(*count),
            "{name} decodes whole"
        );
        hammer(name, &bytes, &opts, 1000 + i as u64, scale(200), scale(300));
    }
}

fn random_stream(n: usize, w: u16, h: u16, seed: u64) -> EventBatch {
    let mut m = Mutator::new(seed);
    let mut b = EventBatch::with_capacity(n);
    let mut t = 1_000_000i64;
    for _ in 0..n {
        t += m.below(40) as i64;
        b.t.push(t);
        b.x.push(m.below(w as usize) as u16);
        b.y.push(m.below(h as usize) as u16);
        b.p.push(m.below(2) == 1);
    }
    b
}

/// The formats our writers produce, with a file name for each.
const WRITTEN: [(&str, &str); 16] = [
    ("txt", "ev.txt"),
    ("csv", "ev.csv"),
    ("aedat2", "ev.aedat"),
    ("aedat3", "ev3.aedat"),
    ("aedat4", "ev.aedat4"),
    ("evt2", "ev2.raw"),
    ("evt3", "ev3.raw"),
    ("dat", "ev.dat"),
    ("h5", "ev.h5"),
    ("h5-v2e", "ev_v2e.h5"),
    ("h5-dsec", "ev_dsec.h5"),
    ("npy", "ev.npy"),
    ("npz", "ev.npz"),
    ("bag", "ev.bag"),
    ("mcap", "ev.mcap"),
    ("mcap-dvs", "ev_dvs.mcap"),
];

/// `events` written by our writer of `format` to `dir/file`; returns the file's bytes.
fn written(dir: &std::path::Path, format: &str, file: &str, events: &EventBatch) -> Vec<u8> {
    let mut info = StreamInfo::new(346, 260, Cfa::parse("RG/GB").unwrap());
    info.sensor_name = "davis346-color".into();
    info.theta_on = 0.2;
    info.theta_off = 0.2;
    let path = dir.join(file);
    let opts = SinkOptions {
        format: Some(format.parse().unwrap()),
        compression: None,
        ..Default::default()
    };
    let mut sink = create_sink(&path, &opts, &info).unwrap_or_else(|e| panic!("{format}: {e}"));
    sink.write_batch(events).unwrap();
    sink.finish().unwrap();
    std::fs::read(&path).unwrap()
}

#[test]
fn written_files_survive_truncation_and_corruption() {
    let dir = tempfile::tempdir().unwrap();
    let events = random_stream(3000, 346, 260, 7);
    for (i, (format, file)) in WRITTEN.iter().enumerate() {
        let bytes = written(dir.path(), format, file, &events);
        // Formats without geometry in the file get it from the options, as a user would pass it.
        let src_opts = SourceOptions {
            sensor_size: Some((346, 260)),
            ..Default::default()
        };
        assert_eq!(
            checked_decode(file, bytes.clone(), &src_opts).unwrap(),
            Outcome::Events(3000),
            "{format} round trip count"
        );
        hammer(file, &bytes, &src_opts, 2000 + i as u64, scale(150), scale(300));
    }
}

/// Decodes `bytes` as `file` with the budget `limits`: the events read, or the first error.
fn decode_with(file: &str, bytes: Vec<u8>, limits: &Limits) -> crate::error::Result<u64> {
    let opts = SourceOptions {
        sensor_size: Some((346, 260)),
        limits: limits.clone(),
        ..Default::default()
    };
    let mut src = open_input(Input::from_bytes(file, bytes), &opts)?;
    Ok(read_all(src.as_mut())?.len() as u64)
}

/// Every reader takes its buffers from the run's budget: with 1 KiB (less than any reader's read buffer
/// for these 3000-event files) each fails with a limit error, not a panic or an allocation; with 32 MiB
/// each reads the whole file; and dropping the source gives every byte back.
#[test]
fn every_reader_reserves_its_buffers_from_the_budget() {
    let dir = tempfile::tempdir().unwrap();
    let events = random_stream(3000, 346, 260, 11);
    for (format, file) in WRITTEN {
        let bytes = written(dir.path(), format, file, &events);
        let tiny = Limits::with_max_bytes(1024);
        match decode_with(file, bytes.clone(), &tiny) {
            Err(Error::Limit { what, .. }) => {
                assert!(what.starts_with(file), "{format}: the limit names the file: {what}")
            }
            other => panic!("{format} with a 1 KiB budget: expected a limit error, got {other:?}"),
        }
        assert_eq!(
            tiny.reserved(),
            0,
            "{format}: a failed open gives its reservations back"
        );
        let enough = Limits::with_max_bytes(32 << 20);
        assert_eq!(
            decode_with(file, bytes, &enough).unwrap(),
            3000,
            "{format} with a 32 MiB budget"
        );
        assert_eq!(
            enough.reserved(),
            0,
            "{format}: a dropped source gives its reservations back"
        );
    }
}

/// A header's claim is checked against what the budget has left, summed over the run: an AEDAT 4
/// IOHeader of 2 MiB (within the format's 16 MiB bound) is refused when 3 of a 4 MiB budget are held
/// elsewhere, and read once they are given back.
#[test]
fn a_header_claim_is_reserved_from_what_the_run_has_left() {
    let dir = tempfile::tempdir().unwrap();
    let events = random_stream(100, 346, 260, 3);
    let bytes = written(dir.path(), "aedat4", "ev.aedat4", &events);
    // Pad the IOHeader: its size field says 2 MiB more, and the description gains trailing bytes the
    // FlatBuffer parser never reaches. The patched file is only opened, so its contents past the header
    // do not matter; what matters is that the claim is reserved before it is read.
    let n = u32::from_le_bytes(bytes[14..18].try_into().unwrap()) as usize;
    let mut big = bytes[..18 + n].to_vec();
    big[14..18].copy_from_slice(&((n + (2 << 20)) as u32).to_le_bytes());
    big.resize(18 + n + (2 << 20), 0);
    big.extend_from_slice(&bytes[18 + n..]);
    let limits = Limits::with_max_bytes(4 << 20);
    let elsewhere = limits.hold(3 << 20, "another reader").unwrap();
    match decode_with("big.aedat4", big.clone(), &limits) {
        Err(Error::Limit { what, problem, .. }) => {
            assert!(what.contains("IOHeader of"), "{what}");
            assert!(problem.contains("3.0 MiB of it already in use"), "{problem}");
        }
        other => panic!("expected a limit error, got {other:?}"),
    }
    drop(elsewhere);
    let opts = SourceOptions {
        limits: limits.clone(),
        ..Default::default()
    };
    // With the budget free the header is read (then rejected or accepted on its content, never for
    // its size).
    if let Err(e) = open_input(Input::from_bytes("big.aedat4", big), &opts) {
        assert!(!matches!(e, Error::Limit { .. }), "{e}");
    }
    assert_eq!(limits.reserved(), 0);
}

/// A binary file cut inside its event data is a truncated file, whatever the format: the error's kind
/// says so (a fuzzer, or a caller waiting for a file still being written, can tell it from corruption).
/// Of 16 consecutive cuts at least one lands inside a record or packet (the largest record here is 16
/// bytes); a cut on a record boundary of a format without an event count may read as a shorter file.
#[test]
fn a_file_cut_inside_its_data_is_truncated() {
    let dir = tempfile::tempdir().unwrap();
    let events = random_stream(3000, 346, 260, 5);
    for (format, file) in WRITTEN {
        if matches!(format, "txt" | "csv" | "npz") {
            // Text cut at a line end is a shorter valid file; a zip archive's directory is at its end.
            continue;
        }
        let bytes = written(dir.path(), format, file, &events);
        let mut errors = 0;
        for cut in bytes.len() * 2 / 3..bytes.len() * 2 / 3 + 16 {
            if let Err(e) = decode_with(file, bytes[..cut].to_vec(), &Limits::default()) {
                assert_eq!(
                    e.kind(),
                    crate::error::ErrorKind::Truncated,
                    "{format} cut at {cut}: {e}"
                );
                errors += 1;
            }
        }
        assert!(errors > 0, "{format}: no cut was reported");
    }
}

/// Our bags and MCAP files with APS frames (`sensor_msgs/Image`) beside the events survive truncation
/// and corruption like the others; and under a small budget every byte the frames held comes back when
/// the source is dropped with its frames untaken.
#[test]
fn ros_files_with_frames_survive_truncation_corruption_and_small_budgets() {
    let dir = tempfile::tempdir().unwrap();
    let events = random_stream(2000, 64, 48, 17);
    let info = StreamInfo::new(64, 48, Cfa::parse("RG/GB").unwrap());
    for (i, (format, file)) in [("bag", "f.bag"), ("mcap", "f.mcap"), ("mcap-dvs", "fd.mcap")]
        .into_iter()
        .enumerate()
    {
        let path = dir.path().join(file);
        let opts = SinkOptions {
            format: Some(format.parse().unwrap()),
            ..Default::default()
        };
        let mut sink = create_sink(&path, &opts, &info).unwrap();
        for k in 0..4 {
            sink.write_batch(&events.slice(k * 500..(k + 1) * 500)).unwrap();
            let t = events.t[k * 500 + 499];
            sink.write_aps_frame(&crate::event::ApsFrame {
                t_start_us: t,
                t_end_us: t + 100,
                index: k as u64,
                bits: 10,
                width: 64,
                height: 48,
                values: (0..64 * 48).map(|v| (v % 1024) as u16).collect(),
            })
            .unwrap();
        }
        sink.finish().unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let src_opts = SourceOptions::default();
        assert_eq!(
            checked_decode(file, bytes.clone(), &src_opts).unwrap(),
            Outcome::Events(2000)
        );
        hammer(file, &bytes, &src_opts, 7000 + i as u64, scale(100), scale(200));
        // A small budget: the file reads or gives a limit error, and no reservation outlives the source.
        let limits = Limits::with_max_bytes(64 << 10);
        let r = decode_with(file, bytes.clone(), &limits);
        assert!(r.is_ok() || matches!(r, Err(Error::Limit { .. })), "{format}: {r:?}");
        assert_eq!(limits.reserved(), 0, "{format}: frames not taken are given back");
    }
}
