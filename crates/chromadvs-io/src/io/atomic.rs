//! Atomic output files: data is written to a unique temporary file beside the target (see
//! [`super::output`] for the name, the checks made and what happens to links, devices and existing
//! files) and renamed to the final name only on [`AtomicFile::commit`], so a failed or interrupted run
//! never leaves a truncated file under the final name.

use super::output::{Outputs, Replace, Staged};
use crate::error::{Error, Result, ResultExt};
use std::fs::File;
use std::io::{self, BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// Buffer size of the writer, in bytes (1 MiB).
const BUFFER_BYTES: usize = 1 << 20;

/// A file being written under a temporary name, buffered (1 MiB); or, for a FIFO or character device at
/// the output path, written to it directly.
///
/// Dropping it without calling [`AtomicFile::commit`] removes the temporary file.
pub struct AtomicFile {
    shown: PathBuf,
    writer: Option<BufWriter<File>>,
    /// None when writing a FIFO or device directly.
    staged: Option<Staged>,
    outputs: Outputs,
}

impl std::fmt::Debug for AtomicFile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("AtomicFile").field("path", &self.shown).finish()
    }
}

impl AtomicFile {
    /// Checks `path` against `outputs` and creates its temporary file for writing. Errors name `path`.
    pub fn create(path: &Path, outputs: &Outputs) -> Result<AtomicFile> {
        AtomicFile::open(path, outputs, false)
    }

    /// [`AtomicFile::create`] for a writer that seeks back (to patch a header): a FIFO or other stream at
    /// `path` is refused with a message saying why, rather than failing at the end.
    pub fn create_seekable(path: &Path, outputs: &Outputs) -> Result<AtomicFile> {
        AtomicFile::open(path, outputs, true)
    }

    fn open(path: &Path, outputs: &Outputs, seekable: bool) -> Result<AtomicFile> {
        let (resolved, replace) = outputs.plan_file(path)?;
        let (staged, file) = if let Replace::Direct = replace {
            if seekable && is_fifo(&resolved.path) {
                // Checked before opening: opening a FIFO for writing waits for a reader.
                return Err(not_seekable(path));
            }
            let mut file = std::fs::OpenOptions::new().write(true).open(&resolved.path).at(path)?;
            if seekable && file.stream_position().is_err() {
                return Err(not_seekable(path));
            }
            (None, file)
        } else {
            let (staged, file) = Staged::new_file(path, &resolved.path, replace, false)?;
            (Some(staged), file)
        };
        Ok(AtomicFile {
            shown: path.to_path_buf(),
            writer: Some(BufWriter::with_capacity(BUFFER_BYTES, file)),
            staged,
            outputs: outputs.clone(),
        })
    }

    /// The name the file gets on commit, as given.
    pub fn path(&self) -> &Path {
        &self.shown
    }

    /// Flushes the buffer and renames the temporary file to the final name (or stages it, when the run
    /// commits its outputs together). The data is not `fsync`ed. On error the temporary file is removed.
    pub fn commit(mut self) -> Result<()> {
        let writer = self.writer.take().expect("AtomicFile writer present until commit");
        let file = writer
            .into_inner()
            .map_err(|e| Error::io(&self.shown, e.into_error()))?;
        let staged = self.staged.take();
        if let Some(s) = &staged {
            if let Replace::File(perms) = s.replace_ref() {
                // The umask may have cleared bits the replaced file had.
                file.set_permissions(perms.clone()).at(&self.shown)?;
            }
        }
        drop(file);
        match staged {
            Some(s) => self.outputs.finish(s),
            None => Ok(()),
        }
    }

    fn writer(&mut self) -> &mut BufWriter<File> {
        self.writer.as_mut().expect("AtomicFile writer present until commit")
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.writer().write(buf)
    }

    fn write_all(&mut self, buf: &[u8]) -> io::Result<()> {
        self.writer().write_all(buf)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.writer().flush()
    }
}

impl Seek for AtomicFile {
    /// Seeks the temporary file (the buffer is flushed first), e.g. to patch a header's count at the end.
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        self.writer().seek(pos)
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if let Some(writer) = self.writer.take() {
            // Not committed: discard the buffer (ignore write errors); dropping `staged` removes the file.
            let (file, _) = writer.into_parts();
            drop(file);
        }
    }
}

fn not_seekable(path: &Path) -> Error {
    Error::io(
        path,
        io::Error::other(
            "is a pipe or FIFO, and this format goes back to patch its header at the end: write a regular file",
        ),
    )
}

#[cfg(unix)]
fn is_fifo(path: &Path) -> bool {
    use std::os::unix::fs::FileTypeExt;
    std::fs::metadata(path).is_ok_and(|m| m.file_type().is_fifo())
}

#[cfg(not(unix))]
fn is_fifo(_: &Path) -> bool {
    false
}

