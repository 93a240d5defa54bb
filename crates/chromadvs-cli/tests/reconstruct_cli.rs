//! End-to-end tests of `chromadvs reconstruct` and `chromadvs calibrate-color`: real processes on
//! files the simulator writes, small sizes.

mod common;

use chromadvs::io::npy::read_npy_f32;
use common::{ok, run};
use std::path::Path;

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 temp path")
}

fn stderr(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Simulates `stimulus` (ideal sdavis192 unless `extra` says otherwise) with ground truth.
fn simulate(dir: &Path, stimulus: &str, size: &str, duration: &str, extra: &[&str]) {
    let ev = dir.join("events.txt");
    let truth = dir.join("truth");
    let mut args = vec![
        "simulate",
        stimulus,
        "--size",
        size,
        "--duration",
        duration,
        "--save-frames",
        s(&truth),
        "-o",
        s(&ev),
        "-q",
    ];
    args.extend_from_slice(extra);
    ok(&run(&args));
}

fn times(dir: &Path) -> Vec<f64> {
    std::fs::read_to_string(dir.join("timestamps.txt"))
        .unwrap()
        .lines()
        .map(|l| l.trim().parse().unwrap())
        .collect()
}

/// The quantisation bound through the real binary and the text format: naive integration from the
/// truth's first log frame stays within one threshold of the truth in every matched frame.
#[test]
fn naive_from_the_truth_stays_within_one_threshold_end_to_end() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    simulate(d, "stimulus:blobs", "32x24", "0.3", &[]);
    let out = d.join("recon");
    let init = d.join("truth/log/000000.npy");
    let o = run(&[
        "reconstruct",
        s(&d.join("events.txt")),
        "-o",
        s(&out),
        "--method",
        "naive",
        "--init",
        s(&init),
    ]);
    ok(&o);
    assert!(stderr(&o).contains("naive:"), "{}", stderr(&o));
    let truth_t = times(&d.join("truth"));
    let rec_t = times(&out);
    assert!(rec_t.len() > 100);
    let (on, off) = (0.25f32, 0.2f32); // sdavis192
    let mut matched = 0;
    for (k, t) in rec_t.iter().enumerate() {
        let Some(j) = truth_t.iter().position(|u| (u - t).abs() < 1e-6) else {
            continue;
        };
        matched += 1;
        let (_, a) = read_npy_f32(&out.join(format!("log/{k:06}.npy"))).unwrap();
        let (_, b) = read_npy_f32(&d.join(format!("truth/log/{j:06}.npy"))).unwrap();
        for (x, y) in a.iter().zip(&b) {
            let e = y - x;
            assert!(e < on + 1e-3 && e > -off - 1e-3, "frame {k} at {t} s: error {e}");
        }
    }
    assert!(
        matched + 1 >= rec_t.len(),
        "{matched} of {} frames matched",
        rec_t.len()
    );
    assert!(out.join("frames/000000.png").exists());
}

#[test]
fn every_method_writes_folder_gif_and_video() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    simulate(d, "stimulus:checker", "24x16", "0.1", &["--sensor", "davis346-color"]);
    let ev = d.join("events.txt");
    for (method, extra) in [
        ("naive", vec!["--demosaic", "bilinear"]),
        ("poisson", vec!["--iterations", "2", "--auto-thresholds"]),
        ("complementary", vec!["--cutoff-hz", "1", "--anchor", "init"]),
    ] {
        let out = d.join(format!("{method}.gif"));
        let mut args = vec![
            "reconstruct",
            s(&ev),
            "-o",
            s(&out),
            "--method",
            method,
            "-q",
            "--bin-ms",
            "5",
        ];
        args.extend(extra);
        ok(&run(&args));
        let bytes = std::fs::read(&out).unwrap();
        assert!(bytes.starts_with(b"GIF89a"), "{method}");
    }
    let folder = d.join("rec");
    let json = d.join("summary.json");
    ok(&run(&[
        "reconstruct",
        s(&ev),
        "-o",
        s(&folder),
        "--method",
        "poisson",
        "-q",
        "--summary-json",
        s(&json),
    ]));
    let summary = std::fs::read_to_string(&json).unwrap();
    assert!(
        summary.contains("\"method\": \"poisson\"") && summary.contains("\"cfa\": \"RG/GB\""),
        "{summary}"
    );
    let n = times(&folder).len();
    assert_eq!(std::fs::read_dir(folder.join("frames")).unwrap().count(), n);
    assert_eq!(std::fs::read_dir(folder.join("log")).unwrap().count(), n);
    let have_ffmpeg = std::process::Command::new("ffmpeg")
        .arg("-version")
        .stdout(std::process::Stdio::null())
        .status()
        .is_ok();
    if have_ffmpeg {
        let mp4 = d.join("v.mp4");
        ok(&run(&["reconstruct", s(&ev), "-o", s(&mp4), "-q", "--scale", "3"]));
        assert!(std::fs::metadata(&mp4).unwrap().len() > 100);
    } else {
        chromadvs::test_skips::skip("note: ffmpeg missing; video output not tested");
    }
}

