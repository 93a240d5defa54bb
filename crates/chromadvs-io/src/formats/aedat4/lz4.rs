//! LZ4 frames for AEDAT 4 packets: a fast frame decoder over `lz4_flex`'s block decoder, and a fast LZ4
//! block encoder for event packets.
//!
//! Why not `lz4_flex::frame` alone: its safe build (the one this crate gets) compresses event packets at
//! about 16 M events/s per core and its frame decoder copies and zeroes buffers per packet; the AEDAT 4
//! target is 50 M events/s on two cores. Both directions here produce and accept standard LZ4 frames
//! (checked against `lz4_flex::frame`, dv-processing and faery in the tests and peer tests).
//!
//! The encoder knows the layout of an event packet: a short flatbuffer header, then 16-byte events
//! `t:i64, x:i16, y:i16, on:u8, 3 zero bytes`. In a time-ordered stream bytes 1..8 of `t` nearly always
//! repeat those of the previous event, so instead of hashing every byte position as a generic LZ4 encoder
//! does, it tries one match per event, 16 bytes back, and extends it. Any parse is valid LZ4; this one
//! gives about 11.4 bytes per event on a dense random-pixel stream (`lz4_flex`: 9.5) at about five times
//! `lz4_flex`'s speed (about 6 ns per event).

use super::codec::Inflate;
use crate::bytes::{le_u32, le_u64};

/// LZ4 frame magic.
const MAGIC: u32 = 0x184D_2204;
/// Frame descriptor we write: FLG (version 01, independent blocks, no checksums, no content size), BD
/// (256 KiB blocks) and the header checksum `(xxh32(FLG, BD) >> 8) & 0xFF`.
const OUR_DESCRIPTOR: [u8; 3] = [0x60, 0x50, 0xFB];
/// Largest block we write: 256 KiB.
pub(crate) const OUR_BLOCK_MAX: usize = 256 << 10;
/// LZ4 back-reference window.
const WINDOW: usize = 65_535;
/// Bytes per event.
const REC: usize = 16;

// ---------------------------------------------------------------------------------------------------
// xxHash32, for the frame's header, block and content checksums.

const P1: u32 = 2_654_435_761;
const P2: u32 = 2_246_822_519;
const P3: u32 = 3_266_489_917;
const P4: u32 = 668_265_263;
const P5: u32 = 374_761_393;

/// xxHash32 of `data` with seed 0.
pub(crate) fn xxh32(data: &[u8]) -> u32 {
    let n = data.len();
    let mut i = 0;
    let mut h = if n >= 16 {
        let mut v = [P1.wrapping_add(P2), P2, 0, 0u32.wrapping_sub(P1)];
        while i + 16 <= n {
            for (k, lane) in v.iter_mut().enumerate() {
                *lane = lane
                    .wrapping_add(le_u32(data, i + 4 * k).wrapping_mul(P2))
                    .rotate_left(13)
                    .wrapping_mul(P1);
            }
            i += 16;
        }
        v[0].rotate_left(1)
            .wrapping_add(v[1].rotate_left(7))
            .wrapping_add(v[2].rotate_left(12))
            .wrapping_add(v[3].rotate_left(18))
    } else {
        P5
    };
    h = h.wrapping_add(n as u32);
    while i + 4 <= n {
        h = h
            .wrapping_add(le_u32(data, i).wrapping_mul(P3))
            .rotate_left(17)
            .wrapping_mul(P4);
        i += 4;
    }
    while i < n {
        h = h
            .wrapping_add((data[i] as u32).wrapping_mul(P5))
            .rotate_left(11)
            .wrapping_mul(P1);
        i += 1;
    }
    h ^= h >> 15;
    h = h.wrapping_mul(P2);
    h ^= h >> 13;
    h = h.wrapping_mul(P3);
    h ^ (h >> 16)
}

// ---------------------------------------------------------------------------------------------------
// Decoding.

fn corrupt<T>(what: impl Into<String>) -> Result<T, Inflate> {
    Err(Inflate::Corrupt(what.into()))
}

/// Decompresses one or more concatenated LZ4 frames from `src` into `out[..n]` and returns `n`, at most
/// `limit`. `out` is scratch space kept between calls: its length may exceed `n`, and it grows only as
/// needed (so a reused buffer is not zeroed again per packet). Linked and independent blocks, block and
/// content checksums and content sizes are handled; dictionaries and legacy frames are not (errors).
pub(crate) fn decompress_frames(src: &[u8], limit: usize, out: &mut Vec<u8>) -> Result<usize, Inflate> {
    let mut pos = 0; // bytes of output so far
    let mut at = 0; // position in src
    loop {
        at = decode_frame(src, at, limit, out, &mut pos)?;
        if at == src.len() {
            return Ok(pos);
        }
    }
}

