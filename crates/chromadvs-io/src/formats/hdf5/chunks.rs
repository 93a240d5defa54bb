//! Streaming a dataset block by block: the chunk indexes (version-1 B-tree; and from the 1.8+ format
//! single chunk, implicit, fixed array and extensible array), chunk decoding through the filter
//! pipeline, and [`DatasetStream`], which yields a dataset of rank 0, 1 or 2 as consecutive blocks of
//! whole rows (one chunk's rows at a time, all columns), never the whole dataset.
//!
//! Chunk sizes are bounded ([`MAX_CHUNK_BYTES`] decoded) and every index structure is checked
//! (signatures, checksums of the 1.8+ structures, levels, strictly increasing B-tree keys), so a hostile
//! file cannot make the reader allocate without bound, loop, or revisit a node.

use super::checksum::ends_in_lookup3;
use super::error::{Hdf5Error, Result};
use super::filters::{check_supported, decode_chunk, Filter};
use super::reader::{ChunkIndex, Cur, Datatype, Layout, Object, H5, MAX_BTREE_DEPTH, UNDEF};
use crate::error::ErrorKind;
use crate::limits::Reservation;

/// Largest decoded chunk accepted, bytes.
pub(crate) const MAX_CHUNK_BYTES: u64 = 64 << 20;
/// Rows per block when streaming a contiguous dataset (times the row size stays near 1 MiB).
const CONTIGUOUS_BLOCK_BYTES: u64 = 1 << 20;

/// Where one stored chunk is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct ChunkLoc {
    /// Element offsets of the chunk's first element (row, column).
    offset: [u64; 2],
    addr: u64,
    /// Stored size, bytes.
    size: u64,
    /// Filters skipped for this chunk (bit i: filter i).
    mask: u32,
}

/// A version-1 B-tree walked lazily in key order.
struct BTree1Walk {
    /// Root node address.
    root: u64,
    /// Pending nodes: (address, expected level), next to visit last.
    stack: Vec<(u64, Option<u32>)>,
    /// Leaf entries not yet returned, in reverse order.
    leaf: Vec<ChunkLoc>,
    last: Option<[u64; 2]>,
    rank: usize,
    visited: usize,
}

impl BTree1Walk {
    fn new(addr: u64, rank: usize) -> BTree1Walk {
        BTree1Walk {
            root: addr,
            stack: if addr == UNDEF { Vec::new() } else { vec![(addr, None)] },
            leaf: Vec::new(),
            last: None,
            rank,
            visited: 0,
        }
    }

    /// The next chunk in key order.
    fn next(&mut self, h5: &mut H5) -> Result<Option<ChunkLoc>> {
        loop {
            if let Some(c) = self.leaf.pop() {
                if self.last.is_some_and(|l| c.offset <= l) {
                    return Err(h5.err(
                        c.addr,
                        "chunk B-tree keys are not strictly increasing (file corrupt or cyclic)",
                    ));
                }
                self.last = Some(c.offset);
                return Ok(Some(c));
            }
            let Some((addr, expect)) = self.stack.pop() else {
                return Ok(None);
            };
            self.visited += 1;
            if self.visited as u64 > h5.len / 24 + 1 {
                return Err(h5.err(addr, "chunk B-tree has more nodes than the file can hold"));
            }
            let so = h5.so as u64;
            let (at, head) = h5.read_meta(addr, 8 + 2 * so, "chunk B-tree node")?;
            let mut c = Cur::new(&head, at, h5, "chunk B-tree node");
            c.signature(b"TREE")?;
            let ntype = c.u8()?;
            let level = c.u8()? as u32;
            let n = c.u16()? as u64;
            if ntype != 1 {
                return Err(c.err(format!("chunk B-tree node has type {ntype}, expected 1")));
            }
            if level > MAX_BTREE_DEPTH || expect.is_some_and(|l| l != level) {
                return Err(c.err(format!("chunk B-tree node has an inconsistent level {level}")));
            }
            // Keys hold (size, mask, one offset per dimension plus one for the element).
            let ndims = self.rank as u64 + 1;
            let key = 8 + 8 * ndims;
            let body = n * (key + so) + key;
            let (bat, b) = h5.read_meta(addr, 8 + 2 * so + body, "chunk B-tree node")?;
            if (b.len() as u64) < 8 + 2 * so + body {
                return Err(h5
                    .err(bat, "chunk B-tree node runs past the end of the file")
                    .with_kind(ErrorKind::Truncated));
            }
            let mut c = Cur::new(&b, bat, h5, "chunk B-tree node");
            c.skip(8 + 2 * so as usize)?;
            let mut entries = Vec::with_capacity(n as usize);
            for _ in 0..n {
                let size = c.u32()? as u64;
                let mask = c.u32()?;
                let mut off = [0u64; 2];
                for d in 0..ndims as usize {
                    let v = c.u64()?;
                    if let Some(o) = off.get_mut(d).filter(|_| d < self.rank) {
                        *o = v;
                    }
                }
                let child = c.addr()?;
                entries.push(ChunkLoc {
                    offset: off,
                    addr: child,
                    size,
                    mask,
                });
            }
            if level > 0 {
                for e in entries.iter().rev() {
                    self.stack.push((e.addr, Some(level - 1)));
                }
            } else {
                entries.reverse();
                self.leaf = entries;
            }
        }
    }
}

