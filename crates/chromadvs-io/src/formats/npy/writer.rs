//! Writing: [`NpySink`] writes tonic's dtype to an `.npy` file, header first with room for the largest
//! shape, patched with the real count at finish; [`NpzSink`] spools the records to a scratch file and
//! builds the zip at finish, events and metadata arrays, stored or deflated.

use super::dtype::{EVENT_DESCR, RECORD};
use super::header::npy_header;
use super::npz::NPZ_EVENTS;
use crate::error::{Error, Result, ResultExt};
use crate::event::EventBatch;
use crate::formats::{Compression, EventSink, Format, SinkOptions, StreamInfo};
use crate::io::atomic::AtomicFile;
use crate::io::output::ScratchFile;
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// Events encoded per write (13 × 2^17 bytes is more than the file buffer, so writes bypass it).
const WRITE_EVENTS: usize = 1 << 17;

/// A whole small `.npy` file.
pub(super) fn npy_bytes(descr: &str, shape: &str, data: &[u8]) -> Vec<u8> {
    let mut v = npy_header(&format!("'{descr}'"), shape, 0);
    v.extend_from_slice(data);
    v
}

/// A 0-d unicode string array.
fn npy_string(s: &str) -> Vec<u8> {
    let n = s.chars().count().max(1);
    let mut data: Vec<u8> = s.chars().flat_map(|c| (c as u32).to_le_bytes()).collect();
    data.resize(4 * n, 0);
    npy_bytes(&format!("<U{n}"), "()", &data)
}

/// Appends events as tonic records (x i16, y i16, t i64, p bool, little-endian, packed) to `buf`.
fn encode(batch: &EventBatch, range: std::ops::Range<usize>, buf: &mut Vec<u8>) {
    let start = buf.len();
    buf.resize(start + range.len() * RECORD, 0);
    let (t, x, y, p) = (
        &batch.t[range.clone()],
        &batch.x[range.clone()],
        &batch.y[range.clone()],
        &batch.p[range],
    );
    for (i, rec) in buf[start..].chunks_exact_mut(RECORD).enumerate() {
        rec[0..2].copy_from_slice(&x[i].to_le_bytes());
        rec[2..4].copy_from_slice(&y[i].to_le_bytes());
        rec[4..12].copy_from_slice(&t[i].to_le_bytes());
        rec[12] = p[i] as u8;
    }
}

/// Checks that tonic's int16 x and y can hold the batch.
fn check_int16(batch: &EventBatch, path: &Path) -> Result<()> {
    let mx = batch.x.iter().copied().max().unwrap_or(0);
    let my = batch.y.iter().copied().max().unwrap_or(0);
    if mx > i16::MAX as u16 || my > i16::MAX as u16 {
        return Err(Error::param(
            "event",
            format!(
                "{}: x = {mx} or y = {my} does not fit the int16 x and y of the .npy event dtype",
                path.display()
            ),
        ));
    }
    Ok(())
}

fn check_size(path: &Path, info: &StreamInfo) -> Result<()> {
    if info.width > 32_768 || info.height > 32_768 {
        return Err(Error::param(
            "sensor size",
            format!(
                "{}: {}x{} is too large for the .npy event dtype (int16 x and y hold at most 32768)",
                path.display(),
                info.width,
                info.height
            ),
        ));
    }
    Ok(())
}

/// Writes events as an `.npy` structured array.
pub struct NpySink {
    pub(super) file: AtomicFile,
    pub(super) path: PathBuf,
    pub(super) buf: Vec<u8>,
    pub(super) count: u64,
    pub(super) header_len: usize,
}

/// Creates an `.npy` writer for `path` (through a temporary file).
pub fn create_npy(path: &Path, info: &StreamInfo, opts: &SinkOptions) -> Result<Box<dyn EventSink>> {
    match opts.compression.unwrap_or(Compression::None) {
        Compression::None => {}
        c @ (Compression::Lz4
        | Compression::Zstd
        | Compression::Gzip
        | Compression::BloscZstd
        | Compression::BloscLz4
        | Compression::Deflate
        | Compression::Bz2) => return Err(c.refused(Format::Npy)),
    }
    check_size(path, info)?;
    // Room for the largest count, patched at finish.
    let header_len = npy_header(EVENT_DESCR, &format!("({},)", u64::MAX), 0).len();
    let mut file = AtomicFile::create_seekable(path, &opts.outputs)?;
    file.write_all(&npy_header(EVENT_DESCR, "(0,)", header_len)).at(path)?;
    Ok(Box::new(NpySink {
        file,
        path: path.to_path_buf(),
        buf: Vec::with_capacity(WRITE_EVENTS * RECORD),
        count: 0,
        header_len,
    }))
}

impl EventSink for NpySink {
    fn write_batch(&mut self, batch: &EventBatch) -> Result<()> {
        check_int16(batch, &self.path)?;
        let mut i = 0;
        while i < batch.len() {
            let n = (batch.len() - i).min(WRITE_EVENTS);
            self.buf.clear();
            encode(batch, i..i + n, &mut self.buf);
            self.file.write_all(&self.buf).at(&self.path)?;
            i += n;
        }
        self.count += batch.len() as u64;
        Ok(())
    }

    fn finish(mut self: Box<Self>) -> Result<()> {
        let header = npy_header(EVENT_DESCR, &format!("({},)", self.count), self.header_len);
        let io = |e| Error::io(&self.path, e);
        self.file.seek(SeekFrom::Start(0)).map_err(io)?;
        self.file.write_all(&header).map_err(io)?;
        self.file.commit()
    }
}

