//! The low-level HDF5 writer: the classic format that every HDF5 reader since 1.8 (and h5py with its
//! default `libver`) reads — superblock version 0, version-1 object headers, symbol-table groups (local
//! heap, one symbol table node, a one-entry group B-tree) — with 1-D or 2-D chunked datasets indexed by a
//! version-1 chunk B-tree, growing without a size limit (maximum dimension unlimited), compressed
//! through [`Encode`] filters; contiguous scalar datasets; and scalar or 1-D attributes (integers,
//! floats, fixed-length strings).
//!
//! Streaming: chunks are written as they fill (a few full chunks are queued so that compression runs
//! on both cores); everything that describes them — B-trees, object headers, heaps, and the
//! superblock's end-of-file address — is written at [`H5Writer::finish`], when the sizes are known,
//! and the superblock at byte 0 is rewritten last. Memory holds one partial chunk per dataset plus the
//! queue and a list of chunk addresses (16 bytes per chunk).

use super::error::{Hdf5Error, Result};
use super::filters::{encode_chunk, Encode, BLOSC, DEFLATE, SHUFFLE};
use super::reader::{SIGNATURE, UNDEF};
use crate::error::Error;
use crate::io::atomic::AtomicFile;
use rayon::prelude::*;
use std::io::{Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// Size of the version-0 superblock with 8-byte offsets and lengths.
const SUPERBLOCK_BYTES: usize = 96;
/// Group B-tree K (leaf: symbol table node holds 2K entries; internal: B-tree node holds 2K children).
const GROUP_LEAF_K: usize = 4;
const GROUP_INTERNAL_K: usize = 16;
/// Chunk B-tree K (the default for superblock version 0): a node holds up to 2K = 64 children.
const CHUNK_K: usize = 32;
/// Full chunks queued before they are compressed together.
const QUEUE_CHUNKS: usize = 8;

/// An integer element type.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct IntType {
    /// Bytes (1, 2, 4 or 8).
    pub size: usize,
    pub signed: bool,
}

/// An element the writer can store: little-endian bytes of a fixed size.
pub(crate) trait Elem: Copy + Sync {
    /// Bytes per element.
    const SIZE: usize;
    /// Writes the little-endian bytes into `out` (`SIZE` bytes).
    fn put(self, out: &mut [u8]);
}

macro_rules! elem {
    ($t:ty) => {
        impl Elem for $t {
            const SIZE: usize = std::mem::size_of::<$t>();
            #[inline(always)]
            fn put(self, out: &mut [u8]) {
                out.copy_from_slice(&self.to_le_bytes());
            }
        }
    };
}
elem!(u8);
elem!(u16);
elem!(u32);
elem!(u64);
elem!(i64);

/// An attribute value.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum AttrVal {
    I64(i64),
    U64(u64),
    F64(f64),
    Str(String),
    /// A 1-D array of fixed-length strings.
    Strs(Vec<String>),
}

/// A group member: (name, object header address, and for groups their (B-tree, heap) addresses).
type Member = (String, u64, Option<(u64, u64)>);

/// Handle of a chunked dataset being written.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct DsetId(usize);

struct Dataset {
    path: String,
    dtype: IntType,
    /// Elements per row: 0 for a 1-D dataset.
    cols: usize,
    chunk_rows: usize,
    encode: Vec<Encode>,
    buf: Vec<u8>,
    rows: u64,
    /// (address, stored size) of every chunk, in order.
    chunks: Vec<(u64, u64)>,
}

impl Dataset {
    fn row_bytes(&self) -> usize {
        self.dtype.size * self.cols.max(1)
    }

    fn chunk_bytes(&self) -> usize {
        self.row_bytes() * self.chunk_rows
    }
}

struct Scalar {
    path: String,
    value: i64,
}

/// A file being written.
pub(crate) struct H5Writer {
    file: AtomicFile,
    path: PathBuf,
    pos: u64,
    groups: Vec<String>,
    datasets: Vec<Dataset>,
    scalars: Vec<Scalar>,
    /// Attribute messages: (object path, message data).
    attrs: Vec<(String, Vec<u8>)>,
    queue: Vec<(usize, Vec<u8>)>,
    pool: Vec<Vec<u8>>,
    /// Groups already written: (path, object header address, (B-tree, heap)).
    group_tables: Vec<(String, u64, (u64, u64))>,
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> Hdf5Error + '_ {
    move |source| Hdf5Error::Io {
        path: path.to_path_buf(),
        source,
    }
}

