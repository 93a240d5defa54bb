//! HDF5 event files in three layouts, read and written by a small HDF5 implementation of our own.
//!
//! | format    | datasets                                                                   |
//! |-----------|----------------------------------------------------------------------------|
//! | `h5`      | `/events/t` int64 µs, `/events/x`, `/events/y` uint16, `/events/p` uint8 (1 = ON) |
//! | `h5-v2e`  | `/events` (N, 4) uint32 rows `[t µs, x, y, p]`, as v2e's `--dvs_h5` writes it |
//! | `h5-dsec` | `/events/{p,t,x,y}` (t uint32 µs relative to `/t_offset`), `/ms_to_idx` uint64, `/t_offset` int64 |
//!
//! Every layout records the stream's metadata as attributes of the root group: `width`, `height`
//! (pixels), `cfa` (e.g. `RG/BW`), `sensor`, `theta_on`, `theta_off` (log units), `tool`, and the
//! other parameters as two string arrays `param_keys` / `param_values` (arrays keep their order and
//! allow any key). Our reader restores them; other tools ignore them. Files without them get their
//! size from `--sensor-size`, else 640×480 for DSEC, else from a first pass over x and y, and a mono
//! CFA (or `--sensor`'s).
//!
//! Layout details: `h5` chunks (65,536 events) are shuffled and deflated at level 4, h5py's default
//! (`--compression gzip`, the default), stored raw (`none`) or Blosc-compressed (`blosc-zstd`,
//! `blosc-lz4`). `h5-v2e` is deflated without shuffle, as v2e does, and stores t as uint32: when the
//! first event's time does not fit (before 0 or after 2^32 − 1 µs), every t is stored relative to it and
//! the offset (µs) is kept in an int64 attribute `t_offset` of `/events`; a later time that still does
//! not fit is an error.
//! `h5-dsec` stores t relative to `t_offset` (the first event's time), computes `ms_to_idx` while
//! streaming (`t[ms_to_idx[m]] >= 1000·m > t[ms_to_idx[m] − 1]`, one entry per millisecond up to the last
//! event), needs time-ordered events, and compresses with Blosc + zstd as DSEC ships it (filter 32001 with
//! byte shuffle, what hdf5plugin's `Blosc(cname='zstd', shuffle=SHUFFLE)` writes; clevel 2, i.e. zstd
//! level 3: seven times faster to write than clevel 5 for 3% more bytes); `gzip`, `blosc-lz4` and
//! `none` are accepted too.
//!
//! Why our own HDF5 code: the pure-Rust HDF5 crates are young, lack Blosc (so cannot read DSEC) and
//! were not written for hostile input; libhdf5 (through `hdf5-metno`) would need a system library or a
//! C build. The subset event files need is small, so chromadvs implements it in Rust, its structures
//! compared with what h5py 3.16 / HDF5 2.0 (+ hdf5plugin 7.1) write, and every layout read back by h5py:
//!
//! * the writer (`writer`) produces the classic format (superblock 0, version-1 object headers,
//!   symbol-table groups, version-1 chunk B-trees) that every HDF5 since 1.8 reads, streaming chunks as
//!   events arrive and writing the metadata at the end;
//! * the reader (`reader`, `chunks`, `fheap`) also reads what h5py writes with
//!   `libver='latest'` (superblock 2/3, version-2 object headers, link messages, single-chunk,
//!   implicit, fixed-array and extensible-array chunk indexes, dense attributes and links); filters
//!   (`filters`, `blosc`): deflate, shuffle, fletcher32, LZF, Blosc (BloscLZ, LZ4, zlib, zstd, byte
//!   and bit shuffle). Anything else is an error that names the feature: version-2 B-tree chunk
//!   indexes (several unlimited dimensions), virtual datasets, messages shared through the file's
//!   shared-message table, filtered fractal heaps, szip / N-bit / scale-offset and other plugin
//!   filters, compound or float event columns.
//!
//! The container code (`reader`, `chunks`, `fheap`, `writer`; `filters`, `blosc` and `checksum` below
//! them) never names an event: it returns its own [`error::Hdf5Error`] (place, problem and kind, or
//! the I/O failure), which becomes the crate's [`Error`], with the same words and kind, where the
//! event layouts (`ours`, `v2e`, `dsec`, `source` and this file) call it. What the layouts find wrong
//! with a file's content as events they report themselves (`layout_err`).
//!
//! The reader streams: each column keeps one decoded chunk in memory (chunks are bounded to 64 MiB),
//! columns that need their next chunk at the same time are decoded in parallel, and every address and
//! size is checked against the file length before use. A chunk that was never written (which HDF5
//! would read as fill values) is an error: in an event column it means an incomplete file.

