//! Chunk filters: decoding a chunk through a dataset's filter pipeline (in reverse order, skipping the
//! filters its filter mask marks as not applied) and encoding chunks for the writer.
//!
//! Supported: deflate (1, zlib streams via flate2), shuffle (2), fletcher32 (3, verified), LZF (32000,
//! h5py's own filter) and Blosc (32001, see [`super::blosc`]). Every decoder writes into a buffer of at
//! most a known size (the chunk's decoded size plus a little for checksums), so a decompression bomb is
//! an error, not an allocation. Szip, N-bit, scale-offset and other plugins are errors naming the filter.

use super::blosc;
use super::checksum::fletcher32;

/// Filter id of deflate (gzip) in the filter pipeline message.
pub(crate) const DEFLATE: u16 = 1;
/// Filter id of the byte shuffle.
pub(crate) const SHUFFLE: u16 = 2;
/// Filter id of the Fletcher-32 checksum.
pub(crate) const FLETCHER32: u16 = 3;
/// Filter id of szip (not supported).
const SZIP: u16 = 4;
/// Filter id of N-bit packing (not supported).
const NBIT: u16 = 5;
/// Filter id of scale-offset (not supported).
const SCALEOFFSET: u16 = 6;
/// Filter id of h5py's LZF filter.
pub(crate) const LZF: u16 = 32000;
/// Filter id of the HDF5 Blosc (1.x) filter, as hdf5plugin and PyTables register it.
pub(crate) const BLOSC: u16 = 32001;

/// One entry of a filter pipeline message.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct Filter {
    /// Filter identification value.
    pub id: u16,
    /// Flags (bit 0: optional).
    pub flags: u16,
    /// Name as stored (may be empty).
    pub name: String,
    /// Client data values.
    pub cd: Vec<u32>,
}

/// A short human name for a filter id, for messages.
pub(crate) fn filter_name(id: u16) -> String {
    match id {
        DEFLATE => "deflate".into(),
        SHUFFLE => "shuffle".into(),
        FLETCHER32 => "fletcher32".into(),
        SZIP => "szip".into(),
        NBIT => "nbit".into(),
        SCALEOFFSET => "scaleoffset".into(),
        LZF => "lzf".into(),
        BLOSC => "blosc".into(),
        307 => "bzip2".into(),
        32004 => "lz4".into(),
        32008 => "bitshuffle".into(),
        32015 => "zstd".into(),
        32026 => "blosc2".into(),
        other => format!("filter {other}"),
    }
}

/// Checks that every filter of a pipeline can be decoded; the error names the first one that cannot.
pub(crate) fn check_supported(filters: &[Filter]) -> Result<(), String> {
    for f in filters {
        match f.id {
            DEFLATE | SHUFFLE | FLETCHER32 | LZF | BLOSC => {}
            id => {
                let name = if f.name.is_empty() {
                    filter_name(id)
                } else {
                    format!("{} ({})", filter_name(id), f.name)
                };
                return Err(format!(
                    "chunks use the {name} filter (id {id}), which this reader does not support"
                ));
            }
        }
    }
    Ok(())
}

