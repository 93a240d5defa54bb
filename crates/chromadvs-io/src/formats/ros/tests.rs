//! ROS readers against the real recordings and hand-built containers.

use crate::formats::{open_source, read_all, EventSource, SourceOptions};
use std::path::PathBuf;

fn ros_dir() -> Option<PathBuf> {
    let d = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real/ros");
    if d.exists() {
        Some(d)
    } else {
        crate::test_skips::skip(&format!("skipping: {} not found", d.display()));
        None
    }
}

fn on_count(src: &mut dyn EventSource) -> (u64, u64, Vec<i64>) {
    let b = read_all(src).unwrap();
    (b.len() as u64, b.p.iter().filter(|&&p| p).count() as u64, b.t)
}

/// The README's counts: 343,474 events, 125,183 ON, 4,157 trigger words, on a 640 × 480 sensor.
#[test]
fn real_evt3_bag_decodes_to_the_readme_counts() {
    let Some(d) = ros_dir() else { return };
    let mut s = open_source(&d.join("evt3_640x480.bag"), &SourceOptions::default()).unwrap();
    assert_eq!(s.format(), "bag");
    assert_eq!((s.info().width, s.info().height), (640, 480));
    let (n, on, _) = on_count(s.as_mut());
    assert_eq!((n, on), (343_474, 125_183));
    assert_eq!(s.extras().triggers, 4_157);
    let topics = s.topics();
    assert_eq!(topics.len(), 1);
    assert_eq!(topics[0].name, "/event_camera/events");
    assert_eq!(topics[0].msg_type, "event_camera_msgs/EventPacket");
    assert_eq!(topics[0].messages, 517);
}

/// The README's counts for the DAVIS346 MCAP (571,266 events, about 36.9 % ON, 346 × 260), read
/// through its rosbag2 folder (whose `metadata.yaml` leaves `storage_identifier` empty) and directly.
#[test]
fn real_libcaer_cmp_mcap_decodes_to_the_readme_counts() {
    let Some(d) = ros_dir() else { return };
    let dir = d.join("libcaer_cmp_davis346");
    for path in [dir.clone(), dir.join("test_events_2_0.mcap")] {
        let mut s = open_source(&path, &SourceOptions::default()).unwrap();
        assert_eq!(s.format(), "mcap");
        assert_eq!((s.info().width, s.info().height), (346, 260));
        let (n, on, t) = on_count(s.as_mut());
        assert_eq!(n, 571_266);
        let share = on as f64 / n as f64;
        assert!((share - 0.369).abs() < 0.0005, "{share}");
        // Times are time_base (ns since the epoch, 2025-04-09) plus µs offsets.
        assert!(t[0] > 1_744_227_144_000_000 && t[0] < 1_744_227_146_000_000, "{}", t[0]);
        let topics = s.topics();
        assert_eq!(topics.len(), 1);
        assert_eq!(topics[0].msg_type, "event_camera_msgs/msg/EventPacket");
        assert_eq!(topics[0].messages, 100);
    }
}

/// The README's counts for the libcaer rosbag2 SQLite file (334,331 events, 181,908 ON, 640 × 480),
/// through its folder and directly; the libcaer counter rolls over inside it, and the times stay
/// monotonic across the rollover.
#[test]
fn real_libcaer_db3_decodes_to_the_readme_counts_across_the_rollover() {
    let Some(d) = ros_dir() else { return };
    let dir = d.join("libcaer_rollover");
    for path in [dir.clone(), dir.join("libcaer_rollover_0.db3")] {
        let mut s = open_source(&path, &SourceOptions::default()).unwrap();
        assert_eq!(s.format(), "db3");
        assert_eq!((s.info().width, s.info().height), (640, 480));
        let (n, on, t) = on_count(s.as_mut());
        assert_eq!((n, on), (334_331, 181_908));
        let back = t.windows(2).filter(|w| w[1] < w[0]).count();
        assert_eq!(back, 0, "times step back {back} times");
        // The recording lasts 1.99 s (metadata.yaml): so do its event times.
        let span = t[t.len() - 1] - t[0];
        assert!((1_500_000..2_100_000).contains(&span), "{span} µs");
        let topics = s.topics();
        assert_eq!(topics[0].messages, 201);
    }
}

