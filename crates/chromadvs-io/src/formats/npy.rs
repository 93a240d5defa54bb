//! NumPy `.npy` structured event arrays and `.npz` archives: readers and writers.
//!
//! **Writing `.npy`**: a 1-D structured array with tonic 1.7's dtype, exactly
//! `[('x', '<i2'), ('y', '<i2'), ('t', '<i8'), ('p', '|b1')]` (13 bytes per event, packed, t in µs,
//! p True = ON), so `numpy.load` gives what tonic users expect. The header (format 1.0) is written first
//! with room for the largest shape and patched with the real event count at finish. `.npy` has no room
//! for metadata (numpy rejects extra header keys), so nothing but the events is recorded; x and y being
//! `int16`, sensors wider or taller than 32768 pixels cannot be written.
//!
//! **Reading `.npy`**: any 1-D structured dtype with fields for x, y, t and p: t may be called `t`, `ts`,
//! `timestamp`, `t_us` (µs, as are `m8[us]` and `M8[us]`; `m8`/`M8` in s, ms or ns are converted) or
//! `t_s` (seconds); p may be called `p`, `on`, `polarity` or `pol` (true / 1 = ON, false / 0 / -1 = OFF).
//! Field types may be any integer, bool or float (float coordinates must be whole numbers; float times
//! are rounded to the nearest µs), either byte order, in any field order with any padding or other
//! fields; versions 1.0 to 3.0. The header's shape is checked against the file's length before anything
//! else is read. Geometry: `SourceOptions::sensor_size`, else a first pass over the file for the largest
//! x and y (width = max x + 1, height = max y + 1; 1×1 without events), after which reading restarts.
//!
//! **`.npz`**: a zip archive (what `numpy.savez` writes) holding `events.npy` (the structured array above)
//! and small metadata arrays that `numpy.load` opens: `sensor_size` (`int64` `[width, height]`), `cfa`,
//! `sensor_name` and `tool` (0-d unicode strings), `theta_on` and `theta_off` (0-d `float64`, log units)
//! and `params` (`(n, 2)` unicode, key and value). The writer spools the event records to a temporary
//! file next to the output (removed on every path) and builds the zip at finish, so events never sit in
//! memory; `--compression deflate` deflates the members (as `numpy.savez_compressed`), the default
//! `none` stores them (as `numpy.savez`). The reader takes stored and deflated members, streaming
//! (nothing is inflated whole), with the inflated size bounded by the member's header values and its
//! CRC checked; it reads `events.npy`, else the first member holding an event array. Geometry:
//! options, else `sensor_size`, else a scan as for `.npy`.

use super::{
    apply_overrides, off_sensor, EventSink, EventSource, Format, Input, ReadSeek, SinkOptions, SourceOptions,
    StreamInfo,
};
use crate::error::{Error, Result};
use crate::event::EventBatch;
use crate::io::atomic::AtomicFile;
use crate::io::output::ScratchFile;
use crate::sensor::Cfa;
use std::fs::File;
use std::io::{BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

const MAGIC: &[u8; 6] = b"\x93NUMPY";
/// Largest `.npy` header accepted, bytes (numpy's own limit is 10 000 unless told otherwise).
const MAX_HEADER: u64 = 1 << 20;
/// Largest record accepted, bytes (a record is read whole; this bounds the read buffer).
const MAX_ITEMSIZE: usize = 1 << 16;
/// Bytes of records read or written at a time.
const CHUNK_BYTES: usize = 1 << 21;
/// Deepest nesting of the header literal accepted (bounds the parser's recursion).
const MAX_DEPTH: usize = 16;
/// The dtype we write: tonic 1.7's `events_struct`.
const EVENT_DESCR: &str = "[('x', '<i2'), ('y', '<i2'), ('t', '<i8'), ('p', '|b1')]";
/// Bytes per event in [`EVENT_DESCR`].
const RECORD: usize = 13;
/// Events encoded per write (13 × 2^17 bytes is more than the file buffer, so writes bypass it).
const WRITE_EVENTS: usize = 1 << 17;
/// Name of the event array inside an `.npz`.
const NPZ_EVENTS: &str = "events.npy";
/// Largest metadata member read into memory, bytes.
const MAX_META: u64 = 1 << 20;
/// Largest zip central directory accepted, bytes.
const MAX_CENTRAL_DIR: u64 = 1 << 24;
/// Deflate cannot expand more than about 1032:1; a member claiming more is lying.
const MAX_DEFLATE_RATIO: u64 = 1040;

// ---------------------------------------------------------------------------------------------------------
// The header literal: a Python dict, e.g. `{'descr': [('x', '<i2'), ...], 'fortran_order': False,
// 'shape': (3,), }`.

#[derive(Clone, Debug, PartialEq)]
enum Lit {
    Str(String),
    Int(i64),
    Bool(bool),
    None,
    Tuple(Vec<Lit>),
    List(Vec<Lit>),
    Dict(Vec<(Lit, Lit)>),
}

struct LitParser<'a> {
    s: &'a [u8],
    i: usize,
}

impl LitParser<'_> {
    fn ws(&mut self) {
        while self.i < self.s.len() && self.s[self.i].is_ascii_whitespace() {
            self.i += 1;
        }
    }

    fn peek(&mut self) -> Option<u8> {
        self.ws();
        self.s.get(self.i).copied()
    }

    fn string(&mut self, q: u8) -> std::result::Result<String, String> {
        self.i += 1;
        let mut out = Vec::new();
        loop {
            let Some(&c) = self.s.get(self.i) else {
                return Err("unterminated string".into());
            };
            self.i += 1;
            if c == q {
                break;
            }
            if c == b'\\' {
                let Some(&e) = self.s.get(self.i) else {
                    return Err("unterminated string".into());
                };
                self.i += 1;
                match e {
                    b'n' => out.push(b'\n'),
                    b't' => out.push(b'\t'),
                    b'0' => out.push(0),
                    other => out.push(other),
                }
            } else {
                out.push(c);
            }
        }
        String::from_utf8(out).map_err(|_| "string is not UTF-8".to_string())
    }

    /// Items up to `close`; the flag says whether a comma was seen (so `(x)` is not a tuple).
    fn items(&mut self, close: u8, depth: usize) -> std::result::Result<(Vec<Lit>, bool), String> {
        self.i += 1;
        let (mut v, mut comma) = (Vec::new(), false);
        loop {
            if self.peek() == Some(close) {
                self.i += 1;
                return Ok((v, comma));
            }
            v.push(self.value(depth + 1)?);
            match self.peek() {
                Some(b',') => {
                    self.i += 1;
                    comma = true;
                }
                Some(c) if c == close => {}
                _ => return Err(format!("expected ',' or '{}' at header byte {}", close as char, self.i)),
            }
        }
    }

    fn value(&mut self, depth: usize) -> std::result::Result<Lit, String> {
        if depth > MAX_DEPTH {
            return Err("header nests too deeply".into());
        }
        match self.peek() {
            None => Err("header ends early".into()),
            Some(q @ (b'\'' | b'"')) => Ok(Lit::Str(self.string(q)?)),
            Some(b'u') if matches!(self.s.get(self.i + 1), Some(b'\'' | b'"')) => {
                self.i += 1;
                let q = self.s[self.i];
                Ok(Lit::Str(self.string(q)?))
            }
            Some(b'(') => {
                let (mut v, comma) = self.items(b')', depth)?;
                if v.len() == 1 && !comma {
                    Ok(v.pop().expect("one item"))
                } else {
                    Ok(Lit::Tuple(v))
                }
            }
            Some(b'[') => Ok(Lit::List(self.items(b']', depth)?.0)),
            Some(b'{') => {
                self.i += 1;
                let mut v = Vec::new();
                loop {
                    if self.peek() == Some(b'}') {
                        self.i += 1;
                        return Ok(Lit::Dict(v));
                    }
                    let k = self.value(depth + 1)?;
                    if self.peek() != Some(b':') {
                        return Err(format!("expected ':' at header byte {}", self.i));
                    }
                    self.i += 1;
                    let val = self.value(depth + 1)?;
                    v.push((k, val));
                    match self.peek() {
                        Some(b',') => self.i += 1,
                        Some(b'}') => {}
                        _ => return Err(format!("expected ',' or '}}' at header byte {}", self.i)),
                    }
                }
            }
            Some(c) if c == b'-' || c.is_ascii_digit() => {
                let start = self.i;
                self.i += 1;
                while self.i < self.s.len() && self.s[self.i].is_ascii_digit() {
                    self.i += 1;
                }
                let text = std::str::from_utf8(&self.s[start..self.i]).unwrap_or("");
                // Python 2 era files may write long integers as `3L`.
                if self.s.get(self.i) == Some(&b'L') {
                    self.i += 1;
                }
                text.parse::<i64>()
                    .map(Lit::Int)
                    .map_err(|_| format!("bad integer `{text}` in header"))
            }
            Some(_) => {
                let rest = &self.s[self.i..];
                for (word, lit) in [
                    (&b"True"[..], Lit::Bool(true)),
                    (b"False", Lit::Bool(false)),
                    (b"None", Lit::None),
                ] {
                    if rest.starts_with(word) {
                        self.i += word.len();
                        return Ok(lit);
                    }
                }
                Err(format!("unexpected value at header byte {}", self.i))
            }
        }
    }
}