/// Reads elements of a fixed or extensible array (chunk address, and for filtered chunks the stored
/// size and filter mask).
struct ArrayElems {
    filtered: bool,
    esize: usize,
    size_len: usize,
}

impl ArrayElems {
    fn decode(&self, c: &mut Cur, default_size: u64) -> Result<(u64, u64, u32)> {
        let addr = c.addr()?;
        if self.filtered {
            let size = c.uint(self.size_len)?;
            let mask = c.u32()?;
            Ok((addr, size, mask))
        } else {
            Ok((addr, default_size, 0))
        }
    }
}

/// Reads a checksummed metadata block of `len` bytes at `addr` with signature `sig` (its last 4 bytes the
/// lookup3 checksum of the rest).
pub(super) fn checked_block(h5: &mut H5, addr: u64, len: u64, sig: &[u8; 4], what: &str) -> Result<(u64, Vec<u8>)> {
    let (at, b) = h5.read_meta(addr, len, what)?;
    if (b.len() as u64) < len || b.len() < 8 {
        return Err(h5
            .err(at, format!("{what} runs past the end of the file"))
            .with_kind(ErrorKind::Truncated));
    }
    if &b[..4] != sig {
        return Err(h5.err(
            at,
            format!("expected {what} signature '{}'", String::from_utf8_lossy(sig)),
        ));
    }
    if !ends_in_lookup3(&b) {
        return Err(h5.err(at, format!("{what} checksum mismatch (file corrupt)")));
    }
    Ok((at, b))
}

/// A fixed array index (`FAHD`/`FADB`).
struct FixedArray {
    elems: ArrayElems,
    nelmts: u64,
    dblock: u64,
    /// Elements per page (0: not paged).
    page: u64,
    /// Bytes before the elements (non-paged) or before the first page (paged).
    prefix: u64,
    /// Cached page or block: (first element, bytes of elements).
    cache: Option<(u64, u64, Vec<u8>)>,
    /// Page-init bitmap of a paged data block (read on first use).
    pages: Option<Vec<u8>>,
}

impl FixedArray {
    fn open(h5: &mut H5, addr: u64, filtered: bool) -> Result<FixedArray> {
        let so = h5.so as u64;
        let sl = h5.sl as u64;
        let (at, b) = checked_block(h5, addr, 4 + 4 + sl + so + 4, b"FAHD", "fixed array header")?;
        let mut c = Cur::new(&b, at, h5, "fixed array header");
        c.skip(4)?;
        let version = c.u8()?;
        let client = c.u8()?;
        let esize = c.u8()? as usize;
        let page_bits = c.u8()?;
        let nelmts = c.length()?;
        let dblock = c.addr()?;
        if version != 0 || client > 1 || (client == 1) != filtered || page_bits > 32 {
            return Err(c
                .err("fixed array header has unsupported parameters")
                .with_kind(ErrorKind::Unsupported));
        }
        let size_len = esize.saturating_sub(h5.so + 4);
        if esize < h5.so || (filtered && !(1..=8).contains(&size_len)) {
            return Err(c.err(format!("fixed array element size {esize} is not plausible")));
        }
        if nelmts.saturating_mul(esize as u64) > h5.len {
            return Err(c.err(format!(
                "fixed array claims {nelmts} elements, more than the file holds"
            )));
        }
        let page_n = 1u64 << page_bits;
        let (page, prefix) = if nelmts > page_n {
            let npages = nelmts.div_ceil(page_n);
            (page_n, 4 + 2 + so + npages.div_ceil(8) + 4)
        } else {
            (0, 4 + 2 + so)
        };
        Ok(FixedArray {
            elems: ArrayElems {
                filtered,
                esize,
                size_len,
            },
            nelmts,
            dblock,
            page,
            prefix,
            cache: None,
            pages: None,
        })
    }

