//! Blosc 1.x buffers, as the HDF5 Blosc filter (id 32001, hdf5plugin / PyTables) stores each chunk.
//!
//! A buffer is a 16-byte header — format version (2), codec format version (1), flags, type size,
//! uncompressed size, block size and total compressed size (all little-endian u32) — then, unless the
//! buffer is stored raw ("memcpyed", flag 0x02), one i32 start offset per block and the blocks. A block
//! is split into `typesize` streams (one per byte of the element) unless flag 0x10 says "don't split",
//! the block is the last, partial one, `typesize > 16` or the block holds fewer than 128 elements; each
//! stream is an i32 compressed size and the codec's data, or the raw bytes when that size equals the
//! stream's length. Flag 0x01 is the byte shuffle and 0x04 the bit shuffle, applied per block before
//! compression; bits 5-7 name the codec: 0 BloscLZ, 1 LZ4 (and LZ4HC), 3 zlib, 4 zstd.
//!
//! Decoding supports all four codecs and both shuffles; encoding (for the DSEC layout) writes zstd or
//! LZ4 blocks, unsplit (flag 0x10, as c-blosc itself does for zstd), with the byte shuffle. The codec
//! levels map as c-blosc maps them (zstd level `2·clevel − 1`, LZ4 acceleration `10 − clevel`).

use super::filters::inflate;
use crate::bytes::{le_i32, le_u32};

/// Header flag: byte shuffle.
const DOSHUFFLE: u8 = 0x01;
/// Header flag: stored without compression.
const MEMCPYED: u8 = 0x02;
/// Header flag: bit shuffle.
const DOBITSHUFFLE: u8 = 0x04;
/// Header flag: blocks are not split into per-byte streams.
const DONT_SPLIT: u8 = 0x10;
/// c-blosc's limits for splitting a block into per-byte streams.
const MAX_SPLITS: usize = 16;
const MIN_BUFFERSIZE: usize = 128;
/// BloscLZ's long-distance offset base.
const BLOSCLZ_MAX_DISTANCE: usize = 8191;

/// The codec of a Blosc buffer; the numbers are the filter's `cd_values[6]` (compressor code).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Codec {
    /// LZ4 block format (compressor code 1).
    Lz4,
    /// zstd frames (compressor code 5).
    Zstd,
}

impl Codec {
    /// The code hdf5plugin stores in `cd_values[6]`.
    pub(crate) fn compressor_code(self) -> u32 {
        match self {
            Codec::Lz4 => 1,
            Codec::Zstd => 5,
        }
    }

    /// The codec format number stored in bits 5-7 of the header flags.
    fn format(self) -> u8 {
        match self {
            Codec::Lz4 => 1,
            Codec::Zstd => 4,
        }
    }
}

/// How the writer compresses with Blosc.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Params {
    /// Blosc compression level, 1-9.
    pub clevel: u8,
    /// Apply the byte shuffle.
    pub shuffle: bool,
    /// The codec.
    pub codec: Codec,
}

/// Block size the writer uses (bytes, before rounding to the element size).
const WRITE_BLOCK: usize = 256 << 10;

