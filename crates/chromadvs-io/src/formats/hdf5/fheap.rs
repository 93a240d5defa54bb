//! Dense storage of links and attributes, which the 1.8+ format uses when a group has more links or an
//! object more attributes than fit compactly (h5py with `libver='latest'`: more than 8): the objects
//! (link or attribute messages) live in a fractal heap (`FRHP`, direct blocks `FHDB`, indirect blocks
//! `FHIB`) and a version-2 B-tree (`BTHD`, `BTIN`, `BTLF`) indexes their heap IDs by name. We walk the
//! B-tree's records in order and fetch each object from the heap (managed and tiny objects; huge
//! objects, over 64 KiB, are an error naming them). Every block is checksummed, every count bounded.

use super::checksum::lookup3;
use super::chunks::checked_block;
use super::error::Result;
use super::reader::{Attr, Cur, H5, MAX_BTREE_DEPTH, MAX_MEMBERS, UNDEF};
use crate::error::ErrorKind;

/// What a fractal heap header says about how to find objects.
struct Heap {
    addr: u64,
    id_len: usize,
    checksummed: bool,
    width: u64,
    start: u64,
    max_direct: u64,
    /// Bytes of a heap offset (and of a block offset).
    off_bytes: usize,
    /// Bytes of a managed object's length.
    len_bytes: usize,
    max_direct_rows: u64,
    root: u64,
    root_rows: u64,
    /// v2 B-tree of huge objects.
    huge: u64,
}

/// Bytes needed to encode `v` (libhdf5's `H5VM_limit_enc_size`).
fn enc_size(v: u64) -> usize {
    (63 - v.max(1).leading_zeros() as usize) / 8 + 1
}

impl Heap {
    fn open(h5: &mut H5, addr: u64) -> Result<Heap> {
        let (so, sl) = (h5.so as u64, h5.sl as u64);
        // Fixed part of the header up to the root-row count, then (unfiltered heaps) the checksum.
        let len = 4 + 1 + 2 + 2 + 1 + 4 + sl + so + sl + so + 8 * sl + 2 + 2 * sl + 2 + 2 + so + 2 + 4;
        let (at, b) = h5.read_meta(addr, len, "fractal heap header")?;
        let mut c = Cur::new(&b, at, h5, "fractal heap header");
        c.signature(b"FRHP")?;
        let version = c.u8()?;
        let id_len = c.u16()? as usize;
        let filters_len = c.u16()?;
        let flags = c.u8()?;
        let max_managed = c.u32()? as u64;
        c.length()?; // next huge object id
        let huge = c.addr()?;
        c.length()?; // free space
        c.addr()?; // free-space manager
        for _ in 0..8 {
            c.length()?; // managed/allocated space, iterator, object counts and sizes
        }
        let width = c.u16()? as u64;
        let start = c.length()?;
        let max_direct = c.length()?;
        let max_heap_bits = c.u16()? as u32;
        c.u16()?; // starting rows of the root indirect block
        let root = c.addr()?;
        let root_rows = c.u16()? as u64;
        if version != 0 {
            return Err(c
                .err(format!("fractal heap version {version} is not supported"))
                .with_kind(ErrorKind::Unsupported));
        }
        if filters_len != 0 {
            return Err(c
                .err("fractal heaps with I/O filters are not supported")
                .with_kind(ErrorKind::Unsupported));
        }
        let pow2 = |v: u64| v.is_power_of_two();
        if !pow2(width)
            || width > 1 << 16
            || !pow2(start)
            || !pow2(max_direct)
            || max_direct < start
            || max_direct > 1 << 32
            || !(8..=64).contains(&max_heap_bits)
            || !(1..=64).contains(&id_len)
        {
            return Err(c.err("fractal heap header has implausible parameters"));
        }
        let n = c.pos();
        if lookup3(&b[..n]) != c.u32()? {
            return Err(h5.err(at, "fractal heap header checksum mismatch (file corrupt)"));
        }
        let max_direct_rows = (max_direct.trailing_zeros() - start.trailing_zeros()) as u64 + 2;
        Ok(Heap {
            addr,
            id_len,
            checksummed: flags & 0x02 != 0,
            width,
            start,
            max_direct,
            off_bytes: max_heap_bits.div_ceil(8) as usize,
            len_bytes: enc_size(max_direct.min(max_managed)),
            max_direct_rows,
            root,
            root_rows,
            huge,
        })
    }

