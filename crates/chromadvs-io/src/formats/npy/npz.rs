//! Reading `.npz`: [`open_npz`] lists the archive, reads the small metadata arrays (`sensor_size`,
//! `cfa`, `sensor_name`, `tool`, `theta_on`, `theta_off`, `params`) whole, within [`MAX_META`], and
//! opens `events.npy`, else the first member holding an event array, as an [`NpySource`].

use super::dtype::{check_data_len, check_events_header, parse_type, Field};
use super::header::{read_header, Header, Lit};
use super::reader::{gather_floats, gather_ints, Body, Decoder, NpySource};
use super::unzip::{locate, zip_entries, Member, ZipEntry};
use crate::error::{Error, Result};
use crate::formats::{apply_overrides, EventSource, Format, Input, ReadSeek, SourceOptions, StreamInfo};
use crate::limits::{Limits, Reservation};
use crate::sensor::Cfa;
use std::path::Path;

/// Name of the event array inside an `.npz`.
pub(super) const NPZ_EVENTS: &str = "events.npy";
/// Largest metadata member read into memory, bytes.
const MAX_META: u64 = 1 << 20;

/// A small metadata member of an `.npz`, read whole.
struct Small {
    /// The archive's reader, given back.
    reader: Box<dyn ReadSeek>,
    header: Header,
    data: Vec<u8>,
    /// Bytes per element.
    item: usize,
}

/// Reads metadata member `e` whole (it is bounded by [`MAX_META`]).
fn read_small(mut reader: Box<dyn ReadSeek>, mut e: ZipEntry, path: &Path, len: u64, limits: &Limits) -> Result<Small> {
    if e.size > MAX_META {
        return Err(Error::format(
            path,
            &e.name,
            format!("metadata array of {} bytes is larger than {MAX_META}", e.size),
        ));
    }
    locate(&mut reader, path, len, &mut e)?;
    let mut m = Member::open(reader, e.clone(), path)?;
    let h = read_header(&mut m, e.size, path, &|o| format!("{} byte {o}", e.name))?;
    let (item, _) = check_data_len(&h, e.size - h.data_start).map_err(|p| Error::format(path, &e.name, p))?;
    let n = e.size - h.data_start;
    let _held = limits.hold(
        n,
        format!("{}: {}: a metadata array of {n} bytes", path.display(), e.name),
    )?;
    let mut data = vec![0u8; n as usize];
    m.fill(&mut data)?;
    Ok(Small {
        reader: m.into_inner(),
        header: h,
        data,
        item: item as usize,
    })
}

/// Interprets a 0-d (or one-element) string array: `<Un` (UTF-32) or `|Sn` (bytes).
fn small_string(h: &Header, data: &[u8]) -> std::result::Result<String, String> {
    let Lit::Str(d) = &h.descr else {
        return Err("not a string array".into());
    };
    if h.shape.iter().product::<u64>() != 1 {
        return Err(format!("expected one string, found shape {:?}", h.shape));
    }
    utf32_or_bytes(d, data)
}

fn utf32_or_bytes(descr: &str, data: &[u8]) -> std::result::Result<String, String> {
    let d = descr.trim_start_matches(['<', '>', '|', '=']);
    let big = descr.starts_with('>');
    if d.starts_with('U') {
        let mut s = String::new();
        for c in data.chunks_exact(4) {
            let b: [u8; 4] = c.try_into().expect("4 bytes");
            let v = if big {
                u32::from_be_bytes(b)
            } else {
                u32::from_le_bytes(b)
            };
            if v == 0 {
                break;
            }
            s.push(char::from_u32(v).ok_or("string holds an invalid code point")?);
        }
        Ok(s)
    } else if d.starts_with('S') || d.starts_with('a') {
        let end = data.iter().position(|&b| b == 0).unwrap_or(data.len());
        String::from_utf8(data[..end].to_vec()).map_err(|_| "string is not UTF-8".into())
    } else {
        Err(format!("expected a string array, found dtype '{descr}'"))
    }
}

/// Interprets a numeric array of `n` values (any int or float dtype) as f64.
fn small_numbers(h: &Header, data: &[u8]) -> std::result::Result<Vec<f64>, String> {
    let Lit::Str(d) = &h.descr else {
        return Err("not a numeric array".into());
    };
    let ty = parse_type(d)?;
    let Some((kind, big)) = ty.num.filter(|_| ty.other.is_none()) else {
        return Err(format!("expected numbers, found dtype '{d}'"));
    };
    let f = Field {
        offset: 0,
        kind,
        big_endian: big,
    };
    if kind.is_float() {
        let mut v = Vec::new();
        gather_floats(data, ty.size, f, &mut v);
        Ok(v)
    } else {
        let mut v = Vec::new();
        gather_ints(data, ty.size, f, &mut v).map_err(|_| "value too large".to_string())?;
        Ok(v.into_iter().map(|i| i as f64).collect())
    }
}

/// The metadata an `.npz` written by us holds.
#[derive(Default)]
struct NpzMeta {
    size: Option<(usize, usize)>,
    cfa: Option<Cfa>,
    sensor_name: Option<String>,
    tool: Option<String>,
    theta_on: Option<f64>,
    theta_off: Option<f64>,
    params: Vec<(String, String)>,
}