/// Decompresses one Blosc buffer into `dst` (cleared), refusing buffers that claim more than `limit`
/// bytes. Returns a problem description on failure.
pub(crate) fn decompress(src: &[u8], dst: &mut Vec<u8>, limit: usize) -> Result<(), String> {
    if src.len() < 16 {
        return Err(format!(
            "Blosc buffer of {} bytes is shorter than its 16-byte header",
            src.len()
        ));
    }
    let version = src[0];
    let codec_version = src[1];
    let flags = src[2];
    let typesize = (src[3] as usize).max(1);
    let le = |i: usize| le_u32(src, i) as usize;
    let nbytes = le(4);
    let blocksize = le(8);
    let cbytes = le(12);
    if version == 0 || version > 2 {
        return Err(format!(
            "Blosc format version {version} is not supported (1 or 2 expected)"
        ));
    }
    if nbytes > limit {
        return Err(format!(
            "Blosc buffer claims {nbytes} bytes, more than the chunk ({limit})"
        ));
    }
    if cbytes > src.len() || cbytes < 16 {
        return Err(format!(
            "Blosc buffer claims {cbytes} compressed bytes but holds {}",
            src.len()
        ));
    }
    let src = &src[..cbytes];
    dst.clear();
    if nbytes == 0 {
        return Ok(());
    }
    if flags & MEMCPYED != 0 {
        if 16 + nbytes > src.len() {
            return Err("raw Blosc buffer is shorter than its stated size".into());
        }
        dst.extend_from_slice(&src[16..16 + nbytes]);
        return Ok(());
    }
    if blocksize == 0 {
        return Err("Blosc block size is 0".into());
    }
    let format = flags >> 5;
    let codec_name = match format {
        0 => "BloscLZ",
        1 => "LZ4",
        2 => "Snappy",
        3 => "zlib",
        4 => "zstd",
        _ => "unknown",
    };
    if !matches!(format, 0 | 1 | 3 | 4) {
        return Err(format!("Blosc codec {codec_name} (format {format}) is not supported"));
    }
    if codec_version != 1 {
        return Err(format!(
            "Blosc {codec_name} format version {codec_version} is not supported"
        ));
    }
    let nblocks = nbytes.div_ceil(blocksize);
    let table_end = 16 + 4 * nblocks;
    if table_end > src.len() {
        return Err("Blosc block table runs past the buffer".into());
    }
    dst.resize(nbytes, 0);
    let shuffled = flags & DOSHUFFLE != 0 && typesize > 1;
    let mut tmp = vec![0u8; blocksize.min(nbytes)];
    let mut zstd = None;
    for j in 0..nblocks {
        let start = j * blocksize;
        let bsize = blocksize.min(nbytes - start);
        let leftover = bsize < blocksize;
        let bitshuffled = flags & DOBITSHUFFLE != 0 && !shuffled && bsize >= typesize;
        let split =
            flags & DONT_SPLIT == 0 && typesize <= MAX_SPLITS && bsize / typesize >= MIN_BUFFERSIZE && !leftover;
        let nsplits = if split { typesize } else { 1 };
        let neblock = bsize / nsplits;
        let mut pos = le(16 + 4 * j);
        let unfiltered = shuffled || bitshuffled;
        let out: &mut [u8] = if unfiltered {
            &mut tmp[..bsize]
        } else {
            &mut dst[start..start + bsize]
        };
        for s in 0..nsplits {
            if pos < table_end || pos + 4 > src.len() {
                return Err(format!("Blosc block {j} starts outside the buffer"));
            }
            let n = le_i32(src, pos);
            pos += 4;
            if n < 0 || n as usize > src.len() - pos {
                return Err(format!("Blosc block {j} has an impossible compressed size {n}"));
            }
            let n = n as usize;
            let input = &src[pos..pos + n];
            let target = &mut out[s * neblock..(s + 1) * neblock];
            if n == neblock {
                target.copy_from_slice(input);
            } else {
                let got = match format {
                    0 => blosclz_decompress(input, target)?,
                    1 => lz4_flex::block::decompress_into(input, target)
                        .map_err(|e| format!("Blosc LZ4 block {j} is corrupt ({e})"))?,
                    3 => {
                        let mut v = Vec::new();
                        inflate(input, &mut v, neblock).map_err(|e| format!("Blosc zlib block {j}: {e}"))?;
                        let k = v.len();
                        target[..k].copy_from_slice(&v);
                        k
                    }
                    _ => {
                        let d = match &mut zstd {
                            Some(d) => d,
                            None => zstd.insert(zstd::bulk::Decompressor::new().map_err(|e| format!("zstd: {e}"))?),
                        };
                        d.decompress_to_buffer(input, target)
                            .map_err(|e| format!("Blosc zstd block {j} is corrupt ({e})"))?
                    }
                };
                if got != neblock {
                    return Err(format!(
                        "Blosc {codec_name} block {j} decodes to {got} bytes, expected {neblock}"
                    ));
                }
            }
            pos += n;
        }
        let dest = &mut dst[start..start + bsize];
        if shuffled {
            super::filters::unshuffle(typesize, &tmp[..bsize], dest);
        } else if bitshuffled {
            bitunshuffle(typesize, &tmp[..bsize], dest);
        }
    }
    Ok(())
}

