//! The low-level HDF5 reader: superblock (versions 0-3), object headers (versions 1 and 2, with
//! continuation blocks), the messages event files use (dataspace, datatype, layout, filter
//! pipeline, attribute, symbol table, link, link info, attribute info), groups (symbol-table groups with
//! their local heap and version-1 B-tree, compact link messages, dense links through the fractal heap)
//! and attribute values (integers, floats, fixed- and variable-length strings, the latter from the
//! global heap).
//!
//! Every address and size is checked against the file length before it is read, every count against a
//! fixed bound, and every walk (continuation blocks, B-tree levels, group depth) is bounded, so a
//! hostile file gives an [`Error::Format`] naming the byte offset and the problem. Checksums of the
//! version-2 structures are verified.

use super::checksum::lookup3;
use super::error::{Hdf5Error as Error, IoAt, Result};
use super::filters::Filter;
use crate::bytes::ByteCursor;
use crate::error::ErrorKind;
use crate::formats::{Input, ReadSeek};
use crate::limits::{Limits, Reservation};
use std::collections::HashSet;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

/// The undefined address (all bits set, whatever the size of offsets).
pub(crate) const UNDEF: u64 = u64::MAX;
/// The HDF5 file signature.
pub(crate) const SIGNATURE: &[u8; 8] = b"\x89HDF\r\n\x1a\n";
/// Largest metadata block (object header chunk, heap, B-tree node) read in one piece, bytes.
pub(crate) const MAX_META: u64 = 16 << 20;
/// Most object header continuation blocks followed for one object.
const MAX_HEADER_BLOCKS: usize = 512;
/// Most bytes of header messages read for one object.
const MAX_HEADER_BYTES: u64 = 16 << 20;
/// Most members listed for one group.
pub(crate) const MAX_MEMBERS: usize = 1 << 16;
/// Deepest B-tree accepted (levels).
pub(crate) const MAX_BTREE_DEPTH: u32 = 32;
/// Most B-tree / heap nodes visited in one walk.
const MAX_NODES: usize = 1 << 16;
/// Largest rank accepted.
const MAX_RANK: usize = 32;

/// A bounds-checked little-endian reader over one metadata block read from the file.
pub(crate) struct Cur<'a, 'p> {
    c: ByteCursor<'a>,
    /// File offset of `buf[0]`.
    at: u64,
    path: &'p Path,
    what: &'p str,
    so: usize,
    sl: usize,
}

impl<'a, 'p> Cur<'a, 'p> {
    /// A cursor over `buf`, which was read from file offset `at`; `what` names the structure in errors.
    pub(crate) fn new(buf: &'a [u8], at: u64, h5: &'p H5, what: &'p str) -> Cur<'a, 'p> {
        Cur {
            c: ByteCursor::new(buf),
            at,
            path: &h5.path,
            what,
            so: h5.so,
            sl: h5.sl,
        }
    }

    /// File offset of the next byte.
    pub(crate) fn offset(&self) -> u64 {
        self.at + self.c.pos() as u64
    }

    /// Bytes left.
    pub(crate) fn remaining(&self) -> usize {
        self.c.remaining()
    }

    /// Position within the block.
    pub(crate) fn pos(&self) -> usize {
        self.c.pos()
    }

    /// Moves to position `pos` within the block.
    pub(crate) fn seek(&mut self, pos: usize) -> Result<()> {
        self.c.seek(pos).ok_or_else(|| self.truncated())
    }

    /// An error at the current position.
    pub(crate) fn err(&self, problem: impl Into<String>) -> Error {
        Error::format(self.path, format!("byte {}", self.offset()), problem.into())
    }

    fn truncated(&self) -> Error {
        self.err(format!("{} is truncated", self.what))
            .with_kind(ErrorKind::Truncated)
    }

    /// The next `n` bytes.
    pub(crate) fn bytes(&mut self, n: usize) -> Result<&'a [u8]> {
        self.c.take(n).ok_or_else(|| self.truncated())
    }

    /// Skips `n` bytes.
    pub(crate) fn skip(&mut self, n: usize) -> Result<()> {
        self.bytes(n).map(|_| ())
    }

    /// An unsigned little-endian integer of `n` (0-8) bytes.
    pub(crate) fn uint(&mut self, n: usize) -> Result<u64> {
        self.c.uint(n).ok_or_else(|| self.truncated())
    }

    pub(crate) fn u8(&mut self) -> Result<u8> {
        Ok(self.bytes(1)?[0])
    }

    pub(crate) fn u16(&mut self) -> Result<u16> {
        Ok(self.uint(2)? as u16)
    }

    pub(crate) fn u32(&mut self) -> Result<u32> {
        Ok(self.uint(4)? as u32)
    }

    pub(crate) fn u64(&mut self) -> Result<u64> {
        self.uint(8)
    }

    /// A file address ("size of offsets" bytes); all bits set reads as [`UNDEF`].
    pub(crate) fn addr(&mut self) -> Result<u64> {
        let n = self.so;
        let v = self.uint(n)?;
        Ok(if n < 8 && v == (1u64 << (8 * n)) - 1 || v == u64::MAX {
            UNDEF
        } else {
            v
        })
    }

    /// A length ("size of lengths" bytes).
    pub(crate) fn length(&mut self) -> Result<u64> {
        let n = self.sl;
        self.uint(n)
    }

    /// Expects a 4-byte signature.
    pub(crate) fn signature(&mut self, sig: &[u8; 4]) -> Result<()> {
        let at = self.offset();
        let b = self.bytes(4)?;
        if b != sig {
            return Err(Error::format(
                self.path,
                format!("byte {at}"),
                format!(
                    "expected {} signature '{}', found {:?}",
                    self.what,
                    String::from_utf8_lossy(sig),
                    String::from_utf8_lossy(b)
                ),
            ));
        }
        Ok(())
    }
}

/// A datatype, as far as event files need it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) enum Datatype {
    /// Fixed-point integer (also enums and bitfields, through their base type).
    Int {
        size: usize,
        signed: bool,
        big_endian: bool,
    },
    /// IEEE float.
    Float { size: usize, big_endian: bool },
    /// Fixed-length string; `pad` 0 null-terminated, 1 null-padded, 2 space-padded.
    FixedString { size: usize, pad: u8 },
    /// Variable-length string (data in the global heap).
    VlenString,
    /// Anything else, with its class number and size.
    Other { class: u8, size: usize },
}

