//! dtypes: a header's `descr` (a type string such as `<i2` or a structured list of fields) turned into
//! the [`Layout`] of x, y, t and p in a record, with the time unit; the check that the header's shape
//! fills the data exactly; and the dtype we write ([`EVENT_DESCR`], tonic's).

use super::header::{Header, Lit};

/// Largest record accepted, bytes (a record is read whole; this bounds the read buffer).
const MAX_ITEMSIZE: usize = 1 << 16;
/// The dtype we write: tonic 1.7's `events_struct`.
pub(super) const EVENT_DESCR: &str = "[('x', '<i2'), ('y', '<i2'), ('t', '<i8'), ('p', '|b1')]";
/// Bytes per event in [`EVENT_DESCR`].
pub(super) const RECORD: usize = 13;

/// A numeric field type.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Kind {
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
    pub(super) fn is_float(self) -> bool {
        matches!(self, Kind::F32 | Kind::F64)
    }
}

/// One field of a record.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Field {
    pub(super) offset: usize,
    pub(super) kind: Kind,
    pub(super) big_endian: bool,
}

/// tonic's layout, [`EVENT_DESCR`].
pub(super) const TONIC_LAYOUT: Layout = Layout {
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
pub(super) struct Layout {
    pub(super) itemsize: usize,
    pub(super) x: Field,
    pub(super) y: Field,
    pub(super) t: Field,
    pub(super) p: Field,
    pub(super) t_mul: i64,
    pub(super) t_div: i64,
}

/// A parsed type string such as `<i2`, `|b1`, `>f8`, `<m8[us]`, `<U5`.
pub(super) struct TypeStr {
    pub(super) size: usize,
    /// For numbers: their kind and byte order.
    pub(super) num: Option<(Kind, bool)>,
    /// For `m8`/`M8`: µs per unit as (mul, div).
    pub(super) time_unit: Option<(i64, i64)>,
    /// Anything else: what it is, for messages.
    pub(super) other: Option<&'static str>,
}

pub(super) fn parse_type(s: &str) -> std::result::Result<TypeStr, String> {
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

/// True when the records `header` describes need more than the `data_len` bytes there are: the file
/// was cut ([`check_data_len`] says how much is missing).
pub(super) fn is_short(header: &Header, data_len: u64) -> bool {
    let itemsize = match &header.descr {
        Lit::List(_) => lit_size(&header.descr, None).ok().map(|s| s as u64),
        Lit::Str(s) => parse_type(s).ok().map(|t| t.size as u64),
        _ => None,
    };
    let count = header.shape.iter().try_fold(1u64, |a, &d| a.checked_mul(d));
    matches!((itemsize, count), (Some(i), Some(c)) if c.checked_mul(i).is_some_and(|n| n > data_len))
}

/// Checks that the records `header` describes fill `data_len` bytes exactly; returns the record size and
/// count.
pub(super) fn check_data_len(header: &Header, data_len: u64) -> std::result::Result<(u64, u64), String> {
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
pub(super) fn check_events_header(header: &Header, data_len: u64) -> std::result::Result<(Layout, u64), String> {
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
