use super::dtype::EVENT_DESCR;
use super::header::MAGIC;
use super::writer::npy_bytes;
use super::*;
use crate::error::Result;
use crate::event::EventBatch;
use crate::formats::{open_input, read_all};
use crate::formats::{Compression, EventSource, Format, Input, SinkOptions, SourceOptions, StreamInfo};
use crate::sensor::Cfa;
use proptest::prelude::*;
use std::io::Write;
use std::path::Path;

/// A `.npy` file by hand: magic, version, header length, dict, data.
fn raw_npy(version: u8, dict: &str, data: &[u8]) -> Vec<u8> {
    let mut v = MAGIC.to_vec();
    v.extend_from_slice(&[version, 0]);
    if version == 1 {
        v.extend_from_slice(&(dict.len() as u16).to_le_bytes());
    } else {
        v.extend_from_slice(&(dict.len() as u32).to_le_bytes());
    }
    v.extend_from_slice(dict.as_bytes());
    v.extend_from_slice(data);
    v
}

fn dict(descr: &str, n: usize) -> String {
    format!("{{'descr': {descr}, 'fortran_order': False, 'shape': ({n},), }}\n")
}

fn open_bytes(name: &str, bytes: Vec<u8>, size: Option<(usize, usize)>) -> Result<Box<dyn EventSource>> {
    // The format from the extension, as `--format` would give it (detection is not under test here).
    let opts = SourceOptions {
        sensor_size: size,
        format: name.rsplit('.').next().map(|e| e.parse().unwrap()),
        ..Default::default()
    };
    open_input(Input::from_bytes(name, bytes), &opts)
}

fn read_bytes(name: &str, bytes: Vec<u8>, size: Option<(usize, usize)>) -> Result<(StreamInfo, EventBatch)> {
    let mut s = open_bytes(name, bytes, size)?;
    let b = read_all(s.as_mut())?;
    Ok((s.info().clone(), b))
}

use crate::event::batch_of as batch;

fn write(path: &Path, info: &StreamInfo, opts: &SinkOptions, b: &EventBatch) -> Result<()> {
    crate::formats::test_support::write_with(path, opts, info, std::slice::from_ref(b))
}

#[test]
fn writes_tonic_dtype_and_record_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("e.npy");
    let b = batch(&[(5, 1, 2, true), (1 << 40, 300, 7, false), (-3, 0, 0, true)]);
    let mut s = create_npy(&p, &StreamInfo::mono(346, 260), &SinkOptions::default()).unwrap();
    s.write_batch(&b).unwrap();
    assert!(!p.exists(), "nothing under the final name before finish");
    s.finish().unwrap();
    let bytes = std::fs::read(&p).unwrap();
    assert_eq!(&bytes[..8], b"\x93NUMPY\x01\x00");
    let hlen = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    assert_eq!((10 + hlen) % 64, 0);
    assert_eq!(bytes[10 + hlen - 1], b'\n');
    let h = std::str::from_utf8(&bytes[10..10 + hlen]).unwrap();
    assert!(
        h.starts_with(
            "{'descr': [('x', '<i2'), ('y', '<i2'), ('t', '<i8'), ('p', '|b1')], 'fortran_order': False, \
             'shape': (3,), }"
        ),
        "{h}"
    );
    let d = &bytes[10 + hlen..];
    assert_eq!(d.len(), 3 * 13);
    // x=1 (i16 LE), y=2, t=5 (i64 LE), p=True.
    assert_eq!(&d[..13], &[1, 0, 2, 0, 5, 0, 0, 0, 0, 0, 0, 0, 1]);
    // x=300=0x012C, y=7, t=2^40, p=False.
    assert_eq!(&d[13..26], &[0x2C, 0x01, 7, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0]);
    assert_eq!(&d[30..38], &(-3i64).to_le_bytes());
    let (info, back) = read_bytes("e.npy", bytes, Some((346, 260))).unwrap();
    assert_eq!(back, b);
    assert_eq!((info.width, info.height), (346, 260));
    assert!(info.cfa.is_mono());
}