/// The spooled event records: a scratch file beside the output (removed when dropped, whatever
/// happened, and on a signal).
struct Spool {
    path: PathBuf,
    file: Option<BufWriter<File>>,
    _scratch: ScratchFile,
}

/// Writes events and metadata as an `.npz` archive.
pub struct NpzSink {
    pub(super) out: Option<AtomicFile>,
    pub(super) path: PathBuf,
    spool: Spool,
    pub(super) info: StreamInfo,
    pub(super) deflate: bool,
    pub(super) buf: Vec<u8>,
    pub(super) count: u64,
}

/// Creates an `.npz` writer for `path` (through a temporary file, with the events spooled next to it).
/// `opts.compression`: `none` (default, stored like `numpy.savez`) or `deflate` (like
/// `numpy.savez_compressed`).
pub fn create_npz(path: &Path, info: &StreamInfo, opts: &SinkOptions) -> Result<Box<dyn EventSink>> {
    let deflate = match opts.compression.unwrap_or(Compression::None) {
        Compression::None => false,
        Compression::Deflate => true,
        c @ (Compression::Lz4
        | Compression::Zstd
        | Compression::Gzip
        | Compression::BloscZstd
        | Compression::BloscLz4
        | Compression::Bz2) => return Err(c.refused(Format::Npz)),
    };
    check_size(path, info)?;
    let out = AtomicFile::create_seekable(path, &opts.outputs)?;
    // Read back at finish, so opened for both.
    let scratch = ScratchFile::create(path)?;
    let file = scratch.file.try_clone().at(scratch.path())?;
    Ok(Box::new(NpzSink {
        out: Some(out),
        path: path.to_path_buf(),
        spool: Spool {
            path: scratch.path().to_path_buf(),
            file: Some(BufWriter::with_capacity(1 << 20, file)),
            _scratch: scratch,
        },
        info: info.clone(),
        deflate,
        buf: Vec::with_capacity(WRITE_EVENTS * RECORD),
        count: 0,
    }))
}

impl EventSink for NpzSink {
    fn write_batch(&mut self, batch: &EventBatch) -> Result<()> {
        check_int16(batch, &self.path)?;
        let f = self.spool.file.as_mut().expect("spool open until finish");
        let mut i = 0;
        while i < batch.len() {
            let n = (batch.len() - i).min(WRITE_EVENTS);
            self.buf.clear();
            encode(batch, i..i + n, &mut self.buf);
            f.write_all(&self.buf).at(&self.spool.path)?;
            i += n;
        }
        self.count += batch.len() as u64;
        Ok(())
    }

    fn finish(mut self: Box<Self>) -> Result<()> {
        let spool_path = self.spool.path.clone();
        let sio = |e| Error::io(&spool_path, e);
        let mut spool = self
            .spool
            .file
            .take()
            .expect("spool open until finish")
            .into_inner()
            .map_err(|e| e.into_error())
            .map_err(sio)?;
        spool.seek(SeekFrom::Start(0)).map_err(sio)?;
        let path = self.path.clone();
        let zerr = |e: zip::result::ZipError| match e {
            zip::result::ZipError::Io(e) => Error::io(&path, e),
            other => Error::io(&path, std::io::Error::other(other.to_string())),
        };
        let header = npy_header(EVENT_DESCR, &format!("({},)", self.count), 0);
        let size = header.len() as u64 + self.count * RECORD as u64;
        let method = if self.deflate {
            zip::CompressionMethod::Deflated
        } else {
            zip::CompressionMethod::Stored
        };
        let opts = zip::write::SimpleFileOptions::default()
            .compression_method(method)
            .large_file(size >= 0xFFFF_FFFF);
        let mut z = zip::ZipWriter::new(self.out.take().expect("output open until finish"));
        z.start_file(NPZ_EVENTS, opts).map_err(zerr)?;
        z.write_all(&header).at(&path)?;
        std::io::copy(&mut std::io::BufReader::with_capacity(1 << 20, spool), &mut z).at(&path)?;
        let i = &self.info;
        let size_data: Vec<u8> = [i.width as i64, i.height as i64]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let n = i
            .params
            .iter()
            .flat_map(|(k, v)| [k, v])
            .map(|s| s.chars().count())
            .max()
            .unwrap_or(1)
            .max(1);
        let mut pdata = Vec::new();
        for s in i.params.iter().flat_map(|(k, v)| [k, v]) {
            let start = pdata.len();
            pdata.extend(s.chars().flat_map(|c| (c as u32).to_le_bytes()));
            pdata.resize(start + 4 * n, 0);
        }
        let members: Vec<(&str, Vec<u8>)> = vec![
            ("sensor_size.npy", npy_bytes("<i8", "(2,)", &size_data)),
            ("cfa.npy", npy_string(&i.cfa.to_string())),
            ("sensor_name.npy", npy_string(&i.sensor_name)),
            ("tool.npy", npy_string(&i.tool)),
            ("theta_on.npy", npy_bytes("<f8", "()", &i.theta_on.to_le_bytes())),
            ("theta_off.npy", npy_bytes("<f8", "()", &i.theta_off.to_le_bytes())),
            (
                "params.npy",
                npy_bytes(&format!("<U{n}"), &format!("({}, 2)", i.params.len()), &pdata),
            ),
        ];
        let small = zip::write::SimpleFileOptions::default().compression_method(method);
        for (name, bytes) in members {
            z.start_file(name, small).map_err(zerr)?;
            z.write_all(&bytes).at(&path)?;
        }
        let out = z.finish().map_err(zerr)?;
        out.commit()
    }
}