fn stream(n: usize, w: u16, h: u16, t0: i64, seed: u64) -> crate::event::EventBatch {
    let mut m = crate::formats::fuzzing::Mutator::new(seed);
    let mut b = crate::event::EventBatch::with_capacity(n);
    let mut t = t0;
    for _ in 0..n {
        t += m.below(30) as i64;
        b.t.push(t);
        b.x.push(m.below(w as usize) as u16);
        b.y.push(m.below(h as usize) as u16);
        b.p.push(m.below(2) == 1);
    }
    b
}

fn colour_info() -> crate::formats::StreamInfo {
    let mut info = crate::formats::StreamInfo::new(346, 260, crate::sensor::Cfa::parse("RG/GB").unwrap());
    info.sensor_name = "davis346-color".into();
    info.theta_on = 0.25;
    info.theta_off = 0.3;
    info
}

/// Every compression: the events come back exactly, with the CFA, thresholds and sensor name from our
/// connection header fields, and the messages cut at 1/30 s windows.
#[test]
fn bag_writer_round_trips_events_and_metadata() {
    use crate::formats::{create_sink, SinkOptions};
    let dir = tempfile::tempdir().unwrap();
    let ev = stream(200_000, 346, 260, 5_000_000, 3);
    let info = colour_info();
    for c in ["none", "lz4", "bz2"] {
        let path = dir.path().join(format!("ev_{c}.bag"));
        let compression = crate::formats::Compression::parse(c, crate::formats::Format::Bag).unwrap();
        let opts = SinkOptions {
            compression: Some(compression),
            ..Default::default()
        };
        let mut sink = create_sink(&path, &opts, &info).unwrap();
        sink.write_batch(&ev.slice(0..70_000)).unwrap();
        sink.write_batch(&ev.slice(70_000..200_000)).unwrap();
        sink.finish().unwrap();
        let mut s = open_source(&path, &SourceOptions::default()).unwrap();
        assert_eq!(s.format(), "bag");
        assert_eq!(s.info().cfa.to_string(), "RG/GB");
        assert_eq!((s.info().theta_on, s.info().theta_off), (0.25, 0.3));
        assert_eq!(s.info().sensor_name, "davis346-color");
        let back = read_all(s.as_mut()).unwrap();
        assert_eq!(back, ev, "{c}");
        // One message per 33,333 µs window that holds events.
        let windows: std::collections::BTreeSet<i64> = ev.t.iter().map(|t| t / 33_333).collect();
        let topics = s.topics();
        assert_eq!(topics[0].name, "/dvs/events");
        assert_eq!(topics[0].msg_type, "dvs_msgs/EventArray");
        assert_eq!(topics[0].messages, windows.len() as u64, "{c}");
    }
}

/// Both MCAP message kinds and every compression: the events come back exactly (evt3 times through the
/// writer's offset, recorded in our metadata record), with the metadata, from the summary.
#[test]
fn mcap_writer_round_trips_events_and_metadata() {
    use crate::formats::{create_sink, SinkOptions};
    let dir = tempfile::tempdir().unwrap();
    // Times past 2^24 µs, so the evt3 offset matters.
    let ev = stream(150_000, 346, 260, 40_000_000, 5);
    let info = colour_info();
    for format in ["mcap", "mcap-dvs"] {
        for c in ["none", "zstd", "lz4"] {
            let path = dir.path().join(format!("ev_{format}_{c}.mcap"));
            let compression = crate::formats::Compression::parse(c, format.parse().unwrap()).unwrap();
            let opts = SinkOptions {
                format: Some(format.parse().unwrap()),
                compression: Some(compression),
                ..Default::default()
            };
            let mut sink = create_sink(&path, &opts, &info).unwrap();
            sink.write_batch(&ev.slice(0..1)).unwrap();
            sink.write_batch(&ev.slice(1..150_000)).unwrap();
            sink.finish().unwrap();
            let mut s = open_source(&path, &SourceOptions::default()).unwrap();
            assert_eq!(s.format(), "mcap");
            assert_eq!(s.info().cfa.to_string(), "RG/GB", "{format} {c}");
            assert_eq!((s.info().theta_on, s.info().theta_off), (0.25, 0.3));
            let back = read_all(s.as_mut()).unwrap();
            assert_eq!(back, ev, "{format} {c}");
            let windows: std::collections::BTreeSet<i64> = ev.t.iter().map(|t| t / 33_333).collect();
            assert_eq!(s.topics()[0].messages, windows.len() as u64);
        }
    }
}