#[test]
fn reads_other_dtypes_orders_and_versions() {
    // t big-endian u8, p int8 (-1 = OFF), x big-endian u16, y float32, then padding.
    let descr = "[('t', '>u8'), ('p', '|i1'), ('x', '>u2'), ('y', '<f4'), ('', '|V3')]";
    let mut data = Vec::new();
    for (t, p, x, y) in [(7u64, -1i8, 513u16, 4.0f32), (9, 1, 0, 0.0), (10, 0, 2, 1.0)] {
        data.extend_from_slice(&t.to_be_bytes());
        data.push(p as u8);
        data.extend_from_slice(&x.to_be_bytes());
        data.extend_from_slice(&y.to_le_bytes());
        data.extend_from_slice(&[0xAA; 3]);
    }
    let want = batch(&[(7, 513, 4, false), (9, 0, 0, true), (10, 2, 1, false)]);
    for version in [1, 2, 3] {
        let (info, got) = read_bytes("o.npy", raw_npy(version, &dict(descr, 3), &data), None).unwrap();
        assert_eq!(got, want, "version {version}");
        // No metadata in .npy: geometry from the largest x and y.
        assert_eq!((info.width, info.height), (514, 5));
    }
    // Titled field (('p', 'on')), timedelta in ns (rounded to µs), bool polarity, double quotes.
    let descr = "[(\"x\", \"<i4\"), (\"y\", \"<i8\"), (('p', 'on'), '|b1'), ('t', '<m8[ns]')]";
    let mut data = Vec::new();
    for (x, y, p, t) in [(3i32, 4i64, 1u8, 1_499i64), (0, 1, 0, 1_500), (1, 0, 2, -2_500)] {
        data.extend_from_slice(&x.to_le_bytes());
        data.extend_from_slice(&y.to_le_bytes());
        data.push(p);
        data.extend_from_slice(&t.to_le_bytes());
    }
    let (_, got) = read_bytes("n.npy", raw_npy(1, &dict(descr, 3), &data), Some((4, 5))).unwrap();
    assert_eq!(got, batch(&[(1, 3, 4, true), (2, 0, 1, false), (-3, 1, 0, true)]));
    // t_s in float64 seconds, p float32 ±1, aligned padding between fields.
    let descr = "[('x', '<u2'), ('y', '<u2'), ('', '|V4'), ('t_s', '<f8'), ('polarity', '<f4'), ('', '|V4')]";
    let mut data = Vec::new();
    for (x, y, t, p) in [(1u16, 2u16, 0.0000015f64, 1.0f32), (2, 1, 1234.5678905, -1.0)] {
        data.extend_from_slice(&x.to_le_bytes());
        data.extend_from_slice(&y.to_le_bytes());
        data.extend_from_slice(&[0; 4]);
        data.extend_from_slice(&t.to_le_bytes());
        data.extend_from_slice(&p.to_le_bytes());
        data.extend_from_slice(&[0; 4]);
    }
    let (_, got) = read_bytes("s.npy", raw_npy(1, &dict(descr, 2), &data), Some((3, 3))).unwrap();
    assert_eq!(got, batch(&[(2, 1, 2, true), (1_234_567_891, 2, 1, false)]));
}

