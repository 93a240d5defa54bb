//! Checked reading of FlatBuffers tables, and the two structs AEDAT 4 stores inline, for writing.
//!
//! There is no `flatc` here, so the AEDAT 4 schemas are read by hand: a [`Table`] is a position in a
//! byte slice whose vtable has been bounds-checked, and every field, string and vector read through it
//! is checked against the slice before it is touched. Nothing here panics or allocates on hostile
//! input; a problem is an [`FbError`] holding the offset inside the buffer and what is wrong, which the
//! caller turns into a file-level error (it knows the packet's offset in the file).
//!
//! Layout reminders (FlatBuffers wire format): a table starts with an `i32` offset *back* to its vtable
//! (`vtable = table − soffset`); a vtable is `u16 vtable_len, u16 table_len, u16 field_offset[..]`, a
//! zero field offset meaning "absent, use the default"; strings and vectors are referenced by a `u32`
//! offset *forward* from the referencing slot and start with a `u32` element count.

use std::fmt;

/// A malformed flatbuffer: the byte offset inside the buffer and the problem.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct FbError {
    /// Offset inside the buffer being read, bytes.
    pub at: usize,
    /// What is wrong.
    pub what: String,
}

impl fmt::Display for FbError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} (at byte {} of the flatbuffer)", self.what, self.at)
    }
}

/// Result of reading a flatbuffer.
pub(crate) type FbResult<T> = std::result::Result<T, FbError>;

fn err<T>(at: usize, what: impl Into<String>) -> FbResult<T> {
    Err(FbError { at, what: what.into() })
}

/// `N` bytes at `at`, or an error naming `what` was being read.
#[inline]
fn bytes<const N: usize>(buf: &[u8], at: usize, what: &str) -> FbResult<[u8; N]> {
    match crate::bytes::array::<N>(buf, at) {
        Some(a) => Ok(a),
        None => err(at, format!("{what} runs past the end of the {}-byte buffer", buf.len())),
    }
}

#[inline]
fn read_u32(buf: &[u8], at: usize, what: &str) -> FbResult<u32> {
    bytes::<4>(buf, at, what).map(u32::from_le_bytes)
}

#[inline]
fn read_u16(buf: &[u8], at: usize, what: &str) -> FbResult<u16> {
    bytes::<2>(buf, at, what).map(u16::from_le_bytes)
}

/// The root table of a size-prefixed buffer (`u32` size, then the flatbuffer), checking the 4-character
/// file identifier. Offsets in errors are relative to the start of `buf` (the size prefix).
///
/// Returns the root table over the bytes the size prefix covers (bytes after them are ignored).
pub(crate) fn size_prefixed_root<'a>(buf: &'a [u8], ident: &[u8; 4]) -> FbResult<Table<'a>> {
    if buf.len() < 12 {
        return err(
            0,
            format!("{} bytes is too short for a size-prefixed flatbuffer", buf.len()),
        );
    }
    let size = read_u32(buf, 0, "size prefix")? as usize;
    if size > buf.len() - 4 {
        return err(
            0,
            format!("size prefix {size} exceeds the {} bytes that follow it", buf.len() - 4),
        );
    }
    if size < 8 {
        return err(0, format!("size prefix {size} is too small for a flatbuffer"));
    }
    // Positions inside a size-prefixed buffer count from the byte after the prefix; keep `buf` whole so
    // errors can report offsets from its start, and shift by 4 when following the root offset.
    let body = &buf[..4 + size];
    let found = &body[8..12];
    if found != ident {
        return err(
            8,
            format!(
                "file identifier {:?}, expected {:?}",
                String::from_utf8_lossy(found),
                String::from_utf8_lossy(ident)
            ),
        );
    }
    let root = read_u32(body, 4, "root offset")? as usize;
    Table::at(body, 4 + root)
}

/// A table whose header and vtable lie inside the buffer.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Table<'a> {
    buf: &'a [u8],
    pos: usize,
    vtable: usize,
    vtable_len: usize,
    table_len: usize,
}

