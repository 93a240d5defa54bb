//! Tests of the HDF5 layouts: byte layouts checked against the file format specification (a file built
//! by hand in the 1.8+ format, and the structures our writer emits), exact round trips through our
//! writer and reader (proptest, all layouts and compressions, sensor edges, large timestamps), layout
//! rules (DSEC `ms_to_idx`, v2e time offsets), and truncated or corrupted files giving errors.

use super::checksum::lookup3;
use super::reader::SIGNATURE;
use super::*;
use crate::event::{Event, EventBatch, Polarity};
use crate::formats::read_all;
use proptest::prelude::*;

fn info() -> StreamInfo {
    let mut i = StreamInfo::new(346, 260, Cfa::parse("RG/BW").unwrap());
    i.sensor_name = "davis346-color".into();
    i.theta_on = 0.25;
    i.theta_off = 0.3125;
    i.params = vec![
        ("fps".into(), "240".into()),
        ("note".into(), "ünïcode, and a longer value".into()),
        ("fps".into(), "dup key kept".into()),
    ];
    i
}

fn stream(n: usize, w: u16, h: u16, t0: i64, seed: u64) -> EventBatch {
    let mut s = seed | 1;
    let mut next = move || {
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
        let pick = |v: u64, side: u16| match v % 8 {
            0 => 0,
            1 => side - 1,
            _ => (v / 8 % side as u64) as u16,
        };
        b.push(Event {
            t,
            x: pick(r >> 8, w),
            y: pick(r >> 28, h),
            p: Polarity::from_bit(r >> 50 & 1 == 1),
        });
    }
    b
}

fn write_file(path: &Path, layout: &str, comp: Option<&str>, info: &StreamInfo, b: &EventBatch, batch: usize) {
    let opts = SinkOptions {
        format: None,
        compression: comp.map(|c| Compression::parse(c, Format::parse(layout).unwrap()).unwrap()),
        outputs: crate::io::output::Outputs::new(true),
        message_split: None,
    };
    let mut s = create(path, layout, info, &opts).unwrap();
    for part in 0..b.len().div_ceil(batch.max(1)) {
        let lo = part * batch;
        let hi = (lo + batch).min(b.len());
        let chunk = b.slice(lo..hi);
        s.write_batch(&chunk).unwrap();
    }
    s.finish().unwrap();
}

fn read_path(path: &Path) -> (String, StreamInfo, EventBatch) {
    let mut src = open(Input::open(path).unwrap(), &SourceOptions::default()).unwrap();
    let all = read_all(src.as_mut()).unwrap();
    (src.format().to_string(), src.info().clone(), all)
}

fn read_bytes(bytes: Vec<u8>) -> Result<EventBatch> {
    let mut src = open(Input::from_bytes("mem.h5", bytes), &SourceOptions::default())?;
    read_all(src.as_mut())
}

// ---------------------------------------------------------------------------------------------
// Byte layouts from the specification.

/// Appends a version-2 object header message (type, size, flags) and its data.
fn msg2(out: &mut Vec<u8>, mtype: u8, data: &[u8]) {
    out.push(mtype);
    out.extend_from_slice(&(data.len() as u16).to_le_bytes());
    out.push(0);
    out.extend_from_slice(data);
}

/// A version-2 object header ("OHDR", version 2, flags 0 = 1-byte chunk size) holding `msgs`.
fn ohdr(msgs: &[u8]) -> Vec<u8> {
    let mut v = b"OHDR".to_vec();
    v.extend_from_slice(&[2, 0, msgs.len() as u8]);
    v.extend_from_slice(msgs);
    let c = lookup3(&v);
    v.extend_from_slice(&c.to_le_bytes());
    v
}

/// A dataset object header: dataspace v2 simple 1-D of `n`, fixed-point type, compact layout v3.
fn compact_dataset(size: u8, signed: bool, big_endian: bool, data: &[u8]) -> Vec<u8> {
    let n = data.len() as u64 / size as u64;
    let mut m = Vec::new();
    let mut space = vec![2u8, 1, 0, 1];
    space.extend_from_slice(&n.to_le_bytes());
    msg2(&mut m, 0x01, &space);
    let mut dt = vec![0x10, u8::from(big_endian) | if signed { 0x08 } else { 0 }, 0, 0];
    dt.extend_from_slice(&(size as u32).to_le_bytes());
    dt.extend_from_slice(&0u16.to_le_bytes());
    dt.extend_from_slice(&(size as u16 * 8).to_le_bytes());
    msg2(&mut m, 0x03, &dt);
    let mut layout = vec![3u8, 0];
    layout.extend_from_slice(&(data.len() as u16).to_le_bytes());
    layout.extend_from_slice(data);
    msg2(&mut m, 0x08, &layout);
    ohdr(&m)
}