/// BloscLZ decompression (c-blosc 1.x's `blosclz_decompress`) into `out`; returns the bytes written.
fn blosclz_decompress(input: &[u8], out: &mut [u8]) -> Result<usize, String> {
    let bad = || "Blosc BloscLZ data is corrupt".to_string();
    if input.is_empty() {
        return Ok(0);
    }
    let mut ip = 1usize;
    let mut op = 0usize;
    let mut ctrl = (input[0] & 31) as usize;
    loop {
        if ctrl >= 32 {
            let mut len = (ctrl >> 5) - 1;
            let mut ofs = (ctrl & 31) << 8;
            if len == 6 {
                loop {
                    if ip + 1 >= input.len() {
                        return Err(bad());
                    }
                    let code = input[ip];
                    ip += 1;
                    len += code as usize;
                    if code != 255 {
                        break;
                    }
                }
            } else if ip + 1 >= input.len() {
                return Err(bad());
            }
            let code = input[ip] as usize;
            ip += 1;
            len += 3;
            // Distance back from `op` to the first byte copied.
            let mut dist = ofs + code + 1;
            if code == 255 && ofs == 31 << 8 {
                if ip + 1 >= input.len() {
                    return Err(bad());
                }
                ofs = ((input[ip] as usize) << 8) + input[ip + 1] as usize;
                ip += 2;
                dist = ofs + BLOSCLZ_MAX_DISTANCE + 1;
            }
            if op + len > out.len() || dist > op {
                return Err(bad());
            }
            // c-blosc stops before copying a match that ends the input (its encoder never emits one).
            if ip >= input.len() {
                break;
            }
            ctrl = input[ip] as usize;
            ip += 1;
            for k in 0..len {
                out[op + k] = out[op + k - dist];
            }
            op += len;
        } else {
            let n = ctrl + 1;
            if op + n > out.len() || ip + n > input.len() {
                return Err(bad());
            }
            out[op..op + n].copy_from_slice(&input[ip..ip + n]);
            op += n;
            ip += n;
            if ip >= input.len() {
                break;
            }
            ctrl = input[ip] as usize;
            ip += 1;
        }
    }
    Ok(op)
}

/// Undoes Blosc's bit shuffle of one block: with `n` elements (a multiple of 8) of `width` bytes, row
/// `8·byte + bit` of the shuffled block holds that bit of that byte of every element, element `i` at
/// bit `i % 8` of byte `i / 8` of the row. Bytes past the last whole element are copied; blocks whose
/// element count is not a multiple of 8 are stored unshuffled (c-blosc's rule).
fn bitunshuffle(width: usize, src: &[u8], dst: &mut [u8]) {
    let n = src.len() / width;
    if !n.is_multiple_of(8) {
        dst.copy_from_slice(src);
        return;
    }
    let row = n / 8;
    let done = n * width;
    dst[..done].fill(0);
    for byte in 0..width {
        for bit in 0..8 {
            let r = &src[(byte * 8 + bit) * row..(byte * 8 + bit + 1) * row];
            for (g, &v) in r.iter().enumerate() {
                if v == 0 {
                    continue;
                }
                for m in 0..8 {
                    if v >> m & 1 != 0 {
                        dst[(g * 8 + m) * width + byte] |= 1 << bit;
                    }
                }
            }
        }
    }
    dst[done..].copy_from_slice(&src[done..]);
}

