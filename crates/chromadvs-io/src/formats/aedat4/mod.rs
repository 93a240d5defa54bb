//! DV AEDAT 4.0 (`.aedat4`), the format of iniVation's DV software and dv-processing.
//!
//! A file is the 14-byte magic `#!AER-DAT4.0\r\n`, a `u32` size and the IOHeader flatbuffer
//! (compression, position of the file data table, XML description of the streams), then packets
//! (`i32` stream id, `u32` size, a compressed size-prefixed flatbuffer: events, a frame, IMU samples
//! or triggers), then the file data table (one entry per packet: offset, size, element count, first
//! and last time). Times are `i64` µs (DV writes Unix time), coordinates `i16` with the origin at the
//! top-left, `on` true for ON.
//!
//! Reading returns the first event stream's events, the first frame stream's frames (grey, colour
//! converted to grey), and counts IMU samples and triggers (`reader.rs`). Writing produces one event
//! stream (id 0) and, when frames are written, one 8-bit grey frame stream (id 1), LZ4-compressed by
//! default (`zstd` and `none` on request) (`writer.rs`). The sensor's CFA and our metadata go into extra
//! attributes of the description that DV tools ignore (`description.rs`).
//!
//! Files: `flatbuf.rs` (checked flatbuffer reading, the inline structs), `schema.rs` (the AEDAT 4 tables,
//! read and built), `codec.rs` (compression) with `lz4.rs` (the LZ4 frame decoder and event-packet
//! encoder), `description.rs` (the XML description), `reader.rs`, `writer.rs`, `tests.rs`.

mod codec;
mod description;
mod flatbuf;
mod lz4;
mod reader;
mod schema;
mod writer;

#[cfg(test)]
mod tests;

use super::{EventSink, EventSource, Input, SinkOptions, SourceOptions, StreamInfo};
use crate::error::Result;
use std::path::Path;

/// The first 14 bytes of every AEDAT 4.0 file.
pub const MAGIC: &[u8; 14] = b"#!AER-DAT4.0\r\n";

/// Opens a reader over an AEDAT 4.0 file (header and description are read here).
pub fn open(input: Input, opts: &SourceOptions) -> Result<Box<dyn EventSource>> {
    Ok(Box::new(reader::Aedat4Source::open(input, opts)?))
}

/// Creates a writer for `path`; `opts.compression` picks `lz4` (default), `zstd` or `none`.
pub fn create(path: &Path, info: &StreamInfo, opts: &SinkOptions) -> Result<Box<dyn EventSink>> {
    Ok(Box::new(writer::Aedat4Sink::create(
        path,
        info,
        opts.compression,
        &opts.outputs,
    )?))
}