impl H5Writer {
    /// Creates `path` (through a temporary file) and reserves room for the superblock.
    pub(crate) fn create(path: &Path, outputs: &crate::io::output::Outputs) -> Result<H5Writer> {
        let mut file = AtomicFile::create_seekable(path, outputs)?;
        file.write_all(&[0u8; SUPERBLOCK_BYTES]).map_err(io(path))?;
        Ok(H5Writer {
            file,
            path: path.to_path_buf(),
            pos: SUPERBLOCK_BYTES as u64,
            groups: vec!["/".into()],
            datasets: Vec::new(),
            scalars: Vec::new(),
            attrs: Vec::new(),
            queue: Vec::new(),
            pool: Vec::new(),
            group_tables: Vec::new(),
        })
    }

    /// Declares a group (parents must be declared first).
    pub(crate) fn add_group(&mut self, path: &str) {
        self.groups.push(path.to_string());
    }

    /// Sets attribute `name` on the object at `obj` (a group or dataset path). The message is built now,
    /// so that an attribute too large for an object header is an error before any event is written.
    pub(crate) fn set_attr(&mut self, obj: &str, name: &str, value: AttrVal) -> Result<()> {
        let msg = attribute(name, &value, &self.path)?;
        self.attrs.push((obj.to_string(), msg));
        Ok(())
    }

    /// Declares a chunked dataset: 1-D (`cols` 0) or 2-D with `cols` columns, `chunk_rows` rows per
    /// chunk, compressed through `encode`.
    pub(crate) fn add_dataset(
        &mut self,
        path: &str,
        dtype: IntType,
        cols: usize,
        chunk_rows: usize,
        encode: Vec<Encode>,
    ) -> DsetId {
        let d = Dataset {
            path: path.to_string(),
            dtype,
            cols,
            chunk_rows: chunk_rows.max(1),
            encode,
            buf: Vec::new(),
            rows: 0,
            chunks: Vec::new(),
        };
        self.datasets.push(d);
        DsetId(self.datasets.len() - 1)
    }

    /// Declares a scalar int64 dataset holding `value`.
    pub(crate) fn add_scalar(&mut self, path: &str, value: i64) {
        self.scalars.push(Scalar {
            path: path.to_string(),
            value,
        });
    }

    /// Appends elements to dataset `id` (for a 2-D dataset, whole rows, row-major).
    pub(crate) fn push<T: Elem>(&mut self, id: DsetId, vals: &[T]) -> Result<()> {
        let d = &mut self.datasets[id.0];
        debug_assert_eq!(T::SIZE, d.dtype.size, "element size of {}", d.path);
        let cap = d.chunk_bytes();
        if d.buf.capacity() < cap {
            d.buf.reserve_exact(cap - d.buf.len());
        }
        d.rows += (vals.len() / d.cols.max(1)) as u64;
        let mut vals = vals;
        while !vals.is_empty() {
            let d = &mut self.datasets[id.0];
            let n = ((cap - d.buf.len()) / T::SIZE).min(vals.len());
            let start = d.buf.len();
            d.buf.resize(start + n * T::SIZE, 0);
            for (out, &v) in d.buf[start..].chunks_exact_mut(T::SIZE).zip(&vals[..n]) {
                v.put(out);
            }
            vals = &vals[n..];
            if d.buf.len() == cap {
                self.queue_chunk(id.0)?;
            }
        }
        Ok(())
    }

    fn queue_chunk(&mut self, i: usize) -> Result<()> {
        let mut fresh = self.pool.pop().unwrap_or_default();
        fresh.clear();
        let full = std::mem::replace(&mut self.datasets[i].buf, fresh);
        if self.datasets[i].encode.is_empty() {
            // Nothing to compute: write straight away.
            self.write_chunk(i, &full)?;
            let mut full = full;
            full.clear();
            self.pool.push(full);
            return Ok(());
        }
        self.queue.push((i, full));
        if self.queue.len() >= QUEUE_CHUNKS {
            self.flush_queue()?;
        }
        Ok(())
    }

