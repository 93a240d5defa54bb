//! Interruption: a process-wide flag that a signal handler sets ([`request`]) and long loops poll
//! ([`check`]), so an interrupted run stops at the next frame or batch, its outputs are dropped (which
//! removes their temporary files) and it ends with [`Error::Interrupted`].
//!
//! The library installs no handler: the `chromadvs` binary does (SIGINT, SIGTERM, SIGHUP), and
//! without one the flag is never set and [`check`] costs one atomic load. When a run does not reach a
//! check soon enough (blocked on a pipe, say), the handler removes the temporary files itself
//! ([`super::output::remove_all_staged`]) and exits.

use crate::error::{Error, Result};
use std::sync::atomic::{AtomicI32, Ordering};

static SIGNAL: AtomicI32 = AtomicI32::new(0);

/// Records that `signal` asked the process to stop (called by a signal handler's thread).
pub fn request(signal: i32) {
    let _ = SIGNAL.compare_exchange(0, signal, Ordering::SeqCst, Ordering::SeqCst);
}

/// The signal that asked the process to stop, if one did.
pub fn requested() -> Option<i32> {
    match SIGNAL.load(Ordering::Relaxed) {
        0 => None,
        s => Some(s),
    }
}

/// `Err(Error::Interrupted)` once a signal asked the process to stop.
#[inline]
pub fn check() -> Result<()> {
    match requested() {
        None => Ok(()),
        Some(signal) => Err(Error::Interrupted { signal }),
    }
}