mod blosc;
mod checksum;
mod chunks;
mod dsec;
mod error;
mod fheap;
mod filters;
mod ours;
mod reader;
mod source;
mod v2e;
mod writer;

use super::{Compression, EventSink, EventSource, Format, Input, SinkOptions, SourceOptions, StreamInfo};
use crate::error::{Error, Result};
use crate::sensor::Cfa;
use chunks::DatasetStream;
use filters::Encode;
use reader::{Object, Value, H5};
use std::path::Path;
use writer::{AttrVal, H5Writer};

/// Events per chunk of the 1-D event datasets the writers create.
const CHUNK_EVENTS: usize = 1 << 16;
/// Deflate level of `--compression gzip` (h5py's default).
const GZIP_LEVEL: u32 = 4;

/// Opens a reader, detecting the layout from the datasets present.
pub fn open(input: Input, opts: &SourceOptions) -> Result<Box<dyn EventSource>> {
    let mut h5 = H5::open(input, &opts.limits)?;
    let root = h5.object(h5.root)?;
    let members = h5.members(&root)?;
    let has = |n: &str| members.iter().any(|(m, _)| m == n);
    if let Some(&(_, addr)) = members.iter().find(|(m, _)| m == "events") {
        let events = h5.object(addr)?;
        if !events.is_group() {
            return v2e::open(h5, root, events, opts);
        }
        let inner = h5.members(&events)?;
        let names: Vec<&str> = inner.iter().map(|(n, _)| n.as_str()).collect();
        if ["t", "x", "y", "p"].iter().all(|c| names.contains(c)) {
            if has("ms_to_idx") || has("t_offset") {
                return dsec::open(h5, root, &inner, &members, opts);
            }
            return ours::open(h5, root, &inner, "/events", opts);
        }
        return Err(layout_err(
            &h5,
            0,
            format!(
                "/events holds {:?}, not the datasets t, x, y and p of an event file",
                names
            ),
        ));
    }
    if ["t", "x", "y", "p"].iter().all(|c| has(c)) {
        return ours::open(h5, root.clone(), &members, "", opts);
    }
    let names: Vec<&str> = members.iter().map(|(n, _)| n.as_str()).collect();
    Err(layout_err(
        &h5,
        0,
        format!(
            "no event data found (expected /events as an (N, 4) dataset, or /events/t, x, y, p); the root \
             group holds {names:?}"
        ),
    ))
}

/// Creates a writer for `layout` (`h5`, `h5-v2e` or `h5-dsec`).
pub fn create(path: &Path, layout: &str, info: &StreamInfo, opts: &SinkOptions) -> Result<Box<dyn EventSink>> {
    match layout {
        "h5" => Ok(Box::new(ours::Sink::create(path, info, opts)?)),
        "h5-v2e" => Ok(Box::new(v2e::Sink::create(path, info, opts)?)),
        "h5-dsec" => Ok(Box::new(dsec::Sink::create(path, info, opts)?)),
        other => Err(Error::param(
            "output format",
            format!("'{other}' is not an HDF5 layout"),
        )),
    }
}

/// The filter pipeline for `--compression` (the `layout`'s default when none is given). Shuffle goes with
/// deflate in our layout (it roughly halves the size of the time column) but not in v2e's, which uses
/// plain gzip.
fn pipeline(opts: &SinkOptions, layout: Format, shuffle_gzip: bool) -> Result<Vec<Encode>> {
    let blosc = |codec| {
        Encode::Blosc(blosc::Params {
            clevel: 2,
            shuffle: true,
            codec,
        })
    };
    Ok(match opts.compression.unwrap_or(Compression::default_for(layout)) {
        Compression::None => Vec::new(),
        Compression::Gzip if shuffle_gzip => vec![Encode::Shuffle, Encode::Deflate(GZIP_LEVEL)],
        Compression::Gzip => vec![Encode::Deflate(GZIP_LEVEL)],
        Compression::BloscZstd => vec![blosc(blosc::Codec::Zstd)],
        Compression::BloscLz4 => vec![blosc(blosc::Codec::Lz4)],
        c @ (Compression::Lz4 | Compression::Zstd | Compression::Deflate | Compression::Bz2) => {
            return Err(c.refused(layout))
        }
    })
}

/// An error of an event layout at byte `at` of the container's file: what the file holds is not
/// events as the layout expects (the container's own errors come from its code as [`error::Hdf5Error`]).
fn layout_err(h5: &H5, at: u64, problem: impl Into<String>) -> Error {
    Error::format(&h5.path, format!("byte {at}"), problem.into())
}