impl<'a> Table<'a> {
    /// The table starting at `pos`, with its vtable checked.
    pub fn at(buf: &'a [u8], pos: usize) -> FbResult<Table<'a>> {
        let soffset = bytes::<4>(buf, pos, "table")
            .map(i32::from_le_bytes)
            .map_err(|_| FbError {
                at: pos,
                what: format!("table at {pos} lies outside the {}-byte buffer", buf.len()),
            })?;
        let vtable = pos as i64 - soffset as i64;
        if vtable < 0 || vtable as u64 + 4 > buf.len() as u64 {
            return err(pos, format!("vtable offset {soffset} points outside the buffer"));
        }
        let vtable = vtable as usize;
        let vtable_len = read_u16(buf, vtable, "vtable")? as usize;
        let table_len = read_u16(buf, vtable + 2, "vtable")? as usize;
        if vtable_len < 4 || !vtable_len.is_multiple_of(2) || vtable + vtable_len > buf.len() {
            return err(vtable, format!("vtable length {vtable_len} is invalid"));
        }
        if table_len < 4 || pos + table_len > buf.len() {
            return err(pos, format!("table length {table_len} runs past the end of the buffer"));
        }
        Ok(Table {
            buf,
            pos,
            vtable,
            vtable_len,
            table_len,
        })
    }

    /// Position of the table in its buffer.
    pub fn pos(&self) -> usize {
        self.pos
    }

    /// The absolute position of field `id` holding `size` bytes, or None when the field is absent.
    fn field(&self, id: usize, size: usize) -> FbResult<Option<usize>> {
        let slot = 4 + 2 * id;
        if slot + 2 > self.vtable_len {
            return Ok(None);
        }
        let off = read_u16(self.buf, self.vtable + slot, "vtable entry")? as usize;
        if off == 0 {
            return Ok(None);
        }
        if off < 4 || off + size > self.table_len {
            return err(
                self.vtable + slot,
                format!(
                    "field {id} at table offset {off} lies outside the {}-byte table",
                    self.table_len
                ),
            );
        }
        Ok(Some(self.pos + off))
    }

    /// Field `id` as `N` little-endian bytes, or None when absent.
    #[inline]
    fn scalar<const N: usize>(&self, id: usize) -> FbResult<Option<[u8; N]>> {
        match self.field(id, N)? {
            Some(at) => bytes::<N>(self.buf, at, "field").map(Some),
            None => Ok(None),
        }
    }

    /// An `int64` field, or `default` when absent.
    pub fn i64(&self, id: usize, default: i64) -> FbResult<i64> {
        Ok(self.scalar::<8>(id)?.map_or(default, i64::from_le_bytes))
    }

    /// An `int32` field, or `default` when absent.
    pub fn i32(&self, id: usize, default: i32) -> FbResult<i32> {
        Ok(self.scalar::<4>(id)?.map_or(default, i32::from_le_bytes))
    }

    /// An `int16` field, or `default` when absent.
    pub fn i16(&self, id: usize, default: i16) -> FbResult<i16> {
        Ok(self.scalar::<2>(id)?.map_or(default, i16::from_le_bytes))
    }

    /// A `float` field, or `default` when absent.
    pub fn f32(&self, id: usize, default: f32) -> FbResult<f32> {
        Ok(self.scalar::<4>(id)?.map_or(default, f32::from_le_bytes))
    }

    /// An `int8` field, or `default` when absent.
    pub fn i8(&self, id: usize, default: i8) -> FbResult<i8> {
        Ok(self.scalar::<1>(id)?.map_or(default, i8::from_le_bytes))
    }

    /// An inline struct of `size` bytes, or None when absent.
    pub fn struct_bytes(&self, id: usize, size: usize) -> FbResult<Option<&'a [u8]>> {
        Ok(self.field(id, size)?.map(|at| &self.buf[at..at + size]))
    }

    /// Follows the `u32` forward offset in field `id`: the position it points to, or None when absent.
    fn target(&self, id: usize) -> FbResult<Option<usize>> {
        let Some(at) = self.field(id, 4)? else {
            return Ok(None);
        };
        let off = read_u32(self.buf, at, "offset")? as usize;
        let t = at + off;
        if off == 0 || t >= self.buf.len() {
            return err(at, format!("offset {off} in field {id} points outside the buffer"));
        }
        Ok(Some(t))
    }