/// Decodes one stored chunk in place: `buf` holds the bytes as stored and ends holding exactly
/// `decoded_len` bytes. `elem_size` is the dataset's element size (the default shuffle width).
/// Returns a problem description on failure.
pub(crate) fn decode_chunk(
    filters: &[Filter],
    mask: u32,
    elem_size: usize,
    decoded_len: usize,
    buf: &mut Vec<u8>,
    scratch: &mut Vec<u8>,
) -> Result<(), String> {
    // Intermediate results may carry a checksum or two beyond the decoded size.
    let limit = decoded_len + 64;
    for (i, f) in filters.iter().enumerate().rev() {
        if i < 32 && mask & (1 << i) != 0 {
            continue; // the writer skipped this (optional) filter for this chunk
        }
        match f.id {
            DEFLATE => {
                inflate(buf, scratch, limit)?;
                std::mem::swap(buf, scratch);
            }
            SHUFFLE => {
                let width = f.cd.first().map(|&w| w as usize).unwrap_or(elem_size);
                if width > 1 {
                    scratch.clear();
                    scratch.resize(buf.len(), 0);
                    unshuffle(width, buf, scratch);
                    std::mem::swap(buf, scratch);
                }
            }
            FLETCHER32 => {
                if buf.len() < 4 {
                    return Err("fletcher32 chunk shorter than its checksum".into());
                }
                let n = buf.len() - 4;
                let stored = crate::bytes::le_u32(buf, n);
                let sum = fletcher32(&buf[..n]);
                // libhdf5 also accepts the byte order HDF5 before 1.6.3 wrote (bytes swapped in each half).
                let b = sum.to_le_bytes();
                let reversed = u32::from_le_bytes([b[1], b[0], b[3], b[2]]);
                if stored != sum && stored != reversed {
                    return Err(format!(
                        "fletcher32 checksum mismatch (stored {stored:#010x}, computed {sum:#010x})"
                    ));
                }
                buf.truncate(n);
            }
            LZF => {
                scratch.clear();
                scratch.resize(limit, 0);
                let n = lzf_decompress(buf, scratch)?;
                scratch.truncate(n);
                std::mem::swap(buf, scratch);
            }
            BLOSC => {
                blosc::decompress(buf, scratch, limit)?;
                std::mem::swap(buf, scratch);
            }
            other => return Err(format!("unsupported filter {}", filter_name(other))),
        }
        if buf.len() > limit {
            return Err(format!("{} output exceeds the chunk size", filter_name(f.id)));
        }
    }
    if buf.len() != decoded_len {
        return Err(format!("chunk decodes to {} bytes, expected {decoded_len}", buf.len()));
    }
    Ok(())
}

/// Inflates a zlib stream from `src` into `dst` (cleared), failing if it would exceed `limit` bytes or
/// the stream is incomplete.
pub(crate) fn inflate(src: &[u8], dst: &mut Vec<u8>, limit: usize) -> Result<(), String> {
    use flate2::{Decompress, FlushDecompress, Status};
    dst.clear();
    // One byte of headroom tells "exactly limit" from "more than limit".
    dst.resize(limit + 1, 0);
    let mut d = Decompress::new(true);
    loop {
        let in_pos = d.total_in() as usize;
        let out_pos = d.total_out() as usize;
        let status = d
            .decompress(&src[in_pos..], &mut dst[out_pos..], FlushDecompress::Finish)
            .map_err(|e| format!("deflate stream is corrupt ({e})"))?;
        let out = d.total_out() as usize;
        if out > limit {
            return Err("deflate data expands beyond the chunk size".into());
        }
        match status {
            Status::StreamEnd => {
                dst.truncate(out);
                return Ok(());
            }
            Status::Ok | Status::BufError => {
                if d.total_in() as usize == src.len() && out == out_pos {
                    return Err("deflate stream ends early".into());
                }
                if d.total_in() as usize == in_pos && out == out_pos {
                    return Err("deflate stream makes no progress".into());
                }
            }
        }
    }
}

/// Undoes the HDF5 byte shuffle of `src` (elements of `width` bytes) into `dst` (same length). Trailing
/// bytes that do not fill an element are copied unchanged, as libhdf5 does.
pub(crate) fn unshuffle(width: usize, src: &[u8], dst: &mut [u8]) {
    let n = src.len() / width;
    for b in 0..width {
        let plane = &src[b * n..(b + 1) * n];
        for (i, &v) in plane.iter().enumerate() {
            dst[i * width + b] = v;
        }
    }
    let done = n * width;
    dst[done..].copy_from_slice(&src[done..]);
}