impl Datatype {
    /// Bytes per element.
    pub(crate) fn size(&self) -> usize {
        match *self {
            Datatype::Int { size, .. }
            | Datatype::Float { size, .. }
            | Datatype::FixedString { size, .. }
            | Datatype::Other { size, .. } => size,
            Datatype::VlenString => 16,
        }
    }

    /// A short description for messages, e.g. `uint16`.
    pub(crate) fn describe(&self) -> String {
        match *self {
            Datatype::Int {
                size,
                signed,
                big_endian,
            } => format!(
                "{}int{}{}",
                if signed { "" } else { "u" },
                size * 8,
                if big_endian { " (big-endian)" } else { "" }
            ),
            Datatype::Float { size, .. } => format!("float{}", size * 8),
            Datatype::FixedString { size, .. } => format!("string of {size} bytes"),
            Datatype::VlenString => "variable-length string".into(),
            Datatype::Other { class, .. } => format!(
                "{} type",
                match class {
                    2 => "time",
                    4 => "bitfield",
                    5 => "opaque",
                    6 => "compound",
                    7 => "reference",
                    9 => "variable-length sequence",
                    10 => "array",
                    _ => "unknown",
                }
            ),
        }
    }
}

/// A dataspace: scalar (no dims), simple, or null.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct Dataspace {
    /// Current dimensions (empty for a scalar).
    pub dims: Vec<u64>,
    /// True for a null dataspace (no elements).
    pub null: bool,
}

impl Dataspace {
    /// Number of elements (saturating).
    pub(crate) fn count(&self) -> u64 {
        if self.null {
            0
        } else {
            self.dims.iter().fold(1u64, |a, &d| a.saturating_mul(d))
        }
    }
}

/// How a chunked dataset indexes its chunks.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) enum ChunkIndex {
    /// Version-1 B-tree (layout versions 1-3).
    BTree1 { addr: u64 },
    /// One chunk holding the whole dataset; `filtered` gives its stored size and filter mask.
    Single { addr: u64, filtered: Option<(u64, u32)> },
    /// Unfiltered chunks stored contiguously in chunk order.
    Implicit { addr: u64 },
    /// Fixed array.
    FixedArray { addr: u64 },
    /// Extensible array.
    ExtArray { addr: u64 },
    /// Version-2 B-tree.
    BTree2 { addr: u64 },
}

/// Where a dataset's data lives.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) enum Layout {
    /// In the object header.
    Compact { data: Vec<u8> },
    /// One block (address undefined when nothing was written).
    Contiguous { addr: u64, size: u64 },
    /// Chunks of `dims` elements (one entry per dataspace dimension).
    Chunked {
        dims: Vec<u64>,
        index: ChunkIndex,
        partial_unfiltered: bool,
    },
}

/// An attribute value.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum Value {
    Int(Vec<i64>),
    UInt(Vec<u64>),
    Float(Vec<f64>),
    Str(Vec<String>),
    /// A type this reader does not decode (described).
    Unsupported(String),
}

impl Value {
    /// The single integer, if the value is one (floats with an integral value count).
    pub(crate) fn as_u64(&self) -> Option<u64> {
        match self {
            Value::UInt(v) if v.len() == 1 => Some(v[0]),
            Value::Int(v) if v.len() == 1 && v[0] >= 0 => Some(v[0] as u64),
            Value::Float(v) if v.len() == 1 && v[0] >= 0.0 && v[0].fract() == 0.0 && v[0] < 1e18 => Some(v[0] as u64),
            _ => None,
        }
    }

    /// The single signed integer, if the value is one.
    pub(crate) fn as_i64(&self) -> Option<i64> {
        match self {
            Value::Int(v) if v.len() == 1 => Some(v[0]),
            Value::UInt(v) if v.len() == 1 && v[0] <= i64::MAX as u64 => Some(v[0] as i64),
            _ => None,
        }
    }

    /// The single number as a float.
    pub(crate) fn as_f64(&self) -> Option<f64> {
        match self {
            Value::Float(v) if v.len() == 1 => Some(v[0]),
            Value::Int(v) if v.len() == 1 => Some(v[0] as f64),
            Value::UInt(v) if v.len() == 1 => Some(v[0] as f64),
            Value::Str(v) if v.len() == 1 => v[0].trim().parse().ok(),
            _ => None,
        }
    }

    /// The single string.
    pub(crate) fn as_str(&self) -> Option<&str> {
        match self {
            Value::Str(v) if v.len() == 1 => Some(&v[0]),
            _ => None,
        }
    }

    /// All strings.
    pub(crate) fn as_strings(&self) -> Option<&[String]> {
        match self {
            Value::Str(v) => Some(v),
            _ => None,
        }
    }
}

/// A named attribute.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Attr {
    pub name: String,
    pub value: Value,
}

/// A parsed object header: what a group or dataset says about itself.
#[derive(Clone, Debug, Default)]
pub(crate) struct Object {
    /// Address of the object header.
    pub addr: u64,
    pub space: Option<Dataspace>,
    pub dtype: Option<Datatype>,
    pub layout: Option<Layout>,
    pub filters: Vec<Filter>,
    pub attrs: Vec<Attr>,
    /// Dense attribute storage (fractal heap address, name index B-tree address).
    pub dense_attrs: Option<(u64, u64)>,
    /// Symbol table (B-tree address, local heap address).
    pub stab: Option<(u64, u64)>,
    /// Hard links stored as link messages: (name, object header address).
    pub links: Vec<(String, u64)>,
    /// Dense link storage (fractal heap address, name index B-tree address).
    pub dense_links: Option<(u64, u64)>,
}

impl Object {
    /// True when the object is a group.
    pub(crate) fn is_group(&self) -> bool {
        self.stab.is_some() || self.dense_links.is_some() || (self.layout.is_none() && self.dtype.is_none())
    }

    /// The attribute named `name`.
    pub(crate) fn attr(&self, name: &str) -> Option<&Value> {
        self.attrs.iter().find(|a| a.name == name).map(|a| &a.value)
    }
}

/// One raw header message.
struct Msg {
    mtype: u16,
    flags: u8,
    at: u64,
    data: Vec<u8>,
}

