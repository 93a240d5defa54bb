//! The ROS 1 bag container, version 2.0: reader and writer.
//!
//! A bag is `#ROSBAG V2.0\n` and then records: a `u32` header length, the header (fields, each a `u32`
//! length and `name=value`, the value binary), a `u32` data length and the data. The header's `op` field
//! says what the record is:
//!
//! | op | record | header fields | data |
//! |---|---|---|---|
//! | `0x03` | bag header (padded to 4096 bytes) | `index_pos` u64, `conn_count` u32, `chunk_count` u32 | padding |
//! | `0x05` | chunk | `compression` (`none`, `bz2`, `lz4`), `size` u32 (uncompressed) | records (messages, connections) |
//! | `0x04` | index data (after each chunk) | `ver`, `conn`, `count` | (time, offset) pairs |
//! | `0x07` | connection | `conn` u32, `topic` | a connection header: `topic`, `type`, `md5sum`, `message_definition`, … |
//! | `0x02` | message data | `conn` u32, `time` (u32 s, u32 ns) | the serialised message |
//! | `0x06` | chunk info (at the end) | `ver`, `chunk_pos` u64, `start_time`, `end_time`, `count` u32 | (conn u32, count u32) pairs |
//!
//! The reader takes the connections and chunk infos from the index at `index_pos` (so topics and message
//! counts are known at open), then reads the chunks in file order, one at a time, skipping those without a
//! message of the chosen topic. Bags without an index (a recording that was cut off) are refused with the
//! fix (`rosbag reindex`). bz2 chunks are decompressed with the `bzip2` crate on its default back end,
//! libbz2-rs-sys (a pure-Rust port of libbzip2, no C library); lz4 chunks (`roslz4`, the LZ4 frame format)
//! with `lz4_flex`, already used here for AEDAT 4.
//!
//! The writer ([`BagSink`]) writes `dvs_msgs/EventArray` messages, the layout of ESIM, `rpg_dvs_ros` and
//! the Color Event Camera Dataset, on one topic (`/dvs/events`), one message per time window (see
//! [`BagSink`]), in uncompressed chunks with their index, so `rosbag` and `rosbags` read it with or
//! without the index. Our metadata travels as `chromadvs_*` fields of the connection header. APS frames,
//! when the stream has them, go to a second connection, `sensor_msgs/Image` on `/dvs/image_raw` (CED's
//! layout; see [`super::image`]), each after the events written before it.

use super::msgs::Ser;
use super::sink::{MessageSink, MessageWriter};
use super::{Container, Held, Topic, META_PREFIX};
use crate::error::{Error, Result};
use crate::formats::Input;
use crate::limits::Limits;
use std::collections::HashMap;
use std::io::{Read, Seek, SeekFrom};

/// The first bytes of a bag.
pub const MAGIC: &[u8] = b"#ROSBAG V2.0\n";
/// Largest record header read, bytes (connection headers with long definitions are a few KiB).
const MAX_HEADER: u32 = 1 << 20;

/// A record header's fields.
struct Fields<'a>(Vec<(&'a [u8], &'a [u8])>);

impl<'a> Fields<'a> {
    fn parse(b: &'a [u8]) -> std::result::Result<Fields<'a>, String> {
        let mut v = Vec::new();
        let mut i = 0usize;
        while i < b.len() {
            if b.len() - i < 4 {
                return Err(format!("a header field length cut at byte {i} of {}", b.len()));
            }
            let n = u32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]) as usize;
            i += 4;
            if n > b.len() - i {
                return Err(format!(
                    "a header field of {n} bytes at byte {i}, past the header's {}",
                    b.len()
                ));
            }
            let f = &b[i..i + n];
            i += n;
            let eq = f
                .iter()
                .position(|&c| c == b'=')
                .ok_or_else(|| format!("a header field without '=' at byte {}", i - n))?;
            v.push((&f[..eq], &f[eq + 1..]));
        }
        Ok(Fields(v))
    }

    fn get(&self, name: &str) -> Option<&'a [u8]> {
        self.0.iter().find(|(k, _)| *k == name.as_bytes()).map(|(_, v)| *v)
    }

    fn need(&self, name: &str) -> std::result::Result<&'a [u8], String> {
        self.get(name)
            .ok_or_else(|| format!("the record has no '{name}' field"))
    }

    fn u8(&self, name: &str) -> std::result::Result<u8, String> {
        let v = self.need(name)?;
        v.first()
            .copied()
            .filter(|_| v.len() == 1)
            .ok_or_else(|| format!("'{name}' is not 1 byte"))
    }

    fn u32(&self, name: &str) -> std::result::Result<u32, String> {
        let v = self.need(name)?;
        let a: [u8; 4] = v
            .try_into()
            .map_err(|_| format!("'{name}' is {} bytes, not 4", v.len()))?;
        Ok(u32::from_le_bytes(a))
    }

    fn u64(&self, name: &str) -> std::result::Result<u64, String> {
        let v = self.need(name)?;
        let a: [u8; 8] = v
            .try_into()
            .map_err(|_| format!("'{name}' is {} bytes, not 8", v.len()))?;
        Ok(u64::from_le_bytes(a))
    }

    fn time(&self, name: &str) -> std::result::Result<i64, String> {
        let v = self.u64(name)?;
        Ok((v & 0xFFFF_FFFF) as i64 * 1_000_000_000 + (v >> 32) as i64)
    }

    fn text(&self, name: &str) -> std::result::Result<String, String> {
        Ok(String::from_utf8_lossy(self.need(name)?).into_owned())
    }
}

