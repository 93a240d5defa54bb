//! The AEDAT 4 flatbuffer tables: reading them through [`super::flatbuf`] and building them with
//! `flatbuffers::FlatBufferBuilder`.
//!
//! Schemas (field ids in declaration order; checked against files dv-processing 2.0.4 writes and the
//! DV-written sample recording):
//!
//! ```text
//! IOHE  table IOHeader { compression:int32 = 0; file_data_position:int64 = -1; description:string; }
//! FTAB  struct PacketHeader { track_id:int32; size:int32; }
//!       table FileDataDefinition { byte_offset:int64; packet_header:PacketHeader; elements_count:int64;
//!                                  start_t:int64; end_t:int64; }
//!       table FileDataTable { file_data_definitions:[FileDataDefinition]; }
//! EVTS  struct Event { t:int64; x:int16; y:int16; on:bool; }   // 16 bytes, 3 bytes padding
//!       table EventPacket { elements:[Event]; }
//! FRME  table Frame { timestamp, timestampStartOfFrame, timestampEndOfFrame, timestampStartOfExposure,
//!                     timestampEndOfExposure:int64; format:int8 (OpenCV type: 0 = 8UC1, 16 = 8UC3 BGR,
//!                     24 = 8UC4 BGRA); sizeX, sizeY, positionX, positionY:int16; pixels:[uint8];
//!                     exposure:int64; source:int8; }
//! IMUS  table IMUPacket { elements:[IMU]; }        (IMU: t:int64 then ten floats)
//! TRIG  table TriggerPacket { elements:[Trigger]; } (Trigger: t:int64; type:int8)
//! ```
//!
//! Every packet payload (after decompression) and the file data table are size-prefixed flatbuffers with
//! the identifier at bytes 8..12; the IOHeader is size-prefixed too.

use super::flatbuf::{size_prefixed_root, FbError, FbResult, WireEvent, WirePacketHeader};
use crate::bytes::le_i32;
use crate::formats::side::{ImuSample, Trigger};
use flatbuffers::{FlatBufferBuilder, WIPOffset};

/// IOHeader identifier.
pub(crate) const IOHEADER_ID: &[u8; 4] = b"IOHE";
/// File data table identifier.
pub(crate) const TABLE_ID: &[u8; 4] = b"FTAB";
/// Event packet identifier.
pub(crate) const EVENTS_ID: &[u8; 4] = b"EVTS";
/// Frame identifier.
pub(crate) const FRAME_ID: &[u8; 4] = b"FRME";
/// IMU packet identifier.
pub(crate) const IMU_ID: &[u8; 4] = b"IMUS";
/// Trigger packet identifier.
pub(crate) const TRIGGER_ID: &[u8; 4] = b"TRIG";

/// Bytes of one wire `Event`.
pub(crate) const EVENT_BYTES: usize = 16;

/// Vtable slot of field `id` (what `push_slot` takes).
const fn slot(id: u16) -> u16 {
    4 + 2 * id
}

fn ident(id: &[u8; 4]) -> &str {
    std::str::from_utf8(id).expect("identifiers are ASCII")
}

/// The decoded IOHeader.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct IoHeader {
    /// Compression code (0 none, 1 LZ4, 2 LZ4 high, 3 Zstd, 4 Zstd high).
    pub compression: i32,
    /// Byte offset of the file data table, −1 when the writer did not finish.
    pub data_table_position: i64,
    /// XML description of the streams.
    pub description: String,
}

/// Reads a size-prefixed IOHeader.
pub(crate) fn parse_io_header(buf: &[u8]) -> FbResult<IoHeader> {
    let t = size_prefixed_root(buf, IOHEADER_ID)?;
    let description = t.string(2)?.ok_or_else(|| FbError {
        at: t.pos(),
        what: "the IOHeader has no stream description".into(),
    })?;
    Ok(IoHeader {
        compression: t.i32(0, 0)?,
        data_table_position: t.i64(1, -1)?,
        description: description.to_string(),
    })
}

