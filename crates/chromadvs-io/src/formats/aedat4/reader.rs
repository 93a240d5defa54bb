//! The AEDAT 4 reader: header and description at open, then packets streamed in file order.
//!
//! Packets are read sequentially in batches (at most [`BATCH_PACKETS`] packets or [`BATCH_BYTES`]
//! compressed bytes) and each batch is decompressed and decoded in parallel on the rayon pool while the
//! caller takes the events of the batch before it. Decoded packets are handed out in file order, so
//! events, frames and counts come out exactly as a sequential decoder would give them, and an error in
//! packet k is reported after the events of the packets before k. Inside a batch each packet may inflate
//! to at most [`BATCH_PACKET_LIMIT`] bytes; one that needs more is decoded on its own with the hard
//! limit [`MAX_PACKET_BYTES`]. So at most two batches of decoded data (about 128 MiB in the worst case,
//! a few MiB for DV's packets) or one large packet are held at a time.
//!
//! The file data table is not needed to read: packets run from the end of the IOHeader to the table's
//! position, or to the end of the file when the header has none (a recording cut before its table).
//! [`EventSource::seek_to_time`] uses the table when there is one and otherwise decodes forward.

use super::codec::{decompress, Compression, Inflate};
use super::description::{self, StreamDesc};
use super::schema::{self, EVENT_BYTES};
use super::MAGIC;
use crate::bytes::{le_i32, le_i64, le_u32};
use crate::error::{Error, ErrorKind, Result, ResultExt};
use crate::event::ApsFrame;
use crate::event::EventBatch;
use crate::formats::side::{ImuSample, Trigger};
use crate::formats::{apply_overrides, off_sensor, EventSource, Extras, Input, SourceOptions, StreamInfo};
use crate::limits::{Limits, Reservation};
use crate::sensor::Cfa;
use rayon::prelude::*;
use std::collections::VecDeque;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::mpsc::{sync_channel, Receiver};
use std::sync::Arc;

/// Largest IOHeader accepted, bytes (DV's are a few KiB).
pub(crate) const MAX_HEADER_BYTES: u64 = 16 << 20;
/// Largest packet accepted, compressed or decompressed, bytes.
pub(crate) const MAX_PACKET_BYTES: usize = 512 << 20;
/// Largest file data table accepted, compressed or decompressed, bytes.
pub(crate) const MAX_TABLE_BYTES: usize = 512 << 20;
/// Packets read ahead and decoded together.
pub(crate) const BATCH_PACKETS: usize = 32;
/// Compressed bytes read ahead (at least one packet is read whatever its size).
pub(crate) const BATCH_BYTES: u64 = 8 << 20;
/// Most bytes one packet of a parallel batch may inflate to.
pub(crate) const BATCH_PACKET_LIMIT: usize = 2 << 20;

/// What a stream's packets hold, as far as this reader cares.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    /// The event stream the reader returns.
    Events,
    /// The frame stream the reader returns.
    Frames,
    /// IMU samples (counted, and handed out with `side_streams`).
    Imu,
    /// Triggers (counted, and handed out with `side_streams`).
    Triggers,
    /// Anything else: packets counted in `Extras::skipped` under `labels[i]`.
    Skipped(usize),
}

/// A packet read from the file, not yet decoded.
struct RawPacket {
    /// File offset of its 8-byte header.
    offset: u64,
    stream: i32,
    kind: Kind,
    /// Compressed payload (empty for skipped kinds, which are never decompressed).
    bytes: Vec<u8>,
    /// `bytes`' memory, held against the run's budget until the packet is decoded.
    _held: Reservation,
}

/// One entry of the read-ahead queue: a packet, or the error that stopped reading.
enum Raw {
    Packet(RawPacket),
    Failed(u64, Error),
}

impl Raw {
    fn offset(&self) -> u64 {
        match self {
            Raw::Packet(p) => p.offset,
            Raw::Failed(at, _) => *at,
        }
    }
}

/// Decoded events of one packet, as columns.
#[derive(Default)]
struct Columns {
    t: Vec<i64>,
    x: Vec<u16>,
    y: Vec<u16>,
    p: Vec<bool>,
}

/// A decoded packet.
enum Item {
    Events(Columns),
    Frame(ApsFrame),
    Imu(Vec<ImuSample>),
    Triggers(Vec<Trigger>),
    /// `n` packets of the kind `labels[i]` describes.
    Skipped(usize, u64),
    /// A frame in a pixel format this reader does not convert.
    UnsupportedFrame,
}