/// An open HDF5 file.
pub(crate) struct H5 {
    /// Name used in messages.
    pub path: PathBuf,
    rd: Box<dyn ReadSeek>,
    /// File length, bytes.
    pub len: u64,
    /// Size of offsets, bytes.
    pub so: usize,
    /// Size of lengths, bytes.
    pub sl: usize,
    /// Base address added to every address.
    base: u64,
    /// Root group object header address.
    pub root: u64,
    /// The last global heap collection read (address, bytes).
    gheap: Option<(u64, Vec<u8>)>,
    /// Position of the reader after the last successful read.
    cursor: Option<u64>,
    /// The run's memory budget, which the readers' buffers sized by the file are reserved from.
    pub limits: Limits,
    /// The largest metadata block read so far ([`H5::read_meta`]), held against `limits`.
    meta_held: Reservation,
}

impl H5 {
    /// Opens a file: finds and checks the superblock. Buffers sized by the file are reserved from
    /// `limits`.
    pub(crate) fn open(input: Input, limits: &Limits) -> Result<H5> {
        let mut h5 = H5 {
            limits: limits.clone(),
            meta_held: Reservation::empty(limits),
            path: input.path,
            rd: input.reader,
            len: input.len,
            so: 8,
            sl: 8,
            base: 0,
            root: UNDEF,
            gheap: None,
            cursor: None,
        };
        // The superblock sits at 0 or, after a user block, at 512, 1024, 2048, ...
        let mut at = 0u64;
        loop {
            if at + 8 > h5.len {
                return Err(h5.err(
                    0,
                    "not an HDF5 file (no superblock signature at byte 0, 512, 1024, ...)",
                ));
            }
            let mut sig = [0u8; 8];
            h5.read_abs(at, &mut sig)?;
            if &sig == SIGNATURE {
                break;
            }
            at = if at == 0 { 512 } else { at * 2 };
        }
        h5.superblock(at)?;
        Ok(h5)
    }

    /// A format error at file offset `at`.
    pub(crate) fn err(&self, at: u64, problem: impl Into<String>) -> Error {
        Error::format(&self.path, format!("byte {at}"), problem.into())
    }

    /// Reads `buf.len()` bytes at absolute file offset `at`, checking the file length first.
    fn read_abs(&mut self, at: u64, buf: &mut [u8]) -> Result<()> {
        let end = at.checked_add(buf.len() as u64);
        if end.is_none_or(|e| e > self.len) {
            return Err(self
                .err(
                    at,
                    format!(
                        "{} bytes needed here run past the end of the file ({} bytes)",
                        buf.len(),
                        self.len
                    ),
                )
                .with_kind(ErrorKind::Truncated));
        }
        // A seek empties the reader's buffer: skip it when reading on from where the last read ended
        // (our writer stores the chunks of all columns in the order they are read back).
        if self.cursor != Some(at) {
            self.rd.seek(SeekFrom::Start(at)).at(&self.path)?;
        }
        self.cursor = None;
        self.rd.read_exact(buf).at(&self.path)?;
        self.cursor = Some(at + buf.len() as u64);
        Ok(())
    }

    /// The absolute offset of address `addr`, checked to lie in the file.
    pub(crate) fn abs(&self, addr: u64, what: &str) -> Result<u64> {
        if addr == UNDEF {
            return Err(self.err(0, format!("{what} has an undefined address")));
        }
        match addr.checked_add(self.base) {
            Some(a) if a < self.len => Ok(a),
            _ => Err(self.err(
                0,
                format!("{what} at address {addr} lies outside the file ({} bytes)", self.len),
            )),
        }
    }

    /// Reads `len` bytes of metadata at address `addr` (at most [`MAX_META`]).
    pub(crate) fn read_meta(&mut self, addr: u64, len: u64, what: &str) -> Result<(u64, Vec<u8>)> {
        let at = self.abs(addr, what)?;
        if len > MAX_META {
            return Err(self.err(at, format!("{what} claims {len} bytes (more than {MAX_META})")));
        }
        let len = len.min(self.len - at);
        let path = &self.path;
        self.meta_held
            .grow_to(len, || format!("{}: byte {at}: {what} of {len} bytes", path.display()))?;
        let mut buf = vec![0u8; len as usize];
        self.read_abs(at, &mut buf)?;
        Ok((at, buf))
    }

    /// Reads exactly `buf.len()` bytes of data at address `addr`.
    pub(crate) fn read_data(&mut self, addr: u64, buf: &mut [u8], what: &str) -> Result<()> {
        let at = self.abs(addr, what)?;
        self.read_abs(at, buf)
    }

    fn superblock(&mut self, at: u64) -> Result<()> {
        let (_, buf) = {
            let n = (self.len - at).min(256);
            let mut b = vec![0u8; n as usize];
            self.read_abs(at, &mut b)?;
            (at, b)
        };
        if buf.len() < 16 {
            return Err(self.err(at, "superblock is truncated").with_kind(ErrorKind::Truncated));
        }
        let version = buf[8];
        let (so, sl) = match version {
            0 | 1 => (buf[13] as usize, buf[14] as usize),
            2 | 3 => (buf[9] as usize, buf[10] as usize),
            v => {
                return Err(self
                    .err(at + 8, format!("superblock version {v} is not supported (0-3 are)"))
                    .with_kind(ErrorKind::Unsupported))
            }
        };
        if !matches!(so, 2 | 4 | 8) || !matches!(sl, 2 | 4 | 8) {
            return Err(self
                .err(at + 13, format!("unsupported sizes of offsets/lengths ({so}/{sl})"))
                .with_kind(ErrorKind::Unsupported));
        }
        self.so = so;
        self.sl = sl;
        let path = self.path.clone();
        let sb_what = "superblock";
        let mut c = Cur {
            c: ByteCursor::new(&buf),
            at,
            path: &path,
            what: sb_what,
            so,
            sl,
        };
        let eof;
        if version <= 1 {
            c.skip(16)?; // signature, versions, sizes, reserved
            let leaf_k = c.u16()?;
            let internal_k = c.u16()?;
            if leaf_k == 0 || internal_k == 0 {
                return Err(c.err("superblock gives a B-tree K of 0"));
            }
            c.skip(4)?; // file consistency flags
            if version == 1 {
                c.skip(4)?; // indexed storage K, reserved
            }
            let base = c.addr()?;
            c.addr()?; // free-space info
            eof = c.addr()?;
            c.addr()?; // driver info
                       // Root group symbol table entry.
            c.addr()?; // link name offset
            self.root = c.addr()?;
            self.base = if base == UNDEF { 0 } else { base };
        } else {
            let need = 12 + 4 * so + 4;
            if buf.len() < need {
                return Err(self.err(at, "superblock is truncated").with_kind(ErrorKind::Truncated));
            }
            let stored = u32::from_le_bytes(buf[need - 4..need].try_into().expect("4 bytes"));
            if lookup3(&buf[..need - 4]) != stored {
                return Err(self.err(at, "superblock checksum mismatch (file corrupt)"));
            }
            c.skip(12)?;
            let base = c.addr()?;
            c.addr()?; // superblock extension
            eof = c.addr()?;
            self.root = c.addr()?;
            self.base = if base == UNDEF { 0 } else { base };
        }
        if self.base != at && self.base != 0 {
            return Err(self
                .err(at, format!("superblock base address {} is not supported", self.base))
                .with_kind(ErrorKind::Unsupported));
        }
        if eof != UNDEF && eof.saturating_add(self.base) > self.len {
            return Err(self
                .err(
                    at,
                    format!(
                        "file is truncated: the superblock says it ends at byte {}, but it has {} bytes",
                        eof.saturating_add(self.base),
                        self.len
                    ),
                )
                .with_kind(ErrorKind::Truncated));
        }
        if self.root == UNDEF {
            return Err(self.err(at, "superblock has no root group"));
        }
        Ok(())
    }