    fn get(&mut self, h5: &mut H5, idx: u64, default_size: u64) -> Result<Option<(u64, u64, u32)>> {
        if idx >= self.nelmts || self.dblock == UNDEF {
            return Ok(None);
        }
        let es = self.elems.esize as u64;
        let (first, count, addr, len, sig): (u64, u64, u64, u64, &[u8; 4]) = if let Some(p) = idx.checked_div(self.page)
        {
            if self.pages.is_none() {
                let npages = self.nelmts.div_ceil(self.page);
                let (_, b) = checked_block(h5, self.dblock, self.prefix, b"FADB", "fixed array data block")?;
                let start = 4 + 2 + h5.so;
                self.pages = Some(b[start..start + npages.div_ceil(8) as usize].to_vec());
            }
            let bits = self.pages.as_ref().expect("read");
            if !bit_set(bits, p) {
                return Ok(None);
            }
            let first = p * self.page;
            let count = self.page.min(self.nelmts - first);
            let addr = self
                .dblock
                .saturating_add(self.prefix)
                .saturating_add(p.saturating_mul(self.page * es + 4));
            (first, count, addr, count * es + 4, b"\0\0\0\0")
        } else {
            (0, self.nelmts, self.dblock, self.prefix + self.nelmts * es + 4, b"FADB")
        };
        if self.cache.as_ref().is_none_or(|(f, _, _)| *f != first) {
            let (at, b) = if self.page == 0 {
                checked_block(h5, addr, len, sig, "fixed array data block")?
            } else {
                let (at, b) = h5.read_meta(addr, len, "fixed array page")?;
                if (b.len() as u64) < len {
                    return Err(h5
                        .err(at, "fixed array page runs past the end of the file")
                        .with_kind(ErrorKind::Truncated));
                }
                if !ends_in_lookup3(&b) {
                    return Err(h5.err(at, "fixed array page checksum mismatch (file corrupt)"));
                }
                (at, b)
            };
            let skip = if self.page == 0 { self.prefix as usize } else { 0 };
            self.cache = Some((first, at + skip as u64, b[skip..skip + (count * es) as usize].to_vec()));
        }
        let (first, at, buf) = self.cache.as_ref().expect("cached");
        let off = ((idx - first) * es) as usize;
        let mut c = Cur::new(&buf[off..off + es as usize], at + off as u64, h5, "fixed array element");
        let e = self.elems.decode(&mut c, default_size)?;
        Ok(if e.0 == UNDEF { None } else { Some(e) })
    }
}

/// One super block's geometry in an extensible array.
#[derive(Clone, Copy)]
struct SuperInfo {
    ndblks: u64,
    dblk_nelmts: u64,
    start_idx: u64,
    start_dblk: u64,
}

/// An extensible array index (`EAHD`/`EAIB`/`EASB`/`EADB`).
struct ExtArray {
    elems: ArrayElems,
    hdr: u64,
    idx_elmts: u64,
    dblk_min: u64,
    page_bits: u32,
    arr_off: usize,
    sinfo: Vec<SuperInfo>,
    /// Index block contents.
    iblock_elems: Vec<u8>,
    dblk_addrs: Vec<u64>,
    sblk_addrs: Vec<u64>,
    iblock_nsblks: usize,
    /// Cached data block (or page): (address, first element in it, element bytes).
    cache: Option<(u64, u64, Vec<u8>)>,
    /// Cached secondary block: (address, data block addresses).
    /// Cached secondary block: (address, data block addresses, page-init bitmaps).
    scache: Option<(u64, Vec<u64>, Vec<u8>)>,
}