    fn write_chunk(&mut self, i: usize, bytes: &[u8]) -> Result<()> {
        self.file.write_all(bytes).map_err(io(&self.path))?;
        self.datasets[i].chunks.push((self.pos, bytes.len() as u64));
        self.pos += bytes.len() as u64;
        Ok(())
    }

    fn flush_queue(&mut self) -> Result<()> {
        let mut q = std::mem::take(&mut self.queue);
        let jobs: Vec<(Vec<Encode>, usize)> = q
            .iter()
            .map(|(i, _)| (self.datasets[*i].encode.clone(), self.datasets[*i].dtype.size))
            .collect();
        q.par_iter_mut().zip(jobs.par_iter()).for_each(|((_, buf), (enc, es))| {
            let mut scratch = Vec::new();
            encode_chunk(enc, *es, buf, &mut scratch);
        });
        for (i, buf) in q {
            self.write_chunk(i, &buf)?;
            let mut buf = buf;
            buf.clear();
            self.pool.push(buf);
        }
        Ok(())
    }

    fn put(&mut self, bytes: &[u8]) -> Result<u64> {
        let at = self.pos;
        self.file.write_all(bytes).map_err(io(&self.path))?;
        self.pos += bytes.len() as u64;
        Ok(at)
    }

    /// Writes the last partial chunks and all metadata, then renames the file to its final name.
    pub(crate) fn finish(mut self) -> Result<()> {
        for i in 0..self.datasets.len() {
            let d = &mut self.datasets[i];
            if !d.buf.is_empty() {
                // Chunks are stored whole: the part past the dataset's end is fill (zeros).
                let cap = d.chunk_bytes();
                d.buf.resize(cap, 0);
                self.queue_chunk(i)?;
            }
        }
        self.flush_queue()?;

        // Dataset object headers (after their chunk B-trees).
        let mut objects: Vec<(String, u64)> = Vec::new();
        for i in 0..self.datasets.len() {
            let btree = self.chunk_btree(i)?;
            let d = &self.datasets[i];
            let mut msgs = Vec::new();
            let dims: Vec<u64> = if d.cols == 0 {
                vec![d.rows]
            } else {
                vec![d.rows, d.cols as u64]
            };
            let maxdims: Vec<u64> = if d.cols == 0 {
                vec![UNDEF]
            } else {
                vec![UNDEF, d.cols as u64]
            };
            msgs.push((0x01, 0, dataspace(&dims, Some(&maxdims))));
            msgs.push((0x03, 1, int_type(d.dtype)));
            msgs.push((0x05, 1, vec![2, 3, 2, 1, 0, 0, 0, 0]));
            if !d.encode.is_empty() {
                msgs.push((0x0B, 1, filter_pipeline(&d.encode, d.dtype.size, d.chunk_bytes())));
            }
            let mut layout = vec![3u8, 2, (dims.len() + 1) as u8];
            layout.extend_from_slice(&btree.to_le_bytes());
            layout.extend_from_slice(&(d.chunk_rows as u32).to_le_bytes());
            if d.cols > 0 {
                layout.extend_from_slice(&(d.cols as u32).to_le_bytes());
            }
            layout.extend_from_slice(&(d.dtype.size as u32).to_le_bytes());
            msgs.push((0x08, 0, layout));
            let path = d.path.clone();
            self.attr_messages(&path, &mut msgs);
            let at = self.put(&object_header(&msgs))?;
            objects.push((path, at));
        }
        for s in std::mem::take(&mut self.scalars) {
            let data = self.put(&s.value.to_le_bytes())?;
            let mut msgs = vec![
                (0x01, 0, dataspace(&[], None)),
                (0x03, 1, int_type(IntType { size: 8, signed: true })),
                (0x05, 1, vec![2, 2, 2, 1, 0, 0, 0, 0]),
            ];
            let mut layout = vec![3u8, 1];
            layout.extend_from_slice(&data.to_le_bytes());
            layout.extend_from_slice(&8u64.to_le_bytes());
            msgs.push((0x08, 0, layout));
            self.attr_messages(&s.path, &mut msgs);
            let at = self.put(&object_header(&msgs))?;
            objects.push((s.path, at));
        }
        // Groups, deepest first, so that every member exists before its group.
        let mut groups = self.groups.clone();
        groups.sort_by_key(|g| std::cmp::Reverse(g.matches('/').count() + usize::from(g != "/")));
        let mut root = None;
        for g in groups {
            let prefix = if g == "/" { "/".to_string() } else { format!("{g}/") };
            let mut members: Vec<Member> = objects
                .iter()
                .filter(|(p, _)| p.starts_with(&prefix) && !p[prefix.len()..].contains('/'))
                .map(|(p, a)| (p[prefix.len()..].to_string(), *a, None))
                .collect();
            members.extend(
                self.group_tables
                    .iter()
                    .filter(|(p, _, _)| {
                        p.starts_with(&prefix) && p.len() > prefix.len() && !p[prefix.len()..].contains('/')
                    })
                    .map(|(p, a, t)| (p[prefix.len()..].to_string(), *a, Some(*t))),
            );
            members.sort_by(|a, b| a.0.as_bytes().cmp(b.0.as_bytes()));
            let (btree, heap) = self.group_table(&members, &g)?;
            let mut msgs = vec![(0x11, 0, {
                let mut v = btree.to_le_bytes().to_vec();
                v.extend_from_slice(&heap.to_le_bytes());
                v
            })];
            self.attr_messages(&g, &mut msgs);
            let at = self.put(&object_header(&msgs))?;
            if g == "/" {
                root = Some((at, btree, heap));
            } else {
                self.group_tables.push((g, at, (btree, heap)));
            }
        }
        let (root, rbtree, rheap) = root.expect("the root group is always declared");
        // Superblock, now that the end of the file is known.
        let mut sb = Vec::with_capacity(SUPERBLOCK_BYTES);
        sb.extend_from_slice(SIGNATURE);
        sb.extend_from_slice(&[0, 0, 0, 0, 0, 8, 8, 0]);
        sb.extend_from_slice(&(GROUP_LEAF_K as u16).to_le_bytes());
        sb.extend_from_slice(&(GROUP_INTERNAL_K as u16).to_le_bytes());
        sb.extend_from_slice(&0u32.to_le_bytes());
        sb.extend_from_slice(&0u64.to_le_bytes()); // base address
        sb.extend_from_slice(&UNDEF.to_le_bytes()); // free-space info
        sb.extend_from_slice(&self.pos.to_le_bytes()); // end of file
        sb.extend_from_slice(&UNDEF.to_le_bytes()); // driver info
        sb.extend_from_slice(&symbol_entry(0, root, Some((rbtree, rheap))));
        debug_assert_eq!(sb.len(), SUPERBLOCK_BYTES);
        self.file.seek(SeekFrom::Start(0)).map_err(io(&self.path))?;
        self.file.write_all(&sb).map_err(io(&self.path))?;
        Ok(self.file.commit()?)
    }

