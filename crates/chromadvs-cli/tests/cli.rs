//! End-to-end tests of the `chromadvs` binary: real processes, real files, small sizes.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_chromadvs"))
}

fn run(args: &[&str]) -> Output {
    bin().args(args).output().expect("the chromadvs binary runs")
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 temp path")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn ok(o: &Output) {
    assert!(o.status.success(), "exit {:?}, stderr:\n{}", o.status.code(), stderr(o));
}

/// One parsed event file: `# key: value` header entries and `(t, x, y, p)` events.
struct Events {
    header: Vec<(String, String)>,
    events: Vec<(f64, u32, u32, u8)>,
}

impl Events {
    fn get(&self, key: &str) -> Option<&str> {
        self.header.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
    }
}

/// Reads a text event file, checking every line's syntax and that times never decrease.
fn read_events(path: &Path) -> Events {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut header = Vec::new();
    let mut events = Vec::new();
    let mut last_t = f64::NEG_INFINITY;
    for (i, line) in text.lines().enumerate() {
        if let Some(h) = line.strip_prefix("# ") {
            assert!(events.is_empty(), "header line {} after events", i + 1);
            if let Some((k, v)) = h.split_once(": ") {
                header.push((k.to_string(), v.to_string()));
            }
            continue;
        }
        let f: Vec<&str> = line.split(' ').collect();
        assert_eq!(f.len(), 4, "line {}: '{line}'", i + 1);
        assert_eq!(
            f[0].split_once('.').map(|(_, d)| d.len()),
            Some(6),
            "µs precision: '{line}'"
        );
        let t: f64 = f[0].parse().unwrap();
        let x: u32 = f[1].parse().unwrap();
        let y: u32 = f[2].parse().unwrap();
        let p: u8 = f[3].parse().unwrap();
        assert!(p <= 1, "line {}: polarity {p}", i + 1);
        assert!(t >= last_t, "line {}: time {t} before {last_t}", i + 1);
        last_t = t;
        events.push((t, x, y, p));
    }
    Events { header, events }
}

/// Asserts a failed run: the exit code, one stderr line naming `needle`, nothing at `out`.
fn assert_fails(o: &Output, code: i32, needle: &str, out: &Path) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(code), "stderr: {err}");
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(lines.len(), 1, "one line expected: {err}");
    assert!(lines[0].starts_with("chromadvs: error: "), "{err}");
    assert!(lines[0].contains(needle), "'{needle}' missing from: {err}");
    assert!(!out.exists(), "{} left behind", out.display());
    if let Ok(entries) = std::fs::read_dir(out.parent().unwrap()) {
        for e in entries {
            let name = e.unwrap().file_name().to_string_lossy().into_owned();
            assert!(!name.ends_with(".partial"), "temporary file {name} left behind");
        }
    }
}

/// Writes an RGB PNG of `w`×`h` whose content moves with `k`.
fn png(path: &Path, w: u32, h: u32, k: u32) {
    image::RgbImage::from_fn(w, h, |x, y| {
        let v = (((x + 2 * k) * 255) / (w + 8)) as u8;
        image::Rgb([v, 255 - v, ((y * 255) / h) as u8])
    })
    .save(path)
    .unwrap();
}

fn png_folder(dir: &Path, n: u32, w: u32, h: u32) {
    std::fs::create_dir_all(dir).unwrap();
    for k in 0..n {
        png(&dir.join(format!("f{k}.png")), w, h, k);
    }
}

const SMALL: [&str; 4] = ["--size", "16x12", "--duration", "0.05"];

#[test]
fn every_stimulus_to_text() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["rainbow", "blobs", "checker"] {
        let out = dir.path().join(format!("{name}.txt"));
        let spec = format!("stimulus:{name}");
        let mut args = vec!["simulate", spec.as_str(), "-o", s(&out)];
        args.extend(SMALL);
        let o = run(&args);
        ok(&o);
        let ev = read_events(&out);
        assert_eq!(ev.get("cfa"), Some("RG/BW"), "{name}");
        assert_eq!(ev.get("sensor"), Some("sdavis192"));
        assert_eq!(ev.get("theta_on"), Some("0.25"));
        assert_eq!(ev.get("theta_off"), Some("0.2"));
        assert_eq!((ev.get("width"), ev.get("height")), (Some("16"), Some("12")));
        for key in [
            "log_eps",
            "input_gamma",
            "seed",
            "primaries_nm",
            "qe_source",
            "realism",
            "refractory_us",
        ] {
            assert!(ev.get(key).is_some(), "{name}: header lacks {key}");
        }
        assert!(!ev.events.is_empty(), "{name}: no events");
        assert!(ev.events.iter().all(|e| e.1 < 16 && e.2 < 12 && e.0 <= 0.05 + 1e-6));
        // The summary names every CFA channel.
        let err = stderr(&o);
        for ch in ["R", "G", "B", "W"] {
            assert!(err.contains(&format!("events {ch}:")), "{err}");
        }
        assert!(err.contains("Mpixel/s") && err.contains("events/s"), "{err}");
    }
}