    /// A vector in field `id` of `elem_size`-byte elements: the bytes of its elements and their count,
    /// or None when absent.
    pub fn vector(&self, id: usize, elem_size: usize) -> FbResult<Option<(&'a [u8], usize)>> {
        let Some(t) = self.target(id)? else {
            return Ok(None);
        };
        let n = read_u32(self.buf, t, "vector length")? as usize;
        let start = t + 4;
        let available = self.buf.len().saturating_sub(start);
        if n.checked_mul(elem_size).is_none_or(|b| b > available) {
            return err(
                t,
                format!("vector of {n} {elem_size}-byte elements runs past the end of the buffer"),
            );
        }
        Ok(Some((&self.buf[start..start + n * elem_size], n)))
    }

    /// A string in field `id`, or None when absent. Invalid UTF-8 is an error.
    pub fn string(&self, id: usize) -> FbResult<Option<&'a str>> {
        let Some((b, _)) = self.vector(id, 1)? else {
            return Ok(None);
        };
        std::str::from_utf8(b).map(Some).map_err(|e| FbError {
            at: self.pos,
            what: format!("string in field {id} is not UTF-8 ({e})"),
        })
    }

    /// A vector of tables in field `id`, or None when absent.
    pub fn tables(&self, id: usize) -> FbResult<Option<Tables<'a>>> {
        let Some(t) = self.target(id)? else {
            return Ok(None);
        };
        let (_, n) = self.vector(id, 4)?.expect("target exists");
        Ok(Some(Tables {
            buf: self.buf,
            start: t + 4,
            len: n,
        }))
    }
}

/// A vector of tables: `len` forward offsets starting at `start`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Tables<'a> {
    buf: &'a [u8],
    start: usize,
    len: usize,
}

impl<'a> Tables<'a> {
    /// Number of tables.
    pub fn len(&self) -> usize {
        self.len
    }

    /// The `i`-th table (`i < len`).
    pub fn get(&self, i: usize) -> FbResult<Table<'a>> {
        let slot = self.start + 4 * i;
        let off = read_u32(self.buf, slot, "vector element")? as usize;
        Table::at(self.buf, slot + off)
    }
}

/// One DV `Event` struct on the wire: `t: i64, x: i16, y: i16, on: bool`, then 3 padding bytes
/// (16 bytes, aligned to 8).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[repr(C, align(8))]
pub(crate) struct WireEvent(pub [u8; 16]);

impl WireEvent {
    /// Packs one event; padding bytes are zero, as DV writes them.
    #[inline]
    pub fn new(t: i64, x: i16, y: i16, on: bool) -> WireEvent {
        let mut b = [0u8; 16];
        b[0..8].copy_from_slice(&t.to_le_bytes());
        b[8..10].copy_from_slice(&x.to_le_bytes());
        b[10..12].copy_from_slice(&y.to_le_bytes());
        b[12] = on as u8;
        WireEvent(b)
    }
}

impl flatbuffers::Push for WireEvent {
    type Output = WireEvent;

    #[inline]
    unsafe fn push(&self, dst: &mut [u8], _written_len: usize) {
        dst[..16].copy_from_slice(&self.0);
    }
}

/// The DV `PacketHeader` struct of a file data table entry: `track_id: i32, size: i32` (8 bytes,
/// aligned to 4).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[repr(C, align(4))]
pub(crate) struct WirePacketHeader(pub [u8; 8]);

impl WirePacketHeader {
    /// Packs a stream id and a compressed payload size.
    pub fn new(stream: i32, size: i32) -> WirePacketHeader {
        let mut b = [0u8; 8];
        b[0..4].copy_from_slice(&stream.to_le_bytes());
        b[4..8].copy_from_slice(&size.to_le_bytes());
        WirePacketHeader(b)
    }
}

impl flatbuffers::Push for WirePacketHeader {
    type Output = WirePacketHeader;

