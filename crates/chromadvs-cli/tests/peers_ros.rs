//! Peer tests for ROS 1 bags, MCAP and rosbag2 SQLite against the pure-Python `rosbags` package (0.11.9,
//! with the `mcap` package 1.6.0 for MCAP metadata records and faery 0.7.1 for `evt3` payloads): every
//! file our writers produce (`bag` with each chunk compression, `mcap` and `mcap-dvs` with each) is read
//! by rosbags and must give the same events one by one, with the type and topic we wrote; and
//! `dvs_msgs/EventArray` files rosbags writes (ROS 1 bags with each compression, rosbag2 folders with
//! SQLite and MCAP storage) must decode to the events it was given. The scripts are
//! `scripts/peers/ros_rosbags_*.py`.

mod common;

use common::assert_same;

use chromadvs::formats::{create_sink, open_source, read_all, SinkOptions, SourceOptions, StreamInfo};
use chromadvs::sensor::Cfa;
use chromadvs::EventBatch;
use std::path::Path;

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

fn rosbags_read(py: &Path, file: &Path, dir: &Path) -> (EventBatch, String) {
    let out = dir.join("rosbags_read.bin");
    let json = common::run_peer(py, "ros_rosbags_read.py", &[common::s(file), common::s(&out)]);
    let b = unpack(&std::fs::read(&out).unwrap());
    assert!(json.contains(&format!("\"n\": {}", b.len())), "{json}");
    (b, json)
}

fn write(path: &Path, format: &str, compression: &str, info: &StreamInfo, events: &EventBatch) {
    let opts = SinkOptions {
        format: Some(format.parse().unwrap()),
        compression: Some(chromadvs::formats::Compression::parse(compression, format.parse().unwrap()).unwrap()),
        outputs: chromadvs::io::output::Outputs::new(true),
    };
    let mut sink = create_sink(path, &opts, info).unwrap();
    for c in (0..events.len()).step_by(4099) {
        let end = (c + 4099).min(events.len());
        sink.write_batch(&events.slice(c..end)).unwrap();
    }
    sink.finish().unwrap();
}

#[test]
fn rosbags_reads_what_we_write() {
    let Some(py) = common::peer_python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let mut info = StreamInfo::new(346, 260, Cfa::parse("RG/GB").unwrap());
    info.sensor_name = "davis346-color".into();
    info.theta_on = 0.2;
    info.theta_off = 0.25;
    // Unix-epoch times (so the evt3 writer's time offset matters), 4 s of events.
    let events = common::stream(60_000, 346, 260, 1_700_000_000_123_456, 11);
    let cases = [
        (
            "bag",
            "bag",
            "/dvs/events",
            "dvs_msgs/msg/EventArray",
            ["none", "lz4", "bz2"],
        ),
        (
            "mcap",
            "mcap",
            "/event_camera/events",
            "event_camera_msgs/msg/EventPacket",
            ["none", "zstd", "lz4"],
        ),
        (
            "mcap-dvs",
            "mcap",
            "/dvs/events",
            "dvs_msgs/msg/EventArray",
            ["none", "zstd", "lz4"],
        ),
    ];
    for (format, ext, topic, msgtype, compressions) in cases {
        for c in compressions {
            let path = dir.path().join(format!("ours_{format}_{c}.{ext}"));
            write(&path, format, c, &info, &events);
            let (theirs, json) = rosbags_read(&py, &path, dir.path());
            let what = format!("rosbags reading our {format} ({c})");
            assert_same(&what, &theirs, &events);
            assert!(json.contains(&format!("\"topic\": \"{topic}\"")), "{what}: {json}");
            assert!(json.contains(&format!("\"msgtype\": \"{msgtype}\"")), "{what}: {json}");
            assert!(json.contains("\"width\": 346, \"height\": 260"), "{what}: {json}");
            if ext == "mcap" {
                // The mcap package finds our metadata record.
                assert!(json.contains("\"cfa\": \"RG/GB\""), "{what}: {json}");
                assert!(json.contains("\"theta_off\": \"0.25\""), "{what}: {json}");
            }
            let mut src = open_source(&path, &SourceOptions::default()).unwrap();
            assert_same(
                &format!("our {format} ({c})"),
                &read_all(src.as_mut()).unwrap(),
                &events,
            );
            assert_eq!(src.info(), &info);
        }
    }
}

#[test]
fn we_read_what_rosbags_writes() {
    let Some(py) = common::peer_python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let events = common::stream(25_000, 640, 480, 1_600_000_000_000_000, 12);
    let packed = dir.path().join("in.bin");
    std::fs::write(&packed, pack(&events)).unwrap();
    for (storage, format) in [
        ("bag", "bag"),
        ("bag-lz4", "bag"),
        ("bag-bz2", "bag"),
        ("db3", "db3"),
        ("mcap", "mcap"),
    ] {
        let out = dir.path().join(format!("rosbags_{storage}"));
        let out = if storage.starts_with("bag") {
            out.with_extension("bag")
        } else {
            out
        };
        common::run_peer(
            &py,
            "ros_rosbags_write.py",
            &[common::s(&packed), "640", "480", storage, common::s(&out)],
        );
        // A rosbag2 folder opens as its storage file.
        let mut src = open_source(&out, &SourceOptions::default()).unwrap();
        assert_eq!(src.format(), format, "{storage}");
        assert_eq!((src.info().width, src.info().height), (640, 480));
        assert!(src.info().cfa.is_mono());
        let back = read_all(src.as_mut()).unwrap();
        assert_same(&format!("our reading of rosbags' {storage}"), &back, &events);
        let topics = src.topics();
        assert_eq!(topics.len(), 1, "{storage}");
        assert_eq!(topics[0].name, "/dvs/events");
        assert_eq!(topics[0].messages, 25, "{storage}");
    }
}

/// The real evt3 bag: rosbags (with faery for the payloads) and we agree on every event's x, y and
/// polarity. Times may differ by a few µs where the stream's TIME_LOW steps back, as faery keeps the
/// larger time (see peers_prophesee.rs).
#[test]
fn rosbags_and_we_agree_on_the_real_evt3_bag() {
    let Some(py) = common::peer_python() else { return };
    let Some(p) = common::real_sample("ros/evt3_640x480.bag") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let (theirs, _) = rosbags_read(&py, &p, dir.path());
    let mut src = open_source(&p, &SourceOptions::default()).unwrap();
    let ours = read_all(src.as_mut()).unwrap();
    assert_eq!(ours.len(), theirs.len());
    assert_eq!(ours.x, theirs.x);
    assert_eq!(ours.y, theirs.y);
    assert_eq!(ours.p, theirs.p);
    let off = (0..ours.len()).filter(|&i| ours.t[i] != theirs.t[i]).count();
    assert!(off * 100 < ours.len(), "{off} times differ");
}