/// The HDF5 byte shuffle: byte `b` of every element goes to plane `b`.
pub(crate) fn shuffle(width: usize, src: &[u8], dst: &mut [u8]) {
    let n = src.len() / width;
    for b in 0..width {
        let plane = &mut dst[b * n..(b + 1) * n];
        for (i, v) in plane.iter_mut().enumerate() {
            *v = src[i * width + b];
        }
    }
    let done = n * width;
    dst[done..].copy_from_slice(&src[done..]);
}

/// LZF decompression (liblzf's format, as h5py's LZF filter stores it) into `out`; returns the number
/// of bytes written.
pub(crate) fn lzf_decompress(input: &[u8], out: &mut [u8]) -> Result<usize, String> {
    let mut ip = 0usize;
    let mut op = 0usize;
    let bad = || "LZF data is corrupt".to_string();
    while ip < input.len() {
        let ctrl = input[ip] as usize;
        ip += 1;
        if ctrl < 32 {
            let n = ctrl + 1;
            if ip + n > input.len() {
                return Err(bad());
            }
            if op + n > out.len() {
                return Err("LZF data expands beyond the chunk size".into());
            }
            out[op..op + n].copy_from_slice(&input[ip..ip + n]);
            ip += n;
            op += n;
        } else {
            let mut len = ctrl >> 5;
            let mut back = ((ctrl & 0x1f) << 8) + 1;
            if ip >= input.len() {
                return Err(bad());
            }
            if len == 7 {
                len += input[ip] as usize;
                ip += 1;
                if ip >= input.len() {
                    return Err(bad());
                }
            }
            back += input[ip] as usize;
            ip += 1;
            len += 2;
            if back > op {
                return Err(bad());
            }
            if op + len > out.len() {
                return Err("LZF data expands beyond the chunk size".into());
            }
            // Byte by byte: the source may overlap what is being written (runs).
            for k in 0..len {
                out[op + k] = out[op + k - back];
            }
            op += len;
        }
    }
    Ok(op)
}

/// What the writer applies to each chunk, in pipeline order.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Encode {
    /// Byte shuffle with the element size.
    Shuffle,
    /// Deflate (zlib stream) at this level (0-9).
    Deflate(u32),
    /// Blosc with these parameters.
    Blosc(blosc::Params),
}

/// Encodes a raw chunk through `pipeline` (pipeline order); `buf` holds the raw chunk and ends holding
/// the bytes to store.
pub(crate) fn encode_chunk(pipeline: &[Encode], elem_size: usize, buf: &mut Vec<u8>, scratch: &mut Vec<u8>) {
    for e in pipeline {
        match *e {
            Encode::Shuffle => {
                if elem_size > 1 {
                    scratch.clear();
                    scratch.resize(buf.len(), 0);
                    shuffle(elem_size, buf, scratch);
                    std::mem::swap(buf, scratch);
                }
            }
            Encode::Deflate(level) => {
                deflate(buf, scratch, level);
                std::mem::swap(buf, scratch);
            }
            Encode::Blosc(p) => {
                blosc::compress(buf, scratch, elem_size, p);
                std::mem::swap(buf, scratch);
            }
        }
    }
}

