//! What the format benchmarks share: the stream they time, and the temporary folder they write to, in
//! memory (`/dev/shm`) where there is one, so a benchmark measures encoding and decoding, not the disk
//! (on ext4 a file replaced by rename also starts its write-back, which would dominate). Shared by
//! `#[path]` include.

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

/// `n` time-ordered events at uniformly random pixels of a `w × h` sensor from a fixed-seed xorshift
/// generator, the first after `t0` µs and each 0 to `max_step_us` µs after the one before: the format
/// benchmarks' stream.
pub fn random_stream(n: usize, w: u16, h: u16, t0: i64, max_step_us: u64) -> chromadvs::EventBatch {
    let mut s = 0x2545_F491_4F6C_DD1Du64;
    let mut next = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        s
    };
    let mut b = chromadvs::EventBatch::with_capacity(n);
    let mut t = t0;
    for _ in 0..n {
        let r = next();
        t += (r % (max_step_us + 1)) as i64;
        b.t.push(t);
        b.x.push(((r >> 8) % w as u64) as u16);
        b.y.push(((r >> 24) % h as u64) as u16);
        b.p.push((r >> 40) & 1 == 1);
    }
    b
}
