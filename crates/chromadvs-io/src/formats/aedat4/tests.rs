//! End-to-end tests of the AEDAT 4 reader and writer: the DV-written sample recording, files laid out
//! by hand from the format description, round trips through our writer, and hostile input.

use super::codec::{compress, Compression};
use super::reader::MAX_PACKET_BYTES;
use super::schema::{self, IoHeader, TableEntry};
use super::writer::{PACKET_EVENTS, PACKET_SPAN_US};
use super::MAGIC;
use crate::error::Error;
use crate::event::ApsFrame;
use crate::event::EventBatch;
use crate::formats::{create_sink, open_input, read_all, EventSource, Input, SinkOptions, SourceOptions, StreamInfo};
use crate::sensor::Cfa;
use proptest::prelude::*;
use std::path::Path;

use crate::formats::test_support::real_path as real;

fn open_bytes(bytes: Vec<u8>) -> crate::error::Result<Box<dyn EventSource>> {
    open_input(
        Input::from_bytes("t.aedat4", bytes),
        &SourceOptions {
            format: Some("aedat4".parse().unwrap()),
            ..SourceOptions::default()
        },
    )
}

fn decode(bytes: Vec<u8>) -> crate::error::Result<EventBatch> {
    read_all(open_bytes(bytes)?.as_mut())
}

fn format_place(e: &Error) -> String {
    match e {
        Error::Format { place, .. } => place.clone(),
        other => panic!("expected a format error, got {other}"),
    }
}

/// A description declaring the given (id, type identifier) streams on a `w`×`h` sensor.
fn desc(streams: &[(i32, &str)], w: usize, h: usize) -> String {
    let mut x = String::from("<dv version=\"2.0\"><node name=\"outInfo\" path=\"/outInfo/\">");
    for (id, ty) in streams {
        x.push_str(&format!(
            "<node name=\"{id}\" path=\"/outInfo/{id}/\"><attr key=\"typeIdentifier\" type=\"string\">{ty}</attr>\
             <node name=\"info\" path=\"/outInfo/{id}/info/\"><attr key=\"sizeX\" type=\"int\">{w}</attr>\
             <attr key=\"sizeY\" type=\"int\">{h}</attr><attr key=\"source\" type=\"string\">hand</attr></node></node>"
        ));
    }
    x.push_str("</node></dv>");
    x
}

/// A packet for [`file`]: stream id, compressed payload, (elements, first time, last time).
type Packet = (i32, Vec<u8>, (i64, i64, i64));

/// A whole file: magic, IOHeader, the packets (stream id, already compressed payload) and, when
/// `with_table`, a file data table (entries computed from the packets, `times` giving each packet's
/// (elements, first, last)).
fn file(codec: Compression, description: &str, packets: &[Packet], with_table: bool) -> Vec<u8> {
    let header_len = schema::build_io_header(&IoHeader {
        compression: codec.code(),
        data_table_position: 0,
        description: description.into(),
    })
    .len();
    let mut body = Vec::new();
    let mut entries = Vec::new();
    let mut pos = (MAGIC.len() + header_len) as i64;
    for (stream, payload, (n, a, b)) in packets {
        body.extend_from_slice(&stream.to_le_bytes());
        body.extend_from_slice(&(payload.len() as u32).to_le_bytes());
        body.extend_from_slice(payload);
        entries.push(TableEntry {
            byte_offset: pos + 8,
            stream: *stream,
            size: payload.len() as i32,
            elements: *n,
            start_t: *a,
            end_t: *b,
        });
        pos += 8 + payload.len() as i64;
    }
    let fdp = if with_table { pos } else { -1 };
    let mut out = MAGIC.to_vec();
    out.extend(schema::build_io_header(&IoHeader {
        compression: codec.code(),
        data_table_position: fdp,
        description: description.into(),
    }));
    assert_eq!(out.len(), MAGIC.len() + header_len);
    out.extend(body);
    if with_table {
        out.extend(compress(codec, &schema::build_data_table(&entries)));
    }
    out
}

/// An event packet laid out by hand from the schema (not with the builder): size prefix, root offset,
/// "EVTS", a 6-byte vtable with the elements vector at table offset 4, the table, then the vector
/// (count, 16-byte events aligned to 8 from the start of the buffer).
fn hand_event_packet(events: &[(i64, i16, i16, bool)]) -> Vec<u8> {
    let mut b = Vec::new();
    b.extend_from_slice(&0u32.to_le_bytes()); // 0: size, patched
    b.extend_from_slice(&16u32.to_le_bytes()); // 4: root -> 4 + 16 = 20
    b.extend_from_slice(b"EVTS"); // 8
    b.extend_from_slice(&[0, 0]); // 12
    for v in [6u16, 8, 4] {
        b.extend_from_slice(&v.to_le_bytes()); // 14..20: vtable
    }
    b.extend_from_slice(&6i32.to_le_bytes()); // 20: table, vtable at 20 - 6 = 14
    b.extend_from_slice(&4u32.to_le_bytes()); // 24: vector at 24 + 4 = 28
    b.extend_from_slice(&(events.len() as u32).to_le_bytes()); // 28: count; elements at 32
    for &(t, x, y, on) in events {
        b.extend_from_slice(&t.to_le_bytes());
        b.extend_from_slice(&x.to_le_bytes());
        b.extend_from_slice(&y.to_le_bytes());
        b.extend_from_slice(&[on as u8, 0, 0, 0]);
    }
    let n = (b.len() - 4) as u32;
    b[0..4].copy_from_slice(&n.to_le_bytes());
    b
}