    fn attr_messages(&self, obj: &str, msgs: &mut Vec<(u16, u8, Vec<u8>)>) {
        for (o, msg) in &self.attrs {
            if o == obj {
                msgs.push((0x0C, 0, msg.clone()));
            }
        }
    }

    /// Writes the chunk B-tree of dataset `i`; returns its root address (undefined when empty).
    fn chunk_btree(&mut self, i: usize) -> Result<u64> {
        let d = &self.datasets[i];
        if d.chunks.is_empty() {
            return Ok(UNDEF);
        }
        let two_d = d.cols > 0;
        let ndims = if two_d { 3 } else { 2 };
        let key_bytes = 8 + 8 * ndims;
        let node_bytes = 24 + 2 * CHUNK_K * 8 + (2 * CHUNK_K + 1) * key_bytes;
        let chunk_rows = d.chunk_rows as u64;
        let esize = d.dtype.size as u64;
        // Level-0 entries: (key, child); keys are (size, offsets).
        let key = |size: u64, row: u64, col: u64, el: u64| -> (u64, [u64; 3]) { (size, [row, col, el]) };
        let mut entries: Vec<((u64, [u64; 3]), u64)> = d
            .chunks
            .iter()
            .enumerate()
            .map(|(k, &(addr, size))| (key(size, k as u64 * chunk_rows, 0, 0), addr))
            .collect();
        let last = (d.chunks.len() as u64 - 1) * chunk_rows;
        let right = if two_d {
            key(0, last, d.cols as u64, esize)
        } else {
            key(0, last + chunk_rows, esize, 0)
        };
        let mut level = 0u8;
        loop {
            let nodes = entries.len().div_ceil(2 * CHUNK_K);
            let base = self.pos;
            let mut next = Vec::with_capacity(nodes);
            let mut buf = Vec::with_capacity(nodes * node_bytes);
            for (n, group) in entries.chunks(2 * CHUNK_K).enumerate() {
                let mut node = Vec::with_capacity(node_bytes);
                node.extend_from_slice(b"TREE");
                node.push(1);
                node.push(level);
                node.extend_from_slice(&(group.len() as u16).to_le_bytes());
                let left = if n == 0 {
                    UNDEF
                } else {
                    base + ((n - 1) * node_bytes) as u64
                };
                let rsib = if n + 1 == nodes {
                    UNDEF
                } else {
                    base + ((n + 1) * node_bytes) as u64
                };
                node.extend_from_slice(&left.to_le_bytes());
                node.extend_from_slice(&rsib.to_le_bytes());
                let put_key = |node: &mut Vec<u8>, k: &(u64, [u64; 3])| {
                    node.extend_from_slice(&(k.0 as u32).to_le_bytes());
                    node.extend_from_slice(&0u32.to_le_bytes());
                    for off in &k.1[..ndims] {
                        node.extend_from_slice(&off.to_le_bytes());
                    }
                };
                for (k, child) in group {
                    put_key(&mut node, k);
                    node.extend_from_slice(&child.to_le_bytes());
                }
                // The node's right key: the next node's first key, or the tree's right key.
                let rk = entries.get((n + 1) * 2 * CHUNK_K).map(|e| e.0).unwrap_or(right);
                put_key(&mut node, &rk);
                node.resize(node_bytes, 0);
                buf.extend_from_slice(&node);
                next.push((group[0].0, base + (n * node_bytes) as u64));
            }
            self.put(&buf)?;
            if next.len() == 1 {
                return Ok(next[0].1);
            }
            entries = next;
            level += 1;
        }
    }