/// Builds a size-prefixed IOHeader. Every field is written (also defaults) so that a header built
/// again with another table position and a description of the same length has the same size.
pub(crate) fn build_io_header(h: &IoHeader) -> Vec<u8> {
    let mut b = FlatBufferBuilder::with_capacity(h.description.len() + 64);
    let d = b.create_string(&h.description);
    let start = b.start_table();
    b.push_slot_always::<i64>(slot(1), h.data_table_position);
    b.push_slot_always(slot(2), d);
    b.push_slot_always::<i32>(slot(0), h.compression);
    let root = b.end_table(start);
    b.finish_size_prefixed(root, Some(ident(IOHEADER_ID)));
    b.finished_data().to_vec()
}

/// One entry of the file data table: where a packet is and what it holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct TableEntry {
    /// Offset of the packet's (compressed) payload in the file: packet start + 8.
    pub byte_offset: i64,
    /// Stream id.
    pub stream: i32,
    /// Compressed payload size, bytes.
    pub size: i32,
    /// Number of elements (events, frames, samples).
    pub elements: i64,
    /// Time of the first element, µs.
    pub start_t: i64,
    /// Time of the last element, µs.
    pub end_t: i64,
}

/// Builds the size-prefixed file data table.
pub(crate) fn build_data_table(entries: &[TableEntry]) -> Vec<u8> {
    let mut b = FlatBufferBuilder::with_capacity(64 + entries.len() * 64);
    let mut defs = Vec::with_capacity(entries.len());
    for e in entries {
        let start = b.start_table();
        b.push_slot_always::<i64>(slot(0), e.byte_offset);
        b.push_slot_always::<i64>(slot(2), e.elements);
        b.push_slot_always::<i64>(slot(3), e.start_t);
        b.push_slot_always::<i64>(slot(4), e.end_t);
        b.push_slot_always(slot(1), WirePacketHeader::new(e.stream, e.size));
        defs.push(b.end_table(start));
    }
    let v = b.create_vector(&defs);
    let start = b.start_table();
    b.push_slot_always(slot(0), v);
    let root = b.end_table(start);
    b.finish_size_prefixed(root, Some(ident(TABLE_ID)));
    b.finished_data().to_vec()
}

/// Calls `visit` with every table entry in order until it returns false.
pub(crate) fn visit_data_table(buf: &[u8], visit: &mut dyn FnMut(TableEntry) -> bool) -> FbResult<()> {
    let t = size_prefixed_root(buf, TABLE_ID)?;
    let Some(defs) = t.tables(0)? else {
        return Ok(());
    };
    for i in 0..defs.len() {
        let d = defs.get(i)?;
        let header = d.struct_bytes(1, 8)?.ok_or_else(|| FbError {
            at: d.pos(),
            what: format!("file data table entry {i} has no packet header"),
        })?;
        let e = TableEntry {
            byte_offset: d.i64(0, 0)?,
            stream: le_i32(header, 0),
            size: le_i32(header, 4),
            elements: d.i64(2, 0)?,
            start_t: d.i64(3, 0)?,
            end_t: d.i64(4, 0)?,
        };
        if !visit(e) {
            break;
        }
    }
    Ok(())
}

/// The raw `Event` array of a size-prefixed event packet: `16 × n` bytes (none when the packet has no
/// elements vector).
pub(crate) fn event_elements(buf: &[u8]) -> FbResult<&[u8]> {
    let t = size_prefixed_root(buf, EVENTS_ID)?;
    Ok(t.vector(0, EVENT_BYTES)?.map_or(&[][..], |(b, _)| b))
}

