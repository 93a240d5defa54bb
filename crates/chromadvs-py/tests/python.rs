//! Runs the Python package's tests (`python/tests/`, pytest) against the extension this
//! build made: the package folder `python/chromadvs` and the built `lib_chromadvs.so` are put
//! together in a temporary folder, as a wheel would install them, and the peer Python (NumPy; the
//! same one the peer tests use, with pytest) runs the tests. The CLI binary of the same build, when present, is
//! handed over for the test that compares the two interfaces.

use std::path::{Path, PathBuf};
use std::process::Command;

fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The profile folder of this build (`target/release`): the test binary lies in its `deps/`.
fn profile_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test binary path");
    exe.parent()
        .and_then(Path::parent)
        .expect("target/PROFILE/deps/TEST")
        .to_path_buf()
}

fn python() -> Option<PathBuf> {
    chromadvs::test_skips::peer_python(
        "skipping the Python package tests: no Python with NumPy (run .ci/run or set CHROMADVS_PEER_PYTHON)",
    )
}

#[test]
fn python_package_tests_pass() {
    let Some(python) = python() else { return };
    let dir = profile_dir();
    let so = [dir.join("lib_chromadvs.so"), dir.join("deps/lib_chromadvs.so")]
        .into_iter()
        .find(|p| p.exists())
        .unwrap_or_else(|| panic!("the extension lib_chromadvs.so is not in {} (or deps/)", dir.display()));
    let site = tempfile::tempdir().unwrap();
    let pkg = site.path().join("chromadvs");
    std::fs::create_dir(&pkg).unwrap();
    for entry in std::fs::read_dir(repo_root().join("python/chromadvs")).unwrap() {
        let entry = entry.unwrap();
        if entry.file_type().unwrap().is_file() {
            std::fs::copy(entry.path(), pkg.join(entry.file_name())).unwrap();
        }
    }
    std::fs::copy(&so, pkg.join("_chromadvs.abi3.so")).unwrap();
    let mut cmd = Command::new(&python);
    cmd.args(["-m", "pytest", "-q", "-p", "no:cacheprovider"])
        .arg(repo_root().join("python/tests"))
        .env("PYTHONPATH", site.path())
        .env("CHROMADVS_SHARED", repo_root().join("../shared"));
    let cli = dir.join("chromadvs");
    if cli.exists() {
        cmd.env("CHROMADVS_CLI", &cli);
    } else {
        chromadvs::test_skips::skip("the Python-vs-CLI comparison: no chromadvs binary in this build's target folder");
    }
    let out = cmd.output().expect("run the peer Python");
    let stdout = String::from_utf8_lossy(&out.stdout);
    print!("{stdout}");
    assert!(
        out.status.success(),
        "the Python package tests failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
