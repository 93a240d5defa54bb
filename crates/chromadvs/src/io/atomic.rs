//! Atomic output files: data is written to `<final>.partial` in the same directory and renamed to
//! the final name only on [`AtomicFile::commit`], so a failed or interrupted run never leaves a
//! truncated file under the final name.

use std::fs::File;
use std::io::{self, BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// Buffer size of the writer, in bytes (1 MiB).
const BUFFER_BYTES: usize = 1 << 20;

/// A file being written under a temporary name (`<final>.partial`), buffered (1 MiB).
///
/// Dropping it without calling [`AtomicFile::commit`] removes the partial file.
#[derive(Debug)]
pub struct AtomicFile {
    final_path: PathBuf,
    partial_path: PathBuf,
    writer: Option<BufWriter<File>>,
}

/// The temporary name used while `path` is being written: the same path with `.partial` appended.
pub fn partial_path(path: &Path) -> PathBuf {
    let mut s = path.as_os_str().to_os_string();
    s.push(".partial");
    PathBuf::from(s)
}

impl AtomicFile {
    /// Creates (or truncates) `<path>.partial` for writing. Errors name `path`.
    pub fn create(path: &Path) -> Result<AtomicFile> {
        let partial_path = partial_path(path);
        let file = File::create(&partial_path).map_err(|e| Error::io(path, e))?;
        Ok(AtomicFile {
            final_path: path.to_path_buf(),
            partial_path,
            writer: Some(BufWriter::with_capacity(BUFFER_BYTES, file)),
        })
    }

    /// The final name the file gets on commit.
    pub fn path(&self) -> &Path {
        &self.final_path
    }

    /// Flushes the buffer and renames the partial file to the final name (replacing any file
    /// there). The data is not `fsync`ed. On error the partial file is removed.
    pub fn commit(mut self) -> Result<()> {
        let writer = self.writer.take().expect("AtomicFile writer present until commit");
        let result = writer.into_inner().map_err(|e| e.into_error()).and_then(|file| {
            drop(file);
            std::fs::rename(&self.partial_path, &self.final_path)
        });
        if let Err(e) = result {
            let _ = std::fs::remove_file(&self.partial_path);
            return Err(Error::io(&self.final_path, e));
        }
        Ok(())
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.writer
            .as_mut()
            .expect("AtomicFile writer present until commit")
            .write(buf)
    }

    fn write_all(&mut self, buf: &[u8]) -> io::Result<()> {
        self.writer
            .as_mut()
            .expect("AtomicFile writer present until commit")
            .write_all(buf)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.writer
            .as_mut()
            .expect("AtomicFile writer present until commit")
            .flush()
    }
}

impl Seek for AtomicFile {
    /// Seeks the partial file (the buffer is flushed first), e.g. to patch a header's count at the end.
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        self.writer
            .as_mut()
            .expect("AtomicFile writer present until commit")
            .seek(pos)
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if let Some(writer) = self.writer.take() {
            // Not committed: discard the buffer (ignore write errors) and remove the partial file.
            let (file, _) = writer.into_parts();
            drop(file);
            let _ = std::fs::remove_file(&self.partial_path);
        }
    }
}

/// Writes `bytes` to `path` atomically (via `<path>.partial` and a rename). Errors name `path`.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let mut f = AtomicFile::create(path)?;
    f.write_all(bytes).map_err(|e| Error::io(path, e))?;
    f.commit()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn commit_renames_to_final_name() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.txt");
        let mut f = AtomicFile::create(&path).unwrap();
        f.write_all(b"hello ").unwrap();
        assert!(partial_path(&path).exists());
        assert!(!path.exists());
        f.write_all(b"world").unwrap();
        f.commit().unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"hello world");
        assert!(!partial_path(&path).exists());
    }

    #[test]
    fn drop_without_commit_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.bin");
        {
            let mut f = AtomicFile::create(&path).unwrap();
            f.write_all(&[1u8; 3_000_000]).unwrap();
        }
        assert!(!path.exists());
        assert!(!partial_path(&path).exists());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }

    #[test]
    fn commit_replaces_existing_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.txt");
        std::fs::write(&path, b"old").unwrap();
        write_atomic(&path, b"new").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"new");
    }

    #[test]
    fn create_error_names_path() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("missing_dir").join("x.txt");
        let err = AtomicFile::create(&path).unwrap_err();
        assert!(err.to_string().contains("x.txt"), "{err}");
    }
}