/// A link message (version 1, 1-byte name length) for a hard link to `addr`.
fn link(name: &str, addr: u64) -> Vec<u8> {
    let mut v = vec![1u8, 0, name.len() as u8];
    v.extend_from_slice(name.as_bytes());
    v.extend_from_slice(&addr.to_le_bytes());
    v
}

/// A whole file in the 1.8+ format, built from the specification: superblock version 2 (checksummed),
/// root group with link messages to `/events`, a group whose links point at four compact datasets
/// (t big-endian int32, x uint16, y uint8, p int8), and a uint attribute `width`/`height` on the root.
fn hand_built_file() -> Vec<u8> {
    let t: Vec<u8> = [5i32, 7, 1_000_000].iter().flat_map(|v| v.to_be_bytes()).collect();
    let x: Vec<u8> = [0u16, 345, 17].iter().flat_map(|v| v.to_le_bytes()).collect();
    let y: Vec<u8> = vec![0, 200, 9];
    let p: Vec<u8> = vec![1, 0xff, 0]; // int8: 1 ON, -1 OFF, 0 OFF
    let mut file = vec![0u8; 48];
    let mut objs = Vec::new();
    for (size, signed, be, data) in [
        (4u8, true, true, &t),
        (2, false, false, &x),
        (1, false, false, &y),
        (1, true, false, &p),
    ] {
        objs.push(file.len() as u64);
        file.extend_from_slice(&compact_dataset(size, signed, be, data));
    }
    let mut gm = Vec::new();
    for (name, addr) in ["t", "x", "y", "p"].iter().zip(&objs) {
        msg2(&mut gm, 0x06, &link(name, *addr));
    }
    let events = file.len() as u64;
    file.extend_from_slice(&ohdr(&gm));
    let mut rm = Vec::new();
    msg2(&mut rm, 0x06, &link("events", events));
    for (name, v) in [("width", 346u16), ("height", 260)] {
        // Attribute message version 3: flags, name size (with NUL), datatype and dataspace sizes,
        // encoding, name, datatype, dataspace (scalar, version 2), data.
        let mut a = vec![3u8, 0];
        a.extend_from_slice(&((name.len() + 1) as u16).to_le_bytes());
        a.extend_from_slice(&12u16.to_le_bytes());
        a.extend_from_slice(&4u16.to_le_bytes());
        a.push(0);
        a.extend_from_slice(name.as_bytes());
        a.push(0);
        a.extend_from_slice(&[0x10, 0, 0, 0, 2, 0, 0, 0, 0, 0, 16, 0]);
        a.extend_from_slice(&[2, 0, 0, 0]);
        a.extend_from_slice(&v.to_le_bytes());
        msg2(&mut rm, 0x0C, &a);
    }
    let root = file.len() as u64;
    file.extend_from_slice(&ohdr(&rm));
    let eof = file.len() as u64;
    let mut sb = SIGNATURE.to_vec();
    sb.extend_from_slice(&[2, 8, 8, 0]);
    sb.extend_from_slice(&0u64.to_le_bytes());
    sb.extend_from_slice(&u64::MAX.to_le_bytes());
    sb.extend_from_slice(&eof.to_le_bytes());
    sb.extend_from_slice(&root.to_le_bytes());
    let c = lookup3(&sb);
    sb.extend_from_slice(&c.to_le_bytes());
    file[..48].copy_from_slice(&sb);
    file
}

/// A version-3 attribute message: a scalar uint16 named `name`.
fn attr_u16(name: &str, v: u16) -> Vec<u8> {
    // Version, flags, name size (with NUL), datatype and dataspace sizes, name encoding, name, datatype
    // (fixed-point, version 1, 2 bytes, precision 16), dataspace (version 2 scalar), data.
    let mut a = vec![3u8, 0];
    a.extend_from_slice(&((name.len() + 1) as u16).to_le_bytes());
    a.extend_from_slice(&12u16.to_le_bytes());
    a.extend_from_slice(&4u16.to_le_bytes());
    a.push(0);
    a.extend_from_slice(name.as_bytes());
    a.push(0);
    a.extend_from_slice(&[0x10, 0, 0, 0, 2, 0, 0, 0, 0, 0, 16, 0]);
    a.extend_from_slice(&[2, 0, 0, 0]);
    a.extend_from_slice(&v.to_le_bytes());
    a
}

/// Appends `v` and its lookup3 checksum.
fn sealed(file: &mut Vec<u8>, mut v: Vec<u8>) -> u64 {
    let at = file.len() as u64;
    let c = lookup3(&v);
    v.extend_from_slice(&c.to_le_bytes());
    file.extend_from_slice(&v);
    at
}

