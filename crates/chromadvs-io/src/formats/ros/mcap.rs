//! The MCAP container (ROS 2's default store since Iron): reader and writer.
//!
//! An MCAP file is the magic `\x89MCAP0\r\n`, records, and the magic again. A record is an opcode
//! (`u8`), a body length (`u64`) and the body; strings are a `u32` length and UTF-8, byte arrays a
//! `u32` (`u64` in a chunk) length, maps a `u32` byte length and their entries. The records read:
//!
//! | op | record | body |
//! |---|---|---|
//! | `0x01` | Header | profile, library |
//! | `0x02` | Footer | summary_start u64, summary_offset_start u64, summary_crc u32 |
//! | `0x03` | Schema | id u16, name, encoding (`ros2msg`, `ros1msg`), data (the definition) |
//! | `0x04` | Channel | id u16, schema_id u16, topic, message_encoding (`cdr`, `ros1`), metadata map |
//! | `0x05` | Message | channel_id u16, sequence u32, log_time u64, publish_time u64, data (to the end) |
//! | `0x06` | Chunk | start u64, end u64, uncompressed_size u64, uncompressed_crc u32, compression (`""`, `zstd`, `lz4`), records (u64 length) |
//! | `0x0B` | Statistics | counts, then channel_message_counts (map u16 → u64) |
//! | `0x0C` | Metadata | name, map (ours: `chromadvs`) |
//! | `0x0D` | Metadata Index | offset u64, length u64, name |
//! | `0x0F` | Data End | data_section_crc u32 |
//!
//! Others (message indexes, chunk indexes, attachments, summary offsets) are skipped by their length.
//! At open the reader takes the channels, schemas, message counts and our metadata from the summary
//! section (the footer points at it); a file without one is scanned once for them. Messages are then read
//! in file order, one chunk in memory at a time (its `uncompressed_crc` checked when not 0). zstd chunks
//! are decompressed with the `zstd` crate and lz4 chunks (the LZ4 frame format) with `lz4_flex`, both
//! already used here for AEDAT 4.
//!
//! Why not the `mcap` crate: its readers take the whole file as one slice (a memory map) or hand out
//! records whose buffers it sizes from the file's length fields itself, so the sizes could not be checked
//! against the file and reserved from [`crate::limits::Limits`] before allocating, and its lz4 support
//! binds the C liblz4. The records needed here are the ten above, about 300 lines with the writer.

use super::msgs::Ser;
use super::{Container, Held, Topic};
use crate::error::{Error, Result};
use crate::formats::Input;
use crate::limits::Limits;
use std::collections::HashMap;
use std::io::{Read, Seek, SeekFrom};
use std::path::PathBuf;

/// The first (and last) bytes of an MCAP file.
pub const MAGIC: &[u8] = b"\x89MCAP0\r\n";
/// Name of our metadata record.
pub const META_NAME: &str = "chromadvs";
/// Largest record outside a chunk read into memory whole other than a chunk, bytes.
const MAX_RECORD: u64 = 1 << 30;

/// A bounded little-endian reader over a record body.
struct Body<'a> {
    b: &'a [u8],
    pos: usize,
}

impl<'a> Body<'a> {
    fn new(b: &'a [u8]) -> Body<'a> {
        Body { b, pos: 0 }
    }
    fn take(&mut self, n: u64, what: &str) -> std::result::Result<&'a [u8], String> {
        if n > (self.b.len() - self.pos) as u64 {
            return Err(format!(
                "{what} of {n} bytes runs past the record's {} bytes",
                self.b.len()
            ));
        }
        let s = &self.b[self.pos..self.pos + n as usize];
        self.pos += n as usize;
        Ok(s)
    }
    fn u16(&mut self, what: &str) -> std::result::Result<u16, String> {
        let s = self.take(2, what)?;
        Ok(u16::from_le_bytes([s[0], s[1]]))
    }
    fn u32(&mut self, what: &str) -> std::result::Result<u32, String> {
        let s = self.take(4, what)?;
        Ok(u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
    }
    fn u64(&mut self, what: &str) -> std::result::Result<u64, String> {
        let s = self.take(8, what)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(s);
        Ok(u64::from_le_bytes(a))
    }
    fn string(&mut self, what: &str) -> std::result::Result<String, String> {
        let n = self.u32(what)? as u64;
        Ok(String::from_utf8_lossy(self.take(n, what)?).into_owned())
    }
    fn bytes32(&mut self, what: &str) -> std::result::Result<&'a [u8], String> {
        let n = self.u32(what)? as u64;
        self.take(n, what)
    }
    fn string_map(&mut self, what: &str) -> std::result::Result<Vec<(String, String)>, String> {
        let n = self.u32(what)? as u64;
        let mut m = Body::new(self.take(n, what)?);
        let mut v = Vec::new();
        while m.pos < m.b.len() {
            let k = m.string(what)?;
            let val = m.string(what)?;
            v.push((k, val));
        }
        Ok(v)
    }
}

