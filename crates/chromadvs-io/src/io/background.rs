//! A file written on a background thread: the encoder fills a buffer while the previous one is being
//! copied into the file by the kernel, so encoding and the write system calls overlap on two cores.
//!
//! At most [`BUFFERS_IN_FLIGHT`] full buffers wait for the writer thread (memory stays bounded); empty
//! buffers come back to be reused. A write error stops the thread; the next call reports it.

use super::atomic::AtomicFile;
use crate::error::{Error, Result, ResultExt};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{channel, sync_channel, Receiver, SyncSender};
use std::thread::JoinHandle;

/// Full buffers queued for the writer thread at most.
pub const BUFFERS_IN_FLIGHT: usize = 2;

/// An [`AtomicFile`] written by a background thread.
pub struct BackgroundFile {
    path: PathBuf,
    full: Option<SyncSender<Vec<u8>>>,
    empty: Receiver<Vec<u8>>,
    thread: Option<JoinHandle<Result<AtomicFile>>>,
}

impl BackgroundFile {
    /// Starts the writer thread for `file`.
    pub fn new(mut file: AtomicFile) -> Result<BackgroundFile> {
        let path = file.path().to_path_buf();
        let (full_tx, full_rx) = sync_channel::<Vec<u8>>(BUFFERS_IN_FLIGHT);
        let (empty_tx, empty_rx) = channel::<Vec<u8>>();
        let thread_path = path.clone();
        let thread = std::thread::Builder::new()
            .name("chromadvs-writer".into())
            .spawn(move || {
                for mut buf in full_rx {
                    file.write_all(&buf).at(&thread_path)?;
                    buf.clear();
                    // The other side may be gone (finishing); then the buffer is simply dropped.
                    let _ = empty_tx.send(buf);
                }
                Ok(file)
            })
            .at(&path)?;
        Ok(BackgroundFile {
            path,
            full: Some(full_tx),
            empty: empty_rx,
            thread: Some(thread),
        })
    }

    /// The final name of the file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Hands the bytes of `buf` to the writer thread and leaves `buf` an empty buffer (a recycled one
    /// when available) of at least the same capacity.
    pub fn write(&mut self, buf: &mut Vec<u8>) -> Result<()> {
        if buf.is_empty() {
            return Ok(());
        }
        let capacity = buf.capacity();
        let mut next = self.empty.try_recv().unwrap_or_default();
        next.reserve(capacity);
        let full = std::mem::replace(buf, next);
        let sent = self.full.as_ref().map(|tx| tx.send(full).is_ok()).unwrap_or(false);
        if !sent {
            // The thread stopped on an error: report it.
            return Err(self
                .join()
                .err()
                .unwrap_or_else(|| Error::io(&self.path, std::io::Error::other("the writer thread stopped"))));
        }
        Ok(())
    }

    /// Waits for every queued buffer to be written and returns the file, to be committed.
    pub fn finish(mut self) -> Result<AtomicFile> {
        self.join()
    }

    fn join(&mut self) -> Result<AtomicFile> {
        self.full = None; // closes the queue: the thread ends after the last buffer
        match self.thread.take() {
            Some(t) => match t.join() {
                Ok(r) => r,
                Err(panic) => std::panic::resume_unwind(panic),
            },
            None => Err(Error::io(
                &self.path,
                std::io::Error::other("the writer thread stopped"),
            )),
        }
    }
}

impl Drop for BackgroundFile {
    fn drop(&mut self) {
        // Not finished (an error elsewhere): stop the thread; the file it returns is dropped
        // uncommitted, which removes the partial file.
        self.full = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_every_buffer_in_order() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.bin");
        let mut f =
            BackgroundFile::new(AtomicFile::create(&path, &crate::io::output::Outputs::default()).unwrap()).unwrap();
        let mut want = Vec::new();
        let mut buf = Vec::new();
        for k in 0..100u32 {
            buf.extend((0..1000 + k).map(|i| (i ^ k) as u8));
            want.extend_from_slice(&buf);
            f.write(&mut buf).unwrap();
            assert!(buf.is_empty());
        }
        f.write(&mut buf).unwrap(); // empty: nothing
        assert!(!path.exists(), "no file under the final name before commit");
        f.finish().unwrap().commit().unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), want);
    }

    #[test]
    fn dropped_without_finishing_leaves_no_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.bin");
        let mut f =
            BackgroundFile::new(AtomicFile::create(&path, &crate::io::output::Outputs::default()).unwrap()).unwrap();
        let mut buf = vec![1u8; 10_000];
        f.write(&mut buf).unwrap();
        drop(f);
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }
}