fn span(events: &[(i64, i16, i16, bool)]) -> (i64, i64, i64) {
    (events.len() as i64, events[0].0, events[events.len() - 1].0)
}

#[test]
fn hand_laid_file_decodes_in_every_codec() {
    let a = [
        (1_605_537_493_718_345i64, 0i16, 0i16, true),
        (1_605_537_493_718_346, 319, 239, false),
    ];
    let b = [(1_605_537_493_718_400i64, 5i16, 7i16, true)];
    for codec in [Compression::None, Compression::Lz4, Compression::Zstd] {
        for with_table in [true, false] {
            let bytes = file(
                codec,
                &desc(&[(0, "EVTS")], 320, 240),
                &[
                    (0, compress(codec, &hand_event_packet(&a)), span(&a)),
                    (0, compress(codec, &hand_event_packet(&b)), span(&b)),
                ],
                with_table,
            );
            let mut src = open_bytes(bytes).unwrap();
            assert_eq!((src.info().width, src.info().height), (320, 240));
            assert_eq!(src.info().sensor_name, "hand");
            assert!(src.info().cfa.is_mono());
            let ev = read_all(src.as_mut()).unwrap();
            assert_eq!(
                ev.t,
                vec![1_605_537_493_718_345, 1_605_537_493_718_346, 1_605_537_493_718_400]
            );
            assert_eq!(ev.x, vec![0, 319, 5]);
            assert_eq!(ev.y, vec![0, 239, 7]);
            assert_eq!(ev.p, vec![true, false, true]);
        }
    }
}

#[test]
fn hand_laid_frames_imu_and_triggers() {
    // A BGR frame laid out through the schema builder is tested in schema.rs; here a 2x1 BGR frame with
    // a hand-written format byte and the grey conversion checked against the BT.601 formula.
    let mut fb = schema::build_grey_frame(10, 20, 2, 1, &[0; 6]);
    // Field 5 (format) is the i8 written with value 0: find it through the reader and patch it to 16.
    let root = 4 + u32::from_le_bytes(fb[4..8].try_into().unwrap()) as usize;
    let vt = (root as i64 - i32::from_le_bytes(fb[root..root + 4].try_into().unwrap()) as i64) as usize;
    let fmt_off = u16::from_le_bytes(fb[vt + 4 + 2 * 5..vt + 6 + 2 * 5].try_into().unwrap()) as usize;
    fb[root + fmt_off] = 16;
    // Pixels: find the vector (field 10) and fill B, G, R of two pixels.
    let px_slot = root + u16::from_le_bytes(fb[vt + 4 + 20..vt + 6 + 20].try_into().unwrap()) as usize;
    let px = px_slot + u32::from_le_bytes(fb[px_slot..px_slot + 4].try_into().unwrap()) as usize;
    assert_eq!(u32::from_le_bytes(fb[px..px + 4].try_into().unwrap()), 6);
    fb[px + 4..px + 10].copy_from_slice(&[255, 0, 0, 10, 200, 30]);
    // IMU packet: a vector of two (empty) tables is enough to count.
    let mut imu = flatbuffers::FlatBufferBuilder::new();
    let mut elems = Vec::new();
    for t in [11i64, 12] {
        let s = imu.start_table();
        imu.push_slot_always::<i64>(4, t);
        elems.push(imu.end_table(s));
    }
    let v = imu.create_vector(&elems);
    let s = imu.start_table();
    imu.push_slot_always(4, v);
    let r = imu.end_table(s);
    imu.finish_size_prefixed(r, Some("IMUS"));
    let imu = imu.finished_data().to_vec();
    let mut trig = imu.clone();
    trig[8..12].copy_from_slice(b"TRIG");
    let ev = [(15i64, 1i16, 0i16, true)];
    let bytes = file(
        Compression::Lz4,
        &desc(&[(0, "EVTS"), (1, "FRME"), (2, "IMUS"), (3, "TRIG"), (4, "POSE")], 2, 1),
        &[
            (2, compress(Compression::Lz4, &imu), (2, 11, 12)),
            (1, compress(Compression::Lz4, &fb), (1, 10, 10)),
            (0, compress(Compression::Lz4, &hand_event_packet(&ev)), span(&ev)),
            (3, compress(Compression::Lz4, &trig), (2, 11, 12)),
            (4, vec![1, 2, 3], (1, 0, 0)),
        ],
        true,
    );
    let mut src = open_bytes(bytes).unwrap();
    let ev = read_all(src.as_mut()).unwrap();
    assert_eq!(ev.len(), 1);
    let frames = src.take_frames();
    assert_eq!(frames.len(), 1);
    let f = &frames[0];
    assert_eq!(
        (f.t_start_us, f.t_end_us, f.width, f.height, f.bits, f.index),
        (10, 20, 2, 1, 8, 0)
    );
    let grey = |b: u32, g: u32, r: u32| ((114 * b + 587 * g + 299 * r + 500) / 1000) as u16;
    assert_eq!(f.values, vec![grey(255, 0, 0), grey(10, 200, 30)]);
    let x = src.extras();
    assert_eq!((x.frames, x.imu, x.triggers), (1, 2, 2));
    assert_eq!(x.skipped, vec![("packets of type \"POSE\"".to_string(), 1)]);
}