/// A decoded packet (or its error) at its file offset, waiting to be handed out.
struct Ready {
    offset: u64,
    item: Result<Item>,
}

/// Why decoding one packet failed.
enum Fail {
    /// It inflates beyond the limit it was given (try again alone with a larger one).
    TooBig,
    Error(Error),
}

/// What decoding needs, shared with the decoding tasks.
struct Ctx {
    path: PathBuf,
    /// The run's memory budget.
    limits: Limits,
    codec: Compression,
    info: StreamInfo,
}

/// A batch of packets being decoded on the rayon pool.
struct InFlight {
    /// File offset of its first packet.
    offset: u64,
    rx: Receiver<Decoded>,
}

/// The packets of a batch with their decoding results, or the panic that stopped decoding them
/// (re-raised in the caller).
type Decoded = std::thread::Result<(Vec<Raw>, Vec<std::result::Result<Item, Fail>>)>;

/// Reads DV AEDAT 4.0 files.
pub(crate) struct Aedat4Source {
    path: PathBuf,
    ctx: Arc<Ctx>,
    reader: Box<dyn crate::formats::ReadSeek>,
    len: u64,
    /// Where the underlying reader is positioned.
    reader_pos: u64,
    info: StreamInfo,
    codec: Compression,
    streams: Vec<(i32, Kind)>,
    labels: Vec<String>,
    data_start: u64,
    /// End of the packets: the file data table's position, or the end of the file.
    data_end: u64,
    table_at: Option<u64>,
    /// File offset of the next packet to read.
    next_pos: u64,
    raw: VecDeque<Raw>,
    /// The batch after `ready`, being decoded while the caller takes `ready`.
    in_flight: Option<InFlight>,
    ready: VecDeque<Ready>,
    /// Events of `ready.front()` already handed out.
    cursor: usize,
    frames: Vec<ApsFrame>,
    frame_index: u64,
    extras: Extras,
    /// Keep IMU samples and triggers for `take_imu` / `take_triggers`.
    side_streams: bool,
    imu: Vec<ImuSample>,
    triggers: Vec<Trigger>,
    /// Set after an error has been returned: the stream ends there.
    done: bool,
}

fn place(at: u64) -> String {
    format!("byte {at}")
}

impl Aedat4Source {
    /// Reads the magic, the IOHeader and its description.
    pub(crate) fn open(input: Input, opts: &SourceOptions) -> Result<Aedat4Source> {
        let Input { path, mut reader, len } = input;
        let fmt = |at: u64, problem: String| Error::format(&path, place(at), problem);
        let mut head = [0u8; 18];
        let got = read_up_to(&mut reader, &mut head).at(&path)?;
        if got < MAGIC.len() || &head[..MAGIC.len()] != MAGIC {
            let shown = String::from_utf8_lossy(&head[..got.min(MAGIC.len())]).into_owned();
            return Err(fmt(
                0,
                format!("not an AEDAT 4.0 file: starts with {shown:?}, expected \"#!AER-DAT4.0\\r\\n\""),
            ));
        }
        if got < 18 {
            return Err(fmt(14, "the file ends before the IOHeader size".into()).with_kind(ErrorKind::Truncated));
        }
        let n = le_u32(&head, 14) as u64;
        if n > MAX_HEADER_BYTES || 18 + n > len {
            return Err(fmt(
                14,
                format!(
                    "IOHeader size {n} bytes is larger than {} (the file has {len} bytes)",
                    if n > MAX_HEADER_BYTES {
                        "the limit of 16 MiB".to_string()
                    } else {
                        "what remains".into()
                    }
                ),
            ));
        }
        let _held = opts
            .limits
            .hold(n + 4, format!("{}: byte 14: an IOHeader of {n} bytes", path.display()))?;
        let mut hb = Vec::with_capacity(n as usize + 4);
        hb.extend_from_slice(&head[14..18]);
        (&mut reader).take(n).read_to_end(&mut hb).at(&path)?;
        if hb.len() as u64 != n + 4 {
            return Err(fmt(18, "the file ends inside the IOHeader".into()).with_kind(ErrorKind::Truncated));
        }
        let h = schema::parse_io_header(&hb).map_err(|e| fmt(14, format!("IOHeader: {e}")))?;
        let codec = Compression::from_code(h.compression)
            .ok_or_else(|| fmt(14, format!("IOHeader: unknown compression code {}", h.compression)))?;
        let descs = description::parse(&h.description).map_err(|e| fmt(14, format!("IOHeader: {e}")))?;

        let data_start = 18 + n;
        let fdp = h.data_table_position;
        let (data_end, table_at) = if fdp >= data_start as i64 && (fdp as u64) < len {
            (fdp as u64, Some(fdp as u64))
        } else {
            // -1 (the writer did not finish) or past the end (a cut file): packets run to the end.
            (len, None)
        };

        let (info, streams, labels) = stream_info(&path, &descs, opts)?;
        let ctx = Arc::new(Ctx {
            path: path.clone(),
            limits: opts.limits.clone(),
            codec,
            info: info.clone(),
        });
        Ok(Aedat4Source {
            path,
            ctx,
            reader,
            len,
            reader_pos: data_start,
            info,
            codec,
            streams,
            labels,
            data_start,
            data_end,
            table_at,
            next_pos: data_start,
            raw: VecDeque::new(),
            in_flight: None,
            ready: VecDeque::new(),
            cursor: 0,
            frames: Vec::new(),
            frame_index: 0,
            extras: Extras::default(),
            side_streams: opts.side_streams,
            imu: Vec::new(),
            triggers: Vec::new(),
            done: false,
        })
    }

