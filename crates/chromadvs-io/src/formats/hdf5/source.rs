//! The event source shared by the three layouts: four columns (t, x, y, p), each a column of a
//! [`DatasetStream`] (four 1-D datasets, or one (N, 4) dataset), decoded in step, block by block, into
//! the caller's batch. Any integer type is accepted for each column; x and y must fit the sensor, t
//! (plus the layout's time offset) must fit an i64, and p is ON when positive.

use super::chunks::DatasetStream;
use super::layout_err;
use super::reader::{Datatype, H5};
use crate::error::Result;
use crate::event::EventBatch;
use crate::formats::{off_sensor, EventSource, StreamInfo};
use rayon::prelude::*;

/// One event column: which stream and which column of it.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Column {
    pub stream: usize,
    pub col: usize,
}

/// Random access to a DSEC-style millisecond index (`ms_to_idx`) for [`EventSource::seek_to_time`].
pub(crate) struct MsIndex {
    pub stream: DatasetStream,
}

/// Streams events out of column datasets.
pub(crate) struct ColumnSource {
    h5: H5,
    format: crate::formats::Format,
    info: StreamInfo,
    streams: Vec<DatasetStream>,
    /// Row of each stream's current block the next event comes from.
    pos: Vec<usize>,
    /// Columns t, x, y, p.
    cols: [Column; 4],
    total: u64,
    emitted: u64,
    /// Added to every t (µs).
    t_offset: i64,
    ms_index: Option<MsIndex>,
    scratch: Vec<i64>,
}

impl ColumnSource {
    /// A source over `streams` with columns `cols` (t, x, y, p); every column must have the same length.
    pub(crate) fn new(
        h5: H5,
        format: crate::formats::Format,
        info: StreamInfo,
        streams: Vec<DatasetStream>,
        cols: [Column; 4],
        t_offset: i64,
        ms_index: Option<MsIndex>,
    ) -> Result<ColumnSource> {
        let total = streams[cols[0].stream].rows;
        for (c, name) in cols.iter().zip(["t", "x", "y", "p"]) {
            let s = &streams[c.stream];
            if s.rows != total {
                return Err(layout_err(
                    &h5,
                    0,
                    format!(
                        "event columns differ in length: {} has {} rows, {} has {total}",
                        s.name, s.rows, streams[cols[0].stream].name
                    ),
                ));
            }
            match s.dtype {
                Datatype::Int { size, .. } if size <= 8 => {}
                ref other => {
                    return Err(layout_err(
                        &h5,
                        0,
                        format!("column {name} ({}) is {}, expected integers", s.name, other.describe()),
                    ))
                }
            }
            if c.col >= s.cols {
                return Err(layout_err(
                    &h5,
                    0,
                    format!("{} has {} columns, column {} needed", s.name, s.cols, c.col),
                ));
            }
        }
        let n = streams.len();
        Ok(ColumnSource {
            h5,
            format,
            info,
            streams,
            pos: vec![0; n],
            cols,
            total,
            emitted: 0,
            t_offset,
            ms_index,
            scratch: Vec::new(),
        })
    }

    /// Makes every stream continue at event `row`.
    fn seek_row(&mut self, row: u64) -> Result<()> {
        let row = row.min(self.total);
        for (s, p) in self.streams.iter_mut().zip(self.pos.iter_mut()) {
            let first = s.restart_at(row);
            if s.next_block(&mut self.h5)? {
                *p = (row - first) as usize;
            } else {
                *p = 0;
            }
        }
        self.emitted = row;
        Ok(())
    }
}

