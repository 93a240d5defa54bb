//! Packet compression: the five codes of the IOHeader, bounded decompression and compression.
//!
//! DV compresses every packet payload (and the file data table) on its own: an LZ4 *frame* (magic
//! `04 22 4D 18`; DV writes linked 64 KiB blocks, faery independent ones with a content checksum) or a
//! Zstandard frame. Decompression never produces more than a caller-given limit: a payload that would
//! inflate beyond it gives [`Inflate::TooBig`] without allocating more than the limit.

use super::lz4;
use crate::error::Result;
use crate::formats::{Compression as Choice, Format};
use std::cell::RefCell;
use std::io::{Read, Write};

/// Compression of an AEDAT 4 file (IOHeader `compression` field).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Compression {
    /// Stored as is.
    None,
    /// LZ4 frame, fast mode.
    Lz4,
    /// LZ4 frame, high-compression mode (read only: same decoder as [`Compression::Lz4`]).
    Lz4High,
    /// Zstandard, default level.
    Zstd,
    /// Zstandard, high level (read only: same decoder as [`Compression::Zstd`]).
    ZstdHigh,
}

/// Zstandard level used when writing (zstd's default, as DV's `ZSTD`).
const ZSTD_LEVEL: i32 = 3;

impl Compression {
    /// From the IOHeader code.
    pub fn from_code(code: i32) -> Option<Compression> {
        Some(match code {
            0 => Compression::None,
            1 => Compression::Lz4,
            2 => Compression::Lz4High,
            3 => Compression::Zstd,
            4 => Compression::ZstdHigh,
            _ => return None,
        })
    }

    /// The IOHeader code.
    pub fn code(self) -> i32 {
        match self {
            Compression::None => 0,
            Compression::Lz4 => 1,
            Compression::Lz4High => 2,
            Compression::Zstd => 3,
            Compression::ZstdHigh => 4,
        }
    }

    /// The name DV writes in the `compression` attribute of each stream.
    pub fn dv_name(self) -> &'static str {
        match self {
            Compression::None => "NONE",
            Compression::Lz4 => "LZ4",
            Compression::Lz4High => "LZ4_HIGH",
            Compression::Zstd => "ZSTD",
            Compression::ZstdHigh => "ZSTD_HIGH",
        }
    }

    /// The writer's choice from `SinkOptions::compression`: `lz4` (default), `zstd` or `none`.
    pub fn for_writing(option: Option<Choice>) -> Result<Compression> {
        match option.unwrap_or(Choice::Lz4) {
            Choice::Lz4 => Ok(Compression::Lz4),
            Choice::Zstd => Ok(Compression::Zstd),
            Choice::None => Ok(Compression::None),
            c @ (Choice::Gzip | Choice::BloscZstd | Choice::BloscLz4 | Choice::Deflate | Choice::Bz2) => {
                Err(c.refused(Format::Aedat4))
            }
        }
    }
}

/// Why a payload could not be decompressed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum Inflate {
    /// It inflates to more than the limit.
    TooBig,
    /// It is not valid compressed data.
    Corrupt(String),
}

/// Decompresses `src` to at most `limit` bytes: `src` itself for [`Compression::None`], else the start
/// of `scratch`, a buffer the caller keeps between packets (so one allocation serves many).
pub(crate) fn decompress<'a>(
    c: Compression,
    src: &'a [u8],
    limit: usize,
    scratch: &'a mut Vec<u8>,
) -> std::result::Result<&'a [u8], Inflate> {
    match c {
        Compression::None => {
            if src.len() > limit {
                Err(Inflate::TooBig)
            } else {
                Ok(src)
            }
        }
        Compression::Lz4 | Compression::Lz4High => {
            let n = lz4::decompress_frames(src, limit, scratch)?;
            Ok(&scratch[..n])
        }
        Compression::Zstd | Compression::ZstdHigh => {
            zstd_decompress(src, limit, scratch)?;
            Ok(&scratch[..])
        }
    }
}

/// Reads `r` to its end into `out` (cleared first), failing once more than `limit` bytes come out.
fn read_bounded(r: impl Read, limit: usize, out: &mut Vec<u8>) -> std::result::Result<(), Inflate> {
    out.clear();
    r.take(limit as u64 + 1)
        .read_to_end(out)
        .map_err(|e| Inflate::Corrupt(e.to_string()))?;
    if out.len() > limit {
        return Err(Inflate::TooBig);
    }
    Ok(())
}

thread_local! {
    static ZSTD_IN: RefCell<Option<zstd::bulk::Decompressor<'static>>> = const { RefCell::new(None) };
    static ZSTD_OUT: RefCell<Option<zstd::bulk::Compressor<'static>>> = const { RefCell::new(None) };
}

/// Zstandard into `out` (its length is the output's): frames that state their size (zstd and DV write
/// it) go through a reused context into a buffer of that size; others stream through a bounded reader.
fn zstd_decompress(src: &[u8], limit: usize, out: &mut Vec<u8>) -> std::result::Result<(), Inflate> {
    if let Ok(Some(n)) = zstd::zstd_safe::get_frame_content_size(src) {
        if n > limit as u64 {
            return Err(Inflate::TooBig);
        }
        let fast = ZSTD_IN.with(|cell| -> bool {
            let mut slot = cell.borrow_mut();
            if slot.is_none() {
                *slot = zstd::bulk::Decompressor::new().ok();
            }
            let Some(d) = slot.as_mut() else { return false };
            out.clear();
            out.reserve(n as usize);
            d.decompress_to_buffer(src, out).is_ok()
        });
        if fast {
            return Ok(());
        }
        // Several frames, or a size that lies: the streaming path decides.
    }
    let dec = zstd::stream::read::Decoder::with_buffer(src).map_err(|e| Inflate::Corrupt(e.to_string()))?;
    read_bounded(dec, limit, out)
}