impl ExtArray {
    fn open(h5: &mut H5, addr: u64, filtered: bool) -> Result<ExtArray> {
        let so = h5.so as u64;
        let sl = h5.sl as u64;
        let (at, b) = checked_block(
            h5,
            addr,
            4 + 2 + 6 + 6 * sl + so + 4,
            b"EAHD",
            "extensible array header",
        )?;
        let mut c = Cur::new(&b, at, h5, "extensible array header");
        c.skip(4)?;
        let version = c.u8()?;
        let client = c.u8()?;
        let esize = c.u8()? as usize;
        let max_bits = c.u8()? as u32;
        let idx_elmts = c.u8()? as u64;
        let dblk_min = c.u8()? as u64;
        let sblk_min_ptrs = c.u8()? as u64;
        let page_bits = c.u8()? as u32;
        c.skip(6 * sl as usize)?;
        let iblock = c.addr()?;
        let pow2 = |v: u64| v.is_power_of_two();
        if version != 0
            || client > 1
            || (client == 1) != filtered
            || !(1..=64).contains(&max_bits)
            || !pow2(dblk_min)
            || !pow2(sblk_min_ptrs)
            || page_bits > 32
            || dblk_min.trailing_zeros() > max_bits
        {
            return Err(c
                .err("extensible array header has unsupported parameters")
                .with_kind(ErrorKind::Unsupported));
        }
        let size_len = esize.saturating_sub(h5.so + 4);
        if esize < h5.so || (filtered && !(1..=8).contains(&size_len)) {
            return Err(c.err(format!("extensible array element size {esize} is not plausible")));
        }
        let nsblks = 1 + (max_bits - dblk_min.trailing_zeros()) as usize;
        let mut sinfo = Vec::with_capacity(nsblks);
        let (mut start_idx, mut start_dblk) = (0u64, 0u64);
        for u in 0..nsblks {
            let ndblks = 1u64 << (u / 2);
            let dblk_nelmts = (1u64 << u.div_ceil(2)).saturating_mul(dblk_min);
            sinfo.push(SuperInfo {
                ndblks,
                dblk_nelmts,
                start_idx,
                start_dblk,
            });
            start_idx = start_idx.saturating_add(ndblks.saturating_mul(dblk_nelmts));
            start_dblk = start_dblk.saturating_add(ndblks);
        }
        let iblock_nsblks = (2 * sblk_min_ptrs.trailing_zeros()) as usize;
        let ndblk_addrs = 2 * (sblk_min_ptrs as usize - 1);
        let nsblk_addrs = nsblks.saturating_sub(iblock_nsblks);
        let mut ea = ExtArray {
            elems: ArrayElems {
                filtered,
                esize,
                size_len,
            },
            hdr: addr,
            idx_elmts,
            dblk_min,
            page_bits,
            arr_off: max_bits.div_ceil(8) as usize,
            sinfo,
            iblock_elems: Vec::new(),
            dblk_addrs: Vec::new(),
            sblk_addrs: Vec::new(),
            iblock_nsblks,
            cache: None,
            scache: None,
        };
        if iblock != UNDEF {
            let len = 4 + 2 + so + idx_elmts * esize as u64 + (ndblk_addrs + nsblk_addrs) as u64 * so + 4;
            let (at, b) = checked_block(h5, iblock, len, b"EAIB", "extensible array index block")?;
            let mut c = Cur::new(&b, at, h5, "extensible array index block");
            c.skip(6)?;
            if c.addr()? != addr {
                return Err(c.err("extensible array index block points at another header"));
            }
            ea.iblock_elems = c.bytes(idx_elmts as usize * esize)?.to_vec();
            for _ in 0..ndblk_addrs {
                ea.dblk_addrs.push(c.addr()?);
            }
            for _ in 0..nsblk_addrs {
                ea.sblk_addrs.push(c.addr()?);
            }
        }
        Ok(ea)
    }

    fn get(&mut self, h5: &mut H5, idx: u64, default_size: u64) -> Result<Option<(u64, u64, u32)>> {
        let es = self.elems.esize;
        if idx < self.idx_elmts {
            if self.iblock_elems.is_empty() {
                return Ok(None);
            }
            let off = idx as usize * es;
            let b = self.iblock_elems[off..off + es].to_vec();
            let mut c = Cur::new(&b, 0, h5, "extensible array element");
            let e = self.elems.decode(&mut c, default_size)?;
            return Ok(if e.0 == UNDEF { None } else { Some(e) });
        }
        let i = idx - self.idx_elmts;
        let s = (64 - (i / self.dblk_min + 1).leading_zeros() - 1) as usize;
        let Some(info) = self.sinfo.get(s).copied() else {
            return Ok(None);
        };
        let within = i - info.start_idx;
        let d = within / info.dblk_nelmts;
        let elmt = within % info.dblk_nelmts;
        let paged = info.dblk_nelmts > 1u64 << self.page_bits;
        let page_n = 1u64 << self.page_bits;
        let dblk = if s < self.iblock_nsblks {
            match self.dblk_addrs.get((info.start_dblk + d) as usize) {
                Some(&a) => a,
                None => return Ok(None),
            }
        } else {
            let Some(&sblk) = self.sblk_addrs.get(s - self.iblock_nsblks) else {
                return Ok(None);
            };
            if sblk == UNDEF {
                return Ok(None);
            }
            if self.scache.as_ref().is_none_or(|(a, _, _)| *a != sblk) {
                let so = h5.so as u64;
                let npages = if paged { info.dblk_nelmts >> self.page_bits } else { 0 };
                // One page-init bitmap per data block.
                let bitmap = if paged { info.ndblks * npages.div_ceil(8) } else { 0 };
                let len = 4 + 2 + so + self.arr_off as u64 + bitmap + info.ndblks * so + 4;
                let (at, b) = checked_block(h5, sblk, len, b"EASB", "extensible array secondary block")?;
                let mut c = Cur::new(&b, at, h5, "extensible array secondary block");
                c.skip(6)?;
                if c.addr()? != self.hdr {
                    return Err(c.err("extensible array secondary block points at another header"));
                }
                c.skip(self.arr_off)?;
                let bits = c.bytes(bitmap as usize)?.to_vec();
                let mut addrs = Vec::with_capacity(info.ndblks as usize);
                for _ in 0..info.ndblks {
                    addrs.push(c.addr()?);
                }
                self.scache = Some((sblk, addrs, bits));
            }
            let (_, addrs, bits) = self.scache.as_ref().expect("cached");
            if paged {
                // A page never written holds no chunk addresses (bits are numbered from the most
                // significant bit of the first byte, libhdf5's H5VM_bit_get).
                let bit = d * (info.dblk_nelmts / page_n) + elmt / page_n;
                if !bit_set(bits, bit) {
                    return Ok(None);
                }
            }
            match addrs.get(d as usize) {
                Some(&a) => a,
                None => return Ok(None),
            }
        };
        if dblk == UNDEF {
            return Ok(None);
        }
        let so = h5.so as u64;
        let prefix = 4 + 2 + so + self.arr_off as u64;
        let (key, first, count, addr, len) = if paged {
            let p = elmt / page_n;
            let addr = dblk
                .saturating_add(prefix + 4)
                .saturating_add(p.saturating_mul(page_n * es as u64 + 4));
            (addr, p * page_n, page_n, addr, page_n * es as u64 + 4)
        } else {
            (
                dblk,
                0,
                info.dblk_nelmts,
                dblk,
                prefix + info.dblk_nelmts * es as u64 + 4,
            )
        };
        if self.cache.as_ref().is_none_or(|(a, _, _)| *a != key) {
            let (_, b) = if paged {
                let (at, b) = h5.read_meta(addr, len, "extensible array data block page")?;
                if (b.len() as u64) < len {
                    return Err(h5
                        .err(at, "extensible array page runs past the end of the file")
                        .with_kind(ErrorKind::Truncated));
                }
                if !ends_in_lookup3(&b) {
                    return Err(h5.err(at, "extensible array page checksum mismatch (file corrupt)"));
                }
                (at, b)
            } else {
                checked_block(h5, addr, len, b"EADB", "extensible array data block")?
            };
            let skip = if paged { 0 } else { prefix as usize };
            self.cache = Some((key, first, b[skip..skip + (count as usize) * es].to_vec()));
        }
        let (_, first, buf) = self.cache.as_ref().expect("cached");
        let off = ((elmt - first) as usize) * es;
        let b = buf[off..off + es].to_vec();
        let mut c = Cur::new(&b, dblk, h5, "extensible array element");
        let e = self.elems.decode(&mut c, default_size)?;
        Ok(if e.0 == UNDEF { None } else { Some(e) })
    }
}

