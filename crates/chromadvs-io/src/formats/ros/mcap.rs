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
//! binds the C liblz4. The records needed here are the ten above: the reader is about 500 lines.
//!
//! The writer ([`McapSink`]) puts the events on channel 1 and, when the stream has APS frames,
//! `sensor_msgs/msg/Image` messages on channel 2 (`/dvs/image_raw`, see [`super::image`]), whose schema and
//! channel records open the chunk of the first frame; each chunk has one message index per channel.

use super::msgs::Ser;
use super::sink::{MessageSink, MessageWriter};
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
                while r.next(&[])?.is_some() {}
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
        // A section that ends at the end of the file ends there because the file was cut short.
        let kind = if stop >= self.input.len {
            crate::error::ErrorKind::Truncated
        } else {
            crate::error::ErrorKind::Malformed
        };
        if stop < pos + 9 {
            return Err(Error::format_of(
                kind,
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
            return Err(Error::format_of(
                kind,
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
            while self.next(&[])?.is_some() {}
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

    /// A Message record's body: Some((topic, log time)) when it is on one of the topics `want`.
    fn message_record(
        &mut self,
        body: std::ops::Range<usize>,
        inside: In,
        want: &[usize],
        place: u64,
    ) -> Result<Option<(usize, i64)>> {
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
        if !want.contains(&t) {
            return Ok(None);
        }
        self.msg = data_start..body.end;
        self.msg_in = inside;
        self.msg_place = place;
        Ok(Some((t, log.min(i64::MAX as u64) as i64)))
    }
}

impl Container for McapReader {
    fn topics(&self) -> &[Topic] {
        &self.topics
    }

    fn next(&mut self, want: &[usize]) -> Result<Option<(usize, i64)>> {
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
        Error::truncated(path, format!("byte {pos}"), "the file ends inside a record")
    } else {
        Error::io(path, e)
    }
}

/// Topic the MCAP writer puts `EventPacket`s on (the ROS 2 drivers').
pub const PACKET_TOPIC: &str = "/event_camera/events";
/// Chunk size the writer aims at before compression, bytes.
const CHUNK_BYTES: usize = 1 << 20;

/// What the MCAP writer's messages are.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum McapMessages {
    /// `event_camera_msgs/msg/EventPacket`, encoding `evt3`.
    PacketEvt3,
    /// `dvs_msgs/msg/EventArray`.
    DvsArray,
}

/// Chunk compression of the MCAP writer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Compression {
    None,
    Zstd,
    Lz4,
}

/// A chunk index entry: (start, end, chunk offset, chunk length, message index length, compressed and
/// uncompressed size), and the (channel, message index offset) pairs.
type ChunkEntry = ([u64; 7], Vec<(u16, u64)>);

/// Writes an MCAP file (profile `ros2`, CDR messages).
pub struct McapSink {
    file: crate::io::atomic::AtomicFile,
    path: PathBuf,
    info: crate::formats::StreamInfo,
    kind: McapMessages,
    compression: Compression,
    /// The open message's payload (evt3 words, or serialised dvs events) and its events and times.
    payload: Vec<u8>,
    n: u32,
    first_t: i64,
    last_t: i64,
    evt3: Option<crate::formats::evt3::WordEncoder>,
    seq: u32,
    /// The current chunk's records, its message index entries (channel, log time, offset) and time span.
    chunk: Vec<u8>,
    index: Vec<(u16, u64, u64)>,
    span: (u64, u64),
    pos: u64,
    /// Chunk index entries: (start, end, chunk offset, chunk length, message index length, compressed
    /// and uncompressed size) and the (channel, message index offset) pairs.
    chunks: Vec<ChunkEntry>,
    /// Messages per channel (1: events, 2: frames).
    messages: [u64; 2],
    time_span: (u64, u64),
    /// The frames' encoding and bits, once the first frame made channel 2, and the next image's seq.
    image_enc: Option<(String, u32)>,
    image_seq: u32,
    scratch: Vec<u8>,
}

fn put_str(b: &mut Vec<u8>, s: &str) {
    b.extend_from_slice(&(s.len() as u32).to_le_bytes());
    b.extend_from_slice(s.as_bytes());
}

fn put_record(out: &mut Vec<u8>, op: u8, body: &[u8]) {
    out.push(op);
    out.extend_from_slice(&(body.len() as u64).to_le_bytes());
    out.extend_from_slice(body);
}

fn string_map(pairs: &[(String, String)]) -> Vec<u8> {
    let mut m = Vec::new();
    for (k, v) in pairs {
        put_str(&mut m, k);
        put_str(&mut m, v);
    }
    let mut b = (m.len() as u32).to_le_bytes().to_vec();
    b.extend_from_slice(&m);
    b
}

/// Creates an MCAP writer of `kind` messages (`compression`: `none`, the default, `zstd` or `lz4`).
pub fn create(
    path: &std::path::Path,
    info: &crate::formats::StreamInfo,
    opts: &crate::formats::SinkOptions,
    kind: McapMessages,
) -> Result<Box<dyn crate::formats::EventSink>> {
    use crate::formats::Compression as C;
    let format = match kind {
        McapMessages::PacketEvt3 => crate::formats::Format::Mcap,
        McapMessages::DvsArray => crate::formats::Format::McapDvs,
    };
    let compression = match C::check(opts.compression, format)? {
        C::None => Compression::None,
        C::Zstd => Compression::Zstd,
        C::Lz4 => Compression::Lz4,
        other => return Err(other.refused(format)),
    };
    let evt3 = match kind {
        McapMessages::PacketEvt3 => {
            crate::formats::prophesee::check_sensor_side(info, crate::formats::evt3::MAX_SIDE, "EVT 3.0")?;
            Some(crate::formats::evt3::WordEncoder::new(info.width, info.height))
        }
        McapMessages::DvsArray => {
            if info.width > 65_536 || info.height > 65_536 {
                return Err(Error::param("sensor size", "dvs_msgs/Event holds 16-bit coordinates"));
            }
            None
        }
    };
    let file = crate::io::atomic::AtomicFile::create(path, &opts.outputs)?;
    let mut s = McapSink {
        file,
        path: path.to_path_buf(),
        info: info.clone(),
        kind,
        compression,
        payload: Vec::new(),
        n: 0,
        first_t: 0,
        last_t: 0,
        evt3,
        seq: 0,
        chunk: Vec::with_capacity(CHUNK_BYTES + (1 << 16)),
        index: Vec::new(),
        span: (u64::MAX, 0),
        pos: 0,
        chunks: Vec::new(),
        messages: [0; 2],
        time_span: (u64::MAX, 0),
        image_enc: None,
        image_seq: 0,
        scratch: Vec::new(),
    };
    let mut out = MAGIC.to_vec();
    let mut h = Vec::new();
    put_str(&mut h, "ros2");
    put_str(&mut h, &format!("chromadvs {}", env!("CARGO_PKG_VERSION")));
    put_record(&mut out, 0x01, &h);
    s.definitions(&mut out);
    s.write(&out)?;
    Ok(Box::new(MessageSink::new(
        s,
        opts.message_split.unwrap_or_default(),
        path.to_path_buf(),
        info.clone(),
        i32::MAX as i64,
        "ROS 2 time (0 to 2^31 s)",
    )))
}

/// The Schema and Channel records of the frames (schema and channel 2).
fn image_definitions(out: &mut Vec<u8>) {
    let mut b = 2u16.to_le_bytes().to_vec();
    put_str(&mut b, "sensor_msgs/msg/Image");
    put_str(&mut b, "ros2msg");
    put_str(&mut b, super::image::IMAGE_DEF_ROS2);
    put_record(out, 0x03, &b);
    let mut b = 2u16.to_le_bytes().to_vec();
    b.extend_from_slice(&2u16.to_le_bytes());
    put_str(&mut b, super::bag::IMAGE_TOPIC);
    put_str(&mut b, "cdr");
    b.extend_from_slice(&string_map(&[]));
    put_record(out, 0x04, &b);
}

impl McapSink {
    /// The Schema and Channel records.
    fn definitions(&self, out: &mut Vec<u8>) {
        let (name, def, topic) = match self.kind {
            McapMessages::PacketEvt3 => (
                "event_camera_msgs/msg/EventPacket",
                super::msgs::PACKET_DEF_ROS2,
                PACKET_TOPIC,
            ),
            McapMessages::DvsArray => (
                "dvs_msgs/msg/EventArray",
                super::msgs::DVS_ARRAY_DEF_ROS2,
                super::bag::DVS_TOPIC,
            ),
        };
        let mut b = 1u16.to_le_bytes().to_vec();
        put_str(&mut b, name);
        put_str(&mut b, "ros2msg");
        put_str(&mut b, def);
        put_record(out, 0x03, &b);
        let mut b = 1u16.to_le_bytes().to_vec();
        b.extend_from_slice(&1u16.to_le_bytes());
        put_str(&mut b, topic);
        put_str(&mut b, "cdr");
        b.extend_from_slice(&string_map(&[]));
        put_record(out, 0x04, &b);
        if self.image_enc.is_some() {
            image_definitions(out);
        }
    }

    fn write(&mut self, b: &[u8]) -> Result<()> {
        use std::io::Write;
        self.file.write_all(b).map_err(|e| Error::io(&self.path, e))?;
        self.pos += b.len() as u64;
        Ok(())
    }

    /// Ends the open message: its Message record into the chunk.
    fn close_message(&mut self) -> Result<()> {
        if self.n == 0 {
            return Ok(());
        }
        let stamp = self.first_t * 1000;
        // The CDR message up to its payload; the payload is copied once, into the chunk.
        let mut m = super::msgs::Wr::new(Ser::Cdr, 64);
        m.header(self.seq, stamp);
        m.u32(self.info.height as u32);
        m.u32(self.info.width as u32);
        match self.kind {
            McapMessages::PacketEvt3 => {
                let enc = self.evt3.as_mut().expect("an evt3 encoder");
                enc.flush(&mut self.payload);
                m.u64(self.seq as u64);
                m.u64(0); // time_base: unused by evt3
                m.string("evt3");
                m.u8(0);
                m.u32(self.payload.len() as u32);
            }
            McapMessages::DvsArray => {
                m.u32(self.n);
                // The events were aligned from a 4-aligned start, which the count's end always is.
                debug_assert_eq!((m.b.len() - 4) % 4, 0);
            }
        }
        let log = (self.last_t * 1000) as u64;
        let payload = std::mem::take(&mut self.payload);
        let seq = self.seq;
        let r = self.push_message(1, seq, log, &[&m.b, &payload]);
        self.payload = payload;
        self.payload.clear();
        self.seq = self.seq.wrapping_add(1);
        self.n = 0;
        r
    }

    /// Puts a Message record on `channel` (1 or 2), logged and published at `log` ns, whose data is
    /// `parts` one after the other, into the chunk.
    fn push_message(&mut self, channel: u16, seq: u32, log: u64, parts: &[&[u8]]) -> Result<()> {
        let offset = self.chunk.len() as u64;
        let len: usize = parts.iter().map(|p| p.len()).sum();
        self.chunk.push(0x05);
        self.chunk.extend_from_slice(&((22 + len) as u64).to_le_bytes());
        self.chunk.extend_from_slice(&channel.to_le_bytes());
        self.chunk.extend_from_slice(&seq.to_le_bytes());
        self.chunk.extend_from_slice(&log.to_le_bytes());
        self.chunk.extend_from_slice(&log.to_le_bytes());
        for p in parts {
            self.chunk.extend_from_slice(p);
        }
        self.index.push((channel, log, offset));
        self.span = (self.span.0.min(log), self.span.1.max(log));
        self.messages[channel as usize - 1] += 1;
        if self.chunk.len() >= CHUNK_BYTES {
            self.flush_chunk()?;
        }
        Ok(())
    }

    fn flush_chunk(&mut self) -> Result<()> {
        if self.index.is_empty() {
            return Ok(());
        }
        let crc = crc32fast::hash(&self.chunk);
        let (name, data): (&str, &[u8]) = match self.compression {
            Compression::None => ("", &self.chunk),
            Compression::Zstd => {
                self.scratch = zstd::bulk::compress(&self.chunk, 3).map_err(|e| Error::io(&self.path, e))?;
                ("zstd", &self.scratch)
            }
            Compression::Lz4 => {
                use std::io::Write;
                self.scratch.clear();
                let mut enc = lz4_flex::frame::FrameEncoder::new(std::mem::take(&mut self.scratch));
                enc.write_all(&self.chunk).map_err(|e| Error::io(&self.path, e))?;
                self.scratch = enc
                    .finish()
                    .map_err(|e| Error::io(&self.path, std::io::Error::other(e)))?;
                ("lz4", &self.scratch)
            }
        };
        let mut b = Vec::with_capacity(64);
        b.extend_from_slice(&self.span.0.to_le_bytes());
        b.extend_from_slice(&self.span.1.to_le_bytes());
        b.extend_from_slice(&(self.chunk.len() as u64).to_le_bytes());
        b.extend_from_slice(&crc.to_le_bytes());
        put_str(&mut b, name);
        b.extend_from_slice(&(data.len() as u64).to_le_bytes());
        let compressed = data.len() as u64;
        let head_len = b.len();
        let mut out = Vec::with_capacity(16 * self.index.len() + 32);
        out.push(0x06);
        out.extend_from_slice(&((head_len + data.len()) as u64).to_le_bytes());
        out.extend_from_slice(&b);
        let chunk_pos = self.pos;
        {
            use std::io::Write;
            self.file.write_all(&out).map_err(|e| Error::io(&self.path, e))?;
            self.file.write_all(data).map_err(|e| Error::io(&self.path, e))?;
        }
        let chunk_len = (out.len() + data.len()) as u64;
        self.pos += chunk_len;
        out.clear();
        // A message index per channel with messages in the chunk.
        let mut offsets = Vec::new();
        for ch in [1u16, 2] {
            let entries: Vec<(u64, u64)> = self
                .index
                .iter()
                .filter(|e| e.0 == ch)
                .map(|&(_, t, o)| (t, o))
                .collect();
            if entries.is_empty() {
                continue;
            }
            offsets.push((ch, chunk_pos + chunk_len + out.len() as u64));
            let mut mi = ch.to_le_bytes().to_vec();
            mi.extend_from_slice(&((entries.len() * 16) as u32).to_le_bytes());
            for (t, o) in entries {
                mi.extend_from_slice(&t.to_le_bytes());
                mi.extend_from_slice(&o.to_le_bytes());
            }
            put_record(&mut out, 0x07, &mi);
        }
        let mi_len = out.len() as u64;
        self.chunks.push((
            [
                self.span.0,
                self.span.1,
                chunk_pos,
                chunk_len,
                mi_len,
                compressed,
                self.chunk.len() as u64,
            ],
            offsets,
        ));
        self.time_span = (self.time_span.0.min(self.span.0), self.time_span.1.max(self.span.1));
        self.write(&out)?;
        self.chunk.clear();
        self.index.clear();
        self.span = (u64::MAX, 0);
        Ok(())
    }
}

impl MessageWriter for McapSink {
    fn add_events(&mut self, b: &crate::event::EventBatch, r: std::ops::Range<usize>) -> Result<()> {
        let path = &self.path;
        {
            if let Some(i) = r.clone().next() {
                if self.n == 0 {
                    self.first_t = b.t[i];
                }
                self.last_t = b.t[r.end - 1];
            }
            match self.kind {
                McapMessages::PacketEvt3 => {
                    let enc = self.evt3.as_mut().expect("an evt3 encoder");
                    enc.encode(b, r.clone(), &mut self.payload, path)?;
                }
                McapMessages::DvsArray => {
                    // CDR alignment, counted from the payload's start (4-aligned in the message, after the
                    // count): x and y 2-aligned, sec and nanosec 4-aligned, then the polarity byte; so the
                    // first event takes 14 bytes with padding and the next ones 16, starting 2 bytes into a
                    // 4-byte word.
                    self.payload.reserve(r.len() * 16);
                    for i in r.clone() {
                        let t = b.t[i] * 1000;
                        let p = &mut self.payload;
                        if !p.len().is_multiple_of(2) {
                            p.push(0);
                        }
                        p.extend_from_slice(&b.x[i].to_le_bytes());
                        p.extend_from_slice(&b.y[i].to_le_bytes());
                        while !p.len().is_multiple_of(4) {
                            p.push(0);
                        }
                        p.extend_from_slice(&((t / 1_000_000_000) as u32).to_le_bytes());
                        p.extend_from_slice(&((t % 1_000_000_000) as u32).to_le_bytes());
                        p.push(b.p[i] as u8);
                    }
                }
            }
            self.n += r.len() as u32;
            Ok(())
        }
    }

    fn end_message(&mut self) -> Result<()> {
        self.close_message()
    }

    fn write_image(&mut self, f: &crate::event::ApsFrame) -> Result<()> {
        let (enc, _) = match &self.image_enc {
            Some(e) => e.clone(),
            None => {
                // Its schema and channel go into the chunk, before its first message.
                let mut defs = Vec::new();
                image_definitions(&mut defs);
                self.chunk.extend_from_slice(&defs);
                let e = (super::image::encoding_for(&self.info.cfa, f.bits), f.bits);
                self.image_enc = Some(e.clone());
                e
            }
        };
        let m = super::image::write_image(Ser::Cdr, self.image_seq, f, &enc);
        let seq = self.image_seq;
        self.image_seq = self.image_seq.wrapping_add(1);
        self.push_message(2, seq, (f.t_end_us * 1000) as u64, &[&m])
    }

    fn finish(mut self) -> Result<()> {
        self.flush_chunk()?;
        // Our metadata, with the evt3 time offset.
        let mut meta = super::write_meta(&self.info);
        if let Some(e) = &self.evt3 {
            meta.push(("evt3_t0_us".into(), e.t0().to_string()));
        }
        if let Some((_, bits)) = &self.image_enc {
            meta.push(("aps_bits".into(), bits.to_string()));
            meta.push(("aps_end".into(), "log_time".into()));
        }
        let mut b = Vec::new();
        put_str(&mut b, META_NAME);
        b.extend_from_slice(&string_map(&meta));
        let meta_at = self.pos;
        let mut out = Vec::new();
        put_record(&mut out, 0x0C, &b);
        let meta_len = out.len() as u64;
        put_record(&mut out, 0x0F, &0u32.to_le_bytes());
        self.write(&out)?;
        // The summary.
        let summary_start = self.pos;
        let mut out = Vec::new();
        self.definitions(&mut out);
        let channels: u16 = if self.image_enc.is_some() { 2 } else { 1 };
        let total: u64 = self.messages.iter().sum();
        let mut st = Vec::new();
        st.extend_from_slice(&total.to_le_bytes());
        st.extend_from_slice(&channels.to_le_bytes());
        st.extend_from_slice(&(channels as u32).to_le_bytes());
        st.extend_from_slice(&0u32.to_le_bytes());
        st.extend_from_slice(&1u32.to_le_bytes());
        st.extend_from_slice(&(self.chunks.len() as u32).to_le_bytes());
        let (t0, t1) = if total == 0 { (0, 0) } else { self.time_span };
        st.extend_from_slice(&t0.to_le_bytes());
        st.extend_from_slice(&t1.to_le_bytes());
        st.extend_from_slice(&(10 * channels as u32).to_le_bytes());
        for ch in 1..=channels {
            st.extend_from_slice(&ch.to_le_bytes());
            st.extend_from_slice(&self.messages[ch as usize - 1].to_le_bytes());
        }
        put_record(&mut out, 0x0B, &st);
        let mut mi = Vec::new();
        mi.extend_from_slice(&meta_at.to_le_bytes());
        mi.extend_from_slice(&meta_len.to_le_bytes());
        put_str(&mut mi, META_NAME);
        put_record(&mut out, 0x0D, &mi);
        let cname = match self.compression {
            Compression::None => "",
            Compression::Zstd => "zstd",
            Compression::Lz4 => "lz4",
        };
        for (c, offsets) in &self.chunks {
            let mut b = Vec::new();
            for v in &c[..4] {
                b.extend_from_slice(&v.to_le_bytes());
            }
            b.extend_from_slice(&((10 * offsets.len()) as u32).to_le_bytes());
            for (ch, off) in offsets {
                b.extend_from_slice(&ch.to_le_bytes());
                b.extend_from_slice(&off.to_le_bytes());
            }
            b.extend_from_slice(&c[4].to_le_bytes());
            put_str(&mut b, cname);
            b.extend_from_slice(&c[5].to_le_bytes());
            b.extend_from_slice(&c[6].to_le_bytes());
            put_record(&mut out, 0x08, &b);
        }
        let mut f = Vec::new();
        f.extend_from_slice(&summary_start.to_le_bytes());
        f.extend_from_slice(&0u64.to_le_bytes());
        f.extend_from_slice(&0u32.to_le_bytes());
        put_record(&mut out, 0x02, &f);
        out.extend_from_slice(MAGIC);
        self.write(&out)?;
        self.file.commit()
    }
}