/// Decodes the frame starting at `src[at..]`, appending to `out` at `*pos`; returns where it ends.
fn decode_frame(src: &[u8], mut at: usize, limit: usize, out: &mut Vec<u8>, pos: &mut usize) -> Result<usize, Inflate> {
    let need = |at: usize, k: usize| -> Result<(), Inflate> {
        if at + k > src.len() {
            corrupt(format!("LZ4 frame truncated at byte {at} of {}", src.len()))
        } else {
            Ok(())
        }
    };
    need(at, 7)?;
    if le_u32(src, at) != MAGIC {
        return corrupt(format!("no LZ4 frame magic at byte {at}"));
    }
    let flg = src[at + 4];
    let bd = src[at + 5];
    if flg >> 6 != 1 {
        return corrupt(format!("LZ4 frame version {} is not 1", flg >> 6));
    }
    if flg & 0x01 != 0 {
        return corrupt("LZ4 frames with a dictionary are not supported");
    }
    let linked = flg & 0x20 == 0;
    let block_checksum = flg & 0x10 != 0;
    let content_size = flg & 0x08 != 0;
    let content_checksum = flg & 0x04 != 0;
    let block_max = match (bd >> 4) & 7 {
        4 => 64 << 10,
        5 => 256 << 10,
        6 => 1 << 20,
        7 => 4 << 20,
        b => return corrupt(format!("LZ4 block size code {b} is invalid")),
    };
    let desc_len = 2 + if content_size { 8 } else { 0 };
    need(at + 4, desc_len + 1)?;
    let descriptor = &src[at + 4..at + 4 + desc_len];
    let hc = src[at + 4 + desc_len];
    if (xxh32(descriptor) >> 8) as u8 != hc {
        return corrupt("LZ4 frame header checksum mismatch");
    }
    let declared = if content_size {
        Some(le_u64(descriptor, 2))
    } else {
        None
    };
    at += 4 + desc_len + 1;
    let frame_start = *pos;
    loop {
        need(at, 4)?;
        let word = le_u32(src, at);
        at += 4;
        if word == 0 {
            break;
        }
        let stored = word & 0x8000_0000 != 0;
        let len = (word & 0x7FFF_FFFF) as usize;
        if len > block_max {
            return corrupt(format!(
                "LZ4 block of {len} bytes exceeds the frame's {block_max}-byte maximum"
            ));
        }
        need(at, len + if block_checksum { 4 } else { 0 })?;
        let block = &src[at..at + len];
        at += len;
        if block_checksum {
            if xxh32(block) != le_u32(src, at) {
                return corrupt("LZ4 block checksum mismatch");
            }
            at += 4;
        }
        let room = block_max.min(limit - *pos);
        if stored {
            if len > limit - *pos {
                return Err(Inflate::TooBig);
            }
            grow(out, *pos + len);
            out[*pos..*pos + len].copy_from_slice(block);
            *pos += len;
            continue;
        }
        grow(out, *pos + room);
        let (before, after) = out.split_at_mut(*pos);
        let target = &mut after[..room];
        let r = if linked && *pos > frame_start {
            let dict = &before[(*pos - WINDOW.min(*pos - frame_start))..];
            lz4_flex::block::decompress_into_with_dict(block, target, dict)
        } else {
            lz4_flex::block::decompress_into(block, target)
        };
        match r {
            Ok(n) => *pos += n,
            Err(lz4_flex::block::DecompressError::OutputTooSmall { .. }) if room < block_max => {
                return Err(Inflate::TooBig)
            }
            Err(e) => return corrupt(format!("LZ4 block: {e}")),
        }
    }
    if content_checksum {
        need(at, 4)?;
        if xxh32(&out[frame_start..*pos]) != le_u32(src, at) {
            return corrupt("LZ4 content checksum mismatch");
        }
        at += 4;
    }
    if let Some(n) = declared {
        if n != (*pos - frame_start) as u64 {
            return corrupt(format!(
                "LZ4 frame declares {n} bytes of content but holds {}",
                *pos - frame_start
            ));
        }
    }
    Ok(at)
}