#[test]
fn bad_input_gives_one_line_errors_and_exit_codes() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    simulate(d, "stimulus:blobs", "8x8", "0.02", &[]);
    let ev = d.join("events.txt");
    let cases: Vec<(Vec<&str>, i32, &str)> = vec![
        (vec!["--method", "magic"], 2, "--method"),
        (vec!["--bin-ms", "0"], 2, "--bin-ms"),
        (vec!["--screen", "0.1"], 2, "poisson only"),
        (
            vec!["--method", "naive", "--cutoff-hz", "1"],
            2,
            "--cutoff-hz: applies to --method complementary only",
        ),
        (
            vec!["--method", "learned", "--white-balance", "none"],
            2,
            "learned starts blind",
        ),
        (vec!["--demosaic", "malvar"], 2, "Bayer"),
        (vec!["--white-balance", "auto"], 2, "--white-balance"),
        (vec!["--init", "/nonexistent/init.npy"], 1, "init.npy"),
        (vec!["--ccm", "/nonexistent/ccm.toml"], 1, "ccm.toml"),
        (vec!["--method", "complementary", "--anchor", "frames"], 2, "--init aps"),
        (vec!["--init", "aps"], 2, "APS"),
    ];
    for (extra, code, needle) in cases {
        let out = d.join("r");
        let mut args = vec!["reconstruct", s(&ev), "-o", s(&out)];
        args.extend(&extra);
        let o = run(&args);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(code), "{extra:?}: {err}");
        assert_eq!(err.lines().count(), 1, "{extra:?}: {err}");
        assert!(err.contains(needle), "{extra:?}: {err}");
    }
    let o = run(&["reconstruct", "/nonexistent/events.txt", "-o", s(&d.join("r"))]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let o = run(&["reconstruct", s(&ev), "-o", s(&d.join("out.png"))]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
}

/// calibrate-color fits a matrix whose application lowers the chart's colour error: recalibrating
/// the corrected reconstruction finds it already close to the reference.
#[test]
fn calibration_round_trip_lowers_the_patch_error() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    simulate(d, "stimulus:checker", "96x72", "0.2", &["--sensor", "davis346-color"]);
    let ev = d.join("events.txt");
    let init = d.join("truth/log/000000.npy");
    let rec = d.join("rec");
    ok(&run(&[
        "reconstruct",
        s(&ev),
        "-o",
        s(&rec),
        "--init",
        s(&init),
        "-q",
        "--bin-ms",
        "10",
    ]));
    let ccm = d.join("ccm.toml");
    let o = run(&["calibrate-color", s(&rec), "-o", s(&ccm), "--json", "-q"]);
    ok(&o);
    let first: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let before = first["rms_before"].as_f64().unwrap();
    let after = first["rms_after"].as_f64().unwrap();
    assert!(after < before, "fit did not help: {before} -> {after}");
    assert_eq!(first["patches"].as_array().unwrap().len(), 24);
    assert!(std::fs::read_to_string(&ccm).unwrap().contains("matrix"));
    let rec2 = d.join("rec2");
    ok(&run(&[
        "reconstruct",
        s(&ev),
        "-o",
        s(&rec2),
        "--init",
        s(&init),
        "-q",
        "--bin-ms",
        "10",
        "--ccm",
        s(&ccm),
    ]));
    let o = run(&[
        "calibrate-color",
        s(&rec2),
        "-o",
        s(&d.join("ccm2.toml")),
        "--json",
        "-q",
    ]);
    ok(&o);
    let second: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let corrected = second["rms_before"].as_f64().unwrap();
    // Applying the matrix reproduces the fitted error up to 8-bit quantisation and clipping.
    assert!(corrected < before, "corrected {corrected} vs uncorrected {before}");
    assert!(
        corrected < after * 1.5 + 0.005,
        "corrected {corrected} vs fitted {after}"
    );
}

#[test]
fn help_shows_examples() {
    for cmd in ["reconstruct", "calibrate-color"] {
        let o = run(&[cmd, "--help"]);
        ok(&o);
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(text.contains("Examples:") && text.contains(cmd), "{cmd}");
    }
}

