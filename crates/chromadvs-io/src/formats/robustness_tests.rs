//! Every decoder against truncated and corrupted input: the real recordings in `../shared/data/real/` and
//! files our own writers produce, cut at many offsets and mutated at random (seeded, so reproducible). Each
//! decode must either fail with an error or give events that all lie on the sensor; a panic fails the test.

use super::fuzzing::{checked_decode, Mutator, Outcome};
use super::{create_sink, SinkOptions, SourceOptions, StreamInfo};
use crate::event::EventBatch;
use crate::sensor::Cfa;
use std::path::PathBuf;

fn real_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real")
}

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

#[test]
fn written_files_survive_truncation_and_corruption() {
    let dir = tempfile::tempdir().unwrap();
    let mut info = StreamInfo::new(346, 260, Cfa::parse("RG/GB").unwrap());
    info.sensor_name = "davis346-color".into();
    info.theta_on = 0.2;
    info.theta_off = 0.2;
    let events = random_stream(3000, 346, 260, 7);
    let formats = [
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
    for (i, (format, file)) in formats.iter().enumerate() {
        let path = dir.path().join(file);
        let opts = SinkOptions {
            format: Some(format.to_string()),
            compression: None,
            ..Default::default()
        };
        let mut sink = create_sink(&path, &opts, &info).unwrap_or_else(|e| panic!("{format}: {e}"));
        sink.write_batch(&events).unwrap();
        sink.finish().unwrap();
        let bytes = std::fs::read(&path).unwrap();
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