/// Builds a size-prefixed event packet from columns of equal length in `b` and returns its bytes.
/// `scratch` (the wire structs) and `b` are reused between calls so a packet costs no allocation.
pub(crate) fn build_event_packet<'b>(
    t: &[i64],
    x: &[u16],
    y: &[u16],
    p: &[bool],
    scratch: &mut Vec<WireEvent>,
    b: &'b mut FlatBufferBuilder<'_>,
) -> &'b [u8] {
    debug_assert!(t.len() == x.len() && t.len() == y.len() && t.len() == p.len());
    scratch.clear();
    // The writer checked that coordinates fit in i16 (sensor sides at most 32768).
    scratch.extend(
        t.iter()
            .zip(x)
            .zip(y)
            .zip(p)
            .map(|(((&t, &x), &y), &p)| WireEvent::new(t, x as i16, y as i16, p)),
    );
    b.reset();
    let v = b.create_vector(scratch);
    let start = b.start_table();
    b.push_slot_always(slot(0), v);
    let root = b.end_table(start);
    b.finish_size_prefixed(root, Some(ident(EVENTS_ID)));
    b.finished_data()
}

/// The fields of a `Frame` this crate uses.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct FrameFields<'a> {
    /// `timestamp`, µs.
    pub t: i64,
    /// Start of exposure, µs (0 when absent).
    pub exposure_start: i64,
    /// End of exposure, µs (0 when absent).
    pub exposure_end: i64,
    /// OpenCV pixel type (0 = 8UC1, 16 = 8UC3 BGR, 24 = 8UC4 BGRA, …).
    pub format: i8,
    /// Width, pixels.
    pub width: i16,
    /// Height, pixels.
    pub height: i16,
    /// Region-of-interest offset, pixels.
    pub position: (i16, i16),
    /// Pixel bytes, row-major.
    pub pixels: &'a [u8],
}

/// Reads a size-prefixed frame.
pub(crate) fn parse_frame(buf: &[u8]) -> FbResult<FrameFields<'_>> {
    let t = size_prefixed_root(buf, FRAME_ID)?;
    Ok(FrameFields {
        t: t.i64(0, 0)?,
        exposure_start: t.i64(3, 0)?,
        exposure_end: t.i64(4, 0)?,
        format: t.i8(5, 0)?,
        width: t.i16(6, 0)?,
        height: t.i16(7, 0)?,
        position: (t.i16(8, 0)?, t.i16(9, 0)?),
        pixels: t.vector(10, 1)?.map_or(&[][..], |(b, _)| b),
    })
}

/// Builds a size-prefixed 8-bit grey frame. `timestamp`, start of frame and start of exposure are
/// `t_start`, end of frame and end of exposure `t_end` (dv-processing sets `timestamp` to the start
/// of exposure); `exposure` is their difference and `source` is SENSOR (1).
pub(crate) fn build_grey_frame(t_start: i64, t_end: i64, width: i16, height: i16, pixels: &[u8]) -> Vec<u8> {
    let mut b = FlatBufferBuilder::with_capacity(pixels.len() + 128);
    let px = b.create_vector(pixels);
    let start = b.start_table();
    b.push_slot_always::<i64>(slot(0), t_start);
    b.push_slot_always::<i64>(slot(1), t_start);
    b.push_slot_always::<i64>(slot(2), t_end);
    b.push_slot_always::<i64>(slot(3), t_start);
    b.push_slot_always::<i64>(slot(4), t_end);
    b.push_slot_always::<i64>(slot(11), t_end - t_start);
    b.push_slot_always::<WIPOffset<_>>(slot(10), px);
    b.push_slot_always::<i16>(slot(6), width);
    b.push_slot_always::<i16>(slot(7), height);
    b.push_slot_always::<i16>(slot(8), 0);
    b.push_slot_always::<i16>(slot(9), 0);
    b.push_slot_always::<i8>(slot(5), 0);
    b.push_slot_always::<i8>(slot(12), 1);
    let root = b.end_table(start);
    b.finish_size_prefixed(root, Some(ident(FRAME_ID)));
    b.finished_data().to_vec()
}