/// Makes `out` at least `len` long (new bytes zeroed; existing bytes kept, they are overwritten).
#[inline]
fn grow(out: &mut Vec<u8>, len: usize) {
    if out.len() < len {
        out.resize(len, 0);
    }
}

// ---------------------------------------------------------------------------------------------------
// Encoding.

/// Worst-case size of a block of `n` bytes (all literals), plus 16 bytes of slack for the encoder's
/// fixed-size literal copies.
fn block_bound(n: usize) -> usize {
    n + n / 255 + 32
}

/// An LZ4 frame holding `src` (at most [`OUR_BLOCK_MAX`] bytes) as one independent block, compressed
/// with the event-packet parse: `src[records..]` are 16-byte events (anything before is literal). A
/// block that does not shrink is stored uncompressed.
pub(crate) fn compress_event_frame(src: &[u8], records: usize) -> Vec<u8> {
    assert!(src.len() <= OUR_BLOCK_MAX, "one block per frame");
    // Encode into a per-thread buffer of the worst-case size (zeroed once), then copy out exactly what
    // was produced: cheaper than zeroing a worst-case buffer per packet.
    thread_local! {
        static SCRATCH: std::cell::RefCell<Vec<u8>> = const { std::cell::RefCell::new(Vec::new()) };
    }
    SCRATCH.with(|cell| {
        let mut out = cell.borrow_mut();
        let need = 7 + 4 + block_bound(src.len()) + 4;
        if out.len() < need {
            out.resize(need, 0);
        }
        let n = frame_into(src, records, &mut out);
        out[..n].to_vec()
    })
}

/// Writes the frame of [`compress_event_frame`] into `out` (long enough) and returns its length.
fn frame_into(src: &[u8], records: usize, out: &mut [u8]) -> usize {
    out[0..4].copy_from_slice(&MAGIC.to_le_bytes());
    out[4..7].copy_from_slice(&OUR_DESCRIPTOR);
    let end = if src.is_empty() {
        // An empty frame has no block: the end mark follows the header directly.
        7
    } else {
        let n = encode_block(src, records.min(src.len()), &mut out[11..]);
        if n < src.len() {
            out[7..11].copy_from_slice(&(n as u32).to_le_bytes());
            11 + n
        } else {
            out[7..11].copy_from_slice(&(0x8000_0000u32 | src.len() as u32).to_le_bytes());
            out[11..11 + src.len()].copy_from_slice(src);
            11 + src.len()
        }
    };
    out[end..end + 4].copy_from_slice(&0u32.to_le_bytes());
    end + 4
}

/// Appends an LZ4 length continuation (the part of a length at or over 15).
#[inline]
fn put_len(dst: &mut [u8], op: &mut usize, mut rest: usize) {
    while rest >= 255 {
        dst[*op] = 255;
        *op += 1;
        rest -= 255;
    }
    dst[*op] = rest as u8;
    *op += 1;
}

/// Copies the literals `src[from..to]` to `dst[*op..]`. Short runs (the usual case: one to nine bytes)
/// are one fixed 16-byte copy, which needs 16 readable bytes at `from` and 16 bytes of room.
#[inline(always)]
fn put_literals(dst: &mut [u8], op: &mut usize, src: &[u8], from: usize, to: usize) {
    let lit = to - from;
    if lit <= 16 && from + 16 <= src.len() && *op + 16 <= dst.len() {
        let chunk: &[u8; 16] = src[from..from + 16].try_into().expect("16 bytes");
        dst[*op..*op + 16].copy_from_slice(chunk);
    } else {
        dst[*op..*op + lit].copy_from_slice(&src[from..to]);
    }
    *op += lit;
}

/// Writes one sequence: the literals `src[anchor..start]`, then a match of `len` bytes at distance
/// `offset`.
#[inline(always)]
fn put_sequence(dst: &mut [u8], op: &mut usize, src: &[u8], anchor: usize, start: usize, offset: usize, len: usize) {
    let lit = start - anchor;
    let ml = len - 4;
    dst[*op] = ((lit.min(15) as u8) << 4) | ml.min(15) as u8;
    *op += 1;
    if lit >= 15 {
        put_len(dst, op, lit - 15);
    }
    put_literals(dst, op, src, anchor, start);
    dst[*op..*op + 2].copy_from_slice(&(offset as u16).to_le_bytes());
    *op += 2;
    if ml >= 15 {
        put_len(dst, op, ml - 15);
    }
}

