//! The zip reader for `.npz`: the central directory (zip64 included) read and bounded, a member's
//! local header located, and a member streamed, stored or deflated, with its inflated size bounded by
//! the header values and its CRC checked at the end ([`Member`], a [`Fill`] for the `.npy` reader).

use super::header::Fill;
use crate::bytes::{le_u16, le_u32, le_u64};
use crate::error::{Error, ErrorKind, Result, ResultExt};
use crate::formats::ReadSeek;
use crate::limits::Limits;
use std::io::{Read, SeekFrom};
use std::path::{Path, PathBuf};

/// Largest zip central directory accepted, bytes.
const MAX_CENTRAL_DIR: u64 = 1 << 24;
/// Deflate cannot expand more than about 1032:1; a member claiming more is lying.
const MAX_DEFLATE_RATIO: u64 = 1040;

/// One member of a zip archive, from its central directory entry.
#[derive(Clone, Debug)]
pub(super) struct ZipEntry {
    pub(super) name: String,
    pub(super) method: u16,
    pub(super) crc: u32,
    pub(super) compressed: u64,
    pub(super) size: u64,
    pub(super) local_offset: u64,
    /// Offset of its data, once the local header has been read.
    pub(super) data_offset: u64,
}

fn read_at(r: &mut dyn ReadSeek, path: &Path, off: u64, buf: &mut [u8], what: &str) -> Result<()> {
    r.seek(SeekFrom::Start(off)).at(path)?;
    r.read_exact(buf).map_err(|e| match e.kind() {
        std::io::ErrorKind::UnexpectedEof => {
            Error::truncated(path, format!("byte {off}"), format!("file ends inside {what}"))
        }
        _ => Error::io(path, e),
    })
}

/// Reads the central directory of the zip archive in `r` (`len` bytes).
pub(super) fn zip_entries(r: &mut dyn ReadSeek, path: &Path, len: u64, limits: &Limits) -> Result<Vec<ZipEntry>> {
    let bad = |off: u64, p: String| Error::format(path, format!("byte {off}"), p);
    // The end-of-central-directory record: 22 bytes plus a comment of up to 65535 at the end.
    if len < 22 {
        return Err(
            bad(0, format!("{len} bytes is too short for a zip archive (.npz)")).with_kind(ErrorKind::Truncated)
        );
    }
    let tail_len = len.min(22 + 65_535);
    let tail_start = len - tail_len;
    let mut tail = vec![0u8; tail_len as usize];
    read_at(r, path, tail_start, &mut tail, "the zip directory")?;
    let eocd = (0..=tail.len() - 22)
        .rev()
        .find(|&i| &tail[i..i + 4] == b"PK\x05\x06" && i + 22 + le_u16(&tail, i + 20) as usize <= tail.len())
        .ok_or_else(|| {
            bad(
                tail_start,
                "no zip end-of-central-directory record (not an .npz, or truncated)".into(),
            )
        })?;
    let e = &tail[eocd..eocd + 22];
    let eocd_off = tail_start + eocd as u64;
    let (mut entries, mut cd_size, mut cd_off) = (le_u16(e, 10) as u64, le_u32(e, 12) as u64, le_u32(e, 16) as u64);
    if le_u16(e, 4) != 0 || le_u16(e, 6) != 0 {
        return Err(bad(eocd_off, "multi-disk zip archives are not supported".into()).with_kind(ErrorKind::Unsupported));
    }
    if entries == 0xFFFF || cd_size == 0xFFFF_FFFF || cd_off == 0xFFFF_FFFF {
        // Zip64: a locator just before the record points at the zip64 end-of-central-directory record.
        if eocd_off < 20 {
            return Err(bad(eocd_off, "zip64 archive without a zip64 locator".into()));
        }
        let mut loc = [0u8; 20];
        read_at(r, path, eocd_off - 20, &mut loc, "the zip64 locator")?;
        if &loc[..4] != b"PK\x06\x07" {
            return Err(bad(eocd_off - 20, "zip64 archive without a zip64 locator".into()));
        }
        let z_off = le_u64(&loc, 8);
        if z_off.checked_add(56).is_none_or(|end| end > eocd_off) {
            return Err(bad(
                eocd_off - 12,
                format!("zip64 record offset {z_off} lies outside the file"),
            ));
        }
        let mut z = [0u8; 56];
        read_at(r, path, z_off, &mut z, "the zip64 record")?;
        if &z[..4] != b"PK\x06\x06" {
            return Err(bad(z_off, "bad zip64 end-of-central-directory signature".into()));
        }
        entries = le_u64(&z, 32);
        cd_size = le_u64(&z, 40);
        cd_off = le_u64(&z, 48);
    }
    if cd_size > MAX_CENTRAL_DIR || cd_off.checked_add(cd_size).is_none_or(|end| end > eocd_off) {
        return Err(bad(
            eocd_off,
            format!("central directory of {cd_size} bytes at {cd_off} does not fit in the file"),
        ));
    }
    if entries > cd_size / 46 {
        return Err(bad(
            eocd_off,
            format!("{entries} members cannot fit in a {cd_size}-byte central directory"),
        ));
    }
    let _held = limits.hold(
        cd_size,
        format!(
            "{}: byte {cd_off}: a central directory of {cd_size} bytes",
            path.display()
        ),
    )?;
    let mut cd = vec![0u8; cd_size as usize];
    read_at(r, path, cd_off, &mut cd, "the central directory")?;
    let mut out = Vec::with_capacity(entries as usize);
    let mut i = 0usize;
    for _ in 0..entries {
        let here = cd_off + i as u64;
        if i + 46 > cd.len() || &cd[i..i + 4] != b"PK\x01\x02" {
            return Err(bad(here, "bad central directory entry".into()));
        }
        let c = &cd[i..];
        let flags = le_u16(c, 8);
        let method = le_u16(c, 10);
        let crc = le_u32(c, 16);
        let (mut compressed, mut size) = (le_u32(c, 20) as u64, le_u32(c, 24) as u64);
        let (nlen, xlen, clen) = (le_u16(c, 28) as usize, le_u16(c, 30) as usize, le_u16(c, 32) as usize);
        let mut local_offset = le_u32(c, 42) as u64;
        if 46 + nlen + xlen + clen > c.len() {
            return Err(bad(here, "central directory entry runs past the directory".into()));
        }
        let name = String::from_utf8_lossy(&c[46..46 + nlen]).into_owned();
        // Zip64 extra field: the 64-bit values of the fields that hold 0xFFFFFFFF, in this order.
        let mut x = &c[46 + nlen..46 + nlen + xlen];
        while x.len() >= 4 {
            let (id, n) = (le_u16(x, 0), le_u16(x, 2) as usize);
            if 4 + n > x.len() {
                return Err(bad(here, format!("member '{name}': extra field runs past its entry")));
            }
            if id == 1 {
                let mut v = &x[4..4 + n];
                for field in [&mut size, &mut compressed, &mut local_offset] {
                    if *field == 0xFFFF_FFFF {
                        if v.len() < 8 {
                            return Err(bad(here, format!("member '{name}': zip64 field too short")));
                        }
                        *field = le_u64(v, 0);
                        v = &v[8..];
                    }
                }
            }
            x = &x[4 + n..];
        }
        if flags & 1 != 0 {
            return Err(bad(here, format!("member '{name}' is encrypted")));
        }
        out.push(ZipEntry {
            name,
            method,
            crc,
            compressed,
            size,
            local_offset,
            data_offset: 0,
        });
        i += 46 + nlen + xlen + clen;
    }
    Ok(out)
}