/// Compresses one payload (infallible: it writes to memory).
pub(crate) fn compress(c: Compression, src: &[u8]) -> Vec<u8> {
    match c {
        Compression::None => src.to_vec(),
        Compression::Lz4 | Compression::Lz4High => {
            let info = lz4_flex::frame::FrameInfo::new()
                .block_size(lz4_flex::frame::BlockSize::Max256KB)
                .block_mode(lz4_flex::frame::BlockMode::Independent);
            let mut enc = lz4_flex::frame::FrameEncoder::with_frame_info(info, Vec::with_capacity(src.len() / 2 + 64));
            enc.write_all(src).expect("writing to memory");
            enc.finish().expect("writing to memory")
        }
        Compression::Zstd | Compression::ZstdHigh => ZSTD_OUT.with(|cell| {
            let mut slot = cell.borrow_mut();
            let c = slot.get_or_insert_with(|| zstd::bulk::Compressor::new(ZSTD_LEVEL).expect("zstd context"));
            c.compress(src).expect("zstd compresses to memory")
        }),
    }
}

/// Compresses an event packet whose 16-byte events start at `src[records..]`: LZ4 uses the event-aware
/// encoder of [`lz4`] (one independent block), the others [`compress`].
pub(crate) fn compress_events(c: Compression, src: &[u8], records: usize) -> Vec<u8> {
    match c {
        Compression::Lz4 | Compression::Lz4High if src.len() <= lz4::OUR_BLOCK_MAX => {
            lz4::compress_event_frame(src, records)
        }
        _ => compress(c, src),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_and_names() {
        for code in 0..5 {
            let c = Compression::from_code(code).unwrap();
            assert_eq!(c.code(), code);
        }
        assert_eq!(Compression::from_code(5), None);
        assert_eq!(Compression::from_code(-1), None);
        assert_eq!(Compression::Lz4High.dv_name(), "LZ4_HIGH");
        assert_eq!(Compression::for_writing(None).unwrap(), Compression::Lz4);
        let parsed = |s| Some(Choice::parse(s, Format::Aedat4).unwrap());
        assert_eq!(Compression::for_writing(parsed("ZSTD")).unwrap(), Compression::Zstd);
        assert_eq!(Compression::for_writing(parsed("none")).unwrap(), Compression::None);
        assert!(Compression::for_writing(Some(Choice::Gzip))
            .unwrap_err()
            .to_string()
            .contains("lz4, zstd or none"));
    }

    #[test]
    fn round_trips_and_lz4_frame_magic() {
        let data: Vec<u8> = (0..300_000u32).flat_map(|i| (i / 7).to_le_bytes()).collect();
        for c in [Compression::None, Compression::Lz4, Compression::Zstd] {
            let z = compress(c, &data);
            let mut scratch = Vec::new();
            assert_eq!(decompress(c, &z, data.len(), &mut scratch).unwrap(), &data[..], "{c:?}");
            assert_eq!(
                decompress(c, &z, data.len() - 1, &mut scratch).unwrap_err(),
                Inflate::TooBig,
                "{c:?}"
            );
        }
        let z = compress(Compression::Lz4, &data);
        assert_eq!(&z[0..4], &[0x04, 0x22, 0x4d, 0x18], "LZ4 frame magic");
        let z = compress(Compression::Zstd, &data);
        assert_eq!(&z[0..4], &[0x28, 0xb5, 0x2f, 0xfd], "zstd frame magic");
    }

    /// The first LZ4 frame of the DV-written sample: FLG 0x40 (linked blocks), BD 0x40 (64 KiB blocks).
    /// A hand-made linked frame with one uncompressed block decodes: magic, FLG, BD, header checksum,
    /// block size with the high bit set (stored), the bytes, end mark.
    #[test]
    fn hand_made_linked_frame_with_stored_block() {
        let mut f = vec![0x04, 0x22, 0x4d, 0x18, 0x40, 0x40, 0xc0];
        f.extend_from_slice(&(0x8000_0000u32 | 5).to_le_bytes());
        f.extend_from_slice(b"hello");
        f.extend_from_slice(&0u32.to_le_bytes());
        let mut scratch = Vec::new();
        assert_eq!(decompress(Compression::Lz4, &f, 100, &mut scratch).unwrap(), b"hello");
        assert_eq!(
            decompress(Compression::Lz4, &f, 4, &mut scratch).unwrap_err(),
            Inflate::TooBig
        );
    }

    #[test]
    fn bombs_stop_at_the_limit_and_garbage_is_corrupt() {
        let zeros = vec![0u8; 64 << 20];
        let mut scratch = Vec::new();
        for c in [Compression::Lz4, Compression::Zstd] {
            let z = compress(c, &zeros);
            assert!(z.len() < 1 << 20, "{c:?} compresses zeros well");
            assert_eq!(
                decompress(c, &z, 1 << 20, &mut scratch).unwrap_err(),
                Inflate::TooBig,
                "{c:?}"
            );
            assert!(scratch.len() <= 2 << 20, "{c:?}: output stopped near the limit");
        }
        for c in [Compression::Lz4, Compression::Zstd] {
            assert!(
                matches!(
                    decompress(c, b"not compressed at all", 1000, &mut scratch),
                    Err(Inflate::Corrupt(_))
                ),
                "{c:?}"
            );
            let mut z = compress(c, b"some bytes some bytes some bytes");
            z.truncate(z.len() - 3);
            assert!(decompress(c, &z, 1000, &mut scratch).is_err(), "{c:?} truncated");
        }
    }
}