#[test]
fn real_dvxplorer_sample_matches_readme() {
    let Some(p) = real("dvxplorer_sample.aedat4") else {
        return;
    };
    let mut src = crate::formats::open_source(&p, &SourceOptions::default()).unwrap();
    assert_eq!(src.format(), "aedat4");
    assert_eq!((src.info().width, src.info().height), (320, 240));
    assert_eq!(src.info().sensor_name, "DVXplorer_DXB00010");
    assert!(src.info().cfa.is_mono());
    let ev = read_all(src.as_mut()).unwrap();
    assert_eq!(ev.len(), 111_954);
    assert_eq!(ev.p.iter().filter(|&&p| p).count(), 55_023);
    assert_eq!(ev.t[0], 1_605_537_493_718_345);
    assert_eq!(*ev.t.iter().max().unwrap(), 1_605_537_494_308_262);
    assert_eq!(*ev.t.iter().min().unwrap(), 1_605_537_493_718_345);
    assert_eq!((*ev.x.iter().max().unwrap(), *ev.y.iter().max().unwrap()), (319, 239));
    let x = src.extras();
    // dv-processing counts 475 IMU samples and no triggers in this recording.
    assert_eq!((x.imu, x.triggers, x.frames), (475, 0, 0));

    // Small batches give the same stream.
    let mut src = crate::formats::open_source(&p, &SourceOptions::default()).unwrap();
    let small = crate::formats::test_support::read_in_batches(src.as_mut(), 777);
    assert_eq!(small, ev);

    let bytes = std::fs::read(&p).unwrap();
    let fdp = 945_243usize;
    // Cut before its table: same events (packets run to the end of the file).
    assert_eq!(decode(bytes[..fdp].to_vec()).unwrap(), ev);
    // Header position -1 (the writer did not finish, so no table follows): same.
    let n = u32::from_le_bytes(bytes[14..18].try_into().unwrap()) as usize;
    let h = schema::parse_io_header(&bytes[14..18 + n]).unwrap();
    let mut patched = bytes[..14].to_vec();
    patched.extend(schema::build_io_header(&IoHeader {
        data_table_position: -1,
        ..h.clone()
    }));
    assert_eq!(patched.len(), 18 + n, "rebuilt header has the same size");
    patched.extend_from_slice(&bytes[18 + n..fdp]);
    assert_eq!(decode(patched).unwrap(), ev);
    // Cut inside a packet: the events before it, then an error naming that packet's offset.
    let cut = 500_000;
    let mut src = open_bytes(bytes[..cut].to_vec()).unwrap();
    let mut got = EventBatch::default();
    let err = loop {
        match src.read_batch(&mut got, 1 << 16) {
            Ok(0) => panic!("a cut file must end in an error"),
            Ok(_) => {}
            Err(e) => break e,
        }
    };
    assert!(got.len() > 10_000 && got.len() < ev.len());
    assert_eq!(got.t[..], ev.t[..got.len()]);
    let place = format_place(&err);
    assert!(place.starts_with("byte "), "{place}");
    let at: usize = place[5..].parse().unwrap();
    assert!(at < cut && at > cut - 20_000, "{err}");
    assert!(err.to_string().contains("remain"), "{err}");
}

#[test]
fn real_sample_seek_with_and_without_table() {
    let Some(p) = real("dvxplorer_sample.aedat4") else {
        return;
    };
    let bytes = std::fs::read(&p).unwrap();
    let all = decode(bytes.clone()).unwrap();
    for with_table in [true, false] {
        let data = if with_table {
            bytes.clone()
        } else {
            bytes[..945_243].to_vec()
        };
        for t in [
            all.t[0] - 1,
            all.t[50_000],
            all.t[111_000],
            all.t[111_953],
            all.t[111_953] + 1,
        ] {
            let mut src = open_bytes(data.clone()).unwrap();
            src.seek_to_time(t).unwrap();
            let rest = read_all(src.as_mut()).unwrap();
            // Everything from the first event with t' >= t is there, in order, and little before it.
            let first = all.t.iter().position(|&x| x >= t).unwrap_or(all.len());
            assert!(rest.len() >= all.len() - first, "t={t}");
            let skipped = all.len() - rest.len();
            assert_eq!(rest.t[..], all.t[skipped..], "t={t} with_table={with_table}");
            if first > 20_000 {
                assert!(skipped > 0, "seek skipped nothing for t={t}");
            }
        }
    }
}

fn info_with_metadata(w: usize, h: usize) -> StreamInfo {
    let mut info = StreamInfo::new(w, h, Cfa::parse("RG/GB").unwrap());
    info.sensor_name = "davis346-color".into();
    info.theta_on = 0.25;
    info.theta_off = 0.3125;
    info.params = vec![("fps".into(), "240".into()), ("seed".into(), "7".into())];
    info
}