    /// Writes a group's local heap, symbol table node and B-tree; returns (B-tree, heap) addresses.
    fn group_table(&mut self, members: &[Member], group: &str) -> Result<(u64, u64)> {
        if members.len() > 2 * GROUP_LEAF_K {
            return Err(Hdf5Error::Outside(Error::param(
                "HDF5 writer",
                format!(
                    "group {group} has {} members (at most {})",
                    members.len(),
                    2 * GROUP_LEAF_K
                ),
            )));
        }
        // Local heap: the empty name at offset 0, then each name, 8-byte aligned.
        let mut data = vec![0u8; 8];
        let mut offsets = Vec::with_capacity(members.len());
        for (name, _, _) in members {
            offsets.push(data.len() as u64);
            data.extend_from_slice(name.as_bytes());
            data.push(0);
            data.resize(data.len().div_ceil(8) * 8, 0);
        }
        let heap_at = self.pos;
        let mut heap = Vec::new();
        heap.extend_from_slice(b"HEAP");
        heap.extend_from_slice(&[0, 0, 0, 0]);
        heap.extend_from_slice(&(data.len() as u64).to_le_bytes());
        heap.extend_from_slice(&1u64.to_le_bytes()); // no free block (libhdf5's H5HL_FREE_NULL)
        heap.extend_from_slice(&(heap_at + 32).to_le_bytes());
        heap.extend_from_slice(&data);
        self.put(&heap)?;
        // Symbol table node with 2K entries.
        let snod_at = self.pos;
        let mut snod = Vec::new();
        snod.extend_from_slice(b"SNOD");
        snod.extend_from_slice(&[1, 0]);
        snod.extend_from_slice(&(members.len() as u16).to_le_bytes());
        for ((_, addr, table), &off) in members.iter().zip(&offsets) {
            snod.extend_from_slice(&symbol_entry(off, *addr, *table));
        }
        snod.resize(8 + 2 * GROUP_LEAF_K * 40, 0);
        self.put(&snod)?;
        // Group B-tree: one leaf with one child (the node), keys "" and the last name.
        let btree_at = self.pos;
        let mut node = Vec::new();
        node.extend_from_slice(b"TREE");
        node.push(0);
        node.push(0);
        let n = u16::from(!members.is_empty());
        node.extend_from_slice(&n.to_le_bytes());
        node.extend_from_slice(&UNDEF.to_le_bytes());
        node.extend_from_slice(&UNDEF.to_le_bytes());
        node.extend_from_slice(&0u64.to_le_bytes());
        if n == 1 {
            node.extend_from_slice(&snod_at.to_le_bytes());
            node.extend_from_slice(&offsets.last().copied().unwrap_or(0).to_le_bytes());
        }
        node.resize(24 + 2 * GROUP_INTERNAL_K * 8 + (2 * GROUP_INTERNAL_K + 1) * 8, 0);
        self.put(&node)?;
        Ok((btree_at, heap_at))
    }
}