#[test]
fn same_seed_same_bytes_on_one_and_two_threads() {
    let dir = tempfile::tempdir().unwrap();
    let go = |threads: &str, seed: &str, name: &str| -> Vec<u8> {
        let out = dir.path().join(name);
        let o = run(&[
            "simulate",
            "stimulus:blobs",
            "-o",
            s(&out),
            "--realism",
            "typical",
            "--seed",
            seed,
            "--threads",
            threads,
            "--size",
            "32x32",
            "--duration",
            "0.2",
            "--fps",
            "200",
        ]);
        ok(&o);
        std::fs::read(&out).unwrap()
    };
    let a = go("1", "7", "a.txt");
    let b = go("2", "7", "b.txt");
    assert!(a == b, "seed 7 differs between 1 and 2 threads");
    let c = go("2", "8", "c.txt");
    assert!(a != c, "another seed should change the noise");
    assert!(String::from_utf8_lossy(&a).contains("# realism: typical\n"));
}

#[test]
fn config_file_equals_flags_and_flags_override_it() {
    let dir = tempfile::tempdir().unwrap();
    let by_flags = dir.path().join("flags.txt");
    let o = run(&[
        "simulate",
        "stimulus:rainbow",
        "-o",
        s(&by_flags),
        "--sensor",
        "davis346-color",
        "--theta-on",
        "0.3",
        "--theta-off",
        "0.25",
        "--sigma-theta",
        "0.02",
        "--seed",
        "3",
        "--size",
        "16x12",
        "--duration",
        "0.05",
        "--fps",
        "500",
        "--input-gamma",
        "linear",
        "--log-eps",
        "0.01",
        "--primaries-nm",
        "640,520,460",
        "--shot-hz",
        "2",
    ]);
    ok(&o);
    let cfg = dir.path().join("run.toml");
    std::fs::write(
        &cfg,
        "input = \"stimulus:rainbow\"\noutput = \"cfg.txt\"\nsensor = \"davis346-color\"\ntheta_on = 0.3\n\
         theta_off = 0.25\nsigma_theta = 0.02\nseed = 9\nsize = \"16x12\"\nduration = 0.05\nfps = 500.0\n\
         input_gamma = \"linear\"\nlog_eps = 0.01\nprimaries_nm = [640, 520, 460]\nshot_hz = 2.0\n",
    )
    .unwrap();
    // The file says seed 9; the flag's seed 3 wins. The output path is relative to the file.
    let o = run(&["simulate", "--config", s(&cfg), "--seed", "3", "--quiet"]);
    ok(&o);
    assert!(stderr(&o).is_empty(), "--quiet prints nothing: {}", stderr(&o));
    let a = std::fs::read(&by_flags).unwrap();
    let b = std::fs::read(dir.path().join("cfg.txt")).unwrap();
    assert!(!read_events(&by_flags).events.is_empty());
    assert!(a == b, "config and flags differ");

    // Unknown keys in a config file are errors naming the file and line.
    std::fs::write(&cfg, "input = \"stimulus:rainbow\"\nthreshold = 0.3\n").unwrap();
    let out = dir.path().join("x.txt");
    let o = run(&["simulate", "--config", s(&cfg), "-o", s(&out)]);
    assert_fails(&o, 1, "run.toml: line 2", &out);
}

