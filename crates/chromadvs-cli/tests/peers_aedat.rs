//! Peer tests for AEDAT 2.0 and 3.1: files written by our library are decoded by tonic (1.7, the only
//! maintained reader of these formats in the peer environment; there is no maintained writer of either on PyPI,
//! so the other direction is covered by the hand-built byte vectors in the unit tests) and must give the same
//! events, one by one. `scripts/peers/aedat_tonic.py` documents which parts tonic decodes itself.

mod common;

use common::{assert_same, columns, s, stream};

use chromadvs::formats::{create_sink, open_source, read_all, SinkOptions, SourceOptions, StreamInfo};
use chromadvs::sensor::Cfa;
use chromadvs::EventBatch;
use std::path::Path;

fn write(path: &Path, format: &str, info: &StreamInfo, events: &EventBatch) {
    let opts = SinkOptions {
        format: Some(format.parse().unwrap()),
        compression: None,
        // Tests write the same path more than once.
        outputs: chromadvs::io::output::Outputs::new(true),
        message_split: None,
    };
    let mut sink = create_sink(path, &opts, info).unwrap();
    sink.write_batch(events).unwrap();
    sink.finish().unwrap();
}

#[test]
fn tonic_reads_our_colour_davis346_aedat2_event_for_event() {
    let Some(py) = common::peer_python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("c346.aedat");
    let mut info = StreamInfo::new(346, 260, Cfa::parse("RG/GB").unwrap());
    info.sensor_name = "davis346-color".into();
    info.theta_on = 0.2;
    let mut ev = stream(50_000, 346, 260, 1_000_000, 1);
    ev.y[0] = 5; // a first record that needs no filler (see the next test)
    write(&path, "aedat2", &info, &ev);
    let out = dir.path().join("tonic");
    let said = common::run_peer(&py, "aedat_tonic.py", &["davis346", s(&path), s(&out)]);
    assert!(said.contains("events 50000"), "{said}");
    assert_same("tonic read_davis_346", &columns(&out), &ev);
    // And our reader agrees with what we wrote, metadata included.
    let mut src = open_source(&path, &SourceOptions::default()).unwrap();
    assert_eq!(src.info(), &info);
    assert_same("our reader", &read_all(src.as_mut()).unwrap(), &ev);
}

#[test]
fn tonic_sees_the_filler_record_as_one_extra_event() {
    // A first event at raw y 140..143 would start the data with '#'; we write a filler record first, which our
    // reader drops and tonic (which does not know about fillers) reports as an event at raw address 0x400.
    let Some(py) = common::peer_python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("hash.aedat");
    let info = StreamInfo::mono(346, 260);
    let mut ev = stream(1000, 346, 260, 10, 2);
    ev.y[0] = 259 - 141;
    write(&path, "aedat2", &info, &ev);
    let out = dir.path().join("tonic");
    common::run_peer(&py, "aedat_tonic.py", &["davis346", s(&path), s(&out)]);
    let got = columns(&out);
    assert_eq!(got.len(), ev.len() + 1);
    assert_eq!((got.x[0], got.y[0], got.p[0], got.t[0]), (345, 259, false, ev.t[0]));
    let rest = got.slice(1..got.len());
    assert_same("tonic after the filler", &rest, &ev);
    assert_same(
        "our reader",
        &read_all(open_source(&path, &SourceOptions::default()).unwrap().as_mut()).unwrap(),
        &ev,
    );
}

#[test]
fn tonic_parses_our_aedat2_for_every_layout() {
    let Some(py) = common::peer_python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let sensors = [
        StreamInfo::mono(240, 180),
        StreamInfo::new(640, 480, Cfa::parse("RG/GB").unwrap()),
        StreamInfo::mono(128, 128),
        StreamInfo::new(188, 192, Cfa::parse("RG/BW").unwrap()),
        StreamInfo::mono(346, 260),
    ];
    for (k, info) in sensors.iter().enumerate() {
        let (w, h) = (info.width, info.height);
        let path = dir.path().join(format!("l{k}.aedat"));
        let mut ev = stream(20_000, w as u16, h as u16, 3_000_000_000, 10 + k as u64);
        ev.y[0] = 0;
        write(&path, "aedat2", info, &ev);
        let out = dir.path().join(format!("tonic{k}"));
        let (ws, hs) = (w.to_string(), h.to_string());
        let said = common::run_peer(&py, "aedat_tonic.py", &["aedat2", s(&path), s(&out), &ws, &hs]);
        assert!(said.contains("version 2.0"), "{said}");
        assert_same(&format!("tonic, {w}x{h}"), &columns(&out), &ev);
    }
}