/// The chunk index of a dataset, read as the stream advances.
enum Index {
    BTree1 {
        walk: BTree1Walk,
        pending: Option<ChunkLoc>,
    },
    Single {
        loc: Option<ChunkLoc>,
    },
    Implicit {
        addr: u64,
    },
    Fixed(Box<FixedArray>),
    Ext(Box<ExtArray>),
}

enum Storage {
    Compact(Vec<u8>),
    Contiguous {
        addr: u64,
    },
    Chunked {
        c0: u64,
        c1: u64,
        ncol: u64,
        index: Index,
        partial_unfiltered: bool,
        filters: Vec<Filter>,
    },
}

/// A dataset streamed as blocks of whole rows.
pub(crate) struct DatasetStream {
    /// Path of the dataset, for messages.
    pub name: String,
    /// Element type.
    pub dtype: Datatype,
    /// Bytes per element.
    pub esize: usize,
    /// Rows (the first dimension; 1 for a scalar).
    pub rows: u64,
    /// Elements per row (the second dimension, else 1).
    pub cols: usize,
    storage: Storage,
    block_rows: u64,
    next_block: u64,
    /// The current block: `block_len` rows of `cols` elements, row-major, as stored (file byte order).
    pub block: Vec<u8>,
    /// Rows in `block`.
    pub block_len: usize,
    /// Row index of the first row of `block`.
    pub block_start: u64,
    raw: Vec<u8>,
    /// `block`, `raw`, `scratch` and `chunk`'s memory, held against the run's budget.
    held: Reservation,
    scratch: Vec<u8>,
    chunk: Vec<u8>,
    /// A chunk fetched but not decoded yet: (address, filter mask, first row, decoded bytes).
    pending: Option<(u64, u32, u64, usize)>,
}