#[test]
fn sensor_toml_round_trip_gives_identical_output() {
    let dir = tempfile::tempdir().unwrap();
    let o = run(&["sensors", "show", "sdavis192"]);
    ok(&o);
    let toml = dir.path().join("f.toml");
    std::fs::write(&toml, &o.stdout).unwrap();
    let a = dir.path().join("a.txt");
    let b = dir.path().join("b.txt");
    let mut args_a = vec!["simulate", "stimulus:checker", "-o", s(&a), "--sensor", "sdavis192"];
    args_a.extend(SMALL);
    let mut args_b = vec!["simulate", "stimulus:checker", "-o", s(&b), "--sensor", s(&toml)];
    args_b.extend(SMALL);
    ok(&run(&args_a));
    ok(&run(&args_b));
    assert!(std::fs::read(&a).unwrap() == std::fs::read(&b).unwrap());

    // The QE CSV reads back through --qe.
    let o = run(&["sensors", "show", "sdavis192", "--qe-csv"]);
    ok(&o);
    let csv = String::from_utf8(o.stdout).unwrap();
    assert!(csv.starts_with("wavelength_nm,R,G,B,W\n"), "{csv}");
    let qe = dir.path().join("qe.csv");
    std::fs::write(&qe, &csv).unwrap();
    let c = dir.path().join("c.txt");
    let mut args_c = vec!["simulate", "stimulus:checker", "-o", s(&c), "--qe", s(&qe)];
    args_c.extend(SMALL);
    ok(&run(&args_c));
    let (ea, ec) = (read_events(&a), read_events(&c));
    assert_eq!(ea.events, ec.events, "same curves, same events");
    assert_eq!(ec.get("qe_source"), Some(s(&qe)));

    let o = run(&["sensors"]);
    ok(&o);
    let list = String::from_utf8(o.stdout).unwrap();
    for want in [
        "sdavis192",
        "188x192",
        "RG/BW",
        "davis346-color",
        "346x260",
        "RG/GB",
        "QE borrowed from SDAVIS192",
        "mono",
    ] {
        assert!(list.contains(want), "{want} missing from:\n{list}");
    }
}

#[test]
fn save_frames_layout() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("e.txt");
    let truth = dir.path().join("truth");
    ok(&run(&[
        "simulate",
        "stimulus:blobs",
        "-o",
        s(&out),
        "--size",
        "8x6",
        "--duration",
        "0.01",
        "--save-frames",
        s(&truth),
    ]));
    let times = std::fs::read_to_string(truth.join("timestamps.txt")).unwrap();
    let n = times.lines().count();
    assert_eq!(n, 11, "1000 fps for 10 ms: 11 frames");
    for i in 0..n {
        assert!(truth.join(format!("frames/{i:06}.png")).is_file(), "frame {i}");
        let npy = std::fs::read(truth.join(format!("log/{i:06}.npy"))).unwrap();
        assert!(npy.starts_with(b"\x93NUMPY"), "log {i}");
    }
    assert!(!truth.join(format!("frames/{n:06}.png")).exists());
    let img = image::open(truth.join("frames/000000.png")).unwrap();
    assert_eq!((img.width(), img.height()), (8, 6));
}

#[test]
fn png_folder_with_fps_takes_the_input_size_or_resizes_to_the_sensor() {
    let dir = tempfile::tempdir().unwrap();
    let frames = dir.path().join("frames");
    png_folder(&frames, 6, 20, 10);
    let out = dir.path().join("e.txt");
    let o = run(&["simulate", s(&frames), "--fps", "100", "-o", s(&out)]);
    ok(&o);
    let ev = read_events(&out);
    assert_eq!((ev.get("width"), ev.get("height")), (Some("20"), Some("10")));
    assert!(!ev.events.is_empty());
    assert!(
        ev.events.iter().all(|e| e.0 <= 0.05 + 1e-6),
        "6 frames at 100 fps end at 0.05 s"
    );
    assert!(stderr(&o).contains("input's size"), "{}", stderr(&o));

    let out2 = dir.path().join("r.txt");
    ok(&run(&[
        "simulate",
        s(&frames),
        "--fps",
        "100",
        "--resize",
        "sensor",
        "-o",
        s(&out2),
    ]));
    let ev = read_events(&out2);
    assert_eq!((ev.get("width"), ev.get("height")), (Some("188"), Some("192")));
}