/// Appends `n` values of column `col` from row `from` of the stream's block to `out` as i64 (Err: the
/// index of a value beyond the i64 range).
fn append_i64(
    s: &DatasetStream,
    col: usize,
    from: usize,
    n: usize,
    out: &mut Vec<i64>,
) -> std::result::Result<(), usize> {
    let (size, signed, be) = match s.dtype {
        Datatype::Int {
            size,
            signed,
            big_endian,
        } if size <= 8 && col < s.cols => (size, signed, big_endian),
        // Callers check the type first; refuse rather than misread if one does not.
        _ => return Err(0),
    };
    let stride = s.cols * size;
    let bytes = &s.block[from * stride + col * size..];
    let base = out.len();
    out.reserve(n);
    macro_rules! run {
        ($t:ty, $conv:expr) => {{
            const W: usize = std::mem::size_of::<$t>();
            if stride == W {
                out.extend(
                    bytes[..n * W]
                        .chunks_exact(W)
                        .map(|b| $conv(<[u8; W]>::try_from(b).expect("width"))),
                );
            } else {
                out.extend(
                    (0..n).map(|i| $conv(<[u8; W]>::try_from(&bytes[i * stride..i * stride + W]).expect("width"))),
                );
            }
        }};
    }
    match (size, signed, be) {
        (1, false, _) => run!(u8, |b: [u8; 1]| b[0] as i64),
        (1, true, _) => run!(i8, |b: [u8; 1]| b[0] as i8 as i64),
        (2, false, false) => run!(u16, |b| u16::from_le_bytes(b) as i64),
        (2, true, false) => run!(i16, |b| i16::from_le_bytes(b) as i64),
        (4, false, false) => run!(u32, |b| u32::from_le_bytes(b) as i64),
        (4, true, false) => run!(i32, |b| i32::from_le_bytes(b) as i64),
        (8, true, false) => run!(i64, i64::from_le_bytes),
        (8, false, false) => {
            run!(u64, |b| u64::from_le_bytes(b) as i64);
            if let Some(i) = out[base..].iter().position(|&v| v < 0) {
                return Err(i);
            }
        }
        (2, false, true) => run!(u16, |b| u16::from_be_bytes(b) as i64),
        (2, true, true) => run!(i16, |b| i16::from_be_bytes(b) as i64),
        (4, false, true) => run!(u32, |b| u32::from_be_bytes(b) as i64),
        (4, true, true) => run!(i32, |b| i32::from_be_bytes(b) as i64),
        (8, true, true) => run!(i64, i64::from_be_bytes),
        (8, false, true) => {
            run!(u64, |b| u64::from_be_bytes(b) as i64);
            if let Some(i) = out[base..].iter().position(|&v| v < 0) {
                return Err(i);
            }
        }
        _ => {
            // Odd sizes (3, 5, 6, 7 bytes).
            for i in 0..n {
                let b = &bytes[i * stride..i * stride + size];
                let mut v = 0u64;
                for k in 0..size {
                    let byte = if be { b[size - 1 - k] } else { b[k] };
                    v |= (byte as u64) << (8 * k);
                }
                let v = if signed {
                    let shift = 64 - 8 * size as u32;
                    ((v << shift) as i64) >> shift
                } else {
                    v as i64
                };
                out.push(v);
            }
        }
    }
    Ok(())
}

/// True when the column is stored as little-endian u16 elements, one per row.
fn is_plain_u16(s: &DatasetStream) -> bool {
    s.cols == 1
        && s.dtype
            == Datatype::Int {
                size: 2,
                signed: false,
                big_endian: false,
            }
}

impl EventSource for ColumnSource {
    fn format(&self) -> crate::formats::Format {
        self.format
    }

    fn info(&self) -> &StreamInfo {
        &self.info
    }