    /// Size of the blocks of doubling-table row `r`.
    fn row_size(&self, r: u64) -> u64 {
        if r == 0 {
            self.start
        } else {
            self.start
                .saturating_mul(1u64.checked_shl((r - 1) as u32).unwrap_or(u64::MAX))
        }
    }

    /// The object with heap ID `id`.
    fn object(&self, h5: &mut H5, id: &[u8]) -> Result<Vec<u8>> {
        if id.is_empty() {
            return Err(h5.err(self.addr, "empty fractal heap ID"));
        }
        let kind = (id[0] >> 4) & 3;
        match kind {
            0 => {
                let mut c = Cur::new(&id[1..], self.addr, h5, "fractal heap ID");
                let off = c.uint(self.off_bytes)?;
                let len = c.uint(self.len_bytes)?;
                self.managed(h5, off, len)
            }
            2 => {
                // Tiny: the data is in the ID; the length is stored minus one (extended form when
                // IDs are longer than 18 bytes).
                let (len, data) = if self.id_len <= 18 {
                    ((id[0] & 0x0f) as usize + 1, &id[1..])
                } else {
                    (
                        ((id[0] & 0x0f) as usize) << 8 | *id.get(1).unwrap_or(&0) as usize,
                        &id[2..],
                    )
                };
                let len = if self.id_len <= 18 { len } else { len + 1 };
                if len > data.len() {
                    return Err(h5.err(self.addr, "tiny fractal heap object longer than its ID"));
                }
                Ok(data[..len].to_vec())
            }
            1 => self.huge(h5, &id[1..]),
            _ => Err(h5.err(self.addr, format!("fractal heap ID type {kind} is not valid"))),
        }
    }

    /// A huge object: its key (the rest of the ID) is looked up in the huge-object B-tree, whose
    /// records (type 1, unfiltered) are (address, length, key).
    fn huge(&self, h5: &mut H5, key: &[u8]) -> Result<Vec<u8>> {
        let mut k = 0u64;
        for (i, &b) in key.iter().take(8).enumerate() {
            k |= (b as u64) << (8 * i);
        }
        let sl = h5.sl;
        for r in btree2_records(h5, self.huge, 1)? {
            let mut c = Cur::new(&r, self.huge, h5, "huge object record");
            let addr = c.addr()?;
            let len = c.uint(sl)?;
            let id = c.uint(sl)?;
            if id == k {
                let (at, b) = h5.read_meta(addr, len, "huge fractal heap object")?;
                if (b.len() as u64) < len {
                    return Err(h5
                        .err(at, "huge heap object runs past the end of the file")
                        .with_kind(ErrorKind::Truncated));
                }
                return Ok(b);
            }
        }
        Err(h5.err(self.huge, format!("huge heap object {k} not found")))
    }