/// A 176 × 144 input (CIF, aspect 1.222) resized to the SDAVIS192's 188 × 192 (0.979) is stretched
/// by 25 %: the summary says so; `--resize-fit crop` and `pad` keep the aspect ratio and say nothing.
#[test]
fn resize_to_another_aspect_ratio_is_noted_or_kept() {
    let dir = tempfile::tempdir().unwrap();
    let frames = dir.path().join("cif");
    png_folder(&frames, 3, 176, 144);
    let out = dir.path().join("e.txt");
    let base = [
        "simulate",
        s(&frames),
        "--fps",
        "100",
        "--resize",
        "sensor",
        "-o",
        s(&out),
        "--overwrite",
    ];
    let o = run(&base);
    ok(&o);
    let err = stderr(&o);
    assert!(
        err.contains("stretches the input from 176x144") && err.contains("188x192"),
        "{err}"
    );
    for fit in ["crop", "pad"] {
        let o = run(&[&base[..], &["--resize-fit", fit]].concat());
        ok(&o);
        assert!(!stderr(&o).contains("stretches"), "{}", stderr(&o));
        let ev = read_events(&out);
        assert_eq!((ev.get("width"), ev.get("height")), (Some("188"), Some("192")));
    }
    let o = run(&[&base[..], &["--resize-fit", "squash"]].concat());
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--resize-fit"), "{}", stderr(&o));
}

#[test]
fn aps_frames_to_a_folder_and_not_into_a_text_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("e.txt");
    let aps = dir.path().join("aps");
    ok(&run(&[
        "simulate",
        "stimulus:checker",
        "-o",
        s(&out),
        "--size",
        "8x8",
        "--duration",
        "0.1",
        "--aps-fps",
        "50",
        "--aps-exposure-us",
        "5000",
        "--aps-dir",
        s(&aps),
    ]));
    assert!(aps.join("000000.png").is_file());
    assert!(
        std::fs::read_to_string(aps.join("timestamps.txt"))
            .unwrap()
            .lines()
            .count()
            >= 2
    );
    assert!(read_events(&out).get("aps_fps") == Some("50"));

    let out = dir.path().join("f.txt");
    let o = run(&[
        "simulate",
        "stimulus:checker",
        "-o",
        s(&out),
        "--size",
        "8x8",
        "--aps-fps",
        "50",
    ]);
    assert_fails(&o, 2, "--aps-dir", &out);
}

#[test]
fn summary_json_counts_the_events() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("e.txt");
    let json = dir.path().join("s.json");
    let mut args = vec![
        "simulate",
        "stimulus:checker",
        "-o",
        s(&out),
        "--summary-json",
        s(&json),
    ];
    args.extend(SMALL);
    ok(&run(&args));
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let n = read_events(&out).events.len() as u64;
    assert_eq!(v["events_total"].as_u64(), Some(n));
    assert_eq!(v["channels"].as_array().unwrap().len(), 4);
    assert_eq!(v["run"]["frames"].as_u64(), Some(51));
}

#[test]
fn corrupt_image_in_folder() {
    let dir = tempfile::tempdir().unwrap();
    let frames = dir.path().join("frames");
    png_folder(&frames, 3, 8, 6);
    std::fs::write(frames.join("f3.png"), b"\x89PNG\r\n\x1a\nnot really a png").unwrap();
    let out = dir.path().join("e.txt");
    let o = run(&["simulate", s(&frames), "--fps", "10", "-o", s(&out)]);
    assert_fails(&o, 1, "f3.png", &out);
}

#[test]
fn truncated_and_unreadable_images_in_folder() {
    let dir = tempfile::tempdir().unwrap();
    let frames = dir.path().join("frames");
    png_folder(&frames, 3, 8, 6);
    let f1 = frames.join("f1.png");
    let bytes = std::fs::read(&f1).unwrap();
    std::fs::write(&f1, &bytes[..bytes.len() / 2]).unwrap();
    let out = dir.path().join("e.txt");
    let o = run(&["simulate", s(&frames), "--fps", "10", "-o", s(&out)]);
    assert_fails(&o, 1, "f1.png", &out);

    // No read permission. Root may read anything, so as root the command runs as user nobody
    // (setpriv, util-linux), for whom the mode-000 file is unreadable.
    std::fs::write(&f1, &bytes).unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&f1, std::fs::Permissions::from_mode(0o000)).unwrap();
    let args = ["simulate", s(&frames), "--fps", "10", "-o", s(&out)];
    let o = if std::fs::read(&f1).is_err() {
        run(&args)
    } else if Path::new("/usr/bin/setpriv").exists() {
        std::fs::set_permissions(dir.path(), std::fs::Permissions::from_mode(0o777)).unwrap();
        Command::new("/usr/bin/setpriv")
            .args(["--reuid=65534", "--regid=65534", "--clear-groups"])
            .arg(env!("CARGO_BIN_EXE_chromadvs"))
            .args(args)
            .output()
            .expect("setpriv runs")
    } else {
        chromadvs::test_skips::skip("the permission case: this user can read a mode-000 file and setpriv is missing");
        return;
    };
    assert_fails(&o, 1, "f1.png", &out);
}