#[test]
fn bad_headers_and_records_are_errors() {
    let tonic = EVENT_DESCR;
    let rec = [1u8, 0, 2, 0, 5, 0, 0, 0, 0, 0, 0, 0, 1];
    let cases: Vec<(Vec<u8>, &str)> = vec![
        // The shape must match the file length exactly: truncated, and a lying shape of 2^40 records.
        (
            raw_npy(1, &dict(tonic, 2), &rec),
            "needs 26 bytes of data but there are 13",
        ),
        (raw_npy(1, &dict(tonic, 1 << 40), &rec), "needs 14293651161088 bytes"),
        (
            raw_npy(1, &dict(tonic, i64::MAX as usize), &rec),
            "needs 18446744073709551615 bytes",
        ),
        (raw_npy(1, &dict(tonic, usize::MAX), &rec), "bad integer"),
        (raw_npy(1, &dict("'<f4'", 3), &[0; 12]), "plain dtype '<f4'"),
        (
            raw_npy(1, &dict("[('x', '<i2'), ('y', '<i2'), ('t', '<i8')]", 1), &rec[..12]),
            "no field for p",
        ),
        (
            raw_npy(
                1,
                &dict("[('x', '<i2'), ('y', '<i2'), ('t', '|O'), ('p', '|b1')]", 1),
                &[0; 13],
            ),
            "object",
        ),
        (
            raw_npy(
                1,
                &dict(
                    "[('x', '<i2'), ('y', '<i2'), ('t', '<i8'), ('p', '|b1'), ('on', '|b1')]",
                    1,
                ),
                &[0; 14],
            ),
            "both give p",
        ),
        (
            raw_npy(
                1,
                "{'descr': [('x', '<i2'), ('y', '<i2'), ('t', '<i8'), ('p', '|b1')], 'fortran_order': False, \
                  'shape': (1, 1), }",
                &rec,
            ),
            "one dimension",
        ),
        (
            raw_npy(
                1,
                "{'descr': '<f4', 'fortran_order': False, 'shape': (1,), 'extra': 1}",
                &[0; 4],
            ),
            "unexpected key",
        ),
        (raw_npy(1, "{'descr': [[[[[[[[[[[[[[[[[[[[[[[[", &[]), "deeply"),
        (raw_npy(1, "{'descr': '<f4", &[]), "unterminated"),
        (raw_npy(7, &dict(tonic, 1), &rec), "version 7.0"),
        (b"\x93NUMPX\x01\x00\x10\x00{}".to_vec(), "bad magic"),
    ];
    for (i, (bytes, want)) in cases.into_iter().enumerate() {
        let err = match read_bytes("bad.npy", bytes, Some((10, 10))) {
            Ok(_) => panic!("case {i} was accepted"),
            Err(e) => e.to_string(),
        };
        assert!(err.contains("bad.npy") && err.contains(want), "case {i}: {err}");
    }
    // Header length pointing past the end of the file (v2, u32 length).
    let mut v = MAGIC.to_vec();
    v.extend_from_slice(&[2, 0]);
    v.extend_from_slice(&u32::MAX.to_le_bytes());
    v.extend_from_slice(b"{}");
    let e = read_bytes("h.npy", v, None).unwrap_err().to_string();
    assert!(e.contains("byte 8") && e.contains("header length"), "{e}");
    // Values that are not events, each named by the byte offset of its record.
    let d = dict("[('x', '<i2'), ('y', '<i2'), ('t', '<u8'), ('p', '<i2')]", 2);
    let start = 10 + d.len();
    let mk = |x: i16, t: u64, p: i16| {
        let mut r = Vec::new();
        for _ in 0..2 {
            r.extend_from_slice(&0i16.to_le_bytes());
            r.extend_from_slice(&0i16.to_le_bytes());
            r.extend_from_slice(&0u64.to_le_bytes());
            r.extend_from_slice(&1i16.to_le_bytes());
        }
        r[14..16].copy_from_slice(&x.to_le_bytes());
        r[18..26].copy_from_slice(&t.to_le_bytes());
        r[26..28].copy_from_slice(&p.to_le_bytes());
        raw_npy(1, &d, &r)
    };
    let second = format!("byte {}", start + 14);
    for (bytes, want) in [
        (mk(-1, 0, 1), "x = -1"),
        (mk(0, u64::MAX, 1), "t is larger than 2^63"),
        (mk(0, 0, 2), "p = 2"),
        (mk(12, 0, 1), "outside the 10x10 sensor"),
    ] {
        let e = read_bytes("v.npy", bytes, Some((10, 10))).unwrap_err().to_string();
        assert!(e.contains(&second) && e.contains(want), "{e}");
    }
    // Float coordinates must be whole numbers.
    let d = dict("[('x', '<f4'), ('y', '<f4'), ('t', '<f8'), ('p', '|b1')]", 1);
    let mut r = 1.5f32.to_le_bytes().to_vec();
    r.extend_from_slice(&1.0f32.to_le_bytes());
    r.extend_from_slice(&1.0f64.to_le_bytes());
    r.push(1);
    let e = read_bytes("f.npy", raw_npy(1, &d, &r), None).unwrap_err().to_string();
    assert!(e.contains("x = 1.5"), "{e}");
}

