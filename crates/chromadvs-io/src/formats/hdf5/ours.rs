//! The chromadvs layout (`h5`): group `/events` with 1-D datasets `t` (int64 µs), `x`, `y` (uint16) and
//! `p` (uint8, 1 = ON), chunked by 65,536 events, shuffled and deflated unless `--compression none`;
//! the stream description as attributes of the root group. The reader also accepts t, x, y and p
//! directly in the root group and any integer types.

use super::chunks::DatasetStream;
use super::reader::{Object, H5};
use super::source::{Column, ColumnSource};
use super::writer::{DsetId, H5Writer, IntType};
use super::{pipeline, read_info, scan_extent, write_info, CHUNK_EVENTS};
use crate::error::Result;
use crate::event::EventBatch;
use crate::formats::{EventSink, EventSource, SinkOptions, SourceOptions, StreamInfo};
use std::path::Path;

/// Writes the `h5` layout.
pub(crate) struct Sink {
    w: H5Writer,
    ids: [DsetId; 4],
    p: Vec<u8>,
}

impl Sink {
    /// Creates `path` (through a temporary file).
    pub(crate) fn create(path: &Path, info: &StreamInfo, opts: &SinkOptions) -> Result<Sink> {
        let enc = pipeline(opts, crate::formats::Format::H5, true)?;
        let mut w = H5Writer::create(path, &opts.outputs)?;
        w.add_group("/events");
        let int = |size, signed| IntType { size, signed };
        let t = w.add_dataset("/events/t", int(8, true), 0, CHUNK_EVENTS, enc.clone());
        let x = w.add_dataset("/events/x", int(2, false), 0, CHUNK_EVENTS, enc.clone());
        let y = w.add_dataset("/events/y", int(2, false), 0, CHUNK_EVENTS, enc.clone());
        let p = w.add_dataset("/events/p", int(1, false), 0, CHUNK_EVENTS, enc);
        write_info(&mut w, "/", info)?;
        Ok(Sink {
            w,
            ids: [t, x, y, p],
            p: Vec::new(),
        })
    }
}

impl EventSink for Sink {
    fn write_batch(&mut self, b: &EventBatch) -> Result<()> {
        let [t, x, y, p] = self.ids;
        self.w.push(t, &b.t)?;
        self.w.push(x, &b.x)?;
        self.w.push(y, &b.y)?;
        self.p.clear();
        self.p.extend(b.p.iter().map(|&on| on as u8));
        Ok(self.w.push(p, &self.p)?)
    }

    fn finish(self: Box<Self>) -> Result<()> {
        Ok(self.w.finish()?)
    }
}

/// Opens the `h5` layout: columns t, x, y, p among `members` of the group at `group` ("" = root).
pub(crate) fn open(
    mut h5: H5,
    root: Object,
    members: &[(String, u64)],
    group: &str,
    opts: &SourceOptions,
) -> Result<Box<dyn EventSource>> {
    let mut streams = Vec::with_capacity(4);
    for name in ["t", "x", "y", "p"] {
        let addr = members
            .iter()
            .find(|(n, _)| n == name)
            .map(|m| m.1)
            .expect("checked by the caller");
        let obj = h5.object(addr)?;
        streams.push(DatasetStream::new(&mut h5, &format!("{group}/{name}"), &obj)?);
    }
    let (xa, ya) = (
        members.iter().find(|(n, _)| n == "x").map(|m| m.1).expect("checked"),
        members.iter().find(|(n, _)| n == "y").map(|m| m.1).expect("checked"),
    );
    let info = read_info(&mut h5, &root, opts, None, &mut |h5| {
        let xo = h5.object(xa)?;
        let yo = h5.object(ya)?;
        let mut xs = DatasetStream::new(h5, "x", &xo)?;
        let mut ys = DatasetStream::new(h5, "y", &yo)?;
        scan_extent(h5, &mut xs, Some(&mut ys))
    })?;
    let cols = [0, 1, 2, 3].map(|stream| Column { stream, col: 0 });
    Ok(Box::new(ColumnSource::new(
        h5,
        crate::formats::Format::H5,
        info,
        streams,
        cols,
        0,
        None,
    )?))
}