/// A parsed `.npy` header.
struct Header {
    /// Bytes from the start of the `.npy` data to the first record.
    data_start: u64,
    descr: Lit,
    shape: Vec<u64>,
}

/// Something that fills buffers from an `.npy` stream, with errors naming the place.
trait Fill {
    /// Fills `buf`; `off` is the offset of its first byte in the `.npy` data, for errors.
    fn fill_at(&mut self, buf: &mut [u8], off: u64) -> Result<()>;
}

/// A plain reader (an `.npy` file or bytes in memory) as a [`Fill`].
struct PlainFill<'a> {
    r: &'a mut dyn Read,
    path: &'a Path,
}

impl Fill for PlainFill<'_> {
    fn fill_at(&mut self, buf: &mut [u8], off: u64) -> Result<()> {
        self.r.read_exact(buf).map_err(|e| match e.kind() {
            std::io::ErrorKind::UnexpectedEof => Error::format(self.path, format!("byte {off}"), "file ends early"),
            _ => Error::io(self.path, e),
        })
    }
}

/// Reads an `.npy` header from `r`, which holds `avail` bytes. `place(offset)` names a byte for errors.
fn read_header(r: &mut dyn Fill, avail: u64, path: &Path, place: &dyn Fn(u64) -> String) -> Result<Header> {
    let bad = |off: u64, p: String| Error::format(path, place(off), p);
    let read = |r: &mut dyn Fill, buf: &mut [u8], off: u64| -> Result<()> { r.fill_at(buf, off) };
    if avail < 10 {
        return Err(bad(0, format!("{avail} bytes is too short for a .npy header")));
    }
    let mut pre = [0u8; 8];
    read(r, &mut pre, 0)?;
    if &pre[..6] != MAGIC {
        return Err(bad(0, "not a .npy array (bad magic bytes)".into()));
    }
    let (lb, utf8) = match (pre[6], pre[7]) {
        (1, 0) => (2usize, false),
        (2, 0) => (4, false),
        (3, 0) => (4, true),
        (a, b) => return Err(bad(6, format!("unsupported .npy format version {a}.{b}"))),
    };
    let mut l = [0u8; 4];
    read(r, &mut l[..lb], 8)?;
    let hlen = u32::from_le_bytes(l) as u64;
    let data_start = 8 + lb as u64 + hlen;
    if hlen > MAX_HEADER || data_start > avail {
        return Err(bad(
            8,
            format!("header length {hlen} does not fit in the {avail} bytes there are"),
        ));
    }
    let mut h = vec![0u8; hlen as usize];
    read(r, &mut h, 8 + lb as u64)?;
    // Versions 1 and 2 are latin-1, 3 is UTF-8.
    let h = if utf8 {
        h
    } else {
        h.iter().map(|&b| b as char).collect::<String>().into_bytes()
    };
    let hstart = 8 + lb as u64;
    let mut p = LitParser { s: &h, i: 0 };
    let dict = p.value(0).map_err(|e| bad(hstart, format!("bad header: {e}")))?;
    p.ws();
    if p.i != h.len() {
        return Err(bad(
            hstart + p.i as u64,
            "bad header: trailing bytes after the dict".into(),
        ));
    }
    let Lit::Dict(items) = dict else {
        return Err(bad(hstart, "bad header: not a dict".into()));
    };
    let (mut descr, mut fortran, mut shape) = (None, None, None);
    for (k, v) in items {
        match (k, v) {
            (Lit::Str(k), v) if k == "descr" => descr = Some(v),
            (Lit::Str(k), Lit::Bool(b)) if k == "fortran_order" => fortran = Some(b),
            (Lit::Str(k), Lit::Tuple(t)) if k == "shape" => {
                let mut dims = Vec::with_capacity(t.len());
                for d in t {
                    match d {
                        Lit::Int(n) if n >= 0 => dims.push(n as u64),
                        _ => return Err(bad(hstart, "bad header: shape holds a value that is not a size".into())),
                    }
                }
                shape = Some(dims);
            }
            (Lit::Str(k), _) => return Err(bad(hstart, format!("bad header: unexpected key or value for '{k}'"))),
            _ => return Err(bad(hstart, "bad header: a key is not a string".into())),
        }
    }
    let descr = descr.ok_or_else(|| bad(hstart, "header has no 'descr'".into()))?;
    let fortran = fortran.ok_or_else(|| bad(hstart, "header has no 'fortran_order'".into()))?;
    let shape = shape.ok_or_else(|| bad(hstart, "header has no 'shape'".into()))?;
    // For one dimension Fortran and C order are the same bytes; for more we read nothing anyway.
    if fortran && shape.len() > 1 {
        return Err(bad(hstart, "Fortran-order arrays are not supported".into()));
    }
    Ok(Header {
        data_start,
        descr,
        shape,
    })
}

// ---------------------------------------------------------------------------------------------------------
// dtypes

/// A numeric field type.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Kind {
    Bool,
    I8,
    I16,
    I32,
    I64,
    U8,
    U16,
    U32,
    U64,
    F32,
    F64,
}

impl Kind {
    fn is_float(self) -> bool {
        matches!(self, Kind::F32 | Kind::F64)
    }
}

/// One field of a record.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Field {
    offset: usize,
    kind: Kind,
    big_endian: bool,
}

/// tonic's layout, [`EVENT_DESCR`].
const TONIC_LAYOUT: Layout = Layout {
    itemsize: RECORD,
    x: Field {
        offset: 0,
        kind: Kind::I16,
        big_endian: false,
    },
    y: Field {
        offset: 2,
        kind: Kind::I16,
        big_endian: false,
    },
    t: Field {
        offset: 4,
        kind: Kind::I64,
        big_endian: false,
    },
    p: Field {
        offset: 12,
        kind: Kind::Bool,
        big_endian: false,
    },
    t_mul: 1,
    t_div: 1,
};

/// Where x, y, t and p lie in a record, and how to turn t into µs (`value × t_mul / t_div`).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Layout {
    itemsize: usize,
    x: Field,
    y: Field,
    t: Field,
    p: Field,
    t_mul: i64,
    t_div: i64,
}

/// A parsed type string such as `<i2`, `|b1`, `>f8`, `<m8[us]`, `<U5`.
struct TypeStr {
    size: usize,
    /// For numbers: their kind and byte order.
    num: Option<(Kind, bool)>,
    /// For `m8`/`M8`: µs per unit as (mul, div).
    time_unit: Option<(i64, i64)>,
    /// Anything else: what it is, for messages.
    other: Option<&'static str>,
}