/// With neither --method nor --init, reconstruct uses the events-only default and says that a
/// known start gives more; with --frame-times it writes one frame at each truth time, so eval pairs
/// every truth frame; and every event read is either used or counted as left out by a stage (the
/// Poisson support test included).
#[test]
fn blind_default_frame_times_and_every_event_accounted_for() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    simulate(d, "stimulus:blobs", "48x40", "0.1", &["--realism", "typical"]);
    let (ev, truth) = (d.join("events.txt"), d.join("truth"));
    let stamps = truth.join("timestamps.txt");
    for method in [None, Some("poisson")] {
        let recon = d.join(format!("recon-{}", method.unwrap_or("default")));
        let summary = recon.with_extension("json");
        let mut args = vec!["reconstruct", s(&ev), "-o", s(&recon), "--frame-times", s(&stamps)];
        args.extend(["--summary-json", s(&summary), "-q"]);
        if let Some(m) = method {
            args.extend(["--method", m]);
        }
        ok(&run(&args));
        let j: serde_json::Value = serde_json::from_slice(&std::fs::read(&summary).unwrap()).unwrap();
        assert_eq!(j["method"], method.unwrap_or("complementary"));
        assert_eq!(j["init"], "gray");
        assert_eq!(j["init_is_guess"], true);
        let notes = j["notes"].to_string();
        assert!(notes.contains("--init aps"), "{notes}");
        assert_eq!(times(&recon), times(&truth));
        let dropped = j["dropped"].as_array().unwrap();
        let left_out: u64 = dropped.iter().map(|x| x["events"].as_u64().unwrap()).sum();
        assert_eq!(
            j["events_used"].as_u64().unwrap() + left_out,
            j["events_read"].as_u64().unwrap()
        );
        if method == Some("poisson") {
            let support = dropped
                .iter()
                .find(|x| x["stage"].as_str().unwrap().starts_with("poisson"));
            assert!(
                support.is_some_and(|x| x["events"].as_u64().unwrap() > 0),
                "{dropped:?}"
            );
        }
        let o = run(&["eval", "--truth", s(&truth), "--recon", s(&recon), "--json", "-q"]);
        ok(&o);
        let e: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(e["overall"]["frames_unmatched"], 0);
        assert_eq!(e["overall"]["frames_matched"], e["overall"]["truth_frames"]);
    }
}

/// A GIF whose frame count is known before writing (`--end`) and whose estimated size (frames ×
/// output pixels × 0.5 bytes) is over 20 MB is warned about before the first frame: the note comes
/// on stderr before the run's summary line, and is among the summary's notes; a small one is not.
#[test]
fn huge_gif_is_warned_about_before_writing() {
    let dir = tempfile::tempdir().unwrap();
    simulate(dir.path(), "stimulus:checker-wave", "24x16", "0.2", &[]);
    let ev = dir.path().join("events.txt");
    let gif = |name: &str, scale: &str| {
        let out = dir.path().join(name);
        let args = [
            "reconstruct",
            s(&ev),
            "-o",
            s(&out),
            "--bin-ms",
            "20",
            "--start",
            "0",
            "--end",
            "1",
        ];
        let o = run(&[&args[..], &["--scale", scale]].concat());
        ok(&o);
        stderr(&o)
    };
    // 51 frames of (24 × 48) × (16 × 48) pixels: about 22.6 MB.
    let err = gif("big.gif", "48");
    let warning = err
        .find("big.gif will be about 23 MB (51 frames of 884736 pixels)")
        .unwrap_or_else(|| panic!("{err}"));
    let summary = err.find(": 51 frames of 24x16").unwrap_or_else(|| panic!("{err}"));
    assert!(warning < summary, "{err}");
    assert!(
        err[summary..].contains("will be about 23 MB"),
        "also a note of the summary: {err}"
    );
    let err = gif("small.gif", "1");
    assert!(!err.contains("will be about"), "{err}");
}