/// Dense attribute storage built from the specification: a fractal heap whose root is one direct block
/// (512 bytes, no checksum) holding two attribute messages, and a version-2 B-tree (type 8, one leaf)
/// whose records are (heap ID: type 0, 4-byte offset, 2-byte length, padded to 8; flags; creation order;
/// name hash). Returns the attribute info message.
fn dense_attribute_storage(file: &mut Vec<u8>, attrs: &[Vec<u8>]) -> Vec<u8> {
    let heap = file.len() as u64;
    let hdr_len = 4 + 1 + 2 + 2 + 1 + 4 + 8 * 12 + 2 + 8 + 8 + 2 + 2 + 8 + 2 + 4;
    let dblock = heap + hdr_len as u64;
    let mut h = b"FRHP".to_vec();
    h.push(0); // version
    h.extend_from_slice(&8u16.to_le_bytes()); // heap ID length
    h.extend_from_slice(&0u16.to_le_bytes()); // no I/O filters
    h.push(0); // flags: direct blocks not checksummed
    h.extend_from_slice(&4096u32.to_le_bytes()); // max managed object size
    for v in [0u64, u64::MAX, 0, u64::MAX, 512, 512, 0, attrs.len() as u64, 0, 0, 0, 0] {
        h.extend_from_slice(&v.to_le_bytes());
    }
    h.extend_from_slice(&4u16.to_le_bytes()); // table width
    h.extend_from_slice(&512u64.to_le_bytes()); // starting block size
    h.extend_from_slice(&65_536u64.to_le_bytes()); // max direct block size
    h.extend_from_slice(&32u16.to_le_bytes()); // max heap size (bits)
    h.extend_from_slice(&0u16.to_le_bytes()); // starting root rows
    h.extend_from_slice(&dblock.to_le_bytes()); // root block
    h.extend_from_slice(&0u16.to_le_bytes()); // current root rows: the root is a direct block
    assert_eq!(h.len() + 4, hdr_len);
    sealed(file, h);
    // Direct block: signature, version, heap address, 4-byte block offset, objects.
    let mut d = b"FHDB".to_vec();
    d.push(0);
    d.extend_from_slice(&heap.to_le_bytes());
    d.extend_from_slice(&0u32.to_le_bytes());
    let mut ids = Vec::new();
    for a in attrs {
        let mut id = vec![0u8];
        id.extend_from_slice(&(d.len() as u32).to_le_bytes());
        id.extend_from_slice(&(a.len() as u16).to_le_bytes());
        id.push(0);
        ids.push(id);
        d.extend_from_slice(a);
    }
    d.resize(512, 0);
    file.extend_from_slice(&d);
    // v2 B-tree leaf with one record per attribute, then its header.
    let mut leaf = b"BTLF".to_vec();
    leaf.extend_from_slice(&[0, 8]);
    for (i, id) in ids.iter().enumerate() {
        leaf.extend_from_slice(id);
        leaf.push(0);
        leaf.extend_from_slice(&(i as u32).to_le_bytes());
        leaf.extend_from_slice(&0u32.to_le_bytes());
    }
    let leaf_at = sealed(file, leaf);
    let mut bt = b"BTHD".to_vec();
    bt.extend_from_slice(&[0, 8]);
    bt.extend_from_slice(&512u32.to_le_bytes());
    bt.extend_from_slice(&17u16.to_le_bytes());
    bt.extend_from_slice(&0u16.to_le_bytes());
    bt.extend_from_slice(&[100, 40]);
    bt.extend_from_slice(&leaf_at.to_le_bytes());
    bt.extend_from_slice(&(attrs.len() as u16).to_le_bytes());
    bt.extend_from_slice(&(attrs.len() as u64).to_le_bytes());
    let bt_at = sealed(file, bt);
    let mut info = vec![0u8, 0];
    info.extend_from_slice(&heap.to_le_bytes());
    info.extend_from_slice(&bt_at.to_le_bytes());
    info
}

#[test]
fn reads_dense_attributes_from_a_fractal_heap() {
    let mut file = hand_built_file();
    // Re-root the file: a new root header with the same link and an attribute info message.
    let old_root = u64::from_le_bytes(file[36..44].try_into().unwrap()) as usize;
    let events = u64::from_le_bytes(
        file[old_root + 7 + 4 + 3 + 6..old_root + 7 + 4 + 3 + 14]
            .try_into()
            .unwrap(),
    );
    let info_msg = dense_attribute_storage(&mut file, &[attr_u16("width", 640), attr_u16("height", 480)]);
    let mut rm = Vec::new();
    msg2(&mut rm, 0x06, &link("events", events));
    msg2(&mut rm, 0x15, &info_msg);
    let root = file.len() as u64;
    file.extend_from_slice(&ohdr(&rm));
    let eof = file.len() as u64;
    file[28..36].copy_from_slice(&eof.to_le_bytes());
    file[36..44].copy_from_slice(&root.to_le_bytes());
    let c = lookup3(&file[..44]);
    file[44..48].copy_from_slice(&c.to_le_bytes());
    let src = open(Input::from_bytes("dense.h5", file.clone()), &SourceOptions::default()).unwrap();
    assert_eq!((src.info().width, src.info().height), (640, 480));
    // A heap object reaching past its direct block is an error, not a panic.
    let leaf = file.windows(4).position(|w| w == b"BTLF").unwrap();
    let mut bad = file;
    bad[leaf + 6 + 5..leaf + 6 + 7].copy_from_slice(&4000u16.to_le_bytes());
    let n = leaf + 6 + 2 * 17;
    let c = lookup3(&bad[leaf..n]);
    bad[n..n + 4].copy_from_slice(&c.to_le_bytes());
    assert!(read_bytes(bad).is_err());
}