    fn kind_of(&self, stream: i32) -> Option<Kind> {
        self.streams.iter().find(|(id, _)| *id == stream).map(|&(_, k)| k)
    }

    fn seek_reader(&mut self, to: u64) -> Result<()> {
        if self.reader_pos != to {
            self.reader.seek(SeekFrom::Start(to)).at(&self.path)?;
            self.reader_pos = to;
        }
        Ok(())
    }

    /// Reads the next packets (bounded read-ahead) into `raw`. A malformed packet header or an I/O
    /// error ends reading with a [`Raw::Failed`] entry, reported after the packets before it.
    fn read_ahead(&mut self) {
        if let Err(e) = self.try_read_ahead() {
            self.raw.push_back(Raw::Failed(self.next_pos, e));
            self.next_pos = self.data_end;
        }
    }

    fn try_read_ahead(&mut self) -> Result<()> {
        let mut budget = BATCH_BYTES;
        let mut count = 0;
        while count < BATCH_PACKETS && budget > 0 && self.next_pos < self.data_end {
            let at = self.next_pos;
            let left = self.data_end - at;
            let end_name = if self.table_at.is_some() {
                "the file data table"
            } else {
                "the end of the file"
            };
            if left < 8 {
                self.fail_read(
                    at,
                    ErrorKind::Truncated,
                    format!("{left} bytes before {end_name}: truncated packet header"),
                );
                break;
            }
            self.seek_reader(at)?;
            let mut h = [0u8; 8];
            self.reader.read_exact(&mut h).at(&self.path)?;
            self.reader_pos += 8;
            let stream = le_i32(&h, 0);
            let size = le_u32(&h, 4) as u64;
            let Some(kind) = self.kind_of(stream) else {
                self.fail_read(
                    at,
                    ErrorKind::Malformed,
                    format!("packet of stream {stream}, which the stream description does not declare"),
                );
                break;
            };
            if size > left - 8 {
                // Past the end of the file: a cut recording; past the table: a corrupt size.
                let kind = if self.table_at.is_none() {
                    ErrorKind::Truncated
                } else {
                    ErrorKind::Malformed
                };
                self.fail_read(
                    at,
                    kind,
                    format!(
                        "packet of stream {stream} declares {size} bytes but only {} remain before {end_name}",
                        left - 8
                    ),
                );
                break;
            }
            if size > MAX_PACKET_BYTES as u64 {
                self.fail_read(
                    at,
                    ErrorKind::Malformed,
                    format!("packet of stream {stream} declares {size} bytes, over the 512 MiB limit"),
                );
                break;
            }
            let mut bytes = Vec::new();
            let mut held = Reservation::empty(&self.ctx.limits);
            if matches!(kind, Kind::Skipped(_)) {
                // Never decompressed: skip the payload.
                self.seek_reader(at + 8 + size)?;
            } else {
                let path = &self.path;
                if let Err(e) = held.grow_to(size, || {
                    format!(
                        "{}: byte {at}: a packet of stream {stream} of {size} bytes",
                        path.display()
                    )
                }) {
                    self.raw.push_back(Raw::Failed(at, e));
                    self.next_pos = self.data_end;
                    break;
                }
                bytes.reserve_exact(size as usize);
                (&mut self.reader).take(size).read_to_end(&mut bytes).at(&self.path)?;
                self.reader_pos += bytes.len() as u64;
                if bytes.len() as u64 != size {
                    // The file shrank under us.
                    self.fail_read(at, ErrorKind::Truncated, "the file ends inside this packet".into());
                    break;
                }
            }
            self.raw.push_back(Raw::Packet(RawPacket {
                offset: at,
                stream,
                kind,
                bytes,
                _held: held,
            }));
            self.next_pos = at + 8 + size;
            budget = budget.saturating_sub(size);
            count += 1;
        }
        Ok(())
    }

