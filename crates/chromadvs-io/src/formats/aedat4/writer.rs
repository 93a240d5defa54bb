//! The AEDAT 4 writer: events in packets of at most [`PACKET_EVENTS`] events or [`PACKET_SPAN_US`] µs,
//! 8-bit grey frames, IMU samples and triggers (streams 2 and 3), the file data table, and the IOHeader
//! patched at the end.
//!
//! Packets are collected in groups of [`JOBS_IN_FLIGHT`]; each group is built and compressed in parallel
//! on the rayon pool while the caller goes on producing events, and written (by the caller's thread, when
//! more than [`GROUPS_IN_FLIGHT`] groups are out, and at the end) in order, so the file is the same as a
//! sequential writer's. The IOHeader is
//! written first with a description that declares every stream (events, frames, IMU, triggers) and a
//! table position of −1; [`EventSink::finish`] writes the table and rewrites the header in place with the
//! real position and a description of the streams actually written, padded with trailing spaces to the
//! same length (so the header keeps its size).

use super::codec::{compress, compress_events, Compression};
use super::description::{self, Declared};
use super::flatbuf::WireEvent;
use super::schema::{self, IoHeader, TableEntry, EVENT_BYTES};
use super::MAGIC;
use crate::error::{Error, Result, ResultExt};
use crate::event::ApsFrame;
use crate::event::EventBatch;
use crate::formats::side::{ImuSample, Trigger};
use crate::formats::{EventSink, StreamInfo};
use crate::io::atomic::AtomicFile;
use flatbuffers::FlatBufferBuilder;
use rayon::prelude::*;
use std::collections::VecDeque;
use std::io::{Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::mpsc::{sync_channel, Receiver};

/// Most events in one packet (faery's choice; DV's packets hold a few hundred to a few thousand).
pub(crate) const PACKET_EVENTS: usize = 4096;
/// Longest time one event packet spans, µs: sparse streams still get packets every 10 ms, so the file
/// data table can seek in them.
pub(crate) const PACKET_SPAN_US: i64 = 10_000;
/// Packets built and compressed together.
pub(crate) const JOBS_IN_FLIGHT: usize = 32;
/// Groups of packets being compressed while the caller goes on (bounds the memory held: about
/// 2 × 32 packets).
const GROUPS_IN_FLIGHT: usize = 2;
/// Every stream the writer can fill: all are declared in the provisional header, the used ones in the
/// final one (a subset, so its description fits the room reserved).
const ALL_STREAMS: [Declared; 4] = [Declared::Events, Declared::Frames, Declared::Imu, Declared::Triggers];
/// Largest sensor side: coordinates are stored as `int16`.
pub(crate) const MAX_SIDE: usize = 32_768;

/// A packet waiting to be built and compressed.
enum Job {
    Events {
        t: Vec<i64>,
        x: Vec<u16>,
        y: Vec<u16>,
        p: Vec<bool>,
    },
    Frame {
        t_start: i64,
        t_end: i64,
        width: i16,
        height: i16,
        pixels: Vec<u8>,
    },
    Imu(Vec<ImuSample>),
    Triggers(Vec<Trigger>),
}

impl Job {
    fn stream(&self) -> i32 {
        match self {
            Job::Events { .. } => Declared::Events.id(),
            Job::Frame { .. } => Declared::Frames.id(),
            Job::Imu(_) => Declared::Imu.id(),
            Job::Triggers(_) => Declared::Triggers.id(),
        }
    }

    /// (elements, first time, last time) for the file data table.
    fn span(&self) -> (i64, i64, i64) {
        match self {
            Job::Events { t, .. } => (t.len() as i64, t[0], t[t.len() - 1]),
            Job::Frame { t_start, .. } => (1, *t_start, *t_start),
            Job::Imu(v) => (v.len() as i64, v[0].t_us, v[v.len() - 1].t_us),
            Job::Triggers(v) => (v.len() as i64, v[0].t_us, v[v.len() - 1].t_us),
        }
    }
}

/// Writes DV AEDAT 4.0 files.
pub(crate) struct Aedat4Sink {
    file: AtomicFile,
    path: PathBuf,
    codec: Compression,
    info: StreamInfo,
    /// Length of the size-prefixed IOHeader, bytes.
    header_len: usize,
    /// Length of the description reserved in the header, bytes.
    description_len: usize,
    /// File offset where the next packet goes.
    pos: u64,
    /// Events of the packet being filled.
    cur_t: Vec<i64>,
    cur_x: Vec<u16>,
    cur_y: Vec<u16>,
    cur_p: Vec<bool>,
    jobs: Vec<Job>,
    /// Groups of jobs being compressed on the rayon pool, oldest first (at most [`GROUPS_IN_FLIGHT`]).
    in_flight: VecDeque<Receiver<Compressed>>,
    table: Vec<TableEntry>,
    frames: u64,
    imu: u64,
    triggers: u64,
    last_t: Option<i64>,
}

impl Aedat4Sink {
    /// Creates `path` (through a temporary file) and writes the magic and a provisional IOHeader.
    pub(crate) fn create(
        path: &Path,
        info: &StreamInfo,
        compression: Option<crate::formats::Compression>,
        outputs: &crate::io::output::Outputs,
    ) -> Result<Aedat4Sink> {
        let codec = Compression::for_writing(compression)?;
        if info.width > MAX_SIDE || info.height > MAX_SIDE {
            return Err(Error::param(
                "sensor size",
                format!(
                    "{}x{}: AEDAT 4 stores coordinates as 16-bit signed integers, so each side must be at most \
                     {MAX_SIDE}",
                    info.width, info.height
                ),
            ));
        }
        let desc = description::write(&ALL_STREAMS, info, codec.dv_name());
        let header = schema::build_io_header(&IoHeader {
            compression: codec.code(),
            data_table_position: -1,
            description: desc.clone(),
        });
        let mut file = AtomicFile::create_seekable(path, outputs)?;
        file.write_all(MAGIC).at(path)?;
        file.write_all(&header).at(path)?;
        Ok(Aedat4Sink {
            file,
            path: path.to_path_buf(),
            codec,
            info: info.clone(),
            header_len: header.len(),
            description_len: desc.len(),
            pos: (MAGIC.len() + header.len()) as u64,
            cur_t: Vec::with_capacity(PACKET_EVENTS),
            cur_x: Vec::with_capacity(PACKET_EVENTS),
            cur_y: Vec::with_capacity(PACKET_EVENTS),
            cur_p: Vec::with_capacity(PACKET_EVENTS),
            jobs: Vec::with_capacity(JOBS_IN_FLIGHT),
            in_flight: VecDeque::new(),
            table: Vec::new(),
            frames: 0,
            imu: 0,
            triggers: 0,
            last_t: None,
        })
    }

    /// Checks time order (within the batch and after the previous one) and that every event lies on
    /// the sensor, in one pass.
    fn check(&self, b: &EventBatch) -> Result<()> {
        let (w, h) = (self.info.width as u32, self.info.height as u32);
        let mut prev = self.last_t.unwrap_or(i64::MIN);
        let mut ok = true;
        for i in 0..b.len() {
            let t = b.t[i];
            ok &= (t >= prev) & ((b.x[i] as u32) < w) & ((b.y[i] as u32) < h);
            prev = t;
        }
        if ok {
            return Ok(());
        }
        let mut prev = self.last_t.unwrap_or(i64::MIN);
        for i in 0..b.len() {
            if b.t[i] < prev {
                return Err(Error::param(
                    "events",
                    format!(
                        "{}: event {i} of the batch has t = {} µs, earlier than the event before it ({prev} µs); \
                         AEDAT 4 packets and their time index need time-ordered events",
                        self.path.display(),
                        b.t[i]
                    ),
                ));
            }
            if b.x[i] as u32 >= w || b.y[i] as u32 >= h {
                return Err(Error::param(
                    "events",
                    format!(
                        "{}: event {i} of the batch at x={}, y={} lies outside the {}x{} sensor",
                        self.path.display(),
                        b.x[i],
                        b.y[i],
                        self.info.width,
                        self.info.height
                    ),
                ));
            }
            prev = b.t[i];
        }
        unreachable!("the first pass found a bad event")
    }

    /// Moves the events of the packet being filled into a job.
    fn close_packet(&mut self) -> Result<()> {
        if self.cur_t.is_empty() {
            return Ok(());
        }
        let job = Job::Events {
            t: take(&mut self.cur_t),
            x: take(&mut self.cur_x),
            y: take(&mut self.cur_y),
            p: take(&mut self.cur_p),
        };
        self.push_job(job)
    }

    fn push_job(&mut self, job: Job) -> Result<()> {
        self.jobs.push(job);
        if self.jobs.len() >= JOBS_IN_FLIGHT {
            self.flush_jobs()?;
        }
        Ok(())
    }

    /// Hands the waiting jobs to the rayon pool to be built and compressed while the caller goes on; once
    /// [`GROUPS_IN_FLIGHT`] groups are out, writes the oldest first. Packets reach the file in job order.
    fn flush_jobs(&mut self) -> Result<()> {
        if self.jobs.is_empty() {
            return Ok(());
        }
        let jobs = std::mem::replace(&mut self.jobs, Vec::with_capacity(JOBS_IN_FLIGHT));
        let codec = self.codec;
        let (tx, rx) = sync_channel(1);
        if rayon::current_thread_index().is_some() {
            // Called from inside the pool: blocking on a task queued behind us could deadlock a
            // one-thread pool, so compress here (still in parallel).
            let _ = tx.send(catch(|| encode_all(&jobs, codec)));
        } else {
            rayon::spawn(move || {
                let _ = tx.send(catch(|| encode_all(&jobs, codec)));
            });
        }
        self.in_flight.push_back(rx);
        while self.in_flight.len() > GROUPS_IN_FLIGHT {
            self.write_oldest()?;
        }
        Ok(())
    }

    /// Waits for the oldest group in flight and writes its packets.
    fn write_oldest(&mut self) -> Result<()> {
        let Some(rx) = self.in_flight.pop_front() else {
            return Ok(());
        };
        let packets = match rx.recv().expect("the compression task always answers") {
            Ok(p) => p,
            Err(panic) => std::panic::resume_unwind(panic),
        };
        for e in packets {
            let size = e.bytes.len();
            if size > i32::MAX as usize {
                return Err(Error::param("frame", "a packet over 2 GiB cannot be stored in AEDAT 4"));
            }
            let mut h = [0u8; 8];
            h[0..4].copy_from_slice(&e.stream.to_le_bytes());
            h[4..8].copy_from_slice(&(size as u32).to_le_bytes());
            self.file.write_all(&h).map_err(|x| Error::io(&self.path, x))?;
            self.file.write_all(&e.bytes).map_err(|x| Error::io(&self.path, x))?;
            let (elements, start_t, end_t) = e.span;
            self.table.push(TableEntry {
                byte_offset: self.pos as i64 + 8,
                stream: e.stream,
                size: size as i32,
                elements,
                start_t,
                end_t,
            });
            self.pos += 8 + size as u64;
        }
        Ok(())
    }
}

/// The packets of one group, or the panic that stopped compressing them (re-raised in the caller).
type Compressed = std::thread::Result<Vec<Encoded>>;

fn catch(f: impl FnOnce() -> Vec<Encoded>) -> Compressed {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f))
}