#[test]
fn reads_a_hand_built_latest_format_file() {
    let mut src = open(
        Input::from_bytes("hand.h5", hand_built_file()),
        &SourceOptions::default(),
    )
    .unwrap();
    assert_eq!(src.format(), "h5");
    assert_eq!((src.info().width, src.info().height), (346, 260));
    assert!(src.info().cfa.is_mono(), "no cfa attribute: mono");
    let all = read_all(src.as_mut()).unwrap();
    assert_eq!(all.t, vec![5, 7, 1_000_000]);
    assert_eq!(all.x, vec![0, 345, 17]);
    assert_eq!(all.y, vec![0, 200, 9]);
    assert_eq!(all.p, vec![true, false, false]);
}

#[test]
fn hand_built_file_checksums_are_verified() {
    let good = hand_built_file();
    // Flip a byte inside the root object header's messages: its checksum no longer matches.
    let mut bad = good.clone();
    let root = u64::from_le_bytes(bad[36..44].try_into().unwrap()) as usize;
    bad[root + 10] ^= 0x40;
    let err = read_bytes(bad).unwrap_err().to_string();
    assert!(err.contains("checksum"), "{err}");
    let mut bad = good;
    bad[20] ^= 1;
    let err = read_bytes(bad).unwrap_err().to_string();
    assert!(err.contains("superblock checksum"), "{err}");
}

#[test]
fn writer_emits_the_version_0_structures() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("a.h5");
    let ev = stream(70_000, 346, 260, 10, 3);
    write_file(&path, "h5", Some("none"), &info(), &ev, 5000);
    let f = std::fs::read(&path).unwrap();
    let u64at = |i: usize| u64::from_le_bytes(f[i..i + 8].try_into().unwrap());
    let u16at = |i: usize| u16::from_le_bytes(f[i..i + 2].try_into().unwrap());
    // Superblock version 0: signature, versions 0, sizes of offsets and lengths 8, K = 4 and 16.
    assert_eq!(&f[..8], b"\x89HDF\r\n\x1a\n");
    assert_eq!(&f[8..16], &[0, 0, 0, 0, 0, 8, 8, 0]);
    assert_eq!((u16at(16), u16at(18)), (4, 16));
    assert_eq!(u64at(24), 0, "base address");
    assert_eq!(u64at(32), u64::MAX, "no free-space info");
    assert_eq!(u64at(40), f.len() as u64, "end-of-file address");
    assert_eq!(u64at(48), u64::MAX, "no driver info");
    // Root symbol table entry: cache type 1 with the B-tree and heap in the scratch pad.
    let root = u64at(64) as usize;
    assert_eq!(u32::from_le_bytes(f[72..76].try_into().unwrap()), 1);
    let (btree, heap) = (u64at(80) as usize, u64at(88) as usize);
    assert_eq!(&f[btree..btree + 4], b"TREE");
    assert_eq!(f[btree + 4], 0, "group node");
    assert_eq!(&f[heap..heap + 4], b"HEAP");
    assert_eq!(u64at(heap + 16), 1, "free list: libhdf5's H5HL_FREE_NULL");
    // Root object header version 1; its first message is the symbol table message pointing at them.
    assert_eq!(f[root], 1);
    assert_eq!(u16at(root + 16), 0x11);
    assert_eq!((u64at(root + 24) as usize, u64at(root + 32) as usize), (btree, heap));
    // 70,000 events in chunks of 65,536: two chunks per column, each a leaf entry of a chunk B-tree
    // whose keys are (size, mask, offset, 0) and whose right key is (last + 65536, element size).
    let idx = f.windows(6).position(|w| w == b"TREE\x01\x00").unwrap();
    assert_eq!(u16at(idx + 6), 2, "two chunks");
    let key0 = idx + 24;
    assert_eq!(
        u32::from_le_bytes(f[key0..key0 + 4].try_into().unwrap()),
        65_536 * 8,
        "t chunk bytes"
    );
    assert_eq!((u64at(key0 + 8), u64at(key0 + 16)), (0, 0));
    let key1 = key0 + 24 + 8;
    assert_eq!(u64at(key1 + 8), 65_536);
    let right = key1 + 24 + 8;
    assert_eq!((u64at(right + 8), u64at(right + 16)), (131_072, 8));
    // The raw t chunk holds the events little-endian; the rest of the last chunk is zero fill.
    let first_chunk = u64at(key0 + 24) as usize;
    assert_eq!(&f[first_chunk..first_chunk + 8], &ev.t[0].to_le_bytes());
}