/// Finds where `e`'s data starts (after its local header) and checks its sizes against the file.
pub(super) fn locate(r: &mut dyn ReadSeek, path: &Path, len: u64, e: &mut ZipEntry) -> Result<()> {
    let bad = |off: u64, p: String| Error::format(path, format!("byte {off}"), p);
    if e.local_offset.checked_add(30).is_none_or(|end| end > len) {
        return Err(bad(
            e.local_offset,
            format!("member '{}' starts past the end of the file", e.name),
        )
        .with_kind(ErrorKind::Truncated));
    }
    let mut h = [0u8; 30];
    read_at(r, path, e.local_offset, &mut h, "a zip local header")?;
    if &h[..4] != b"PK\x03\x04" {
        return Err(bad(
            e.local_offset,
            format!("member '{}': bad local header signature", e.name),
        ));
    }
    let data = e.local_offset + 30 + le_u16(&h, 26) as u64 + le_u16(&h, 28) as u64;
    if data.checked_add(e.compressed).is_none_or(|end| end > len) {
        return Err(bad(
            e.local_offset,
            format!(
                "member '{}': {} bytes of data at byte {data} run past the end of the {len}-byte file",
                e.name, e.compressed
            ),
        )
        .with_kind(ErrorKind::Truncated));
    }
    match e.method {
        0 if e.compressed != e.size => {
            return Err(bad(
                e.local_offset,
                format!(
                    "stored member '{}' has {} bytes but says it holds {}",
                    e.name, e.compressed, e.size
                ),
            ))
        }
        0 => {}
        8 if e.size > e.compressed.saturating_mul(MAX_DEFLATE_RATIO).saturating_add(1024) => {
            return Err(bad(
                e.local_offset,
                format!(
                    "member '{}' claims {} bytes from {} deflated bytes, more than deflate can give",
                    e.name, e.size, e.compressed
                ),
            ))
        }
        8 => {}
        m => {
            return Err(bad(
                e.local_offset,
                format!(
                    "member '{}' uses compression method {m}; only stored and deflate are supported",
                    e.name
                ),
            ))
        }
    }
    e.data_offset = data;
    Ok(())
}