/// A compressed packet waiting to be written.
struct Encoded {
    stream: i32,
    /// (elements, first time, last time).
    span: (i64, i64, i64),
    bytes: Vec<u8>,
}

/// Builds and compresses `jobs` in parallel, in order.
fn encode_all(jobs: &[Job], codec: Compression) -> Vec<Encoded> {
    jobs.par_iter()
        .map_init(
            || {
                (
                    Vec::<WireEvent>::with_capacity(PACKET_EVENTS),
                    FlatBufferBuilder::with_capacity(80_000),
                )
            },
            |(scratch, builder), job| Encoded {
                stream: job.stream(),
                span: job.span(),
                bytes: encode(job, codec, scratch, builder),
            },
        )
        .collect()
}

/// Builds one packet's flatbuffer and compresses it.
fn encode(job: &Job, codec: Compression, scratch: &mut Vec<WireEvent>, b: &mut FlatBufferBuilder<'static>) -> Vec<u8> {
    match job {
        Job::Events { t, x, y, p } => {
            let packet = schema::build_event_packet(t, x, y, p, scratch, b);
            // The builder writes the elements vector first, so the events are the last bytes.
            let records = packet.len() - EVENT_BYTES * t.len();
            compress_events(codec, packet, records)
        }
        Job::Frame {
            t_start,
            t_end,
            width,
            height,
            pixels,
        } => compress(
            codec,
            &schema::build_grey_frame(*t_start, *t_end, *width, *height, pixels),
        ),
        Job::Imu(v) => compress(codec, &schema::build_imu_packet(v)),
        Job::Triggers(v) => compress(codec, &schema::build_trigger_packet(v)),
    }
}