fn write_file(
    path: &Path,
    info: &StreamInfo,
    compression: &str,
    batches: &[EventBatch],
    frames: &[(usize, ApsFrame)],
) -> crate::error::Result<()> {
    let opts = SinkOptions {
        format: None,
        compression: Some(crate::formats::Compression::parse(compression, crate::formats::Format::Aedat4).unwrap()),
        ..Default::default()
    };
    let mut sink = create_sink(path, &opts, info)?;
    assert!(sink.supports_frames());
    for (i, b) in batches.iter().enumerate() {
        for (_, f) in frames.iter().filter(|(k, _)| *k == i) {
            sink.write_aps_frame(f)?;
        }
        sink.write_batch(b)?;
    }
    sink.finish()
}

fn stream(n: usize, w: u16, h: u16, t0: i64, seed: u64) -> EventBatch {
    let mut s = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
    let mut next = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        s
    };
    let mut b = EventBatch::with_capacity(n);
    let mut t = t0;
    for _ in 0..n {
        let r = next();
        t += (r % 5) as i64;
        b.t.push(t);
        b.x.push(((r >> 8) % w as u64) as u16);
        b.y.push(((r >> 24) % h as u64) as u16);
        b.p.push((r >> 40) & 1 == 1);
    }
    b
}

#[test]
fn writer_layout_packets_table_and_metadata() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ev.aedat4");
    let info = info_with_metadata(346, 260);
    let ev = stream(10_000, 346, 260, 1_700_000_000_000_000, 1);
    write_file(&path, &info, "lz4", std::slice::from_ref(&ev), &[]).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(&bytes[..14], MAGIC);
    let n = u32::from_le_bytes(bytes[14..18].try_into().unwrap()) as usize;
    let h = schema::parse_io_header(&bytes[14..18 + n]).unwrap();
    assert_eq!(h.compression, 1);
    assert!(
        !h.description.contains("FRME"),
        "no frames written, no frame stream declared"
    );
    assert!(h
        .description
        .contains("<attr key=\"colorFilter\" type=\"string\">RG/GB</attr>"));
    let fdp = h.data_table_position as usize;
    // Walk the packets by hand and compare with the table.
    let mut pos = 18 + n;
    let mut walked = Vec::new();
    let mut count = 0;
    while pos < fdp {
        let stream = i32::from_le_bytes(bytes[pos..pos + 4].try_into().unwrap());
        let size = u32::from_le_bytes(bytes[pos + 4..pos + 8].try_into().unwrap()) as usize;
        assert_eq!(&bytes[pos + 8..pos + 12], &[0x04, 0x22, 0x4d, 0x18], "LZ4 frame");
        let mut scratch = Vec::new();
        let raw =
            super::codec::decompress(Compression::Lz4, &bytes[pos + 8..pos + 8 + size], 1 << 20, &mut scratch).unwrap();
        assert_eq!(&raw[8..12], b"EVTS");
        let k = schema::event_elements(raw).unwrap().len() / 16;
        assert!(k <= PACKET_EVENTS);
        walked.push((pos as i64 + 8, stream, size as i32, k as i64));
        count += k;
        pos += 8 + size;
    }
    assert_eq!(pos, fdp);
    assert_eq!(count, 10_000);
    let mut scratch = Vec::new();
    let table = super::codec::decompress(Compression::Lz4, &bytes[fdp..], 1 << 20, &mut scratch).unwrap();
    let mut entries = Vec::new();
    schema::visit_data_table(table, &mut |e| {
        entries.push(e);
        true
    })
    .unwrap();
    assert_eq!(
        entries
            .iter()
            .map(|e| (e.byte_offset, e.stream, e.size, e.elements))
            .collect::<Vec<_>>(),
        walked
    );
    let mut i = 0;
    for e in &entries {
        assert_eq!(e.start_t, ev.t[i]);
        i += e.elements as usize;
        assert_eq!(e.end_t, ev.t[i - 1]);
        assert!(e.end_t - e.start_t < PACKET_SPAN_US);
    }
    // Our reader restores everything.
    let mut src = crate::formats::open_source(&path, &SourceOptions::default()).unwrap();
    assert_eq!(src.info(), &info);
    assert_eq!(read_all(src.as_mut()).unwrap(), ev);
}

#[test]
fn sparse_streams_get_a_packet_per_time_window() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("sparse.aedat4");
    let info = StreamInfo::mono(4, 4);
    let b: EventBatch = (0..100)
        .map(|i| crate::event::Event {
            t: i * 3_000,
            x: 1,
            y: 2,
            p: crate::event::Polarity::On,
        })
        .collect();
    write_file(&path, &info, "none", std::slice::from_ref(&b), &[]).unwrap();
    let src = crate::formats::open_source(&path, &SourceOptions::default()).unwrap();
    drop(src);
    let bytes = std::fs::read(&path).unwrap();
    let n = u32::from_le_bytes(bytes[14..18].try_into().unwrap()) as usize;
    let h = schema::parse_io_header(&bytes[14..18 + n]).unwrap();
    let mut entries = Vec::new();
    schema::visit_data_table(&bytes[h.data_table_position as usize..], &mut |e| {
        entries.push(e);
        true
    })
    .unwrap();
    // 3 ms apart, 10 ms windows: 4 events per packet (0, 3, 6, 9 ms), 25 packets.
    assert_eq!(entries.len(), 25);
    assert!(entries.iter().all(|e| e.elements == 4));
    assert_eq!(decode(bytes).unwrap(), b);
}

