//! The temporary folder the format benchmarks write to: in memory (`/dev/shm`) where there is one, so a
//! benchmark measures encoding and decoding, not the disk (on ext4 a file replaced by rename also starts
//! its write-back, which would dominate). Shared by `#[path]` include.

#![allow(dead_code)]

use std::path::Path;

/// A fresh temporary folder, in memory where possible.
pub fn bench_dir() -> tempfile::TempDir {
    let shm = Path::new("/dev/shm");
    if shm.is_dir() {
        tempfile::tempdir_in(shm).expect("temporary folder in /dev/shm")
    } else {
        tempfile::tempdir().expect("temporary folder")
    }
}
