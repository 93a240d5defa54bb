//! Peer test of `chromadvs eval`: scikit-image (MSE, SSIM with EVREAL's settings) and
//! colour-science (CIEDE2000 on sRGB → Lab D65) score the same truth/reconstruction pair through
//! `scripts/peers/eval_skimage.py`, and the per-frame values must agree.
//!
//! The Python comes from `$CHROMADVS_EVAL_PEER_PYTHON`, else the common peer Python. The test skips
//! (with a note) when that Python lacks scikit-image or colour-science (the script exits 3), and fails
//! then under `CHROMADVS_REQUIRE_PEERS=1` (CI).

mod common;

use common::{ok, repo_root, run};
use serde_json::Value;
use std::path::PathBuf;
use std::process::Command;

fn python() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("CHROMADVS_EVAL_PEER_PYTHON") {
        return Some(PathBuf::from(p));
    }
    common::peer_python()
}

/// Deterministic noise in −1..1 from an index (SplitMix64 finaliser).
fn noise(i: usize) -> f32 {
    let mut z = (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 40) as f32 / (1u64 << 23) as f32 - 1.0
}

#[test]
fn eval_agrees_with_skimage_and_colour_science() {
    let Some(py) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let truth = dir.path().join("truth");
    let recon = dir.path().join("recon");
    let events = dir.path().join("events.txt");
    let o = run(&[
        "simulate",
        "stimulus:checker",
        "--size",
        "80x60",
        "--duration",
        "0.004",
        "--save-frames",
        truth.to_str().unwrap(),
        "-o",
        events.to_str().unwrap(),
        "-q",
    ]);
    ok(&o);
    // The reconstruction: truth plus noise (up to ±0.08) and a slight colour cast, 8-bit.
    std::fs::create_dir_all(recon.join("frames")).unwrap();
    std::fs::copy(truth.join("timestamps.txt"), recon.join("timestamps.txt")).unwrap();
    let n = std::fs::read_to_string(truth.join("timestamps.txt"))
        .unwrap()
        .lines()
        .count();
    for k in 0..n {
        let name = format!("frames/{k:06}.png");
        let img = image::open(truth.join(&name)).unwrap().into_rgb32f();
        let (w, h) = img.dimensions();
        let v: Vec<u8> = img
            .into_raw()
            .iter()
            .enumerate()
            .map(|(i, &x)| {
                let cast = [1.0, 0.95, 0.9][i % 3];
                ((x * cast + 0.08 * noise(i + 7919 * k)).clamp(0.0, 1.0) * 255.0).round() as u8
            })
            .collect();
        image::RgbImage::from_raw(w, h, v)
            .unwrap()
            .save(recon.join(&name))
            .unwrap();
    }
    let script = repo_root().join("scripts/peers/eval_skimage.py");
    let peer = Command::new(&py).arg(&script).arg(&truth).arg(&recon).output().unwrap();
    if peer.status.code() == Some(3) {
        assert!(
            std::env::var("CHROMADVS_REQUIRE_PEERS").as_deref() != Ok("1"),
            "CHROMADVS_REQUIRE_PEERS=1 but {} lacks scikit-image or colour-science: {}",
            py.display(),
            String::from_utf8_lossy(&peer.stderr).trim()
        );
        chromadvs::test_skips::skip(&format!(
            "skipping: {} lacks the eval peers (scikit-image, colour-science): {}",
            py.display(),
            String::from_utf8_lossy(&peer.stderr).trim()
        ));
        return;
    }
    assert!(
        peer.status.success(),
        "peer failed: {}",
        String::from_utf8_lossy(&peer.stderr)
    );
    let theirs: Value = serde_json::from_slice(&peer.stdout).unwrap();
    let o = run(&[
        "eval",
        "--truth",
        truth.to_str().unwrap(),
        "--recon",
        recon.to_str().unwrap(),
        "--json",
        "-q",
    ]);
    ok(&o);
    let ours: Value = serde_json::from_slice(&o.stdout).unwrap();
    let (a, b) = (ours["frames"].as_array().unwrap(), theirs["frames"].as_array().unwrap());
    assert_eq!(a.len(), n);
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(b) {
        assert_eq!(x["truth_index"], y["truth_index"]);
        let f = |v: &Value, k: &str| v[k].as_f64().unwrap();
        // Our frames are held as f32 (relative rounding 6e-8), the peer's as float64.
        assert!((f(x, "mse") - f(y, "mse")).abs() < 1e-8, "mse {x} vs {y}");
        assert!((f(x, "ssim") - f(y, "ssim")).abs() < 1e-7, "ssim {x} vs {y}");
        // colour-science uses the 4-decimal IEC 61966-2-1 matrix, we the exact one derived from the
        // primaries: at a mean ΔE00 of 9.6 on 346x260 frames the two differ by 7e-4.
        let (de_ours, de_theirs) = (f(x, "delta_e00_mean"), f(y, "delta_e00_mean"));
        assert!(
            (de_ours - de_theirs).abs() < 0.002 + 0.001 * de_theirs,
            "ΔE00 {de_ours} vs colour-science {de_theirs}"
        );
    }
}