/// One chunk from the index: its position and the messages per connection in it.
struct ChunkInfo {
    pos: u64,
    conns: Vec<(u32, u32)>,
}

/// Reads a ROS 1 bag, chunk by chunk.
pub struct BagReader {
    input: Input,
    topics: Vec<Topic>,
    conn_topic: HashMap<u32, usize>,
    chunks: Vec<ChunkInfo>,
    next_chunk: usize,
    /// The current chunk's records, decompressed.
    chunk: Vec<u8>,
    chunk_held: Held,
    /// Compressed bytes of the current chunk.
    raw: Vec<u8>,
    raw_held: Held,
    chunk_pos: u64,
    /// Next record in `chunk`.
    at: usize,
    msg: std::ops::Range<usize>,
    msg_at: usize,
    limits: Limits,
}

impl BagReader {
    /// Reads the bag header and the index.
    pub fn open(mut input: Input, limits: &Limits) -> Result<BagReader> {
        let path = input.path.clone();
        let mut magic = [0u8; 13];
        read_exact(&mut input, &mut magic, 0)?;
        if magic != MAGIC {
            if magic.starts_with(b"#ROSBAG V") {
                return Err(Error::format(
                    &path,
                    "byte 0",
                    format!(
                        "bag version '{}' (chromadvs reads version 2.0; `rosbag fix` converts older bags)",
                        String::from_utf8_lossy(&magic[9..12])
                    ),
                ));
            }
            return Err(Error::format(
                &path,
                "byte 0",
                "not a ROS 1 bag (no #ROSBAG V2.0 signature)",
            ));
        }
        let mut r = BagReader {
            input,
            topics: Vec::new(),
            conn_topic: HashMap::new(),
            chunks: Vec::new(),
            next_chunk: 0,
            chunk: Vec::new(),
            chunk_held: Held::new(limits),
            raw: Vec::new(),
            raw_held: Held::new(limits),
            chunk_pos: 0,
            at: 0,
            msg: 0..0,
            msg_at: 0,
            limits: limits.clone(),
        };
        let (hdr, _, next) = r.read_record(13, false)?;
        let f = Fields::parse(&hdr).map_err(|p| Error::format(&path, "bag header at byte 13", p))?;
        let bad = |p: String| Error::format(&path, "bag header at byte 13", p);
        if f.u8("op").map_err(bad)? != 0x03 {
            return Err(Error::format(
                &path,
                "byte 13",
                "the first record is not the bag header",
            ));
        }
        let index_pos = f.u64("index_pos").map_err(bad)?;
        if index_pos == 0 || index_pos < next || index_pos >= r.input.len {
            // An index past the end is a file cut short; a zero or backward one, a bag never indexed.
            let kind = if index_pos >= r.input.len {
                crate::error::ErrorKind::Truncated
            } else {
                crate::error::ErrorKind::Malformed
            };
            return Err(Error::format_of(
                kind,
                &path,
                "bag header at byte 13",
                format!(
                    "index_pos {index_pos} is not in the file: the bag has no index (a recording cut off?); \
                     run `rosbag reindex` on it"
                ),
            ));
        }
        // The index: connections, then chunk infos.
        let mut pos = index_pos;
        let mut by_name: HashMap<String, usize> = HashMap::new();
        while pos < r.input.len {
            let (hdr, data, next) = r.read_record(pos, true)?;
            let place = format!("index record at byte {pos}");
            let f = Fields::parse(&hdr).map_err(|p| Error::format(&path, &place, p))?;
            let bad = |p: String| Error::format(&path, &place, p);
            match f.u8("op").map_err(bad)? {
                0x07 => {
                    let conn = f.u32("conn").map_err(bad)?;
                    let topic = f.text("topic").map_err(bad)?;
                    let ch = Fields::parse(&data)
                        .map_err(|p| Error::format(&path, format!("{place}, connection header"), p))?;
                    let msg_type = ch.text("type").map_err(bad)?;
                    let definition = ch
                        .get("message_definition")
                        .map(|v| String::from_utf8_lossy(v).into_owned());
                    let meta: Vec<(String, String)> =
                        ch.0.iter()
                            .filter_map(|(k, v)| {
                                let k = std::str::from_utf8(k).ok()?.strip_prefix(META_PREFIX)?;
                                Some((k.to_string(), String::from_utf8_lossy(v).into_owned()))
                            })
                            .collect();
                    let i = *by_name.entry(topic.clone()).or_insert_with(|| {
                        r.topics.push(Topic {
                            name: topic.clone(),
                            msg_type: msg_type.clone(),
                            ser: Ser::Ros1,
                            definition: definition.clone().unwrap_or_default(),
                            count: 0,
                            meta: meta.clone(),
                        });
                        r.topics.len() - 1
                    });
                    if r.topics[i].msg_type != msg_type {
                        return Err(bad(format!(
                            "topic {topic} has connections of two types, {} and {msg_type}",
                            r.topics[i].msg_type
                        )));
                    }
                    r.conn_topic.insert(conn, i);
                }
                0x06 => {
                    let chunk_pos = f.u64("chunk_pos").map_err(bad)?;
                    let count = f.u32("count").map_err(bad)? as usize;
                    if count.checked_mul(8) != Some(data.len()) {
                        return Err(bad(format!(
                            "{count} connections in {} bytes of chunk info",
                            data.len()
                        )));
                    }
                    let conns = data
                        .chunks_exact(8)
                        .map(|c| {
                            (
                                u32::from_le_bytes([c[0], c[1], c[2], c[3]]),
                                u32::from_le_bytes([c[4], c[5], c[6], c[7]]),
                            )
                        })
                        .collect();
                    if chunk_pos >= index_pos {
                        return Err(bad(format!("a chunk at byte {chunk_pos}, inside the index")));
                    }
                    r.chunks.push(ChunkInfo { pos: chunk_pos, conns });
                }
                _ => {}
            }
            pos = next;
        }
        r.chunks.sort_by_key(|c| c.pos);
        for c in &r.chunks {
            for &(conn, n) in &c.conns {
                let i = *r.conn_topic.get(&conn).ok_or_else(|| {
                    Error::format(
                        &path,
                        format!("chunk info for byte {}", c.pos),
                        format!("unknown connection {conn}"),
                    )
                })?;
                r.topics[i].count += n as u64;
            }
        }
        Ok(r)
    }