/// Compresses `src` (elements of `typesize` bytes) into one Blosc buffer in `dst` (cleared).
pub(crate) fn compress(src: &[u8], dst: &mut Vec<u8>, typesize: usize, p: Params) {
    let typesize = if (1..=255).contains(&typesize) { typesize } else { 1 };
    let nbytes = src.len();
    let mut flags = DONT_SPLIT | (p.codec.format() << 5);
    let shuffle = p.shuffle && typesize > 1;
    if shuffle {
        flags |= DOSHUFFLE;
    }
    let blocksize = if nbytes == 0 {
        1
    } else {
        (WRITE_BLOCK.min(nbytes) / typesize * typesize).max(typesize.min(nbytes))
    };
    let nblocks = nbytes.div_ceil(blocksize);
    dst.clear();
    dst.extend_from_slice(&[2, 1, flags, typesize as u8]);
    dst.extend_from_slice(&(nbytes as u32).to_le_bytes());
    dst.extend_from_slice(&(blocksize as u32).to_le_bytes());
    dst.extend_from_slice(&[0; 4]); // total size, patched below
    dst.resize(16 + 4 * nblocks, 0);
    let mut shuffled = vec![0u8; if shuffle { blocksize } else { 0 }];
    let mut comp = Vec::new();
    let mut zc = match p.codec {
        Codec::Zstd => {
            // c-blosc's mapping of its levels onto zstd's.
            let level = match p.clevel {
                0..=7 => 2 * p.clevel.max(1) as i32 - 1,
                8 => zstd::zstd_safe::max_c_level() - 2,
                _ => zstd::zstd_safe::max_c_level(),
            };
            Some(zstd::bulk::Compressor::new(level).expect("zstd compressor"))
        }
        Codec::Lz4 => None,
    };
    for j in 0..nblocks {
        let block = &src[j * blocksize..((j + 1) * blocksize).min(nbytes)];
        let start = dst.len() as u32;
        dst[16 + 4 * j..20 + 4 * j].copy_from_slice(&start.to_le_bytes());
        let data: &[u8] = if shuffle {
            let s = &mut shuffled[..block.len()];
            super::filters::shuffle(typesize, block, s);
            s
        } else {
            block
        };
        comp.clear();
        match &mut zc {
            Some(c) => {
                comp.reserve(zstd::zstd_safe::compress_bound(data.len()));
                c.compress_to_buffer(data, &mut comp).expect("zstd into a sized buffer");
            }
            None => {
                comp.resize(lz4_flex::block::get_maximum_output_size(data.len()), 0);
                let n = lz4_flex::block::compress_into(data, &mut comp).expect("lz4 into a sized buffer");
                comp.truncate(n);
            }
        }
        // A stream as long as its input means "stored raw", so anything not smaller is stored raw.
        let stored: &[u8] = if comp.len() < data.len() { &comp } else { data };
        dst.extend_from_slice(&(stored.len() as i32).to_le_bytes());
        dst.extend_from_slice(stored);
    }
    if dst.len() >= nbytes + 16 {
        // Incompressible: c-blosc's raw form is smaller.
        dst.truncate(16);
        dst[2] = flags | MEMCPYED;
        dst.extend_from_slice(src);
    }
    let total = dst.len() as u32;
    dst[12..16].copy_from_slice(&total.to_le_bytes());
}

#[cfg(test)]
mod tests {
    use super::*;

    fn timestamps(n: usize) -> Vec<u8> {
        let mut t = 1_000_000u64;
        (0..n)
            .flat_map(|i| {
                t += (i as u64 * 7919) % 23;
                t.to_le_bytes()
            })
            .collect()
    }

    #[test]
    fn header_matches_the_format() {
        let raw = timestamps(10_000);
        let mut buf = Vec::new();
        compress(
            &raw,
            &mut buf,
            8,
            Params {
                clevel: 5,
                shuffle: true,
                codec: Codec::Zstd,
            },
        );
        assert_eq!(buf[0], 2, "format version");
        assert_eq!(buf[1], 1, "zstd format version");
        assert_eq!(
            buf[2],
            0x80 | 0x10 | 0x01,
            "zstd, unsplit, shuffled (what hdf5plugin writes)"
        );
        assert_eq!(buf[3], 8);
        assert_eq!(u32::from_le_bytes(buf[4..8].try_into().unwrap()) as usize, raw.len());
        assert_eq!(u32::from_le_bytes(buf[12..16].try_into().unwrap()) as usize, buf.len());
        assert!(buf.len() < raw.len() / 3, "timestamps compress well: {}", buf.len());
        let mut out = Vec::new();
        decompress(&buf, &mut out, raw.len()).unwrap();
        assert_eq!(out, raw);
    }

    #[test]
    fn round_trips_lz4_odd_sizes_and_incompressible_data() {
        let mut x = 12345u32;
        let noise: Vec<u8> = (0..70_001)
            .map(|_| {
                x ^= x << 13;
                x ^= x >> 17;
                x ^= x << 5;
                x as u8
            })
            .collect();
        for (data, ts) in [
            (timestamps(40_000), 8usize),
            (noise.clone(), 2),
            (vec![7u8; 3], 4),
            (Vec::new(), 2),
        ] {
            for codec in [Codec::Lz4, Codec::Zstd] {
                let mut buf = Vec::new();
                compress(
                    &data,
                    &mut buf,
                    ts,
                    Params {
                        clevel: 5,
                        shuffle: true,
                        codec,
                    },
                );
                let mut out = Vec::new();
                decompress(&buf, &mut out, data.len()).unwrap();
                assert_eq!(out, data);
            }
        }
        // Noise does not compress: stored raw.
        let mut buf = Vec::new();
        compress(
            &noise,
            &mut buf,
            1,
            Params {
                clevel: 5,
                shuffle: false,
                codec: Codec::Lz4,
            },
        );
        assert_eq!(buf[2] & MEMCPYED, MEMCPYED);
        assert_eq!(buf.len(), noise.len() + 16);
    }