/// Records `info` as attributes of the object at `obj`.
fn write_info(w: &mut H5Writer, obj: &str, info: &StreamInfo) -> Result<()> {
    w.set_attr(obj, "width", AttrVal::U64(info.width as u64))?;
    w.set_attr(obj, "height", AttrVal::U64(info.height as u64))?;
    w.set_attr(obj, "cfa", AttrVal::Str(info.cfa.to_string()))?;
    w.set_attr(obj, "sensor", AttrVal::Str(info.sensor_name.clone()))?;
    w.set_attr(obj, "theta_on", AttrVal::F64(info.theta_on))?;
    w.set_attr(obj, "theta_off", AttrVal::F64(info.theta_off))?;
    w.set_attr(obj, "tool", AttrVal::Str(info.tool.clone()))?;
    if !info.params.is_empty() {
        let keys = info.params.iter().map(|(k, _)| k.clone()).collect();
        let values = info.params.iter().map(|(_, v)| v.clone()).collect();
        w.set_attr(obj, "param_keys", AttrVal::Strs(keys))?;
        w.set_attr(obj, "param_values", AttrVal::Strs(values))?;
    }
    Ok(())
}

/// The stream description from `obj`'s attributes, with `opts` applied. The sensor size comes from
/// `opts`, else the attributes, else `fallback`, else `scan` (a pass over the columns).
fn read_info(
    h5: &mut H5,
    obj: &Object,
    opts: &SourceOptions,
    fallback: Option<(usize, usize)>,
    scan: &mut dyn FnMut(&mut H5) -> Result<(usize, usize)>,
) -> Result<StreamInfo> {
    let dim = |n: &str| {
        obj.attr(n)
            .and_then(Value::as_u64)
            .filter(|&v| (1..=65_536).contains(&v))
    };
    let size = match (dim("width"), dim("height")) {
        (Some(w), Some(h)) => Some((w as usize, h as usize)),
        _ => None,
    };
    let (w, h) = match (opts.sensor_size, size, fallback) {
        (Some(s), _, _) => s,
        (None, Some(s), _) => s,
        (None, None, Some(s)) => s,
        (None, None, None) => scan(h5)?,
    };
    let mut info = StreamInfo::mono(w, h);
    let mut has_cfa = false;
    if let Some(c) = obj.attr("cfa").and_then(Value::as_str) {
        info.cfa = Cfa::parse(c).map_err(|e| h5.err(0, format!("attribute cfa '{c}': {e}")))?;
        has_cfa = true;
    }
    if let Some(s) = obj.attr("sensor").and_then(Value::as_str) {
        info.sensor_name = s.to_string();
    }
    if let Some(v) = obj.attr("theta_on").and_then(Value::as_f64) {
        info.theta_on = v;
    }
    if let Some(v) = obj.attr("theta_off").and_then(Value::as_f64) {
        info.theta_off = v;
    }
    info.tool = obj.attr("tool").and_then(Value::as_str).unwrap_or("").to_string();
    if let (Some(k), Some(v)) = (
        obj.attr("param_keys").and_then(Value::as_strings),
        obj.attr("param_values").and_then(Value::as_strings),
    ) {
        info.params = k.iter().cloned().zip(v.iter().cloned()).collect();
    }
    Ok(super::apply_overrides(info, opts, has_cfa))
}

/// The sensor size that holds every event: (max x + 1, max y + 1), from one streaming pass over the
/// x and y columns: column 0 of `xs` and `ys` (two 1-D datasets), or columns 1 and 2 of `xs` alone (an
/// (N, 4) dataset) when `ys` is None.
fn scan_extent(h5: &mut H5, xs: &mut DatasetStream, ys: Option<&mut DatasetStream>) -> Result<(usize, usize)> {
    let (mut mx, mut my) = (0i64, 0i64);
    let mut v = Vec::new();
    let max = |v: &[i64]| v.iter().copied().max().unwrap_or(0);
    while xs.next_block(h5)? {
        let xcol = if ys.is_some() { 0 } else { 1 };
        source::int_column(xs, xcol, &mut v).map_err(|m| h5.err(0, m))?;
        mx = mx.max(max(&v));
        if ys.is_none() {
            source::int_column(xs, 2, &mut v).map_err(|m| h5.err(0, m))?;
            my = my.max(max(&v));
        }
    }
    if let Some(ys) = ys {
        while ys.next_block(h5)? {
            source::int_column(ys, 0, &mut v).map_err(|m| h5.err(0, m))?;
            my = my.max(max(&v));
        }
    }
    if mx > 65_535 || my > 65_535 {
        return Err(layout_err(
            h5,
            0,
            format!("events reach x = {mx}, y = {my}, beyond any sensor (pass --sensor-size)"),
        ));
    }
    Ok((mx as usize + 1, my as usize + 1))
}

#[cfg(test)]
mod tests;