    /// Reads the record at `pos`: its header, its data (when `data`, else skipped) and the next record's
    /// position.
    fn read_record(&mut self, pos: u64, data: bool) -> Result<(Vec<u8>, Vec<u8>, u64)> {
        let path = self.input.path.clone();
        let len = self.input.len;
        let place = || format!("record at byte {pos}");
        let mut n4 = [0u8; 4];
        self.seek(pos)?;
        read_exact(&mut self.input, &mut n4, pos)?;
        let hl = u32::from_le_bytes(n4);
        if hl > MAX_HEADER || hl as u64 > len - pos - 4 {
            return Err(Error::format(
                &path,
                place(),
                format!("a header of {hl} bytes, past the file's end or too long"),
            ));
        }
        let mut hdr = vec![0u8; hl as usize];
        read_exact(&mut self.input, &mut hdr, pos + 4)?;
        read_exact(&mut self.input, &mut n4, pos + 4 + hl as u64)?;
        let dl = u32::from_le_bytes(n4) as u64;
        let data_at = pos + 8 + hl as u64;
        if dl > len - data_at.min(len) {
            return Err(Error::format(
                &path,
                place(),
                format!("{dl} bytes of data, past the file's end"),
            ));
        }
        let mut d = Vec::new();
        if data {
            self.limits
                .reserve(dl, format!("{}: a bag record of {dl} bytes", path.display()))?;
            d.resize(dl as usize, 0);
            let r = read_exact(&mut self.input, &mut d, data_at);
            self.limits.free(dl);
            r?;
        }
        Ok((hdr, d, data_at + dl))
    }