#[test]
fn frames_round_trip_interleaved_with_events() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("frames.aedat4");
    let info = info_with_metadata(8, 6);
    let batches: Vec<EventBatch> = (0..4)
        .map(|k| stream(3000, 8, 6, 1_000_000 * (k + 1), k as u64))
        .collect();
    let frame = |k: usize, bits: u32| ApsFrame {
        t_start_us: 1_000_000 * (k as i64 + 1) - 500,
        t_end_us: 1_000_000 * (k as i64 + 1) - 100,
        index: k as u64,
        bits,
        width: 8,
        height: 6,
        values: (0..48).map(|i| ((i * 37 + k * 11) % (1 << bits)) as u16).collect(),
    };
    let frames: Vec<(usize, ApsFrame)> = vec![(0, frame(0, 8)), (2, frame(1, 8)), (3, frame(2, 10))];
    write_file(&path, &info, "zstd", &batches, &frames).unwrap();
    let mut src = crate::formats::open_source(&path, &SourceOptions::default()).unwrap();
    let mut all = EventBatch::default();
    let mut got_frames = Vec::new();
    loop {
        let n = src.read_batch(&mut all, 1000).unwrap();
        got_frames.extend(src.take_frames());
        if n == 0 {
            break;
        }
    }
    let mut want = EventBatch::default();
    for b in &batches {
        want.t.extend(&b.t);
        want.x.extend(&b.x);
        want.y.extend(&b.y);
        want.p.extend(&b.p);
    }
    assert_eq!(all, want);
    assert_eq!(got_frames.len(), 3);
    // The two-thread whole-file reader gives the same events and frames.
    let mut again = crate::formats::open_source(&path, &SourceOptions::default()).unwrap();
    let (events, aps) = crate::formats::read_all_pipelined(again.as_mut()).unwrap();
    assert!(events == all && aps == got_frames);
    for (k, (g, (_, w))) in got_frames.iter().zip(&frames).enumerate() {
        assert_eq!(
            (g.t_start_us, g.t_end_us, g.index, g.width, g.height),
            (w.t_start_us, w.t_end_us, k as u64, 8, 6)
        );
        assert_eq!(g.bits, 8);
        if w.bits == 8 {
            assert_eq!(g.values, w.values, "8-bit frames are exact");
        } else {
            let scaled: Vec<u16> = w
                .values
                .iter()
                .map(|&v| ((v as u32 * 255 + 511) / 1023) as u16)
                .collect();
            assert_eq!(g.values, scaled, "10-bit frames are scaled to 8 bits");
        }
    }
    assert_eq!(src.extras().frames, 3);
    // Seeking to 3 s jumps to the first packet (of events or frames) that reaches 3 s: the first event
    // packet of the third batch. The frames before it in the file are skipped; the one written after
    // it (2.9995 s, before the fourth batch) still comes out, in file order.
    let mut src = crate::formats::open_source(&path, &SourceOptions::default()).unwrap();
    src.seek_to_time(3_000_000).unwrap();
    let rest = read_all(src.as_mut()).unwrap();
    let fs = src.take_frames();
    assert_eq!(fs.iter().map(|f| f.t_start_us).collect::<Vec<_>>(), vec![2_999_500]);
    assert!(rest.t[0] <= 3_000_000 + 10 && *rest.t.last().unwrap() == *want.t.last().unwrap());
}

#[test]
fn writer_refuses_bad_input_and_leaves_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.aedat4");
    let info = StreamInfo::mono(10, 10);
    let opts = SinkOptions::default();
    let mut sink = create_sink(&path, &opts, &info).unwrap();
    let mut b = stream(100, 10, 10, 0, 3);
    sink.write_batch(&b).unwrap();
    assert!(!path.exists(), "nothing under the final name before finish");
    b.t[5] = b.t[4] - 1;
    assert!(sink.write_batch(&b).unwrap_err().to_string().contains("time-ordered"));
    let late = stream(10, 10, 10, 1_000_000, 4);
    let mut off = late.clone();
    off.x[3] = 10;
    assert!(sink
        .write_batch(&off)
        .unwrap_err()
        .to_string()
        .contains("outside the 10x10 sensor"));
    let early = stream(10, 10, 10, -5, 4);
    assert!(sink
        .write_batch(&early)
        .unwrap_err()
        .to_string()
        .contains("time-ordered"));
    drop(sink);
    assert!(!path.exists());
    assert_eq!(
        std::fs::read_dir(path.parent().unwrap()).unwrap().count(),
        0,
        "no temporary file left"
    );
    let big = StreamInfo::mono(40_000, 10);
    assert!(create_sink(&path, &opts, &big)
        .err()
        .unwrap()
        .to_string()
        .contains("16-bit"));
    let bad = SinkOptions {
        compression: Some(crate::formats::Compression::Gzip),
        ..SinkOptions::default()
    };
    assert!(create_sink(&path, &bad, &info).is_err());
}

#[test]
fn empty_stream_round_trips() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("empty.aedat4");
    let info = info_with_metadata(1, 1);
    write_file(&path, &info, "lz4", &[], &[]).unwrap();
    let mut src = crate::formats::open_source(&path, &SourceOptions::default()).unwrap();
    assert_eq!(src.info(), &info);
    assert!(read_all(src.as_mut()).unwrap().is_empty());
}