#[test]
fn every_truncation_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let b = batch(&[(1, 1, 1, true), (2, 2, 2, false), (3, 3, 3, true)]);
    for (name, comp) in [("t.npy", None), ("t.npz", None), ("t.npz", Some(Compression::Deflate))] {
        let p = dir.path().join(name);
        let opts = SinkOptions {
            compression: comp,
            outputs: crate::io::output::Outputs::new(true),
            ..Default::default()
        };
        write(&p, &StreamInfo::mono(4, 4), &opts, &b).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        for cut in 0..bytes.len() {
            let r = read_bytes(name, bytes[..cut].to_vec(), None);
            assert!(r.is_err(), "{name} cut at {cut} was accepted");
        }
    }
}

#[test]
fn npz_round_trip_keeps_metadata_and_numpy_layout() {
    let dir = tempfile::tempdir().unwrap();
    let mut info = StreamInfo::new(346, 260, Cfa::parse("RG/GB").unwrap());
    info.sensor_name = "davis346-color (Ω test)".into();
    info.theta_on = 0.25;
    info.theta_off = 0.3125;
    info.params = vec![("seed".into(), "7".into()), ("refractory_us".into(), "100".into())];
    let b = batch(&[(0, 345, 259, true), (10, 0, 0, false)]);
    for comp in [None, Some("deflate")] {
        let p = dir.path().join("m.npz");
        let opts = SinkOptions {
            compression: comp.map(|c| Compression::parse(c, Format::Npz).unwrap()),
            outputs: crate::io::output::Outputs::new(true),
            ..Default::default()
        };
        let mut s = crate::formats::create_sink(&p, &opts, &info).unwrap();
        s.write_batch(&b).unwrap();
        let partial = std::fs::read_dir(dir.path())
            .unwrap()
            .filter(|e| e.as_ref().unwrap().file_name().to_string_lossy().starts_with(".m.npz."))
            .count();
        assert_eq!(
            partial, 2,
            "the output (.partial) and the event spool (.spool), both temporary"
        );
        s.finish().unwrap();
        let names: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, vec!["m.npz".to_string()], "spool and partial removed");
        let bytes = std::fs::read(&p).unwrap();
        let (got_info, got) = read_bytes("m.npz", bytes.clone(), None).unwrap();
        assert_eq!(got, b);
        assert_eq!(got_info, info);
        // The zip's first member is events.npy, stored or deflated as asked.
        assert_eq!(&bytes[..4], b"PK\x03\x04");
        assert_eq!(
            u16::from_le_bytes([bytes[8], bytes[9]]),
            if comp.is_some() { 8 } else { 0 }
        );
        assert_eq!(&bytes[30..40], b"events.npy");
    }
}

#[test]
fn unfinished_npz_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("u.npz");
    {
        let mut s = create_npz(&p, &StreamInfo::mono(8, 8), &SinkOptions::default()).unwrap();
        s.write_batch(&batch(&[(1, 1, 1, true)])).unwrap();
    }
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

/// A zip made with the zip crate (an independent writer) holding `members`.
fn zip_of(members: &[(&str, Vec<u8>, bool)]) -> Vec<u8> {
    let mut z = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    for (name, data, deflate) in members {
        let m = if *deflate {
            zip::CompressionMethod::Deflated
        } else {
            zip::CompressionMethod::Stored
        };
        z.start_file(*name, zip::write::SimpleFileOptions::default().compression_method(m))
            .unwrap();
        z.write_all(data).unwrap();
    }
    z.finish().unwrap().into_inner()
}