    fn seek(&mut self, pos: u64) -> Result<()> {
        self.input
            .reader
            .seek(SeekFrom::Start(pos))
            .map_err(|e| Error::io(&self.input.path, e))?;
        Ok(())
    }

    /// Loads chunk `k` into `chunk`.
    fn load_chunk(&mut self, k: usize) -> Result<()> {
        let path = self.input.path.clone();
        let pos = self.chunks[k].pos;
        let place = format!("chunk at byte {pos}");
        let (hdr, _, next) = self.read_record(pos, false)?;
        let f = Fields::parse(&hdr).map_err(|p| Error::format(&path, &place, p))?;
        let bad = |p: String| Error::format(&path, &place, p);
        if f.u8("op").map_err(bad)? != 0x05 {
            return Err(bad("the chunk info points at a record that is not a chunk".into()));
        }
        let compression = f.text("compression").map_err(bad)?;
        let size = f.u32("size").map_err(bad)? as u64;
        let data_at = pos + 8 + hdr.len() as u64;
        let dl = next - data_at;
        self.chunk_held.grow(size, || {
            format!("{}: a chunk of {size} bytes at byte {pos}", path.display())
        })?;
        self.chunk.clear();
        self.seek(data_at)?;
        match compression.as_str() {
            "none" => {
                if dl != size {
                    return Err(bad(format!(
                        "an uncompressed chunk of {dl} bytes says its size is {size}"
                    )));
                }
                self.chunk.resize(size as usize, 0);
                read_exact(&mut self.input, &mut self.chunk, data_at)?;
            }
            "bz2" | "lz4" => {
                self.raw_held.grow(dl, || {
                    format!("{}: a compressed chunk of {dl} bytes at byte {pos}", path.display())
                })?;
                self.raw.resize(dl as usize, 0);
                read_exact(&mut self.input, &mut self.raw, data_at)?;
                let raw = &self.raw[..];
                let r = if compression == "bz2" {
                    bzip2::read::BzDecoder::new(raw)
                        .take(size + 1)
                        .read_to_end(&mut self.chunk)
                } else {
                    lz4_flex::frame::FrameDecoder::new(raw)
                        .take(size + 1)
                        .read_to_end(&mut self.chunk)
                };
                r.map_err(|e| bad(format!("the {compression} data does not decompress: {e}")))?;
                if self.chunk.len() as u64 != size {
                    return Err(bad(format!(
                        "the {compression} data decompresses to {}{} bytes, not the {size} the chunk says",
                        self.chunk.len().min(size as usize),
                        if self.chunk.len() as u64 > size { "+" } else { "" }
                    )));
                }
            }
            other => return Err(bad(format!("compression '{other}' (bags use none, bz2 or lz4)"))),
        }
        self.chunk_pos = pos;
        self.at = 0;
        Ok(())
    }
}

impl Container for BagReader {
    fn topics(&self) -> &[Topic] {
        &self.topics
    }

    fn next(&mut self, want: &[usize]) -> Result<Option<(usize, i64)>> {
        loop {
            while self.at < self.chunk.len() {
                let c = &self.chunk;
                let at = self.at;
                let place = || format!("chunk at byte {}, record at chunk byte {at}", self.chunk_pos);
                let path = &self.input.path;
                let rd =
                    |i: usize| -> Option<u32> { c.get(i..i + 4).map(|s| u32::from_le_bytes([s[0], s[1], s[2], s[3]])) };
                let hl =
                    rd(at).ok_or_else(|| Error::format(path, place(), "a record cut at the chunk's end"))? as usize;
                let hdr = c.get(at + 4..(at + 4).saturating_add(hl)).ok_or_else(|| {
                    Error::format(path, place(), format!("a header of {hl} bytes past the chunk's end"))
                })?;
                let dl = rd(at + 4 + hl)
                    .ok_or_else(|| Error::format(path, place(), "a record cut at the chunk's end"))?
                    as usize;
                let d0 = at + 8 + hl;
                if dl > c.len() - d0.min(c.len()) {
                    return Err(Error::format(
                        path,
                        place(),
                        format!("{dl} bytes of data past the chunk's end"),
                    ));
                }
                self.at = d0 + dl;
                let f = Fields::parse(hdr).map_err(|p| Error::format(path, place(), p))?;
                let bad = |p: String| Error::format(path, place(), p);
                if f.u8("op").map_err(bad)? != 0x02 {
                    continue;
                }
                let conn = f.u32("conn").map_err(bad)?;
                let Some(&t) = self.conn_topic.get(&conn) else {
                    return Err(bad(format!(
                        "a message on connection {conn}, which the index does not list"
                    )));
                };
                if want.contains(&t) {
                    let time = f.time("time").map_err(bad)?;
                    self.msg = d0..d0 + dl;
                    self.msg_at = at;
                    return Ok(Some((t, time)));
                }
            }
            // The next chunk holding a message of the topic.
            let conn_topic = &self.conn_topic;
            let k = (self.next_chunk..self.chunks.len()).find(|&k| {
                self.chunks[k]
                    .conns
                    .iter()
                    .any(|&(c, n)| n > 0 && conn_topic.get(&c).is_some_and(|t| want.contains(t)))
            });
            let Some(k) = k else {
                self.chunk.clear();
                self.at = 0;
                self.next_chunk = self.chunks.len();
                return Ok(None);
            };
            self.load_chunk(k)?;
            self.next_chunk = k + 1;
        }
    }