#[test]
fn frames_of_different_sizes() {
    let dir = tempfile::tempdir().unwrap();
    let frames = dir.path().join("frames");
    png_folder(&frames, 2, 8, 6);
    png(&frames.join("f2.png"), 6, 6, 2);
    let out = dir.path().join("e.txt");
    let o = run(&["simulate", s(&frames), "--fps", "10", "-o", s(&out)]);
    assert_fails(&o, 1, "f2.png", &out);
    assert!(stderr(&o).contains("6x6"), "{}", stderr(&o));
}

#[test]
fn non_increasing_timestamps() {
    let dir = tempfile::tempdir().unwrap();
    let frames = dir.path().join("frames");
    png_folder(&frames, 3, 8, 6);
    std::fs::write(frames.join("timestamps.txt"), "0.0\n0.1\n0.1\n").unwrap();
    let out = dir.path().join("e.txt");
    let o = run(&["simulate", s(&frames), "-o", s(&out)]);
    assert_fails(&o, 1, "timestamps.txt", &out);
    assert!(stderr(&o).contains("line 3"), "{}", stderr(&o));
}

#[test]
fn bad_cfa_in_sensor_toml() {
    let dir = tempfile::tempdir().unwrap();
    let o = run(&["sensors", "show", "mono"]);
    ok(&o);
    let text = String::from_utf8(o.stdout)
        .unwrap()
        .replace("cfa = \"W\"", "cfa = \"RQ/GB\"");
    let toml = dir.path().join("bad_cfa.toml");
    std::fs::write(&toml, text).unwrap();
    let out = dir.path().join("e.txt");
    let o = run(&[
        "simulate",
        "stimulus:checker",
        "--sensor",
        s(&toml),
        "-o",
        s(&out),
        "--size",
        "8x8",
    ]);
    assert_fails(&o, 1, "bad_cfa.toml", &out);
    assert!(stderr(&o).contains("'Q'"), "{}", stderr(&o));
}

#[test]
fn malformed_qe_csv() {
    let dir = tempfile::tempdir().unwrap();
    let qe = dir.path().join("bad_qe.csv");
    std::fs::write(&qe, "wavelength_nm,R,G,B,W\n300,0.1,0.1,0.1,0.1\n310,0.2,abc,0.2,0.2\n").unwrap();
    let out = dir.path().join("e.txt");
    let o = run(&[
        "simulate",
        "stimulus:checker",
        "--qe",
        s(&qe),
        "-o",
        s(&out),
        "--size",
        "8x8",
    ]);
    assert_fails(&o, 1, "bad_qe.csv", &out);
    assert!(stderr(&o).contains("line 3"), "{}", stderr(&o));
}

#[test]
fn negative_thresholds() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("e.txt");
    let o = run(&["simulate", "stimulus:checker", "-o", s(&out), "--theta-on", "-0.2"]);
    assert_fails(&o, 2, "--theta-on", &out);
    let o = run(&["simulate", "stimulus:checker", "-o", s(&out), "--theta-off=-1"]);
    assert_fails(&o, 2, "--theta-off", &out);

    let text = String::from_utf8(run(&["sensors", "show", "sdavis192"]).stdout)
        .unwrap()
        .replace("theta_off = 0.2", "theta_off = -0.2");
    let toml = dir.path().join("neg.toml");
    std::fs::write(&toml, text).unwrap();
    let o = run(&["simulate", "stimulus:checker", "--sensor", s(&toml), "-o", s(&out)]);
    assert_fails(&o, 1, "neg.toml", &out);
    assert!(stderr(&o).contains("theta_off"), "{}", stderr(&o));
}