/// Reads one zip member's data in order, inflating if needed, never giving more than its declared size.
enum MemberStream {
    Stored(std::io::Take<Box<dyn ReadSeek>>),
    Deflated(flate2::read::DeflateDecoder<std::io::Take<Box<dyn ReadSeek>>>),
}

impl MemberStream {
    pub(super) fn open(mut r: Box<dyn ReadSeek>, e: &ZipEntry, path: &Path) -> Result<MemberStream> {
        r.seek(SeekFrom::Start(e.data_offset))
            .map_err(|err| Error::io(path, err))?;
        let t = r.take(e.compressed);
        Ok(if e.method == 8 {
            MemberStream::Deflated(flate2::read::DeflateDecoder::new(t))
        } else {
            MemberStream::Stored(t)
        })
    }

    pub(super) fn into_inner(self) -> Box<dyn ReadSeek> {
        match self {
            MemberStream::Stored(t) => t.into_inner(),
            MemberStream::Deflated(d) => d.into_inner().into_inner(),
        }
    }

    pub(super) fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        match self {
            MemberStream::Stored(t) => t.read(buf),
            MemberStream::Deflated(d) => d.read(buf),
        }
    }
}

/// A zip member as a `Read`: exactly its declared size, CRC checked at the end.
pub(super) struct Member {
    stream: Option<MemberStream>,
    pub(super) entry: ZipEntry,
    path: PathBuf,
    done: u64,
    crc: crc32fast::Hasher,
}

impl Member {
    pub(super) fn open(r: Box<dyn ReadSeek>, entry: ZipEntry, path: &Path) -> Result<Member> {
        Ok(Member {
            stream: Some(MemberStream::open(r, &entry, path)?),
            entry,
            path: path.to_path_buf(),
            done: 0,
            crc: crc32fast::Hasher::new(),
        })
    }

    /// Back to the member's first byte.
    pub(super) fn rewind(&mut self) -> Result<()> {
        let r = self.stream.take().expect("member stream present").into_inner();
        self.stream = Some(MemberStream::open(r, &self.entry, &self.path)?);
        self.done = 0;
        self.crc = crc32fast::Hasher::new();
        Ok(())
    }

    pub(super) fn into_inner(mut self) -> Box<dyn ReadSeek> {
        self.stream.take().expect("member stream present").into_inner()
    }

    pub(super) fn error(&self, problem: String) -> Error {
        Error::format(&self.path, format!("{} byte {}", self.entry.name, self.done), problem)
    }

    /// Fills `buf` from the member; errors if it ends early, and, on reaching its declared end, if it
    /// inflates to more or its CRC differs.
    pub(super) fn fill(&mut self, buf: &mut [u8]) -> Result<()> {
        if self.done + buf.len() as u64 > self.entry.size {
            return Err(self.error(format!("reading past the member's {} bytes", self.entry.size)));
        }
        if buf.is_empty() {
            return Ok(());
        }
        let mut k = 0;
        while k < buf.len() {
            let n = match self.stream.as_mut().expect("member stream present").read(&mut buf[k..]) {
                Ok(n) => n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::InvalidData | std::io::ErrorKind::InvalidInput
                    ) =>
                {
                    return Err(self.error(format!("corrupt deflate data: {e}")))
                }
                Err(e) => return Err(Error::io(&self.path, e)),
            };
            if n == 0 {
                return Err(self.error(format!(
                    "member ends after {} of the {} bytes its header gives (truncated or corrupt)",
                    self.done, self.entry.size
                )));
            }
            self.crc.update(&buf[k..k + n]);
            k += n;
            self.done += n as u64;
        }
        if self.done == self.entry.size {
            self.finish()?;
        }
        Ok(())
    }

    pub(super) fn finish(&mut self) -> Result<()> {
        if self.entry.method == 8 {
            let mut one = [0u8; 1];
            let more = self
                .stream
                .as_mut()
                .expect("member stream present")
                .read(&mut one)
                .map_err(|e| self.error(format!("corrupt deflate data: {e}")))?;
            if more > 0 {
                return Err(self.error(format!(
                    "member inflates to more than the {} bytes its header gives",
                    self.entry.size
                )));
            }
        }
        let crc = std::mem::take(&mut self.crc).finalize();
        if crc != self.entry.crc {
            return Err(self.error(format!(
                "CRC-32 {crc:08x} differs from the {:08x} the archive records (corrupt member)",
                self.entry.crc
            )));
        }
        Ok(())
    }
}

impl Fill for Member {
    fn fill_at(&mut self, buf: &mut [u8], _off: u64) -> Result<()> {
        // The member counts its own offset.
        self.fill(buf)
    }
}