fn parse_type(s: &str) -> std::result::Result<TypeStr, String> {
    let b = s.as_bytes();
    if s == "?" || s == "b1" {
        return Ok(TypeStr {
            size: 1,
            num: Some((Kind::Bool, false)),
            time_unit: None,
            other: None,
        });
    }
    let (order, rest) = match b.first() {
        Some(c @ (b'<' | b'>' | b'|' | b'=')) => (*c, &s[1..]),
        _ => (b'=', s),
    };
    let big = order == b'>';
    let mut chars = rest.chars();
    let kind = chars.next().ok_or_else(|| format!("bad type `{s}`"))?;
    let tail = chars.as_str();
    if kind == 'O' {
        return Err("object arrays cannot be read (they need pickle)".into());
    }
    let (digits, unit) = match tail.split_once('[') {
        Some((d, u)) => (d, Some(u.strip_suffix(']').ok_or_else(|| format!("bad type `{s}`"))?)),
        None => (tail, None),
    };
    let n: usize = if digits.is_empty() && kind == '?' {
        1
    } else {
        digits.parse().map_err(|_| format!("bad type `{s}`"))?
    };
    let num = |k: Kind| TypeStr {
        size: n,
        num: Some((k, big)),
        time_unit: None,
        other: None,
    };
    let other = |size: usize, what: &'static str| TypeStr {
        size,
        num: None,
        time_unit: None,
        other: Some(what),
    };
    Ok(match (kind, n) {
        ('b' | '?', 1) => num(Kind::Bool),
        ('i', 1) => num(Kind::I8),
        ('i', 2) => num(Kind::I16),
        ('i', 4) => num(Kind::I32),
        ('i', 8) => num(Kind::I64),
        ('u', 1) => num(Kind::U8),
        ('u', 2) => num(Kind::U16),
        ('u', 4) => num(Kind::U32),
        ('u', 8) => num(Kind::U64),
        ('f', 4) => num(Kind::F32),
        ('f', 8) => num(Kind::F64),
        ('m' | 'M', 8) => {
            let unit = match unit {
                Some("s") => Some((1_000_000, 1)),
                Some("ms") => Some((1_000, 1)),
                Some("us") | Some("μs") => Some((1, 1)),
                Some("ns") => Some((1, 1_000)),
                _ => None,
            };
            TypeStr {
                size: 8,
                num: Some((Kind::I64, big)),
                time_unit: unit,
                other: if unit.is_none() {
                    Some("a datetime or timedelta in a unit other than s, ms, us or ns")
                } else {
                    None
                },
            }
        }
        ('f', _) => other(n, "a float of an unsupported size"),
        ('i' | 'u', _) => other(n, "an integer of an unsupported size"),
        ('c', _) => other(n, "a complex number"),
        ('V', _) => other(n, "raw bytes"),
        ('S' | 'a', _) => other(n, "a byte string"),
        ('U', _) => other(
            n.checked_mul(4).ok_or_else(|| format!("bad type `{s}`"))?,
            "a unicode string",
        ),
        _ => return Err(format!("unsupported type `{s}`")),
    })
}

/// Bytes taken by a field's type (a type string, or a nested structured list), times its shape.
fn lit_size(ty: &Lit, shape: Option<&Lit>) -> std::result::Result<usize, String> {
    let base = match ty {
        Lit::Str(s) => parse_type(s)?.size,
        Lit::List(fields) => {
            let mut total = 0usize;
            for f in fields {
                let Lit::Tuple(parts) = f else {
                    return Err("a field of a nested dtype is not a tuple".into());
                };
                if parts.len() < 2 || parts.len() > 3 {
                    return Err("a field of a nested dtype is not (name, type[, shape])".into());
                }
                total = total
                    .checked_add(lit_size(&parts[1], parts.get(2))?)
                    .filter(|&t| t <= MAX_ITEMSIZE)
                    .ok_or("record too large")?;
            }
            total
        }
        _ => return Err("a field type is neither a type string nor a list".into()),
    };
    let mut n = base;
    match shape {
        None => {}
        Some(Lit::Int(d)) if *d >= 0 => n = n.checked_mul(*d as usize).ok_or("record too large")?,
        Some(Lit::Tuple(dims)) => {
            for d in dims {
                match d {
                    Lit::Int(d) if *d >= 0 => n = n.checked_mul(*d as usize).ok_or("record too large")?,
                    _ => return Err("bad subarray shape".into()),
                }
            }
        }
        Some(_) => return Err("bad subarray shape".into()),
    }
    if n > MAX_ITEMSIZE {
        return Err(format!("record larger than {MAX_ITEMSIZE} bytes"));
    }
    Ok(n)
}

/// Which of x, y, t, p a field name means, with t's unit as (mul, div) µs.
fn role(name: &str) -> Option<(usize, (i64, i64))> {
    match name {
        "x" => Some((0, (1, 1))),
        "y" => Some((1, (1, 1))),
        "t" | "ts" | "timestamp" | "timestamps" | "t_us" => Some((2, (1, 1))),
        "t_s" => Some((2, (1_000_000, 1))),
        "p" | "on" | "polarity" | "pol" => Some((3, (1, 1))),
        _ => None,
    }
}

/// The event layout described by `descr`, or a message saying why it is not an event array.
fn event_layout(descr: &Lit) -> std::result::Result<Layout, String> {
    let fields = match descr {
        Lit::List(f) => f,
        Lit::Str(s) => {
            return Err(format!(
                "the array has the plain dtype '{s}', not a structured dtype with fields x, y, t and p"
            ))
        }
        _ => return Err("the header's 'descr' is not a dtype".into()),
    };
    // For x, y, t, p: the field, its name and t's unit.
    type Found<'a> = Option<(Field, &'a str, (i64, i64))>;
    let mut found: [Found; 4] = [None; 4];
    let mut offset = 0usize;
    for f in fields {
        let Lit::Tuple(parts) = f else {
            return Err("a field of the dtype is not a tuple".into());
        };
        if parts.len() < 2 || parts.len() > 3 {
            return Err("a field of the dtype is not (name, type[, shape])".into());
        }
        let names: Vec<&str> = match &parts[0] {
            Lit::Str(n) => vec![n.as_str()],
            // (title, name)
            Lit::Tuple(tn) => tn
                .iter()
                .filter_map(|l| match l {
                    Lit::Str(s) => Some(s.as_str()),
                    _ => None,
                })
                .collect(),
            _ => return Err("a field name is not a string".into()),
        };
        let size = lit_size(&parts[1], parts.get(2))?;
        // The field's own name comes last in a (title, name) pair; prefer it over the title.
        if let Some((name, (k, unit))) = names.iter().rev().find_map(|n| role(n).map(|r| (*n, r))) {
            let label = ["x", "y", "t", "p"][k];
            if let Some((_, other, _)) = found[k] {
                return Err(format!("fields '{other}' and '{name}' both give {label}"));
            }
            let Lit::Str(ts) = &parts[1] else {
                return Err(format!("field '{name}' is a nested record, not a number"));
            };
            if parts.len() == 3 {
                return Err(format!("field '{name}' is a subarray, not a number"));
            }
            let ty = parse_type(ts)?;
            let (kind, big_endian) = match (ty.num, ty.other) {
                (Some(n), None) => n,
                (_, Some(what)) => return Err(format!("field '{name}' ('{ts}') is {what}, not a number")),
                (None, None) => return Err(format!("field '{name}' ('{ts}') is not a number")),
            };
            let unit = match ty.time_unit {
                Some(u) if k == 2 => u,
                Some(_) => return Err(format!("field '{name}' is a datetime, not a number")),
                None => unit,
            };
            found[k] = Some((
                Field {
                    offset,
                    kind,
                    big_endian,
                },
                name,
                unit,
            ));
        }
        offset = offset
            .checked_add(size)
            .filter(|&o| o <= MAX_ITEMSIZE)
            .ok_or_else(|| format!("record larger than {MAX_ITEMSIZE} bytes"))?;
    }
    let missing: Vec<&str> = ["x", "y", "t", "p"]
        .iter()
        .zip(found.iter())
        .filter(|(_, f)| f.is_none())
        .map(|(n, _)| *n)
        .collect();
    if !missing.is_empty() {
        return Err(format!(
            "the structured dtype has no field for {} (expected fields x, y, t and p)",
            missing.join(", ")
        ));
    }
    let get = |k: usize| found[k].expect("checked above");
    if offset == 0 {
        return Err("the dtype has no bytes".into());
    }
    let (t, _, (t_mul, t_div)) = get(2);
    Ok(Layout {
        itemsize: offset,
        x: get(0).0,
        y: get(1).0,
        t,
        p: get(3).0,
        t_mul,
        t_div,
    })
}

/// Checks that the records `header` describes fill `data_len` bytes exactly; returns the record size and
/// count.
fn check_data_len(header: &Header, data_len: u64) -> std::result::Result<(u64, u64), String> {
    let itemsize = match &header.descr {
        Lit::List(_) => lit_size(&header.descr, None)? as u64,
        Lit::Str(s) => parse_type(s)?.size as u64,
        _ => return Err("the header's 'descr' is not a dtype".into()),
    };
    let count = header
        .shape
        .iter()
        .try_fold(1u64, |a, &d| a.checked_mul(d))
        .ok_or_else(|| format!("shape {:?} is too large", header.shape))?;
    if count.checked_mul(itemsize) != Some(data_len) {
        return Err(format!(
            "shape {:?} of {itemsize}-byte records needs {} bytes of data but there are {data_len}",
            header.shape,
            count.saturating_mul(itemsize)
        ));
    }
    Ok((itemsize, count))
}

