//! End-to-end tests of `chromadvs eval`: the simulator's truth of `stimulus:checker` against a copy
//! of itself (every metric perfect), against copies perturbed by known amounts (the metrics move
//! by the amounts the formulas give), the one-line errors, and the Fig. 4 protocol on
//! `stimulus:checker-wave`.

mod common;

use chromadvs::evaluate::ciede2000::delta_e00;
use chromadvs::evaluate::colour::srgb_to_lab;
use chromadvs::frames::stimulus::checker::SRGB8;
use chromadvs::io::npy::{read_npy_f32, write_npy_f32};
use common::{ok, run};
use serde_json::Value;
use std::path::{Path, PathBuf};

/// Frame size and length of the simulated truth (1000 frames/s stimulus).
const SIZE: &str = "96x64";
const DURATION: &str = "0.012";

/// Simulates `stimulus:checker` with `--save-frames` into `dir/truth`.
fn simulate_truth(dir: &Path) -> PathBuf {
    let truth = dir.join("truth");
    let events = dir.join("events.txt");
    let o = run(&[
        "simulate",
        "stimulus:checker",
        "--size",
        SIZE,
        "--duration",
        DURATION,
        "--save-frames",
        truth.to_str().unwrap(),
        "-o",
        events.to_str().unwrap(),
        "-q",
    ]);
    ok(&o);
    truth
}

fn frame_count(dir: &Path) -> usize {
    std::fs::read_to_string(dir.join("timestamps.txt"))
        .unwrap()
        .lines()
        .count()
}

/// Copies a truth folder, passing every PNG's 16-bit RGB values through `png` (index, pixels) and
/// every log plane through `log`, and the timestamps through `time`.
fn copy_with(
    src: &Path,
    dst: &Path,
    png: impl Fn(usize, &mut Vec<f32>),
    log: impl Fn(&mut Vec<f32>),
    time: impl Fn(f64) -> f64,
) {
    std::fs::create_dir_all(dst.join("frames")).unwrap();
    std::fs::create_dir_all(dst.join("log")).unwrap();
    let n = frame_count(src);
    let mut times = String::new();
    for line in std::fs::read_to_string(src.join("timestamps.txt")).unwrap().lines() {
        times.push_str(&format!("{:.9}\n", time(line.trim().parse().unwrap())));
    }
    std::fs::write(dst.join("timestamps.txt"), times).unwrap();
    for k in 0..n {
        let name = format!("{k:06}");
        let img = image::open(src.join("frames").join(format!("{name}.png")))
            .unwrap()
            .into_rgb32f();
        let (w, h) = img.dimensions();
        let mut v = img.into_raw();
        png(k, &mut v);
        let q: Vec<u16> = v.iter().map(|x| (x.clamp(0.0, 1.0) * 65535.0).round() as u16).collect();
        let out: image::ImageBuffer<image::Rgb<u16>, Vec<u16>> = image::ImageBuffer::from_raw(w, h, q).unwrap();
        out.save(dst.join("frames").join(format!("{name}.png"))).unwrap();
        let (shape, mut l) = read_npy_f32(&src.join("log").join(format!("{name}.npy"))).unwrap();
        log(&mut l);
        write_npy_f32(&dst.join("log").join(format!("{name}.npy")), &shape, &l).unwrap();
    }
}

fn eval_json(truth: &Path, recon: &Path, extra: &[&str]) -> Value {
    let mut args = vec![
        "eval",
        "--truth",
        truth.to_str().unwrap(),
        "--recon",
        recon.to_str().unwrap(),
        "--json",
        "-q",
    ];
    args.extend_from_slice(extra);
    let o = run(&args);
    ok(&o);
    serde_json::from_slice(&o.stdout).expect("eval --json prints JSON")
}

fn num(v: &Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} is not a number in {v}"))
}

/// Runs eval expecting failure; returns (exit code, stderr).
fn eval_err(args: &[&str]) -> (i32, String) {
    let mut all = vec!["eval"];
    all.extend_from_slice(args);
    let o = run(&all);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(err.trim_end().lines().count(), 1, "one-line error expected:\n{err}");
    (o.status.code().unwrap(), err)
}