    fn fail_read(&mut self, at: u64, kind: ErrorKind, problem: String) {
        self.raw
            .push_back(Raw::Failed(at, Error::format_of(kind, &self.path, place(at), problem)));
        self.next_pos = self.data_end;
    }

    /// Moves the next decoded batch into `ready` (waiting for it if needed) and starts decoding the one
    /// after it, so decoding overlaps with the caller's use of the events. Returns false at the end.
    fn fill(&mut self) -> Result<bool> {
        if self.in_flight.is_none() {
            self.launch();
        }
        let Some(f) = self.in_flight.take() else {
            return Ok(false);
        };
        let (items, results) = match f.rx.recv().expect("the decoding task always answers") {
            Ok(v) => v,
            Err(panic) => std::panic::resume_unwind(panic),
        };
        self.accept(items, results);
        self.launch();
        Ok(true)
    }

    /// Reads the next batch of packets if none is waiting and hands it to the rayon pool.
    fn launch(&mut self) {
        if self.raw.is_empty() {
            self.read_ahead();
        }
        if self.raw.is_empty() {
            return;
        }
        let items: Vec<Raw> = self.raw.drain(..).collect();
        let offset = items[0].offset();
        let ctx = Arc::clone(&self.ctx);
        let (tx, rx) = sync_channel(1);
        let work = move || {
            let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                let results = decode_batch(&ctx, &items);
                (items, results)
            }));
            let _ = tx.send(r);
        };
        if rayon::current_thread_index().is_some() {
            // Inside the pool: waiting for a task queued behind us could deadlock a one-thread pool.
            work();
        } else {
            rayon::spawn(work);
        }
        self.in_flight = Some(InFlight { offset, rx });
    }

    /// Puts a decoded batch into `ready`, up to its first packet that needed more than the batch limit:
    /// that one is decoded again alone with the hard limit, and those after it go back to `raw`.
    fn accept(&mut self, items: Vec<Raw>, mut results: Vec<std::result::Result<Item, Fail>>) {
        let mut keep = results
            .iter()
            .position(|r| matches!(r, Err(Fail::TooBig)))
            .unwrap_or(items.len());
        // The packet decoded alone may inflate to the hard limit, or to what the run's budget has left.
        let room = (self.ctx.limits.available().min(MAX_PACKET_BYTES as u64)) as usize;
        if keep == 0 {
            results[0] = decode_raw(&self.ctx, &items[0], room, &mut Vec::new());
            keep = 1;
        }
        results.truncate(keep);
        let mut items = items.into_iter();
        for r in results {
            let raw = items.next().expect("one item per result");
            let offset = raw.offset();
            let item = match (r, raw) {
                (_, Raw::Failed(_, e)) => Err(e),
                (Ok(item), _) => Ok(item),
                (Err(Fail::Error(e)), _) => Err(e),
                (Err(Fail::TooBig), _) if room < MAX_PACKET_BYTES => Err(self.ctx.limits.exceeded(
                    room as u64 + 1,
                    format!(
                        "{}: {}: a packet inflating past {room} bytes",
                        self.path.display(),
                        place(offset)
                    ),
                )),
                (Err(Fail::TooBig), _) => Err(Error::format(
                    &self.path,
                    place(offset),
                    "packet inflates to more than the 512 MiB limit",
                )),
            };
            self.ready.push_back(Ready { offset, item });
        }
        for r in items.rev() {
            self.raw.push_front(r);
        }
    }

    /// File offset of the first packet not yet fully handed out.
    fn logical_pos(&self) -> u64 {
        self.ready
            .front()
            .map(|r| r.offset)
            .or_else(|| self.in_flight.as_ref().map(|f| f.offset))
            .or_else(|| self.raw.front().map(Raw::offset))
            .unwrap_or(self.next_pos)
    }

    /// Drops everything read ahead and continues reading at `to`.
    fn jump(&mut self, to: u64) {
        self.raw.clear();
        // A batch still being decoded finishes on its own; its result is dropped with the receiver.
        self.in_flight = None;
        self.ready.clear();
        self.cursor = 0;
        self.next_pos = to;
    }

    fn seek_with_table(&mut self, table_at: u64, t_us: i64) -> Result<()> {
        let n = self.len - table_at;
        let path = self.path.clone();
        let fmt = |problem: String| Error::format(&path, place(table_at), problem);
        if n > MAX_TABLE_BYTES as u64 {
            return Err(fmt(format!("file data table of {n} bytes is over the 512 MiB limit")));
        }
        let _held = self.ctx.limits.hold(
            n,
            format!(
                "{}: {}: a file data table of {n} bytes",
                path.display(),
                place(table_at)
            ),
        )?;
        self.seek_reader(table_at)?;
        let mut z = Vec::with_capacity(n as usize);
        (&mut self.reader).take(n).read_to_end(&mut z).at(&self.path)?;
        self.reader_pos += z.len() as u64;
        let mut scratch = Vec::new();
        let room = self.ctx.limits.available().min(MAX_TABLE_BYTES as u64) as usize;
        let limits = &self.ctx.limits;
        let buf = decompress(self.codec, &z, room, &mut scratch).map_err(|e| match e {
            Inflate::TooBig if room < MAX_TABLE_BYTES => limits.exceeded(
                room as u64 + 1,
                format!(
                    "{}: {}: a file data table inflating past {room} bytes",
                    path.display(),
                    place(table_at)
                ),
            ),
            Inflate::TooBig => fmt("file data table inflates to more than 512 MiB".into()),
            Inflate::Corrupt(m) => fmt(format!("file data table cannot be decompressed: {m}")),
        })?;
        let mut found: Option<schema::TableEntry> = None;
        let streams = &self.streams;
        schema::visit_data_table(buf, &mut |e| {
            let wanted = streams
                .iter()
                .any(|&(id, k)| id == e.stream && matches!(k, Kind::Events | Kind::Frames));
            if wanted && e.end_t >= t_us {
                found = Some(e);
                return false;
            }
            true
        })
        .map_err(|e| fmt(format!("file data table: {e}")))?;
        let target = match found {
            None => self.data_end,
            Some(e) => {
                let start = e.byte_offset - 8;
                let ok = start >= self.data_start as i64
                    && e.size >= 0
                    && (start as u64)
                        .checked_add(8 + e.size as u64)
                        .is_some_and(|end| end <= self.data_end);
                if !ok {
                    return Err(fmt(format!(
                        "file data table entry for byte {} (stream {}, {} bytes) lies outside the packets",
                        e.byte_offset, e.stream, e.size
                    )));
                }
                let start = start as u64;
                self.seek_reader(start)?;
                let mut h = [0u8; 8];
                self.reader.read_exact(&mut h).at(&self.path)?;
                self.reader_pos += 8;
                let (s, z) = (le_i32(&h, 0), le_i32(&h, 4));
                if (s, z) != (e.stream, e.size) {
                    return Err(fmt(format!(
                        "file data table says a packet of stream {} with {} bytes starts at byte {start}, \
                         but the packet there is of stream {s} with {z} bytes",
                        e.stream, e.size
                    )));
                }
                start
            }
        };
        if target > self.logical_pos() {
            self.jump(target);
        }
        Ok(())
    }

    fn seek_by_scanning(&mut self, t_us: i64) -> Result<()> {
        loop {
            if self.ready.is_empty() && !self.fill()? {
                return Ok(());
            }
            let front = self.ready.front().expect("filled");
            let before = match &front.item {
                Ok(Item::Events(c)) => c.t[self.cursor..].iter().max().is_none_or(|&m| m < t_us),
                Ok(Item::Frame(f)) => f.t_start_us < t_us,
                Ok(Item::Imu(_) | Item::Triggers(_) | Item::Skipped(..) | Item::UnsupportedFrame) => true,
                Err(_) => false,
            };
            if !before {
                return Ok(());
            }
            self.ready.pop_front();
            self.cursor = 0;
        }
    }
}