/// A GIF of 2 ms bins played in real time (GIFs show at most 50 frames/s) holds every 10th bin,
/// and the summary says so and still counts every bin; with --playback-fps every bin is stored.
#[test]
fn gif_of_fine_bins_plays_in_real_time() {
    let dir = tempfile::tempdir().unwrap();
    simulate(dir.path(), "stimulus:checker-wave", "24x16", "0.5", &[]);
    let ev = dir.path().join("events.txt");
    let gif_frames = |p: &Path| {
        use image::AnimationDecoder;
        let f = std::io::BufReader::new(std::fs::File::open(p).unwrap());
        image::codecs::gif::GifDecoder::new(f).unwrap().into_frames().count()
    };
    let fast = dir.path().join("fast.gif");
    let o = run(&["reconstruct", s(&ev), "-o", s(&fast), "--bin-ms", "2", "--start", "0"]);
    ok(&o);
    let err = stderr(&o);
    let bins: usize = err
        .split(" frames of ")
        .next()
        .and_then(|l| l.rsplit(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("{err}"));
    assert!(bins >= 240, "{err}");
    assert!(
        err.contains("every 10th bin of 2 ms, in real time at 50.0 frames/s"),
        "{err}"
    );
    assert_eq!(gif_frames(&fast), bins.div_ceil(10));
    let slow = dir.path().join("slow.gif");
    ok(&run(&[
        "reconstruct",
        s(&ev),
        "-o",
        s(&slow),
        "--bin-ms",
        "2",
        "--start",
        "0",
        "--playback-fps",
        "25",
    ]));
    assert_eq!(gif_frames(&slow), bins);
}

/// Issue 16's "done when": a colour reconstruction from a bag with APS frames. One colour DAVIS
/// simulation with APS frames (50 frames/s for 0.3 s: 15 frames) is written as a ROS 1 bag and as AEDAT
/// 4. `info` finds the 15 frames in the bag, on `/dvs/image_raw`. `reconstruct --init aps` from the bag
/// that `convert` makes of the AEDAT 4 file (the same 8-bit frames at the same places in the stream)
/// writes exactly the frames the AEDAT 4 file gives; from the simulator's own bag (its 10-bit frames,
/// which AEDAT 4 rounds to 8 bits) it is at least as close to the truth, and far closer than without
/// the frames.
#[test]
fn colour_reconstruction_from_a_bag_with_aps_frames() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for out in ["sim.bag", "sim.aedat4"] {
        ok(&run(&[
            "simulate",
            "stimulus:blobs",
            "--sensor",
            "davis346-color",
            "--size",
            "64x48",
            "--duration",
            "0.3",
            "--aps-fps",
            "50",
            "--aps-exposure-us",
            "5000",
            "--seed",
            "7",
            "--save-frames",
            s(&d.join(format!("truth-{out}"))),
            "-o",
            s(&d.join(out)),
            "-q",
        ]));
    }
    let truth = d.join("truth-sim.bag");
    let o = run(&["info", s(&d.join("sim.bag")), "--json"]);
    ok(&o);
    let info: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(info["extras"]["frames"], 15, "{info}");
    assert_eq!(info["cfa"], "RG/GB");
    let image = info["topics"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["name"] == "/dvs/image_raw");
    assert_eq!(image.unwrap()["messages"], 15, "{info}");
    ok(&run(&[
        "convert",
        s(&d.join("sim.aedat4")),
        s(&d.join("conv.bag")),
        "-q",
    ]));
    let stamps = truth.join("timestamps.txt");
    let mut scores = std::collections::HashMap::new();
    for (input, aps) in [
        ("sim.aedat4", true),
        ("conv.bag", true),
        ("sim.bag", true),
        ("sim.bag", false),
    ] {
        let name = format!("rec-{}-{aps}", input.replace('.', "-"));
        let rec = d.join(&name);
        let summary = d.join(format!("{name}.json"));
        let input = d.join(input);
        let mut args = vec!["reconstruct", s(&input), "-o", s(&rec), "--frame-times", s(&stamps)];
        args.extend(["--summary-json", s(&summary), "-q"]);
        if aps {
            args.extend(["--init", "aps"]);
        }
        ok(&run(&args));
        let j: serde_json::Value = serde_json::from_slice(&std::fs::read(&summary).unwrap()).unwrap();
        assert_eq!(j["init"], if aps { "aps" } else { "gray" }, "{name}");
        let o = run(&["eval", "--truth", s(&truth), "--recon", s(&rec), "--json", "-q"]);
        ok(&o);
        let e: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(e["overall"]["frames_matched"], 301, "{name}");
        let score = |k: &str| e["overall"][k].as_f64().unwrap();
        scores.insert(name, (score("psnr"), score("ssim"), score("delta_e00_mean")));
    }
    // The converted bag reconstructs to the very files the AEDAT 4 one does.
    let (a, b) = (d.join("rec-sim-aedat4-true"), d.join("rec-conv-bag-true"));
    for sub in [
        "timestamps.txt",
        "frames/000000.png",
        "frames/000150.png",
        "frames/000300.png",
        "log/000300.npy",
    ] {
        assert!(
            std::fs::read(a.join(sub)).unwrap() == std::fs::read(b.join(sub)).unwrap(),
            "{sub} differs"
        );
    }
    let ours = scores["rec-sim-bag-true"];
    let aedat = scores["rec-sim-aedat4-true"];
    let blind = scores["rec-sim-bag-false"];
    assert!(
        ours.0 >= aedat.0 - 0.05 && ours.1 >= aedat.1 - 0.005,
        "{ours:?} vs {aedat:?}"
    );
    assert!(
        ours.0 > blind.0 + 10.0 && ours.2 < blind.2 / 4.0,
        "{ours:?} vs blind {blind:?}"
    );
}