    #[test]
    fn split_streams_and_bitshuffle_decode() {
        // Hand-built: 256 u16 elements, byte shuffle, split into 2 raw streams (no 0x10 flag), LZ4 codec.
        let elems: Vec<u16> = (0..256u16).map(|i| i * 3).collect();
        let raw: Vec<u8> = elems.iter().flat_map(|v| v.to_le_bytes()).collect();
        let mut sh = vec![0u8; raw.len()];
        crate::formats::hdf5::filters::shuffle(2, &raw, &mut sh);
        let mut buf = vec![2u8, 1, 0x20 | DOSHUFFLE, 2];
        buf.extend_from_slice(&(raw.len() as u32).to_le_bytes());
        buf.extend_from_slice(&(raw.len() as u32).to_le_bytes());
        let total = 16 + 4 + 2 * (4 + 256);
        buf.extend_from_slice(&(total as u32).to_le_bytes());
        buf.extend_from_slice(&20u32.to_le_bytes());
        for half in sh.chunks(256) {
            buf.extend_from_slice(&256i32.to_le_bytes()); // equal to the stream length: raw
            buf.extend_from_slice(half);
        }
        let mut out = Vec::new();
        decompress(&buf, &mut out, raw.len()).unwrap();
        assert_eq!(out, raw);

        // Bit shuffle of 8 u16 elements: element i has only bit (i % 16) set, so row 8·byte + bit
        // (byte = bit index / 8) holds exactly the bit of element i at position i.
        let vals: Vec<u16> = (0..8u16).map(|i| 1 << (i * 2)).collect();
        let raw: Vec<u8> = vals.iter().flat_map(|v| v.to_le_bytes()).collect();
        let mut rows = vec![0u8; 16];
        for (i, v) in vals.iter().enumerate() {
            let b = v.trailing_zeros() as usize; // bit index in the element
            rows[b] |= 1 << i; // row b (byte b/8, bit b%8), one byte per row since n/8 = 1
        }
        let mut back = vec![0u8; 16];
        bitunshuffle(2, &rows, &mut back);
        assert_eq!(back, raw);
    }

    #[test]
    fn blosclz_literals_and_matches() {
        // Literal run of 4 ("abcd"), then a match: ctrl = (len_code << 5) | ofs_hi with len_code 1 →
        // len = 0 + 3, distance code 3 → copies 3 bytes from 4 back ("abc"), then a final literal "z".
        let input = [3u8, b'a', b'b', b'c', b'd', (1 << 5), 3, 0, b'z'];
        let mut out = [0u8; 16];
        let n = blosclz_decompress(&input, &mut out).unwrap();
        assert_eq!(&out[..n], b"abcdabcz");
        // A reference before the start is an error, not a panic.
        assert!(blosclz_decompress(&[0, b'a', (1 << 5), 9, 0, b'z'], &mut out).is_err());
    }

    #[test]
    fn hostile_headers_are_errors() {
        let mut out = Vec::new();
        assert!(decompress(&[2, 1, 0], &mut out, 100).is_err());
        // Claims 2^31 bytes.
        let mut h = vec![2u8, 1, 0x80, 1];
        h.extend_from_slice(&(1u32 << 31).to_le_bytes());
        h.extend_from_slice(&4096u32.to_le_bytes());
        h.extend_from_slice(&20u32.to_le_bytes());
        h.extend_from_slice(&[0; 4]);
        let err = decompress(&h, &mut out, 1 << 20).unwrap_err();
        assert!(err.contains("claims"), "{err}");
        // Block start pointing into the header.
        let mut h = vec![2u8, 1, 0x80, 1];
        h.extend_from_slice(&100u32.to_le_bytes());
        h.extend_from_slice(&100u32.to_le_bytes());
        h.extend_from_slice(&24u32.to_le_bytes());
        h.extend_from_slice(&4u32.to_le_bytes());
        h.extend_from_slice(&[0; 4]);
        assert!(decompress(&h, &mut out, 1000).is_err());
        // Unknown codec.
        let mut h = vec![2u8, 1, 0x40, 1];
        h.extend_from_slice(&10u32.to_le_bytes());
        h.extend_from_slice(&10u32.to_le_bytes());
        h.extend_from_slice(&20u32.to_le_bytes());
        h.extend_from_slice(&20u32.to_le_bytes());
        let err = decompress(&h, &mut out, 1000).unwrap_err();
        assert!(err.contains("Snappy"), "{err}");
    }
}