#[test]
fn npz_from_other_writers_and_hostile_archives() {
    let rec: Vec<u8> = [1u8, 0, 2, 0, 5, 0, 0, 0, 0, 0, 0, 0, 1].repeat(1000);
    let arr = raw_npy(1, &dict(EVENT_DESCR, 1000), &rec);
    // np.savez(f, a) names the member arr_0.npy; a plain float array before it is passed over.
    let zipped = zip_of(&[
        ("other.npy", npy_bytes("<f4", "(2,)", &[0; 8]), false),
        ("arr_0.npy", arr.clone(), true),
    ]);
    let (info, got) = read_bytes("a.npz", zipped, None).unwrap();
    assert_eq!(got.len(), 1000);
    assert_eq!((got.x[0], got.y[0], got.t[0], got.p[0]), (1, 2, 5, true));
    assert_eq!((info.width, info.height), (2, 3));
    // A deflated member whose central directory claims a smaller size than it inflates to.
    let good = zip_of(&[("events.npy", arr.clone(), true)]);
    let cd = good.windows(4).rposition(|w| w == b"PK\x01\x02").unwrap();
    let mut lying = good.clone();
    let claimed = (arr.len() as u32 - 13).to_le_bytes();
    lying[cd + 24..cd + 28].copy_from_slice(&claimed);
    let e = read_bytes("l.npz", lying, None).unwrap_err().to_string();
    assert!(e.contains("l.npz") && e.contains("needs"), "{e}");
    // ... and one claiming far more than deflate can give from its bytes (a bomb header).
    let mut bomb = good.clone();
    bomb[cd + 24..cd + 28].copy_from_slice(&u32::MAX.to_le_bytes());
    let e = read_bytes("b.npz", bomb, None).unwrap_err().to_string();
    assert!(e.contains("more than deflate can give"), "{e}");
    // A corrupted byte inside the deflated data: a deflate or CRC error, never a panic.
    let lh_data = 30 + "events.npy".len();
    for k in [lh_data + 5, lh_data + 40, cd - 10] {
        let mut c = good.clone();
        c[k] ^= 0x55;
        assert!(read_bytes("c.npz", c, None).is_err(), "flip at {k}");
    }
    // A stored member with a flipped data byte fails its CRC.
    let stored = zip_of(&[("events.npy", arr.clone(), false)]);
    let mut c = stored.clone();
    c[lh_data + 200] ^= 1;
    let e = read_bytes("s.npz", c, Some((300, 300))).unwrap_err().to_string();
    assert!(e.contains("CRC-32"), "{e}");
    // Central directory offset pointing past the end.
    let mut c = stored.clone();
    let eocd = c.windows(4).rposition(|w| w == b"PK\x05\x06").unwrap();
    c[eocd + 16..eocd + 20].copy_from_slice(&u32::MAX.to_le_bytes());
    c[eocd + 12..eocd + 16].copy_from_slice(&1000u32.to_le_bytes());
    let e = read_bytes("o.npz", c, None).unwrap_err().to_string();
    assert!(e.contains("zip64") || e.contains("does not fit"), "{e}");
    // An archive without any array.
    let e = read_bytes("n.npz", zip_of(&[("readme.txt", b"hi".to_vec(), false)]), None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("no events.npy"), "{e}");
}

#[test]
fn batches_respect_max_and_rescan_restarts() {
    let dir = tempfile::tempdir().unwrap();
    let b: EventBatch = batch(
        &(0..1000)
            .map(|i| (i as i64 * 3, (i % 17) as u16, (i % 5) as u16, i % 2 == 0))
            .collect::<Vec<_>>(),
    );
    for name in ["b.npy", "b.npz"] {
        let p = dir.path().join(name);
        write(&p, &StreamInfo::mono(17, 5), &SinkOptions::default(), &b).unwrap();
        // No sensor size given for .npy: found by a scan, then the reading restarts at event 0.
        let mut s = crate::formats::open_source(&p, &SourceOptions::default()).unwrap();
        assert_eq!((s.info().width, s.info().height), (17, 5));
        let all = crate::formats::test_support::read_in_batches(s.as_mut(), 7);
        assert_eq!(all, b, "{name}");
    }
}

