//! `chromadvs qe`: a sweep synthesised from the built-in SDAVIS192 QE by the photocurrent law
//! I = η · (q λ / h c) · E · A is turned back into that QE, which `simulate --qe` accepts.

use std::process::{Command, Output};

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_chromadvs"))
        .args(args)
        .output()
        .expect("the chromadvs binary runs")
}

/// (wavelength, column → value) rows of a CSV with a header.
fn table(text: &str) -> (Vec<String>, Vec<Vec<f64>>) {
    let mut lines = text.lines().filter(|l| !l.starts_with('#') && !l.is_empty());
    let head = lines.next().unwrap().split(',').map(str::to_string).collect();
    let rows = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    (head, rows)
}

#[test]
fn a_synthesised_sweep_gives_back_its_qe() {
    let dir = tempfile::tempdir().unwrap();
    let truth = run(&["sensors", "show", "sdavis192", "--qe-csv"]);
    assert!(truth.status.success());
    let (head, rows) = table(&String::from_utf8(truth.stdout).unwrap());
    let (q, h, c) = (1.602_176_634e-19, 6.626_070_15e-34, 299_792_458.0);
    let (a_pix, a_ref) = (342.25e-12 * 0.212, 100e-6); // m²
    let mut sweep = format!(
        "wavelength_nm,ref_current_A,ref_responsivity_A_per_W,{}\n",
        head[1..].join(",")
    );
    for r in &rows {
        let nm = r[0];
        let e = 2e-3; // W/m² on both detectors
        let photons = |a: f64| e * a * nm * 1e-9 / (h * c);
        let eta_ref = 0.5;
        sweep.push_str(&format!(
            "{nm},{:e},{}",
            eta_ref * photons(a_ref) * q,
            eta_ref * nm * 1e-9 * q / (h * c)
        ));
        for v in &r[1..] {
            sweep.push_str(&format!(",{:e}", v * photons(a_pix) * q));
        }
        sweep.push('\n');
    }
    let sweep_path = dir.path().join("sweep.csv");
    std::fs::write(&sweep_path, sweep).unwrap();
    let out = dir.path().join("qe.csv");
    let o = run(&[
        "qe",
        sweep_path.to_str().unwrap(),
        "--pixel-area-um2",
        "342.25",
        "--fill-factor",
        "0.212",
        "--ref-area-mm2",
        "100",
        "-o",
        out.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "{err}");
    assert!(err.contains("peak QE"), "{err}");
    let (got_head, got) = table(&std::fs::read_to_string(&out).unwrap());
    assert_eq!(got_head, head);
    for (g, t) in got.iter().zip(&rows) {
        for (a, b) in g.iter().zip(t) {
            assert!((a - b).abs() <= 1e-9 * b.abs().max(1e-6), "{g:?} vs {t:?}");
        }
    }
    // The table is one `--qe` accepts.
    let ev = dir.path().join("e.txt");
    let o = run(&[
        "simulate",
        "stimulus:checker",
        "--sensor",
        "sdavis192",
        "--qe",
        out.to_str().unwrap(),
        "--size",
        "16x16",
        "--duration",
        "0.05",
        "-q",
        "-o",
        ev.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn a_sweep_without_its_reference_is_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("sweep.csv");
    std::fs::write(&p, "wavelength_nm,R,ref_current_A\n300,1e-12,1e-6\n").unwrap();
    let o = run(&[
        "qe",
        p.to_str().unwrap(),
        "--pixel-area-um2",
        "342.25",
        "--fill-factor",
        "0.212",
        "--ref-area-mm2",
        "100",
        "-o",
        dir.path().join("q.csv").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("sweep.csv") && err.contains("line 1") && err.contains("ref_qe"),
        "{err}"
    );
    assert!(!dir.path().join("q.csv").exists());
}