    /// Reads every header message of the object at `addr`, following continuation blocks.
    fn messages(&mut self, addr: u64) -> Result<Vec<Msg>> {
        let at = self.abs(addr, "object header")?;
        let mut first = [0u8; 4];
        let n = (self.len - at).min(4) as usize;
        self.read_abs(at, &mut first[..n])?;
        let mut msgs = Vec::new();
        // Blocks still to read: (address, length, offset of the first message, version-2 flags).
        let mut queue: Vec<(u64, u64, usize, Option<u8>)> = Vec::new();
        if &first == b"OHDR" {
            // Version 2: signature, version, flags, optional times and attribute phase values, chunk size.
            let (pat, pre) = self.read_meta(addr, 4 + 1 + 1 + 16 + 4 + 8, "object header")?;
            let mut c = Cur::new(&pre, pat, self, "object header");
            c.skip(4)?;
            let version = c.u8()?;
            if version != 2 {
                return Err(c
                    .err(format!("object header version {version} is not supported"))
                    .with_kind(ErrorKind::Unsupported));
            }
            let flags = c.u8()?;
            if flags & 0x20 != 0 {
                c.skip(16)?;
            }
            if flags & 0x10 != 0 {
                c.skip(4)?;
            }
            let size = c.uint(1 << (flags & 3))?;
            let start = c.pos();
            queue.push((
                addr,
                (start as u64).saturating_add(size).saturating_add(4),
                start,
                Some(flags),
            ));
        } else {
            let (pat, pre) = self.read_meta(addr, 16, "object header")?;
            let mut c = Cur::new(&pre, pat, self, "object header");
            let version = c.u8()?;
            if version != 1 {
                return Err(c
                    .err(format!(
                        "object header version {version} is not supported (1, or 2 with an 'OHDR' signature)"
                    ))
                    .with_kind(ErrorKind::Unsupported));
            }
            c.skip(1)?;
            c.u16()?; // number of messages (not trusted: the blocks are parsed to their ends)
            c.skip(4)?; // reference count
            let size = c.u32()? as u64;
            queue.push((addr + 16, size, 0, None));
        }
        let mut seen = HashSet::new();
        let mut total = 0u64;
        let mut first_block = true;
        let mut next = 0;
        // First in, first out: messages keep their order across continuation blocks.
        while next < queue.len() {
            let (baddr, len, start, v2) = queue[next];
            next += 1;
            if !seen.insert(baddr) {
                return Err(self.err(at, "object header continuation blocks form a cycle"));
            }
            if seen.len() > MAX_HEADER_BLOCKS {
                return Err(self.err(at, format!("object header has more than {MAX_HEADER_BLOCKS} blocks")));
            }
            total += len;
            if total > MAX_HEADER_BYTES {
                return Err(self.err(at, "object header is implausibly large"));
            }
            let (bat, buf) = self.read_meta(baddr, len, "object header")?;
            if (buf.len() as u64) < len || buf.len() < start {
                return Err(self
                    .err(bat, "object header runs past the end of the file")
                    .with_kind(ErrorKind::Truncated));
            }
            let body: &[u8] = match v2 {
                Some(_) => {
                    if buf.len() < start + 4 {
                        return Err(self
                            .err(bat, "object header block is truncated")
                            .with_kind(ErrorKind::Truncated));
                    }
                    let n = buf.len() - 4;
                    let stored = u32::from_le_bytes(buf[n..].try_into().expect("4 bytes"));
                    if lookup3(&buf[..n]) != stored {
                        return Err(self.err(bat, "object header checksum mismatch (file corrupt)"));
                    }
                    if !first_block && &buf[..4] != b"OCHK" {
                        return Err(self.err(bat, "expected object header continuation signature 'OCHK'"));
                    }
                    &buf[..n]
                }
                None => &buf,
            };
            first_block = false;
            let mut c = Cur::new(body, bat, self, "object header message");
            c.seek(start)?;
            let hdr = match v2 {
                Some(f) if f & 0x04 != 0 => 6,
                Some(_) => 4,
                None => 8,
            };
            while c.remaining() >= hdr {
                let (mtype, size, flags) = if v2.is_some() {
                    let t = c.u8()? as u16;
                    let s = c.u16()? as usize;
                    let f = c.u8()?;
                    if hdr == 6 {
                        c.skip(2)?; // creation order
                    }
                    (t, s, f)
                } else {
                    let t = c.u16()?;
                    let s = c.u16()? as usize;
                    let f = c.u8()?;
                    c.skip(3)?;
                    (t, s, f)
                };
                let mat = c.offset();
                let data = c.bytes(size)?.to_vec();
                if v2.is_none() {
                    // Version-1 messages are 8-byte aligned.
                    let pad = (8 - c.pos() % 8) % 8;
                    c.skip(pad.min(c.remaining()))?;
                }
                if mtype == 0x10 {
                    let (a, l) = self.continuation(&data, mat)?;
                    queue.push(match v2 {
                        Some(f) => (a, l, 4, Some(f)),
                        None => (a, l, 0, None),
                    });
                    continue;
                }
                msgs.push(Msg {
                    mtype,
                    flags,
                    at: mat,
                    data,
                });
            }
        }
        Ok(msgs)
    }