    /// A managed object at heap offset `off`, `len` bytes.
    fn managed(&self, h5: &mut H5, off: u64, len: u64) -> Result<Vec<u8>> {
        if self.root == UNDEF {
            return Err(h5.err(self.addr, "fractal heap is empty but an object is referenced"));
        }
        let (mut iblock, mut rows, mut base) = (self.root, self.root_rows, 0u64);
        let mut depth = 0;
        let (dblock, block_off, size) = loop {
            if rows == 0 {
                // The root is a direct block.
                break (iblock, 0, self.start);
            }
            depth += 1;
            if depth > MAX_BTREE_DEPTH {
                return Err(h5.err(iblock, "fractal heap indirect blocks nest too deeply"));
            }
            let rel = off
                .checked_sub(base)
                .ok_or_else(|| h5.err(iblock, "heap offset before its block"))?;
            // Row and column of the block holding `rel` in this indirect block's doubling table.
            let first = self.start * self.width;
            let row = if rel < first {
                0
            } else {
                64 - (rel / first).leading_zeros() as u64
            };
            let row_start = if row == 0 { 0 } else { first << (row - 1) };
            let bsize = self.row_size(row);
            let col = (rel - row_start) / bsize;
            if row >= rows || col >= self.width {
                return Err(h5.err(iblock, format!("heap offset {off} lies outside the heap")));
            }
            let so = h5.so as u64;
            let direct_rows = rows.min(self.max_direct_rows);
            let k = direct_rows * self.width;
            let n = if rows > self.max_direct_rows {
                (rows - self.max_direct_rows) * self.width
            } else {
                0
            };
            let prefix = 4 + 1 + so + self.off_bytes as u64;
            let len = prefix + (k + n) * so + 4;
            let (at, b) = checked_block(h5, iblock, len, b"FHIB", "fractal heap indirect block")?;
            let entry = row * self.width + col;
            let mut c = Cur::new(&b, at, h5, "fractal heap indirect block");
            c.skip(prefix as usize + (entry * so) as usize)?;
            let child = c.addr()?;
            if child == UNDEF {
                return Err(h5.err(at, format!("heap offset {off} lies in a block never allocated")));
            }
            let child_off = base.saturating_add(row_start).saturating_add(col.saturating_mul(bsize));
            if row < self.max_direct_rows {
                break (child, child_off, bsize);
            }
            // A child indirect block: its rows cover `bsize` bytes.
            iblock = child;
            rows = (bsize.trailing_zeros() - first.trailing_zeros()) as u64 + 1;
            base = child_off;
        };
        if size > self.max_direct || size > super::reader::MAX_META {
            return Err(h5.err(dblock, "fractal heap direct block is implausibly large"));
        }
        let (at, b) = h5.read_meta(dblock, size, "fractal heap direct block")?;
        if b.len() < 5 || &b[..4] != b"FHDB" {
            return Err(h5.err(at, "expected fractal heap direct block signature 'FHDB'"));
        }
        let header = 4 + 1 + h5.so + self.off_bytes + if self.checksummed { 4 } else { 0 };
        let start = (off - block_off) as usize;
        let end = start.checked_add(len as usize);
        if start < header || end.is_none_or(|e| e > b.len()) {
            return Err(h5.err(
                at,
                format!("heap object at offset {off} ({len} bytes) runs out of its block"),
            ));
        }
        Ok(b[start..start + len as usize].to_vec())
    }
}