/// `--sensor`'s CFA and thresholds apply to bags that record none; ours keep their own.
#[test]
fn cfa_from_options_unless_our_metadata_records_one() {
    use crate::formats::{create_sink, SinkOptions};
    let given = SourceOptions {
        cfa: Some(crate::sensor::Cfa::parse("GR/BG").unwrap()),
        thresholds: Some((0.5, 0.5)),
        ..Default::default()
    };
    if let Some(d) = ros_dir() {
        let s = open_source(&d.join("evt3_640x480.bag"), &given).unwrap();
        assert_eq!(s.info().cfa.to_string(), "GR/BG");
        assert_eq!(s.info().theta_on, 0.5);
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ours.bag");
    let mut sink = create_sink(&path, &SinkOptions::default(), &colour_info()).unwrap();
    sink.write_batch(&stream(100, 346, 260, 0, 1)).unwrap();
    sink.finish().unwrap();
    let s = open_source(&path, &given).unwrap();
    assert_eq!(s.info().cfa.to_string(), "RG/GB");
    assert_eq!(s.info().theta_on, 0.25);
}

fn topic(name: &str, ty: &str, count: u64) -> super::Topic {
    super::Topic {
        name: name.into(),
        msg_type: ty.into(),
        ser: super::msgs::Ser::Cdr,
        definition: String::new(),
        count,
        meta: Vec::new(),
    }
}

/// The default is the one event topic; several or none are errors listing every topic; `--topic` must
/// name an event topic that exists.
#[test]
fn topic_choice() {
    let p = std::path::Path::new("x.mcap");
    let topics = vec![
        topic("/imu", "sensor_msgs/msg/Imu", 40),
        topic("/dvs/events", "dvs_msgs/msg/EventArray", 7),
    ];
    assert_eq!(super::choose_topic(p, &topics, None).unwrap(), 1);
    let mut two = topics.clone();
    two.push(topic("/cam2/events", "event_camera_msgs/msg/EventPacket", 3));
    let e = super::choose_topic(p, &two, None).unwrap_err().to_string();
    assert!(e.contains("2 event topics: pass --topic NAME"), "{e}");
    assert!(e.contains("/imu (sensor_msgs/msg/Imu, 40 messages)"), "{e}");
    assert!(
        e.contains("/cam2/events (event_camera_msgs/msg/EventPacket, 3 messages)"),
        "{e}"
    );
    assert_eq!(super::choose_topic(p, &two, Some("/cam2/events")).unwrap(), 2);
    let e = super::choose_topic(p, &two, Some("/imu")).unwrap_err().to_string();
    assert!(e.contains("not an event message"), "{e}");
    let e = super::choose_topic(p, &two, Some("/none")).unwrap_err().to_string();
    assert!(e.contains("'/none' is not in x.mcap"), "{e}");
    let e = super::choose_topic(p, &topics[..1], None).unwrap_err().to_string();
    assert!(e.contains("no topic holds event messages"), "{e}");
}

/// Cut files give one-line errors naming the file and the place; a tiny memory budget gives a limit
/// error before the chunk's buffer is allocated.
#[test]
fn truncated_files_and_small_budgets_fail_cleanly() {
    let Some(d) = ros_dir() else { return };
    for (name, file) in [
        ("evt3_640x480.bag", d.join("evt3_640x480.bag")),
        ("x.mcap", d.join("libcaer_cmp_davis346/test_events_2_0.mcap")),
        ("x.db3", d.join("libcaer_rollover/libcaer_rollover_0.db3")),
    ] {
        let bytes = std::fs::read(&file).unwrap();
        let cut = bytes[..bytes.len() / 2].to_vec();
        let r = crate::formats::open_input(crate::formats::Input::from_bytes(name, cut), &SourceOptions::default())
            .and_then(|mut s| read_all(s.as_mut()));
        let e = r.unwrap_err().to_string();
        let placed = e.contains("byte") || e.contains("page") || e.contains("row");
        assert!(e.starts_with(name) && placed, "{e}");
        assert!(!e.contains('\n'), "{e}");
        let tiny = SourceOptions {
            limits: crate::limits::Limits::with_max_bytes(4096),
            ..Default::default()
        };
        let r = open_source(&file, &tiny).and_then(|mut s| read_all(s.as_mut()));
        match r {
            Err(crate::Error::Limit { .. }) => {}
            other => panic!("{name}: {:?}", other.map(|b| b.len())),
        }
    }
}

/// A time a ROS message cannot hold (before 0, or past 2^32 s in ROS 1 / 2^31 s in ROS 2) is refused
/// by name, before anything is written.
#[test]
fn writers_refuse_times_ros_cannot_hold() {
    use crate::formats::{create_sink, SinkOptions};
    let dir = tempfile::tempdir().unwrap();
    let info = colour_info();
    for (file, bad_t, what) in [
        ("a.bag", -1, "ROS time (0 to 2^32 s)"),
        ("b.bag", (u32::MAX as i64) * 1_000_000, "ROS time (0 to 2^32 s)"),
        ("c.mcap", (i32::MAX as i64) * 1_000_000, "ROS 2 time (0 to 2^31 s)"),
    ] {
        let path = dir.path().join(file);
        let mut sink = create_sink(&path, &SinkOptions::default(), &info).unwrap();
        let mut ev = stream(3, 346, 260, 0, 1);
        ev.t[2] = bad_t;
        let e = sink.write_batch(&ev).unwrap_err();
        assert_eq!(e.kind(), crate::error::ErrorKind::Parameter, "{e}");
        assert!(
            e.to_string().contains(&format!("t = {bad_t} µs cannot be a {what}")),
            "{e}"
        );
    }
}

/// A 10-bit frame whose values follow the pixel position (so any shift, swap or stride error shows).
fn aps_frame(t: i64, exposure: i64, bits: u32, w: usize, h: usize) -> crate::event::ApsFrame {
    let max = (1u32 << bits) - 1;
    crate::event::ApsFrame {
        t_start_us: t,
        t_end_us: t + exposure,
        index: 0,
        bits,
        width: w,
        height: h,
        values: (0..w * h)
            .map(|i| ((i as u32 * 7 + t as u32) % (max + 1)) as u16)
            .collect(),
    }
}

/// Frames written between batches come back equal (values, depth, exposure start and end, index), as
/// the topic `/dvs/image_raw`, each delivered with the first event written after it, in every writer;
/// `info`'s count is the extras' frames.
#[test]
fn writers_round_trip_frames_between_the_events() {
    use crate::formats::{create_sink, SinkOptions};
    let dir = tempfile::tempdir().unwrap();
    let ev = stream(30_000, 346, 260, 1_000_000, 9);
    let info = colour_info();
    // Frames after events 0 (none before), 10,000 and 20,000, with 10 bits (16-bit Bayer) and 8 bits.
    let cuts = [0usize, 10_000, 20_000, 30_000];
    for bits in [10u32, 8] {
        for (format, c) in [("bag", "none"), ("bag", "lz4"), ("mcap", "none"), ("mcap-dvs", "zstd")] {
            let path = dir.path().join(format!(
                "f_{bits}_{format}_{c}.{}",
                if format == "bag" { "bag" } else { "mcap" }
            ));
            let f: crate::formats::Format = format.parse().unwrap();
            let opts = SinkOptions {
                format: Some(f),
                compression: Some(crate::formats::Compression::parse(c, f).unwrap()),
                ..Default::default()
            };
            let mut sink = create_sink(&path, &opts, &info).unwrap();
            assert!(sink.supports_frames());
            let mut frames = Vec::new();
            for k in 0..3 {
                sink.write_batch(&ev.slice(cuts[k]..cuts[k + 1])).unwrap();
                let mut fr = aps_frame(ev.t[cuts[k + 1] - 1] - 5_000, 4_000, bits, 346, 260);
                fr.index = k as u64;
                sink.write_aps_frame(&fr).unwrap();
                frames.push(fr);
            }
            sink.finish().unwrap();
            let mut s = open_source(&path, &SourceOptions::default()).unwrap();
            let image = s.topics().into_iter().find(|t| t.name == "/dvs/image_raw").unwrap();
            assert_eq!(image.messages, 3, "{format}");
            assert!(image.msg_type.ends_with("Image"), "{}", image.msg_type);
            // One event at a time: each frame comes with the first event after it.
            let (mut back, mut got) = (crate::event::EventBatch::default(), Vec::new());
            while s.read_batch(&mut back, 1).unwrap() == 1 {
                for fr in s.take_frames() {
                    got.push((back.len(), fr));
                }
            }
            got.extend(s.take_frames().into_iter().map(|f| (back.len(), f)));
            assert_eq!(back, ev, "{format} {c}");
            let want: Vec<(usize, crate::event::ApsFrame)> = vec![
                (10_001, frames[0].clone()),
                (20_001, frames[1].clone()),
                (30_000, frames[2].clone()),
            ];
            assert_eq!(got, want, "{format} {c} {bits}");
            let e = s.extras();
            assert_eq!(e.frames, 3);
            assert!(e.skipped.is_empty(), "{:?}", e.skipped);
            // --frames-topic none: the events alone, the images counted as skipped messages.
            let none = SourceOptions {
                frames_topic: Some("none".into()),
                ..Default::default()
            };
            let mut s = open_source(&path, &none).unwrap();
            assert_eq!(read_all(s.as_mut()).unwrap(), ev);
            assert!(s.take_frames().is_empty());
            assert_eq!(s.extras().frames, 0);
        }
    }
}

/// The frames' topic: the one image topic, by name, or none; several are an error listing them.
#[test]
fn frames_topic_choice() {
    let p = std::path::Path::new("x.bag");
    let mut topics = vec![
        topic("/dvs/events", "dvs_msgs/EventArray", 7),
        topic("/dvs/image_raw", "sensor_msgs/Image", 5),
    ];
    assert_eq!(super::choose_frames_topic(p, &topics, None).unwrap(), Some(1));
    assert_eq!(super::choose_frames_topic(p, &topics, Some("none")).unwrap(), None);
    assert_eq!(super::choose_frames_topic(p, &topics[..1], None).unwrap(), None);
    topics.push(topic("/dvs/image_color", "sensor_msgs/msg/Image", 4));
    let e = super::choose_frames_topic(p, &topics, None).unwrap_err().to_string();
    assert!(e.contains("2 image topics: pass --frames-topic NAME"), "{e}");
    assert!(
        e.contains("/dvs/image_raw (5 messages), /dvs/image_color (4 messages)"),
        "{e}"
    );
    assert_eq!(
        super::choose_frames_topic(p, &topics, Some("/dvs/image_color")).unwrap(),
        Some(2)
    );
    let e = super::choose_frames_topic(p, &topics, Some("/dvs/events"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("'/dvs/events' is not a sensor_msgs/Image topic"), "{e}");
}

/// Frames a ROS message or the sensor cannot hold are refused by name.
#[test]
fn writers_refuse_bad_frames() {
    use crate::formats::{create_sink, SinkOptions};
    let dir = tempfile::tempdir().unwrap();
    for file in ["a.bag", "b.mcap"] {
        let mut sink = create_sink(&dir.path().join(file), &SinkOptions::default(), &colour_info()).unwrap();
        let e = sink
            .write_aps_frame(&aps_frame(0, 10, 10, 10, 10))
            .unwrap_err()
            .to_string();
        assert!(e.contains("is 10x10 but the sensor is 346x260"), "{e}");
        let e = sink
            .write_aps_frame(&aps_frame(-5, 10, 10, 346, 260))
            .unwrap_err()
            .to_string();
        assert!(e.contains("t = -5 µs"), "{e}");
        sink.write_aps_frame(&aps_frame(0, 10, 10, 346, 260)).unwrap();
        let e = sink
            .write_aps_frame(&aps_frame(100, 10, 8, 346, 260))
            .unwrap_err()
            .to_string();
        assert!(e.contains("8-bit after 10-bit frames"), "{e}");
    }
}

/// `--message-window` in both writers: N events per message gives ⌈n / N⌉ messages, a time window one
/// message per window that holds events (each at most the cap), and the events come back unchanged; a
/// format without messages refuses the option.
#[test]
fn message_windows_in_both_writers() {
    use crate::formats::ros::sink::MessageSplit;
    use crate::formats::{create_sink, SinkOptions};
    let dir = tempfile::tempdir().unwrap();
    let ev = stream(50_000, 346, 260, 2_000_000, 13);
    let windows = |w: i64| {
        ev.t.iter()
            .map(|t| t / w)
            .collect::<std::collections::BTreeSet<i64>>()
            .len() as u64
    };
    // Events per 1 ms window, split at 10 events.
    let mut per_ms = std::collections::BTreeMap::new();
    for t in &ev.t {
        *per_ms.entry(t / 1000).or_insert(0u64) += 1;
    }
    let capped: u64 = per_ms.values().map(|n| n.div_ceil(10)).sum();
    for format in ["bag", "mcap", "mcap-dvs"] {
        for (spec, want) in [
            ("5000ev", 10),
            ("4096ev", 50_000u64.div_ceil(4096)),
            ("1ms", windows(1000)),
            ("0.1s", windows(100_000)),
            ("1ms,10ev", capped),
        ] {
            let path = dir.path().join(format!("w_{format}_{spec}.x"));
            let opts = SinkOptions {
                format: Some(format.parse().unwrap()),
                message_split: Some(MessageSplit::parse(spec).unwrap()),
                ..Default::default()
            };
            let mut sink = create_sink(&path, &opts, &colour_info()).unwrap();
            sink.write_batch(&ev.slice(0..12_345)).unwrap();
            sink.write_batch(&ev.slice(12_345..50_000)).unwrap();
            sink.finish().unwrap();
            let mut s = open_source(&path, &SourceOptions::default()).unwrap();
            assert_eq!(read_all(s.as_mut()).unwrap(), ev, "{format} {spec}");
            assert_eq!(s.topics()[0].messages, want, "{format} {spec}");
        }
    }
    let opts = SinkOptions {
        message_split: Some(MessageSplit::parse("1ms").unwrap()),
        ..Default::default()
    };
    let e = create_sink(&dir.path().join("x.aedat4"), &opts, &colour_info())
        .err()
        .unwrap();
    assert!(e.to_string().contains("--message-window"), "{e}");
}

/// A container over messages in memory: (topic index, log time ns, bytes).
struct Mock {
    topics: Vec<super::Topic>,
    msgs: Vec<(usize, i64, Vec<u8>)>,
    at: usize,
}

impl super::Container for Mock {
    fn topics(&self) -> &[super::Topic] {
        &self.topics
    }
    fn next(&mut self, want: &[usize]) -> crate::Result<Option<(usize, i64)>> {
        while self.at < self.msgs.len() {
            self.at += 1;
            let (t, log, _) = &self.msgs[self.at - 1];
            if want.contains(t) {
                return Ok(Some((*t, *log)));
            }
        }
        Ok(None)
    }
    fn message(&self) -> &[u8] {
        &self.msgs[self.at - 1].2
    }
    fn place(&self) -> String {
        format!("message {}", self.at - 1)
    }
}

/// A CDR `sensor_msgs/Imu` stamped `stamp_ns`, its fields written one by one from the definition.
fn cdr_imu(stamp_ns: i64, gyro: [f64; 3], accel: [f64; 3]) -> Vec<u8> {
    let mut m = super::msgs::Wr::new(super::msgs::Ser::Cdr, 400);
    m.header(0, stamp_ns); // stamp, frame_id "" (4 + 1 bytes): the next f64 is padded to 8
    let f = |m: &mut super::msgs::Wr, v: f64| m.u64(v.to_bits());
    for v in [0.0, 0.0, 0.0, 1.0] {
        f(&mut m, v);
    }
    for _ in 0..9 {
        f(&mut m, -1.0);
    }
    for v in gyro {
        f(&mut m, v);
    }
    for _ in 0..9 {
        f(&mut m, -1.0);
    }
    for v in accel {
        f(&mut m, v);
    }
    for _ in 0..9 {
        f(&mut m, -1.0);
    }
    m.b
}

/// A CDR `EventPacket` of `encoding` with `payload`.
fn cdr_packet(encoding: &str, time_base: u64, payload: &[u8]) -> Vec<u8> {
    let mut m = super::msgs::Wr::new(super::msgs::Ser::Cdr, 64 + payload.len());
    m.header(0, time_base as i64);
    m.u32(260);
    m.u32(346);
    m.u64(0);
    m.u64(time_base);
    m.string(encoding);
    m.u8(0);
    m.u32(payload.len() as u32);
    m.b.extend_from_slice(payload);
    m.b
}

/// IMU samples from the one `sensor_msgs/Imu` topic, in AEDAT 4's units (π rad/s = 180 °/s, 9.80665
/// m/s² = 1 g), and triggers from `trigger` packets (bit 63 1: rising, kind 1; 0: falling, kind 2;
/// t = time_base + bits 31–0 ns), handed out with side_streams and counted without.
#[test]
fn imu_samples_and_trigger_packets() {
    use crate::formats::{EventSource, Format};
    let topics = vec![
        topic("/events", "event_camera_msgs/msg/EventPacket", 2),
        topic("/imu", "sensor_msgs/msg/Imu", 2),
    ];
    let trig =
        |dt_ns: u32, rising: bool| -> [u8; 8] { (dt_ns as u64 | (3u64 << 48) | ((rising as u64) << 63)).to_le_bytes() };
    let mut p1 = Vec::new();
    p1.extend_from_slice(&trig(5_000, true));
    p1.extend_from_slice(&trig(9_999, false));
    let msgs = vec![
        (
            1,
            10,
            cdr_imu(
                1_000_000_500,
                [std::f64::consts::PI, 0.0, -std::f64::consts::FRAC_PI_2],
                [0.0, 9.80665, -19.6133],
            ),
        ),
        (0, 20, cdr_packet("trigger", 2_000_000_000, &p1)),
        (1, 30, cdr_imu(3_000_000_000, [0.0; 3], [0.0; 3])),
        (0, 40, cdr_packet("trigger", 4_000_000_000, &trig(1_000, true))),
    ];
    for side in [true, false] {
        let mock = Mock {
            topics: topics.clone(),
            msgs: msgs.clone(),
            at: 0,
        };
        let opts = SourceOptions {
            side_streams: side,
            sensor_size: Some((346, 260)),
            ..Default::default()
        };
        let mut s = super::RosSource::new("mock.mcap".into(), Format::Mcap, Box::new(mock), &opts).unwrap();
        assert_eq!(read_all(&mut s).unwrap().len(), 0);
        let e = s.extras();
        assert_eq!((e.imu, e.triggers), (2, 3));
        assert!(e.skipped.is_empty(), "{:?}", e.skipped);
        let (imu, trig) = (s.take_imu(), s.take_triggers());
        if !side {
            assert!(imu.is_empty() && trig.is_empty());
            continue;
        }
        assert_eq!(imu.len(), 2);
        assert_eq!(imu[0].t_us, 1_000_000);
        assert_eq!(imu[0].gyro_dps, [180.0, 0.0, -90.0]);
        assert_eq!(imu[0].accel_g, [0.0, 1.0, -2.0]);
        assert_eq!((imu[0].temperature_c, imu[0].mag_ut), (0.0, [0.0; 3]));
        assert_eq!(imu[1].t_us, 3_000_000);
        let got: Vec<(i64, i8)> = trig.iter().map(|t| (t.t_us, t.kind)).collect();
        assert_eq!(got, vec![(2_000_005, 1), (2_000_009, 2), (4_000_001, 1)]);
    }
}

/// A rosbag2 folder whose `metadata.yaml` lists several storage files (a split recording) reads them
/// in the order listed, as one stream: here the real libcaer file twice gives its events twice, in
/// order (2 × 334,331), and its topic's messages added (2 × 201); a listed file of another kind is
/// refused by name.
#[test]
fn split_rosbag2_folders_read_in_order() {
    let Some(d) = ros_dir() else { return };
    let src = d.join("libcaer_rollover");
    let one = read_all(open_source(&src, &SourceOptions::default()).unwrap().as_mut()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let meta = std::fs::read_to_string(src.join("metadata.yaml")).unwrap();
    for name in ["rec_0.db3", "rec_1.db3"] {
        std::fs::copy(src.join("libcaer_rollover_0.db3"), dir.path().join(name)).unwrap();
    }
    let split = meta.replace(
        "  relative_file_paths:\n    - libcaer_rollover_0.db3\n",
        "  relative_file_paths:\n    - rec_0.db3\n    - rec_1.db3\n",
    );
    assert_ne!(split, meta);
    std::fs::write(dir.path().join("metadata.yaml"), &split).unwrap();
    let mut s = open_source(dir.path(), &SourceOptions::default()).unwrap();
    assert_eq!(s.format(), "db3");
    assert_eq!(s.topics()[0].messages, 402);
    let both = read_all(s.as_mut()).unwrap();
    assert_eq!(both.len(), 2 * 334_331);
    assert_eq!(both.slice(0..one.len()), one);
    assert_eq!(both.slice(one.len()..both.len()), one);
    std::fs::write(dir.path().join("rec_2.bag"), b"#ROSBAG V2.0\n").unwrap();
    std::fs::write(
        dir.path().join("metadata.yaml"),
        split.replace("    - rec_1.db3\n", "    - rec_1.db3\n    - rec_2.bag\n"),
    )
    .unwrap();
    let e = open_source(dir.path(), &SourceOptions::default())
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("rec_2.bag") && e.contains("all .db3 or all .mcap"), "{e}");
}