/// A 40-byte symbol table entry; groups carry their B-tree and heap addresses in the scratch pad.
fn symbol_entry(name_off: u64, addr: u64, table: Option<(u64, u64)>) -> Vec<u8> {
    let mut e = Vec::with_capacity(40);
    e.extend_from_slice(&name_off.to_le_bytes());
    e.extend_from_slice(&addr.to_le_bytes());
    e.extend_from_slice(&u32::from(table.is_some()).to_le_bytes());
    e.extend_from_slice(&0u32.to_le_bytes());
    match table {
        Some((b, h)) => {
            e.extend_from_slice(&b.to_le_bytes());
            e.extend_from_slice(&h.to_le_bytes());
        }
        None => e.extend_from_slice(&[0; 16]),
    }
    e
}

/// A version-1 dataspace message (rank 0 is a scalar).
fn dataspace(dims: &[u64], maxdims: Option<&[u64]>) -> Vec<u8> {
    let mut v = vec![1u8, dims.len() as u8, u8::from(maxdims.is_some()), 0, 0, 0, 0, 0];
    for d in dims {
        v.extend_from_slice(&d.to_le_bytes());
    }
    if let Some(m) = maxdims {
        for d in m {
            v.extend_from_slice(&d.to_le_bytes());
        }
    }
    v
}

/// A datatype message for a little-endian integer.
fn int_type(t: IntType) -> Vec<u8> {
    let mut v = vec![0x10, if t.signed { 0x08 } else { 0 }, 0, 0];
    v.extend_from_slice(&(t.size as u32).to_le_bytes());
    v.extend_from_slice(&0u16.to_le_bytes());
    v.extend_from_slice(&((t.size * 8) as u16).to_le_bytes());
    v
}

/// A datatype message for an IEEE little-endian float64.
fn f64_type() -> Vec<u8> {
    let mut v = vec![0x11, 0x20, 63, 0];
    v.extend_from_slice(&8u32.to_le_bytes());
    v.extend_from_slice(&0u16.to_le_bytes()); // bit offset
    v.extend_from_slice(&64u16.to_le_bytes()); // precision
    v.extend_from_slice(&[52, 11, 0, 52]); // exponent location, size; mantissa location, size
    v.extend_from_slice(&1023u32.to_le_bytes());
    v
}

/// A datatype message for a null-padded fixed-length string of `size` bytes.
fn str_type(size: usize, utf8: bool) -> Vec<u8> {
    let mut v = vec![0x13, 0x01 | if utf8 { 0x10 } else { 0 }, 0, 0];
    v.extend_from_slice(&(size as u32).to_le_bytes());
    v
}

