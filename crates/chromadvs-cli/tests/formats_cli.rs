//! End-to-end tests of `chromadvs info` and `chromadvs convert`: the real recordings decode to the counts in
//! `../shared/data/real/README.md`, conversions through every format keep every event, and bad input gives a
//! one-line error with a meaningful exit code.

mod common;

use common::{ok, real_sample, run};
use std::path::Path;

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

fn info_json(path: &Path, extra: &[&str]) -> serde_json::Value {
    let mut args = vec!["info", s(path), "--json"];
    args.extend_from_slice(extra);
    let o = run(&args);
    ok(&o);
    serde_json::from_slice(&o.stdout).expect("info --json prints JSON")
}

/// (file, events, ON, first t, width, height, x max, y max) from the README of the real recordings.
type Expected = (&'static str, u64, u64, i64, u64, u64, u64, u64);
const REAL: &[Expected] = &[
    (
        "dvxplorer_sample.aedat4",
        111_954,
        55_023,
        1_605_537_493_718_345,
        320,
        240,
        319,
        239,
    ),
    ("gen3_evt2.raw", 521_252, 185_861, 913_716_224, 640, 480, 639, 479),
    ("gen41_evt3.raw", 219_596, 115_532, 11_718_656, 1280, 720, 1279, 719),
    ("ncars_sample.dat", 2_009, 1_350, 0, 0, 0, 77, 41),
];

#[test]
fn info_reports_the_real_recordings_counts() {
    for &(name, events, on, t_first, w, h, xmax, ymax) in REAL {
        let Some(p) = real_sample(name) else { return };
        let j = info_json(&p, &[]);
        assert_eq!(j["events"], events, "{name} events");
        assert_eq!(j["on"], on, "{name} ON");
        assert_eq!(j["off"], events - on, "{name} OFF");
        assert_eq!(j["t_first_us"], t_first, "{name} first t");
        assert_eq!(j["x_max"], xmax, "{name} x max");
        assert_eq!(j["y_max"], ymax, "{name} y max");
        if w > 0 {
            assert_eq!(
                (j["width"].as_u64(), j["height"].as_u64()),
                (Some(w), Some(h)),
                "{name} size"
            );
        }
        assert_eq!(j["cfa"], "W", "{name}: no CFA metadata means mono");
        assert_eq!(j["per_channel"]["W"]["events"], events);
        for key in ["format", "t_last_us"] {
            assert!(j.get(key).is_some(), "{name}: key {key}");
        }
    }
    if let Some(p) = real_sample("dvxplorer_sample.aedat4") {
        let j = info_json(&p, &[]);
        assert_eq!(j["t_last_us"], 1_605_537_494_308_262i64);
        assert_eq!(j["format"], "aedat4");
    }
    if let Some(p) = real_sample("gen3_evt2.raw") {
        assert_eq!(info_json(&p, &[])["t_last_us"], 913_812_095);
    }
}

/// Converting a real recording through every format and back gives the same counts and times.
#[test]
fn conversions_through_every_format_keep_every_event() {
    let Some(src) = real_sample("gen3_evt2.raw") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let reference = info_json(&src, &[]);
    let targets: &[(&str, &[&str])] = &[
        ("a.txt", &[]),
        ("a.csv", &[]),
        ("a.aedat", &["--format", "aedat2"]),
        ("a3.aedat", &["--format", "aedat3"]),
        ("a.aedat4", &[]),
        ("a2.raw", &["--format", "evt2"]),
        ("a3.raw", &[]),
        ("a.dat", &[]),
        ("a.h5", &[]),
        ("a_v2e.h5", &["--format", "h5-v2e"]),
        ("a_dsec.h5", &["--format", "h5-dsec"]),
        ("a.npy", &[]),
        ("a.npz", &[]),
    ];
    for (file, extra) in targets {
        let out = dir.path().join(file);
        let mut args = vec!["convert", s(&src), s(&out), "--quiet"];
        args.extend_from_slice(extra);
        ok(&run(&args));
        // Some formats hold no geometry; give it back as a user would.
        let j = info_json(&out, &["--sensor-size", "640x480"]);
        for key in [
            "events",
            "on",
            "off",
            "t_first_us",
            "t_last_us",
            "x_max",
            "y_max",
            "backward_steps",
        ] {
            assert_eq!(j[key], reference[key], "{file}: {key}");
        }
    }
}

#[test]
fn convert_cuts_a_time_window() {
    let Some(src) = real_sample("gen3_evt2.raw") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("cut.npy");
    ok(&run(&[
        "convert",
        s(&src),
        s(&out),
        "--start-us",
        "913750000",
        "--end-us",
        "913760000",
        "--quiet",
    ]));
    let j = info_json(&out, &["--sensor-size", "640x480"]);
    let first = j["t_first_us"].as_i64().unwrap();
    let last = j["t_last_us"].as_i64().unwrap();
    assert!(first >= 913_750_000 && last < 913_760_000, "{first} … {last}");
    assert!(j["events"].as_u64().unwrap() > 1000);
}

#[test]
fn bad_inputs_give_one_line_errors_and_exit_codes() {
    let dir = tempfile::tempdir().unwrap();
    let garbage = dir.path().join("garbage.aedat4");
    std::fs::write(&garbage, b"#!AER-DAT4.0\r\n\xff\xff\xff\x7f garbage").unwrap();
    let o = run(&["info", s(&garbage)]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("garbage.aedat4"), "{err}");

    let missing = dir.path().join("missing.raw");
    let o = run(&["info", s(&missing)]);
    assert_eq!(o.status.code(), Some(1));

    let o = run(&["convert", s(&garbage), s(&dir.path().join("x.aedat"))]);
    assert_eq!(o.status.code(), Some(2), "ambiguous .aedat output is a usage error");
    let o = run(&[
        "convert",
        s(&garbage),
        s(&dir.path().join("x.h5")),
        "--format",
        "nonsense",
    ]);
    assert_eq!(o.status.code(), Some(2));
    if let Some(src) = real_sample("ncars_sample.dat") {
        let out = dir.path().join("never.raw");
        let o = run(&["convert", s(&src), s(&out), "--start-us", "50", "--end-us", "10"]);
        assert_eq!(o.status.code(), Some(2));
        assert!(!out.exists());
    }
    // A failed conversion leaves nothing under the final name.
    let out = dir.path().join("out.h5");
    let o = run(&["convert", s(&garbage), s(&out)]);
    assert_eq!(o.status.code(), Some(1));
    assert!(!out.exists());
    assert!(
        std::fs::read_dir(dir.path())
            .unwrap()
            .all(|e| !e.unwrap().file_name().to_string_lossy().ends_with(".partial")),
        "no temporary file left"
    );
}

/// The simulator writes every format, and info reads the CFA back where the format records it.
#[test]
fn simulator_writes_every_format_with_its_cfa() {
    let dir = tempfile::tempdir().unwrap();
    for (file, extra, keeps_cfa) in [
        ("e.txt", vec![], true),
        ("e.aedat4", vec![], true),
        ("e.aedat", vec!["--format", "aedat2"], true),
        ("e3.aedat", vec!["--format", "aedat3"], true),
        ("e.raw", vec![], true),
        ("e2.raw", vec!["--format", "evt2"], true),
        ("e.dat", vec![], true),
        ("e.h5", vec![], true),
        ("e.npz", vec![], true),
        ("e.npy", vec![], false),
        ("e.csv", vec![], false),
    ] {
        let out = dir.path().join(file);
        let mut args = vec![
            "simulate",
            "stimulus:rainbow",
            "-o",
            s(&out),
            "--quiet",
            "--duration",
            "0.2",
        ];
        args.extend(extra.iter().copied());
        ok(&run(&args));
        let j = info_json(&out, &["--sensor-size", "32x32"]);
        assert!(j["events"].as_u64().unwrap() > 100, "{file}");
        if keeps_cfa {
            assert_eq!(j["cfa"], "RG/BW", "{file} records the CFA");
            assert_eq!(j["per_channel"].as_object().unwrap().len(), 4, "{file}");
        }
    }
}

/// `info` lists the channels in the order `simulate` prints them (R G B W), and times meant to the
/// microsecond print as such (3.970536, not 3.9705359999999996).
#[test]
fn info_channel_order_and_microsecond_times() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("e.txt");
    ok(&run(&[
        "simulate",
        "stimulus:checker",
        "--size",
        "24x24",
        "--duration",
        "0.2",
        "-q",
        "-o",
        s(&out),
    ]));
    let o = run(&["info", s(&out), "--json"]);
    ok(&o);
    let text = String::from_utf8(o.stdout).unwrap();
    let pos = |k: &str| {
        text.find(&format!("\"{k}\": {{"))
            .unwrap_or_else(|| panic!("{k} in {text}"))
    };
    assert!(
        pos("R") < pos("G") && pos("G") < pos("B") && pos("B") < pos("W"),
        "{text}"
    );
    let j: serde_json::Value = serde_json::from_str(&text).unwrap();
    let d = j["duration_s"].as_f64().unwrap();
    let us = (j["t_max_us"].as_i64().unwrap() - j["t_min_us"].as_i64().unwrap()) as f64;
    assert_eq!(d, us / 1e6);
    let printed = text
        .split("\"duration_s\": ")
        .nth(1)
        .unwrap()
        .split([',', '\n'])
        .next()
        .unwrap();
    assert!(printed.split('.').nth(1).unwrap_or("").len() <= 6, "{printed}");
    let o = run(&["info", s(&out)]);
    let t = String::from_utf8(o.stdout).unwrap();
    let line = |c: &str| t.find(&format!("  {c}: ")).unwrap_or_else(|| panic!("{c} in {t}"));
    assert!(
        line("R") < line("G") && line("G") < line("B") && line("B") < line("W"),
        "{t}"
    );
}