/// The samples of a size-prefixed IMU packet (`IMUS`): each `IMU` table holds the time (field 0), the
/// temperature (1), acceleration x, y, z (2-4), angular velocity (5-7) and magnetic field (8-10).
pub(crate) fn parse_imu_packet(buf: &[u8], out: &mut Vec<ImuSample>) -> FbResult<usize> {
    let t = size_prefixed_root(buf, IMU_ID)?;
    let Some(v) = t.tables(0)? else {
        return Ok(0);
    };
    for i in 0..v.len() {
        let e = v.get(i)?;
        let f = |id| e.f32(id, 0.0);
        out.push(ImuSample {
            t_us: e.i64(0, 0)?,
            temperature_c: f(1)?,
            accel_g: [f(2)?, f(3)?, f(4)?],
            gyro_dps: [f(5)?, f(6)?, f(7)?],
            mag_ut: [f(8)?, f(9)?, f(10)?],
        });
    }
    Ok(v.len())
}

/// The triggers of a size-prefixed trigger packet (`TRIG`): each `Trigger` table holds the time (field
/// 0) and the type (1).
pub(crate) fn parse_trigger_packet(buf: &[u8], out: &mut Vec<Trigger>) -> FbResult<usize> {
    let t = size_prefixed_root(buf, TRIGGER_ID)?;
    let Some(v) = t.tables(0)? else {
        return Ok(0);
    };
    for i in 0..v.len() {
        let e = v.get(i)?;
        out.push(Trigger {
            t_us: e.i64(0, 0)?,
            kind: e.i8(1, 0)?,
        });
    }
    Ok(v.len())
}

/// Builds a size-prefixed IMU packet.
pub(crate) fn build_imu_packet(samples: &[ImuSample]) -> Vec<u8> {
    let mut b = FlatBufferBuilder::with_capacity(64 + samples.len() * 64);
    let mut elements = Vec::with_capacity(samples.len());
    for s in samples {
        let start = b.start_table();
        b.push_slot_always::<i64>(slot(0), s.t_us);
        let values = [s.temperature_c]
            .iter()
            .chain(&s.accel_g)
            .chain(&s.gyro_dps)
            .chain(&s.mag_ut)
            .copied()
            .collect::<Vec<f32>>();
        for (k, v) in values.into_iter().enumerate() {
            b.push_slot_always::<f32>(slot(1 + k as u16), v);
        }
        elements.push(b.end_table(start));
    }
    finish_packet(&mut b, &elements, IMU_ID)
}

/// Builds a size-prefixed trigger packet.
pub(crate) fn build_trigger_packet(triggers: &[Trigger]) -> Vec<u8> {
    let mut b = FlatBufferBuilder::with_capacity(64 + triggers.len() * 24);
    let mut elements = Vec::with_capacity(triggers.len());
    for tr in triggers {
        let start = b.start_table();
        b.push_slot_always::<i64>(slot(0), tr.t_us);
        b.push_slot_always::<i8>(slot(1), tr.kind);
        elements.push(b.end_table(start));
    }
    finish_packet(&mut b, &elements, TRIGGER_ID)
}