    fn continuation(&self, data: &[u8], at: u64) -> Result<(u64, u64)> {
        let mut c = Cur::new(data, at, self, "continuation message");
        let a = c.addr()?;
        let l = c.length()?;
        if a == UNDEF || l == 0 || l > MAX_META {
            return Err(self.err(at, format!("bad object header continuation (address {a}, length {l})")));
        }
        Ok((a, l))
    }

    /// Reads and parses the object header at `addr`.
    pub(crate) fn object(&mut self, addr: u64) -> Result<Object> {
        let msgs = self.messages(addr)?;
        let mut o = Object {
            addr,
            ..Object::default()
        };
        for m in &msgs {
            // A shared message points at the object header that holds the real one (a committed
            // datatype, typically); that one must not be shared again, so this cannot recurse.
            let shared;
            let data: &[u8] = if m.flags & 0x02 != 0 && matches!(m.mtype, 0x01 | 0x03 | 0x0B) {
                shared = self.resolve_shared(m)?;
                &shared
            } else {
                &m.data
            };
            match m.mtype {
                0x01 => o.space = Some(self.dataspace(data, m.at)?),
                0x03 => o.dtype = Some(self.datatype(data, m.at, 0)?.0),
                0x08 => o.layout = Some(self.layout(data, m.at)?),
                0x0B => o.filters = self.filter_pipeline(data, m.at)?,
                0x0C => {
                    if let Some(a) = self.attribute(data, m.at)? {
                        o.attrs.push(a);
                    }
                }
                0x11 => {
                    let mut c = Cur::new(data, m.at, self, "symbol table message");
                    o.stab = Some((c.addr()?, c.addr()?));
                }
                0x06 => {
                    if let Some(l) = self.link(data, m.at)? {
                        o.links.push(l);
                    }
                }
                0x02 => {
                    let mut c = Cur::new(data, m.at, self, "link info message");
                    c.u8()?;
                    let flags = c.u8()?;
                    if flags & 1 != 0 {
                        c.skip(8)?;
                    }
                    let heap = c.addr()?;
                    let names = c.addr()?;
                    if heap != UNDEF {
                        o.dense_links = Some((heap, names));
                    }
                }
                0x15 => {
                    let mut c = Cur::new(data, m.at, self, "attribute info message");
                    c.u8()?;
                    let flags = c.u8()?;
                    if flags & 1 != 0 {
                        c.skip(2)?;
                    }
                    let heap = c.addr()?;
                    let names = c.addr()?;
                    if heap != UNDEF {
                        o.dense_attrs = Some((heap, names));
                    }
                }
                _ => {}
            }
        }
        if let Some((heap, names)) = o.dense_attrs {
            let mut dense = super::fheap::dense_attributes(self, heap, names)?;
            o.attrs.append(&mut dense);
        }
        Ok(o)
    }

    fn resolve_shared(&mut self, m: &Msg) -> Result<Vec<u8>> {
        let mut c = Cur::new(&m.data, m.at, self, "shared message");
        let version = c.u8()?;
        let kind = c.u8()?;
        let addr = match version {
            1 => {
                c.skip(6)?;
                c.addr()?
            }
            2 => c.addr()?,
            3 if kind == 2 => c.addr()?,
            3 => {
                return Err(self
                    .err(
                        m.at,
                        "message shared through the file's shared-message table is not supported",
                    )
                    .with_kind(ErrorKind::Unsupported))
            }
            v => {
                return Err(self
                    .err(m.at, format!("shared message version {v} is not supported"))
                    .with_kind(ErrorKind::Unsupported))
            }
        };
        let msgs = self.messages(addr)?;
        msgs.into_iter()
            .find(|x| x.mtype == m.mtype && x.flags & 0x02 == 0)
            .map(|x| x.data)
            .ok_or_else(|| self.err(m.at, "shared message's target object lacks the message"))
    }

    fn dataspace(&self, data: &[u8], at: u64) -> Result<Dataspace> {
        let mut c = Cur::new(data, at, self, "dataspace message");
        let version = c.u8()?;
        let rank = c.u8()? as usize;
        c.u8()?; // flags
        let mut null = false;
        match version {
            1 => c.skip(5)?,
            2 => {
                let t = c.u8()?;
                null = t == 2;
            }
            v => {
                return Err(c
                    .err(format!("dataspace message version {v} is not supported"))
                    .with_kind(ErrorKind::Unsupported))
            }
        }
        if rank > MAX_RANK {
            return Err(c.err(format!("dataspace rank {rank} exceeds {MAX_RANK}")));
        }
        let mut dims = Vec::with_capacity(rank);
        for _ in 0..rank {
            dims.push(c.length()?);
        }
        // Maximum dimensions (flags bit 0) follow; reading does not need them.
        Ok(Dataspace { dims, null })
    }

    /// Parses a datatype message; returns it and the bytes it used.
    fn datatype(&self, data: &[u8], at: u64, depth: u32) -> Result<(Datatype, usize)> {
        if depth > 4 {
            return Err(self.err(at, "datatype nests too deeply"));
        }
        let mut c = Cur::new(data, at, self, "datatype message");
        let b0 = c.u8()?;
        let class = b0 & 0x0f;
        let bf = c.bytes(3)?;
        let bf0 = bf[0];
        let size = c.u32()? as usize;
        if size == 0 || size > 1 << 20 {
            return Err(c.err(format!("datatype size {size} is not plausible")));
        }
        let dt = match class {
            0 | 4 => {
                c.skip(4)?; // bit offset, precision
                Datatype::Int {
                    size,
                    signed: class == 0 && bf0 & 0x08 != 0,
                    big_endian: bf0 & 0x01 != 0,
                }
            }
            1 => {
                c.skip(12)?;
                if bf0 & 0x40 != 0 {
                    return Err(c
                        .err("VAX-order floats are not supported")
                        .with_kind(ErrorKind::Unsupported));
                }
                Datatype::Float {
                    size,
                    big_endian: bf0 & 0x01 != 0,
                }
            }
            3 => Datatype::FixedString { size, pad: bf0 & 0x0f },
            8 => {
                // Enumeration (h5py's booleans): decode as its base integer type.
                let (base, used) = self.datatype(&data[c.pos()..], c.offset(), depth + 1)?;
                c.skip(used)?;
                match base {
                    Datatype::Int { .. } => base,
                    _ => Datatype::Other { class, size },
                }
            }
            9 => {
                let (_base, used) = self.datatype(&data[c.pos()..], c.offset(), depth + 1)?;
                c.skip(used)?;
                if bf0 & 0x0f == 1 {
                    Datatype::VlenString
                } else {
                    Datatype::Other { class, size }
                }
            }
            _ => Datatype::Other { class, size },
        };
        Ok((dt, c.pos()))
    }

