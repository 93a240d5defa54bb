//! Peer tests for DV AEDAT 4.0: dv-processing 2.0.4 (iniVation's reference implementation) and faery 0.7.1
//! (an independent Rust-backed implementation) read the files our library writes, with every compression we
//! write, and must give the same events one by one (dv-processing also the same frames); and we read the files
//! they write (dv-processing: every compression it has, with frames, IMU and triggers) and must give the
//! events and frames they wrote. The peers run through `scripts/peers/aedat4_dv.py` and
//! `scripts/peers/aedat4_faery.py`, which exchange raw little-endian columns (t.i64, x.u16, y.u16, p.u8).

mod common;

use common::{assert_same, columns, s, stream};

use chromadvs::formats::{create_sink, open_source, read_all, SinkOptions, SourceOptions, StreamInfo};
use chromadvs::sensor::Cfa;
use chromadvs::simulate::ApsFrame;
use chromadvs::EventBatch;
use std::path::Path;

fn json(out: &str) -> serde_json::Value {
    serde_json::from_str(out.lines().last().expect("the script prints a JSON line")).unwrap()
}

/// A colour DAVIS346 stream with three 8-bit frames between its batches, written by our library.
fn write_ours(path: &Path, compression: &str) -> (StreamInfo, EventBatch, Vec<ApsFrame>) {
    let mut info = StreamInfo::new(346, 260, Cfa::parse("RG/GB").unwrap());
    info.sensor_name = "DAVIS346_chromadvs".into();
    info.theta_on = 0.2;
    info.theta_off = 0.25;
    info.params = vec![("fps".into(), "240".into())];
    let events = stream(50_000, 346, 260, 1_700_000_000_000_000, 5);
    let frames: Vec<ApsFrame> = (0..3)
        .map(|k| ApsFrame {
            t_start_us: events.t[10_000 * (k + 1)] + 1,
            t_end_us: events.t[10_000 * (k + 1)] + 3001,
            index: k as u64,
            bits: 8,
            width: 346,
            height: 260,
            values: (0..346 * 260).map(|i| ((i * (k + 3) + k * 17) % 256) as u16).collect(),
        })
        .collect();
    let opts = SinkOptions {
        format: None,
        compression: Some(
            chromadvs::formats::Compression::parse(compression, chromadvs::formats::Format::Aedat4).unwrap(),
        ),
        // Tests write the same path more than once.
        outputs: chromadvs::io::output::Outputs::new(true),
        message_split: None,
    };
    let mut sink = create_sink(path, &opts, &info).unwrap();
    let mut from = 0;
    for (k, f) in frames.iter().enumerate() {
        let to = 10_000 * (k + 1) + 1;
        write_range(sink.as_mut(), &events, from, to);
        sink.write_aps_frame(f).unwrap();
        from = to;
    }
    write_range(sink.as_mut(), &events, from, events.len());
    sink.finish().unwrap();
    (info, events, frames)
}

fn write_range(sink: &mut dyn chromadvs::formats::EventSink, e: &EventBatch, a: usize, b: usize) {
    sink.write_batch(&e.slice(a..b)).unwrap();
}

#[test]
fn dv_processing_reads_our_files_event_for_event_and_frame_for_frame() {
    let Some(py) = common::peer_python() else { return };
    let dir = tempfile::tempdir().unwrap();
    for compression in ["lz4", "zstd", "none"] {
        let path = dir.path().join(format!("ours_{compression}.aedat4"));
        let (info, events, frames) = write_ours(&path, compression);
        let out = dir.path().join(format!("dv_{compression}"));
        let meta = json(&common::run_peer(&py, "aedat4_dv.py", &["read", s(&path), s(&out)]));
        assert_eq!(meta["camera"], "DAVIS346_chromadvs", "{compression}");
        assert_eq!(meta["resolution"], serde_json::json!([346, 260]), "{compression}");
        // Our extra info attribute is visible to dv-processing as stream metadata, and harmless.
        assert_eq!(meta["events_metadata"]["colorFilter"], "RG/GB", "{meta}");
        assert_same(
            &format!("dv-processing reading our {compression} file"),
            &columns(&out),
            &events,
        );
        let got = meta["frames"].as_array().unwrap();
        assert_eq!(got.len(), frames.len(), "{compression}");
        let pixels = std::fs::read(out.join("frames.u8")).unwrap();
        for (k, (g, f)) in got.iter().zip(&frames).enumerate() {
            assert_eq!(g["t"], f.t_start_us, "frame {k}");
            assert_eq!(g["exposure_us"], f.t_end_us - f.t_start_us, "frame {k}");
            assert_eq!((g["width"].as_u64(), g["height"].as_u64()), (Some(346), Some(260)));
            assert_eq!(g["channels"], 1);
            let n = 346 * 260;
            let want: Vec<u8> = f.values.iter().map(|&v| v as u8).collect();
            assert!(pixels[k * n..(k + 1) * n] == want[..], "frame {k} pixels differ");
        }
        // And our own reader gives back what we wrote.
        let mut src = open_source(&path, &SourceOptions::default()).unwrap();
        assert_eq!(src.info(), &info);
        assert_same("our reader", &read_all(src.as_mut()).unwrap(), &events);
    }
}

