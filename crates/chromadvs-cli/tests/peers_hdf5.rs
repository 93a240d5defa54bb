//! Peer tests for the HDF5 layouts (`h5`, `h5-v2e`, `h5-dsec`) against h5py 3.16 (libhdf5 2.0) with
//! hdf5plugin 7.1: h5py reads every file we write (each layout and compression, a real recording
//! converted to each layout) with identical events, metadata attributes, dtypes and filters; and we read
//! the files h5py writes (v2e's own writing pattern, DSEC with Blosc zstd / LZ4 / LZ4HC + bit shuffle /
//! BloscLZ / zlib, our layout with gzip, LZF + fletcher32, contiguous storage and odd dtypes, and
//! everything again with `libver='latest'`) event for event; and tonic 1.7's DSEC loader reads our `h5-dsec`
//! files. The scripts are `scripts/peers/hdf5_h5py.py` and `hdf5_tonic.py`.

mod common;

use common::{assert_same, columns, s, stream};

use chromadvs::formats::{create_sink, open_source, read_all, SinkOptions, SourceOptions, StreamInfo};
use chromadvs::sensor::Cfa;
use chromadvs::EventBatch;
use std::path::Path;

fn colour_info(w: usize, h: usize) -> StreamInfo {
    let mut i = StreamInfo::new(w, h, Cfa::parse("RG/BW").unwrap());
    i.sensor_name = "davis346-color".into();
    i.theta_on = 0.25;
    i.theta_off = 0.3;
    i.params = vec![
        ("fps".into(), "240".into()),
        ("contrast".into(), "0.2 (ünïcode)".into()),
    ];
    i
}

fn write(path: &Path, format: &str, compression: Option<&str>, info: &StreamInfo, events: &EventBatch) {
    let opts = SinkOptions {
        format: Some(format.parse().unwrap()),
        compression: compression.map(|c| chromadvs::formats::Compression::parse(c, format.parse().unwrap()).unwrap()),
        // Tests write the same path more than once.
        outputs: chromadvs::io::output::Outputs::new(true),
        message_split: None,
    };
    let mut sink = create_sink(path, &opts, info).unwrap();
    // Odd batch sizes, so chunks fill across batches.
    for part in events.t.chunks(30_001).enumerate().map(|(i, c)| (i * 30_001, c.len())) {
        let (lo, n) = part;
        let b = events.slice(lo..lo + n);
        sink.write_batch(&b).unwrap();
    }
    sink.finish().unwrap();
}

/// Runs the peer's reader on `file` and checks the events and the attributes against ours.
fn peer_reads(python: &Path, layout: &str, file: &Path, info: &StreamInfo, events: &EventBatch) -> serde_json::Value {
    let out = file.with_extension("cols");
    let line = common::run_peer(python, "hdf5_h5py.py", &["read", layout, s(file), s(&out)]);
    assert_same(
        &format!("h5py reading our {layout} {}", file.display()),
        &columns(&out),
        events,
    );
    let j: serde_json::Value = serde_json::from_str(line.trim()).unwrap();
    let a = &j["attrs"];
    assert_eq!(a["width"], info.width as u64);
    assert_eq!(a["height"], info.height as u64);
    assert_eq!(a["cfa"], info.cfa.to_string());
    assert_eq!(a["sensor"], info.sensor_name.as_str());
    assert_eq!(a["theta_on"], info.theta_on);
    assert_eq!(a["theta_off"], info.theta_off);
    assert_eq!(a["tool"], info.tool.as_str());
    let keys: Vec<&str> = info.params.iter().map(|(k, _)| k.as_str()).collect();
    let values: Vec<&str> = info.params.iter().map(|(_, v)| v.as_str()).collect();
    assert_eq!(a["param_keys"], serde_json::json!(keys));
    assert_eq!(a["param_values"], serde_json::json!(values));
    assert_eq!(j["superblock"], 0);
    j
}

