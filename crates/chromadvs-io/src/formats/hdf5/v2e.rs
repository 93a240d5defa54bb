//! The v2e layout (`h5-v2e`): one dataset `/events` of shape (N, 4), uint32 rows `[t µs, x, y, p]`,
//! chunked (rows unlimited) and deflated, as v2e's `--dvs_h5` output. Times that do not fit uint32 are
//! stored relative to the first event, with the offset (µs) in the int64 attribute `t_offset` of
//! `/events`. The stream description goes in root attributes (v2e itself writes none).

use super::chunks::DatasetStream;
use super::reader::{Object, Value, H5};
use super::source::{Column, ColumnSource};
use super::writer::{AttrVal, DsetId, H5Writer, IntType};
use super::{layout_err, pipeline, read_info, scan_extent, write_info};
use crate::error::{Error, Result};
use crate::event::EventBatch;
use crate::formats::{EventSink, EventSource, SinkOptions, SourceOptions, StreamInfo};
use std::path::{Path, PathBuf};

/// Rows per chunk (4 × uint32 each: 512 KiB).
const CHUNK_ROWS: usize = 1 << 15;

/// Writes the `h5-v2e` layout.
pub(crate) struct Sink {
    w: H5Writer,
    id: DsetId,
    path: PathBuf,
    /// Subtracted from every t; decided at the first event.
    offset: Option<i64>,
    rows: Vec<u32>,
}

impl Sink {
    /// Creates `path` (through a temporary file).
    pub(crate) fn create(path: &Path, info: &StreamInfo, opts: &SinkOptions) -> Result<Sink> {
        let enc = pipeline(opts, crate::formats::Format::H5V2e, false)?;
        let mut w = H5Writer::create(path, &opts.outputs)?;
        let id = w.add_dataset("/events", IntType { size: 4, signed: false }, 4, CHUNK_ROWS, enc);
        write_info(&mut w, "/", info)?;
        Ok(Sink {
            w,
            id,
            path: path.to_path_buf(),
            offset: None,
            rows: Vec::new(),
        })
    }
}

impl EventSink for Sink {
    fn write_batch(&mut self, b: &EventBatch) -> Result<()> {
        if b.is_empty() {
            return Ok(());
        }
        let off = *self.offset.get_or_insert_with(|| {
            let t0 = b.t[0];
            if (0..=u32::MAX as i64).contains(&t0) {
                0
            } else {
                t0
            }
        });
        self.rows.clear();
        self.rows.reserve(4 * b.len());
        for i in 0..b.len() {
            let t = match b.t[i].checked_sub(off) {
                Some(t) if (0..=u32::MAX as i64).contains(&t) => t,
                _ => {
                    return Err(Error::param(
                        "output format",
                        format!(
                            "{}: h5-v2e stores t as uint32 µs{}, and t = {} µs does not fit (about 71.6 minutes \
                         of range); use h5 or h5-dsec",
                            self.path.display(),
                            if off != 0 {
                                format!(" relative to the first event ({off} µs)")
                            } else {
                                String::new()
                            },
                            b.t[i]
                        ),
                    ))
                }
            };
            self.rows
                .extend_from_slice(&[t as u32, b.x[i] as u32, b.y[i] as u32, b.p[i] as u32]);
        }
        Ok(self.w.push(self.id, &self.rows)?)
    }

    fn finish(mut self: Box<Self>) -> Result<()> {
        if let Some(off) = self.offset.filter(|&o| o != 0) {
            self.w.set_attr("/events", "t_offset", AttrVal::I64(off))?;
        }
        Ok(self.w.finish()?)
    }
}

/// Opens the v2e layout: `events` is the (N, 4) dataset.
pub(crate) fn open(mut h5: H5, root: Object, events: Object, opts: &SourceOptions) -> Result<Box<dyn EventSource>> {
    let space = events.space.clone().unwrap_or_else(|| super::reader::Dataspace {
        dims: Vec::new(),
        null: true,
    });
    if space.dims.len() != 2 || space.dims[1] != 4 {
        return Err(layout_err(
            &h5,
            events.addr,
            format!(
                "/events has shape {:?}; the v2e layout is (N, 4) rows [t, x, y, p]",
                space.dims
            ),
        ));
    }
    let t_offset = events.attr("t_offset").and_then(Value::as_i64).unwrap_or(0);
    let stream = DatasetStream::new(&mut h5, "/events", &events)?;
    let info = read_info(&mut h5, &root, opts, None, &mut |h5| {
        let mut s = DatasetStream::new(h5, "/events", &events)?;
        scan_extent(h5, &mut s, None)
    })?;
    let cols = [0, 1, 2, 3].map(|col| Column { stream: 0, col });
    Ok(Box::new(ColumnSource::new(
        h5,
        crate::formats::Format::H5V2e,
        info,
        vec![stream],
        cols,
        t_offset,
        None,
    )?))
}