#[test]
fn identical_copy_is_perfect() {
    let dir = tempfile::tempdir().unwrap();
    let truth = simulate_truth(dir.path());
    let recon = dir.path().join("recon");
    copy_with(&truth, &recon, |_, _| {}, |_| {}, |t| t);
    let n = frame_count(&truth);
    let v = eval_json(&truth, &recon, &["--checker", "--raw"]);
    let o = &v["overall"];
    assert_eq!(o["frames_matched"].as_u64(), Some(n as u64));
    assert_eq!(o["frames_unmatched"].as_u64(), Some(0));
    assert_eq!(num(o, "mse"), 0.0);
    assert!(o["psnr"].is_null(), "PSNR of identical frames is infinite (null)");
    assert!((num(o, "ssim") - 1.0).abs() < 1e-12);
    assert_eq!(num(o, "delta_e00_mean"), 0.0);
    assert_eq!(num(o, "max_abs_log_error"), 0.0);
    assert_eq!(num(o, "mean_abs_log_error"), 0.0);
    let patches = o["patches"].as_array().unwrap();
    assert_eq!(patches.len(), 24);
    for p in patches {
        assert_eq!(num(p, "delta_e00"), 0.0, "{p}");
        assert_eq!(p["frames"].as_u64(), Some(n as u64));
    }
    let frames = v["frames"].as_array().unwrap();
    assert_eq!(frames.len(), n);
    for (k, f) in frames.iter().enumerate() {
        assert_eq!(f["truth_index"].as_u64(), Some(k as u64));
        for key in ["mse", "delta_e00_mean", "max_abs_log_error", "mean_abs_log_error"] {
            assert_eq!(num(f, key), 0.0, "frame {k} {key}");
        }
        assert_eq!(f["patches"].as_array().unwrap().len(), 24);
    }
}

/// Each pixel moves by +d or −d in all three channels (−d where +d would clip), so its BT.601 luma
/// moves by exactly ±d; the few edge pixels that can move neither way (a channel near 0 and another
/// near 1) stay as they are. So a frame with a fraction f of moved pixels has MSE = f · d² and PSNR
/// = −10 log10(f · d²). Inside the patches every colour moves by +d, so each patch's ΔE00 is that
/// of its published colour and the colour + d. The log planes move by +0.1 everywhere.
#[test]
fn known_perturbation_moves_metrics_by_known_amounts() {
    let dir = tempfile::tempdir().unwrap();
    let truth = simulate_truth(dir.path());
    let recon = dir.path().join("recon");
    let d = 0.05f32;
    let moved = std::sync::Mutex::new(Vec::new());
    copy_with(
        &truth,
        &recon,
        |_, px| {
            let mut n = 0usize;
            for p in px.chunks_exact_mut(3) {
                let step = if p.iter().all(|&c| c + d <= 1.0) {
                    d
                } else if p.iter().all(|&c| c - d >= 0.0) {
                    -d
                } else {
                    continue;
                };
                p.iter_mut().for_each(|c| *c += step);
                n += 1;
            }
            moved.lock().unwrap().push(n as f64 / (px.len() / 3) as f64);
        },
        |l| l.iter_mut().for_each(|v| *v += 0.1),
        |t| t,
    );
    let moved = moved.into_inner().unwrap();
    let v = eval_json(&truth, &recon, &["--checker", "--raw"]);
    let d = d as f64;
    // 16-bit quantisation of the written values moves the luma by at most 1/131070.
    let quant = 2.0 * d / 131070.0;
    let frames = v["frames"].as_array().unwrap();
    assert_eq!(frames.len(), moved.len());
    for (f, &frac) in frames.iter().zip(&moved) {
        assert!(frac > 0.97, "{frac} of the pixels moved");
        let mse = frac * d * d;
        assert!((num(f, "mse") - mse).abs() < quant, "mse {} vs {mse}", num(f, "mse"));
        assert!((num(f, "psnr") + 10.0 * mse.log10()).abs() < 2e-3, "psnr {f}");
    }
    let o = &v["overall"];
    let mse = moved.iter().sum::<f64>() / moved.len() as f64 * d * d;
    assert!((num(o, "mse") - mse).abs() < quant);
    assert!(
        (num(o, "psnr") + 10.0 * mse.log10()).abs() < 2e-3,
        "psnr {}",
        num(o, "psnr")
    );
    let ssim = num(o, "ssim");
    assert!(ssim < 0.999 && ssim > 0.5, "ssim {ssim}");
    assert!(num(o, "delta_e00_mean") > 1.0, "ΔE00 {}", num(o, "delta_e00_mean"));
    assert!((num(o, "max_abs_log_error") - 0.1).abs() < 1e-5);
    assert!((num(o, "mean_abs_log_error") - 0.1).abs() < 1e-5);
    for (i, p) in o["patches"].as_array().unwrap().iter().enumerate() {
        let c = SRGB8[i].map(|v| v as f64 / 255.0);
        let want = delta_e00(srgb_to_lab(c), srgb_to_lab(c.map(|v| v + d)));
        assert!(
            (num(p, "delta_e00") - want).abs() < 2e-3,
            "patch {}: {p} vs {want}",
            i + 1
        );
    }
}