#[test]
fn tonic_reads_our_aedat3_packets() {
    let Some(py) = common::peer_python() else { return };
    let dir = tempfile::tempdir().unwrap();
    for (k, (info, t0)) in [
        (StreamInfo::new(346, 260, Cfa::parse("RG/GB").unwrap()), 0i64),
        (StreamInfo::mono(128, 128), 2_000_000_000),
        // Times past 2^31 µs: tonic ignores the packets' overflow counters, so only the low 31 bits compare.
        (StreamInfo::mono(640, 480), (5i64 << 31) - 10_000),
    ]
    .into_iter()
    .enumerate()
    {
        let path = dir.path().join(format!("e{k}.aedat"));
        let ev = stream(30_000, info.width as u16, info.height as u16, t0, 20 + k as u64);
        write(&path, "aedat3", &info, &ev);
        let out = dir.path().join(format!("tonic{k}"));
        let said = common::run_peer(&py, "aedat_tonic.py", &["aedat3", s(&path), s(&out)]);
        assert!(said.contains("version 3.1"), "{said}");
        let mut low = ev.clone();
        low.t.iter_mut().for_each(|t| *t &= 0x7FFF_FFFF);
        assert_same(&format!("tonic, aedat3 case {k}"), &columns(&out), &low);
        let mut src = open_source(&path, &SourceOptions::default()).unwrap();
        assert_eq!(src.info(), &info);
        assert_same("our reader", &read_all(src.as_mut()).unwrap(), &ev);
    }
}

#[test]
fn real_evt2_recording_through_our_aedat_files_keeps_faerys_digests() {
    // gen3_evt2.raw decoded by our EVT 2.0 reader, written by our AEDAT writers and decoded by tonic must give
    // the SHA3-224 column digests that faery computed from the original (../shared/data/real/README.md).
    let Some(py) = common::peer_python() else { return };
    let Some(real) = common::real_sample("gen3_evt2.raw") else {
        return;
    };
    let want = "sha3 9855ba39c1baea316ae623b72466e420df60a7510248391856eb4eaf \
                93fc6cff19b483fd48ca53345c6c1cf05123681d7b7272a1717e9303 \
                07cfaef58e5fa71ce9910ed5b88fb7e9fcf71e4a8654cc2c4666f1ae \
                d2b5e9c4047f4c431937b24cd46c8b504e055372b0ded1df77f0ffa1";
    let mut src = open_source(&real, &SourceOptions::default()).unwrap();
    let info = src.info().clone();
    let ev = read_all(src.as_mut()).unwrap();
    assert_eq!((ev.len(), info.width, info.height), (521_252, 640, 480));
    let dir = tempfile::tempdir().unwrap();
    for format in ["aedat2", "aedat3"] {
        let path = dir.path().join(format!("gen3.{format}"));
        write(&path, format, &info, &ev);
        let out = dir.path().join(format!("tonic_{format}"));
        let said = match format {
            "aedat2" => common::run_peer(&py, "aedat_tonic.py", &["aedat2", s(&path), s(&out), "640", "480"]),
            _ => common::run_peer(&py, "aedat_tonic.py", &["aedat3", s(&path), s(&out)]),
        };
        assert!(said.contains("events 521252"), "{format}: {said}");
        assert!(
            said.contains(want),
            "{format}: tonic's digests differ from faery's:\n{said}"
        );
        let back = read_all(open_source(&path, &SourceOptions::default()).unwrap().as_mut()).unwrap();
        assert_same(&format!("our {format} reader"), &back, &ev);
    }
}
