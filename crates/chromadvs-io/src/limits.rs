//! The memory budget of a run: one [`Limits`] value that every allocation sized by input (a sensor
//! size from a file header, a `--size`, a frame buffer) is reserved against before it is made, so a
//! header claiming 65535 × 65535 pixels gives a clear error naming the file and the size instead of an
//! aborted process.
//!
//! The budget defaults to three quarters of the smallest of the machine's physical memory, the
//! process's address-space and data-segment limits (`ulimit -v`, `prlimit --as`) and its cgroup's
//! memory limit ([`machine_memory`]); the rest is left for what no estimate covers (the program
//! itself, thread stacks, the allocator's own reserve). [`Limits::reserve`] adds to what the run has
//! reserved and fails once the total would pass the budget; [`Limits::free`] gives bytes back.

use crate::error::{Error, Result};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, OnceLock};

/// Budget used where the machine's memory cannot be read (not Linux or another Unix), bytes (8 GiB).
pub const FALLBACK_MEMORY: u64 = 8 << 30;

/// Share of the machine's memory a run may reserve, as a fraction.
pub const BUDGET_SHARE: f64 = 0.75;

/// A run's memory budget, shared by the clones of one value (reservations add up across them).
#[derive(Clone, Debug)]
pub struct Limits {
    max_bytes: u64,
    /// What the budget comes from, for messages (e.g. "3/4 of 24.0 GiB of memory").
    origin: Arc<str>,
    reserved: Arc<AtomicU64>,
}

impl Default for Limits {
    /// The machine's budget: [`BUDGET_SHARE`] of [`machine_memory`].
    fn default() -> Self {
        let (bytes, what) = machine_memory();
        Limits {
            max_bytes: (bytes as f64 * BUDGET_SHARE) as u64,
            origin: format!("3/4 of {} of {what}", bytes_text(bytes)).into(),
            reserved: Arc::new(AtomicU64::new(0)),
        }
    }
}

impl Limits {
    /// A budget of `max_bytes` (tests, callers with their own limit).
    pub fn with_max_bytes(max_bytes: u64) -> Limits {
        Limits {
            max_bytes,
            origin: "the given limit".into(),
            reserved: Arc::new(AtomicU64::new(0)),
        }
    }

    /// The budget, bytes.
    pub fn max_bytes(&self) -> u64 {
        self.max_bytes
    }

    /// Bytes reserved so far.
    pub fn reserved(&self) -> u64 {
        self.reserved.load(Ordering::Relaxed)
    }

    /// Reserves `bytes` for `what` (a phrase naming the file and the size, e.g. `x.aedat4: a 32768x32768
    /// sensor`), or fails with [`Error::Limit`] when the run's reservations would pass the budget.
    pub fn reserve(&self, bytes: u64, what: impl Into<String>) -> Result<()> {
        let mut current = self.reserved.load(Ordering::Relaxed);
        loop {
            let total = current.saturating_add(bytes);
            if total > self.max_bytes {
                return Err(Error::Limit {
                    what: what.into(),
                    problem: format!(
                        "needs about {} of memory, more than this run may use ({}{})",
                        bytes_text(bytes),
                        self.origin,
                        if current > 0 {
                            format!(", {} of it already in use", bytes_text(current))
                        } else {
                            String::new()
                        }
                    ),
                    hint: String::new(),
                });
            }
            match self
                .reserved
                .compare_exchange_weak(current, total, Ordering::Relaxed, Ordering::Relaxed)
            {
                Ok(_) => return Ok(()),
                Err(now) => current = now,
            }
        }
    }

    /// Gives back `bytes` reserved earlier.
    pub fn free(&self, bytes: u64) {
        let _ = self
            .reserved
            .fetch_update(Ordering::Relaxed, Ordering::Relaxed, |r| Some(r.saturating_sub(bytes)));
    }
}

/// `n` bytes for people: `17.2 GB`-style with binary units (`16.0 GiB`).
pub fn bytes_text(n: u64) -> String {
    const UNITS: [&str; 5] = ["B", "KiB", "MiB", "GiB", "TiB"];
    let mut v = n as f64;
    let mut u = 0;
    while v >= 1024.0 && u + 1 < UNITS.len() {
        v /= 1024.0;
        u += 1;
    }
    if u == 0 {
        format!("{n} B")
    } else {
        format!("{v:.1} {}", UNITS[u])
    }
}