/// Checks that `header` is a 1-D event array whose records fill `data_len` bytes exactly (that first,
/// before anything else) and returns its layout and record count.
fn check_events_header(header: &Header, data_len: u64) -> std::result::Result<(Layout, u64), String> {
    let (_, count) = check_data_len(header, data_len)?;
    let layout = event_layout(&header.descr)?;
    if header.shape.len() != 1 {
        return Err(format!(
            "the event array has shape {:?}; expected one dimension",
            header.shape
        ));
    }
    Ok((layout, count))
}

// ---------------------------------------------------------------------------------------------------------
// Decoding records

/// Gathers the field at `off` of every `stride`-byte record in `raw` as `$t`, converted by `$conv`.
macro_rules! gather {
    ($raw:expr, $stride:expr, $off:expr, $out:expr, $t:ty, $big:expr, $conv:expr) => {{
        const N: usize = std::mem::size_of::<$t>();
        let off = $off;
        if $big {
            for rec in $raw.chunks_exact($stride) {
                let b: [u8; N] = rec[off..off + N].try_into().expect("field inside the record");
                $out.push($conv(<$t>::from_be_bytes(b)));
            }
        } else {
            for rec in $raw.chunks_exact($stride) {
                let b: [u8; N] = rec[off..off + N].try_into().expect("field inside the record");
                $out.push($conv(<$t>::from_le_bytes(b)));
            }
        }
    }};
}

/// An integer (or bool) field of every record as i64; `Err(i)` when record `i` holds a u64 above i64::MAX.
fn gather_ints(raw: &[u8], stride: usize, f: Field, out: &mut Vec<i64>) -> std::result::Result<(), usize> {
    out.clear();
    let (o, b) = (f.offset, f.big_endian);
    match f.kind {
        Kind::Bool => gather!(raw, stride, o, out, u8, b, |v: u8| (v != 0) as i64),
        Kind::I8 => gather!(raw, stride, o, out, i8, b, |v: i8| v as i64),
        Kind::I16 => gather!(raw, stride, o, out, i16, b, |v: i16| v as i64),
        Kind::I32 => gather!(raw, stride, o, out, i32, b, |v: i32| v as i64),
        Kind::I64 => gather!(raw, stride, o, out, i64, b, |v: i64| v),
        Kind::U8 => gather!(raw, stride, o, out, u8, b, |v: u8| v as i64),
        Kind::U16 => gather!(raw, stride, o, out, u16, b, |v: u16| v as i64),
        Kind::U32 => gather!(raw, stride, o, out, u32, b, |v: u32| v as i64),
        Kind::U64 => {
            for (k, rec) in raw.chunks_exact(stride).enumerate() {
                let bytes: [u8; 8] = rec[o..o + 8].try_into().expect("field inside the record");
                let v = if b {
                    u64::from_be_bytes(bytes)
                } else {
                    u64::from_le_bytes(bytes)
                };
                out.push(i64::try_from(v).map_err(|_| k)?);
            }
        }
        Kind::F32 | Kind::F64 => unreachable!("floats go through gather_floats"),
    }
    Ok(())
}

/// A float field of every record as f64.
fn gather_floats(raw: &[u8], stride: usize, f: Field, out: &mut Vec<f64>) {
    out.clear();
    let (o, b) = (f.offset, f.big_endian);
    match f.kind {
        Kind::F32 => gather!(raw, stride, o, out, f32, b, |v: f32| v as f64),
        Kind::F64 => gather!(raw, stride, o, out, f64, b, |v: f64| v),
        _ => unreachable!("integers go through gather_ints"),
    }
}

/// Record decoder with its scratch columns.
struct Decoder {
    layout: Layout,
    ints: Vec<i64>,
    floats: Vec<f64>,
}

/// A decoding problem at record `.0` of the chunk.
type RecordError = (usize, String);

impl Decoder {
    fn coords(&mut self, raw: &[u8], f: Field, name: &str, out: &mut Vec<u16>) -> std::result::Result<(), RecordError> {
        let stride = self.layout.itemsize;
        if f.kind.is_float() {
            gather_floats(raw, stride, f, &mut self.floats);
            for (i, &v) in self.floats.iter().enumerate() {
                if !((0.0..=65535.0).contains(&v) && v.fract() == 0.0) {
                    return Err((i, format!("{name} = {v} is not a pixel coordinate")));
                }
                out.push(v as u16);
            }
        } else {
            gather_ints(raw, stride, f, &mut self.ints).map_err(|i| (i, format!("{name} is larger than 65535")))?;
            for (i, &v) in self.ints.iter().enumerate() {
                if v as u64 > u16::MAX as u64 {
                    return Err((i, format!("{name} = {v} is not a pixel coordinate (0 to 65535)")));
                }
                out.push(v as u16);
            }
        }
        Ok(())
    }

    fn times(&mut self, raw: &[u8], out: &mut Vec<i64>) -> std::result::Result<(), RecordError> {
        let l = self.layout;
        if l.t.kind.is_float() {
            gather_floats(raw, l.itemsize, l.t, &mut self.floats);
            let scale = l.t_mul as f64 / l.t_div as f64;
            for (i, &v) in self.floats.iter().enumerate() {
                let us = (v * scale).round();
                // i64::MAX as f64 is 2^63, the first value out of range; NaN is in no range.
                let limit = i64::MAX as f64;
                if !(-limit..limit).contains(&us) {
                    return Err((i, format!("t = {v} is not a time in range")));
                }
                out.push(us as i64);
            }
        } else {
            gather_ints(raw, l.itemsize, l.t, &mut self.ints).map_err(|i| (i, "t is larger than 2^63".to_string()))?;
            if (l.t_mul, l.t_div) == (1, 1) {
                out.extend_from_slice(&self.ints);
            } else {
                for (i, &v) in self.ints.iter().enumerate() {
                    let us = if l.t_div == 1 {
                        v.checked_mul(l.t_mul)
                    } else {
                        // Nearest µs, ties away from zero.
                        let (q, r) = (v / l.t_div, v % l.t_div);
                        Some(if 2 * r.abs() >= l.t_div { q + r.signum() } else { q })
                    };
                    out.push(us.ok_or_else(|| (i, format!("t = {v} overflows 2^63 µs")))?);
                }
            }
        }
        Ok(())
    }

    fn polarities(&mut self, raw: &[u8], out: &mut Vec<bool>) -> std::result::Result<(), RecordError> {
        let l = self.layout;
        const BAD: &str = "is not a polarity (1 or true = ON, 0, -1 or false = OFF)";
        if l.p.kind.is_float() {
            gather_floats(raw, l.itemsize, l.p, &mut self.floats);
            for (i, &v) in self.floats.iter().enumerate() {
                out.push(match v {
                    1.0 => true,
                    0.0 | -1.0 => false,
                    _ => return Err((i, format!("p = {v} {BAD}"))),
                });
            }
        } else {
            gather_ints(raw, l.itemsize, l.p, &mut self.ints).map_err(|i| (i, format!("p {BAD}")))?;
            if l.p.kind == Kind::Bool {
                out.extend(self.ints.iter().map(|&v| v != 0));
            } else {
                for (i, &v) in self.ints.iter().enumerate() {
                    out.push(match v {
                        1 => true,
                        0 | -1 => false,
                        _ => return Err((i, format!("p = {v} {BAD}"))),
                    });
                }
            }
        }
        Ok(())
    }

    /// Appends the records in `raw` to `out`, in one fused pass when the layout is tonic's (what we write)
    /// and every record is plainly valid with x < `w`, y < `h`; false otherwise, with `out` unchanged.
    fn decode_tonic(&self, raw: &[u8], out: &mut EventBatch, w: u32, h: u32) -> bool {
        if self.layout != TONIC_LAYOUT {
            return false;
        }
        let n = raw.len() / RECORD;
        let base = out.len();
        out.t.resize(base + n, 0);
        out.x.resize(base + n, 0);
        out.y.resize(base + n, 0);
        out.p.resize(base + n, false);
        let mut ok = true;
        let cols = out.t[base..]
            .iter_mut()
            .zip(&mut out.x[base..])
            .zip(&mut out.y[base..])
            .zip(&mut out.p[base..]);
        for (rec, (((t, x), y), p)) in raw.chunks_exact(RECORD).zip(cols) {
            let xv = i16::from_le_bytes([rec[0], rec[1]]);
            let yv = i16::from_le_bytes([rec[2], rec[3]]);
            // A negative i16 becomes a huge u32, so one comparison checks both ends.
            ok &= ((xv as i32 as u32) < w) & ((yv as i32 as u32) < h) & (rec[12] <= 1);
            *x = xv as u16;
            *y = yv as u16;
            *t = i64::from_le_bytes(rec[4..12].try_into().expect("8 bytes"));
            *p = rec[12] != 0;
        }
        if !ok {
            out.t.truncate(base);
            out.x.truncate(base);
            out.y.truncate(base);
            out.p.truncate(base);
        }
        ok
    }