#[test]
fn attributes_restore_the_stream_info() {
    let dir = tempfile::tempdir().unwrap();
    for layout in ["h5", "h5-v2e", "h5-dsec"] {
        let path = dir.path().join(format!("{layout}.h5"));
        write_file(&path, layout, None, &info(), &stream(10, 346, 260, 5, 1), 4);
        let (format, got, _) = read_path(&path);
        assert_eq!(format, layout);
        assert_eq!(got, info(), "{layout}");
    }
}

#[test]
fn files_without_metadata_get_a_size() {
    let dir = tempfile::tempdir().unwrap();
    // Our layouts write attributes; strip them by writing through the low-level writer.
    let path = dir.path().join("bare.h5");
    let mut w = H5Writer::create(&path, &Default::default()).unwrap();
    w.add_group("/events");
    let int = |size, signed| writer::IntType { size, signed };
    let t = w.add_dataset("/events/t", int(8, true), 0, 3, Vec::new());
    let x = w.add_dataset("/events/x", int(2, false), 0, 3, Vec::new());
    let y = w.add_dataset("/events/y", int(2, false), 0, 3, Vec::new());
    let p = w.add_dataset("/events/p", int(1, false), 0, 3, Vec::new());
    w.push(t, &[1i64, 2, 3, 4]).unwrap();
    w.push(x, &[3u16, 99, 0, 5]).unwrap();
    w.push(y, &[0u16, 7, 41, 2]).unwrap();
    w.push(p, &[1u8, 0, 1, 1]).unwrap();
    w.finish().unwrap();
    let (_, got, all) = read_path(&path);
    assert_eq!((got.width, got.height), (100, 42), "max x + 1, max y + 1");
    assert!(got.cfa.is_mono());
    assert_eq!(all.len(), 4);
    // --sensor-size wins; an event outside it is an error naming the event.
    let opts = SourceOptions {
        sensor_size: Some((50, 50)),
        ..SourceOptions::default()
    };
    let mut src = open(Input::open(&path).unwrap(), &opts).unwrap();
    let err = read_all(src.as_mut()).unwrap_err().to_string();
    assert!(err.contains("event 1") && err.contains("x=99"), "{err}");
}

// ---------------------------------------------------------------------------------------------
// Round trips.

const COMPRESSIONS: [&str; 4] = ["none", "gzip", "blosc-zstd", "blosc-lz4"];

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn round_trip_h5(
        n in 0usize..150_000,
        t0 in prop_oneof![Just(0i64), -1i64 << 60..1i64 << 60],
        seed in any::<u64>(), w in 1u16..=1280, h in 1u16..=720, batch in 1usize..40_000, ci in 0usize..4,
    ) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("r.h5");
        let ev = stream(n, w, h, t0, seed);
        let mut inf = info();
        inf.width = w as usize;
        inf.height = h as usize;
        write_file(&path, "h5", Some(COMPRESSIONS[ci]), &inf, &ev, batch);
        let (f, got_info, got) = read_path(&path);
        prop_assert_eq!(f, "h5");
        prop_assert_eq!(got_info, inf);
        prop_assert_eq!(got, ev);
    }

    #[test]
    fn round_trip_v2e_and_dsec(
        n in 1usize..120_000,
        t0 in prop_oneof![Just(0i64), 0i64..4_000_000_000, 1i64 << 50..1i64 << 52, -5_000_000i64..0],
        seed in any::<u64>(), batch in 1usize..30_000, ci in 0usize..4, dsec in any::<bool>(),
    ) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("r.h5");
        let layout = if dsec { "h5-dsec" } else { "h5-v2e" };
        // v2e stores t as uint32: keep the span inside it when t0 itself fits.
        let fits = (0..=u32::MAX as i64).contains(&t0);
        let t0 = if !dsec && fits { t0.min(u32::MAX as i64 - 10 * n as i64) } else { t0 };
        let ev = stream(n, 640, 480, t0, seed);
        let mut inf = info();
        inf.width = 640;
        inf.height = 480;
        write_file(&path, layout, Some(COMPRESSIONS[ci]), &inf, &ev, batch);
        let (f, _, got) = read_path(&path);
        prop_assert_eq!(f, layout);
        prop_assert_eq!(got, ev);
    }

    #[test]
    fn corrupted_files_never_panic(seed in any::<u64>(), flips in 1usize..8, layout in 0usize..4, ci in 0usize..3) {
        let layouts = ["h5", "h5-v2e", "h5-dsec"];
        let bytes = match layouts.get(layout) {
            Some(l) => sample_file(l, ["none", "gzip", "blosc-zstd"][ci]),
            None => chunky_file(),
        };
        let mut bad = bytes.clone();
        let mut s = seed | 1;
        for _ in 0..flips {
            s ^= s << 13; s ^= s >> 7; s ^= s << 17;
            let i = (s % bad.len() as u64) as usize;
            bad[i] ^= (s >> 32) as u8 | 1;
        }
        // Either an error or some events; never a panic or a hang.
        let _ = read_bytes(bad);
    }
}