/// Where the current message's bytes are.
#[derive(Clone, Copy, PartialEq, Eq)]
enum In {
    Chunk,
    Single,
}

/// Reads an MCAP file, chunk by chunk.
pub struct McapReader {
    input: Input,
    path: PathBuf,
    topics: Vec<Topic>,
    /// schema id → (name, encoding, definition).
    schemas: HashMap<u16, (String, String, String)>,
    /// channel id → topic index.
    channels: HashMap<u16, usize>,
    /// Our metadata, applied to every topic.
    meta: Vec<(String, String)>,
    /// Counting messages while reading (no statistics record).
    counting: bool,
    /// Next top-level record.
    pos: u64,
    end: u64,
    /// The current chunk's records and the next one in it.
    chunk: Vec<u8>,
    chunk_held: Held,
    raw: Vec<u8>,
    raw_held: Held,
    at: usize,
    chunk_end: usize,
    chunk_pos: u64,
    single: Vec<u8>,
    single_held: Held,
    msg: std::ops::Range<usize>,
    msg_in: In,
    msg_place: u64,
}

impl McapReader {
    /// Reads the summary (or scans the file once when it has none).
    pub fn open(mut input: Input, limits: &Limits) -> Result<McapReader> {
        let path = input.path.clone();
        let len = input.len;
        let mut head = [0u8; 8];
        input.reader.read_exact(&mut head).map_err(|e| eof(&path, 0, e))?;
        if head != MAGIC {
            return Err(Error::format(
                &path,
                "byte 0",
                "not an MCAP file (no \\x89MCAP0\\r\\n signature)",
            ));
        }
        let mut r = McapReader {
            input,
            path: path.clone(),
            topics: Vec::new(),
            schemas: HashMap::new(),
            channels: HashMap::new(),
            meta: Vec::new(),
            counting: true,
            pos: 8,
            end: len,
            chunk: Vec::new(),
            chunk_held: Held::new(limits),
            raw: Vec::new(),
            raw_held: Held::new(limits),
            at: 0,
            chunk_end: 0,
            chunk_pos: 0,
            single: Vec::new(),
            single_held: Held::new(limits),
            msg: 0..0,
            msg_in: In::Single,
            msg_place: 0,
        };
        // The footer: op 0x02, length 20, its body, then the magic.
        let summary = if len >= 8 + 37 {
            let mut tail = [0u8; 37];
            r.seek(len - 37)?;
            r.input
                .reader
                .read_exact(&mut tail)
                .map_err(|e| eof(&path, len - 37, e))?;
            let ok = tail[0] == 0x02 && tail[1..9] == 20u64.to_le_bytes() && &tail[29..] == MAGIC;
            let start = u64::from_le_bytes(tail[9..17].try_into().expect("8 bytes"));
            (ok && start >= 8 && start < len - 37).then_some((start, len - 37))
        } else {
            None
        };
        match summary {
            Some((start, stop)) => {
                r.read_summary(start, stop)?;
                r.end = start;
            }
            None => {
                // No summary: one pass for channels, counts and metadata.
                while r.next(usize::MAX)?.is_some() {}
                r.counting = false;
            }
        }
        for t in &mut r.topics {
            t.meta = r.meta.clone();
        }
        r.pos = 8;
        r.chunk.clear();
        r.at = 0;
        r.chunk_end = 0;
        Ok(r)
    }

    fn seek(&mut self, pos: u64) -> Result<()> {
        self.input
            .reader
            .seek(SeekFrom::Start(pos))
            .map_err(|e| Error::io(&self.path, e))?;
        Ok(())
    }

    /// Reads the record header at `pos`: (opcode, body length), the length checked against `stop`.
    fn record_at(&mut self, pos: u64, stop: u64) -> Result<(u8, u64)> {
        let mut h = [0u8; 9];
        self.seek(pos)?;
        if stop < pos + 9 {
            return Err(Error::format(
                &self.path,
                format!("byte {pos}"),
                "a record cut off by the end of its section",
            ));
        }
        self.input
            .reader
            .read_exact(&mut h)
            .map_err(|e| eof(&self.path, pos, e))?;
        let n = u64::from_le_bytes(h[1..9].try_into().expect("8 bytes"));
        if n > stop - pos - 9 {
            return Err(Error::format(
                &self.path,
                format!("record at byte {pos}"),
                format!("a body of {n} bytes, past the end of its section at byte {stop}"),
            ));
        }
        Ok((h[0], n))
    }