#[test]
fn overrides_apply_and_off_sensor_events_are_errors() {
    let a = [(1i64, 9i16, 3i16, true)];
    let bytes = file(
        Compression::None,
        &desc(&[(0, "EVTS")], 10, 4),
        &[(0, hand_event_packet(&a), span(&a))],
        true,
    );
    let opts = SourceOptions {
        format: None,
        sensor_size: Some((5, 5)),
        cfa: Some(Cfa::parse("RG/GB").unwrap()),
        ..Default::default()
    };
    let mut src = open_input(Input::from_bytes("o.aedat4", bytes.clone()), &opts).unwrap();
    assert_eq!(
        src.info().cfa,
        Cfa::parse("RG/GB").unwrap(),
        "no CFA in the file: the option applies"
    );
    let e = read_all(src.as_mut()).unwrap_err().to_string();
    assert!(e.contains("outside the 5x5 sensor"), "{e}");
    let neg = [(1i64, -1i16, 0i16, true)];
    let bytes = file(
        Compression::None,
        &desc(&[(0, "EVTS")], 10, 4),
        &[(0, hand_event_packet(&neg), span(&neg))],
        true,
    );
    assert!(decode(bytes).unwrap_err().to_string().contains("negative"));
}

#[test]
fn hostile_headers_and_packets_are_errors() {
    let good_ev = [(1i64, 1i16, 1i16, true)];
    let d = desc(&[(0, "EVTS")], 4, 4);
    let good = file(
        Compression::Lz4,
        &d,
        &[(
            0,
            compress(Compression::Lz4, &hand_event_packet(&good_ev)),
            span(&good_ev),
        )],
        false,
    );
    let hdr_end = 18 + u32::from_le_bytes(good[14..18].try_into().unwrap()) as usize;
    let expect_err = |bytes: Vec<u8>, place: &str, text: &str| {
        let e = match open_bytes(bytes) {
            Err(e) => e,
            Ok(mut s) => read_all(s.as_mut()).unwrap_err(),
        };
        assert_eq!(format_place(&e), place, "{e}");
        assert!(e.to_string().contains(text), "{e} (wanted {text:?})");
    };
    expect_err(b"#!AER-DAT3.1\r\n....".to_vec(), "byte 0", "not an AEDAT 4.0 file");
    expect_err(MAGIC.to_vec(), "byte 14", "ends before the IOHeader size");
    let mut m = good.clone();
    m[14..18].copy_from_slice(&(1u32 << 31).to_le_bytes());
    expect_err(m, "byte 14", "IOHeader size");
    let mut m = good.clone();
    m[22..26].copy_from_slice(b"XXXX");
    expect_err(m, "byte 14", "identifier");
    // Packet size larger than the file.
    let mut m = good.clone();
    m[hdr_end + 4..hdr_end + 8].copy_from_slice(&u32::MAX.to_le_bytes());
    expect_err(m, &format!("byte {hdr_end}"), "remain");
    // Undeclared stream.
    let mut m = good.clone();
    m[hdr_end..hdr_end + 4].copy_from_slice(&7i32.to_le_bytes());
    expect_err(m, &format!("byte {hdr_end}"), "does not declare");
    // Garbage payload.
    let mut m = good.clone();
    m[hdr_end + 8] ^= 0xff;
    expect_err(m, &format!("byte {hdr_end}"), "decompressed");
    // A packet whose payload is not an event packet.
    let bad = file(
        Compression::None,
        &d,
        &[(0, b"0123456789abcdef".to_vec(), (1, 0, 0))],
        false,
    );
    expect_err(bad, &format!("byte {hdr_end}"), "events");
    // Truncated final packet header.
    let mut m = good.clone();
    m.extend_from_slice(&[0, 0, 0]);
    expect_err(m, &format!("byte {}", good.len()), "truncated packet header");
    // No sensor size anywhere.
    let nosize = file(
        Compression::None,
        "<dv><node name=\"outInfo\"><node name=\"0\"><attr key=\"typeIdentifier\">EVTS</attr></node></node></dv>",
        &[],
        false,
    );
    expect_err(nosize, "byte 14", "--sensor-size");
    // Unknown compression code.
    let mut m = MAGIC.to_vec();
    m.extend(schema::build_io_header(&IoHeader {
        compression: 9,
        data_table_position: -1,
        description: d.clone(),
    }));
    expect_err(m, "byte 14", "compression code 9");
}