fn finish_packet(
    b: &mut FlatBufferBuilder<'_>,
    elements: &[WIPOffset<flatbuffers::TableFinishedWIPOffset>],
    id: &[u8; 4],
) -> Vec<u8> {
    let v = b.create_vector(elements);
    let start = b.start_table();
    b.push_slot_always(slot(0), v);
    let root = b.end_table(start);
    b.finish_size_prefixed(root, Some(ident(id)));
    b.finished_data().to_vec()
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// An IOHeader with the table layout dv-processing 2.0.4 writes (vtable before the table; compression
    /// at table offset 4, description offset at 8, position at 12), here with compression ZSTD, position
    /// 945243 and the description "abc". Laid out by hand from the bytes of such a file.
    fn dv_like_header() -> Vec<u8> {
        let mut b = Vec::new();
        b.extend_from_slice(&0u32.to_le_bytes()); // size, patched
        b.extend_from_slice(&20u32.to_le_bytes()); // root -> 24
        b.extend_from_slice(b"IOHE");
        b.extend_from_slice(&[0, 0]); // 12: padding
        for v in [10u16, 20, 4, 12, 8] {
            b.extend_from_slice(&v.to_le_bytes()); // 14..24 vtable
        }
        b.extend_from_slice(&10i32.to_le_bytes()); // 24: soffset -> 14
        b.extend_from_slice(&3i32.to_le_bytes()); // 28: compression = ZSTD
        b.extend_from_slice(&12u32.to_le_bytes()); // 32: description -> 44
        b.extend_from_slice(&945_243i64.to_le_bytes()); // 36: file_data_position
        b.extend_from_slice(&3u32.to_le_bytes()); // 44
        b.extend_from_slice(b"abc\0");
        let n = (b.len() - 4) as u32;
        b[0..4].copy_from_slice(&n.to_le_bytes());
        b
    }

    #[test]
    fn io_header_hand_laid_and_round_trip() {
        let h = parse_io_header(&dv_like_header()).unwrap();
        assert_eq!(
            h,
            IoHeader {
                compression: 3,
                data_table_position: 945_243,
                description: "abc".into()
            }
        );
        let h2 = IoHeader {
            compression: 1,
            data_table_position: -1,
            description: "<dv/>".into(),
        };
        let bytes = build_io_header(&h2);
        assert_eq!(&bytes[8..12], b"IOHE");
        assert_eq!(parse_io_header(&bytes).unwrap(), h2);
        let patched = build_io_header(&IoHeader {
            data_table_position: 1 << 40,
            ..h2.clone()
        });
        assert_eq!(patched.len(), bytes.len(), "same description length, same size");
    }

    #[test]
    fn event_packet_layout() {
        let mut scratch = Vec::new();
        let mut b = FlatBufferBuilder::new();
        let pkt = build_event_packet(
            &[5, 1 << 50],
            &[1, 345],
            &[2, 259],
            &[true, false],
            &mut scratch,
            &mut b,
        )
        .to_vec();
        assert_eq!(&pkt[8..12], b"EVTS");
        assert_eq!(
            u32::from_le_bytes(pkt[0..4].try_into().unwrap()) as usize,
            pkt.len() - 4
        );
        let el = event_elements(&pkt).unwrap();
        assert_eq!(el.len(), 32);
        assert_eq!(el[0..16], WireEvent::new(5, 1, 2, true).0);
        assert_eq!(el[16..32], WireEvent::new(1 << 50, 345, 259, false).0);
        // Elements are 8-aligned counted from the start of the size-prefixed buffer, as in DV files.
        let start = el.as_ptr() as usize - pkt.as_ptr() as usize;
        assert_eq!(start % 8, 0, "element array at {start}");
    }

    #[test]
    fn frame_and_table_round_trip() {
        let px: Vec<u8> = (0..12u8).collect();
        let f = build_grey_frame(100, 250, 4, 3, &px);
        let r = parse_frame(&f).unwrap();
        assert_eq!((r.t, r.exposure_start, r.exposure_end), (100, 100, 250));
        assert_eq!((r.format, r.width, r.height, r.position), (0, 4, 3, (0, 0)));
        assert_eq!(r.pixels, &px[..]);

        let entries: Vec<TableEntry> = (0..3)
            .map(|i| TableEntry {
                byte_offset: 1000 + i,
                stream: i as i32,
                size: 77,
                elements: 4096,
                start_t: -5 + i,
                end_t: 1 << 45,
            })
            .collect();
        let t = build_data_table(&entries);
        let mut back = Vec::new();
        visit_data_table(&t, &mut |e| {
            back.push(e);
            true
        })
        .unwrap();
        assert_eq!(back, entries);
    }
}