/// A reconstruction at half the truth's frame rate, 0.3 ms late: every reconstruction frame meets
/// the truth frame 0.3 ms before it; with a 0.2 ms tolerance none does.
#[test]
fn frames_are_matched_by_time() {
    let dir = tempfile::tempdir().unwrap();
    let truth = simulate_truth(dir.path());
    let half = dir.path().join("half");
    copy_with(&truth, &half, |_, _| {}, |_| {}, |t| t + 3e-4);
    // Keep frames 0, 2, 4, ... renumbered 0, 1, 2, ...
    let n = frame_count(&truth);
    let times: Vec<String> = std::fs::read_to_string(half.join("timestamps.txt"))
        .unwrap()
        .lines()
        .map(String::from)
        .collect();
    let kept: Vec<usize> = (0..n).step_by(2).collect();
    for (j, &k) in kept.iter().enumerate() {
        for (sub, ext) in [("frames", "png"), ("log", "npy")] {
            std::fs::rename(
                half.join(sub).join(format!("{k:06}.{ext}")),
                half.join(sub).join(format!("{j:06}.{ext}.tmp")),
            )
            .unwrap();
        }
    }
    for j in 0..kept.len() {
        for (sub, ext) in [("frames", "png"), ("log", "npy")] {
            std::fs::rename(
                half.join(sub).join(format!("{j:06}.{ext}.tmp")),
                half.join(sub).join(format!("{j:06}.{ext}")),
            )
            .unwrap();
        }
    }
    let kept_times: String = kept.iter().map(|&k| format!("{}\n", times[k])).collect();
    std::fs::write(half.join("timestamps.txt"), kept_times).unwrap();

    let v = eval_json(&truth, &half, &["--raw"]);
    assert_eq!(v["overall"]["frames_matched"].as_u64(), Some(kept.len() as u64));
    for (j, f) in v["frames"].as_array().unwrap().iter().enumerate() {
        assert_eq!(f["recon_index"].as_u64(), Some(j as u64));
        assert_eq!(f["truth_index"].as_u64(), Some(2 * j as u64));
        assert!((num(f, "t_s") - num(f, "truth_t_s") - 3e-4).abs() < 1e-9);
        assert_eq!(num(f, "mse"), 0.0);
        assert_eq!(num(f, "max_abs_log_error"), 0.0);
    }
    let (code, err) = eval_err(&[
        "--truth",
        truth.to_str().unwrap(),
        "--recon",
        half.to_str().unwrap(),
        "--tolerance-ms",
        "0.2",
    ]);
    assert_eq!(code, 1);
    assert!(
        err.contains("no frame matched") && err.contains("timestamps.txt"),
        "{err}"
    );
}