    fn message(&self) -> &[u8] {
        &self.chunk[self.msg.clone()]
    }

    fn place(&self) -> String {
        format!(
            "chunk at byte {}, message record at chunk byte {}",
            self.chunk_pos, self.msg_at
        )
    }
}

fn read_exact(input: &mut Input, buf: &mut [u8], pos: u64) -> Result<()> {
    input.reader.read_exact(buf).map_err(|e| {
        if e.kind() == std::io::ErrorKind::UnexpectedEof {
            Error::truncated(
                &input.path,
                format!("byte {pos}"),
                format!("the file ends inside a {}-byte read", buf.len()),
            )
        } else {
            Error::io(&input.path, e)
        }
    })
}

/// Topic the writers put events on (rpg_dvs_ros' and ESIM's).
pub const DVS_TOPIC: &str = "/dvs/events";
/// Topic the writers put APS frames on (rpg_dvs_ros' and the Color Event Camera Dataset's).
pub const IMAGE_TOPIC: &str = "/dvs/image_raw";
/// Chunk size the writer aims at before compression (`rosbag record`'s default, 768 KiB).
const CHUNK_BYTES: usize = 768 << 10;

/// A record header from its fields.
fn record_header(fields: &[(&str, &[u8])]) -> Vec<u8> {
    let mut h = Vec::new();
    for (k, v) in fields {
        h.extend_from_slice(&((k.len() + 1 + v.len()) as u32).to_le_bytes());
        h.extend_from_slice(k.as_bytes());
        h.push(b'=');
        h.extend_from_slice(v);
    }
    h
}

/// Appends a record (header fields and data) to `out`.
fn push_record(out: &mut Vec<u8>, fields: &[(&str, &[u8])], data: &[u8]) {
    let h = record_header(fields);
    out.extend_from_slice(&(h.len() as u32).to_le_bytes());
    out.extend_from_slice(&h);
    out.extend_from_slice(&(data.len() as u32).to_le_bytes());
    out.extend_from_slice(data);
}

/// A ROS `time` field value (u32 s, u32 ns) from ns.
fn time_field(ns: i64) -> [u8; 8] {
    let s = (ns / 1_000_000_000) as u32;
    let n = (ns % 1_000_000_000) as u32;
    let mut b = [0u8; 8];
    b[..4].copy_from_slice(&s.to_le_bytes());
    b[4..].copy_from_slice(&n.to_le_bytes());
    b
}

/// Chunk compression the writer uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Compression {
    None,
    Lz4,
    Bz2,
}

/// A chunk written: position, start and end times, and (connection, messages) pairs.
type Written = (u64, i64, i64, Vec<(u32, u32)>);

/// One connection of the writer: its topic and connection header, whether the current chunk has its
/// connection record, and its (time, offset) index and message count in the current chunk.
struct Conn {
    topic: &'static str,
    header: Vec<u8>,
    in_chunk: bool,
    index: Vec<u8>,
    count: u32,
}

impl Conn {
    fn new(topic: &'static str, header: Vec<u8>) -> Conn {
        Conn {
            topic,
            header,
            in_chunk: false,
            index: Vec::new(),
            count: 0,
        }
    }
}

