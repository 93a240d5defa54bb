//! Peer tests for the NumPy (.npy, .npz), text and CSV formats: numpy loads our .npy and .npz (with tonic's
//! dtype, checked against tonic 1.7's own `events_struct`) and our text (`numpy.loadtxt`); faery 0.7.1 reads our
//! CSV; and we read files written by numpy (other dtypes, byte orders, field orders, padding, `savez`,
//! `savez_compressed`) and by faery's CSV encoder. Every comparison is event for event.
//! The scripts are `scripts/peers/npy_numpy.py`, `text_loadtxt.py` and `text_faery.py`.

mod common;

use common::{assert_same, columns, s, stream};

use chromadvs::formats::{create_sink, open_source, read_all, SinkOptions, SourceOptions, StreamInfo};
use chromadvs::sensor::Cfa;
use chromadvs::EventBatch;
use std::path::Path;

fn write(path: &Path, compression: Option<&str>, info: &StreamInfo, events: &EventBatch) {
    let opts = SinkOptions {
        format: None,
        compression: compression.map(|c| {
            chromadvs::formats::Compression::parse(c, chromadvs::formats::sink_format(path, None).unwrap()).unwrap()
        }),
        // Tests write the same path more than once.
        outputs: chromadvs::io::output::Outputs::new(true),
        message_split: None,
    };
    let mut sink = create_sink(path, &opts, info).unwrap();
    sink.write_batch(events).unwrap();
    sink.finish().unwrap();
}

fn colour_info() -> StreamInfo {
    let mut info = StreamInfo::new(346, 260, Cfa::parse("RG/GB").unwrap());
    info.sensor_name = "davis346-color".into();
    info.theta_on = 0.25;
    info.theta_off = 0.3;
    info.params = vec![("seed".into(), "7".into()), ("realism".into(), "typical".into())];
    info
}

#[test]
fn numpy_loads_our_npy_with_tonics_dtype() {
    let Some(py) = common::peer_python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ours.npy");
    // Large Unix-µs timestamps and edge pixels.
    let events = stream(50_000, 346, 260, 1_700_000_000_000_000, 1);
    write(&path, None, &colour_info(), &events);
    let out = dir.path().join("cols");
    let o = common::run_peer(&py, "npy_numpy.py", &["read", s(&path), s(&out)]);
    assert!(o.contains("events 50000"), "{o}");
    assert_same("numpy.load of our .npy", &columns(&out), &events);
}

#[test]
fn numpy_loads_our_npz_events_and_metadata() {
    let Some(py) = common::peer_python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let info = colour_info();
    let events = stream(40_000, 346, 260, 5, 2);
    for comp in [None, Some("deflate")] {
        let path = dir.path().join("ours.npz");
        write(&path, comp, &info, &events);
        let out = dir.path().join("cols");
        let o = common::run_peer(&py, "npy_numpy.py", &["read", s(&path), s(&out)]);
        assert_same(&format!("numpy.load of our .npz ({comp:?})"), &columns(&out), &events);
        let meta: serde_json::Value = serde_json::from_str(o.lines().next().unwrap()).unwrap();
        assert_eq!(meta["sensor_size"], serde_json::json!([346, 260]), "{o}");
        assert_eq!(meta["sensor_size_dtype"], "int64");
        assert_eq!(meta["cfa"], "RG/GB");
        assert_eq!(meta["sensor_name"], "davis346-color");
        assert_eq!(meta["tool"], info.tool.as_str());
        assert_eq!(meta["theta_on"], 0.25);
        assert_eq!(meta["theta_off"], 0.3);
        assert_eq!(
            meta["params"],
            serde_json::json!([["seed", "7"], ["realism", "typical"]])
        );
        // And our reader gives back the same StreamInfo.
        let mut src = open_source(&path, &SourceOptions::default()).unwrap();
        assert_eq!(src.info(), &info);
        assert_same("our .npz", &read_all(src.as_mut()).unwrap(), &events);
    }
}

#[test]
fn we_read_npy_and_npz_written_by_numpy() {
    let Some(py) = common::peer_python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let listing = common::run_peer(&py, "npy_numpy.py", &["write", s(dir.path())]);
    let want = columns(&dir.path().join("expected"));
    assert_eq!(want.len(), 20_000);
    let mut seen = 0;
    for name in listing.lines().map(str::trim).filter(|l| !l.is_empty()) {
        let path = dir.path().join(name);
        let mut src = open_source(&path, &SourceOptions::default()).unwrap_or_else(|e| panic!("{name}: {e}"));
        let got = read_all(src.as_mut()).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_same(name, &got, &want);
        // Geometry: the archives written with sensor_size carry it; the rest are scanned (max + 1).
        let (w, h) = (src.info().width, src.info().height);
        assert_eq!((w, h), (346, 260), "{name}");
        assert!(src.info().cfa.is_mono(), "{name}: no CFA recorded, so mono");
        seen += 1;
    }
    assert_eq!(seen, 9, "{listing}");
}

#[test]
fn numpy_loadtxt_reads_our_text() {
    let Some(py) = common::peer_python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ours.txt");
    let info = colour_info();
    // Times up to about 2^43 µs stay exact through float64 seconds.
    let events = stream(30_000, 346, 260, 8_000_000_000_000, 3);
    write(&path, None, &info, &events);
    let out = dir.path().join("cols");
    let o = common::run_peer(&py, "text_loadtxt.py", &[s(&path), s(&out)]);
    assert!(o.contains("events 30000"), "{o}");
    assert!(o.contains("header cfa=RG/GB") && o.contains("header width=346"), "{o}");
    assert_same("numpy.loadtxt of our text", &columns(&out), &events);
    let mut src = open_source(&path, &SourceOptions::default()).unwrap();
    assert_eq!(src.info(), &info);
    assert_same("our text", &read_all(src.as_mut()).unwrap(), &events);
}

#[test]
fn faery_reads_our_csv() {
    let Some(py) = common::peer_python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ours.csv");
    let events = stream(30_000, 1280, 720, 913_716_224, 4);
    write(&path, None, &StreamInfo::mono(1280, 720), &events);
    let out = dir.path().join("cols");
    let o = common::run_peer(&py, "text_faery.py", &["read", s(&path), "1280", "720", s(&out)]);
    assert!(o.contains("events 30000"), "{o}");
    assert_same("faery reading our CSV", &columns(&out), &events);
}

#[test]
fn we_read_faerys_csv() {
    let Some(py) = common::peer_python() else { return };
    let dir = tempfile::tempdir().unwrap();
    common::run_peer(&py, "text_faery.py", &["write", s(dir.path())]);
    let want = columns(&dir.path().join("expected"));
    let mut src = open_source(&dir.path().join("faery.csv"), &SourceOptions::default()).unwrap();
    assert_eq!(src.format(), "csv");
    // faery's header row `t,x@1280,y@720,on` carries the sensor size.
    assert_eq!((src.info().width, src.info().height), (1280, 720));
    assert_same("faery's CSV", &read_all(src.as_mut()).unwrap(), &want);
}