    /// Reads a body of `n` bytes into `single`.
    fn read_single(&mut self, pos: u64, n: u64) -> Result<()> {
        if n > MAX_RECORD {
            return Err(Error::format(
                &self.path,
                format!("record at byte {pos}"),
                format!("a record of {n} bytes"),
            ));
        }
        let path = self.path.clone();
        self.single_held
            .grow(n, || format!("{}: a record of {n} bytes at byte {pos}", path.display()))?;
        self.single.clear();
        self.single.resize(n as usize, 0);
        self.input
            .reader
            .read_exact(&mut self.single)
            .map_err(|e| eof(&self.path, pos + 9, e))
    }

    fn read_summary(&mut self, start: u64, stop: u64) -> Result<()> {
        let mut pos = start;
        let mut counts: Option<Vec<(u16, u64)>> = None;
        let mut meta_at = Vec::new();
        while pos < stop {
            let (op, n) = self.record_at(pos, stop)?;
            if matches!(op, 0x03 | 0x04 | 0x0B | 0x0D) {
                self.read_single(pos, n)?;
                let body = std::mem::take(&mut self.single);
                let r = self.summary_record(op, &body, pos, &mut counts, &mut meta_at);
                self.single = body;
                r?;
            }
            pos += 9 + n;
        }
        if let Some(c) = counts {
            self.counting = false;
            for (ch, n) in c {
                if let Some(&t) = self.channels.get(&ch) {
                    self.topics[t].count += n;
                }
            }
        } else {
            // No statistics: count by one pass.
            self.end = start;
            while self.next(usize::MAX)?.is_some() {}
            self.counting = false;
        }
        for (off, n) in meta_at {
            if off < 8 || off >= start {
                return Err(Error::format(
                    &self.path,
                    "metadata index",
                    format!("offset {off} outside the data"),
                ));
            }
            let (op, len) = self.record_at(off, start)?;
            if op != 0x0C || len != n.saturating_sub(9) && n != 0 {
                return Err(Error::format(
                    &self.path,
                    format!("byte {off}"),
                    "the metadata index points at no metadata",
                ));
            }
            self.read_single(off, len)?;
            let body = std::mem::take(&mut self.single);
            let r = self.metadata(&body, off);
            self.single = body;
            r?;
        }
        Ok(())
    }

    fn summary_record(
        &mut self,
        op: u8,
        body: &[u8],
        pos: u64,
        counts: &mut Option<Vec<(u16, u64)>>,
        meta_at: &mut Vec<(u64, u64)>,
    ) -> Result<()> {
        let place = format!("summary record at byte {pos}");
        let bad = |p: String| Error::format(&self.path, &place, p);
        let mut b = Body::new(body);
        match op {
            0x0B => {
                b.take(8 + 2 + 4 + 4 + 4 + 4 + 8 + 8, "statistics").map_err(bad)?;
                let n = b.u32("channel_message_counts").map_err(bad)? as u64;
                let mut m = Body::new(b.take(n, "channel_message_counts").map_err(bad)?);
                let mut v = Vec::new();
                while m.pos < m.b.len() {
                    let ch = m.u16("channel_message_counts").map_err(bad)?;
                    let c = m.u64("channel_message_counts").map_err(bad)?;
                    v.push((ch, c));
                }
                *counts = Some(v);
            }
            0x0D => {
                let off = b.u64("metadata index").map_err(bad)?;
                let n = b.u64("metadata index").map_err(bad)?;
                if b.string("metadata index").map_err(bad)? == META_NAME {
                    meta_at.push((off, n));
                }
            }
            _ => self.definition_record(op, body, &place)?,
        }
        Ok(())
    }