/// A filter pipeline message (version 1).
fn filter_pipeline(encode: &[Encode], esize: usize, chunk_bytes: usize) -> Vec<u8> {
    let mut v = vec![1u8, encode.len() as u8, 0, 0, 0, 0, 0, 0];
    for e in encode {
        let (id, name, cd): (u16, &str, Vec<u32>) = match *e {
            Encode::Shuffle => (SHUFFLE, "shuffle", vec![esize as u32]),
            Encode::Deflate(level) => (DEFLATE, "deflate", vec![level]),
            Encode::Blosc(p) => (
                BLOSC,
                "blosc",
                vec![
                    2,
                    2,
                    esize as u32,
                    chunk_bytes as u32,
                    p.clevel as u32,
                    u32::from(p.shuffle),
                    p.codec.compressor_code(),
                ],
            ),
        };
        let name_len = (name.len() + 1).div_ceil(8) * 8;
        v.extend_from_slice(&id.to_le_bytes());
        v.extend_from_slice(&(name_len as u16).to_le_bytes());
        v.extend_from_slice(&1u16.to_le_bytes()); // optional, as h5py and hdf5plugin mark them
        v.extend_from_slice(&(cd.len() as u16).to_le_bytes());
        let start = v.len();
        v.extend_from_slice(name.as_bytes());
        v.resize(start + name_len, 0);
        for c in &cd {
            v.extend_from_slice(&c.to_le_bytes());
        }
        if cd.len() % 2 == 1 {
            v.extend_from_slice(&[0; 4]);
        }
    }
    v
}

fn pad8(v: &mut Vec<u8>) {
    v.resize(v.len().div_ceil(8) * 8, 0);
}

/// A version-1 attribute message.
fn attribute(name: &str, value: &AttrVal, path: &Path) -> Result<Vec<u8>> {
    let (dtype, space, data): (Vec<u8>, Vec<u8>, Vec<u8>) = match value {
        AttrVal::I64(x) => (
            int_type(IntType { size: 8, signed: true }),
            dataspace(&[], None),
            x.to_le_bytes().to_vec(),
        ),
        AttrVal::U64(x) => (
            int_type(IntType { size: 8, signed: false }),
            dataspace(&[], None),
            x.to_le_bytes().to_vec(),
        ),
        AttrVal::F64(x) => (f64_type(), dataspace(&[], None), x.to_le_bytes().to_vec()),
        AttrVal::Str(s) => {
            let size = s.len().max(1);
            let mut d = s.as_bytes().to_vec();
            d.resize(size, 0);
            (str_type(size, !s.is_ascii()), dataspace(&[], None), d)
        }
        AttrVal::Strs(list) => {
            let size = list.iter().map(|s| s.len()).max().unwrap_or(0).max(1);
            let mut d = Vec::with_capacity(size * list.len());
            for s in list {
                let start = d.len();
                d.extend_from_slice(s.as_bytes());
                d.resize(start + size, 0);
            }
            let utf8 = list.iter().any(|s| !s.is_ascii());
            (str_type(size, utf8), dataspace(&[list.len() as u64], None), d)
        }
    };
    let mut v = vec![1u8, 0];
    v.extend_from_slice(&((name.len() + 1) as u16).to_le_bytes());
    v.extend_from_slice(&(dtype.len() as u16).to_le_bytes());
    v.extend_from_slice(&(space.len() as u16).to_le_bytes());
    v.extend_from_slice(name.as_bytes());
    v.push(0);
    pad8(&mut v);
    v.extend_from_slice(&dtype);
    pad8(&mut v);
    v.extend_from_slice(&space);
    pad8(&mut v);
    v.extend_from_slice(&data);
    if v.len() > 65_000 {
        return Err(Hdf5Error::Outside(Error::param(
            "HDF5 writer",
            format!(
                "{}: attribute '{name}' needs {} bytes (at most 65000)",
                path.display(),
                v.len()
            ),
        )));
    }
    Ok(v)
}

/// A version-1 object header holding `msgs` (type, flags, data).
fn object_header(msgs: &[(u16, u8, Vec<u8>)]) -> Vec<u8> {
    let body: usize = msgs.iter().map(|(_, _, d)| 8 + d.len().div_ceil(8) * 8).sum();
    let mut v = Vec::with_capacity(16 + body);
    v.extend_from_slice(&[1, 0]);
    v.extend_from_slice(&(msgs.len() as u16).to_le_bytes());
    v.extend_from_slice(&1u32.to_le_bytes());
    v.extend_from_slice(&(body as u32).to_le_bytes());
    v.extend_from_slice(&[0; 4]);
    for (t, f, d) in msgs {
        let size = d.len().div_ceil(8) * 8;
        v.extend_from_slice(&t.to_le_bytes());
        v.extend_from_slice(&(size as u16).to_le_bytes());
        v.push(*f);
        v.extend_from_slice(&[0; 3]);
        v.extend_from_slice(d);
        v.resize(v.len() + size - d.len(), 0);
    }
    v
}