    #[inline]
    unsafe fn push(&self, dst: &mut [u8], _written_len: usize) {
        dst[..8].copy_from_slice(&self.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A hand-laid size-prefixed buffer: root table with an i64 in field 0, an absent field 1 and a
    /// string "hi" in field 2, identifier "TEST". Offsets follow the wire format described above.
    fn sample() -> Vec<u8> {
        let mut b = Vec::new();
        b.extend_from_slice(&0u32.to_le_bytes()); // 0: size prefix, patched below
        b.extend_from_slice(&20u32.to_le_bytes()); // 4: root offset -> table at 4 + 20 = 24
        b.extend_from_slice(b"TEST"); // 8: identifier
                                      // 12..22: vtable: length 10, table length 16, field 0 at 8, field 1 absent, field 2 at 4
        for v in [10u16, 16, 8, 0, 4] {
            b.extend_from_slice(&v.to_le_bytes());
        }
        b.extend_from_slice(&[0, 0]); // 22..24
        b.extend_from_slice(&12i32.to_le_bytes()); // 24: soffset -> vtable at 12
        b.extend_from_slice(&12u32.to_le_bytes()); // 28: string offset -> 40
        b.extend_from_slice(&(-5i64).to_le_bytes()); // 32: field 0
        b.extend_from_slice(&2u32.to_le_bytes()); // 40: string length
        b.extend_from_slice(b"hi\0\0"); // 44
        let size = (b.len() - 4) as u32;
        b[0..4].copy_from_slice(&size.to_le_bytes());
        b
    }

    #[test]
    fn reads_hand_laid_table() {
        let b = sample();
        let t = size_prefixed_root(&b, b"TEST").unwrap();
        assert_eq!(t.pos(), 24);
        assert_eq!(t.i64(0, 7).unwrap(), -5);
        assert_eq!(t.i64(1, 7).unwrap(), 7, "absent field gives the default");
        assert_eq!(t.string(2).unwrap(), Some("hi"));
        assert_eq!(t.string(9).unwrap(), None, "field beyond the vtable is absent");
    }

    #[test]
    fn wrong_identifier_and_bad_sizes_are_errors() {
        let b = sample();
        assert!(size_prefixed_root(&b, b"EVTS").unwrap_err().what.contains("identifier"));
        let mut big = b.clone();
        big[0..4].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(size_prefixed_root(&big, b"TEST")
            .unwrap_err()
            .what
            .contains("size prefix"));
        assert!(size_prefixed_root(&b[..8], b"TEST").is_err());
    }

    #[test]
    fn every_truncation_and_byte_flip_is_handled() {
        let b = sample();
        for n in 0..b.len() {
            if let Ok(t) = size_prefixed_root(&b[..n], b"TEST") {
                let _ = (t.i64(0, 0), t.string(2));
            }
        }
        for i in 0..b.len() {
            for v in [0u8, 1, 0x7f, 0x80, 0xff] {
                let mut m = b.clone();
                m[i] = v;
                if let Ok(t) = size_prefixed_root(&m, b"TEST") {
                    let _ = (t.i64(0, 0), t.i32(1, 0), t.string(2), t.vector(2, 16), t.tables(2));
                }
            }
        }
    }

    #[test]
    fn lying_vector_length_is_an_error() {
        let mut b = sample();
        b[40..44].copy_from_slice(&0x4000_0000u32.to_le_bytes());
        let t = size_prefixed_root(&b, b"TEST").unwrap();
        assert!(t.string(2).unwrap_err().what.contains("runs past"));
    }

    #[test]
    fn wire_event_layout() {
        let e = WireEvent::new(0x0102_0304_0506_0708, -2, 300, true);
        assert_eq!(&e.0[0..8], &[8, 7, 6, 5, 4, 3, 2, 1]);
        assert_eq!(&e.0[8..10], &[0xfe, 0xff]);
        assert_eq!(&e.0[10..12], &[0x2c, 0x01]);
        assert_eq!(&e.0[12..16], &[1, 0, 0, 0]);
        assert_eq!(std::mem::size_of::<WireEvent>(), 16);
        assert_eq!(std::mem::align_of::<WireEvent>(), 8);
        assert_eq!(std::mem::size_of::<WirePacketHeader>(), 8);
        assert_eq!(std::mem::align_of::<WirePacketHeader>(), 4);
    }
}