/// Writes a ROS 1 bag of `dvs_msgs/EventArray` messages on [`DVS_TOPIC`] and, when the stream has APS
/// frames, `sensor_msgs/Image` messages on [`IMAGE_TOPIC`] (see [`super::image`]: the raw mosaic as a
/// Bayer or mono image, stamped at the exposure start and logged at its end).
pub struct BagSink {
    file: crate::io::atomic::AtomicFile,
    path: std::path::PathBuf,
    info: crate::formats::StreamInfo,
    compression: Compression,
    /// The open message's events, serialised (13 bytes each) and counted, and its last time.
    events: Vec<u8>,
    n: u32,
    last_t: i64,
    seq: u32,
    /// The current chunk's records, its messages and time span.
    chunk: Vec<u8>,
    chunk_msgs: u32,
    span: (i64, i64),
    /// Bytes written so far.
    pos: u64,
    /// (position, start, end, (connection, messages) pairs) per chunk written.
    infos: Vec<Written>,
    /// Connection 0, the events; connection 1, the frames (made at the first frame).
    conns: Vec<Conn>,
    /// The frames' encoding and bits (all frames of a bag share them), and the next image's seq.
    image_enc: Option<(String, u32)>,
    image_seq: u32,
    scratch: Vec<u8>,
}

/// Creates a bag writer (`compression`: `none`, the default, `lz4` or `bz2`).
pub fn create(
    path: &std::path::Path,
    info: &crate::formats::StreamInfo,
    opts: &crate::formats::SinkOptions,
) -> Result<Box<dyn crate::formats::EventSink>> {
    use crate::formats::Compression as C;
    let format = crate::formats::Format::Bag;
    let compression = match C::check(opts.compression, format)? {
        C::None => Compression::None,
        C::Lz4 => Compression::Lz4,
        C::Bz2 => Compression::Bz2,
        other => return Err(other.refused(format)),
    };
    if info.width > u32::MAX as usize || info.width > 65_536 || info.height > 65_536 {
        return Err(Error::param("sensor size", "dvs_msgs/Event holds 16-bit coordinates"));
    }
    let mut file = crate::io::atomic::AtomicFile::create_seekable(path, &opts.outputs)?;
    let meta: Vec<(String, String)> = super::write_meta(info)
        .into_iter()
        .map(|(k, v)| (format!("{META_PREFIX}{k}"), v))
        .collect();
    let mut fields: Vec<(&str, &[u8])> = vec![
        ("topic", DVS_TOPIC.as_bytes()),
        ("type", b"dvs_msgs/EventArray"),
        ("md5sum", super::msgs::DVS_ARRAY_MD5.as_bytes()),
        ("message_definition", super::msgs::DVS_ARRAY_DEF.as_bytes()),
        ("callerid", b"/chromadvs"),
        ("latching", b"0"),
    ];
    for (k, v) in &meta {
        fields.push((k.as_str(), v.as_bytes()));
    }
    let conn = record_header(&fields);
    let mut head = MAGIC.to_vec();
    bag_header(&mut head, 0, 0, 0);
    use std::io::Write;
    file.write_all(&head).map_err(|e| Error::io(path, e))?;
    let sink = BagSink {
        file,
        path: path.to_path_buf(),
        info: info.clone(),
        compression,
        events: Vec::new(),
        n: 0,
        last_t: 0,
        seq: 0,
        chunk: Vec::with_capacity(CHUNK_BYTES + (1 << 16)),
        chunk_msgs: 0,
        span: (i64::MAX, i64::MIN),
        pos: head.len() as u64,
        infos: Vec::new(),
        conns: vec![Conn::new(DVS_TOPIC, conn)],
        image_enc: None,
        image_seq: 0,
        scratch: Vec::new(),
    };
    Ok(Box::new(MessageSink::new(
        sink,
        opts.message_split.unwrap_or_default(),
        path.to_path_buf(),
        info.clone(),
        u32::MAX as i64,
        "ROS time (0 to 2^32 s)",
    )))
}

/// The bag header record, padded to 4096 bytes.
fn bag_header(out: &mut Vec<u8>, index_pos: u64, conns: u32, chunks: u32) {
    let h = record_header(&[
        ("op", &[0x03]),
        ("index_pos", &index_pos.to_le_bytes()),
        ("conn_count", &conns.to_le_bytes()),
        ("chunk_count", &chunks.to_le_bytes()),
    ]);
    let pad = 4096 - 8 - h.len();
    out.extend_from_slice(&(h.len() as u32).to_le_bytes());
    out.extend_from_slice(&h);
    out.extend_from_slice(&(pad as u32).to_le_bytes());
    out.resize(out.len() + pad, b' ');
}

impl BagSink {
    fn connection_record(conn: u32, c: &Conn, out: &mut Vec<u8>) {
        push_record(
            out,
            &[
                ("op", &[0x07]),
                ("conn", &conn.to_le_bytes()),
                ("topic", c.topic.as_bytes()),
            ],
            &c.header,
        );
    }

