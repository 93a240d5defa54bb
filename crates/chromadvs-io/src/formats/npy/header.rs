//! The `.npy` header: the magic, version and length prefix, and the Python dict literal after it
//! (`{'descr': ..., 'fortran_order': False, 'shape': (3,), }`), parsed into a [`Header`] with every
//! length checked against the bytes there are before anything is allocated; and [`npy_header`], which
//! formats a version 1.0 header for the writers. Both the event readers here and chromadvs' float
//! arrays (frames, init files) read headers through [`read_npy_header`], so there is one parser.

use crate::error::{Error, ErrorKind, Result};
use std::io::Read;
use std::path::Path;

/// The six bytes every `.npy` file starts with.
pub(super) const MAGIC: &[u8; 6] = b"\x93NUMPY";
/// Largest `.npy` header accepted, bytes (numpy's own limit is 10 000 unless told otherwise).
const MAX_HEADER: u64 = 1 << 20;
/// Deepest nesting of the header literal accepted (bounds the parser's recursion).
const MAX_DEPTH: usize = 16;

// The header literal: a Python dict, e.g. `{'descr': [('x', '<i2'), ...], 'fortran_order': False,
// 'shape': (3,), }`.
/// A value of the header's Python literal.
#[derive(Clone, Debug, PartialEq)]
pub enum Lit {
    /// A string, `'<f4'` or `u'x'` (escapes resolved).
    Str(String),
    /// An integer (`3`, `-1`, Python 2's `3L`).
    Int(i64),
    /// `True` or `False`.
    Bool(bool),
    /// `None`.
    None,
    /// A tuple, `(3,)` or `('x', '<i2')`; a parenthesised value without a comma is that value.
    Tuple(Vec<Lit>),
    /// A list, such as a structured dtype's fields.
    List(Vec<Lit>),
    /// A dict, its items in file order.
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

    pub(super) fn string(&mut self, q: u8) -> std::result::Result<String, String> {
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

    pub(super) fn value(&mut self, depth: usize) -> std::result::Result<Lit, String> {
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
                text.parse::<i64>().map(Lit::Int).map_err(|e| match e.kind() {
                    std::num::IntErrorKind::PosOverflow | std::num::IntErrorKind::NegOverflow => {
                        format!("bad integer `{text}` in header: too large for 64 bits")
                    }
                    _ => format!("bad integer `{text}` in header"),
                })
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
#[derive(Clone, Debug, PartialEq)]
pub struct Header {
    /// Bytes from the start of the `.npy` data to the first record.
    pub data_start: u64,
    /// The dtype: a type string (`Lit::Str("<f4")`) or a structured list of fields.
    pub descr: Lit,
    /// `fortran_order`. Arrays of more than one dimension in Fortran order are refused when the header
    /// is read, so a caller sees `true` only for arrays where it makes no difference to the bytes.
    pub fortran_order: bool,
    /// The shape, one size per dimension (empty for a 0-d array).
    pub shape: Vec<u64>,
}

/// Something that fills buffers from an `.npy` stream, with errors naming the place.
pub(super) trait Fill {
    /// Fills `buf`; `off` is the offset of its first byte in the `.npy` data, for errors.
    fn fill_at(&mut self, buf: &mut [u8], off: u64) -> Result<()>;
}

/// A plain reader (an `.npy` file or bytes in memory) as a [`Fill`].
pub(super) struct PlainFill<'a> {
    pub(super) r: &'a mut dyn Read,
    pub(super) path: &'a Path,
}

impl Fill for PlainFill<'_> {
    fn fill_at(&mut self, buf: &mut [u8], off: u64) -> Result<()> {
        self.r.read_exact(buf).map_err(|e| match e.kind() {
            std::io::ErrorKind::UnexpectedEof => Error::truncated(self.path, format!("byte {off}"), "file ends early"),
            _ => Error::io(self.path, e),
        })
    }
}

/// Reads and checks the `.npy` header at the start of `r`, which holds `avail` bytes (the file's
/// length): magic, version (1.0, 2.0 or 3.0), a header length that fits in `avail` and at most 1 MiB,
/// and a dict literal with exactly `descr`, `fortran_order` and `shape`. Nothing is allocated before its
/// size has been checked. Errors are [`Error::Format`] naming `path` and the byte (`byte N`); `r` is left
/// at the first byte after the header ([`Header::data_start`]) when it returns `Ok`.
///
/// Checking `descr` and that the shape fits the data is the caller's (only it knows what it can read).
pub fn read_npy_header(r: &mut dyn Read, avail: u64, path: &Path) -> Result<Header> {
    read_header(&mut PlainFill { r, path }, avail, path, &|o| format!("byte {o}"))
}

/// Reads an `.npy` header from `r`, which holds `avail` bytes. `place(offset)` names a byte for errors.
pub(super) fn read_header(r: &mut dyn Fill, avail: u64, path: &Path, place: &dyn Fn(u64) -> String) -> Result<Header> {
    let bad = |off: u64, p: String| Error::format(path, place(off), p);
    let read = |r: &mut dyn Fill, buf: &mut [u8], off: u64| -> Result<()> { r.fill_at(buf, off) };
    if avail < 10 {
        return Err(bad(0, format!("{avail} bytes is too short for a .npy header")).with_kind(ErrorKind::Truncated));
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
        (a, b) => {
            return Err(bad(6, format!("unsupported .npy format version {a}.{b}")).with_kind(ErrorKind::Unsupported))
        }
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
        return Err(bad(
            hstart,
            "bad header: not a dict (it does not start with '{')".into(),
        ));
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
        return Err(bad(hstart, "Fortran-order arrays are not supported".into()).with_kind(ErrorKind::Unsupported));
    }
    Ok(Header {
        data_start,
        descr,
        fortran_order: fortran,
        shape,
    })
}

/// The format 1.0 `.npy` header (magic, version, length, dict, spaces, `\n`) for `descr` and `shape`,
/// given as Python literals (`"'<f4'"`, `"(2, 3)"`), C order, padded so the data starts at a multiple
/// of 64 bytes; `None` when the dict is longer than format 1.0's 16-bit length can say. The one
/// `.npy` header writer: the event sinks use it, and so do other `.npy` writers (`chromadvs::io::npy`).
pub fn npy_header_v1(descr: &str, shape: &str) -> Option<Vec<u8>> {
    let dict = "{'descr': , 'fortran_order': False, 'shape': , }".len() + descr.len() + shape.len();
    let unpadded = MAGIC.len() + 2 + 2 + dict + 1;
    (unpadded.div_ceil(64) * 64 - 10 <= u16::MAX as usize).then(|| npy_header(descr, shape, 0))
}

/// A format 1.0 `.npy` header for `descr` and `shape` (Python literals), padded with spaces to exactly
/// `total` bytes, or to the next multiple of 64 when `total` is 0.
pub(super) fn npy_header(descr: &str, shape: &str, total: usize) -> Vec<u8> {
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