    /// Appends the records in `raw` to `out`, column by column, for any layout.
    fn decode(&mut self, raw: &[u8], out: &mut EventBatch) -> std::result::Result<(), RecordError> {
        let (x, y) = (self.layout.x, self.layout.y);
        self.coords(raw, x, "x", &mut out.x)?;
        self.coords(raw, y, "y", &mut out.y)?;
        self.times(raw, &mut out.t)?;
        self.polarities(raw, &mut out.p)
    }
}

// ---------------------------------------------------------------------------------------------------------
// Zip archives (.npz)

/// One member of a zip archive, from its central directory entry.
#[derive(Clone, Debug)]
struct ZipEntry {
    name: String,
    method: u16,
    crc: u32,
    compressed: u64,
    size: u64,
    local_offset: u64,
    /// Offset of its data, once the local header has been read.
    data_offset: u64,
}

fn le16(b: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([b[at], b[at + 1]])
}

fn le32(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(b[at..at + 4].try_into().expect("4 bytes"))
}

fn le64(b: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(b[at..at + 8].try_into().expect("8 bytes"))
}

fn read_at(r: &mut dyn ReadSeek, path: &Path, off: u64, buf: &mut [u8], what: &str) -> Result<()> {
    r.seek(SeekFrom::Start(off)).map_err(|e| Error::io(path, e))?;
    r.read_exact(buf).map_err(|e| match e.kind() {
        std::io::ErrorKind::UnexpectedEof => {
            Error::format(path, format!("byte {off}"), format!("file ends inside {what}"))
        }
        _ => Error::io(path, e),
    })
}

/// Reads the central directory of the zip archive in `r` (`len` bytes).
fn zip_entries(r: &mut dyn ReadSeek, path: &Path, len: u64) -> Result<Vec<ZipEntry>> {
    let bad = |off: u64, p: String| Error::format(path, format!("byte {off}"), p);
    // The end-of-central-directory record: 22 bytes plus a comment of up to 65535 at the end.
    if len < 22 {
        return Err(bad(0, format!("{len} bytes is too short for a zip archive (.npz)")));
    }
    let tail_len = len.min(22 + 65_535);
    let tail_start = len - tail_len;
    let mut tail = vec![0u8; tail_len as usize];
    read_at(r, path, tail_start, &mut tail, "the zip directory")?;
    let eocd = (0..=tail.len() - 22)
        .rev()
        .find(|&i| &tail[i..i + 4] == b"PK\x05\x06" && i + 22 + le16(&tail, i + 20) as usize <= tail.len())
        .ok_or_else(|| {
            bad(
                tail_start,
                "no zip end-of-central-directory record (not an .npz, or truncated)".into(),
            )
        })?;
    let e = &tail[eocd..eocd + 22];
    let eocd_off = tail_start + eocd as u64;
    let (mut entries, mut cd_size, mut cd_off) = (le16(e, 10) as u64, le32(e, 12) as u64, le32(e, 16) as u64);
    if le16(e, 4) != 0 || le16(e, 6) != 0 {
        return Err(bad(eocd_off, "multi-disk zip archives are not supported".into()));
    }
    if entries == 0xFFFF || cd_size == 0xFFFF_FFFF || cd_off == 0xFFFF_FFFF {
        // Zip64: a locator just before the record points at the zip64 end-of-central-directory record.
        if eocd_off < 20 {
            return Err(bad(eocd_off, "zip64 archive without a zip64 locator".into()));
        }
        let mut loc = [0u8; 20];
        read_at(r, path, eocd_off - 20, &mut loc, "the zip64 locator")?;
        if &loc[..4] != b"PK\x06\x07" {
            return Err(bad(eocd_off - 20, "zip64 archive without a zip64 locator".into()));
        }
        let z_off = le64(&loc, 8);
        if z_off.checked_add(56).is_none_or(|end| end > eocd_off) {
            return Err(bad(
                eocd_off - 12,
                format!("zip64 record offset {z_off} lies outside the file"),
            ));
        }
        let mut z = [0u8; 56];
        read_at(r, path, z_off, &mut z, "the zip64 record")?;
        if &z[..4] != b"PK\x06\x06" {
            return Err(bad(z_off, "bad zip64 end-of-central-directory signature".into()));
        }
        entries = le64(&z, 32);
        cd_size = le64(&z, 40);
        cd_off = le64(&z, 48);
    }
    if cd_size > MAX_CENTRAL_DIR || cd_off.checked_add(cd_size).is_none_or(|end| end > eocd_off) {
        return Err(bad(
            eocd_off,
            format!("central directory of {cd_size} bytes at {cd_off} does not fit in the file"),
        ));
    }
    if entries > cd_size / 46 {
        return Err(bad(
            eocd_off,
            format!("{entries} members cannot fit in a {cd_size}-byte central directory"),
        ));
    }
    let mut cd = vec![0u8; cd_size as usize];
    read_at(r, path, cd_off, &mut cd, "the central directory")?;
    let mut out = Vec::with_capacity(entries as usize);
    let mut i = 0usize;
    for _ in 0..entries {
        let here = cd_off + i as u64;
        if i + 46 > cd.len() || &cd[i..i + 4] != b"PK\x01\x02" {
            return Err(bad(here, "bad central directory entry".into()));
        }
        let c = &cd[i..];
        let flags = le16(c, 8);
        let method = le16(c, 10);
        let crc = le32(c, 16);
        let (mut compressed, mut size) = (le32(c, 20) as u64, le32(c, 24) as u64);
        let (nlen, xlen, clen) = (le16(c, 28) as usize, le16(c, 30) as usize, le16(c, 32) as usize);
        let mut local_offset = le32(c, 42) as u64;
        if 46 + nlen + xlen + clen > c.len() {
            return Err(bad(here, "central directory entry runs past the directory".into()));
        }
        let name = String::from_utf8_lossy(&c[46..46 + nlen]).into_owned();
        // Zip64 extra field: the 64-bit values of the fields that hold 0xFFFFFFFF, in this order.
        let mut x = &c[46 + nlen..46 + nlen + xlen];
        while x.len() >= 4 {
            let (id, n) = (le16(x, 0), le16(x, 2) as usize);
            if 4 + n > x.len() {
                return Err(bad(here, format!("member '{name}': extra field runs past its entry")));
            }
            if id == 1 {
                let mut v = &x[4..4 + n];
                for field in [&mut size, &mut compressed, &mut local_offset] {
                    if *field == 0xFFFF_FFFF {
                        if v.len() < 8 {
                            return Err(bad(here, format!("member '{name}': zip64 field too short")));
                        }
                        *field = le64(v, 0);
                        v = &v[8..];
                    }
                }
            }
            x = &x[4 + n..];
        }
        if flags & 1 != 0 {
            return Err(bad(here, format!("member '{name}' is encrypted")));
        }
        out.push(ZipEntry {
            name,
            method,
            crc,
            compressed,
            size,
            local_offset,
            data_offset: 0,
        });
        i += 46 + nlen + xlen + clen;
    }
    Ok(out)
}

