//! Shared helpers for the end-to-end and peer tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The `chromadvs` binary under test.
pub fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_chromadvs"))
}

/// Runs the binary with `args`.
pub fn run(args: &[&str]) -> Output {
    bin().args(args).output().expect("the chromadvs binary runs")
}

/// Asserts success, showing stderr otherwise.
pub fn ok(o: &Output) {
    assert!(
        o.status.success(),
        "exit {:?}, stderr:\n{}",
        o.status.code(),
        String::from_utf8_lossy(&o.stderr)
    );
}

/// The repository root.
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// `../shared/data/real/NAME`, or None (with a note) when the shared folder is absent.
pub fn real_sample(name: &str) -> Option<PathBuf> {
    let p = repo_root().join("../shared/data/real").join(name);
    if p.exists() {
        Some(p)
    } else {
        eprintln!("skipping: {} not found", p.display());
        None
    }
}

/// The Python interpreter with the peer packages (dv-processing, faery, h5py, hdf5plugin, numpy, tonic):
/// `$CHROMADVS_PEER_PYTHON`, else `.venv-peers/bin/python` in the repository. None (the test skips)
/// when neither exists, unless `CHROMADVS_REQUIRE_PEERS=1` (set by `.ci/run`), which makes it a failure.
pub fn peer_python() -> Option<PathBuf> {
    let candidate = std::env::var_os("CHROMADVS_PEER_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo_root().join(".venv-peers/bin/python"));
    if candidate.exists() {
        return Some(candidate);
    }
    if std::env::var("CHROMADVS_REQUIRE_PEERS").as_deref() == Ok("1") {
        panic!(
            "CHROMADVS_REQUIRE_PEERS=1 but no peer Python at {}",
            candidate.display()
        );
    }
    eprintln!("skipping peer test: no Python with the peer packages (run .ci/run or set CHROMADVS_PEER_PYTHON)");
    None
}

/// Runs `scripts/peers/SCRIPT` with the peer Python and `args`; panics with its output on failure.
/// Returns its stdout.
pub fn run_peer(python: &Path, script: &str, args: &[&str]) -> String {
    let path = repo_root().join("scripts/peers").join(script);
    let o = Command::new(python)
        .arg(&path)
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(
        o.status.success(),
        "{script} {args:?} failed (exit {:?}):\nstdout:\n{}\nstderr:\n{}",
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}