#[test]
fn too_large_sensors_and_options_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("w.npy");
    assert!(create_npy(&p, &StreamInfo::mono(40_000, 10), &SinkOptions::default()).is_err());
    let zopts = SinkOptions {
        compression: Some(Compression::Lz4),
        ..Default::default()
    };
    assert!(create_npz(&dir.path().join("w.npz"), &StreamInfo::mono(10, 10), &zopts).is_err());
    assert!(create_npy(&p, &StreamInfo::mono(10, 10), &zopts).is_err());
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

fn events() -> impl Strategy<Value = (usize, usize, EventBatch)> {
    (1usize..=32_768, 1usize..=32_768, 0usize..300).prop_flat_map(|(w, h, n)| {
        let ev = (
            prop_oneof![any::<i64>(), -1_000_000i64..1_000_000],
            0..w as u16,
            0..h as u16,
            any::<bool>(),
            any::<bool>(),
        );
        (Just(w), Just(h), proptest::collection::vec(ev, n)).prop_map(|(w, h, v)| {
            let mut b = EventBatch::default();
            for (t, x, y, p, edge) in v {
                // Often at the sensor's last column and row.
                let (x, y) = if edge { ((w - 1) as u16, (h - 1) as u16) } else { (x, y) };
                b.t.push(t);
                b.x.push(x);
                b.y.push(y);
                b.p.push(p);
            }
            let mut t: Vec<i64> = b.t.clone();
            t.sort();
            b.t = t;
            (w, h, b)
        })
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn round_trips_exactly((w, h, b) in events(), deflate in any::<bool>()) {
        let dir = tempfile::tempdir().unwrap();
        let info = StreamInfo::new(w, h, Cfa::parse("RG/BW").unwrap());
        for name in ["r.npy", "r.npz"] {
            let p = dir.path().join(name);
            let opts = SinkOptions {
                compression: (deflate && name.ends_with("npz")).then_some(Compression::Deflate),
                ..Default::default()
            };
            write(&p, &info, &opts, &b).unwrap();
            let mut s = crate::formats::open_source(&p, &SourceOptions { sensor_size: Some((w, h)), ..Default::default() }).unwrap();
            prop_assert_eq!(&read_all(s.as_mut()).unwrap(), &b);
            prop_assert_eq!((s.info().width, s.info().height), (w, h));
            if name.ends_with("npz") {
                prop_assert_eq!(s.info(), &info);
            }
        }
    }

    #[test]
    fn garbage_is_an_error_not_a_panic(mut bytes in proptest::collection::vec(any::<u8>(), 0..600), npz in any::<bool>()) {
        if npz {
            bytes.splice(0..0, b"PK\x03\x04".iter().copied());
            let _ = read_bytes("g.npz", bytes, None);
        } else {
            bytes.splice(0..0, b"\x93NUMPY\x01\x00".iter().copied());
            let _ = read_bytes("g.npy", bytes, None);
        }
    }

    #[test]
    fn corrupted_files_do_not_panic(k in 0usize..4000, v in any::<u8>(), npz in any::<bool>()) {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join(if npz { "c.npz" } else { "c.npy" });
        let b = batch(&(0..200).map(|i| (i as i64, (i % 9) as u16, (i % 4) as u16, i % 3 == 0)).collect::<Vec<_>>());
        let opts = SinkOptions { compression: npz.then_some(Compression::Deflate), ..Default::default() };
        write(&p, &StreamInfo::mono(9, 4), &opts, &b).unwrap();
        let mut bytes = std::fs::read(&p).unwrap();
        let k = k % bytes.len();
        bytes[k] = v;
        let _ = read_bytes(if npz { "c.npz" } else { "c.npy" }, bytes, None);
    }
}