#[test]
fn we_read_what_dv_processing_writes_in_every_compression() {
    let Some(py) = common::peer_python() else { return };
    let dir = tempfile::tempdir().unwrap();
    for compression in ["NONE", "LZ4", "LZ4_HIGH", "ZSTD", "ZSTD_HIGH"] {
        let path = dir.path().join(format!("dv_{compression}.aedat4"));
        let out = dir.path().join(format!("dv_{compression}"));
        let meta = json(&common::run_peer(
            &py,
            "aedat4_dv.py",
            &["write", s(&path), compression, s(&out)],
        ));
        let mut src = open_source(&path, &SourceOptions::default()).unwrap();
        assert_eq!((src.info().width, src.info().height), (346, 260));
        assert_eq!(src.info().sensor_name, "DAVIS346_peer");
        assert!(src.info().cfa.is_mono(), "dv-processing records no CFA");
        let mut got = EventBatch::default();
        let mut frames = Vec::new();
        loop {
            let n = src.read_batch(&mut got, 3000).unwrap();
            frames.extend(src.take_frames());
            if n == 0 {
                break;
            }
        }
        assert_same(
            &format!("our reader on dv-processing's {compression} file"),
            &got,
            &columns(&out),
        );
        let x = src.extras();
        assert_eq!((x.imu, x.triggers, x.frames), (5, 3, 3), "{compression}");
        let want = meta["frames"].as_array().unwrap();
        assert_eq!(frames.len(), want.len());
        let pixels = std::fs::read(out.join("frames.u8")).unwrap();
        let mut at = 0;
        for (k, (f, w)) in frames.iter().zip(want).enumerate() {
            let t = w["t"].as_i64().unwrap();
            let exposure = w["exposure_us"].as_i64().unwrap();
            assert_eq!((f.t_start_us, f.t_end_us), (t, t + exposure), "frame {k}");
            assert_eq!((f.width, f.height, f.bits, f.index), (346, 260, 8, k as u64));
            let ch = w["channels"].as_u64().unwrap() as usize;
            let n = 346 * 260 * ch;
            let px = &pixels[at..at + n];
            at += n;
            let grey: Vec<u16> = if ch == 1 {
                px.iter().map(|&v| v as u16).collect()
            } else {
                // BGR to grey with OpenCV's BGR2GRAY weights, rounded.
                px.chunks_exact(3)
                    .map(|c| ((114 * c[0] as u32 + 587 * c[1] as u32 + 299 * c[2] as u32 + 500) / 1000) as u16)
                    .collect()
            };
            assert!(f.values == grey, "frame {k} ({ch} channels) pixels differ");
        }
        // Seeking with dv-processing's file data table keeps every event from the seek time on.
        let all = columns(&out);
        let t = all.t[20_000];
        let mut src = open_source(&path, &SourceOptions::default()).unwrap();
        src.seek_to_time(t).unwrap();
        let rest = read_all(src.as_mut()).unwrap();
        let skipped = all.len() - rest.len();
        assert!(
            skipped > 0 && all.t[skipped..] == rest.t[..] && rest.t[0] <= t,
            "{compression}"
        );
    }
}

#[test]
fn faery_reads_our_files_and_we_read_faerys() {
    let Some(py) = common::peer_python() else { return };
    let dir = tempfile::tempdir().unwrap();
    for compression in ["lz4", "zstd", "none"] {
        let path = dir.path().join(format!("ours_{compression}.aedat4"));
        let (_, events, _) = write_ours(&path, compression);
        let out = dir.path().join(format!("faery_read_{compression}"));
        let meta = json(&common::run_peer(&py, "aedat4_faery.py", &["read", s(&path), s(&out)]));
        assert_eq!(meta["dimensions"], serde_json::json!([346, 260]));
        assert_same(
            &format!("faery reading our {compression} file"),
            &columns(&out),
            &events,
        );

        let theirs = dir.path().join(format!("faery_{compression}.aedat4"));
        let out = dir.path().join(format!("faery_write_{compression}"));
        common::run_peer(&py, "aedat4_faery.py", &["write", s(&theirs), compression, s(&out)]);
        let mut src = open_source(&theirs, &SourceOptions::default()).unwrap();
        assert_eq!((src.info().width, src.info().height), (640, 480));
        assert_eq!(src.info().sensor_name, "faery");
        assert_same(
            &format!("our reader on faery's {compression} file"),
            &read_all(src.as_mut()).unwrap(),
            &columns(&out),
        );
    }
}

#[test]
fn both_peers_agree_with_us_on_the_real_dv_recording() {
    let Some(py) = common::peer_python() else { return };
    let Some(sample) = common::real_sample("dvxplorer_sample.aedat4") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let mut src = open_source(&sample, &SourceOptions::default()).unwrap();
    let ours = read_all(src.as_mut()).unwrap();
    assert_eq!(ours.len(), 111_954);
    for (script, name) in [("aedat4_dv.py", "dv"), ("aedat4_faery.py", "faery")] {
        let out = dir.path().join(name);
        common::run_peer(&py, script, &["read", s(&sample), s(&out)]);
        assert_same(&format!("{name} vs us on the real recording"), &ours, &columns(&out));
    }
}