/// Deflates `src` into `dst` (cleared) as a zlib stream at `level`.
pub(crate) fn deflate(src: &[u8], dst: &mut Vec<u8>, level: u32) {
    use flate2::{Compress, Compression, FlushCompress, Status};
    dst.clear();
    dst.reserve(src.len() / 2 + 64);
    let mut c = Compress::new(Compression::new(level), true);
    loop {
        let in_pos = c.total_in() as usize;
        if dst.len() == dst.capacity() {
            dst.reserve(dst.capacity().max(4096));
        }
        let status = c
            .compress_vec(&src[in_pos..], dst, FlushCompress::Finish)
            .expect("deflate into a growing buffer cannot fail");
        if status == Status::StreamEnd {
            return;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn filt(id: u16, cd: &[u32]) -> Filter {
        Filter {
            id,
            flags: 0,
            name: String::new(),
            cd: cd.to_vec(),
        }
    }

    #[test]
    fn shuffle_layout_follows_the_spec() {
        // Three 2-byte elements 0x0201, 0x0403, 0x0605 and one leftover byte 7: low bytes first.
        let src = [1u8, 2, 3, 4, 5, 6, 7];
        let mut dst = [0u8; 7];
        shuffle(2, &src, &mut dst);
        assert_eq!(dst, [1, 3, 5, 2, 4, 6, 7]);
        let mut back = [0u8; 7];
        unshuffle(2, &dst, &mut back);
        assert_eq!(back, src);
    }

    #[test]
    fn deflate_round_trips_and_refuses_bombs() {
        let raw: Vec<u8> = (0..100_000u32).map(|i| (i % 7) as u8).collect();
        let mut z = Vec::new();
        deflate(&raw, &mut z, 4);
        assert_eq!(&z[..1], &[0x78], "zlib header");
        let mut out = Vec::new();
        inflate(&z, &mut out, raw.len()).unwrap();
        assert_eq!(out, raw);
        let err = inflate(&z, &mut out, raw.len() - 1).unwrap_err();
        assert!(err.contains("beyond"), "{err}");
        assert!(inflate(&z[..z.len() / 2], &mut out, raw.len()).is_err());
        assert!(inflate(&[0x78, 0x9c, 0xff, 0xff], &mut out, 100).is_err());
    }

    #[test]
    fn lzf_decodes_literals_and_back_references() {
        // Literal run "abc" (ctrl 2), then a back reference of length 2 + 2 = 4 at distance 3: "abca".
        let input = [2u8, b'a', b'b', b'c', (2 << 5) as u8, 2];
        let mut out = [0u8; 16];
        let n = lzf_decompress(&input, &mut out).unwrap();
        assert_eq!(&out[..n], b"abcabca");
        // A reference before the start of the output is corrupt; truncated literal runs too.
        assert!(lzf_decompress(&[(1 << 5) as u8, 0], &mut out).is_err());
        assert!(lzf_decompress(&[5, b'a'], &mut out).is_err());
        assert!(lzf_decompress(&input, &mut out[..5]).is_err());
    }

    #[test]
    fn pipeline_decodes_shuffle_deflate_fletcher() {
        let raw: Vec<u8> = (0..4000u32).flat_map(|i| (i * 3).to_le_bytes()).collect();
        // Writer order: shuffle, deflate, fletcher32.
        let mut shuffled = vec![0u8; raw.len()];
        shuffle(4, &raw, &mut shuffled);
        let mut z = Vec::new();
        deflate(&shuffled, &mut z, 6);
        let sum = fletcher32(&z);
        z.extend_from_slice(&sum.to_le_bytes());
        let pipeline = [filt(SHUFFLE, &[4]), filt(DEFLATE, &[6]), filt(FLETCHER32, &[])];
        let mut buf = z.clone();
        let mut scratch = Vec::new();
        decode_chunk(&pipeline, 0, 4, raw.len(), &mut buf, &mut scratch).unwrap();
        assert_eq!(buf, raw);
        // A flipped byte fails the checksum.
        let mut bad = z.clone();
        bad[10] ^= 1;
        let err = decode_chunk(&pipeline, 0, 4, raw.len(), &mut bad, &mut scratch).unwrap_err();
        assert!(err.contains("fletcher32"), "{err}");
        // Mask bit 1 says deflate was skipped for this chunk: the data is then shuffled raw + checksum.
        let mut plain = shuffled.clone();
        let s = fletcher32(&plain);
        plain.extend_from_slice(&s.to_le_bytes());
        decode_chunk(&pipeline, 0b10, 4, raw.len(), &mut plain, &mut scratch).unwrap();
        assert_eq!(plain, raw);
    }

    #[test]
    fn unsupported_filters_are_named() {
        let err = check_supported(&[filt(DEFLATE, &[]), filt(SZIP, &[])]).unwrap_err();
        assert!(err.contains("szip"), "{err}");
        assert!(check_supported(&[filt(BLOSC, &[]), filt(LZF, &[])]).is_ok());
    }
}
