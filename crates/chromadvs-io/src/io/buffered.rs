//! The buffered writer every streaming sink writes through: the encoder appends bytes to [`SinkFile::buf`],
//! and the bytes go to the [`AtomicFile`] once [`WRITE_CHUNK`] have gathered, with the I/O error naming
//! the output. [`SinkFile::finish`] writes what is left and commits the file.
//!
//! Encoders write into a plain `Vec<u8>` (no `Write` call per record), which is what makes the sinks fast;
//! this type only holds the part each sink used to repeat: the buffer, the flush at 1 MiB, the error
//! context and the commit.

use super::atomic::AtomicFile;
use super::output::Outputs;
use crate::error::{Result, ResultExt};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Sinks hand their file at least this many bytes at a time (1 MiB, the [`AtomicFile`] buffer size), so
/// the file's own buffer is bypassed rather than filled a record at a time.
pub const WRITE_CHUNK: usize = 1 << 20;

/// An [`AtomicFile`] with the byte buffer its sink encodes into.
#[derive(Debug)]
pub struct SinkFile {
    file: AtomicFile,
    path: PathBuf,
    /// Bytes encoded and not yet handed to the file. Encoders append to it directly.
    pub buf: Vec<u8>,
}

impl SinkFile {
    /// Creates `path` (through a temporary file, see [`AtomicFile::create`]) with a buffer of
    /// `capacity` bytes; a sink whose largest write after a flush check is `k` bytes passes
    /// `WRITE_CHUNK + k` so the buffer never grows.
    pub fn create(path: &Path, outputs: &Outputs, capacity: usize) -> Result<SinkFile> {
        Ok(SinkFile {
            file: AtomicFile::create(path, outputs)?,
            path: path.to_path_buf(),
            buf: Vec::with_capacity(capacity),
        })
    }

    /// The output's name, as given (for messages).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Hands the buffer to the file once it holds at least [`WRITE_CHUNK`] bytes.
    #[inline]
    pub fn flush_if_full(&mut self) -> Result<()> {
        if self.buf.len() >= WRITE_CHUNK {
            self.flush()?;
        }
        Ok(())
    }

    /// Hands the buffer to the file now and empties it. Errors name the output.
    pub fn flush(&mut self) -> Result<()> {
        self.file.write_all(&self.buf).at(&self.path)?;
        self.buf.clear();
        Ok(())
    }

    /// Writes what is left in the buffer and commits the file ([`AtomicFile::commit`]).
    pub fn finish(mut self) -> Result<()> {
        self.flush()?;
        self.file.commit()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_every_byte_in_order_and_only_on_commit() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.bin");
        let mut f = SinkFile::create(&path, &Outputs::default(), WRITE_CHUNK).unwrap();
        let mut want = Vec::new();
        // 3.5 MiB in uneven pieces, so flushes fall inside and between pieces.
        for k in 0..700u32 {
            let piece: Vec<u8> = (0..5243 + k % 7).map(|i| (i ^ k) as u8).collect();
            f.buf.extend_from_slice(&piece);
            want.extend_from_slice(&piece);
            f.flush_if_full().unwrap();
            assert!(f.buf.len() < WRITE_CHUNK, "flushed once a chunk gathered");
        }
        assert!(!path.exists(), "nothing under the final name before finish");
        f.finish().unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), want);
    }

    #[test]
    fn dropped_without_finishing_leaves_no_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.bin");
        let mut f = SinkFile::create(&path, &Outputs::default(), 16).unwrap();
        f.buf.resize(3 * WRITE_CHUNK, 7);
        f.flush_if_full().unwrap();
        drop(f);
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }
}