/// Number of equal bytes at `a` and `b` (a > b), at most `max`.
#[inline(always)]
fn common(src: &[u8], a: usize, b: usize, max: usize) -> usize {
    let mut n = 0;
    while n + 8 <= max {
        let x = le_u64(src, a + n) ^ le_u64(src, b + n);
        if x != 0 {
            return n + (x.trailing_zeros() / 8) as usize;
        }
        n += 8;
    }
    while n < max && src[a + n] == src[b + n] {
        n += 1;
    }
    n
}

/// Encodes `src` as one LZ4 block into `dst` (at least [`block_bound`] long) and returns its length.
///
/// One probe per event: `t[1..]` against the previous event (offset 16), which in a time-ordered stream
/// nearly always agrees for 7 bytes, extended forward and backward over whatever else repeats (`t[0]` when
/// the time repeats, then the padding and `on`, …). The backward extension is counted with one XOR rather
/// than a byte loop: whether `t[0]` repeats is a coin toss a branch predictor loses. LZ4's end-of-block
/// rules are kept: a match starts at least 12 bytes and ends at least 5 bytes before the end, so the
/// block ends with literals.
fn encode_block(src: &[u8], records: usize, dst: &mut [u8]) -> usize {
    let n = src.len();
    let mut op = 0;
    let mut anchor = 0;
    let mut o = records + REC;
    while o + REC <= n {
        let s = o + 1;
        let cand = s - REC;
        if s >= anchor && s + 12 <= n && le_u32(src, s) == le_u32(src, cand) {
            let mut len = 4 + common(src, s + 4, cand + 4, n - 5 - (s + 4));
            // cand >= 8 here: `o` starts one event after `records`, which is at least 0.
            let back = if cand >= 8 {
                let a = le_u64(src, s - 8);
                let b = le_u64(src, cand - 8);
                (((a ^ b).leading_zeros() / 8) as usize).min(s - anchor)
            } else {
                0
            };
            let start = s - back;
            len += back;
            put_sequence(dst, &mut op, src, anchor, start, REC, len);
            anchor = start + len;
        }
        o += REC;
    }
    // Last literals.
    let lit = n - anchor;
    dst[op] = (lit.min(15) as u8) << 4;
    op += 1;
    if lit >= 15 {
        put_len(dst, &mut op, lit - 15);
    }
    dst[op..op + lit].copy_from_slice(&src[anchor..]);
    op + lit
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::{Read, Write};

    #[test]
    fn xxh32_known_values() {
        // Reference values of XXH32 with seed 0.
        assert_eq!(xxh32(b""), 0x02CC_5D05);
        assert_eq!(xxh32(b"a"), 0x550D_7456);
        assert_eq!(xxh32(b"abc"), 0x32D1_53FF);
        assert_eq!(xxh32(b"Nobody inspects the spammish repetition"), 0xE229_3B2F);
        // The header checksum DV's frames carry for FLG 0x40, BD 0x40.
        assert_eq!((xxh32(&[0x40, 0x40]) >> 8) as u8, 0xC0);
        assert_eq!((xxh32(&OUR_DESCRIPTOR[..2]) >> 8) as u8, OUR_DESCRIPTOR[2]);
    }

    #[test]
    fn our_frame_header_is_what_lz4_flex_writes() {
        let info = lz4_flex::frame::FrameInfo::new()
            .block_size(lz4_flex::frame::BlockSize::Max256KB)
            .block_mode(lz4_flex::frame::BlockMode::Independent);
        let mut enc = lz4_flex::frame::FrameEncoder::with_frame_info(info, Vec::new());
        enc.write_all(b"x").unwrap();
        let f = enc.finish().unwrap();
        assert_eq!(&f[0..7], &compress_event_frame(b"x", 0)[0..7]);
    }

    /// Event packets as the writer builds them: 28 header bytes, then events.
    fn packet(n: usize, seed: u64) -> Vec<u8> {
        let mut s = seed | 1;
        let mut b: Vec<u8> = (0..28u8).collect();
        let mut t = 1_700_000_000_000_000i64;
        for _ in 0..n {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            t += (s % 7) as i64;
            b.extend_from_slice(&t.to_le_bytes());
            b.extend_from_slice(&((s >> 8) as u16 % 1280).to_le_bytes());
            b.extend_from_slice(&((s >> 24) as u16 % 720).to_le_bytes());
            b.extend_from_slice(&[(s >> 40) as u8 & 1, 0, 0, 0]);
        }
        b
    }

    fn flex_decode(f: &[u8]) -> Vec<u8> {
        let mut v = Vec::new();
        lz4_flex::frame::FrameDecoder::new(f).read_to_end(&mut v).unwrap();
        v
    }

    #[test]
    fn encoder_output_decodes_with_lz4_flex_and_ours() {
        let mut scratch = Vec::new();
        for (n, seed) in [(0, 1), (1, 2), (2, 3), (3, 4), (100, 5), (4096, 6), (16_000, 7)] {
            let p = packet(n, seed);
            let f = compress_event_frame(&p, 28);
            assert_eq!(flex_decode(&f), p, "lz4_flex, {n} events");
            let k = decompress_frames(&f, p.len(), &mut scratch).unwrap();
            assert_eq!(&scratch[..k], &p[..], "ours, {n} events");
            if n >= 4096 {
                assert!(
                    f.len() * 4 < p.len() * 3,
                    "{n} events: {} -> {} bytes",
                    p.len(),
                    f.len()
                );
            }
        }
        // Odd sizes and arbitrary bytes (the parse only probes; every match is verified).
        for len in [1usize, 5, 11, 12, 13, 16, 17, 31, 45, 1000] {
            let p: Vec<u8> = (0..len).map(|i| (i % 3) as u8).collect();
            for records in [0, 1, len / 2, len] {
                let f = compress_event_frame(&p, records);
                assert_eq!(flex_decode(&f), p, "len {len}, records at {records}");
            }
        }
        // Incompressible: stored block.
        let p: Vec<u8> = (0..5000u32)
            .map(|i| (i.wrapping_mul(2_654_435_761) >> 24) as u8)
            .collect();
        let f = compress_event_frame(&p, 5000);
        assert_eq!(u32::from_le_bytes(f[7..11].try_into().unwrap()), 0x8000_0000 | 5000);
        assert_eq!(flex_decode(&f), p);
    }

    #[test]
    fn decoder_reads_lz4_flex_frames_of_every_kind() {
        let data = packet(20_000, 9);
        let mut scratch = Vec::new();
        for (mode, size, block_ck, content_ck, content_size) in [
            (
                lz4_flex::frame::BlockMode::Linked,
                lz4_flex::frame::BlockSize::Max64KB,
                false,
                false,
                false,
            ),
            (
                lz4_flex::frame::BlockMode::Independent,
                lz4_flex::frame::BlockSize::Max64KB,
                false,
                true,
                false,
            ),
            (
                lz4_flex::frame::BlockMode::Linked,
                lz4_flex::frame::BlockSize::Max256KB,
                true,
                true,
                true,
            ),
            (
                lz4_flex::frame::BlockMode::Independent,
                lz4_flex::frame::BlockSize::Max4MB,
                true,
                false,
                true,
            ),
        ] {
            let info = lz4_flex::frame::FrameInfo::new()
                .block_mode(mode)
                .block_size(size)
                .block_checksums(block_ck)
                .content_checksum(content_ck)
                .content_size(content_size.then_some(data.len() as u64));
            let mut enc = lz4_flex::frame::FrameEncoder::with_frame_info(info, Vec::new());
            enc.write_all(&data).unwrap();
            let mut f = enc.finish().unwrap();
            let k = decompress_frames(&f, data.len(), &mut scratch).unwrap();
            assert_eq!(&scratch[..k], &data[..], "{mode:?} {size:?}");
            assert_eq!(
                decompress_frames(&f, data.len() - 1, &mut scratch),
                Err(Inflate::TooBig)
            );
            // Two frames back to back are one payload.
            let f2 = f.clone();
            f.extend_from_slice(&f2);
            let k = decompress_frames(&f, 2 * data.len(), &mut scratch).unwrap();
            assert_eq!(k, 2 * data.len());
            // A flipped byte is caught by a checksum or the block decoder, or changes the output; never a
            // panic.
            for i in (0..f2.len()).step_by(97) {
                let mut m = f2.clone();
                m[i] ^= 0x5a;
                if let Ok(k) = decompress_frames(&m, data.len(), &mut scratch) {
                    if content_ck {
                        assert_eq!(&scratch[..k], &data[..], "flip at {i} got past the content checksum");
                    }
                }
            }
            for cut in (0..f2.len()).step_by(61) {
                assert!(
                    decompress_frames(&f2[..cut], data.len(), &mut scratch).is_err(),
                    "cut at {cut}"
                );
            }
        }
    }
}