#[test]
fn decompression_bomb_is_an_error_naming_the_packet() {
    // A zstd payload that inflates to 600 MiB of zeros, written in chunks (never held in memory).
    let mut enc = zstd::stream::Encoder::new(Vec::new(), 3).unwrap();
    let chunk = vec![0u8; 1 << 20];
    for _ in 0..(MAX_PACKET_BYTES >> 20) + 88 {
        std::io::Write::write_all(&mut enc, &chunk).unwrap();
    }
    let bomb = enc.finish().unwrap();
    assert!(bomb.len() < 1 << 20);
    let d = desc(&[(0, "EVTS")], 4, 4);
    let ev = [(1i64, 1i16, 1i16, true)];
    let bytes = file(
        Compression::Zstd,
        &d,
        &[
            (0, compress(Compression::Zstd, &hand_event_packet(&ev)), span(&ev)),
            (0, bomb, (1, 2, 2)),
        ],
        true,
    );
    let second = {
        let hdr_end = 18 + u32::from_le_bytes(bytes[14..18].try_into().unwrap()) as usize;
        let size = u32::from_le_bytes(bytes[hdr_end + 4..hdr_end + 8].try_into().unwrap()) as usize;
        hdr_end + 8 + size
    };
    let mut src = open_bytes(bytes).unwrap();
    let mut out = EventBatch::default();
    assert_eq!(src.read_batch(&mut out, 100).unwrap(), 1, "the good packet first");
    let e = src.read_batch(&mut out, 100).unwrap_err();
    assert_eq!(format_place(&e), format!("byte {second}"));
    assert!(e.to_string().contains("512 MiB"), "{e}");
    assert_eq!(
        src.read_batch(&mut out, 100).unwrap(),
        0,
        "the stream ends after an error"
    );
}

#[test]
fn large_packets_are_decoded_alone() {
    // 300 000 events in one packet (4.8 MB, over the per-packet limit of a parallel batch), between
    // small packets: all events come out in order.
    let big: Vec<(i64, i16, i16, bool)> = (0..300_000)
        .map(|i| (100 + i as i64, (i % 7) as i16, 2, i % 2 == 0))
        .collect();
    let small1 = [(1i64, 1i16, 1i16, true)];
    let small2 = [(400_000i64, 3i16, 3i16, false)];
    let d = desc(&[(0, "EVTS")], 8, 8);
    let c = Compression::Lz4;
    let bytes = file(
        c,
        &d,
        &[
            (0, compress(c, &hand_event_packet(&small1)), span(&small1)),
            (0, compress(c, &hand_event_packet(&big)), span(&big)),
            (0, compress(c, &hand_event_packet(&small2)), span(&small2)),
        ],
        true,
    );
    let ev = decode(bytes).unwrap();
    assert_eq!(ev.len(), 300_002);
    assert_eq!(
        (ev.t[0], ev.t[1], ev.t[300_000], ev.t[300_001]),
        (1, 100, 300_099, 400_000)
    );
}

#[test]
fn every_truncation_and_many_corruptions_of_our_file_are_handled() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("small.aedat4");
    let info = info_with_metadata(16, 12);
    let ev = stream(9_000, 16, 12, 1 << 40, 9);
    let f = ApsFrame {
        t_start_us: (1 << 40) + 10,
        t_end_us: (1 << 40) + 20,
        index: 0,
        bits: 8,
        width: 16,
        height: 12,
        values: vec![7; 192],
    };
    write_file(&path, &info, "lz4", std::slice::from_ref(&ev), &[(0, f)]).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(decode(bytes.clone()).unwrap(), ev);
    let step = if cfg!(debug_assertions) { 97 } else { 7 };
    for cut in (0..bytes.len()).step_by(step) {
        if let Ok(got) = decode(bytes[..cut].to_vec()) {
            assert!(got.len() <= ev.len());
            assert_eq!(got.t[..], ev.t[..got.len()], "cut at {cut}");
        }
    }
    let mut s = 0x1234_5678_u64;
    for _ in 0..if cfg!(debug_assertions) { 200 } else { 3000 } {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        let mut m = bytes.clone();
        let i = (s % m.len() as u64) as usize;
        m[i] = (s >> 32) as u8;
        if let Ok(mut src) = open_bytes(m) {
            let (w, h) = (src.info().width as u16, src.info().height as u16);
            let mut out = EventBatch::default();
            while let Ok(n) = src.read_batch(&mut out, 4096) {
                if n == 0 {
                    break;
                }
            }
            assert!(out.x.iter().all(|&x| x < w) && out.y.iter().all(|&y| y < h));
            let _ = src.seek_to_time(1 << 40);
        }
    }
}

fn arb_stream() -> impl Strategy<Value = (usize, usize, Vec<EventBatch>)> {
    (
        1usize..=40,
        1usize..=40,
        prop::collection::vec((0i64..3, any::<u16>(), any::<u16>(), any::<bool>()), 0..3000),
        0usize..5,
    )
        .prop_flat_map(|(w, h, ev, edge)| {
            let t0 = prop_oneof![
                Just(0i64),
                Just(1_605_537_493_718_345),
                Just(i64::MAX - 100_000),
                Just(-1_000_000)
            ];
            (
                Just(w),
                Just(h),
                Just(ev),
                Just(edge),
                t0,
                prop::collection::vec(1usize..2000, 1..5),
            )
        })
        .prop_map(|(w, h, ev, edge, t0, cuts)| {
            let mut t = t0;
            let mut all = EventBatch::default();
            for (k, (dt, x, y, p)) in ev.into_iter().enumerate() {
                t = t.saturating_add(dt);
                let (x, y) = if k % 5 == edge {
                    (w - 1, h - 1)
                } else {
                    (x as usize % w, y as usize % h)
                };
                all.t.push(t);
                all.x.push(x as u16);
                all.y.push(y as u16);
                all.p.push(p);
            }
            // Split into batches at the given lengths.
            let mut batches = Vec::new();
            let mut i = 0;
            let mut c = cuts.iter().cycle();
            while i < all.len() {
                let n = (*c.next().unwrap()).min(all.len() - i);
                batches.push(all.slice(i..i + n));
                i += n;
            }
            (w, h, batches)
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(if cfg!(debug_assertions) { 16 } else { 64 }))]

    #[test]
    fn round_trip_is_exact((w, h, batches) in arb_stream(), codec in prop_oneof![Just("lz4"), Just("zstd"), Just("none")]) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("rt.aedat4");
        let mut info = info_with_metadata(w, h);
        info.cfa = if w % 2 == 0 { Cfa::parse("RG/BW").unwrap() } else { Cfa::mono() };
        write_file(&path, &info, codec, &batches, &[]).unwrap();
        let mut src = crate::formats::open_source(&path, &SourceOptions::default()).unwrap();
        prop_assert_eq!(src.info(), &info);
        let got = read_all(src.as_mut()).unwrap();
        let mut want = EventBatch::default();
        for b in &batches {
            want.t.extend(&b.t);
            want.x.extend(&b.x);
            want.y.extend(&b.y);
            want.p.extend(&b.p);
        }
        prop_assert_eq!(got, want);
    }
}

