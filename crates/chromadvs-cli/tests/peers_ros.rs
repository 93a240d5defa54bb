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
        message_split: None,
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

/// A frame whose values follow the pixel position and the frame number (any stride, shift or byte-order
/// error shows), `bits` deep.
fn test_frame(k: u64, t: i64, bits: u32, w: usize, h: usize) -> chromadvs::event::ApsFrame {
    let full = 1u32 << bits;
    chromadvs::event::ApsFrame {
        t_start_us: t,
        t_end_us: t + 3_000,
        index: k,
        bits,
        width: w,
        height: h,
        values: (0..w * h)
            .map(|i| ((i as u32 * 13 + k as u32 * 101) % full) as u16)
            .collect(),
    }
}

/// FRAMES.bin of ros_rosbags_read.py: (stamp ns, log time ns, width, height, samples).
fn unpack_frames(b: &[u8]) -> Vec<(u64, u64, usize, usize, Vec<u16>)> {
    let mut out = Vec::new();
    let mut at = 0;
    while at < b.len() {
        let u64_at = |i: usize| u64::from_le_bytes(b[i..i + 8].try_into().unwrap());
        let u32_at = |i: usize| u32::from_le_bytes(b[i..i + 4].try_into().unwrap()) as usize;
        let (w, h) = (u32_at(at + 16), u32_at(at + 20));
        let px = b[at + 24..at + 24 + 2 * w * h]
            .chunks_exact(2)
            .map(|c| u16::from_le_bytes([c[0], c[1]]))
            .collect();
        out.push((u64_at(at), u64_at(at + 8), w, h, px));
        at += 24 + 2 * w * h;
    }
    out
}

/// APS frames in our bags and MCAP files: rosbags decodes every `sensor_msgs/Image` we write (the
/// colour DAVIS mosaic as `bayer_rggb16` with the 10-bit values in the top bits, or `bayer_rggb8` for
/// 8-bit frames) to the same pixels, stamped at the exposure start and logged at its end, on
/// `/dvs/image_raw`; the events beside them are unchanged; and we read the frames back equal.
#[test]
fn rosbags_reads_our_frames() {
    let Some(py) = common::peer_python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let mut info = StreamInfo::new(346, 260, Cfa::parse("RG/GB").unwrap());
    info.sensor_name = "davis346-color".into();
    let events = common::stream(40_000, 346, 260, 1_700_000_000_000_000, 21);
    for (format, ext, bits, encoding) in [
        ("bag", "bag", 10, "bayer_rggb16"),
        ("bag", "bag", 8, "bayer_rggb8"),
        ("mcap", "mcap", 10, "bayer_rggb16"),
        ("mcap-dvs", "mcap", 8, "bayer_rggb8"),
    ] {
        let path = dir.path().join(format!("frames_{format}_{bits}.{ext}"));
        let opts = SinkOptions {
            format: Some(format.parse().unwrap()),
            outputs: chromadvs::io::output::Outputs::new(true),
            ..Default::default()
        };
        let mut sink = create_sink(&path, &opts, &info).unwrap();
        let mut frames = Vec::new();
        for (k, c) in (0..events.len()).step_by(10_000).enumerate() {
            sink.write_batch(&events.slice(c..c + 10_000)).unwrap();
            let f = test_frame(k as u64, events.t[c + 9_999] - 4_000, bits, 346, 260);
            sink.write_aps_frame(&f).unwrap();
            frames.push(f);
        }
        sink.finish().unwrap();
        let out = dir.path().join("frames.bin");
        let ev_out = dir.path().join("events.bin");
        let json = common::run_peer(
            &py,
            "ros_rosbags_read.py",
            &[common::s(&path), common::s(&ev_out), common::s(&out)],
        );
        let what = format!("rosbags reading the frames of our {format} ({bits} bits)");
        assert_same(&what, &unpack(&std::fs::read(&ev_out).unwrap()), &events);
        assert!(json.contains("\"images\": 4"), "{what}: {json}");
        assert!(json.contains("\"image_topic\": \"/dvs/image_raw\""), "{what}: {json}");
        assert!(
            json.contains("\"image_msgtype\": \"sensor_msgs/msg/Image\""),
            "{what}: {json}"
        );
        assert!(
            json.contains(&format!("\"encodings\": [\"{encoding}\"]")),
            "{what}: {json}"
        );
        let theirs = unpack_frames(&std::fs::read(&out).unwrap());
        assert_eq!(theirs.len(), 4, "{what}");
        let shift = if bits > 8 { 16 - bits } else { 0 };
        for (f, t) in frames.iter().zip(&theirs) {
            assert_eq!(t.0, f.t_start_us as u64 * 1000, "{what}: stamp");
            assert_eq!(t.1, f.t_end_us as u64 * 1000, "{what}: log time");
            assert_eq!((t.2, t.3), (346, 260), "{what}");
            let want: Vec<u16> = f.values.iter().map(|&v| v << shift).collect();
            assert!(t.4 == want, "{what}: frame {} pixels differ", f.index);
        }
        let mut src = open_source(&path, &SourceOptions::default()).unwrap();
        assert_same(&format!("our {format}"), &read_all(src.as_mut()).unwrap(), &events);
        assert_eq!(src.take_frames(), frames, "our {format} ({bits} bits)");
    }
}

