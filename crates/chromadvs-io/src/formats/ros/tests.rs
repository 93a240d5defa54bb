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