    /// A Schema or Channel record.
    fn definition_record(&mut self, op: u8, body: &[u8], place: &str) -> Result<()> {
        let bad = |p: String| Error::format(&self.path, place, p);
        let mut b = Body::new(body);
        if op == 0x03 {
            let id = b.u16("schema id").map_err(bad)?;
            let name = b.string("schema name").map_err(bad)?;
            let enc = b.string("schema encoding").map_err(bad)?;
            let data = String::from_utf8_lossy(b.bytes32("schema data").map_err(bad)?).into_owned();
            self.schemas.insert(id, (name, enc, data));
            return Ok(());
        }
        let id = b.u16("channel id").map_err(bad)?;
        let schema = b.u16("schema id").map_err(bad)?;
        let topic = b.string("topic").map_err(bad)?;
        let enc = b.string("message_encoding").map_err(bad)?;
        b.string_map("channel metadata").map_err(bad)?;
        if self.channels.contains_key(&id) {
            return Ok(());
        }
        let (name, _, def) = self.schemas.get(&schema).cloned().unwrap_or_default();
        let (ser, msg_type) = match enc.as_str() {
            "cdr" => (Ser::Cdr, name),
            "ros1" => (Ser::Ros1, name),
            other => (Ser::Cdr, format!("{name} (message encoding '{other}', not read)")),
        };
        let i = match self.topics.iter().position(|t| t.name == topic) {
            Some(i) => i,
            None => {
                self.topics.push(Topic {
                    name: topic,
                    msg_type,
                    ser,
                    definition: def,
                    count: 0,
                    meta: Vec::new(),
                });
                self.topics.len() - 1
            }
        };
        self.channels.insert(id, i);
        Ok(())
    }

    fn metadata(&mut self, body: &[u8], pos: u64) -> Result<()> {
        let bad = |p: String| Error::format(&self.path, format!("metadata at byte {pos}"), p);
        let mut b = Body::new(body);
        let name = b.string("metadata name").map_err(bad)?;
        let map = b.string_map("metadata").map_err(bad)?;
        if name == META_NAME {
            self.meta = map;
        }
        Ok(())
    }

    /// Loads the chunk whose body (`n` bytes) starts after the record header at `pos`.
    fn load_chunk(&mut self, pos: u64, n: u64) -> Result<()> {
        let path = self.path.clone();
        let place = format!("chunk at byte {pos}");
        let bad = |p: String| Error::format(&path, &place, p);
        self.raw_held
            .grow(n, || format!("{}: a chunk of {n} bytes at byte {pos}", path.display()))?;
        self.raw.clear();
        self.raw.resize(n as usize, 0);
        self.input
            .reader
            .read_exact(&mut self.raw)
            .map_err(|e| eof(&path, pos + 9, e))?;
        let mut b = Body::new(&self.raw);
        b.take(16, "chunk times").map_err(bad)?;
        let size = b.u64("uncompressed_size").map_err(bad)?;
        let crc = b.u32("uncompressed_crc").map_err(bad)?;
        let compression = b.string("compression").map_err(bad)?;
        let rl = b.u64("records length").map_err(bad)?;
        let start = b.pos;
        b.take(rl, "records").map_err(bad)?;
        let records = start..start + rl as usize;
        match compression.as_str() {
            "" => {
                if rl != size {
                    return Err(bad(format!(
                        "uncompressed records of {rl} bytes, but uncompressed_size {size}"
                    )));
                }
                std::mem::swap(&mut self.raw, &mut self.chunk);
                std::mem::swap(&mut self.raw_held, &mut self.chunk_held);
                self.at = records.start;
                self.chunk_end = records.end;
            }
            "zstd" | "lz4" => {
                self.chunk_held.grow(size, || {
                    format!("{}: a chunk of {size} bytes uncompressed at byte {pos}", path.display())
                })?;
                self.chunk.clear();
                let src = &self.raw[records];
                let r = if compression == "zstd" {
                    zstd::stream::read::Decoder::with_buffer(src)
                        .and_then(|d| d.take(size + 1).read_to_end(&mut self.chunk))
                } else {
                    lz4_flex::frame::FrameDecoder::new(src)
                        .take(size + 1)
                        .read_to_end(&mut self.chunk)
                };
                r.map_err(|e| bad(format!("the {compression} records do not decompress: {e}")))?;
                if self.chunk.len() as u64 != size {
                    return Err(bad(format!(
                        "the {compression} records decompress to {}{} bytes, not uncompressed_size {size}",
                        self.chunk.len().min(size as usize),
                        if self.chunk.len() as u64 > size { "+" } else { "" }
                    )));
                }
                self.at = 0;
                self.chunk_end = self.chunk.len();
            }
            other => return Err(bad(format!("compression '{other}' (MCAP readers know zstd and lz4)"))),
        }
        if crc != 0 && crc32fast::hash(&self.chunk[self.at..self.chunk_end]) != crc {
            return Err(bad("the records do not match uncompressed_crc".into()));
        }
        self.chunk_pos = pos;
        Ok(())
    }