impl DatasetStream {
    /// Prepares to stream dataset `obj` (named `name` in messages).
    pub(crate) fn new(h5: &mut H5, name: &str, obj: &Object) -> Result<DatasetStream> {
        let at = obj.addr;
        let err = |h5: &H5, m: String| h5.err(at, format!("dataset {name}: {m}"));
        let dtype = obj.dtype.clone().ok_or_else(|| err(h5, "has no datatype".into()))?;
        let space = obj.space.clone().ok_or_else(|| err(h5, "has no dataspace".into()))?;
        let layout = obj.layout.clone().ok_or_else(|| err(h5, "has no data layout".into()))?;
        let esize = dtype.size();
        if space.dims.len() > 2 {
            return Err(err(
                h5,
                format!("has rank {} (event columns have rank 1 or 2)", space.dims.len()),
            ));
        }
        let (rows, cols) = match space.dims.len() {
            _ if space.null => (0, 1),
            0 => (1, 1),
            1 => (space.dims[0], 1),
            _ => (space.dims[0], space.dims[1]),
        };
        if cols == 0 || cols > 1 << 16 {
            return Err(err(h5, format!("has {cols} columns")));
        }
        let cols = cols as usize;
        let row_bytes = (cols * esize) as u64;
        if row_bytes > MAX_CHUNK_BYTES {
            return Err(err(h5, format!("rows of {row_bytes} bytes exceed {MAX_CHUNK_BYTES}")));
        }
        let total = rows.saturating_mul(row_bytes);
        let (storage, block_rows) = match layout {
            Layout::Compact { data } => {
                if (data.len() as u64) < total {
                    return Err(err(h5, "compact data is shorter than the dataspace".into()));
                }
                (Storage::Compact(data), rows.max(1))
            }
            Layout::Contiguous { addr, size } => {
                if addr == UNDEF && total > 0 {
                    return Err(err(h5, "has no data (storage never allocated)".into()));
                }
                if addr != UNDEF {
                    let end = h5.abs(addr, name)?.checked_add(total);
                    if size < total || end.is_none_or(|e| e > h5.len) {
                        return Err(err(
                            h5,
                            format!("its {total} bytes of contiguous data run past the end of the file"),
                        )
                        .with_kind(ErrorKind::Truncated));
                    }
                }
                (
                    Storage::Contiguous { addr },
                    (CONTIGUOUS_BLOCK_BYTES / row_bytes.max(1)).max(1),
                )
            }
            Layout::Chunked {
                dims,
                index,
                partial_unfiltered,
            } => {
                if dims.len() != space.dims.len().max(1) || dims.contains(&0) {
                    return Err(err(h5, format!("chunk dimensions {dims:?} do not match its rank")));
                }
                let c0 = dims[0];
                let c1 = if dims.len() > 1 { dims[1] } else { 1 };
                let chunk_bytes = c0.saturating_mul(c1).saturating_mul(esize as u64);
                if chunk_bytes > MAX_CHUNK_BYTES {
                    return Err(err(
                        h5,
                        format!("chunks of {chunk_bytes} bytes exceed {MAX_CHUNK_BYTES}"),
                    ));
                }
                check_supported(&obj.filters).map_err(|m| err(h5, m))?;
                let filtered = !obj.filters.is_empty();
                let rank = space.dims.len().max(1);
                let index = match index {
                    ChunkIndex::BTree1 { addr } => Index::BTree1 {
                        walk: BTree1Walk::new(addr, rank),
                        pending: None,
                    },
                    ChunkIndex::Single { addr, filtered: f } => Index::Single {
                        loc: (addr != UNDEF).then(|| {
                            let (size, mask) = f.unwrap_or((chunk_bytes, 0));
                            ChunkLoc {
                                offset: [0, 0],
                                addr,
                                size,
                                mask,
                            }
                        }),
                    },
                    ChunkIndex::Implicit { addr } => Index::Implicit { addr },
                    ChunkIndex::FixedArray { addr } => Index::Fixed(Box::new(FixedArray::open(h5, addr, filtered)?)),
                    ChunkIndex::ExtArray { addr } => Index::Ext(Box::new(ExtArray::open(h5, addr, filtered)?)),
                    ChunkIndex::BTree2 { .. } => {
                        return Err(err(
                            h5,
                            "uses a version-2 B-tree chunk index (more than one unlimited dimension), which is \
                             not supported"
                                .into(),
                        )
                        .with_kind(ErrorKind::Unsupported))
                    }
                };
                let ncol = (cols as u64).div_ceil(c1);
                if c0.saturating_mul(row_bytes) > 4 * MAX_CHUNK_BYTES {
                    return Err(err(
                        h5,
                        format!("blocks of {c0} rows of {row_bytes} bytes are too large"),
                    ));
                }
                (
                    Storage::Chunked {
                        c0,
                        c1,
                        ncol,
                        index,
                        partial_unfiltered,
                        filters: obj.filters.clone(),
                    },
                    c0,
                )
            }
        };
        Ok(DatasetStream {
            name: name.to_string(),
            dtype,
            esize,
            rows,
            cols,
            storage,
            block_rows,
            next_block: 0,
            block: Vec::new(),
            block_len: 0,
            block_start: 0,
            raw: Vec::new(),
            held: Reservation::empty(&h5.limits),
            scratch: Vec::new(),
            chunk: Vec::new(),
            pending: None,
        })
    }