    /// Puts a message record on connection `conn`, logged at `log_ns`, whose data is `parts` one after
    /// the other, into the chunk (after the connection record, the first time in a chunk).
    fn push_message(&mut self, conn: u32, log_ns: i64, parts: &[&[u8]]) -> Result<()> {
        let c = &mut self.conns[conn as usize];
        if !c.in_chunk {
            Self::connection_record(conn, c, &mut self.chunk);
            c.in_chunk = true;
        }
        let offset = self.chunk.len() as u32;
        let time = time_field(log_ns);
        let h = record_header(&[("op", &[0x02]), ("conn", &conn.to_le_bytes()), ("time", &time)]);
        self.chunk.extend_from_slice(&(h.len() as u32).to_le_bytes());
        self.chunk.extend_from_slice(&h);
        let len: usize = parts.iter().map(|p| p.len()).sum();
        self.chunk.extend_from_slice(&(len as u32).to_le_bytes());
        for p in parts {
            self.chunk.extend_from_slice(p);
        }
        c.index.extend_from_slice(&time);
        c.index.extend_from_slice(&offset.to_le_bytes());
        c.count += 1;
        self.chunk_msgs += 1;
        self.span = (self.span.0.min(log_ns), self.span.1.max(log_ns));
        if self.chunk.len() >= CHUNK_BYTES {
            self.flush_chunk()?;
        }
        Ok(())
    }

    /// Ends the open message: its record into the chunk.
    fn close_message(&mut self) -> Result<()> {
        if self.n == 0 {
            return Ok(());
        }
        let stamp = self.last_t * 1000;
        let mut m = super::msgs::Wr::new(Ser::Ros1, 32);
        m.header(self.seq, stamp);
        m.u32(self.info.height as u32);
        m.u32(self.info.width as u32);
        m.u32(self.n);
        let events = std::mem::take(&mut self.events);
        let r = self.push_message(0, stamp, &[&m.b, &events]);
        self.events = events;
        self.events.clear();
        self.seq = self.seq.wrapping_add(1);
        self.n = 0;
        r
    }

    /// Writes the current chunk and its index record.
    fn flush_chunk(&mut self) -> Result<()> {
        if self.chunk_msgs == 0 {
            return Ok(());
        }
        let size = self.chunk.len() as u32;
        let (name, data): (&[u8], &[u8]) = match self.compression {
            Compression::None => (b"none", &self.chunk),
            Compression::Lz4 => {
                use std::io::Write;
                self.scratch.clear();
                let mut enc = lz4_flex::frame::FrameEncoder::new(std::mem::take(&mut self.scratch));
                enc.write_all(&self.chunk).map_err(|e| Error::io(&self.path, e))?;
                self.scratch = enc
                    .finish()
                    .map_err(|e| Error::io(&self.path, std::io::Error::other(e)))?;
                (b"lz4", &self.scratch)
            }
            Compression::Bz2 => {
                use std::io::Write;
                self.scratch.clear();
                let mut enc =
                    bzip2::write::BzEncoder::new(std::mem::take(&mut self.scratch), bzip2::Compression::default());
                enc.write_all(&self.chunk).map_err(|e| Error::io(&self.path, e))?;
                self.scratch = enc.finish().map_err(|e| Error::io(&self.path, e))?;
                (b"bz2", &self.scratch)
            }
        };
        // The chunk record's header, then its data straight from the buffer.
        let h = record_header(&[("op", &[0x05]), ("compression", name), ("size", &size.to_le_bytes())]);
        let mut out = Vec::with_capacity(h.len() + 8);
        out.extend_from_slice(&(h.len() as u32).to_le_bytes());
        out.extend_from_slice(&h);
        out.extend_from_slice(&(data.len() as u32).to_le_bytes());
        let chunk_pos = self.pos;
        {
            use std::io::Write;
            self.file.write_all(&out).map_err(|e| Error::io(&self.path, e))?;
            self.file.write_all(data).map_err(|e| Error::io(&self.path, e))?;
        }
        self.pos += (out.len() + data.len()) as u64;
        out.clear();
        let mut counts = Vec::new();
        for (k, c) in self.conns.iter_mut().enumerate() {
            if c.count > 0 {
                push_record(
                    &mut out,
                    &[
                        ("op", &[0x04]),
                        ("ver", &1u32.to_le_bytes()),
                        ("conn", &(k as u32).to_le_bytes()),
                        ("count", &c.count.to_le_bytes()),
                    ],
                    &c.index,
                );
                counts.push((k as u32, c.count));
            }
            c.index.clear();
            c.count = 0;
            c.in_chunk = false;
        }
        self.infos.push((chunk_pos, self.span.0, self.span.1, counts));
        self.write(&out)?;
        self.chunk.clear();
        self.chunk_msgs = 0;
        self.span = (i64::MAX, i64::MIN);
        Ok(())
    }