/// A frame packet (grey, `w`×`h`, value `v`) with its pixel format byte set to `format`.
fn frame_packet(t: i64, w: i16, h: i16, v: u8, format: i8) -> Vec<u8> {
    let mut fb = schema::build_grey_frame(t, t + 100, w, h, &vec![v; (w as usize) * (h as usize)]);
    let root = 4 + u32::from_le_bytes(fb[4..8].try_into().unwrap()) as usize;
    let vt = (root as i64 - i32::from_le_bytes(fb[root..root + 4].try_into().unwrap()) as i64) as usize;
    let off = u16::from_le_bytes(fb[vt + 14..vt + 16].try_into().unwrap()) as usize;
    fb[root + off] = format as u8;
    fb
}

#[test]
fn frame_only_files_and_unsupported_pixel_formats() {
    let c = Compression::Lz4;
    let bytes = file(
        c,
        &desc(&[(3, "FRME")], 4, 2),
        &[
            (3, compress(c, &frame_packet(10, 4, 2, 9, 0)), (1, 10, 10)),
            // 5 = OpenCV 32F, one channel: counted as skipped, not an error.
            (3, compress(c, &frame_packet(20, 4, 2, 9, 5)), (1, 20, 20)),
            (3, compress(c, &frame_packet(30, 4, 2, 200, 0)), (1, 30, 30)),
        ],
        true,
    );
    let mut src = open_bytes(bytes).unwrap();
    assert_eq!(
        (src.info().width, src.info().height),
        (4, 2),
        "size from the frame stream"
    );
    assert!(read_all(src.as_mut()).unwrap().is_empty());
    let f = src.take_frames();
    assert_eq!(
        f.iter()
            .map(|f| (f.t_start_us, f.index, f.values[0]))
            .collect::<Vec<_>>(),
        vec![(10, 0, 9), (30, 1, 200)]
    );
    let x = src.extras();
    assert_eq!(x.frames, 2);
    assert_eq!(x.skipped.len(), 1);
    assert_eq!(x.skipped[0].1, 1);
    // A frame whose pixel vector does not fit its size is an error naming the packet.
    let mut bad = frame_packet(10, 4, 2, 9, 0);
    let root = 4 + u32::from_le_bytes(bad[4..8].try_into().unwrap()) as usize;
    let vt = (root as i64 - i32::from_le_bytes(bad[root..root + 4].try_into().unwrap()) as i64) as usize;
    let w_off = u16::from_le_bytes(bad[vt + 16..vt + 18].try_into().unwrap()) as usize;
    bad[root + w_off] = 5; // width 5: 10 pixels needed, 8 stored
    let bytes = file(
        c,
        &desc(&[(3, "FRME")], 4, 2),
        &[(3, compress(c, &bad), (1, 10, 10))],
        false,
    );
    let e = decode(bytes).unwrap_err().to_string();
    assert!(e.contains("needs 10 bytes") && e.contains("holds 8"), "{e}");
}

#[test]
fn seeking_mid_stream_only_moves_forward() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("seek.aedat4");
    let info = StreamInfo::mono(64, 48);
    let ev = stream(200_000, 64, 48, 5_000_000, 21);
    write_file(&path, &info, "lz4", std::slice::from_ref(&ev), &[]).unwrap();
    let mut src = crate::formats::open_source(&path, &SourceOptions::default()).unwrap();
    let mut got = EventBatch::default();
    src.read_batch(&mut got, 50_000).unwrap();
    assert_eq!(got.len(), 50_000);
    // Backwards: nothing changes, the stream goes on where it was.
    src.seek_to_time(ev.t[0]).unwrap();
    src.read_batch(&mut got, 10).unwrap();
    assert_eq!(got.t[..], ev.t[..50_010]);
    // Forwards: the next events start at or before the first event at the target time.
    let target = ev.t[150_000];
    src.seek_to_time(target).unwrap();
    let rest = read_all(src.as_mut()).unwrap();
    let skipped = ev.len() - rest.len();
    assert!(skipped > 50_010 && skipped <= 150_000, "skipped {skipped}");
    assert_eq!(rest.t[..], ev.t[skipped..]);
}