    fn layout(&self, data: &[u8], at: u64) -> Result<Layout> {
        let mut c = Cur::new(data, at, self, "data layout message");
        let version = c.u8()?;
        match version {
            1 | 2 => {
                let ndims = c.u8()? as usize;
                let class = c.u8()?;
                c.skip(5)?;
                if ndims == 0 || ndims > MAX_RANK + 1 {
                    return Err(c.err(format!("layout dimensionality {ndims} is not plausible")));
                }
                let addr = if class != 0 { c.addr()? } else { UNDEF };
                let mut dims = Vec::with_capacity(ndims);
                for _ in 0..ndims {
                    dims.push(c.u32()? as u64);
                }
                match class {
                    0 => {
                        let n = c.u32()? as usize;
                        Ok(Layout::Compact {
                            data: c.bytes(n)?.to_vec(),
                        })
                    }
                    1 => {
                        let size = dims.iter().fold(1u64, |a, &d| a.saturating_mul(d));
                        Ok(Layout::Contiguous { addr, size })
                    }
                    2 => {
                        dims.pop(); // the element size
                        Ok(Layout::Chunked {
                            dims,
                            index: ChunkIndex::BTree1 { addr },
                            partial_unfiltered: false,
                        })
                    }
                    k => Err(c
                        .err(format!("layout class {k} is not supported"))
                        .with_kind(ErrorKind::Unsupported)),
                }
            }
            // Version 5 (HDF5 2.0) has version 4's layout; only the width of filtered chunk sizes in the
            // chunk index changes, and the index header gives that width.
            3..=5 => {
                let class = c.u8()?;
                match class {
                    0 => {
                        let n = c.u16()? as usize;
                        Ok(Layout::Compact {
                            data: c.bytes(n)?.to_vec(),
                        })
                    }
                    1 => Ok(Layout::Contiguous {
                        addr: c.addr()?,
                        size: c.length()?,
                    }),
                    2 if version == 3 => {
                        let ndims = c.u8()? as usize;
                        if !(2..=MAX_RANK + 1).contains(&ndims) {
                            return Err(c.err(format!("chunk dimensionality {ndims} is not plausible")));
                        }
                        let addr = c.addr()?;
                        let mut dims = Vec::with_capacity(ndims);
                        for _ in 0..ndims {
                            dims.push(c.u32()? as u64);
                        }
                        dims.pop();
                        Ok(Layout::Chunked {
                            dims,
                            index: ChunkIndex::BTree1 { addr },
                            partial_unfiltered: false,
                        })
                    }
                    2 => {
                        let flags = c.u8()?;
                        let ndims = c.u8()? as usize;
                        let enc = c.u8()? as usize;
                        if !(2..=MAX_RANK + 1).contains(&ndims) || !(1..=8).contains(&enc) {
                            return Err(c.err("chunked layout message has implausible dimensions"));
                        }
                        let mut dims = Vec::with_capacity(ndims);
                        for _ in 0..ndims {
                            dims.push(c.uint(enc)?);
                        }
                        dims.pop();
                        let itype = c.u8()?;
                        let index = match itype {
                            1 => {
                                let filtered = if flags & 0x02 != 0 {
                                    let size = c.length()?;
                                    let mask = c.u32()?;
                                    Some((size, mask))
                                } else {
                                    None
                                };
                                ChunkIndex::Single {
                                    addr: c.addr()?,
                                    filtered,
                                }
                            }
                            2 => ChunkIndex::Implicit { addr: c.addr()? },
                            3 => {
                                c.skip(1)?;
                                ChunkIndex::FixedArray { addr: c.addr()? }
                            }
                            4 => {
                                c.skip(5)?;
                                ChunkIndex::ExtArray { addr: c.addr()? }
                            }
                            5 => {
                                c.skip(6)?;
                                ChunkIndex::BTree2 { addr: c.addr()? }
                            }
                            t => {
                                return Err(c
                                    .err(format!("chunk index type {t} is not supported"))
                                    .with_kind(ErrorKind::Unsupported))
                            }
                        };
                        Ok(Layout::Chunked {
                            dims,
                            index,
                            partial_unfiltered: flags & 0x01 != 0,
                        })
                    }
                    3 => Err(c
                        .err("virtual datasets are not supported")
                        .with_kind(ErrorKind::Unsupported)),
                    k => Err(c
                        .err(format!("layout class {k} is not supported"))
                        .with_kind(ErrorKind::Unsupported)),
                }
            }
            v => Err(c
                .err(format!("data layout message version {v} is not supported"))
                .with_kind(ErrorKind::Unsupported)),
        }
    }

    fn filter_pipeline(&self, data: &[u8], at: u64) -> Result<Vec<Filter>> {
        let mut c = Cur::new(data, at, self, "filter pipeline message");
        let version = c.u8()?;
        let n = c.u8()? as usize;
        if n > 32 {
            return Err(c.err(format!("filter pipeline lists {n} filters (at most 32)")));
        }
        match version {
            1 => c.skip(6)?,
            2 => {}
            v => {
                return Err(c
                    .err(format!("filter pipeline message version {v} is not supported"))
                    .with_kind(ErrorKind::Unsupported))
            }
        }
        let mut out = Vec::with_capacity(n);
        for _ in 0..n {
            let id = c.u16()?;
            let name_len = if version == 1 || id >= 256 {
                c.u16()? as usize
            } else {
                0
            };
            let flags = c.u16()?;
            let ncd = c.u16()? as usize;
            let name = if name_len > 0 {
                let b = c.bytes(name_len)?;
                let end = b.iter().position(|&x| x == 0).unwrap_or(b.len());
                String::from_utf8_lossy(&b[..end]).into_owned()
            } else {
                String::new()
            };
            let mut cd = Vec::with_capacity(ncd.min(256));
            for _ in 0..ncd {
                cd.push(c.u32()?);
            }
            if version == 1 && ncd % 2 == 1 {
                c.skip(4)?;
            }
            out.push(Filter { id, flags, name, cd });
        }
        Ok(out)
    }