/// Empties `v`, returning its contents, and leaves room for a packet.
fn take<T>(v: &mut Vec<T>) -> Vec<T> {
    std::mem::replace(v, Vec::with_capacity(PACKET_EVENTS))
}

/// An APS frame's values as 8-bit grey: `round(v · 255 / (2^bits − 1))`, exact for 8-bit frames
/// (AEDAT 4 frames hold 8-bit values only).
fn to_8bit(f: &ApsFrame) -> Vec<u8> {
    let max = (1u32 << f.bits.clamp(1, 16)) - 1;
    if max == 255 {
        return f.values.iter().map(|&v| v.min(255) as u8).collect();
    }
    f.values
        .iter()
        .map(|&v| ((v as u32).min(max) * 255 + max / 2) / max)
        .map(|v| v as u8)
        .collect()
}

impl EventSink for Aedat4Sink {
    fn write_batch(&mut self, b: &EventBatch) -> Result<()> {
        if b.is_empty() {
            return Ok(());
        }
        self.check(b)?;
        let n = b.len();
        let mut i = 0;
        while i < n {
            // The packet spans [t0, t0 + PACKET_SPAN_US − 1]; it is never full here (closed when full).
            let t0 = self.cur_t.first().copied().unwrap_or(b.t[i]);
            let last = t0.saturating_add(PACKET_SPAN_US - 1);
            let end = (i + PACKET_EVENTS - self.cur_t.len()).min(n);
            // Events are time-ordered, so those inside the window form a prefix (at least one when the
            // packet is empty, as b.t[i] = t0).
            let k = b.t[i..end].partition_point(|&t| t <= last);
            self.cur_t.extend_from_slice(&b.t[i..i + k]);
            self.cur_x.extend_from_slice(&b.x[i..i + k]);
            self.cur_y.extend_from_slice(&b.y[i..i + k]);
            self.cur_p.extend_from_slice(&b.p[i..i + k]);
            i += k;
            if self.cur_t.len() == PACKET_EVENTS || (i < n && b.t[i] > last) {
                self.close_packet()?;
            }
        }
        self.last_t = Some(b.t[n - 1]);
        Ok(())
    }

