//! The DSEC layout (`h5-dsec`): `/events/p` (uint8), `/events/t` (uint32 µs relative to `/t_offset`),
//! `/events/x`, `/events/y` (uint16), `/ms_to_idx` (uint64: `t[ms_to_idx[m]] >= 1000·m` and
//! `t[ms_to_idx[m] − 1] < 1000·m`, computed while streaming) and `/t_offset` (scalar int64 µs, the first
//! event's time), Blosc + zstd compressed by default as DSEC ships it. The reader adds `t_offset` to
//! every t, uses `ms_to_idx` to seek, and assumes DSEC's 640×480 when the file has no size attributes.

use super::chunks::DatasetStream;
use super::reader::{Object, H5};
use super::source::{Column, ColumnSource, MsIndex};
use super::writer::{DsetId, H5Writer, IntType};
use super::{pipeline, read_info, write_info, CHUNK_EVENTS};
use crate::error::{Error, Result};
use crate::event::EventBatch;
use crate::formats::{EventSink, EventSource, SinkOptions, SourceOptions, StreamInfo};
use std::path::{Path, PathBuf};

/// The DSEC cameras' sensor size, for files that do not record one.
const DSEC_SIZE: (usize, usize) = (640, 480);
/// Entries per chunk of `/ms_to_idx` (64 KiB).
const MS_CHUNK: usize = 1 << 13;

/// Writes the `h5-dsec` layout.
pub(crate) struct Sink {
    w: H5Writer,
    /// p, t, x, y, ms_to_idx.
    ids: [DsetId; 5],
    path: PathBuf,
    offset: Option<i64>,
    last_t: i64,
    /// The next millisecond whose first event is still to come.
    next_ms: u64,
    count: u64,
    t: Vec<u32>,
    p: Vec<u8>,
    ms: Vec<u64>,
}

impl Sink {
    /// Creates `path` (through a temporary file).
    pub(crate) fn create(path: &Path, info: &StreamInfo, opts: &SinkOptions) -> Result<Sink> {
        let enc = pipeline(opts, crate::formats::Format::H5Dsec, true)?;
        let mut w = H5Writer::create(path, &opts.outputs)?;
        w.add_group("/events");
        let int = |size, signed| IntType { size, signed };
        let p = w.add_dataset("/events/p", int(1, false), 0, CHUNK_EVENTS, enc.clone());
        let t = w.add_dataset("/events/t", int(4, false), 0, CHUNK_EVENTS, enc.clone());
        let x = w.add_dataset("/events/x", int(2, false), 0, CHUNK_EVENTS, enc.clone());
        let y = w.add_dataset("/events/y", int(2, false), 0, CHUNK_EVENTS, enc.clone());
        let ms = w.add_dataset("/ms_to_idx", int(8, false), 0, MS_CHUNK, enc);
        write_info(&mut w, "/", info)?;
        Ok(Sink {
            w,
            ids: [p, t, x, y, ms],
            path: path.to_path_buf(),
            offset: None,
            last_t: i64::MIN,
            next_ms: 0,
            count: 0,
            t: Vec::new(),
            p: Vec::new(),
            ms: Vec::new(),
        })
    }
}

impl EventSink for Sink {
    fn write_batch(&mut self, b: &EventBatch) -> Result<()> {
        if b.is_empty() {
            return Ok(());
        }
        let off = *self.offset.get_or_insert(b.t[0]);
        self.t.clear();
        self.ms.clear();
        for (i, &t) in b.t.iter().enumerate() {
            if t < self.last_t {
                return Err(Error::param(
                    "output format",
                    format!(
                        "{}: h5-dsec needs time-ordered events (t went back from {} to {t} µs)",
                        self.path.display(),
                        self.last_t
                    ),
                ));
            }
            self.last_t = t;
            let rel = match t.checked_sub(off) {
                Some(r) if r <= u32::MAX as i64 => r as u64,
                _ => {
                    return Err(Error::param(
                        "output format",
                        format!(
                            "{}: h5-dsec stores t as uint32 µs after t_offset = {off} µs; t = {t} µs is more than \
                             about 71.6 minutes later (use h5)",
                            self.path.display()
                        ),
                    ))
                }
            };
            while self.next_ms * 1000 <= rel {
                self.ms.push(self.count + i as u64);
                self.next_ms += 1;
            }
            self.t.push(rel as u32);
        }
        self.count += b.len() as u64;
        let [p, t, x, y, ms] = self.ids;
        self.p.clear();
        self.p.extend(b.p.iter().map(|&on| on as u8));
        self.w.push(p, &self.p)?;
        self.w.push(t, &self.t)?;
        self.w.push(x, &b.x)?;
        self.w.push(y, &b.y)?;
        Ok(self.w.push(ms, &self.ms)?)
    }

    fn finish(mut self: Box<Self>) -> Result<()> {
        self.w.add_scalar("/t_offset", self.offset.unwrap_or(0));
        Ok(self.w.finish()?)
    }
}

/// Opens the DSEC layout: `inner` are the members of `/events`, `members` those of the root.
pub(crate) fn open(
    mut h5: H5,
    root: Object,
    inner: &[(String, u64)],
    members: &[(String, u64)],
    opts: &SourceOptions,
) -> Result<Box<dyn EventSource>> {
    let find = |list: &[(String, u64)], n: &str| list.iter().find(|(m, _)| m == n).map(|m| m.1);
    let mut streams = Vec::with_capacity(4);
    for name in ["t", "x", "y", "p"] {
        let obj = h5.object(find(inner, name).expect("checked by the caller"))?;
        streams.push(DatasetStream::new(&mut h5, &format!("/events/{name}"), &obj)?);
    }
    let t_offset = match find(members, "t_offset") {
        Some(a) => {
            let obj = h5.object(a)?;
            let mut s = DatasetStream::new(&mut h5, "/t_offset", &obj)?;
            let mut v = Vec::new();
            if !s.next_block(&mut h5)? {
                0
            } else {
                super::source::int_column(&s, 0, &mut v).map_err(|m| h5.err(a, m))?;
                match v.first() {
                    Some(&o) => o,
                    None => 0,
                }
            }
        }
        None => 0,
    };
    let ms_index = match find(members, "ms_to_idx") {
        Some(a) => {
            let obj = h5.object(a)?;
            Some(MsIndex {
                stream: DatasetStream::new(&mut h5, "/ms_to_idx", &obj)?,
            })
        }
        None => None,
    };
    let info = read_info(&mut h5, &root, opts, Some(DSEC_SIZE), &mut |_| Ok(DSEC_SIZE))?;
    let cols = [0, 1, 2, 3].map(|stream| Column { stream, col: 0 });
    Ok(Box::new(ColumnSource::new(
        h5,
        crate::formats::Format::H5Dsec,
        info,
        streams,
        cols,
        t_offset,
        ms_index,
    )?))
}