    /// Parses an attribute message (`None` for attributes whose type or space is shared); also used for
    /// the messages of dense attribute storage.
    pub(crate) fn attribute(&mut self, data: &[u8], at: u64) -> Result<Option<Attr>> {
        let mut c = Cur::new(data, at, self, "attribute message");
        let version = c.u8()?;
        let flags = c.u8()?;
        let name_len = c.u16()? as usize;
        let dt_len = c.u16()? as usize;
        let ds_len = c.u16()? as usize;
        let pad = |n: usize| if version == 1 { n.div_ceil(8) * 8 } else { n };
        match version {
            1 | 2 => {}
            3 => c.skip(1)?, // name character set
            v => {
                return Err(c
                    .err(format!("attribute message version {v} is not supported"))
                    .with_kind(ErrorKind::Unsupported))
            }
        }
        if version >= 2 && flags & 0x03 != 0 {
            return Ok(None);
        }
        let name_b = c.bytes(pad(name_len))?;
        let end = name_b[..name_len.min(name_b.len())]
            .iter()
            .position(|&x| x == 0)
            .unwrap_or(name_len);
        let name = String::from_utf8_lossy(&name_b[..end]).into_owned();
        let dt_at = c.offset();
        let dt_b = c.bytes(pad(dt_len))?;
        let (dtype, _) = self.datatype(&dt_b[..dt_len.min(dt_b.len())], dt_at, 0)?;
        let ds_at = c.offset();
        let ds_b = c.bytes(pad(ds_len))?;
        let space = self.dataspace(&ds_b[..ds_len.min(ds_b.len())], ds_at)?;
        let n = space.count();
        let esize = dtype.size() as u64;
        let need = n.saturating_mul(esize);
        if need > c.remaining() as u64 {
            return Err(c
                .err(format!("attribute '{name}' data is truncated ({need} bytes needed)"))
                .with_kind(ErrorKind::Truncated));
        }
        let vat = c.offset();
        let raw = c.bytes(need as usize)?;
        let value = self.decode_values(&dtype, raw, n as usize, vat)?;
        Ok(Some(Attr { name, value }))
    }

    /// Decodes `n` elements of `dtype` from `raw`.
    fn decode_values(&mut self, dtype: &Datatype, raw: &[u8], n: usize, at: u64) -> Result<Value> {
        let es = dtype.size();
        Ok(match *dtype {
            Datatype::Int {
                size,
                signed,
                big_endian,
            } if size <= 8 => {
                let get = |b: &[u8]| -> u64 {
                    let mut v = 0u64;
                    for i in 0..size {
                        let byte = if big_endian { b[size - 1 - i] } else { b[i] };
                        v |= (byte as u64) << (8 * i);
                    }
                    v
                };
                if signed {
                    Value::Int(
                        raw.chunks_exact(es)
                            .take(n)
                            .map(|b| {
                                let v = get(b);
                                let shift = 64 - 8 * size as u32;
                                ((v << shift) as i64) >> shift
                            })
                            .collect(),
                    )
                } else {
                    Value::UInt(raw.chunks_exact(es).take(n).map(get).collect())
                }
            }
            Datatype::Float { size, big_endian } if size == 4 || size == 8 => Value::Float(
                raw.chunks_exact(es)
                    .take(n)
                    .map(|b| {
                        let mut a = [0u8; 8];
                        a[..size].copy_from_slice(b);
                        if big_endian {
                            a[..size].reverse();
                        }
                        if size == 4 {
                            f32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64
                        } else {
                            f64::from_le_bytes(a)
                        }
                    })
                    .collect(),
            ),
            Datatype::FixedString { pad, .. } => Value::Str(
                raw.chunks_exact(es)
                    .take(n)
                    .map(|b| {
                        let end = if pad == 2 {
                            b.iter().rposition(|&x| x != b' ').map_or(0, |p| p + 1)
                        } else {
                            b.iter().position(|&x| x == 0).unwrap_or(b.len())
                        };
                        String::from_utf8_lossy(&b[..end]).into_owned()
                    })
                    .collect(),
            ),
            Datatype::VlenString => {
                let mut v = Vec::with_capacity(n.min(4096));
                for b in raw.chunks_exact(4 + self.so + 4).take(n) {
                    let len = u32::from_le_bytes(b[..4].try_into().expect("4 bytes")) as u64;
                    let mut c = Cur::new(&b[4..], at, self, "variable-length string");
                    let coll = c.addr()?;
                    let idx = c.u32()?;
                    v.push(self.global_heap_string(coll, idx, len)?);
                }
                Value::Str(v)
            }
            ref other => Value::Unsupported(other.describe()),
        })
    }

    /// A string from global heap collection `coll`, object `idx`, of `len` bytes.
    fn global_heap_string(&mut self, coll: u64, idx: u32, len: u64) -> Result<String> {
        if coll == UNDEF || coll == 0 {
            return Ok(String::new());
        }
        if self.gheap.as_ref().is_none_or(|(a, _)| *a != coll) {
            let (at, head) = self.read_meta(coll, 8 + self.sl as u64, "global heap collection")?;
            let mut c = Cur::new(&head, at, self, "global heap collection");
            c.signature(b"GCOL")?;
            let version = c.u8()?;
            if version != 1 {
                return Err(c
                    .err(format!("global heap version {version} is not supported"))
                    .with_kind(ErrorKind::Unsupported));
            }
            c.skip(3)?;
            let size = c.length()?;
            let (_, buf) = self.read_meta(coll, size, "global heap collection")?;
            self.gheap = Some((coll, buf));
        }
        let (_, buf) = self.gheap.as_ref().expect("just read");
        let at = self.abs(coll, "global heap")?;
        let mut c = Cur::new(buf, at, self, "global heap collection");
        c.skip(8 + self.sl)?;
        let mut guard = 0;
        while c.remaining() >= 8 + self.sl {
            guard += 1;
            if guard > MAX_NODES {
                break;
            }
            let i = c.u16()?;
            c.skip(6)?;
            let size = c.length()?;
            if i == 0 {
                break;
            }
            if size > c.remaining() as u64 {
                return Err(c.err("global heap object runs past its collection"));
            }
            let data = c.bytes(size as usize)?;
            if i as u32 == idx {
                let n = (len as usize).min(data.len());
                let end = data[..n].iter().position(|&x| x == 0).unwrap_or(n);
                return Ok(String::from_utf8_lossy(&data[..end]).into_owned());
            }
            let pad = (8 - size % 8) % 8;
            c.skip((pad as usize).min(c.remaining()))?;
        }
        Err(self.err(at, format!("global heap object {idx} not found")))
    }