/// Takes in metadata array `name` (header `h`, `data`, records of `item` bytes).
fn take_meta(meta: &mut NpzMeta, name: &str, h: &Header, data: &[u8], item: usize) -> std::result::Result<(), String> {
    let scalar = |h: &Header, data: &[u8]| -> std::result::Result<f64, String> {
        let v = small_numbers(h, data)?;
        match v.as_slice() {
            [x] if x.is_finite() => Ok(*x),
            _ => Err(format!("expected one finite number, found shape {:?}", h.shape)),
        }
    };
    match name {
        "sensor_size" => {
            let v = small_numbers(h, data)?;
            let ok = |x: f64| (1.0..=65_536.0).contains(&x) && x.fract() == 0.0;
            match v.as_slice() {
                [w, hh] if ok(*w) && ok(*hh) => meta.size = Some((*w as usize, *hh as usize)),
                _ => return Err(format!("expected [width, height] from 1 to 65536, found {v:?}")),
            }
        }
        "cfa" => meta.cfa = Some(Cfa::parse(&small_string(h, data)?).map_err(|e| e.to_string())?),
        "sensor_name" => meta.sensor_name = Some(small_string(h, data)?),
        "tool" => meta.tool = Some(small_string(h, data)?),
        "theta_on" => meta.theta_on = Some(scalar(h, data)?),
        "theta_off" => meta.theta_off = Some(scalar(h, data)?),
        "params" => {
            let Lit::Str(d) = &h.descr else {
                return Err("not a string array".into());
            };
            let rows = match h.shape.as_slice() {
                [n, 2] => *n as usize,
                _ => return Err(format!("expected shape (n, 2), found {:?}", h.shape)),
            };
            for r in 0..rows {
                let k = utf32_or_bytes(d, &data[2 * r * item..(2 * r + 1) * item])?;
                let v = utf32_or_bytes(d, &data[(2 * r + 1) * item..(2 * r + 2) * item])?;
                meta.params.push((k, v));
            }
        }
        _ => {}
    }
    Ok(())
}

/// Opens the event array of an `.npz` archive over `input`, with the metadata it holds.
pub fn open_npz(input: Input, opts: &SourceOptions) -> Result<Box<dyn EventSource>> {
    let Input { path, mut reader, len } = input;
    let entries = zip_entries(&mut reader, &path, len, &opts.limits)?;
    let mut meta = NpzMeta::default();
    let names = [
        "sensor_size",
        "cfa",
        "sensor_name",
        "tool",
        "theta_on",
        "theta_off",
        "params",
    ];
    for e in &entries {
        let Some(stem) = e.name.strip_suffix(".npy").filter(|s| names.contains(s)) else {
            continue;
        };
        let small = read_small(reader, e.clone(), &path, len, &opts.limits)?;
        reader = small.reader;
        take_meta(&mut meta, stem, &small.header, &small.data, small.item)
            .map_err(|p| Error::format(&path, &e.name, p))?;
    }
    // The event array: events.npy, else the first member holding one.
    let mut order: Vec<&ZipEntry> = entries.iter().filter(|e| e.name == NPZ_EVENTS).collect();
    order.extend(entries.iter().filter(|e| {
        e.name != NPZ_EVENTS && e.name.ends_with(".npy") && !names.iter().any(|n| e.name == format!("{n}.npy"))
    }));
    let mut chosen = None;
    let mut why = Vec::new();
    for e in order {
        let mut e = e.clone();
        locate(&mut reader, &path, len, &mut e)?;
        let name = e.name.clone();
        let size = e.size;
        let place = |o: u64| format!("{name} byte {o}");
        let mut m = Member::open(reader, e, &path)?;
        let layout = read_header(&mut m, size, &path, &place).and_then(|h| {
            check_events_header(&h, size - h.data_start)
                .map(|(l, n)| (l, n, h.data_start))
                .map_err(|p| Error::format(&path, place(0), p))
        });
        match layout {
            Ok(l) => {
                chosen = Some((m, l));
                break;
            }
            Err(err) if name == NPZ_EVENTS => return Err(err),
            Err(err) => {
                why.push(err.to_string());
                reader = m.into_inner();
            }
        }
    }
    let Some((member, (layout, count, data_start))) = chosen else {
        return Err(Error::format(
            &path,
            "byte 0",
            if why.is_empty() {
                format!("the archive holds no {NPZ_EVENTS} or other .npy array")
            } else {
                format!("no member holds an event array: {}", why.join("; "))
            },
        ));
    };
    let mut src = NpySource {
        format: Format::Npz,
        place: format!("{} ", member.entry.name),
        path,
        info: StreamInfo::mono(0, 0),
        body: Body::Member(member),
        decoder: Decoder {
            layout,
            ints: Vec::new(),
            floats: Vec::new(),
        },
        count,
        read: 0,
        fetched: 0,
        data_start,
        raw: Vec::new(),
        held: Reservation::empty(&opts.limits),
        raw_pos: 0,
        check: true,
    };
    let (w, h) = match (opts.sensor_size, meta.size) {
        (Some(s), _) | (None, Some(s)) => s,
        (None, None) => src.scan_geometry()?,
    };
    let mut info = StreamInfo::mono(w, h);
    let has_cfa = meta.cfa.is_some();
    if let Some(c) = meta.cfa {
        info.cfa = c;
    }
    info.sensor_name = meta.sensor_name.unwrap_or_default();
    info.tool = meta.tool.unwrap_or_default();
    info.theta_on = meta.theta_on.unwrap_or(0.0);
    info.theta_off = meta.theta_off.unwrap_or(0.0);
    info.params = meta.params;
    src.info = apply_overrides(info, opts, has_cfa);
    Ok(Box::new(src))
}
