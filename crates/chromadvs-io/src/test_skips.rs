//! A record of tests that could not run, so a test run can end with a visible summary of what was
//! skipped and why (cargo hides a passing test's output). [`skip`] prints the reason and appends a
//! line `PPID<TAB>TEST<TAB>REASON` to [`log_path`]; every test binary of one `cargo test` run has
//! cargo as its parent, so the summary (`crates/chromadvs-cli/tests/zz_skip_summary.rs`, the last
//! test binary cargo runs) reads the lines of its own run by that parent id.
//!
//! Test support only; not part of the library's API.

use std::io::Write as _;
use std::path::PathBuf;

/// `target/test-skips.log` of the workspace (or of `CARGO_TARGET_DIR`).
pub fn log_path() -> PathBuf {
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../target"));
    target.join("test-skips.log")
}

/// Records that the running test skipped (some of) its checks because of `reason`.
pub fn skip(reason: &str) {
    let test = std::thread::current().name().unwrap_or("?").to_string();
    eprintln!("skipping ({test}): {reason}");
    let line = format!(
        "{}\t{}\t{}\n",
        std::os::unix::process::parent_id(),
        test,
        reason.replace(['\t', '\n'], " ")
    );
    let path = log_path();
    if let Ok(mut f) = std::fs::OpenOptions::new().create(true).append(true).open(&path) {
        let _ = f.write_all(line.as_bytes());
    }
}

/// The skips recorded by test binaries whose parent process is `ppid`: (test, reason).
pub fn skips_of_run(ppid: u32) -> Vec<(String, String)> {
    let Ok(text) = std::fs::read_to_string(log_path()) else {
        return Vec::new();
    };
    text.lines()
        .filter_map(|l| {
            let mut f = l.splitn(3, '\t');
            let (p, t, r) = (f.next()?, f.next()?, f.next()?);
            (p.parse::<u32>().ok()? == ppid).then(|| (t.to_string(), r.to_string()))
        })
        .collect()
}

/// Removes the lines of the run whose test binaries have parent `ppid` from the log, so a later
/// run that happens to get the same cargo process id does not report them again.
pub fn forget_run(ppid: u32) {
    let path = log_path();
    let Ok(text) = std::fs::read_to_string(&path) else {
        return;
    };
    let prefix = format!("{ppid}\t");
    let kept: String = text
        .lines()
        .filter(|l| !l.starts_with(&prefix))
        .map(|l| format!("{l}\n"))
        .collect();
    let _ = std::fs::write(&path, kept);
}

/// The Python interpreter of the peer tests (dv-processing, faery, h5py, numpy, tonic, rosbags, ...):
/// `$CHROMADVS_PEER_PYTHON`, else `.venv-peers/bin/python` in the repository. None, with
/// [`skip`]`(skipped)`, when neither exists, unless `CHROMADVS_REQUIRE_PEERS=1` (set by `.ci/run`),
/// which makes it a failure.
pub fn peer_python(skipped: &str) -> Option<PathBuf> {
    let repo = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let candidate = std::env::var_os("CHROMADVS_PEER_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo.join(".venv-peers/bin/python"));
    if candidate.exists() {
        return Some(candidate);
    }
    if std::env::var("CHROMADVS_REQUIRE_PEERS").as_deref() == Ok("1") {
        panic!(
            "CHROMADVS_REQUIRE_PEERS=1 but no peer Python at {}",
            candidate.display()
        );
    }
    skip(skipped);
    None
}
