//! Spectral inputs end to end: the spectral ColorChecker under a light, with and without an IR cut,
//! and a folder of hyperspectral cubes.

mod common;

use common::{ok, run};
use std::path::Path;

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

fn events(path: &Path) -> usize {
    // Lines that are not headers.
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with('#') && !l.is_empty())
        .count()
}

#[test]
fn spectral_chart_under_incandescent_light_with_and_without_ir_cut() {
    let dir = tempfile::tempdir().unwrap();
    let mut counts = Vec::new();
    for cut in [None, Some("700")] {
        let out = dir.path().join(format!("e{}.txt", cut.unwrap_or("open")));
        let truth = dir.path().join(format!("t{}", cut.unwrap_or("open")));
        let mut args = vec![
            "simulate",
            "stimulus:checker-wave",
            "--illuminant",
            "a",
            "--size",
            "60x40",
            "--fps",
            "100",
            "--duration",
            "0.6",
            "--save-frames",
            s(&truth),
            "-o",
            s(&out),
        ];
        if let Some(c) = cut {
            args.extend(["--ir-cut", c]);
        }
        let o = run(&args);
        ok(&o);
        let head = std::fs::read_to_string(&out).unwrap();
        assert!(head.contains("spectral under A"), "input description in the header");
        assert_eq!(head.contains("IR cut at 700 nm"), cut.is_some());
        counts.push(events(&out));
        // Frame 0 of checker-wave is pure white in the truth.
        let img = image::open(truth.join("frames/000000.png")).unwrap().to_rgb16();
        assert!(img.pixels().all(|p| p.0.iter().all(|&v| v >= 65530)));
    }
    assert!(counts.iter().all(|&n| n > 1000), "{counts:?}");
    assert_ne!(counts[0], counts[1], "the IR cut changes what the channels see");
    // --illuminant with a non-spectral input is refused by name.
    let o = run(&[
        "simulate",
        "stimulus:blobs",
        "--illuminant",
        "d65",
        "-o",
        s(&dir.path().join("x.txt")),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--illuminant"));
}

#[test]
fn hyperspectral_cubes_are_an_input() {
    let dir = tempfile::tempdir().unwrap();
    let cubes = dir.path().join("cubes");
    std::fs::create_dir(&cubes).unwrap();
    std::fs::write(cubes.join("wavelengths.txt"), "450\n550\n650\n").unwrap();
    // 8 × 6 pixels, 3 bands: a grey that doubles in brightness from frame to frame.
    for k in 0..4 {
        let v = 0.05 * 2f32.powi(k);
        let data = vec![v; 6 * 8 * 3];
        chromadvs::io::npy::write_npy_f32(&cubes.join(format!("{k:06}.npy")), &[6, 8, 3], &data).unwrap();
    }
    let out = dir.path().join("e.txt");
    let o = run(&["simulate", s(&cubes), "--fps", "100", "-o", s(&out)]);
    ok(&o);
    // Brightness only rises, so every event is ON. A W pixel (RG/BW: odd x, odd y) sees the flat
    // white as photocurrent 1 (the most sensitive channel), so its brightness goes from
    // ln(0.05 + ε) to ln(0.4 + ε), ε = 1e-3: 2.062 log units, 8 crossings of θ_ON = 0.25.
    let text = std::fs::read_to_string(&out).unwrap();
    let mut w_counts = std::collections::HashMap::new();
    for l in text.lines().filter(|l| !l.starts_with('#') && !l.is_empty()) {
        let f: Vec<&str> = l.split_whitespace().collect();
        assert_eq!(f[3], "1", "only ON events: {l}");
        let (x, y): (u32, u32) = (f[1].parse().unwrap(), f[2].parse().unwrap());
        if x % 2 == 1 && y % 2 == 1 {
            *w_counts.entry((x, y)).or_insert(0) += 1;
        }
    }
    assert_eq!(w_counts.len(), 12);
    assert!(w_counts.values().all(|&n| n == 8), "{w_counts:?}");
    // A cube with the wrong number of bands is named.
    chromadvs::io::npy::write_npy_f32(&cubes.join("000004.npy"), &[6, 8, 2], &[0.1; 96]).unwrap();
    let o = run(&["simulate", s(&cubes), "--fps", "100", "-o", s(&out), "--overwrite"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("000004.npy") && err.contains("3 bands"), "{err}");
}