    fn write(&mut self, b: &[u8]) -> Result<()> {
        use std::io::Write;
        self.file.write_all(b).map_err(|e| Error::io(&self.path, e))?;
        self.pos += b.len() as u64;
        Ok(())
    }
}

impl MessageWriter for BagSink {
    fn add_events(&mut self, b: &crate::event::EventBatch, r: std::ops::Range<usize>) -> Result<()> {
        // 13 packed bytes per event: x, y, ts (u32 s, u32 ns), polarity.
        let at = self.events.len();
        self.events.resize(at + r.len() * 13, 0);
        let cols = b.t[r.clone()]
            .iter()
            .zip(&b.x[r.clone()])
            .zip(&b.y[r.clone()])
            .zip(&b.p[r.clone()]);
        for (e, (((&t, &x), &y), &p)) in self.events[at..].chunks_exact_mut(13).zip(cols) {
            let mut a = [0u8; 13];
            a[0..2].copy_from_slice(&x.to_le_bytes());
            a[2..4].copy_from_slice(&y.to_le_bytes());
            a[4..8].copy_from_slice(&((t / 1_000_000) as u32).to_le_bytes());
            a[8..12].copy_from_slice(&((t % 1_000_000 * 1000) as u32).to_le_bytes());
            a[12] = p as u8;
            e.copy_from_slice(&a);
        }
        if let Some(i) = r.clone().last() {
            self.last_t = b.t[i];
        }
        self.n += r.len() as u32;
        Ok(())
    }

    fn end_message(&mut self) -> Result<()> {
        self.close_message()
    }

    fn write_image(&mut self, f: &crate::event::ApsFrame) -> Result<()> {
        let (enc, _) = match &self.image_enc {
            Some(e) => e.clone(),
            None => {
                let enc = super::image::encoding_for(&self.info.cfa, f.bits);
                let bits = f.bits.to_string();
                let fields: Vec<(&str, &[u8])> = vec![
                    ("topic", IMAGE_TOPIC.as_bytes()),
                    ("type", super::image::IMAGE_TYPE.as_bytes()),
                    ("md5sum", super::image::IMAGE_MD5.as_bytes()),
                    ("message_definition", super::image::IMAGE_DEF.as_bytes()),
                    ("callerid", b"/chromadvs"),
                    ("latching", b"0"),
                    ("chromadvs_aps_bits", bits.as_bytes()),
                    ("chromadvs_aps_end", b"log_time"),
                ];
                self.conns.push(Conn::new(IMAGE_TOPIC, record_header(&fields)));
                self.image_enc = Some((enc, f.bits));
                self.image_enc.clone().expect("set")
            }
        };
        let m = super::image::write_image(Ser::Ros1, self.image_seq, f, &enc);
        self.image_seq = self.image_seq.wrapping_add(1);
        self.push_message(1, f.t_end_us * 1000, &[&m])
    }

    fn finish(mut self) -> Result<()> {
        self.flush_chunk()?;
        let index_pos = self.pos;
        let mut out = Vec::new();
        for (k, c) in self.conns.iter().enumerate() {
            Self::connection_record(k as u32, c, &mut out);
        }
        for (pos, start, end, counts) in &self.infos {
            let mut data = Vec::with_capacity(8 * counts.len());
            for (conn, n) in counts {
                data.extend_from_slice(&conn.to_le_bytes());
                data.extend_from_slice(&n.to_le_bytes());
            }
            push_record(
                &mut out,
                &[
                    ("op", &[0x06]),
                    ("ver", &1u32.to_le_bytes()),
                    ("chunk_pos", &pos.to_le_bytes()),
                    ("start_time", &time_field(*start)),
                    ("end_time", &time_field(*end)),
                    ("count", &(counts.len() as u32).to_le_bytes()),
                ],
                &data,
            );
        }
        self.write(&out)?;
        let mut head = Vec::new();
        bag_header(&mut head, index_pos, self.conns.len() as u32, self.infos.len() as u32);
        use std::io::{Seek, Write};
        let path = self.path.clone();
        self.file
            .seek(SeekFrom::Start(MAGIC.len() as u64))
            .map_err(|e| Error::io(&path, e))?;
        self.file.write_all(&head).map_err(|e| Error::io(&path, e))?;
        self.file.commit()
    }
}