    /// Loads the next block of rows into `block`; false at the end of the dataset.
    pub(crate) fn next_block(&mut self, h5: &mut H5) -> Result<bool> {
        if !self.fetch(h5)? {
            return Ok(false);
        }
        self.decode(&h5.path)?;
        Ok(true)
    }

    /// The I/O half of [`DatasetStream::next_block`]: reads the next block's stored bytes, leaving the
    /// filter decoding of a single whole-row chunk to [`DatasetStream::decode`] (which needs no file
    /// access, so several columns can decode at once). False at the end of the dataset.
    pub(crate) fn fetch(&mut self, h5: &mut H5) -> Result<bool> {
        self.pending = None;
        let r0 = self.next_block.saturating_mul(self.block_rows);
        if r0 >= self.rows {
            self.block_len = 0;
            return Ok(false);
        }
        let nr = self.block_rows.min(self.rows - r0) as usize;
        let row_bytes = self.cols * self.esize;
        self.block_start = r0;
        self.block_len = nr;
        self.block.clear();
        match &mut self.storage {
            Storage::Compact(data) => {
                let s = r0 as usize * row_bytes;
                self.block.extend_from_slice(&data[s..s + nr * row_bytes]);
            }
            Storage::Contiguous { addr } => {
                let need = (nr * row_bytes) as u64;
                let name = &self.name;
                self.held.grow_to(need, || {
                    format!(
                        "{}: {name}: a block of {nr} rows of {row_bytes} bytes",
                        h5.path.display()
                    )
                })?;
                self.block.resize(nr * row_bytes, 0);
                h5.read_data(*addr + r0 * row_bytes as u64, &mut self.block, &self.name)?;
            }
            Storage::Chunked {
                c0,
                c1,
                ncol,
                index,
                partial_unfiltered,
                filters,
            } => {
                let (c0, c1, ncol) = (*c0, *c1, *ncol);
                let chunk_bytes = (c0 * c1) as usize * self.esize;
                let k = self.next_block;
                // The block, the chunk being decoded and the filters' scratch buffer.
                let fixed = (nr * row_bytes + 2 * chunk_bytes) as u64;
                let name = &self.name;
                self.held.grow_to(fixed, || {
                    format!(
                        "{}: {name}: a block of {nr} rows of {row_bytes} bytes and chunks of {chunk_bytes} bytes",
                        h5.path.display()
                    )
                })?;
                let whole_rows = ncol == 1 && c1 as usize == self.cols;
                if !whole_rows {
                    self.block.resize(nr * row_bytes, 0);
                }
                for j in 0..ncol {
                    let want = [k * c0, j * c1];
                    let linear = k * ncol + j;
                    let loc = match index {
                        Index::BTree1 { walk, pending } => loop {
                            if pending.is_none() {
                                *pending = walk.next(h5)?;
                            }
                            match *pending {
                                None => break None,
                                Some(p) if p.offset < want => {
                                    // A chunk wholly beyond the dataspace (or misaligned) is skipped.
                                    if p.offset[0] % c0 != 0 || p.offset[1] % c1 != 0 {
                                        return Err(h5.err(
                                            p.addr,
                                            format!("{}: chunk offset {:?} is not chunk-aligned", self.name, p.offset),
                                        ));
                                    }
                                    *pending = None;
                                }
                                Some(p) if p.offset == want => {
                                    *pending = None;
                                    break Some(p);
                                }
                                Some(_) => break None,
                            }
                        },
                        Index::Single { loc } => {
                            if linear == 0 {
                                *loc
                            } else {
                                None
                            }
                        }
                        Index::Implicit { addr } => (*addr != UNDEF).then(|| ChunkLoc {
                            offset: want,
                            addr: addr.saturating_add(linear.saturating_mul(chunk_bytes as u64)),
                            size: chunk_bytes as u64,
                            mask: 0,
                        }),
                        Index::Fixed(fa) => {
                            fa.get(h5, linear, chunk_bytes as u64)?
                                .map(|(addr, size, mask)| ChunkLoc {
                                    offset: want,
                                    addr,
                                    size,
                                    mask,
                                })
                        }
                        Index::Ext(ea) => ea
                            .get(h5, linear, chunk_bytes as u64)?
                            .map(|(addr, size, mask)| ChunkLoc {
                                offset: want,
                                addr,
                                size,
                                mask,
                            }),
                    };
                    // Decode the chunk into `chunk`. A chunk never written would read as the fill value;
                    // in an event column that means a damaged or unfinished file, so it is an error
                    // (which also keeps a tiny file from claiming endless events).
                    let target = if whole_rows { &mut self.block } else { &mut self.chunk };
                    match loc {
                        None => {
                            return Err(h5.err(
                                0,
                                format!(
                                    "{}: the chunk holding rows from {} was never written (incomplete file)",
                                    self.name, want[0]
                                ),
                            ))
                        }
                        Some(loc) => {
                            let edge = (k + 1) * c0 > self.rows || (j + 1) * c1 > self.cols as u64;
                            let unfiltered = filters.is_empty() || (*partial_unfiltered && edge);
                            let size = if unfiltered { chunk_bytes as u64 } else { loc.size };
                            if size > 2 * MAX_CHUNK_BYTES {
                                return Err(h5.err(
                                    loc.addr,
                                    format!("{}: stored chunk of {size} bytes is implausibly large", self.name),
                                ));
                            }
                            if h5
                                .abs(loc.addr, &self.name)?
                                .checked_add(size)
                                .is_none_or(|e| e > h5.len)
                            {
                                return Err(h5
                                    .err(
                                        loc.addr,
                                        format!("{}: chunk of {size} bytes runs past the end of the file", self.name),
                                    )
                                    .with_kind(ErrorKind::Truncated));
                            }
                            if !unfiltered {
                                let name = &self.name;
                                self.held.grow_to(fixed + size, || {
                                    format!(
                                        "{}: byte {}: {name}: a stored chunk of {size} bytes",
                                        h5.path.display(),
                                        loc.addr
                                    )
                                })?;
                            }
                            if unfiltered {
                                target.clear();
                                target.resize(chunk_bytes, 0);
                                h5.read_data(loc.addr, target, &self.name)?;
                            } else if whole_rows {
                                // Decoded later, possibly on another thread.
                                self.raw.clear();
                                self.raw.resize(size as usize, 0);
                                h5.read_data(loc.addr, &mut self.raw, &self.name)?;
                                self.pending = Some((loc.addr, loc.mask, want[0], chunk_bytes));
                            } else {
                                self.raw.clear();
                                self.raw.resize(size as usize, 0);
                                h5.read_data(loc.addr, &mut self.raw, &self.name)?;
                                decode_chunk(
                                    filters,
                                    loc.mask,
                                    self.esize,
                                    chunk_bytes,
                                    &mut self.raw,
                                    &mut self.scratch,
                                )
                                .map_err(|m| {
                                    h5.err(loc.addr, format!("{} chunk at row {}: {m}", self.name, want[0]))
                                })?;
                                std::mem::swap(target, &mut self.raw);
                            }
                        }
                    }
                    if !whole_rows {
                        // Scatter the chunk's rows into the block.
                        let col0 = (j * c1) as usize;
                        let ncols = (c1 as usize).min(self.cols - col0);
                        let cb = c1 as usize * self.esize;
                        for r in 0..nr {
                            let src = &self.chunk[r * cb..r * cb + ncols * self.esize];
                            let d = (r * self.cols + col0) * self.esize;
                            self.block[d..d + ncols * self.esize].copy_from_slice(src);
                        }
                    }
                }
                if whole_rows && self.pending.is_none() {
                    self.block.truncate(nr * row_bytes);
                }
            }
        }
        self.next_block += 1;
        Ok(true)
    }