/// Images rosbags writes beside `dvs_msgs/EventArray` (ROS 1 bags and MCAP, rows padded past `step`,
/// mono16 big-endian) become the frames the encodings' specs give: mono8 and bayer_grbg8 values as
/// they are, mono16 v · 257 at 16 bits, and rgb8 / bgr8 (R = v, G = 255 − v, B = v / 2) the channel of
/// each pixel's CFA colour (`--sensor`'s RG/GB).
#[test]
fn we_read_rosbags_frames() {
    let Some(py) = common::peer_python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let (w, h) = (64usize, 48usize);
    let events = common::stream(12_000, w as u16, h as u16, 1_600_000_000_000_000, 22);
    let packed = dir.path().join("in.bin");
    std::fs::write(&packed, pack(&events)).unwrap();
    // Three grey frames inside the events' span.
    let span = (events.t[0], events.t[events.len() - 1]);
    let mut grey = Vec::new();
    let mut frames_bin = Vec::new();
    for k in 0..3u64 {
        let t = span.0 + (span.1 - span.0) * (k as i64 + 1) / 4;
        let v: Vec<u8> = (0..w * h).map(|i| ((i * 5 + k as usize * 77) % 256) as u8).collect();
        frames_bin.extend_from_slice(&(t as u64).to_le_bytes());
        frames_bin.extend_from_slice(&(w as u32).to_le_bytes());
        frames_bin.extend_from_slice(&(h as u32).to_le_bytes());
        frames_bin.extend_from_slice(&v);
        grey.push((t, v));
    }
    let frames_path = dir.path().join("frames.bin");
    std::fs::write(&frames_path, &frames_bin).unwrap();
    let rggb = Cfa::parse("RG/GB").unwrap();
    for storage in ["bag", "mcap"] {
        for (encoding, cfa) in [
            ("mono8", Cfa::mono()),
            ("mono16", Cfa::mono()),
            ("bayer_grbg8", Cfa::parse("GR/BG").unwrap()),
            ("rgb8", rggb.clone()),
            ("bgr8", rggb.clone()),
        ] {
            let out = dir.path().join(format!("rosbags_{storage}_{encoding}"));
            let out = if storage == "bag" {
                out.with_extension("bag")
            } else {
                out
            };
            common::run_peer(
                &py,
                "ros_rosbags_write.py",
                &[
                    common::s(&packed),
                    &w.to_string(),
                    &h.to_string(),
                    storage,
                    common::s(&out),
                    common::s(&frames_path),
                    encoding,
                ],
            );
            let opts = SourceOptions {
                cfa: Some(cfa.clone()),
                ..Default::default()
            };
            let mut src = open_source(&out, &opts).unwrap();
            let what = format!("our reading of rosbags' {storage} with {encoding} images");
            assert_same(&what, &read_all(src.as_mut()).unwrap(), &events);
            let got = src.take_frames();
            assert_eq!(got.len(), 3, "{what}");
            assert_eq!(src.extras().frames, 3, "{what}");
            for (k, (f, (t, v))) in got.iter().zip(&grey).enumerate() {
                assert_eq!((f.t_start_us, f.t_end_us, f.index), (*t, *t, k as u64), "{what}");
                assert_eq!((f.width, f.height), (w, h), "{what}");
                let want: Vec<u16> = match encoding {
                    "mono16" => v.iter().map(|&x| x as u16 * 257).collect(),
                    "rgb8" | "bgr8" => (0..w * h)
                        .map(|i| {
                            let x = v[i] as u16;
                            match cfa.channel_at(i % w, i / w) {
                                chromadvs::sensor::Channel::R => x,
                                chromadvs::sensor::Channel::G => 255 - x,
                                _ => x / 2,
                            }
                        })
                        .collect(),
                    _ => v.iter().map(|&x| x as u16).collect(),
                };
                assert_eq!(f.bits, if encoding == "mono16" { 16 } else { 8 }, "{what}");
                assert!(f.values == want, "{what}: frame {k} pixels differ");
            }
        }
    }
}