/// A small file (3000 events, one chunk per dataset) of each layout.
fn sample_file(layout: &str, comp: &str) -> Vec<u8> {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.h5");
    write_file(&path, layout, Some(comp), &info(), &stream(3000, 346, 260, 77, 9), 700);
    std::fs::read(&path).unwrap()
}

/// The `h5` layout with 40-event chunks (75 per column: two-level chunk B-trees), shuffled and deflated,
/// written through the low-level writer: more structure to truncate and corrupt.
fn chunky_file() -> Vec<u8> {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("c.h5");
    let ev = stream(3000, 346, 260, 77, 9);
    let mut w = H5Writer::create(&path, &Default::default()).unwrap();
    w.add_group("/events");
    let int = |size, signed| writer::IntType { size, signed };
    let enc = vec![Encode::Shuffle, Encode::Deflate(4)];
    let t = w.add_dataset("/events/t", int(8, true), 0, 40, enc.clone());
    let x = w.add_dataset("/events/x", int(2, false), 0, 40, enc.clone());
    let y = w.add_dataset("/events/y", int(2, false), 0, 40, enc.clone());
    let p = w.add_dataset("/events/p", int(1, false), 0, 40, enc);
    write_info(&mut w, "/", &info()).unwrap();
    w.push(t, &ev.t).unwrap();
    w.push(x, &ev.x).unwrap();
    w.push(y, &ev.y).unwrap();
    w.push(p, &ev.p.iter().map(|&b| b as u8).collect::<Vec<_>>()).unwrap();
    w.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(read_bytes(bytes.clone()).unwrap(), ev);
    bytes
}

#[test]
fn every_truncation_is_an_error() {
    for (layout, comp) in [
        ("h5", "gzip"),
        ("h5-v2e", "none"),
        ("h5-dsec", "blosc-zstd"),
        ("chunky", ""),
    ] {
        let bytes = if layout == "chunky" {
            chunky_file()
        } else {
            sample_file(layout, comp)
        };
        let full = read_bytes(bytes.clone()).unwrap();
        assert_eq!(full.len(), 3000);
        let step = (bytes.len() / 300).max(1);
        for cut in (0..bytes.len()).step_by(step).chain([bytes.len() - 1]) {
            let r = read_bytes(bytes[..cut].to_vec());
            assert!(
                r.is_err(),
                "{layout}: truncated at {cut} of {} bytes read without error",
                bytes.len()
            );
            // Also with the superblock's end-of-file address made to agree: the structures must fail.
            if cut >= 96 {
                let mut b = bytes[..cut].to_vec();
                b[40..48].copy_from_slice(&(cut as u64).to_le_bytes());
                assert!(
                    read_bytes(b).is_err(),
                    "{layout}: truncated at {cut} (EOF patched) read without error"
                );
            }
        }
    }
}

#[test]
fn truncation_names_the_end_of_file() {
    let bytes = sample_file("h5", "none");
    let err = read_bytes(bytes[..bytes.len() - 100].to_vec()).unwrap_err();
    assert_eq!(err.kind(), crate::error::ErrorKind::Truncated, "{err}");
    assert!(err.to_string().contains("truncated"), "{err}");
    let err = read_bytes(b"\x89HDF\r\n\x1a\n\x07".to_vec()).unwrap_err().to_string();
    assert!(err.contains("superblock"), "{err}");
    let err = read_bytes(b"not hdf5 at all".to_vec()).unwrap_err().to_string();
    assert!(err.contains("not an HDF5 file"), "{err}");
}

/// Finds the first chunk B-tree node and returns (offset of the node, offset of its first child address).
fn first_chunk_node(f: &[u8]) -> (usize, usize) {
    let idx = f.windows(6).position(|w| w == b"TREE\x01\x00").unwrap();
    (idx, idx + 24 + 24)
}