/// The memory this process can use, bytes, and what sets it: the smallest of the physical memory, the
/// address-space and data-segment limits and the cgroup (v2) memory limit. Read once per process.
pub fn machine_memory() -> (u64, &'static str) {
    static CACHE: OnceLock<(u64, &'static str)> = OnceLock::new();
    *CACHE.get_or_init(|| {
        let mut best: Option<(u64, &'static str)> = None;
        let mut consider = |v: Option<u64>, what: &'static str| {
            if let Some(v) = v.filter(|&v| v > 0) {
                if best.is_none_or(|(b, _)| v < b) {
                    best = Some((v, what));
                }
            }
        };
        consider(physical_memory(), "physical memory");
        consider(rlimit(Resource::AddressSpace), "the address-space limit (ulimit -v)");
        consider(rlimit(Resource::Data), "the data-segment limit (ulimit -d)");
        consider(cgroup_limit(), "the cgroup memory limit");
        best.unwrap_or((FALLBACK_MEMORY, "memory (assumed: the machine's cannot be read)"))
    })
}

#[derive(Clone, Copy)]
enum Resource {
    AddressSpace,
    Data,
}

#[cfg(unix)]
fn physical_memory() -> Option<u64> {
    // SAFETY: sysconf takes no pointers and only reads system constants.
    let (pages, size) = unsafe { (libc::sysconf(libc::_SC_PHYS_PAGES), libc::sysconf(libc::_SC_PAGESIZE)) };
    (pages > 0 && size > 0).then(|| pages as u64 * size as u64)
}

#[cfg(unix)]
fn rlimit(r: Resource) -> Option<u64> {
    let resource = match r {
        Resource::AddressSpace => libc::RLIMIT_AS,
        Resource::Data => libc::RLIMIT_DATA,
    };
    let mut lim = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit writes one rlimit struct we own.
    let ok = unsafe { libc::getrlimit(resource, &mut lim) } == 0;
    // rlim_t is u64 on Linux but not on every Unix.
    #[allow(clippy::unnecessary_cast)]
    let current = lim.rlim_cur as u64;
    (ok && lim.rlim_cur != libc::RLIM_INFINITY).then_some(current)
}

#[cfg(not(unix))]
fn physical_memory() -> Option<u64> {
    None
}

#[cfg(not(unix))]
fn rlimit(_: Resource) -> Option<u64> {
    None
}

/// The `memory.max` of this process's cgroup (v2), where there is one.
fn cgroup_limit() -> Option<u64> {
    let own = std::fs::read_to_string("/proc/self/cgroup").ok()?;
    let rel = own.lines().find_map(|l| l.strip_prefix("0::"))?.trim();
    let text = std::fs::read_to_string(format!("/sys/fs/cgroup{rel}/memory.max")).ok()?;
    text.trim().parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reservations_add_up_to_the_budget() {
        let l = Limits::with_max_bytes(1000);
        l.reserve(600, "a").unwrap();
        let shared = l.clone();
        let e = shared.reserve(500, "x.txt: a 100x100 sensor").unwrap_err().to_string();
        assert!(e.starts_with("x.txt: a 100x100 sensor: needs about 500 B"), "{e}");
        assert!(e.contains("600 B of it already in use"), "{e}");
        l.free(600);
        shared.reserve(1000, "b").unwrap();
        assert_eq!(l.reserved(), 1000);
        assert!(l.reserve(u64::MAX, "c").is_err());
    }

    #[test]
    fn the_machine_budget_is_a_share_of_known_memory() {
        let (m, what) = machine_memory();
        assert!(m > 0, "{what}");
        let l = Limits::default();
        assert_eq!(l.max_bytes(), (m as f64 * BUDGET_SHARE) as u64);
        assert_eq!(bytes_text(17_179_344_900), "16.0 GiB");
        assert_eq!(bytes_text(512), "512 B");
    }
}