    /// A Message record's body: Some(log time) when it is on topic `want`.
    fn message_record(
        &mut self,
        body: std::ops::Range<usize>,
        inside: In,
        want: usize,
        place: u64,
    ) -> Result<Option<i64>> {
        let buf = if inside == In::Chunk { &self.chunk } else { &self.single };
        let mut b = Body::new(&buf[body.clone()]);
        let bad = |p: String| Error::format(&self.path, format!("message at byte {place}"), p);
        let ch = b.u16("channel id").map_err(bad)?;
        b.u32("sequence").map_err(bad)?;
        let log = b.u64("log_time").map_err(bad)?;
        b.u64("publish_time").map_err(bad)?;
        let data_start = body.start + b.pos;
        let Some(&t) = self.channels.get(&ch) else {
            return Err(bad(format!(
                "a message on channel {ch}, which no channel record defines"
            )));
        };
        if self.counting {
            self.topics[t].count += 1;
        }
        if t != want {
            return Ok(None);
        }
        self.msg = data_start..body.end;
        self.msg_in = inside;
        self.msg_place = place;
        Ok(Some(log.min(i64::MAX as u64) as i64))
    }
}

impl Container for McapReader {
    fn topics(&self) -> &[Topic] {
        &self.topics
    }

    fn next(&mut self, want: usize) -> Result<Option<i64>> {
        loop {
            while self.at < self.chunk_end {
                let at = self.at;
                let c = &self.chunk[..self.chunk_end];
                let place = self.chunk_pos;
                if c.len() - at < 9 {
                    return Err(Error::format(
                        &self.path,
                        format!("chunk at byte {place}"),
                        "a record cut at the chunk's end",
                    ));
                }
                let op = c[at];
                let n = u64::from_le_bytes(c[at + 1..at + 9].try_into().expect("8 bytes"));
                if n > (c.len() - at - 9) as u64 {
                    return Err(Error::format(
                        &self.path,
                        format!("chunk at byte {place}, record at chunk byte {at}"),
                        format!("a body of {n} bytes past the chunk's end"),
                    ));
                }
                let body = at + 9..at + 9 + n as usize;
                self.at = body.end;
                match op {
                    0x05 => {
                        if let Some(t) = self.message_record(body, In::Chunk, want, place)? {
                            return Ok(Some(t));
                        }
                    }
                    0x03 | 0x04 => {
                        let b = self.chunk[body].to_vec();
                        self.definition_record(op, &b, &format!("chunk at byte {place}"))?;
                    }
                    _ => {}
                }
            }
            if self.pos >= self.end {
                return Ok(None);
            }
            let pos = self.pos;
            let (op, n) = self.record_at(pos, self.end)?;
            self.pos = pos + 9 + n;
            match op {
                0x06 => self.load_chunk(pos, n)?,
                0x05 | 0x03 | 0x04 | 0x0C => {
                    self.read_single(pos, n)?;
                    match op {
                        0x05 => {
                            let len = self.single.len();
                            if let Some(t) = self.message_record(0..len, In::Single, want, pos)? {
                                return Ok(Some(t));
                            }
                        }
                        0x0C => {
                            let body = std::mem::take(&mut self.single);
                            let r = self.metadata(&body, pos);
                            self.single = body;
                            r?;
                        }
                        _ => {
                            let body = std::mem::take(&mut self.single);
                            let r = self.definition_record(op, &body, &format!("record at byte {pos}"));
                            self.single = body;
                            r?;
                        }
                    }
                }
                0x0F | 0x02 => {
                    self.pos = self.end;
                    return Ok(None);
                }
                _ => {}
            }
        }
    }

    fn message(&self) -> &[u8] {
        match self.msg_in {
            In::Chunk => &self.chunk[self.msg.clone()],
            In::Single => &self.single[self.msg.clone()],
        }
    }

    fn place(&self) -> String {
        match self.msg_in {
            In::Chunk => format!(
                "chunk at byte {}, message at chunk byte {}",
                self.chunk_pos, self.msg.start
            ),
            In::Single => format!("message at byte {}", self.msg_place),
        }
    }
}

fn eof(path: &std::path::Path, pos: u64, e: std::io::Error) -> Error {
    if e.kind() == std::io::ErrorKind::UnexpectedEof {
        Error::format(path, format!("byte {pos}"), "the file ends inside a record")
    } else {
        Error::io(path, e)
    }
}