    /// Parses a link message: hard links only (soft and external links are skipped); also used for the
    /// messages of dense link storage.
    pub(crate) fn link(&self, data: &[u8], at: u64) -> Result<Option<(String, u64)>> {
        let mut c = Cur::new(data, at, self, "link message");
        let version = c.u8()?;
        if version != 1 {
            return Err(c
                .err(format!("link message version {version} is not supported"))
                .with_kind(ErrorKind::Unsupported));
        }
        let flags = c.u8()?;
        let ltype = if flags & 0x08 != 0 { c.u8()? } else { 0 };
        if flags & 0x04 != 0 {
            c.skip(8)?;
        }
        if flags & 0x10 != 0 {
            c.skip(1)?;
        }
        let nlen = c.uint(1 << (flags & 3))? as usize;
        let name = String::from_utf8_lossy(c.bytes(nlen)?).into_owned();
        if ltype != 0 {
            return Ok(None);
        }
        Ok(Some((name, c.addr()?)))
    }

    /// The members of a group: (name, object header address), at most [`MAX_MEMBERS`].
    pub(crate) fn members(&mut self, group: &Object) -> Result<Vec<(String, u64)>> {
        let mut out = group.links.clone();
        if let Some((btree, heap)) = group.stab {
            self.symbol_table(btree, heap, &mut out)?;
        }
        if let Some((heap, names)) = group.dense_links {
            super::fheap::dense_links(self, heap, names, &mut out)?;
        }
        Ok(out)
    }

    fn symbol_table(&mut self, btree: u64, heap: u64, out: &mut Vec<(String, u64)>) -> Result<()> {
        // Local heap holding the names.
        let (hat, hh) = self.read_meta(heap, 8 + 2 * self.sl as u64 + self.so as u64, "local heap")?;
        let mut c = Cur::new(&hh, hat, self, "local heap");
        c.signature(b"HEAP")?;
        let version = c.u8()?;
        if version != 0 {
            return Err(c
                .err(format!("local heap version {version} is not supported"))
                .with_kind(ErrorKind::Unsupported));
        }
        c.skip(3)?;
        let dsize = c.length()?;
        c.length()?; // free list
        let daddr = c.addr()?;
        let (_, names) = self.read_meta(daddr, dsize, "local heap data")?;
        // Walk the group B-tree to its symbol table nodes.
        let mut stack = vec![(btree, None::<u32>)];
        let mut visited = 0usize;
        while let Some((addr, expect_level)) = stack.pop() {
            visited += 1;
            if visited > MAX_NODES {
                return Err(self.err(0, "group B-tree is implausibly large"));
            }
            let (at, head) = self.read_meta(addr, 8 + 2 * self.so as u64, "group B-tree node")?;
            let mut c = Cur::new(&head, at, self, "group B-tree node");
            c.signature(b"TREE")?;
            let ntype = c.u8()?;
            let level = c.u8()? as u32;
            let n = c.u16()? as usize;
            if ntype != 0 {
                return Err(c.err(format!("group B-tree node has type {ntype}, expected 0")));
            }
            if level > MAX_BTREE_DEPTH || expect_level.is_some_and(|l| l != level) {
                return Err(c.err(format!("group B-tree node has an inconsistent level {level}")));
            }
            let body = (n as u64) * (self.sl + self.so) as u64 + self.sl as u64;
            let (bat, b) = self.read_meta(addr, 8 + 2 * self.so as u64 + body, "group B-tree node")?;
            let mut c = Cur::new(&b, bat, self, "group B-tree node");
            c.skip(8 + 2 * self.so)?;
            let mut children = Vec::with_capacity(n);
            for _ in 0..n {
                c.length()?; // key
                children.push(c.addr()?);
            }
            if level > 0 {
                for &ch in children.iter().rev() {
                    stack.push((ch, Some(level - 1)));
                }
            } else {
                for ch in children {
                    self.symbol_node(ch, &names, out)?;
                }
            }
        }
        Ok(())
    }

    fn symbol_node(&mut self, addr: u64, names: &[u8], out: &mut Vec<(String, u64)>) -> Result<()> {
        let (at, head) = self.read_meta(addr, 8, "symbol table node")?;
        let mut c = Cur::new(&head, at, self, "symbol table node");
        c.signature(b"SNOD")?;
        let version = c.u8()?;
        if version != 1 {
            return Err(c
                .err(format!("symbol table node version {version} is not supported"))
                .with_kind(ErrorKind::Unsupported));
        }
        c.skip(1)?;
        let n = c.u16()? as u64;
        let entry = 2 * self.so as u64 + 8 + 16;
        let (bat, b) = self.read_meta(addr, 8 + n * entry, "symbol table node")?;
        let mut c = Cur::new(&b, bat, self, "symbol table node");
        c.skip(8)?;
        for _ in 0..n {
            let name_off = c.length_as_offset()?;
            let oh = c.addr()?;
            c.skip(24)?;
            if name_off >= names.len() as u64 {
                return Err(c.err("symbol name lies outside the local heap"));
            }
            let s = &names[name_off as usize..];
            let end = s.iter().position(|&x| x == 0).unwrap_or(s.len());
            out.push((String::from_utf8_lossy(&s[..end]).into_owned(), oh));
            if out.len() > MAX_MEMBERS {
                return Err(c.err(format!("group has more than {MAX_MEMBERS} members")));
            }
        }
        Ok(())
    }

    /// The object at `path` (e.g. `/events/t`), or None when some component does not exist.
    #[cfg(test)]
    pub(crate) fn lookup(&mut self, path: &str) -> Result<Option<Object>> {
        let mut obj = self.object(self.root)?;
        for part in path.split('/').filter(|p| !p.is_empty()) {
            if !obj.is_group() {
                return Ok(None);
            }
            let members = self.members(&obj)?;
            match members.iter().find(|(n, _)| n == part) {
                Some(&(_, addr)) => obj = self.object(addr)?,
                None => return Ok(None),
            }
        }
        Ok(Some(obj))
    }
}

impl Cur<'_, '_> {
    /// A symbol table entry's link name offset: an offset ("size of offsets" bytes) into the heap.
    fn length_as_offset(&mut self) -> Result<u64> {
        let n = self.so;
        self.uint(n)
    }
}
