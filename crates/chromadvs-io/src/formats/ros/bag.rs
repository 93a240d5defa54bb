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
//! without the index. Our metadata travels as `chromadvs_*` fields of the connection header.

use super::msgs::Ser;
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
            return Err(Error::format(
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

    fn next(&mut self, want: usize) -> Result<Option<i64>> {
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
                if t == want {
                    let time = f.time("time").map_err(bad)?;
                    self.msg = d0..d0 + dl;
                    self.msg_at = at;
                    return Ok(Some(time));
                }
            }
            // The next chunk holding a message of the topic.
            let conn_topic = &self.conn_topic;
            let k = (self.next_chunk..self.chunks.len()).find(|&k| {
                self.chunks[k]
                    .conns
                    .iter()
                    .any(|&(c, n)| n > 0 && conn_topic.get(&c) == Some(&want))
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
            Error::format(
                &input.path,
                format!("byte {pos}"),
                format!("the file ends inside a {}-byte read", buf.len()),
            )
        } else {
            Error::io(&input.path, e)
        }
    })
}