/// Reads into `buf` until it is full or the reader ends; returns the bytes read.
fn read_up_to(r: &mut dyn Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

/// Names of the kinds of skipped packets, indexed by [`Kind::Skipped`].
type Labels = Vec<String>;

/// Each stream's id and what it carries.
type StreamTable = Vec<(i32, Kind)>;

/// The sensor description and the stream table from the parsed description.
fn stream_info(path: &Path, descs: &[StreamDesc], opts: &SourceOptions) -> Result<(StreamInfo, StreamTable, Labels)> {
    let fmt = |problem: String| Error::format(path, place(14), problem);
    let events = descs.iter().find(|d| d.type_id == "EVTS");
    let frames = descs.iter().find(|d| d.type_id == "FRME");
    let mut labels: Vec<String> = Vec::new();
    let mut label = |s: String| -> usize {
        match labels.iter().position(|l| *l == s) {
            Some(i) => i,
            None => {
                labels.push(s);
                labels.len() - 1
            }
        }
    };
    let streams: Vec<(i32, Kind)> = descs
        .iter()
        .map(|d| {
            let k = match d.type_id.as_str() {
                "EVTS" if Some(d.id) == events.map(|e| e.id) => Kind::Events,
                "EVTS" => Kind::Skipped(label("event packets of other event streams".into())),
                "FRME" if Some(d.id) == frames.map(|f| f.id) => Kind::Frames,
                "FRME" => Kind::Skipped(label("frames of other frame streams".into())),
                "IMUS" => Kind::Imu,
                "TRIG" => Kind::Triggers,
                other => Kind::Skipped(label(format!("packets of type {other:?}"))),
            };
            (d.id, k)
        })
        .collect();
    let main = events.or(frames);
    let size = main.and_then(|d| d.size).or(frames.and_then(|d| d.size));
    let (width, height) = match (size, opts.sensor_size) {
        (_, Some(s)) => s,
        (Some(s), None) => s,
        (None, None) => {
            return Err(fmt(
                "the stream description gives no sensor size (sizeX, sizeY); pass --sensor-size".into(),
            ))
        }
    };
    if width == 0 || height == 0 || width > 65_536 || height > 65_536 {
        return Err(fmt(format!(
            "sensor size {width}x{height} (each side must be 1 to 65536)"
        )));
    }
    let mut info = StreamInfo::mono(width, height);
    let mut has_cfa = false;
    if let Some(d) = main {
        if let Some(cf) = &d.color_filter {
            info.cfa = Cfa::parse(cf).map_err(|e| fmt(format!("colorFilter: {e}")))?;
            has_cfa = true;
        }
        let ours = d.ours.clone().unwrap_or_default();
        info.sensor_name = ours.sensor_name.or(d.source.clone()).unwrap_or_default();
        info.theta_on = ours.theta_on.unwrap_or(0.0);
        info.theta_off = ours.theta_off.unwrap_or(0.0);
        info.tool = ours.tool.unwrap_or_else(|| d.module.clone());
        info.params = ours.params;
    } else {
        info.tool = String::new();
    }
    Ok((apply_overrides(info, opts, has_cfa), streams, labels))
}

/// Decodes a batch of read-ahead entries in parallel, each allowed to inflate to [`BATCH_PACKET_LIMIT`].
fn decode_batch(ctx: &Ctx, items: &[Raw]) -> Vec<std::result::Result<Item, Fail>> {
    if items.len() == 1 {
        return vec![decode_raw(ctx, &items[0], BATCH_PACKET_LIMIT, &mut Vec::new())];
    }
    items
        .par_iter()
        .map_init(Vec::new, |scratch, r| decode_raw(ctx, r, BATCH_PACKET_LIMIT, scratch))
        .collect()
}

/// Decodes one read-ahead entry, allowing it to inflate to `limit` bytes; `scratch` holds the
/// decompressed payload (reused between packets of one worker).
fn decode_raw(ctx: &Ctx, raw: &Raw, limit: usize, scratch: &mut Vec<u8>) -> std::result::Result<Item, Fail> {
    let Raw::Packet(p) = raw else {
        // Reported by the caller in order.
        return Ok(Item::Skipped(0, 0));
    };
    if let Kind::Skipped(i) = p.kind {
        return Ok(Item::Skipped(i, 1));
    }
    let fmt = |problem: String| Fail::Error(Error::format(&ctx.path, place(p.offset), problem));
    let payload = decompress(ctx.codec, &p.bytes, limit, scratch).map_err(|e| match e {
        Inflate::TooBig => Fail::TooBig,
        Inflate::Corrupt(m) => fmt(format!(
            "packet of stream {} cannot be decompressed ({}): {m}",
            p.stream,
            ctx.codec.dv_name()
        )),
    })?;
    let what = |ident: &str| format!("packet of stream {} ({ident})", p.stream);
    match p.kind {
        Kind::Events => {
            let el = schema::event_elements(payload).map_err(|e| fmt(format!("{}: {e}", what("events"))))?;
            decode_events(ctx, p.offset, el).map(Item::Events).map_err(Fail::Error)
        }
        Kind::Frames => {
            let f = schema::parse_frame(payload).map_err(|e| fmt(format!("{}: {e}", what("frame"))))?;
            match frame_to_aps(&f) {
                Ok(Some(a)) => Ok(Item::Frame(a)),
                Ok(None) => Ok(Item::UnsupportedFrame),
                Err(m) => Err(fmt(format!("{}: {m}", what("frame")))),
            }
        }
        Kind::Imu => {
            let mut v = Vec::new();
            schema::parse_imu_packet(payload, &mut v).map_err(|e| fmt(format!("{}: {e}", what("IMU"))))?;
            Ok(Item::Imu(v))
        }
        Kind::Triggers => {
            let mut v = Vec::new();
            schema::parse_trigger_packet(payload, &mut v).map_err(|e| fmt(format!("{}: {e}", what("triggers"))))?;
            Ok(Item::Triggers(v))
        }
        Kind::Skipped(_) => unreachable!("handled above"),
    }
}

/// Unpacks 16-byte wire events into columns, checking that every event lies on the sensor.
fn decode_events(ctx: &Ctx, offset: u64, el: &[u8]) -> Result<Columns> {
    let n = el.len() / EVENT_BYTES;
    let ev = || el.chunks_exact(EVENT_BYTES);
    // One pass per column: each is a tight loop over an exact-size iterator (no capacity checks).
    let c = Columns {
        t: ev().map(|e| le_i64(e, 0)).collect(),
        x: ev().map(|e| u16::from_le_bytes([e[8], e[9]])).collect(),
        y: ev().map(|e| u16::from_le_bytes([e[10], e[11]])).collect(),
        p: ev().map(|e| e[12] != 0).collect(),
    };
    // Coordinates are i16: a negative one reads as >= 32768 as u16, so capping the bound at 32768
    // rejects it whatever the sensor width.
    let w = ctx.info.width.min(32_768) as u32;
    let h = ctx.info.height.min(32_768) as u32;
    let max_x = c.x.iter().copied().max().unwrap_or(0) as u32;
    let max_y = c.y.iter().copied().max().unwrap_or(0) as u32;
    if max_x >= w || max_y >= h {
        let i = (0..n)
            .find(|&i| c.x[i] as u32 >= w || c.y[i] as u32 >= h)
            .expect("a bad event exists");
        let at = format!("byte {offset} (event {i} of the packet)");
        let (x, y) = (c.x[i] as i16, c.y[i] as i16);
        if x < 0 || y < 0 {
            return Err(Error::format(
                &ctx.path,
                at,
                format!("event at x={x}, y={y} has a negative coordinate"),
            ));
        }
        return Err(off_sensor(&ctx.path, at, x as u64, y as u64, &ctx.info));
    }
    Ok(c)
}

/// Converts a DV frame to an [`ApsFrame`]: grey 8- or 16-bit values (`bits` 8 or 16), colour frames
/// converted to grey with the BT.601 weights OpenCV's `BGR2GRAY` uses (0.299 R + 0.587 G + 0.114 B,
/// rounded). The region-of-interest offset is dropped. None for a pixel format it cannot read.
fn frame_to_aps(f: &schema::FrameFields<'_>) -> std::result::Result<Option<ApsFrame>, String> {
    if f.format < 0 {
        return Ok(None);
    }
    let depth = f.format & 7;
    let channels = (f.format >> 3) as usize + 1;
    let bytes_per = match depth {
        0 => 1,
        2 => 2,
        _ => return Ok(None),
    };
    if !matches!(channels, 1 | 3 | 4) {
        return Ok(None);
    }
    if f.width <= 0 || f.height <= 0 {
        return Err(format!("frame size {}x{} is not positive", f.width, f.height));
    }
    let (w, h) = (f.width as usize, f.height as usize);
    let expected = w * h * channels * bytes_per;
    if f.pixels.len() != expected {
        return Err(format!(
            "frame of {w}x{h} pixels with {channels} channel(s) of {bytes_per} byte(s) needs {expected} bytes, \
             the packet holds {}",
            f.pixels.len()
        ));
    }
    let sample = |i: usize| -> u32 {
        if bytes_per == 1 {
            f.pixels[i] as u32
        } else {
            u16::from_le_bytes([f.pixels[2 * i], f.pixels[2 * i + 1]]) as u32
        }
    };
    let values: Vec<u16> = if channels == 1 {
        (0..w * h).map(|i| sample(i) as u16).collect()
    } else {
        (0..w * h)
            .map(|i| {
                let (b, g, r) = (sample(channels * i), sample(channels * i + 1), sample(channels * i + 2));
                ((114 * b + 587 * g + 299 * r + 500) / 1000) as u16
            })
            .collect()
    };
    let (t_start_us, t_end_us) = if f.exposure_start == 0 && f.exposure_end == 0 {
        (f.t, f.t)
    } else {
        (f.exposure_start, f.exposure_end)
    };
    Ok(Some(ApsFrame {
        t_start_us,
        t_end_us,
        index: 0,
        bits: 8 * bytes_per as u32,
        width: w,
        height: h,
        values,
    }))
}

impl EventSource for Aedat4Source {
    fn format(&self) -> crate::formats::Format {
        crate::formats::Format::Aedat4
    }

    fn info(&self) -> &StreamInfo {
        &self.info
    }

    fn read_batch(&mut self, out: &mut EventBatch, max: usize) -> Result<usize> {
        let mut n = 0;
        while n < max && !self.done {
            if self.ready.is_empty() && !self.fill()? {
                break;
            }
            let front = self.ready.front_mut().expect("filled");
            match &mut front.item {
                Err(_) => {
                    if n > 0 {
                        // Hand out what came before the error first.
                        return Ok(n);
                    }
                    let Some(Ready { item: Err(e), .. }) = self.ready.pop_front() else {
                        unreachable!("front is an error")
                    };
                    self.done = true;
                    self.jump(self.data_end);
                    return Err(e);
                }
                Ok(Item::Events(c)) => {
                    let k = (max - n).min(c.t.len() - self.cursor);
                    let r = self.cursor..self.cursor + k;
                    out.t.extend_from_slice(&c.t[r.clone()]);
                    out.x.extend_from_slice(&c.x[r.clone()]);
                    out.y.extend_from_slice(&c.y[r.clone()]);
                    out.p.extend_from_slice(&c.p[r]);
                    n += k;
                    self.cursor += k;
                    if self.cursor == c.t.len() {
                        self.ready.pop_front();
                        self.cursor = 0;
                    }
                }
                Ok(Item::Frame(_)) => {
                    let Some(Ready {
                        item: Ok(Item::Frame(mut f)),
                        ..
                    }) = self.ready.pop_front()
                    else {
                        unreachable!("front is a frame")
                    };
                    f.index = self.frame_index;
                    self.frame_index += 1;
                    self.extras.frames += 1;
                    self.frames.push(f);
                }
                Ok(Item::Imu(v)) => {
                    self.extras.imu += v.len() as u64;
                    if self.side_streams {
                        self.imu.append(v);
                    }
                    self.ready.pop_front();
                }
                Ok(Item::Triggers(v)) => {
                    self.extras.triggers += v.len() as u64;
                    if self.side_streams {
                        self.triggers.append(v);
                    }
                    self.ready.pop_front();
                }
                Ok(Item::Skipped(i, k)) => {
                    let (i, k) = (*i, *k);
                    self.ready.pop_front();
                    self.extras.skip(&self.labels[i], k);
                }
                Ok(Item::UnsupportedFrame) => {
                    self.ready.pop_front();
                    self.extras
                        .skip("frames in pixel formats other than 8/16-bit grey, BGR, BGRA", 1);
                }
            }
        }
        Ok(n)
    }

    fn take_frames(&mut self) -> Vec<ApsFrame> {
        std::mem::take(&mut self.frames)
    }

    fn take_imu(&mut self) -> Vec<ImuSample> {
        std::mem::take(&mut self.imu)
    }

    fn take_triggers(&mut self) -> Vec<Trigger> {
        std::mem::take(&mut self.triggers)
    }

    fn extras(&self) -> Extras {
        self.extras.clone()
    }

    fn seek_to_time(&mut self, t_us: i64) -> Result<()> {
        if self.done {
            return Ok(());
        }
        match self.table_at {
            Some(at) => self.seek_with_table(at, t_us),
            None => self.seek_by_scanning(t_us),
        }
    }
}