#[test]
fn table_and_json_out() {
    let dir = tempfile::tempdir().unwrap();
    let truth = simulate_truth(dir.path());
    let json_path = dir.path().join("scores.json");
    let o = run(&[
        "eval",
        "--truth",
        truth.to_str().unwrap(),
        "--recon",
        truth.to_str().unwrap(),
        "--checker",
        "--per-frame",
        "--json-out",
        json_path.to_str().unwrap(),
    ]);
    ok(&o);
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(
        table.contains("overall") && table.contains("dark skin") && table.contains("inf"),
        "{table}"
    );
    // One row per frame with --per-frame.
    assert_eq!(table.lines().filter(|l| l.contains(" 0.011000 ")).count(), 1, "{table}");
    let saved: Value = serde_json::from_str(&std::fs::read_to_string(&json_path).unwrap()).unwrap();
    assert_eq!(saved["overall"]["patches"].as_array().unwrap().len(), 24);
    assert!(
        saved["overall"].get("max_abs_log_error").is_none(),
        "--raw keys only with --raw"
    );
}

#[test]
fn errors_are_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let truth = simulate_truth(dir.path());
    let t = truth.to_str().unwrap();
    let missing = dir.path().join("missing");
    let (code, err) = eval_err(&["--truth", t, "--recon", missing.to_str().unwrap()]);
    assert_eq!(code, 1);
    assert!(err.contains("missing") && err.contains("no such folder"), "{err}");

    let empty = dir.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let (_, err) = eval_err(&["--truth", t, "--recon", empty.to_str().unwrap()]);
    assert!(err.contains("timestamps.txt"), "{err}");

    // A reconstruction of another size.
    let small = dir.path().join("small");
    copy_with(&truth, &small, |_, _| {}, |_| {}, |t| t);
    let p = small.join("frames/000003.png");
    image::RgbImage::new(32, 32).save(&p).unwrap();
    let (code, err) = eval_err(&["--truth", t, "--recon", small.to_str().unwrap()]);
    assert_eq!(code, 1);
    assert!(err.contains("size mismatch") && err.contains("000003.png"), "{err}");

    let (code, err) = eval_err(&["--truth", t, "--recon", t, "--tolerance-ms", "-1"]);
    assert_eq!(code, 2);
    assert!(err.contains("--tolerance-ms"), "{err}");
}