#[test]
fn usage_errors_are_one_line_with_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("e.txt");
    let xyz = dir.path().join("e.xyz");
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["simulate", "stimulus:checker", "-o", s(&out), "--no-such-flag"],
            "--no-such-flag",
        ),
        (vec!["simulate", "stimulus:checker"], "-o"),
        (vec!["simulate", "stimulus:nope", "-o", s(&out)], "stimulus:rainbow"),
        (
            vec!["simulate", "stimulus:checker", "-o", s(&out), "--realism", "perfect"],
            "--realism",
        ),
        (
            vec!["simulate", "stimulus:checker", "-o", s(&out), "--size", "12"],
            "--size",
        ),
        (
            vec!["simulate", "stimulus:checker", "-o", s(&out), "--threads", "0"],
            "--threads",
        ),
        (
            vec!["simulate", "stimulus:checker", "-o", s(&out), "--sensor", "nikon"],
            "sdavis192",
        ),
        (vec!["simulate", "stimulus:checker", "-o", s(&xyz)], "xyz"),
        (
            vec!["simulate", "stimulus:checker", "-o", s(&out), "--theta-on", "x"],
            "--theta-on",
        ),
    ];
    for (args, needle) in cases {
        let o = run(&args);
        assert_fails(&o, 2, needle, &out);
    }
    let missing = dir.path().join("missing.mp4");
    let o = run(&["simulate", s(&missing), "-o", s(&out)]);
    assert_fails(&o, 1, "missing.mp4", &out);
}

#[test]
fn help_and_version() {
    let o = run(&["--version"]);
    ok(&o);
    assert!(String::from_utf8_lossy(&o.stdout).starts_with("chromadvs "));
    for cmd in [&["simulate", "--help"][..], &["sensors", "--help"][..], &["--help"][..]] {
        let o = run(cmd);
        ok(&o);
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(text.contains("Examples:"), "{cmd:?}:\n{text}");
    }
    let text = String::from_utf8(run(&["simulate", "--help"]).stdout).unwrap();
    for flag in [
        "--theta-on",
        "--sigma-theta-off",
        "--hot-pixel-hz",
        "--aps-dir",
        "--save-frames",
        "--config",
        "--resize",
        "--primaries-nm",
        "--input-gamma",
    ] {
        assert!(text.contains(flag), "{flag} missing from help");
    }
}

/// The shared test data folder (`../../../shared` from this crate), if present.
fn shared() -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared");
    p.is_dir().then_some(p)
}

#[test]
fn carphone_video() {
    let Some(shared) = shared() else {
        chromadvs::test_skips::skip("skipping: no shared data folder next to the repository");
        return;
    };
    let video = shared.join("data/video/carphone_pristine.mp4");
    if !video.is_file() {
        chromadvs::test_skips::skip(&format!("skipping: {} is missing", video.display()));
        return;
    }
    if Command::new("ffmpeg").arg("-version").output().is_err() {
        chromadvs::test_skips::skip("skipping: ffmpeg is not installed (apt-get install ffmpeg)");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("car.txt");
    let o = run(&[
        "simulate",
        s(&video),
        "--resize",
        "88x72",
        "--duration",
        "0.5",
        "-o",
        s(&out),
    ]);
    ok(&o);
    let ev = read_events(&out);
    assert_eq!((ev.get("width"), ev.get("height")), (Some("88"), Some("72")));
    assert!(ev.get("input").unwrap().starts_with("video "));
    assert!(ev.events.len() > 100, "{} events", ev.events.len());
    assert!(ev.events.last().unwrap().0 - ev.events[0].0 <= 0.5 + 1e-6);
}

/// Every command the README shows runs as written after its quick start: the quick start puts the
/// built binary on PATH, and every `chromadvs SUBCOMMAND` in its code (inline code and sh blocks)
/// names a real subcommand (its --help runs).
#[test]
fn readme_commands_exist() {
    let readme = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../README.md")).unwrap();
    assert!(readme.contains("export PATH=\"$PWD/target/release:$PATH\""));
    let mut commands: Vec<String> = Vec::new();
    let mut in_sh = false;
    for line in readme.lines() {
        if line.starts_with("```") {
            in_sh = line == "```sh";
            continue;
        }
        let code: Vec<&str> = if in_sh {
            vec![line.trim()]
        } else {
            line.split('`').skip(1).step_by(2).collect()
        };
        for c in code {
            if let Some(rest) = c.strip_prefix("chromadvs ") {
                let word: String = rest
                    .chars()
                    .take_while(|ch| ch.is_ascii_lowercase() || *ch == '-')
                    .collect();
                if !word.is_empty() {
                    commands.push(word);
                }
            }
        }
    }
    commands.sort();
    commands.dedup();
    assert!(commands.len() >= 10, "{commands:?}");
    for w in &commands {
        let o = run(&[w, "--help"]);
        assert!(
            o.status.success(),
            "README shows `chromadvs {w}`, which is not a command: {}",
            stderr(&o)
        );
    }
}
