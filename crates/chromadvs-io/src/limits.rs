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

    /// The budget `text` gives (`--memory-limit`): a number of bytes with an optional unit, `K`, `M`,
    /// `G`, `T` or `KiB` … `TiB` (powers of 1024), `KB` … `TB` (powers of 1000); `8G`, `1.5GiB`, `500MB`.
    /// Errors name `flag`.
    pub fn parse(text: &str, flag: &str) -> Result<Limits> {
        let bytes = parse_bytes(text).ok_or_else(|| {
            Error::param(
                flag,
                format!(
                    "'{text}' is not a size (bytes, or a number with K, M, G, T, KiB … TiB or KB … TB: 8G, 1.5GiB)"
                ),
            )
        })?;
        if bytes == 0 {
            return Err(Error::param(flag, "must be more than 0 bytes"));
        }
        Ok(Limits {
            max_bytes: bytes,
            origin: format!("{flag} {}", text.trim()).into(),
            reserved: Arc::new(AtomicU64::new(0)),
        })
    }

    /// The budget, bytes.
    pub fn max_bytes(&self) -> u64 {
        self.max_bytes
    }

    /// Bytes reserved so far.
    pub fn reserved(&self) -> u64 {
        self.reserved.load(Ordering::Relaxed)
    }

    /// Bytes that may still be reserved (the budget less what is reserved): the most a decoder whose
    /// output size it learns only while decoding (a compressed packet) may let that output grow to.
    pub fn available(&self) -> u64 {
        self.max_bytes.saturating_sub(self.reserved())
    }

    /// Reserves `bytes` for `what` (a phrase naming the file and the size, e.g. `x.aedat4: a 32768x32768
    /// sensor`), or fails with [`Error::Limit`] when the run's reservations would pass the budget.
    pub fn reserve(&self, bytes: u64, what: impl Into<String>) -> Result<()> {
        let mut current = self.reserved.load(Ordering::Relaxed);
        loop {
            let total = current.saturating_add(bytes);
            if total > self.max_bytes {
                return Err(self.refusal(bytes, current, what.into()));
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

    /// Reserves `bytes` for `what` like [`Limits::reserve`], given back when the returned
    /// [`Reservation`] is dropped (a buffer that lives as long as it).
    pub fn hold(&self, bytes: u64, what: impl Into<String>) -> Result<Reservation> {
        self.reserve(bytes, what)?;
        Ok(Reservation {
            limits: self.clone(),
            bytes,
        })
    }

    /// The [`Error::Limit`] for `what`, which needs more than the `bytes` the budget has left (a decoder
    /// that stopped its output at [`Limits::available`] bytes).
    pub fn exceeded(&self, bytes: u64, what: impl Into<String>) -> Error {
        self.refusal(bytes, self.reserved(), what.into())
    }

    fn refusal(&self, bytes: u64, current: u64, what: String) -> Error {
        Error::Limit {
            what,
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
        }
    }

    /// Gives back `bytes` reserved earlier.
    pub fn free(&self, bytes: u64) {
        let _ = self
            .reserved
            .fetch_update(Ordering::Relaxed, Ordering::Relaxed, |r| Some(r.saturating_sub(bytes)));
    }
}

/// Bytes held against a [`Limits`] budget for as long as this value lives: a reader's buffer whose
/// size a file sets. [`Reservation::grow_to`] reserves the difference before the buffer grows; dropping
/// the value gives the bytes back, so a reader that is dropped (or a packet that is decoded) leaves the
/// run's budget as it found it.
#[derive(Debug)]
pub struct Reservation {
    limits: Limits,
    bytes: u64,
}

impl Reservation {
    /// Nothing held yet, against `limits`.
    pub fn empty(limits: &Limits) -> Reservation {
        Reservation {
            limits: limits.clone(),
            bytes: 0,
        }
    }

    /// The budget the bytes are held against.
    pub fn limits(&self) -> &Limits {
        &self.limits
    }

    /// Bytes held.
    pub fn bytes(&self) -> u64 {
        self.bytes
    }

    /// Holds at least `bytes` (a buffer about to grow to that size), reserving the difference from the
    /// budget; `what` (called only when more is needed) names the file, the place and the size for the
    /// message of [`Error::Limit`]. Never shrinks: a reused buffer keeps its largest size.
    #[inline]
    pub fn grow_to(&mut self, bytes: u64, what: impl FnOnce() -> String) -> Result<()> {
        if bytes <= self.bytes {
            return Ok(());
        }
        self.limits.reserve(bytes - self.bytes, what())?;
        self.bytes = bytes;
        Ok(())
    }
}

impl Drop for Reservation {
    fn drop(&mut self) {
        self.limits.free(self.bytes);
    }
}

/// Bytes in `text` ([`Limits::parse`]'s syntax), or None.
fn parse_bytes(text: &str) -> Option<u64> {
    let t = text.trim();
    let split = t.find(|c: char| !(c.is_ascii_digit() || c == '.')).unwrap_or(t.len());
    let (num, unit) = t.split_at(split);
    let value: f64 = num.parse().ok()?;
    let scale: f64 = match unit.trim().to_ascii_lowercase().as_str() {
        "" | "b" => 1.0,
        "k" | "kib" => 1024.0,
        "m" | "mib" => 1024f64.powi(2),
        "g" | "gib" => 1024f64.powi(3),
        "t" | "tib" => 1024f64.powi(4),
        "kb" => 1e3,
        "mb" => 1e6,
        "gb" => 1e9,
        "tb" => 1e12,
        _ => return None,
    };
    let bytes = value * scale;
    (bytes.is_finite() && bytes < u64::MAX as f64).then_some(bytes.round() as u64)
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
    fn reservations_are_given_back_when_dropped() {
        let l = Limits::with_max_bytes(100);
        let mut r = Reservation::empty(&l);
        r.grow_to(60, || "a".into()).unwrap();
        r.grow_to(40, || unreachable!("holds 60 already")).unwrap();
        assert_eq!((r.bytes(), l.reserved()), (60, 60));
        let e = r.grow_to(101, || "f.bin: a 101-byte packet".into()).unwrap_err();
        assert!(matches!(e, Error::Limit { .. }), "{e}");
        assert_eq!(r.bytes(), 60, "a refused growth holds what it held");
        let h = l.hold(40, "b").unwrap();
        assert!(l.hold(1, "c").is_err());
        drop(r);
        drop(h);
        assert_eq!(l.reserved(), 0);
    }

    #[test]
    fn memory_limits_parse_with_units() {
        let b = |t: &str| Limits::parse(t, "--memory-limit").map(|l| l.max_bytes());
        assert_eq!(b("4096").unwrap(), 4096);
        assert_eq!(b("8G").unwrap(), 8 << 30);
        assert_eq!(b("1.5GiB").unwrap(), 3 << 29);
        assert_eq!(b(" 500 MB ").unwrap(), 500_000_000);
        assert_eq!(b("64k").unwrap(), 65536);
        for bad in ["", "G", "8 parsecs", "-1G", "0", "1e3"] {
            assert!(matches!(b(bad), Err(Error::Parameter { .. })), "{bad:?}");
        }
        let e = Limits::parse("1K", "--memory-limit")
            .unwrap()
            .reserve(2000, "f.h5: a chunk")
            .unwrap_err();
        assert!(e.to_string().contains("(--memory-limit 1K)"), "{e}");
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