#[test]
fn hostile_sizes_and_cycles_are_errors() {
    let good = sample_file("h5", "gzip");
    let (node, child) = first_chunk_node(&good);
    // Chunk size field 2^31 - 1: the stored chunk runs past the end of the file.
    let mut bad = good.clone();
    bad[node + 24..node + 28].copy_from_slice(&0x7fff_ffffu32.to_le_bytes());
    assert!(read_bytes(bad).is_err());
    // A leaf that says it is level 1 and points at itself: levels must decrease, so no loop.
    let mut bad = good.clone();
    bad[node + 5] = 1;
    bad[child..child + 8].copy_from_slice(&(node as u64).to_le_bytes());
    let err = read_bytes(bad).unwrap_err().to_string();
    assert!(err.contains("level"), "{err}");
    // Entry count 65535: the node runs past the end of the file or into nonsense keys.
    let mut bad = good.clone();
    bad[node + 6..node + 8].copy_from_slice(&u16::MAX.to_le_bytes());
    assert!(read_bytes(bad).is_err());
    // A chunk address past the end of the file.
    let mut bad = good;
    bad[child..child + 8].copy_from_slice(&(1u64 << 40).to_le_bytes());
    let err = read_bytes(bad).unwrap_err().to_string();
    assert!(
        err.contains("outside the file") || err.contains("past the end"),
        "{err}"
    );
}

#[test]
fn decompression_bombs_are_refused() {
    // A deflate chunk that inflates to far more than the chunk: the t column's first chunk replaced by
    // a 1 MiB run of zeros compressed (it fits in the file's space, the output does not fit the chunk).
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("b.h5");
    let mut w = H5Writer::create(&path, &Default::default()).unwrap();
    w.add_group("/events");
    let int = |size, signed| writer::IntType { size, signed };
    let enc = vec![Encode::Deflate(9)];
    let ids = [
        w.add_dataset("/events/t", int(8, true), 0, 16, enc.clone()),
        w.add_dataset("/events/x", int(2, false), 0, 16, enc.clone()),
        w.add_dataset("/events/y", int(2, false), 0, 16, enc.clone()),
        w.add_dataset("/events/p", int(1, false), 0, 16, enc),
    ];
    w.push(ids[0], &[0i64; 16]).unwrap();
    w.push(ids[1], &[0u16; 16]).unwrap();
    w.push(ids[2], &[0u16; 16]).unwrap();
    w.push(ids[3], &[0u8; 16]).unwrap();
    w.finish().unwrap();
    let mut f = std::fs::read(&path).unwrap();
    let (node, child) = first_chunk_node(&f);
    let size = u32::from_le_bytes(f[node + 24..node + 28].try_into().unwrap()) as usize;
    let mut bomb = Vec::new();
    filters::deflate(&vec![0u8; 1 << 20], &mut bomb, 9);
    assert!(
        bomb.len() > size,
        "the bomb is longer than the original chunk; append it"
    );
    let at = f.len();
    f.extend_from_slice(&bomb);
    f[child..child + 8].copy_from_slice(&(at as u64).to_le_bytes());
    f[node + 24..node + 28].copy_from_slice(&(bomb.len() as u32).to_le_bytes());
    let len = f.len() as u64;
    f[40..48].copy_from_slice(&len.to_le_bytes());
    let err = read_bytes(f).unwrap_err().to_string();
    assert!(err.contains("beyond the chunk size"), "{err}");
}

// ---------------------------------------------------------------------------------------------
// Layout rules.

#[test]
fn dsec_ms_to_idx_follows_the_definition() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("d.h5");
    // Times with gaps of several milliseconds and events exactly on millisecond boundaries.
    let mut ev = EventBatch::default();
    for (i, t) in [
        5_000_000i64,
        5_000_000,
        5_000_999,
        5_001_000,
        5_004_500,
        5_004_500,
        5_010_000,
    ]
    .iter()
    .enumerate()
    {
        ev.push(Event {
            t: *t,
            x: i as u16,
            y: 2,
            p: Polarity::On,
        });
    }
    write_file(&path, "h5-dsec", None, &info(), &ev, 3);
    let mut h5 = H5::open(Input::open(&path).unwrap(), &crate::limits::Limits::default()).unwrap();
    let ms = h5.lookup("/ms_to_idx").unwrap().unwrap();
    let mut s = DatasetStream::new(&mut h5, "ms", &ms).unwrap();
    assert!(s.next_block(&mut h5).unwrap());
    let mut v = Vec::new();
    source::int_column(&s, 0, &mut v).unwrap();
    // Relative times 0, 0, 999, 1000, 4500, 4500, 10000: ms 0 → 0, 1 → 3, 2..=4 → 4, 5..=10 → 6.
    assert_eq!(v, vec![0, 3, 4, 4, 4, 6, 6, 6, 6, 6, 6]);
    let off = h5.lookup("/t_offset").unwrap().unwrap();
    let mut s = DatasetStream::new(&mut h5, "t_offset", &off).unwrap();
    assert!(s.next_block(&mut h5).unwrap());
    source::int_column(&s, 0, &mut v).unwrap();
    assert_eq!(v, vec![5_000_000]);
    // Seeking to 5.0045 s lands at or before the first event at or after it.
    let mut src = open(Input::open(&path).unwrap(), &SourceOptions::default()).unwrap();
    src.seek_to_time(5_004_600).unwrap();
    let mut b = EventBatch::default();
    src.read_batch(&mut b, 100).unwrap();
    assert_eq!(b.t, vec![5_004_500, 5_004_500, 5_010_000]);
    src.seek_to_time(0).unwrap();
    let all = read_all(src.as_mut()).unwrap();
    assert_eq!(all, ev);
}