/// The paper's Fig. 4 protocol (issue 14): `stimulus:checker-wave` on ideal `sdavis192` pixels, the
/// naive reconstruction from `--init white`. Frame 0 is pure white, so the white start is right and
/// nothing is scored there; once patches are in view every one of the 24 is scored. Bounds: the
/// default colour pipeline (the sensor model's crosstalk undone, then the paper's grey world and W
/// scaling) meets the target, mean patch ΔE00 ≤ 6; so does the crosstalk inverse without
/// white balance (`--white-balance none`, and `--ccm sensor` says the same); the paper's pipeline as
/// written (`--crosstalk keep`: the monochromatic assumption, the SDAVIS192's G and B pixels each
/// seeing 0.27 of the other's primary) is worse than the default, yet below 10 ("a different
/// colour") and at most a third of a blank white reconstruction's error, which is what the old
/// Fig. 4 (the chart in view from t = 0, started from white) amounted to.
#[test]
fn fig4_protocol_checker_wave_from_white() {
    let dir = tempfile::tempdir().unwrap();
    let (truth, events) = (dir.path().join("truth"), dir.path().join("events.txt"));
    let s = |p: &Path| p.to_str().unwrap().to_string();
    ok(&run(&[
        "simulate",
        "stimulus:checker-wave",
        "--sensor",
        "sdavis192",
        "--size",
        "120x80",
        "--fps",
        "200",
        "--duration",
        "1",
        "--save-frames",
        &s(&truth),
        "-o",
        &s(&events),
        "-q",
    ]));
    let patch_mean = |recon: &Path, extra: &[&str]| -> (f64, Value) {
        let mut args = vec!["--checker", "checker-wave", "--per-frame"];
        args.extend_from_slice(extra);
        let v = eval_json(&truth, recon, &args);
        (num(&v["overall"], "patches_delta_e00_mean"), v)
    };
    let reconstruct = |name: &str, extra: &[&str]| -> PathBuf {
        let out = dir.path().join(name);
        let mut args = vec![
            "reconstruct".to_string(),
            s(&events),
            "-o".into(),
            s(&out),
            "--method".into(),
            "naive".into(),
            "--init".into(),
            "white".into(),
            "--bin-ms".into(),
            "5".into(),
            "--start".into(),
            "0".into(),
            "-q".into(),
        ];
        args.extend(extra.iter().map(|a| a.to_string()));
        ok(&run(&args.iter().map(String::as_str).collect::<Vec<_>>()));
        out
    };
    let default = reconstruct("naive", &[]);
    let (de_default, v) = patch_mean(&default, &[]);
    let frames = v["frames"].as_array().unwrap();
    assert!(
        frames[0]["patches_delta_e00_mean"].is_null(),
        "frame 0 is white: nothing to score"
    );
    let last = frames.last().unwrap()["patches"].as_array().unwrap();
    assert_eq!(last.iter().filter(|p| p["delta_e00"].is_number()).count(), 24);
    let corrected = reconstruct("naive_ccm", &["--ccm", "sensor", "--white-balance", "none"]);
    let (de_ccm, _) = patch_mean(&corrected, &[]);
    let unbalanced = reconstruct("naive_none", &["--white-balance", "none"]);
    let (de_none, _) = patch_mean(&unbalanced, &[]);
    let kept = reconstruct("naive_keep", &["--crosstalk", "keep"]);
    let (de_keep, _) = patch_mean(&kept, &[]);
    let blank = dir.path().join("blank");
    copy_with(
        &truth,
        &blank,
        |_, v| v.iter_mut().for_each(|x| *x = 1.0),
        |_| {},
        |t| t,
    );
    let (de_blank, _) = patch_mean(&blank, &[]);
    eprintln!(
        "mean patch ΔE00: default {de_default:.2}, no white balance {de_none:.2}, crosstalk kept {de_keep:.2}, \
         blank white {de_blank:.2}"
    );
    assert!(de_default <= 6.0, "{de_default}");
    assert!(de_none <= 6.0, "{de_none}");
    assert_eq!(
        de_ccm, de_none,
        "--ccm sensor is the default's crosstalk inverse, not a second one"
    );
    assert!(
        de_default < de_keep && de_keep < 10.0 && de_keep <= de_blank / 3.0,
        "{de_default} vs kept {de_keep} vs blank {de_blank}"
    );
}

/// BT.601 luma is linear in the sRGB code values, so a copy whose codes are all halved and raised
/// by 0.2 has luma Y/2 + 0.2 (up to the 16-bit rounding): `--fit-luma` must find gain 2 and offset
/// −0.4 and score the fitted luma as perfect, while the raw metrics see the change.
#[test]
fn fit_luma_undoes_a_gain_and_offset() {
    let dir = tempfile::tempdir().unwrap();
    let truth = simulate_truth(dir.path());
    let recon = dir.path().join("recon");
    copy_with(
        &truth,
        &recon,
        |_, v| v.iter_mut().for_each(|x| *x = *x / 2.0 + 0.2),
        |_| {},
        |t| t,
    );
    let plain = eval_json(&truth, &recon, &[]);
    assert!(plain["overall"].get("luma_fit").is_none());
    let v = eval_json(&truth, &recon, &["--fit-luma"]);
    let o = &v["overall"];
    assert!(num(o, "ssim") < 0.95, "{o}");
    let fit = &o["luma_fit"];
    assert!((num(fit, "gain") - 2.0).abs() < 1e-3, "{fit}");
    assert!((num(fit, "offset") + 0.4).abs() < 1e-3, "{fit}");
    assert!(num(fit, "mse") < 1e-8 && num(fit, "ssim") > 0.9999, "{fit}");
    for f in v["frames"].as_array().unwrap() {
        assert!((num(&f["luma_fit"], "gain") - 2.0).abs() < 1e-3, "{f}");
    }
}