/// Finds where `e`'s data starts (after its local header) and checks its sizes against the file.
fn locate(r: &mut dyn ReadSeek, path: &Path, len: u64, e: &mut ZipEntry) -> Result<()> {
    let bad = |off: u64, p: String| Error::format(path, format!("byte {off}"), p);
    if e.local_offset.checked_add(30).is_none_or(|end| end > len) {
        return Err(bad(
            e.local_offset,
            format!("member '{}' starts past the end of the file", e.name),
        ));
    }
    let mut h = [0u8; 30];
    read_at(r, path, e.local_offset, &mut h, "a zip local header")?;
    if &h[..4] != b"PK\x03\x04" {
        return Err(bad(
            e.local_offset,
            format!("member '{}': bad local header signature", e.name),
        ));
    }
    let data = e.local_offset + 30 + le16(&h, 26) as u64 + le16(&h, 28) as u64;
    if data.checked_add(e.compressed).is_none_or(|end| end > len) {
        return Err(bad(
            e.local_offset,
            format!(
                "member '{}': {} bytes of data at byte {data} run past the end of the {len}-byte file",
                e.name, e.compressed
            ),
        ));
    }
    match e.method {
        0 if e.compressed != e.size => {
            return Err(bad(
                e.local_offset,
                format!(
                    "stored member '{}' has {} bytes but says it holds {}",
                    e.name, e.compressed, e.size
                ),
            ))
        }
        0 => {}
        8 if e.size > e.compressed.saturating_mul(MAX_DEFLATE_RATIO).saturating_add(1024) => {
            return Err(bad(
                e.local_offset,
                format!(
                    "member '{}' claims {} bytes from {} deflated bytes, more than deflate can give",
                    e.name, e.size, e.compressed
                ),
            ))
        }
        8 => {}
        m => {
            return Err(bad(
                e.local_offset,
                format!(
                    "member '{}' uses compression method {m}; only stored and deflate are supported",
                    e.name
                ),
            ))
        }
    }
    e.data_offset = data;
    Ok(())
}

/// Reads one zip member's data in order, inflating if needed, never giving more than its declared size.
enum MemberStream {
    Stored(std::io::Take<Box<dyn ReadSeek>>),
    Deflated(flate2::read::DeflateDecoder<std::io::Take<Box<dyn ReadSeek>>>),
}

impl MemberStream {
    fn open(mut r: Box<dyn ReadSeek>, e: &ZipEntry, path: &Path) -> Result<MemberStream> {
        r.seek(SeekFrom::Start(e.data_offset))
            .map_err(|err| Error::io(path, err))?;
        let t = r.take(e.compressed);
        Ok(if e.method == 8 {
            MemberStream::Deflated(flate2::read::DeflateDecoder::new(t))
        } else {
            MemberStream::Stored(t)
        })
    }

    fn into_inner(self) -> Box<dyn ReadSeek> {
        match self {
            MemberStream::Stored(t) => t.into_inner(),
            MemberStream::Deflated(d) => d.into_inner().into_inner(),
        }
    }

    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        match self {
            MemberStream::Stored(t) => t.read(buf),
            MemberStream::Deflated(d) => d.read(buf),
        }
    }
}

/// A zip member as a `Read`: exactly its declared size, CRC checked at the end.
struct Member {
    stream: Option<MemberStream>,
    entry: ZipEntry,
    path: PathBuf,
    done: u64,
    crc: crc32fast::Hasher,
}

impl Member {
    fn open(r: Box<dyn ReadSeek>, entry: ZipEntry, path: &Path) -> Result<Member> {
        Ok(Member {
            stream: Some(MemberStream::open(r, &entry, path)?),
            entry,
            path: path.to_path_buf(),
            done: 0,
            crc: crc32fast::Hasher::new(),
        })
    }

    /// Back to the member's first byte.
    fn rewind(&mut self) -> Result<()> {
        let r = self.stream.take().expect("member stream present").into_inner();
        self.stream = Some(MemberStream::open(r, &self.entry, &self.path)?);
        self.done = 0;
        self.crc = crc32fast::Hasher::new();
        Ok(())
    }

    fn into_inner(mut self) -> Box<dyn ReadSeek> {
        self.stream.take().expect("member stream present").into_inner()
    }

    fn error(&self, problem: String) -> Error {
        Error::format(&self.path, format!("{} byte {}", self.entry.name, self.done), problem)
    }

    /// Fills `buf` from the member; errors if it ends early, and, on reaching its declared end, if it
    /// inflates to more or its CRC differs.
    fn fill(&mut self, buf: &mut [u8]) -> Result<()> {
        if self.done + buf.len() as u64 > self.entry.size {
            return Err(self.error(format!("reading past the member's {} bytes", self.entry.size)));
        }
        if buf.is_empty() {
            return Ok(());
        }
        let mut k = 0;
        while k < buf.len() {
            let n = match self.stream.as_mut().expect("member stream present").read(&mut buf[k..]) {
                Ok(n) => n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::InvalidData | std::io::ErrorKind::InvalidInput
                    ) =>
                {
                    return Err(self.error(format!("corrupt deflate data: {e}")))
                }
                Err(e) => return Err(Error::io(&self.path, e)),
            };
            if n == 0 {
                return Err(self.error(format!(
                    "member ends after {} of the {} bytes its header gives (truncated or corrupt)",
                    self.done, self.entry.size
                )));
            }
            self.crc.update(&buf[k..k + n]);
            k += n;
            self.done += n as u64;
        }
        if self.done == self.entry.size {
            self.finish()?;
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<()> {
        if self.entry.method == 8 {
            let mut one = [0u8; 1];
            let more = self
                .stream
                .as_mut()
                .expect("member stream present")
                .read(&mut one)
                .map_err(|e| self.error(format!("corrupt deflate data: {e}")))?;
            if more > 0 {
                return Err(self.error(format!(
                    "member inflates to more than the {} bytes its header gives",
                    self.entry.size
                )));
            }
        }
        let crc = std::mem::take(&mut self.crc).finalize();
        if crc != self.entry.crc {
            return Err(self.error(format!(
                "CRC-32 {crc:08x} differs from the {:08x} the archive records (corrupt member)",
                self.entry.crc
            )));
        }
        Ok(())
    }
}

impl Fill for Member {
    fn fill_at(&mut self, buf: &mut [u8], _off: u64) -> Result<()> {
        // The member counts its own offset.
        self.fill(buf)
    }
}

// ---------------------------------------------------------------------------------------------------------
// Sources

/// Where the records come from.
enum Body {
    /// An `.npy` file.
    Plain(Box<dyn ReadSeek>),
    /// A member of an `.npz`.
    Member(Member),
}

/// A `.npy` event array, or the event array of an `.npz`, being read.
pub struct NpySource {
    format: crate::formats::Format,
    path: PathBuf,
    info: StreamInfo,
    body: Body,
    decoder: Decoder,
    /// Records in the array, decoded so far, and read from the file so far.
    count: u64,
    read: u64,
    fetched: u64,
    /// Offset of the first record: in the file (`.npy`) or in the member (`.npz`).
    data_start: u64,
    /// `""` for `.npy`, `"events.npy "` for an `.npz` member, for error places.
    place: String,
    /// Records read but not yet decoded: `raw[raw_pos..]`.
    raw: Vec<u8>,
    raw_pos: usize,
    check: bool,
}

impl NpySource {
    fn record_place(&self, record: u64) -> String {
        format!(
            "{}byte {}",
            self.place,
            self.data_start + record * self.decoder.layout.itemsize as u64
        )
    }

    /// Reads the next chunk of records (about [`CHUNK_BYTES`], independent of the batch size, so reads are
    /// large) into `raw`.
    fn refill(&mut self) -> Result<()> {
        let size = self.decoder.layout.itemsize;
        let n = (self.count - self.fetched).min((CHUNK_BYTES / size).max(1) as u64) as usize;
        self.raw.resize(n * size, 0);
        self.raw_pos = 0;
        match &mut self.body {
            Body::Plain(r) => r.read_exact(&mut self.raw).map_err(|e| match e.kind() {
                std::io::ErrorKind::UnexpectedEof => Error::format(
                    &self.path,
                    format!("byte {}", self.data_start + self.fetched * size as u64),
                    "file ends inside the event records (truncated)",
                ),
                _ => Error::io(&self.path, e),
            })?,
            Body::Member(m) => m.fill(&mut self.raw)?,
        }
        self.fetched += n as u64;
        Ok(())
    }