#[test]
fn dsec_needs_time_order_and_uint32_span() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("d.h5");
    let mut s = create(&path, "h5-dsec", &info(), &SinkOptions::default()).unwrap();
    let mut b = stream(10, 346, 260, 100, 1);
    b.t[5] = 50;
    let err = s.write_batch(&b).unwrap_err().to_string();
    assert!(err.contains("time-ordered"), "{err}");
    drop(s);
    assert!(!path.exists(), "nothing under the final name after a failure");
    let mut s = create(&path, "h5-dsec", &info(), &SinkOptions::default()).unwrap();
    let mut b = stream(2, 346, 260, 100, 1);
    b.t[1] = b.t[0] + (1i64 << 32);
    let err = s.write_batch(&b).unwrap_err().to_string();
    assert!(err.contains("uint32"), "{err}");
}

#[test]
fn v2e_offsets_large_times_and_refuses_overflow() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("v.h5");
    let ev = stream(1000, 346, 260, 1_605_537_493_718_345, 4);
    write_file(&path, "h5-v2e", Some("gzip"), &info(), &ev, 100);
    let mut h5 = H5::open(Input::open(&path).unwrap(), &crate::limits::Limits::default()).unwrap();
    let events = h5.lookup("/events").unwrap().unwrap();
    assert_eq!(
        events.attr("t_offset").and_then(Value::as_i64),
        Some(1_605_537_493_718_345)
    );
    let (_, _, got) = read_path(&path);
    assert_eq!(got, ev);
    // Times that fit uint32 are written as they are, without an offset.
    let ev = stream(100, 346, 260, 1000, 4);
    write_file(&path, "h5-v2e", None, &info(), &ev, 100);
    let mut h5 = H5::open(Input::open(&path).unwrap(), &crate::limits::Limits::default()).unwrap();
    assert!(h5.lookup("/events").unwrap().unwrap().attr("t_offset").is_none());
    // A span longer than uint32 allows is an error.
    let overwrite = SinkOptions {
        outputs: crate::io::output::Outputs::new(true),
        ..Default::default()
    };
    let mut s = create(&path, "h5-v2e", &info(), &overwrite).unwrap();
    let mut b = stream(2, 346, 260, 0, 1);
    b.t[1] = 1 << 33;
    let err = s.write_batch(&b).unwrap_err().to_string();
    assert!(err.contains("uint32"), "{err}");
}

#[test]
fn unknown_compression_is_a_parameter_error() {
    let dir = tempfile::tempdir().unwrap();
    // Parsed where the option enters: an unknown name never reaches the writer.
    let err = Compression::parse("lzma", Format::H5).unwrap_err();
    assert_eq!(err.kind(), crate::error::ErrorKind::Parameter);
    let err = err.to_string();
    assert!(err.contains("lzma") && err.contains("gzip"), "{err}");
    // A typed value HDF5 has no filter for is refused before anything is written.
    let opts = SinkOptions {
        format: None,
        compression: Some(Compression::Zstd),
        ..Default::default()
    };
    let err = create(&dir.path().join("x.h5"), "h5", &info(), &opts)
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("'zstd' for HDF5") && err.contains("gzip"), "{err}");
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

#[test]
fn empty_streams_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    for layout in ["h5", "h5-v2e", "h5-dsec"] {
        let path = dir.path().join(format!("{layout}.h5"));
        write_file(&path, layout, None, &info(), &EventBatch::default(), 1);
        let (f, inf, all) = read_path(&path);
        assert_eq!(f, layout);
        assert_eq!(inf, info());
        assert!(all.is_empty());
    }
}

#[test]
fn oversized_metadata_fails_before_any_event() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.h5");
    let mut inf = info();
    inf.params = (0..5000)
        .map(|i| (format!("key_{i:05}"), "a value of some length".to_string()))
        .collect();
    let err = create(&path, "h5", &inf, &SinkOptions::default())
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("param_keys") || err.contains("param_values"), "{err}");
    assert!(!path.exists());
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0, "no temporary file left");
}