/// Every record of the version-2 B-tree at `addr` (of record type `rtype`).
fn btree2_records(h5: &mut H5, addr: u64, rtype: u8) -> Result<Vec<Vec<u8>>> {
    let (so, sl) = (h5.so as u64, h5.sl as u64);
    let (at, b) = checked_block(
        h5,
        addr,
        4 + 2 + 4 + 2 + 2 + 2 + so + 2 + sl + 4,
        b"BTHD",
        "v2 B-tree header",
    )?;
    let mut c = Cur::new(&b, at, h5, "v2 B-tree header");
    c.skip(4)?;
    let version = c.u8()?;
    let t = c.u8()?;
    let node_size = c.u32()? as u64;
    let rec = c.u16()? as u64;
    let depth = c.u16()? as u32;
    c.skip(2)?;
    let root = c.addr()?;
    let root_n = c.u16()? as u64;
    let total = c.length()?;
    if version != 0 || t != rtype || rec == 0 || !(16..=super::reader::MAX_META).contains(&node_size) {
        return Err(c.err(format!("v2 B-tree header (type {t}) is not the expected index")));
    }
    if depth > MAX_BTREE_DEPTH || total > MAX_MEMBERS as u64 {
        return Err(c.err(format!(
            "v2 B-tree of depth {depth} with {total} records is implausible"
        )));
    }
    // Node geometry, as libhdf5 derives it (H5B2__hdr_init).
    let leaf_max = (node_size - 10) / rec;
    let nrec_size = enc_size(leaf_max) as u64;
    let mut cum = vec![(leaf_max, 0u64)]; // (cumulative max records, bytes to encode it) per level
    for d in 1..=depth as usize {
        let ptr = so + nrec_size + cum[d - 1].1;
        let max = (node_size.saturating_sub(10 + ptr)) / (rec + ptr);
        let cm = (max + 1).saturating_mul(cum[d - 1].0).saturating_add(max);
        cum.push((cm, enc_size(cm) as u64));
    }
    let mut out = Vec::new();
    if root == UNDEF || root_n == 0 {
        return Ok(out);
    }
    // Depth-first, left to right: (node, records in it, level).
    let mut stack = vec![(root, root_n, depth)];
    let mut visited = 0usize;
    while let Some((node, n, level)) = stack.pop() {
        visited += 1;
        if visited > MAX_MEMBERS || n > node_size / rec {
            return Err(h5.err(node, "v2 B-tree is implausibly large"));
        }
        if level == 0 {
            let (_, b) = checked_block(h5, node, 6 + n * rec + 4, b"BTLF", "v2 B-tree leaf")?;
            for i in 0..n as usize {
                out.push(b[6 + i * rec as usize..6 + (i + 1) * rec as usize].to_vec());
            }
        } else {
            let ptr = so + nrec_size + cum[level as usize - 1].1;
            let (at, b) = checked_block(
                h5,
                node,
                6 + n * rec + (n + 1) * ptr + 4,
                b"BTIN",
                "v2 B-tree internal node",
            )?;
            let mut c = Cur::new(&b, at, h5, "v2 B-tree internal node");
            c.skip(6)?;
            let recs: Vec<Vec<u8>> = (0..n)
                .map(|_| c.bytes(rec as usize).map(<[u8]>::to_vec))
                .collect::<Result<_>>()?;
            let mut kids = Vec::with_capacity(n as usize + 1);
            for _ in 0..=n {
                let a = c.addr()?;
                let k = c.uint(nrec_size as usize)?;
                c.skip(cum[level as usize - 1].1 as usize)?;
                kids.push((a, k));
            }
            // Records are collected level by level, not in name order: nothing here depends on it.
            for &(a, k) in kids.iter().rev() {
                stack.push((a, k, level - 1));
            }
            out.extend(recs);
        }
        if out.len() > MAX_MEMBERS {
            return Err(h5.err(node, "v2 B-tree holds too many records"));
        }
    }
    Ok(out)
}

/// Attributes held in dense storage (fractal heap at `heap`, name index v2 B-tree at `names`).
pub(crate) fn dense_attributes(h5: &mut H5, heap: u64, names: u64) -> Result<Vec<Attr>> {
    let hp = Heap::open(h5, heap)?;
    let mut out = Vec::new();
    for r in btree2_records(h5, names, 8)? {
        // Record: heap ID (8 bytes), message flags, creation order, name hash.
        let id = &r[..hp.id_len.min(8).min(r.len())];
        let msg = hp.object(h5, id)?;
        if let Some(a) = h5.attribute(&msg, heap)? {
            out.push(a);
        }
    }
    Ok(out)
}

/// Links held in dense storage, appended to `out`.
pub(crate) fn dense_links(h5: &mut H5, heap: u64, names: u64, out: &mut Vec<(String, u64)>) -> Result<()> {
    let hp = Heap::open(h5, heap)?;
    for r in btree2_records(h5, names, 5)? {
        // Record: name hash (4 bytes), heap ID.
        if r.len() < 5 {
            return Err(h5.err(names, "link name record is too short"));
        }
        let id = &r[4..(4 + hp.id_len).min(r.len())];
        let msg = hp.object(h5, id)?;
        if let Some(l) = h5.link(&msg, heap)? {
            out.push(l);
        }
        if out.len() > MAX_MEMBERS {
            return Err(h5.err(heap, format!("group has more than {MAX_MEMBERS} members")));
        }
    }
    Ok(())
}