    fn write_aps_frame(&mut self, f: &ApsFrame) -> Result<()> {
        if f.width == 0 || f.height == 0 || f.width >= MAX_SIDE || f.height >= MAX_SIDE {
            return Err(Error::param(
                "APS frame",
                format!(
                    "{}x{} (AEDAT 4 frame sides must be 1 to {})",
                    f.width,
                    f.height,
                    MAX_SIDE - 1
                ),
            ));
        }
        if f.values.len() != f.width * f.height {
            return Err(Error::param(
                "APS frame",
                format!("{} values for a {}x{} frame", f.values.len(), f.width, f.height),
            ));
        }
        if f.width * f.height > super::reader::MAX_PACKET_BYTES - 4096 {
            return Err(Error::param(
                "APS frame",
                format!(
                    "{}x{} is larger than AEDAT 4 readers accept (512 MiB)",
                    f.width, f.height
                ),
            ));
        }
        // Events before the frame go out first, so packets stay roughly in time order as in DV files.
        self.close_packet()?;
        self.frames += 1;
        self.push_job(Job::Frame {
            t_start: f.t_start_us,
            t_end: f.t_end_us,
            width: f.width as i16,
            height: f.height as i16,
            pixels: to_8bit(f),
        })
    }

    fn supports_frames(&self) -> bool {
        true
    }

    fn write_imu(&mut self, samples: &[ImuSample]) -> Result<()> {
        // Events before go out first, as for frames; packets of at most PACKET_EVENTS samples.
        self.close_packet()?;
        for chunk in samples.chunks(PACKET_EVENTS) {
            self.imu += chunk.len() as u64;
            self.push_job(Job::Imu(chunk.to_vec()))?;
        }
        Ok(())
    }

    fn supports_imu(&self) -> bool {
        true
    }

    fn write_triggers(&mut self, triggers: &[Trigger]) -> Result<()> {
        self.close_packet()?;
        for chunk in triggers.chunks(PACKET_EVENTS) {
            self.triggers += chunk.len() as u64;
            self.push_job(Job::Triggers(chunk.to_vec()))?;
        }
        Ok(())
    }

    fn supports_triggers(&self) -> bool {
        true
    }

    fn finish(mut self: Box<Self>) -> Result<()> {
        self.close_packet()?;
        self.flush_jobs()?;
        while !self.in_flight.is_empty() {
            self.write_oldest()?;
        }
        let table_at = self.pos;
        let table = compress(self.codec, &schema::build_data_table(&self.table));
        self.file.write_all(&table).at(&self.path)?;
        let used = [true, self.frames > 0, self.imu > 0, self.triggers > 0];
        let streams: Vec<Declared> = ALL_STREAMS
            .iter()
            .zip(used)
            .filter_map(|(&s, u)| u.then_some(s))
            .collect();
        let mut desc = description::write(&streams, &self.info, self.codec.dv_name());
        // Trailing whitespace after the root element keeps the header's size.
        desc.extend(std::iter::repeat_n(' ', self.description_len - desc.len()));
        let header = schema::build_io_header(&IoHeader {
            compression: self.codec.code(),
            data_table_position: table_at as i64,
            description: desc,
        });
        assert_eq!(
            header.len(),
            self.header_len,
            "a same-length description gives a same-size header"
        );
        self.file
            .seek(SeekFrom::Start(MAGIC.len() as u64))
            .and_then(|_| self.file.write_all(&header))
            .at(&self.path)?;
        self.file.commit()
    }
}