    fn next(&mut self, out: &mut EventBatch, max: usize) -> Result<usize> {
        if self.read == self.count {
            return Ok(0);
        }
        if self.raw_pos == self.raw.len() {
            self.refill()?;
        }
        let size = self.decoder.layout.itemsize;
        let n = ((self.raw.len() - self.raw_pos) / size).min(max.max(1));
        let raw = &self.raw[self.raw_pos..self.raw_pos + n * size];
        let before = out.len();
        let (w, h) = if self.check {
            (self.info.width as u32, self.info.height as u32)
        } else {
            (1 << 16, 1 << 16)
        };
        if self.decoder.decode_tonic(raw, out, w, h) {
            self.raw_pos += n * size;
            self.read += n as u64;
            return Ok(n);
        }
        let result = self.decoder.decode(raw, out).map_err(|(i, p)| (i as u64, p));
        let result = result.and_then(|()| {
            if !self.check {
                return Ok(());
            }
            let (w, h) = (self.info.width, self.info.height);
            match (before..out.len()).find(|&i| out.x[i] as usize >= w || out.y[i] as usize >= h) {
                Some(i) => Err(((i - before) as u64, String::new())),
                None => Ok(()),
            }
        });
        if let Err((i, problem)) = result {
            let place = self.record_place(self.read + i);
            let err = if problem.is_empty() {
                let k = before + i as usize;
                off_sensor(&self.path, place, out.x[k] as u64, out.y[k] as u64, &self.info)
            } else {
                Error::format(&self.path, place, problem)
            };
            out.t.truncate(before);
            out.x.truncate(before);
            out.y.truncate(before);
            out.p.truncate(before);
            return Err(err);
        }
        self.raw_pos += n * size;
        self.read += n as u64;
        Ok(n)
    }

    /// Back to the first record.
    fn rewind(&mut self) -> Result<()> {
        match &mut self.body {
            Body::Plain(r) => {
                r.seek(SeekFrom::Start(self.data_start))
                    .map_err(|e| Error::io(&self.path, e))?;
            }
            Body::Member(m) => {
                m.rewind()?;
                let mut skip = vec![0u8; self.data_start as usize];
                m.fill(&mut skip)?;
            }
        }
        self.read = 0;
        self.fetched = 0;
        self.raw.clear();
        self.raw_pos = 0;
        Ok(())
    }

    /// Width and height from the largest x and y (1×1 without events), then back to the first record.
    fn scan_geometry(&mut self) -> Result<(usize, usize)> {
        self.check = false;
        let mut batch = EventBatch::with_capacity(1 << 16);
        let (mut mx, mut my, mut any) = (0u16, 0u16, false);
        loop {
            batch.clear();
            if self.next(&mut batch, 1 << 16)? == 0 {
                break;
            }
            any = true;
            mx = mx.max(batch.x.iter().copied().max().unwrap_or(0));
            my = my.max(batch.y.iter().copied().max().unwrap_or(0));
        }
        self.rewind()?;
        self.check = true;
        // Without events there is no largest pixel: the smallest sensor, 1×1.
        Ok(if any {
            (mx as usize + 1, my as usize + 1)
        } else {
            (1, 1)
        })
    }
}

impl EventSource for NpySource {
    fn format(&self) -> crate::formats::Format {
        self.format
    }

    fn info(&self) -> &StreamInfo {
        &self.info
    }

    fn read_batch(&mut self, out: &mut EventBatch, max: usize) -> Result<usize> {
        self.next(out, max)
    }
}

/// Opens an `.npy` structured event array over `input`.
pub fn open_npy(mut input: Input, opts: &SourceOptions) -> Result<Box<dyn EventSource>> {
    let path = input.path.clone();
    input.reader.seek(SeekFrom::Start(0)).map_err(|e| Error::io(&path, e))?;
    let mut fill = PlainFill {
        r: &mut input.reader,
        path: &path,
    };
    let header = read_header(&mut fill, input.len, &path, &|o| format!("byte {o}"))?;
    let (layout, count) =
        check_events_header(&header, input.len - header.data_start).map_err(|p| Error::format(&path, "byte 0", p))?;
    let mut src = NpySource {
        format: Format::Npy,
        path,
        info: StreamInfo::mono(0, 0),
        body: Body::Plain(input.reader),
        decoder: Decoder {
            layout,
            ints: Vec::new(),
            floats: Vec::new(),
        },
        count,
        read: 0,
        fetched: 0,
        data_start: header.data_start,
        place: String::new(),
        raw: Vec::new(),
        raw_pos: 0,
        check: true,
    };
    let (w, h) = match opts.sensor_size {
        Some(s) => s,
        None => src.scan_geometry()?,
    };
    let mut info = StreamInfo::mono(w, h);
    info.tool = String::new();
    src.info = apply_overrides(info, opts, false);
    Ok(Box::new(src))
}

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
fn read_small(mut reader: Box<dyn ReadSeek>, mut e: ZipEntry, path: &Path, len: u64) -> Result<Small> {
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
    let mut data = vec![0u8; (e.size - h.data_start) as usize];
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
    let entries = zip_entries(&mut reader, &path, len)?;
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
        let small = read_small(reader, e.clone(), &path, len)?;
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

// ---------------------------------------------------------------------------------------------------------
// Writers

/// A format 1.0 `.npy` header for `descr` and `shape` (Python literals), padded with spaces to exactly
/// `total` bytes, or to the next multiple of 64 when `total` is 0.
fn npy_header(descr: &str, shape: &str, total: usize) -> Vec<u8> {
    let mut dict = format!("{{'descr': {descr}, 'fortran_order': False, 'shape': {shape}, }}");
    let unpadded = MAGIC.len() + 2 + 2 + dict.len() + 1;
    let total = if total == 0 { unpadded.div_ceil(64) * 64 } else { total };
    debug_assert!(total >= unpadded && total - 10 <= u16::MAX as usize);
    dict.extend(std::iter::repeat_n(' ', total - unpadded));
    dict.push('\n');
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&[1, 0]);
    out.extend_from_slice(&(dict.len() as u16).to_le_bytes());
    out.extend_from_slice(dict.as_bytes());
    out
}

/// A whole small `.npy` file.
fn npy_bytes(descr: &str, shape: &str, data: &[u8]) -> Vec<u8> {
    let mut v = npy_header(&format!("'{descr}'"), shape, 0);
    v.extend_from_slice(data);
    v
}

/// A 0-d unicode string array.
fn npy_string(s: &str) -> Vec<u8> {
    let n = s.chars().count().max(1);
    let mut data: Vec<u8> = s.chars().flat_map(|c| (c as u32).to_le_bytes()).collect();
    data.resize(4 * n, 0);
    npy_bytes(&format!("<U{n}"), "()", &data)
}

/// Appends events as tonic records (x i16, y i16, t i64, p bool, little-endian, packed) to `buf`.
fn encode(batch: &EventBatch, range: std::ops::Range<usize>, buf: &mut Vec<u8>) {
    let start = buf.len();
    buf.resize(start + range.len() * RECORD, 0);
    let (t, x, y, p) = (
        &batch.t[range.clone()],
        &batch.x[range.clone()],
        &batch.y[range.clone()],
        &batch.p[range],
    );
    for (i, rec) in buf[start..].chunks_exact_mut(RECORD).enumerate() {
        rec[0..2].copy_from_slice(&x[i].to_le_bytes());
        rec[2..4].copy_from_slice(&y[i].to_le_bytes());
        rec[4..12].copy_from_slice(&t[i].to_le_bytes());
        rec[12] = p[i] as u8;
    }
}

/// Checks that tonic's int16 x and y can hold the batch.
fn check_int16(batch: &EventBatch, path: &Path) -> Result<()> {
    let mx = batch.x.iter().copied().max().unwrap_or(0);
    let my = batch.y.iter().copied().max().unwrap_or(0);
    if mx > i16::MAX as u16 || my > i16::MAX as u16 {
        return Err(Error::param(
            "event",
            format!(
                "{}: x = {mx} or y = {my} does not fit the int16 x and y of the .npy event dtype",
                path.display()
            ),
        ));
    }
    Ok(())
}

fn check_size(path: &Path, info: &StreamInfo) -> Result<()> {
    if info.width > 32_768 || info.height > 32_768 {
        return Err(Error::param(
            "sensor size",
            format!(
                "{}: {}x{} is too large for the .npy event dtype (int16 x and y hold at most 32768)",
                path.display(),
                info.width,
                info.height
            ),
        ));
    }
    Ok(())
}

/// Writes events as an `.npy` structured array.
pub struct NpySink {
    file: AtomicFile,
    path: PathBuf,
    buf: Vec<u8>,
    count: u64,
    header_len: usize,
}

/// Creates an `.npy` writer for `path` (through a temporary file).
pub fn create_npy(path: &Path, info: &StreamInfo, opts: &SinkOptions) -> Result<Box<dyn EventSink>> {
    if let Some(c) = opts.compression.as_deref().filter(|c| *c != "none") {
        return Err(Error::param(
            "--compression",
            format!("'{c}': .npy is uncompressed (use .npz with --compression deflate)"),
        ));
    }
    check_size(path, info)?;
    // Room for the largest count, patched at finish.
    let header_len = npy_header(EVENT_DESCR, &format!("({},)", u64::MAX), 0).len();
    let mut file = AtomicFile::create_seekable(path, &opts.outputs)?;
    file.write_all(&npy_header(EVENT_DESCR, "(0,)", header_len))
        .map_err(|e| Error::io(path, e))?;
    Ok(Box::new(NpySink {
        file,
        path: path.to_path_buf(),
        buf: Vec::with_capacity(WRITE_EVENTS * RECORD),
        count: 0,
        header_len,
    }))
}

impl EventSink for NpySink {
    fn write_batch(&mut self, batch: &EventBatch) -> Result<()> {
        check_int16(batch, &self.path)?;
        let mut i = 0;
        while i < batch.len() {
            let n = (batch.len() - i).min(WRITE_EVENTS);
            self.buf.clear();
            encode(batch, i..i + n, &mut self.buf);
            self.file.write_all(&self.buf).map_err(|e| Error::io(&self.path, e))?;
            i += n;
        }
        self.count += batch.len() as u64;
        Ok(())
    }