    /// The computing half of [`DatasetStream::next_block`]: decodes what [`DatasetStream::fetch`]
    /// left (`path` names the file in errors).
    pub(crate) fn decode(&mut self, path: &std::path::Path) -> Result<()> {
        let Some((addr, mask, row, chunk_bytes)) = self.pending.take() else {
            return Ok(());
        };
        let Storage::Chunked { filters, .. } = &self.storage else {
            return Ok(());
        };
        decode_chunk(filters, mask, self.esize, chunk_bytes, &mut self.raw, &mut self.scratch).map_err(|m| {
            Hdf5Error::format(
                path,
                format!("byte {addr}"),
                format!("{} chunk at row {row}: {m}", self.name),
            )
        })?;
        std::mem::swap(&mut self.block, &mut self.raw);
        self.block.truncate(self.block_len * self.cols * self.esize);
        Ok(())
    }

    /// Makes the next [`DatasetStream::next_block`] load the block holding row `row`; returns that
    /// block's first row.
    pub(crate) fn restart_at(&mut self, row: u64) -> u64 {
        let k = row / self.block_rows.max(1);
        if let Storage::Chunked {
            index: Index::BTree1 { walk, pending },
            ..
        } = &mut self.storage
        {
            if k < self.next_block {
                // An in-order walk cannot go back: start it again.
                *walk = BTree1Walk::new(walk.root, walk.rank);
                *pending = None;
            }
        }
        self.next_block = k;
        k * self.block_rows
    }
}

/// Bit `i` of a libhdf5 bitmap (most significant bit of byte 0 first).
fn bit_set(bits: &[u8], i: u64) -> bool {
    bits.get((i / 8) as usize).is_some_and(|b| b & (0x80 >> (i % 8)) != 0)
}