    fn read_batch(&mut self, out: &mut EventBatch, max: usize) -> Result<usize> {
        let start = out.len();
        let max = max.max(1);
        while out.len() - start < max && self.emitted < self.total {
            // Read the blocks that are used up, then decode them: in parallel when there are several
            // (the four columns usually run out together).
            let mut fetched = 0;
            for (s, p) in self.streams.iter_mut().zip(self.pos.iter_mut()) {
                if *p >= s.block_len {
                    if !s.fetch(&mut self.h5)? {
                        return Err(layout_err(
                            &self.h5,
                            0,
                            format!("{} ended before its {} rows", s.name, s.rows),
                        ));
                    }
                    *p = 0;
                    fetched += 1;
                }
            }
            let path = &self.h5.path;
            if fetched > 1 {
                self.streams.par_iter_mut().try_for_each(|s| s.decode(path))?;
            } else {
                self.streams.iter_mut().try_for_each(|s| s.decode(path))?;
            }

            let avail = self
                .streams
                .iter()
                .zip(&self.pos)
                .map(|(s, &p)| s.block_len - p)
                .min()
                .unwrap_or(0);
            let n = avail
                .min(max - (out.len() - start))
                .min((self.total - self.emitted) as usize);
            if n == 0 {
                return Err(layout_err(&self.h5, 0, "event datasets are inconsistent (empty block)"));
            }
            let base = out.len();
            let event0 = self.emitted;
            // t
            let [ct, cx, cy, cp] = self.cols;
            let st = &self.streams[ct.stream];
            let beyond = |i: usize| {
                let e = event0 + i as u64;
                self.h5
                    .err(0, format!("{}: event {e} has a time beyond the int64 range", st.name))
            };
            if self.t_offset == 0 {
                append_i64(st, ct.col, self.pos[ct.stream], n, &mut out.t).map_err(beyond)?;
            } else {
                column_i64(st, ct.col, self.pos[ct.stream], n, &mut self.scratch).map_err(beyond)?;
                let off = self.t_offset;
                for (k, &v) in self.scratch.iter().enumerate() {
                    let t = v.checked_add(off).ok_or_else(|| {
                        self.h5
                            .err(0, format!("event {}: t + t_offset overflows int64", event0 + k as u64))
                    })?;
                    out.t.push(t);
                }
            }
            // x and y
            for (c, is_x) in [(cx, true), (cy, false)] {
                let s = &self.streams[c.stream];
                let dst = if is_x { &mut out.x } else { &mut out.y };
                let from = self.pos[c.stream];
                if is_plain_u16(s) {
                    let b = &s.block[from * 2..(from + n) * 2];
                    dst.extend(b.chunks_exact(2).map(|v| u16::from_le_bytes([v[0], v[1]])));
                } else {
                    column_i64(s, c.col, from, n, &mut self.scratch).map_err(|i| {
                        self.h5
                            .err(0, format!("{}: event {} is out of range", s.name, event0 + i as u64))
                    })?;
                    if let Some(i) = self.scratch.iter().position(|&v| !(0..=u16::MAX as i64).contains(&v)) {
                        let (x, y) = if is_x {
                            (self.scratch[i], 0)
                        } else {
                            (0, self.scratch[i])
                        };
                        return Err(off_sensor(
                            &self.h5.path,
                            format!("event {}", event0 + i as u64),
                            x.max(0) as u64,
                            y.max(0) as u64,
                            &self.info,
                        ));
                    }
                    dst.extend(self.scratch.iter().map(|&v| v as u16));
                }
            }
            // p
            let s = &self.streams[cp.stream];
            let from = self.pos[cp.stream];
            if s.cols == 1 && s.esize == 1 && matches!(s.dtype, Datatype::Int { signed: false, .. }) {
                out.p.extend(s.block[from..from + n].iter().map(|&v| v != 0));
            } else {
                column_i64(s, cp.col, from, n, &mut self.scratch)
                    .map_err(|_| self.h5.err(0, format!("{}: polarity out of range", s.name)))?;
                out.p.extend(self.scratch.iter().map(|&v| v > 0));
            }
            // Every event must lie on the sensor.
            let (w, h) = (self.info.width, self.info.height);
            let xs = &out.x[base..];
            let ys = &out.y[base..];
            let xmax = xs.iter().copied().max().unwrap_or(0) as usize;
            let ymax = ys.iter().copied().max().unwrap_or(0) as usize;
            if xmax >= w || ymax >= h {
                let i = xs
                    .iter()
                    .zip(ys)
                    .position(|(&x, &y)| x as usize >= w || y as usize >= h)
                    .unwrap_or(0);
                return Err(off_sensor(
                    &self.h5.path,
                    format!("event {}", event0 + i as u64),
                    xs[i] as u64,
                    ys[i] as u64,
                    &self.info,
                ));
            }
            // Advance each stream once, even when it serves several columns.
            for p in self.pos.iter_mut() {
                *p += n;
            }
            self.emitted += n as u64;
        }
        Ok(out.len() - start)
    }

    fn seek_to_time(&mut self, t_us: i64) -> Result<()> {
        let Some(ms) = self.ms_index.as_mut() else {
            return Ok(());
        };
        let rel = t_us.saturating_sub(self.t_offset);
        let rows = ms.stream.rows;
        if rel <= 0 || rows == 0 {
            return self.seek_row(0);
        }
        let m = ((rel / 1000) as u64).min(rows - 1);
        let first = ms.stream.restart_at(m);
        if !ms.stream.next_block(&mut self.h5)? {
            return Ok(());
        }
        let mut v = Vec::new();
        column_i64(&ms.stream, 0, (m - first) as usize, 1, &mut v)
            .map_err(|_| self.h5.err(0, "ms_to_idx value out of range"))?;
        let idx = v.first().copied().unwrap_or(0).max(0) as u64;
        self.seek_row(idx)
    }
}

/// Decodes `n` values of column `col` from row `from` of the stream's block into `out` (cleared).
fn column_i64(
    s: &DatasetStream,
    col: usize,
    from: usize,
    n: usize,
    out: &mut Vec<i64>,
) -> std::result::Result<(), usize> {
    out.clear();
    append_i64(s, col, from, n, out)
}

/// Decodes column `col` of the stream's whole current block into `out`; the error says why the
/// column is not one of integers that fit an i64.
pub(crate) fn int_column(s: &DatasetStream, col: usize, out: &mut Vec<i64>) -> std::result::Result<(), String> {
    if !matches!(s.dtype, Datatype::Int { size, .. } if size <= 8) || col >= s.cols {
        return Err(format!("{} is {}, expected integers", s.name, s.dtype.describe()));
    }
    column_i64(s, col, 0, s.block_len, out).map_err(|i| format!("{}: value {i} exceeds the int64 range", s.name))
}