    fn finish(mut self: Box<Self>) -> Result<()> {
        let header = npy_header(EVENT_DESCR, &format!("({},)", self.count), self.header_len);
        let io = |e| Error::io(&self.path, e);
        self.file.seek(SeekFrom::Start(0)).map_err(io)?;
        self.file.write_all(&header).map_err(io)?;
        self.file.commit()
    }
}

/// The spooled event records: a scratch file beside the output (removed when dropped, whatever
/// happened, and on a signal).
struct Spool {
    path: PathBuf,
    file: Option<BufWriter<File>>,
    _scratch: ScratchFile,
}

/// Writes events and metadata as an `.npz` archive.
pub struct NpzSink {
    out: Option<AtomicFile>,
    path: PathBuf,
    spool: Spool,
    info: StreamInfo,
    deflate: bool,
    buf: Vec<u8>,
    count: u64,
}

/// Creates an `.npz` writer for `path` (through a temporary file, with the events spooled next to it).
/// `opts.compression`: `none` (default, stored like `numpy.savez`) or `deflate` (like
/// `numpy.savez_compressed`).
pub fn create_npz(path: &Path, info: &StreamInfo, opts: &SinkOptions) -> Result<Box<dyn EventSink>> {
    let deflate = match opts.compression.as_deref() {
        None | Some("none") | Some("stored") => false,
        Some("deflate") => true,
        Some(other) => {
            return Err(Error::param(
                "--compression",
                format!("'{other}' for .npz (choose none or deflate)"),
            ))
        }
    };
    check_size(path, info)?;
    let out = AtomicFile::create_seekable(path, &opts.outputs)?;
    // Read back at finish, so opened for both.
    let scratch = ScratchFile::create(path)?;
    let file = scratch.file.try_clone().map_err(|e| Error::io(scratch.path(), e))?;
    Ok(Box::new(NpzSink {
        out: Some(out),
        path: path.to_path_buf(),
        spool: Spool {
            path: scratch.path().to_path_buf(),
            file: Some(BufWriter::with_capacity(1 << 20, file)),
            _scratch: scratch,
        },
        info: info.clone(),
        deflate,
        buf: Vec::with_capacity(WRITE_EVENTS * RECORD),
        count: 0,
    }))
}

impl EventSink for NpzSink {
    fn write_batch(&mut self, batch: &EventBatch) -> Result<()> {
        check_int16(batch, &self.path)?;
        let f = self.spool.file.as_mut().expect("spool open until finish");
        let mut i = 0;
        while i < batch.len() {
            let n = (batch.len() - i).min(WRITE_EVENTS);
            self.buf.clear();
            encode(batch, i..i + n, &mut self.buf);
            f.write_all(&self.buf).map_err(|e| Error::io(&self.spool.path, e))?;
            i += n;
        }
        self.count += batch.len() as u64;
        Ok(())
    }

    fn finish(mut self: Box<Self>) -> Result<()> {
        let spool_path = self.spool.path.clone();
        let sio = |e| Error::io(&spool_path, e);
        let mut spool = self
            .spool
            .file
            .take()
            .expect("spool open until finish")
            .into_inner()
            .map_err(|e| e.into_error())
            .map_err(sio)?;
        spool.seek(SeekFrom::Start(0)).map_err(sio)?;
        let path = self.path.clone();
        let zerr = |e: zip::result::ZipError| match e {
            zip::result::ZipError::Io(e) => Error::io(&path, e),
            other => Error::io(&path, std::io::Error::other(other.to_string())),
        };
        let header = npy_header(EVENT_DESCR, &format!("({},)", self.count), 0);
        let size = header.len() as u64 + self.count * RECORD as u64;
        let method = if self.deflate {
            zip::CompressionMethod::Deflated
        } else {
            zip::CompressionMethod::Stored
        };
        let opts = zip::write::SimpleFileOptions::default()
            .compression_method(method)
            .large_file(size >= 0xFFFF_FFFF);
        let mut z = zip::ZipWriter::new(self.out.take().expect("output open until finish"));
        z.start_file(NPZ_EVENTS, opts).map_err(zerr)?;
        z.write_all(&header).map_err(|e| Error::io(&path, e))?;
        std::io::copy(&mut std::io::BufReader::with_capacity(1 << 20, spool), &mut z)
            .map_err(|e| Error::io(&path, e))?;
        let i = &self.info;
        let size_data: Vec<u8> = [i.width as i64, i.height as i64]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let n = i
            .params
            .iter()
            .flat_map(|(k, v)| [k, v])
            .map(|s| s.chars().count())
            .max()
            .unwrap_or(1)
            .max(1);
        let mut pdata = Vec::new();
        for s in i.params.iter().flat_map(|(k, v)| [k, v]) {
            let start = pdata.len();
            pdata.extend(s.chars().flat_map(|c| (c as u32).to_le_bytes()));
            pdata.resize(start + 4 * n, 0);
        }
        let members: Vec<(&str, Vec<u8>)> = vec![
            ("sensor_size.npy", npy_bytes("<i8", "(2,)", &size_data)),
            ("cfa.npy", npy_string(&i.cfa.to_string())),
            ("sensor_name.npy", npy_string(&i.sensor_name)),
            ("tool.npy", npy_string(&i.tool)),
            ("theta_on.npy", npy_bytes("<f8", "()", &i.theta_on.to_le_bytes())),
            ("theta_off.npy", npy_bytes("<f8", "()", &i.theta_off.to_le_bytes())),
            (
                "params.npy",
                npy_bytes(&format!("<U{n}"), &format!("({}, 2)", i.params.len()), &pdata),
            ),
        ];
        let small = zip::write::SimpleFileOptions::default().compression_method(method);
        for (name, bytes) in members {
            z.start_file(name, small).map_err(zerr)?;
            z.write_all(&bytes).map_err(|e| Error::io(&path, e))?;
        }
        let out = z.finish().map_err(zerr)?;
        out.commit()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formats::{open_input, read_all};
    use proptest::prelude::*;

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
            format: name.rsplit('.').next().map(String::from),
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
        let mut s = crate::formats::create_sink(path, opts, info)?;
        s.write_batch(b)?;
        s.finish()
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
        for (name, comp) in [("t.npy", None), ("t.npz", None), ("t.npz", Some("deflate".to_string()))] {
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
                compression: comp.map(String::from),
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
            let mut all = EventBatch::default();
            loop {
                let n = s.read_batch(&mut all, 7).unwrap();
                assert!(n <= 7);
                if n == 0 {
                    break;
                }
            }
            assert_eq!(all, b, "{name}");
        }
    }

    #[test]
    fn too_large_sensors_and_options_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("w.npy");
        assert!(create_npy(&p, &StreamInfo::mono(40_000, 10), &SinkOptions::default()).is_err());
        let zopts = SinkOptions {
            compression: Some("lz4".into()),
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
                    compression: (deflate && name.ends_with("npz")).then(|| "deflate".to_string()),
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
            let opts = SinkOptions { compression: npz.then(|| "deflate".to_string()), ..Default::default() };
            write(&p, &StreamInfo::mono(9, 4), &opts, &b).unwrap();
            let mut bytes = std::fs::read(&p).unwrap();
            let k = k % bytes.len();
            bytes[k] = v;
            let _ = read_bytes(if npz { "c.npz" } else { "c.npy" }, bytes, None);
        }
    }
}
