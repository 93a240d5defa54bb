//! End-to-end tests of `chromadvs filter` and `simulate --noise-labels`: the simulator labels every
//! event, the filters are scored against those labels, metadata survives, and bad input fails with
//! a one-line error.

mod common;

use common::{ok, run, s};

/// A `--realism typical` moving ColorChecker: every event labelled; the default filters keep most
/// of its signal and remove most of its noise (the simulator's truth, not the filter's own say),
/// and the output keeps the sensor's CFA.
#[test]
fn filter_scores_against_the_simulators_labels_and_keeps_metadata() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (ev, labels, out) = (d.join("ev.txt"), d.join("labels.npy"), d.join("clean.aedat4"));
    ok(&run(&[
        "simulate",
        "stimulus:checker",
        "--sensor",
        "davis346-color",
        "--size",
        "96x72",
        "--duration",
        "0.5",
        "--realism",
        "typical",
        "--seed",
        "3",
        "--noise-labels",
        s(&labels),
        "-o",
        s(&ev),
        "-q",
    ]));
    let bytes = std::fs::read(&labels).unwrap();
    let head = String::from_utf8_lossy(&bytes[..128]);
    assert!(head.contains("'descr': '|u1'"), "{head}");
    let o = run(&["filter", s(&ev), "-o", s(&out), "--labels", s(&labels), "--json", "-q"]);
    ok(&o);
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let classes = r["labels"]["classes"].as_array().unwrap();
    let total: u64 = classes.iter().map(|c| c["events"].as_u64().unwrap()).sum();
    assert_eq!(total, r["events_read"].as_u64().unwrap(), "one label per event");
    assert_eq!(bytes.len() as u64 - 128, total);
    let noise: u64 = classes[1..].iter().map(|c| c["events"].as_u64().unwrap()).sum();
    assert!(
        noise > 0 && classes[0]["events"].as_u64().unwrap() > noise,
        "{classes:?}"
    );
    let kept = r["labels"]["signal_kept_fraction"].as_f64().unwrap();
    let removed = r["labels"]["noise_removed_fraction"].as_f64().unwrap();
    assert!(kept > 0.9 && removed > 0.5, "kept {kept}, removed {removed}");
    let info = run(&["info", s(&out), "--json"]);
    ok(&info);
    let j: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
    assert_eq!(j["cfa"], "RG/GB");
    assert_eq!(j["events"], r["events_written"]);
    // The same filters as a reconstruction stage, with the events each removed in the summary.
    let recon = d.join("recon");
    let summary = d.join("summary.json");
    ok(&run(&[
        "reconstruct",
        s(&ev),
        "-o",
        s(&recon),
        "--denoise",
        "default",
        "--bin-ms",
        "50",
        "--summary-json",
        s(&summary),
        "-q",
    ]));
    let rj: serde_json::Value = serde_json::from_slice(&std::fs::read(&summary).unwrap()).unwrap();
    let removed: u64 = rj["denoise"]["removed"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["events"].as_u64().unwrap())
        .sum();
    assert_eq!(
        removed,
        r["events_read"].as_u64().unwrap() - r["events_written"].as_u64().unwrap()
    );
    let dropped: u64 = rj["dropped"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["events"].as_u64().unwrap())
        .sum();
    assert_eq!(
        rj["events_used"].as_u64().unwrap() + dropped,
        rj["events_read"].as_u64().unwrap()
    );
}

#[test]
fn bad_filter_input_fails_with_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let ev = d.join("ev.txt");
    ok(&run(&[
        "simulate",
        "stimulus:blobs",
        "--size",
        "32x24",
        "--duration",
        "0.05",
        "-o",
        s(&ev),
        "-q",
    ]));
    let o = run(&["filter", s(&ev), "-o", s(&d.join("o.txt")), "--method", "median"]);
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("median") && e.lines().count() == 1, "{e}");
    // Labels of another simulation: refused, naming the file.
    let other = d.join("other.npy");
    ok(&run(&[
        "simulate",
        "stimulus:blobs",
        "--size",
        "32x24",
        "--duration",
        "0.1",
        "--noise-labels",
        s(&other),
        "-o",
        s(&d.join("other.txt")),
        "-q",
    ]));
    let o = run(&["filter", s(&ev), "-o", s(&d.join("o.txt")), "--labels", s(&other)]);
    assert_eq!(o.status.code(), Some(1));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("other.npy") && e.lines().count() == 1, "{e}");
}

/// `filter` is a conversion with the denoiser as its stage: IMU samples and triggers are carried
/// into a format that holds them, and what an output cannot hold is named with its count. A pixel
/// firing every 400 µs under a 1 ms refractory period keeps every third event (0, 1200, 2400 µs
/// after its first), derived here from the rule itself.
#[test]
fn filter_carries_imu_and_triggers_and_says_what_it_drops() {
    use chromadvs::formats::{open_source, read_all, SourceOptions};
    use chromadvs::EventBatch;
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let src = d.join("src.aedat4");
    let (b, imu, triggers) = common::aedat4_with_side_streams(&src);
    let mut last_kept = std::collections::HashMap::new();
    let mut want = EventBatch::default();
    for e in b.iter() {
        let prev = last_kept.get(&(e.x, e.y)).copied();
        if prev.is_none_or(|p: i64| e.t - p >= 1000) {
            last_kept.insert((e.x, e.y), e.t);
            want.push(e);
        }
    }
    let out = d.join("out.aedat4");
    let args = ["--method", "refractory", "--refractory-ms", "1", "--json", "-q"];
    let o = run(&[&["filter", s(&src), "-o", s(&out)][..], &args].concat());
    ok(&o);
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(r["imu_written"], 40, "{r}");
    assert_eq!(r["triggers_written"], 7, "{r}");
    assert_eq!(r["events_written"].as_u64().unwrap(), want.len() as u64, "{r}");
    let mut back = open_source(
        &out,
        &SourceOptions {
            side_streams: true,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(read_all(back.as_mut()).unwrap(), want);
    assert_eq!((back.take_imu(), back.take_triggers()), (imu, triggers));
    // Text holds neither: the run says so, with the counts, even under -q.
    let txt = d.join("out.txt");
    let o = run(&[&["filter", s(&src), "-o", s(&txt)][..], &args].concat());
    ok(&o);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("not carried over") && err.contains("40 IMU samples"),
        "{err}"
    );
    assert!(err.contains("7 triggers"), "{err}");
}