#[test]
fn h5py_reads_our_files() {
    let Some(python) = common::peer_python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let info = colour_info(346, 260);
    let events = stream(200_000, 346, 260, 1_000_000, 7);
    for (layout, comp, filters) in [
        ("h5", Some("gzip"), vec!["gzip", "shuffle"]),
        ("h5", None, vec!["gzip", "shuffle"]),
        ("h5", Some("none"), vec![]),
        ("h5", Some("blosc-zstd"), vec!["32001"]),
        ("h5-v2e", Some("gzip"), vec!["gzip"]),
        ("h5-v2e", Some("none"), vec![]),
        ("h5-dsec", None, vec!["32001"]),
        ("h5-dsec", Some("blosc-lz4"), vec!["32001"]),
        ("h5-dsec", Some("gzip"), vec!["gzip", "shuffle"]),
        ("h5-dsec", Some("none"), vec![]),
    ] {
        let path = dir.path().join(format!("{layout}_{}.h5", comp.unwrap_or("default")));
        write(&path, layout, comp, &info, &events);
        let j = peer_reads(&python, layout, &path, &info, &events);
        let ds = &j["datasets"];
        let main = if layout == "h5-v2e" { "events" } else { "events/t" };
        assert_eq!(ds[main]["filters"], serde_json::json!(filters), "{layout} {comp:?}");
        match layout {
            "h5" => {
                assert_eq!(ds["events/t"]["dtype"], "<i8");
                assert_eq!(ds["events/t"]["maxshape"], serde_json::json!([-1]));
            }
            "h5-v2e" => {
                assert_eq!(ds["events"]["shape"], serde_json::json!([events.len(), 4]));
                assert_eq!(ds["events"]["maxshape"], serde_json::json!([-1, 4]));
            }
            _ => {
                assert_eq!(ds["events/t"]["dtype"], "<u4");
                assert_eq!(ds["ms_to_idx"]["dtype"], "<u8");
                assert_eq!(ds["t_offset"]["shape"], serde_json::json!([]));
            }
        }
    }
    // Enough chunks (77 per column of h5, 153 of v2e) that the chunk B-trees have two levels.
    let many = stream(5_000_000, 346, 260, 0, 11);
    for layout in ["h5", "h5-v2e"] {
        let path = dir.path().join(format!("{layout}_many.h5"));
        write(&path, layout, Some("none"), &info, &many);
        peer_reads(&python, layout, &path, &info, &many);
        std::fs::remove_file(&path).unwrap();
    }
    // v2e with times beyond uint32: stored relative to the first event, offset in /events' t_offset.
    let late = stream(50_000, 346, 260, 1_605_537_493_718_345, 3);
    let path = dir.path().join("v2e_late.h5");
    write(&path, "h5-v2e", None, &info, &late);
    peer_reads(&python, "h5-v2e", &path, &info, &late);
}

#[test]
fn h5py_reads_a_real_recording_converted_to_each_layout() {
    let Some(python) = common::peer_python() else { return };
    let Some(raw) = common::real_sample("gen3_evt2.raw") else {
        return;
    };
    let opts = SourceOptions {
        sensor_size: Some((640, 480)),
        ..SourceOptions::default()
    };
    let mut src = open_source(&raw, &opts).unwrap();
    let events = read_all(src.as_mut()).unwrap();
    assert_eq!(events.len(), 521_252, "the README's count");
    let info = src.info().clone();
    let dir = tempfile::tempdir().unwrap();
    for layout in ["h5", "h5-v2e", "h5-dsec"] {
        let path = dir.path().join(format!("real_{layout}.h5"));
        write(&path, layout, None, &info, &events);
        peer_reads(&python, layout, &path, &info, &events);
        // And our reader gives the recording back.
        let mut back = open_source(&path, &SourceOptions::default()).unwrap();
        assert_eq!(back.format(), layout);
        assert_same(
            &format!("our {layout} of the recording"),
            &read_all(back.as_mut()).unwrap(),
            &events,
        );
    }
}

#[test]
fn we_read_files_h5py_writes() {
    let Some(python) = common::peer_python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let listing = common::run_peer(&python, "hdf5_h5py.py", &["write", s(dir.path())]);
    let mut seen = 0;
    for line in listing.lines() {
        let mut f = line.split_whitespace();
        let (name, layout, sensor) = (f.next().unwrap(), f.next().unwrap(), f.next().unwrap());
        let (w, h) = sensor.split_once('x').unwrap();
        let (w, h): (usize, usize) = (w.parse().unwrap(), h.parse().unwrap());
        let want = columns(&dir.path().join(format!("expected_{sensor}")));
        let path = dir.path().join(format!("{name}.h5"));
        let mut src = open_source(&path, &SourceOptions::default()).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(src.format(), layout, "{name}");
        let got = read_all(src.as_mut()).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_same(name, &got, &want);
        let info = src.info();
        assert_eq!((info.width, info.height), (w, h), "{name}: sensor size");
        if layout == "h5" {
            // Attributes as h5py writes Python values: variable-length strings, float32, int64.
            assert_eq!(info.cfa.to_string(), "RG/BW", "{name}");
            assert_eq!(info.sensor_name, "davis346-color", "{name}");
            assert_eq!((info.theta_on, info.theta_off), (0.25, 0.5), "{name}");
            assert_eq!(info.tool, "h5py", "{name}");
        } else {
            assert!(info.cfa.is_mono(), "{name}: no CFA recorded");
        }
        seen += 1;
    }
    assert!(seen >= 18, "the script wrote {seen} files");
}

#[test]
fn tonic_dsec_loader_reads_our_dsec_files() {
    let Some(python) = common::peer_python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let info = colour_info(640, 480);
    // DSEC-like times: tens of seconds into the recording clock, stored relative to t_offset.
    let events = stream(120_000, 640, 480, 47_000_123_456, 5);
    for comp in [None, Some("blosc-lz4"), Some("gzip")] {
        let path = dir.path().join(format!("events_{}.h5", comp.unwrap_or("default")));
        write(&path, "h5-dsec", comp, &info, &events);
        let out = dir.path().join(format!("tonic_{}", comp.unwrap_or("default")));
        let line = common::run_peer(&python, "hdf5_tonic.py", &[s(&path), s(&out)]);
        assert_same(
            &format!("tonic reading our h5-dsec ({comp:?})"),
            &columns(&out),
            &events,
        );
        let j: serde_json::Value = serde_json::from_str(line.trim()).unwrap();
        let span = events.t[events.len() - 1] - events.t[0];
        assert_eq!(
            j["ms_to_idx"],
            span as u64 / 1000 + 1,
            "one ms_to_idx entry per millisecond"
        );
    }
}