/// Writes `bytes` to `path` atomically (via a temporary file and a rename). Errors name `path`.
pub fn write_atomic(path: &Path, bytes: &[u8], outputs: &Outputs) -> Result<()> {
    let mut f = AtomicFile::create(path, outputs)?;
    f.write_all(bytes).at(path)?;
    f.commit()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn commit_renames_to_final_name() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.txt");
        let mut f = AtomicFile::create(&path, &Outputs::default()).unwrap();
        f.write_all(b"hello ").unwrap();
        let during = names(dir.path());
        assert_eq!(during.len(), 1);
        assert!(during[0].starts_with(".out.txt.") && during[0].ends_with(".partial"));
        assert!(!path.exists());
        f.write_all(b"world").unwrap();
        f.commit().unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"hello world");
        assert_eq!(names(dir.path()), ["out.txt"]);
    }

    #[test]
    fn drop_without_commit_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.bin");
        {
            let mut f = AtomicFile::create(&path, &Outputs::default()).unwrap();
            f.write_all(&[1u8; 3_000_000]).unwrap();
        }
        assert!(!path.exists());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }

    #[test]
    fn an_existing_file_is_replaced_only_with_overwrite() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.txt");
        std::fs::write(&path, b"old").unwrap();
        let e = write_atomic(&path, b"new", &Outputs::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("a.txt") && e.contains("--overwrite"), "{e}");
        assert_eq!(std::fs::read(&path).unwrap(), b"old");
        write_atomic(&path, b"new", &Outputs::new(true)).unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"new");
    }

    #[cfg(unix)]
    #[test]
    fn permissions_links_and_read_only_files() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let yes = Outputs::new(true);
        // Mode 600 stays 600.
        let private = dir.path().join("private.txt");
        std::fs::write(&private, b"old").unwrap();
        std::fs::set_permissions(&private, std::fs::Permissions::from_mode(0o600)).unwrap();
        write_atomic(&private, b"new", &yes).unwrap();
        let mode = std::fs::metadata(&private).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o600);
        // A symbolic link: the file it names gets the data, the link stays a link.
        let sub = dir.path().join("sub");
        std::fs::create_dir(&sub).unwrap();
        let real = sub.join("real.txt");
        std::fs::write(&real, b"old").unwrap();
        let link = dir.path().join("link.txt");
        std::os::unix::fs::symlink(&real, &link).unwrap();
        write_atomic(&link, b"via link", &yes).unwrap();
        assert!(std::fs::symlink_metadata(&link).unwrap().file_type().is_symlink());
        assert_eq!(std::fs::read(&real).unwrap(), b"via link");
        // A dangling link: its target is created.
        let dangling = dir.path().join("dangling.txt");
        std::os::unix::fs::symlink(sub.join("new.txt"), &dangling).unwrap();
        write_atomic(&dangling, b"made", &Outputs::default()).unwrap();
        assert_eq!(std::fs::read(sub.join("new.txt")).unwrap(), b"made");
        // Read-only: refused even with --overwrite.
        let ro = dir.path().join("ro.txt");
        std::fs::write(&ro, b"keep").unwrap();
        std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o444)).unwrap();
        let e = write_atomic(&ro, b"new", &yes).unwrap_err().to_string();
        assert!(e.contains("read-only"), "{e}");
        assert_eq!(std::fs::read(&ro).unwrap(), b"keep");
        // A folder at a file output's path.
        let e = write_atomic(&sub, b"x", &yes).unwrap_err().to_string();
        assert!(e.contains("is a folder"), "{e}");
    }

    #[cfg(unix)]
    #[test]
    fn a_hard_link_is_replaced_under_the_given_name_only() {
        let dir = tempfile::tempdir().unwrap();
        let a = dir.path().join("a.txt");
        let b = dir.path().join("b.txt");
        std::fs::write(&a, b"shared").unwrap();
        std::fs::hard_link(&a, &b).unwrap();
        write_atomic(&a, b"new", &Outputs::new(true)).unwrap();
        assert_eq!(std::fs::read(&a).unwrap(), b"new");
        assert_eq!(
            std::fs::read(&b).unwrap(),
            b"shared",
            "the other name keeps the old file"
        );
    }

    #[test]
    fn an_input_is_never_an_output() {
        let dir = tempfile::tempdir().unwrap();
        let input = dir.path().join("in.txt");
        std::fs::write(&input, b"data").unwrap();
        let o = Outputs::new(true).protect(&input);
        let e = write_atomic(&input, b"x", &o).unwrap_err().to_string();
        assert!(e.contains("input"), "{e}");
        assert_eq!(std::fs::read(&input).unwrap(), b"data");
    }

    #[test]
    fn create_error_names_path() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("missing_dir").join("x.txt");
        let err = AtomicFile::create(&path, &Outputs::default()).unwrap_err();
        assert!(err.to_string().contains("x.txt"), "{err}");
    }
}
