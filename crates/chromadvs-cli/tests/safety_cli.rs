//! Never losing a user's data (issue 12): what happens at output paths (devices, FIFOs, links, existing and
//! read-only files, inputs), concurrent runs, folder outputs, signals, memory bounds, detection by content,
//! escaped messages, IMU and trigger streams in `convert`, and option validation. Everything runs in
//! temporary folders; `mknod` and `mkfifo` only inside them (skipped, with a SKIP line, where the platform
//! does not allow it).

mod common;

use common::{bin, ok, run, s};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Asserts exit `code` and that stderr names every needle.
fn fails(o: &Output, code: i32, needles: &[&str]) -> String {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(code), "stderr: {err}");
    for n in needles {
        assert!(err.contains(n), "'{n}' missing from: {err}");
    }
    err
}

/// The names in `dir`, sorted (hidden temporary files included).
fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// True when `dir` holds a temporary file or folder of ours.
fn has_temporaries(dir: &Path) -> bool {
    names(dir)
        .iter()
        .any(|n| n.ends_with(".partial") || n.ends_with(".spool"))
}

/// A small simulated event file (32x32 checker, 0.2 s) at `path`.
fn events(path: &Path) {
    ok(&run(&[
        "simulate",
        "stimulus:checker",
        "--duration",
        "0.2",
        "-q",
        "-o",
        s(path),
    ]));
}

/// Runs the binary with an address-space limit of `bytes` (what `prlimit --as` sets).
#[cfg(unix)]
fn run_limited(args: &[&str], bytes: u64) -> Output {
    use std::os::unix::process::CommandExt;
    let mut c = bin();
    c.args(args);
    // SAFETY: setrlimit is async-signal-safe and touches only the child's own limits.
    unsafe {
        c.pre_exec(move || {
            let lim = libc::rlimit {
                rlim_cur: bytes as libc::rlim_t,
                rlim_max: bytes as libc::rlim_t,
            };
            if libc::setrlimit(libc::RLIMIT_AS, &lim) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    c.output().unwrap()
}

/// A memory-bound run must end with a clean error: an exit code of 1 or 2, one error line, never an
/// abort (134) or a kill by signal.
fn clean_refusal(o: &Output, code: i32, needles: &[&str]) {
    let err = fails(o, code, needles);
    assert!(!err.contains("memory allocation"), "{err}");
    assert_eq!(
        err.lines().filter(|l| l.starts_with("chromadvs: error:")).count(),
        1,
        "{err}"
    );
}

/// Makes a FIFO at `path`, or None (with a SKIP line) where the platform does not allow it.
fn mkfifo(path: &Path) -> Option<()> {
    match Command::new("mkfifo").arg(path).status() {
        Ok(st) if st.success() => Some(()),
        _ => {
            chromadvs::test_skips::skip("mkfifo is not available here; the FIFO checks did not run");
            None
        }
    }
}

// ---------------------------------------------------------------------------------------------------------
// Item 1: what is at the output path

#[cfg(unix)]
#[test]
fn a_device_node_at_the_output_is_written_not_replaced() {
    use std::os::unix::fs::FileTypeExt;
    let dir = tempfile::tempdir().unwrap();
    let x = dir.path().join("x.txt");
    // The null device's numbers (character 1, 3), made inside the test's own folder.
    let made = Command::new("mknod")
        .args(["-m", "666", s(&x), "c", "1", "3"])
        .stderr(Stdio::null())
        .status();
    if !made.is_ok_and(|st| st.success()) {
        chromadvs::test_skips::skip("mknod needs root here; the device-node check did not run");
        return;
    }
    ok(&run(&["simulate", "stimulus:checker", "-q", "-o", s(&x)]));
    let m = std::fs::symlink_metadata(&x).unwrap();
    assert!(m.file_type().is_char_device(), "the device node was replaced");
    assert_eq!(names(dir.path()), ["x.txt"]);
}

#[cfg(unix)]
#[test]
fn a_fifo_at_the_output_streams_the_events_or_is_refused_with_a_reason() {
    use std::os::unix::fs::FileTypeExt;
    let dir = tempfile::tempdir().unwrap();
    let want = dir.path().join("want.txt");
    events(&want);
    let fifo = dir.path().join("f.txt");
    let Some(()) = mkfifo(&fifo) else { return };
    let reader_path = fifo.clone();
    let reader = std::thread::spawn(move || std::fs::read(reader_path).unwrap());
    ok(&run(&[
        "simulate",
        "stimulus:checker",
        "--duration",
        "0.2",
        "-q",
        "-o",
        s(&fifo),
    ]));
    let got = reader.join().unwrap();
    assert_eq!(got, std::fs::read(&want).unwrap(), "the FIFO got the whole stream");
    assert!(std::fs::symlink_metadata(&fifo).unwrap().file_type().is_fifo());
    // A format that goes back to patch its header: refused at once (no reader needed, no hang).
    let fifo_npy = dir.path().join("f.npy");
    mkfifo(&fifo_npy).unwrap();
    let start = Instant::now();
    let o = run(&["convert", s(&want), s(&fifo_npy), "-q"]);
    fails(&o, 1, &["f.npy", "FIFO", "regular file"]);
    assert!(start.elapsed() < Duration::from_secs(20));
    assert!(std::fs::symlink_metadata(&fifo_npy).unwrap().file_type().is_fifo());
}

#[cfg(unix)]
#[test]
fn links_permissions_and_read_only_targets() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let src = d.join("src.txt");
    events(&src);
    let sub = d.join("sub");
    std::fs::create_dir(&sub).unwrap();
    // A symbolic link to a regular file: the file is replaced (its folder holds the temporary file), the
    // link stays.
    let real = sub.join("real.txt");
    std::fs::write(&real, "old").unwrap();
    let link = d.join("link.txt");
    std::os::unix::fs::symlink(&real, &link).unwrap();
    ok(&run(&["convert", s(&src), s(&link), "-q", "--overwrite"]));
    assert!(std::fs::symlink_metadata(&link).unwrap().file_type().is_symlink());
    assert_eq!(std::fs::read(&real).unwrap(), std::fs::read(&src).unwrap());
    assert_eq!(names(&sub), ["real.txt"]);
    // A hard link: the name given gets the new file, the other name keeps the old one.
    let a = d.join("a.txt");
    let b = d.join("b.txt");
    std::fs::write(&a, "old").unwrap();
    std::fs::hard_link(&a, &b).unwrap();
    ok(&run(&["convert", s(&src), s(&a), "-q", "--overwrite"]));
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&src).unwrap());
    assert_eq!(std::fs::read(&b).unwrap(), b"old");
    // Mode 600 stays 600.
    let private = d.join("private.txt");
    std::fs::write(&private, "old").unwrap();
    std::fs::set_permissions(&private, std::fs::Permissions::from_mode(0o600)).unwrap();
    ok(&run(&["convert", s(&src), s(&private), "-q", "--overwrite"]));
    let mode = std::fs::metadata(&private).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode, 0o600);
    // Read-only: refused even with --overwrite, content kept.
    let ro = d.join("ro.txt");
    std::fs::write(&ro, "keep").unwrap();
    std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o444)).unwrap();
    let o = run(&["convert", s(&src), s(&ro), "-q", "--overwrite"]);
    fails(&o, 1, &["ro.txt", "read-only"]);
    assert_eq!(std::fs::read(&ro).unwrap(), b"keep");
    // A folder where a file goes.
    fails(
        &run(&["convert", s(&src), s(&sub), "-q", "--overwrite"]),
        1,
        &["is a folder"],
    );
    assert!(!has_temporaries(d) && !has_temporaries(&sub));
}

// ---------------------------------------------------------------------------------------------------------
// Item 2: unique temporary files

#[test]
fn two_runs_writing_one_output_never_mix() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let args = |stim: &'static str, out: &Path, extra: &[&str]| -> Vec<String> {
        let mut v: Vec<String> = ["simulate", stim, "--size", "96x96", "--duration", "0.5", "-q", "-o"]
            .iter()
            .map(|a| a.to_string())
            .collect();
        v.push(s(out).to_string());
        v.extend(extra.iter().map(|a| a.to_string()));
        v
    };
    let ref_a = d.join("a.raw");
    let ref_b = d.join("b.raw");
    ok(&bin().args(args("stimulus:checker", &ref_a, &[])).output().unwrap());
    ok(&bin().args(args("stimulus:rainbow", &ref_b, &[])).output().unwrap());
    let (want_a, want_b) = (std::fs::read(&ref_a).unwrap(), std::fs::read(&ref_b).unwrap());
    for (trial, overwrite) in [(0, false), (1, false), (2, false), (3, true), (4, true), (5, true)] {
        let same = d.join(format!("same{trial}.raw"));
        let extra: &[&str] = if overwrite { &["--overwrite"] } else { &[] };
        let first = bin()
            .args(args("stimulus:checker", &same, extra))
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let second = bin().args(args("stimulus:rainbow", &same, extra)).output().unwrap();
        let first = first.wait_with_output().unwrap();
        let got = std::fs::read(&same).unwrap();
        assert!(
            got == want_a || got == want_b,
            "trial {trial}: the file is neither run's output"
        );
        let succeeded = [first.status.success(), second.status.success()];
        if overwrite {
            assert_eq!(succeeded, [true, true], "trial {trial}");
        } else {
            // One run wrote the file; the other refused to replace it (before or after its work).
            assert_eq!(succeeded.iter().filter(|&&x| x).count(), 1, "trial {trial}");
            let loser = if succeeded[0] { &second } else { &first };
            assert!(stderr(loser).contains("--overwrite"), "{}", stderr(loser));
            let winner_is_a = succeeded[0];
            assert_eq!(got == want_a, winner_is_a, "trial {trial}: the file is the winner's");
        }
    }
    assert!(!has_temporaries(d));
}

#[cfg(unix)]
#[test]
fn pre_placed_partial_files_and_links_are_never_followed() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let victim = d.join("victim.txt");
    std::fs::write(&victim, "precious").unwrap();
    // The old fixed name `OUT.partial`, as a link to the victim, and a leftover of a killed run.
    std::os::unix::fs::symlink(&victim, d.join("out.txt.partial")).unwrap();
    std::fs::write(d.join(".out.txt.0123456789abcdef.partial"), "leftover").unwrap();
    let out = d.join("out.txt");
    events(&out);
    assert_eq!(std::fs::read(&victim).unwrap(), b"precious");
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(text.starts_with("# chromadvs"));
    assert_eq!(
        names(d),
        [
            ".out.txt.0123456789abcdef.partial",
            "out.txt",
            "out.txt.partial",
            "victim.txt"
        ]
    );
}

// ---------------------------------------------------------------------------------------------------------
// Item 3: the output is never the input

#[cfg(unix)]
#[test]
fn convert_refuses_to_write_its_input() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let input = d.join("g.txt");
    events(&input);
    let before = std::fs::read(&input).unwrap();
    std::fs::hard_link(&input, d.join("hard.txt")).unwrap();
    std::os::unix::fs::symlink(&input, d.join("soft.txt")).unwrap();
    let dotted = format!("{}/./g.txt", d.display());
    for out in [
        s(&input),
        dotted.as_str(),
        s(&d.join("hard.txt")),
        s(&d.join("soft.txt")),
    ] {
        let o = run(&["convert", s(&input), out, "--overwrite", "--end-us", "1000", "-q"]);
        fails(&o, 1, &["input of this run"]);
        assert_eq!(std::fs::read(&input).unwrap(), before, "{out}");
        let o = run(&["filter", s(&input), "-o", out, "--overwrite", "-q"]);
        fails(&o, 1, &["input of this run"]);
        assert_eq!(std::fs::read(&input).unwrap(), before, "{out}");
    }
}

// ---------------------------------------------------------------------------------------------------------
// Item 4: existing outputs need --overwrite

#[test]
fn existing_outputs_need_overwrite_everywhere() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let ev = d.join("ev.txt");
    events(&ev);
    let keep = |p: &Path| {
        std::fs::write(p, "keep").unwrap();
    };
    let refused = |args: &[&str], target: &Path| {
        let o = run(args);
        fails(&o, 1, &["--overwrite"]);
        if target.is_file() {
            assert_eq!(std::fs::read(target).unwrap(), b"keep", "{args:?}");
        }
        let mut with = args.to_vec();
        with.push("--overwrite");
        ok(&run(&with));
    };
    let file = d.join("out.txt");
    keep(&file);
    refused(
        &["simulate", "stimulus:blobs", "--duration", "0.05", "-q", "-o", s(&file)],
        &file,
    );
    keep(&file);
    refused(&["convert", s(&ev), s(&file), "-q"], &file);
    keep(&file);
    refused(&["filter", s(&ev), "-o", s(&file), "-q"], &file);
    let gif = d.join("r.gif");
    keep(&gif);
    refused(&["render", s(&ev), "-o", s(&gif), "-q"], &gif);
    let recon_gif = d.join("c.gif");
    keep(&recon_gif);
    refused(&["reconstruct", s(&ev), "-o", s(&recon_gif), "-q"], &recon_gif);
    let plot = d.join("qe.svg");
    keep(&plot);
    refused(&["plot", "qe", "-o", s(&plot)], &plot);
    let json = d.join("s.json");
    keep(&json);
    refused(
        &[
            "simulate",
            "stimulus:blobs",
            "--duration",
            "0.05",
            "-q",
            "-o",
            s(&d.join("e2.txt")),
            "--summary-json",
            s(&json),
        ],
        &json,
    );
    // Folders: an earlier run's frames are replaced only with --overwrite, and the old frames go.
    let rec = d.join("rec");
    ok(&run(&["reconstruct", s(&ev), "-o", s(&rec), "-q", "--bin-ms", "20"]));
    let old = std::fs::read_to_string(rec.join("timestamps.txt")).unwrap();
    let o = run(&["reconstruct", s(&ev), "-o", s(&rec), "-q", "--bin-ms", "50"]);
    fails(&o, 1, &["not empty", "--overwrite"]);
    assert_eq!(std::fs::read_to_string(rec.join("timestamps.txt")).unwrap(), old);
    ok(&run(&[
        "reconstruct",
        s(&ev),
        "-o",
        s(&rec),
        "-q",
        "--bin-ms",
        "50",
        "--overwrite",
    ]));
    let frames = names(&rec.join("frames")).len();
    assert_eq!(
        frames,
        std::fs::read_to_string(rec.join("timestamps.txt"))
            .unwrap()
            .lines()
            .count()
    );
    assert!(frames < old.lines().count(), "no frame of the earlier run is left");
    // A folder holding anything else is never replaced, --overwrite or not.
    std::fs::write(rec.join("notes.txt"), "mine").unwrap();
    let o = run(&["render", s(&ev), "-o", s(&rec), "-q", "--overwrite"]);
    fails(&o, 1, &["notes.txt"]);
    assert_eq!(std::fs::read(rec.join("notes.txt")).unwrap(), b"mine");
    let report = d.join("report");
    std::fs::create_dir(&report).unwrap();
    keep(&report.join("mine.txt"));
    fails(&run(&["demo", "-o", s(&report), "-q"]), 1, &["--overwrite"]);
    fails(&run(&["demo", "-o", s(&report), "-q", "--overwrite"]), 1, &["mine.txt"]);
    // An empty folder holds nothing to lose: written without --overwrite.
    let empty = d.join("empty");
    std::fs::create_dir(&empty).unwrap();
    ok(&run(&["render", s(&ev), "-o", s(&empty), "-q"]));
    assert!(empty.join("timestamps.txt").exists());
    assert!(!has_temporaries(d));
}

// ---------------------------------------------------------------------------------------------------------
// Item 5: folder outputs and the outputs of one run appear together, or not at all

#[test]
fn failed_runs_leave_no_folder_and_no_event_file() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // An event file that goes bad after many good events.
    let ev = d.join("ev.txt");
    events(&ev);
    let mut text = std::fs::read_to_string(&ev).unwrap();
    text.push_str("0.9 1 1 nonsense\n");
    let bad = d.join("bad.txt");
    std::fs::write(&bad, text).unwrap();
    for (cmd, out) in [("render", "r"), ("reconstruct", "c"), ("render", "r.gif")] {
        let o = run(&[cmd, s(&bad), "-o", s(&d.join(out)), "-q", "--bin-ms", "5"]);
        fails(&o, 1, &["bad.txt", "line"]);
        assert!(!d.join(out).exists(), "{cmd} left {out}");
    }
    // simulate: a corrupt image half-way leaves neither the events nor the ground truth nor APS frames.
    let frames = d.join("frames");
    std::fs::create_dir(&frames).unwrap();
    for k in 0..4u32 {
        image::RgbImage::from_fn(8, 6, |x, _| image::Rgb([(x * 30 + k * 20) as u8, 90, 40]))
            .save(frames.join(format!("f{k}.png")))
            .unwrap();
    }
    std::fs::write(frames.join("f5.png"), b"\x89PNG\r\n\x1a\nbroken").unwrap();
    let o = run(&[
        "simulate",
        s(&frames),
        "--fps",
        "100",
        "-q",
        "-o",
        s(&d.join("sim.txt")),
        "--save-frames",
        s(&d.join("truth")),
        "--aps-dir",
        s(&d.join("aps")),
        "--aps-fps",
        "100",
        "--aps-exposure-us",
        "1000",
    ]);
    fails(&o, 1, &["f5.png"]);
    for left in ["sim.txt", "truth", "aps"] {
        assert!(!d.join(left).exists(), "{left} left behind");
    }
    // A --summary-json that cannot be written fails the run and commits nothing.
    let o = run(&[
        "simulate",
        "stimulus:checker",
        "--duration",
        "0.05",
        "-q",
        "-o",
        s(&d.join("z.txt")),
        "--save-frames",
        s(&d.join("ztruth")),
        "--summary-json",
        s(&d.join("no/such/dir/s.json")),
    ]);
    fails(&o, 1, &["s.json"]);
    assert!(!d.join("z.txt").exists() && !d.join("ztruth").exists());
    let o = run(&[
        "reconstruct",
        s(&ev),
        "-o",
        s(&d.join("zrec")),
        "-q",
        "--summary-json",
        s(&d.join("no/such/dir/r.json")),
    ]);
    fails(&o, 1, &["r.json"]);
    assert!(!d.join("zrec").exists());
    assert!(!has_temporaries(d));
}

// ---------------------------------------------------------------------------------------------------------
// Item 6: signals

/// Waits until `dir` holds a temporary file of a running child (at most 60 s).
fn wait_for_temporaries(dir: &Path) {
    let start = Instant::now();
    while !has_temporaries(dir) {
        assert!(start.elapsed() < Duration::from_secs(60), "no temporary file appeared");
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[cfg(unix)]
fn long_simulation(dir: &Path, out: &str) -> std::process::Child {
    bin()
        .args([
            "simulate",
            "stimulus:checker",
            "--size",
            "160x120",
            "--duration",
            "30",
            "-q",
            "-o",
        ])
        .arg(dir.join(out))
        .arg("--save-frames")
        .arg(dir.join("truth"))
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

#[cfg(unix)]
#[test]
fn signals_remove_temporary_files_and_exit_with_128_plus_the_signal() {
    for (signal, code) in [(libc::SIGINT, 130), (libc::SIGTERM, 143), (libc::SIGHUP, 129)] {
        let dir = tempfile::tempdir().unwrap();
        // npz also keeps a spool file while it writes.
        let child = long_simulation(dir.path(), "ev.npz");
        wait_for_temporaries(dir.path());
        // SAFETY: kill sends a signal to our own child.
        assert_eq!(unsafe { libc::kill(child.id() as i32, signal) }, 0);
        let o = child.wait_with_output().unwrap();
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(code), "signal {signal}: {err}");
        assert!(err.contains("interrupted by SIG"), "{err}");
        assert!(
            names(dir.path()).is_empty(),
            "signal {signal} left {:?}",
            names(dir.path())
        );
    }
}

#[cfg(unix)]
#[test]
fn a_run_blocked_on_a_pipe_still_cleans_up_on_a_signal() {
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("out.txt");
    let Some(()) = mkfifo(&fifo) else { return };
    // Hold the FIFO open without reading it: once the pipe is full the run blocks in a write that no stop
    // flag can interrupt, with its --save-frames folder still temporary.
    let holder = std::fs::OpenOptions::new().read(true).write(true).open(&fifo).unwrap();
    let child = long_simulation(dir.path(), "out.txt");
    wait_for_temporaries(dir.path());
    std::thread::sleep(Duration::from_millis(500)); // long enough to fill 64 KiB of pipe
    let start = Instant::now();
    // SAFETY: as above.
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGINT) }, 0);
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(130), "{}", stderr(&o));
    assert!(start.elapsed() < Duration::from_secs(15));
    assert_eq!(names(dir.path()), ["out.txt"]);
    drop(holder);
}

#[cfg(unix)]
#[test]
fn leftovers_of_a_killed_run_never_trip_a_later_run() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let mut child = long_simulation(d, "ev.txt");
    wait_for_temporaries(d);
    child.kill().unwrap(); // SIGKILL: nothing can clean up
    child.wait().unwrap();
    assert!(has_temporaries(d), "a SIGKILLed run leaves its temporary files");
    let want = d.join("want.txt");
    events(&want);
    events(&d.join("ev.txt"));
    assert_eq!(std::fs::read(d.join("ev.txt")).unwrap(), std::fs::read(&want).unwrap());
    ok(&run(&[
        "simulate",
        "stimulus:checker",
        "--duration",
        "0.05",
        "-q",
        "-o",
        s(&d.join("x.txt")),
        "--save-frames",
        s(&d.join("truth")),
    ]));
    assert!(d.join("truth/timestamps.txt").exists());
}

// ---------------------------------------------------------------------------------------------------------
// Items 7-10: bounded resources

/// Address-space limit of the memory-bound runs: 3 GiB (plenty for a 32 x 32 run).
const LIMIT: u64 = 3 << 30;

#[cfg(unix)]
#[test]
fn header_sizes_are_checked_against_the_memory_budget() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let mut files: Vec<PathBuf> = Vec::new();
    let text = d.join("big.txt");
    std::fs::write(
        &text,
        "# width: 65535\n# height: 65535\n0.000001 1 1 1\n0.000002 2 2 0\n",
    )
    .unwrap();
    files.push(text.clone());
    let evt3 = d.join("big.raw");
    std::fs::write(&evt3, "% evt 3.0\n% format EVT3;height=65535;width=65535\n% end\n").unwrap();
    files.push(evt3);
    let dat = d.join("big.dat");
    let mut bytes = b"% Version 2\n% Width 65535\n% Height 65535\n% end\n".to_vec();
    bytes.extend_from_slice(&[0, 8]);
    bytes.extend_from_slice(&10u32.to_le_bytes());
    bytes.extend_from_slice(&(1u32 | (1 << 14) | (1 << 28)).to_le_bytes());
    std::fs::write(&dat, bytes).unwrap();
    files.push(dat);
    let aedat4 = d.join("big.aedat4");
    ok(&run(&[
        "convert",
        s(&text),
        s(&aedat4),
        "--sensor-size",
        "32768x32768",
        "-q",
    ]));
    files.push(aedat4);
    for f in &files {
        let name = f.file_name().unwrap().to_str().unwrap();
        for (cmd, out) in [("render", "r"), ("reconstruct", "c"), ("filter", "f.txt")] {
            let o = run_limited(&[cmd, s(f), "-o", s(&d.join(out)), "-q"], LIMIT);
            clean_refusal(
                &o,
                1,
                &[name, "x65535 sensor", "--sensor-size"].map(|n| {
                    if n == "x65535 sensor" && name.ends_with("aedat4") {
                        "32768x32768 sensor"
                    } else {
                        n
                    }
                }),
            );
            assert!(!d.join(out).exists());
        }
        // Reading the whole file is fine.
        ok(&run_limited(&["info", s(f)], LIMIT));
    }
    assert!(!has_temporaries(d));
}

#[cfg(unix)]
#[test]
fn tiny_thresholds_and_epsilons_are_refused_not_aborted() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let out = d.join("t.txt");
    for args in [
        vec!["--theta-on", "1e-300"],
        vec!["--theta-on", "1e-9", "--format", "null"],
        vec!["--theta-off", "0.001"],
        vec!["--log-eps", "1e-300"],
    ] {
        let mut a = vec!["simulate", "stimulus:checker", "-q", "-o", s(&out)];
        a.extend(&args);
        let o = run_limited(&a, LIMIT);
        clean_refusal(&o, 2, &["must be at least"]);
        assert!(!out.exists());
    }
    // The same from a sensor TOML.
    let toml = d.join("s.toml");
    let text = String::from_utf8(run(&["sensors", "show", "sdavis192"]).stdout).unwrap();
    std::fs::write(&toml, text.replace("theta_on = 0.25", "theta_on = 1e-9")).unwrap();
    let o = run_limited(
        &[
            "simulate",
            "stimulus:checker",
            "-q",
            "--sensor",
            s(&toml),
            "-o",
            s(&out),
        ],
        LIMIT,
    );
    let err = fails(&o, 1, &["s.toml", "theta_on", "at least 0.01"]);
    assert!(!err.contains("memory allocation"));
    // At the floor the run works.
    ok(&run_limited(
        &[
            "simulate",
            "stimulus:checker",
            "-q",
            "--theta-on",
            "0.01",
            "--theta-off",
            "0.01",
            "-o",
            s(&out),
        ],
        LIMIT,
    ));
}

#[cfg(unix)]
#[test]
fn large_sizes_are_refused_before_starting() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("big.txt");
    for size in ["20000x20000", "65535x65535"] {
        let start = Instant::now();
        let o = run_limited(
            &["simulate", "stimulus:checker", "--size", size, "-q", "-o", s(&out)],
            LIMIT,
        );
        clean_refusal(&o, 2, &["--size", size, "needs about", "GiB"]);
        assert!(start.elapsed() < Duration::from_secs(20), "refused before starting");
        assert!(names(dir.path()).is_empty());
    }
}

#[test]
fn thread_counts_are_capped_at_a_multiple_of_the_cores() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let json = d.join("s.json");
    let a = d.join("a.txt");
    ok(&run(&[
        "simulate",
        "stimulus:checker",
        "--duration",
        "0.2",
        "--threads",
        "1000",
        "-q",
        "-o",
        s(&a),
        "--summary-json",
        s(&json),
    ]));
    let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let notes = summary["notes"].to_string();
    let cores = std::thread::available_parallelism().unwrap().get();
    assert!(
        notes.contains(&format!("--threads 1000 capped at {}", 4 * cores)),
        "{notes}"
    );
    let b = d.join("b.txt");
    ok(&run(&[
        "simulate",
        "stimulus:checker",
        "--duration",
        "0.2",
        "--threads",
        "2",
        "-q",
        "-o",
        s(&b),
    ]));
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
}

// ---------------------------------------------------------------------------------------------------------
// Items 11, 12, 14: detection by content, escaped messages, consistent sides

#[test]
fn empty_and_truncated_binary_files_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for name in ["e.aedat4", "e.h5", "e.npy", "e.npz", "e.aedat", "e", "e.txt"] {
        let p = d.join(name);
        std::fs::write(&p, b"").unwrap();
        fails(&run(&["info", s(&p)]), 1, &[name, "empty"]);
    }
    for (name, bytes) in [
        ("cut.aedat4", &b"#!AER"[..]),
        ("cut2.aedat", b"#!AER-DA"),
        ("cut.npy", b"\x93NUM"),
        ("cut.h5", b"\x89HD"),
        ("cut.npz", b"PK\x03"),
    ] {
        let p = d.join(name);
        std::fs::write(&p, bytes).unwrap();
        fails(&run(&["info", s(&p)]), 1, &[name, "truncated"]);
    }
    for (name, needle) in [
        ("bin", "not a known event file"),
        ("bin.aedat4", "the extension says AEDAT 4"),
    ] {
        let p = d.join(name);
        std::fs::write(&p, b"\x00\x01\x02garbage\xff\xfe").unwrap();
        fails(&run(&["info", s(&p)]), 1, &[name, needle]);
    }
    // The whole magic and nothing else: each reader's own error.
    let p = d.join("magic.aedat4");
    std::fs::write(&p, b"#!AER-DAT4.0\r\n").unwrap();
    fails(&run(&["info", s(&p)]), 1, &["magic.aedat4", "ends"]);
}

#[test]
fn input_bytes_are_escaped_in_messages() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cases: [(&str, &[u8]); 4] = [
        ("esc.txt", b"# width: 3\x1b[31mred\n0.1 1 1 1\n"),
        ("cr.txt", b"0.1 1 1 1\n0.2 1\r\x07 1 \x1b]0;title\x07\n"),
        ("c1.txt", "# width: 3\u{9b}31m\u{202e}\n".as_bytes()),
        ("esc.raw", b"% evt 3.0\n% format EVT3;height=4\x1b[2J;width=x\n% end\n"),
    ];
    for (name, bytes) in cases {
        let p = d.join(name);
        std::fs::write(&p, bytes).unwrap();
        let o = run(&["info", s(&p)]);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{name}: {err}");
        let body = err.strip_suffix('\n').unwrap_or(&err);
        assert!(
            !body
                .chars()
                .any(|c| c.is_control() || ('\u{202a}'..='\u{202e}').contains(&c)),
            "{name}: raw control characters in {body:?}"
        );
        // esc.raw: a '%' line with control bytes ends the header (EVT data may start with '%'), so
        // nothing of it is quoted; the others quote the bytes, escaped.
        if name != "esc.raw" {
            assert!(
                body.contains("\\x1b") || body.contains("\\x9b") || body.contains("\\r"),
                "{name}: {body}"
            );
        }
    }
    // A file name with an escape in it, too.
    let odd = d.join("a\x1b[1mb.aedat4");
    std::fs::write(&odd, b"").unwrap();
    let err = stderr(&run(&["info", s(&odd)]));
    assert!(err.contains("a\\x1b[1mb.aedat4") && !err.contains('\x1b'), "{err:?}");
}

#[test]
fn text_and_csv_are_detected_by_content_under_any_extension() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let ev = d.join("ev.txt");
    events(&ev);
    let csv = d.join("ev.csv");
    ok(&run(&["convert", s(&ev), s(&csv), "-q"]));
    let count = |p: &Path, format: &str| {
        let o = run(&["info", s(p), "--json"]);
        ok(&o);
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(v["format"], format, "{}", p.display());
        v["events"].as_u64().unwrap()
    };
    let n = count(&ev, "txt");
    for name in ["ev.log", "ev.raw", "ev.dat", "ev"] {
        let p = d.join(name);
        std::fs::copy(&ev, &p).unwrap();
        assert_eq!(count(&p, "txt"), n, "{name}");
    }
    for name in ["csv.txt", "csv"] {
        let p = d.join(name);
        std::fs::copy(&csv, &p).unwrap();
        assert_eq!(count(&p, "csv"), n, "{name}");
    }
}

#[test]
fn every_reader_and_option_allows_sides_up_to_65535() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for (name, text) in [
        ("w.txt", "# width: 65536\n# height: 4\n0.1 1 1 1\n"),
        ("w.raw", "% evt 3.0\n% geometry 65536x4\n% end\n"),
        ("w.csv", "t,x@65536,y@4,p\n1,1,1,1\n"),
    ] {
        let p = d.join(name);
        std::fs::write(&p, text).unwrap();
        fails(&run(&["info", s(&p)]), 1, &[name, "65535"]);
    }
    let ok_text = d.join("ok.txt");
    std::fs::write(&ok_text, "# width: 65535\n# height: 4\n0.1 1 1 1\n").unwrap();
    ok(&run(&["info", s(&ok_text)]));
    fails(
        &run(&["info", s(&ok_text), "--sensor-size", "65536x4"]),
        2,
        &["--sensor-size", "65535"],
    );
    fails(
        &run(&[
            "simulate",
            "stimulus:checker",
            "--size",
            "65536x4",
            "-q",
            "-o",
            s(&d.join("x.txt")),
        ]),
        2,
        &["--size", "65535"],
    );
}

// ---------------------------------------------------------------------------------------------------------
// Item 13: IMU, triggers and --compression in convert

#[test]
fn convert_carries_imu_and_triggers_and_says_what_it_drops() {
    use chromadvs::formats::{open_source, read_all, SourceOptions};
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let src = d.join("src.aedat4");
    let (b, imu, triggers) = common::aedat4_with_side_streams(&src);
    let read = |p: &Path| {
        let mut s = open_source(
            p,
            &SourceOptions {
                side_streams: true,
                ..Default::default()
            },
        )
        .unwrap();
        let ev = read_all(s.as_mut()).unwrap();
        (ev, s.take_imu(), s.take_triggers())
    };
    assert_eq!(
        read(&src),
        (b.clone(), imu.clone(), triggers.clone()),
        "our writer and reader"
    );
    // AEDAT 4 -> AEDAT 4 keeps both streams exactly.
    let out = d.join("out.aedat4");
    let o = run(&["convert", s(&src), s(&out)]);
    ok(&o);
    assert!(stderr(&o).contains("40 IMU samples, 7 triggers"), "{}", stderr(&o));
    assert_eq!(read(&out), (b, imu, triggers));
    // A window keeps what lies in it.
    let cut = d.join("cut.aedat4");
    ok(&run(&[
        "convert",
        s(&src),
        s(&cut),
        "--start-us",
        "2000",
        "--end-us",
        "3000",
        "-q",
    ]));
    let (_, imu_cut, trig_cut) = read(&cut);
    assert!(imu_cut.iter().all(|s| (2000..3000).contains(&s.t_us)) && imu_cut.len() == 14);
    assert_eq!(trig_cut.iter().map(|t| t.t_us).collect::<Vec<_>>(), [2100, 2400, 2700]);
    // A format without room: a warning says what was dropped, also with --quiet.
    for (out, format) in [("o.txt", "txt"), ("o.raw", "evt3"), ("o.h5", "h5")] {
        let o = run(&["convert", s(&src), s(&d.join(out)), "-q"]);
        ok(&o);
        let err = stderr(&o);
        assert!(
            err.contains(&format!("40 IMU samples ({format} cannot hold IMU samples)")),
            "{err}"
        );
        assert!(
            err.contains(&format!("7 triggers ({format} cannot hold triggers)")),
            "{err}"
        );
    }
    // --compression is checked for every output format.
    for out in ["c.txt", "c.csv", "c.raw", "c.dat"] {
        fails(
            &run(&["convert", s(&src), s(&d.join(out)), "--compression", "bogus", "-q"]),
            2,
            &["--compression", "bogus"],
        );
        assert!(!d.join(out).exists());
    }
    fails(
        &run(&[
            "convert",
            s(&src),
            s(&d.join("c.aedat4")),
            "--compression",
            "bogus",
            "-q",
        ]),
        2,
        &["bogus"],
    );
}

#[test]
fn a_real_recordings_imu_samples_survive_conversion() {
    let Some(rec) = common::real_sample("dvxplorer_sample.aedat4") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("copy.aedat4");
    ok(&run(&["convert", s(&rec), s(&out), "-q"]));
    let info = |p: &Path| -> serde_json::Value {
        let o = run(&["info", s(p), "--json"]);
        ok(&o);
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let (a, b) = (info(&rec), info(&out));
    assert_eq!(a["extras"]["imu"], 475);
    assert_eq!(b["extras"]["imu"], a["extras"]["imu"]);
    assert_eq!(b["events"], a["events"]);
}

// ---------------------------------------------------------------------------------------------------------
// Item 15: option validation names the real constraint

#[test]
fn options_are_validated_with_the_real_constraint() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let ev = d.join("ev.txt");
    events(&ev);
    let out = d.join("o.txt");
    fails(
        &run(&["render", s(&ev), "-o", s(&d.join("r")), "--bin-ms", "1e-9", "-q"]),
        2,
        &["--bin-ms", "1 µs"],
    );
    fails(
        &run(&["simulate", "stimulus:checker", "--fps", "1e-300", "-q", "-o", s(&out)]),
        2,
        &["--fps", "single frame"],
    );
    fails(
        &run(&[
            "simulate",
            "stimulus:checker",
            "--duration",
            "1e-9",
            "-q",
            "-o",
            s(&out),
        ]),
        2,
        &["--duration", "single frame"],
    );
    fails(
        &run(&["simulate", "stimulus:checker", "--fps", "2e6", "-q", "-o", s(&out)]),
        2,
        &["--fps", "1 µs"],
    );
    for end in ["0", "-1"] {
        fails(
            &run(&["reconstruct", s(&ev), "-o", s(&d.join("c")), "--end", end, "-q"]),
            2,
            &["--end", "not after the first frame"],
        );
    }
    fails(
        &run(&[
            "simulate",
            "stimulus:checker",
            "--refractory-us",
            "inf",
            "-q",
            "-o",
            s(&out),
        ]),
        2,
        &["--refractory-us", "finite"],
    );
    assert!(!out.exists() && !d.join("r").exists() && !d.join("c").exists());
}

// ---------------------------------------------------------------------------------------------------------
// Issue 14, part 6: formats that cannot hold the CFA, and messages

#[test]
fn npy_and_csv_warn_what_they_drop_and_readers_take_it_back_from_sensor() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let txt = d.join("ev.txt");
    events(&txt);
    for ext in ["npy", "csv"] {
        let p = d.join(format!("ev.{ext}"));
        let o = run(&["simulate", "stimulus:checker", "--duration", "0.2", "-q", "-o", s(&p)]);
        ok(&o);
        let err = stderr(&o);
        assert!(
            err.contains("warning") && err.contains("CFA (RG/BW)") && err.contains("--sensor sdavis192"),
            "{err}"
        );
        let info = |extra: &[&str]| -> serde_json::Value {
            let mut a = vec!["info", s(&p), "--json"];
            a.extend(extra);
            let o = run(&a);
            ok(&o);
            serde_json::from_slice(&o.stdout).unwrap()
        };
        assert_eq!(info(&[])["cfa"], "W");
        let restored = info(&["--sensor", "sdavis192", "--sensor-size", "32x32"]);
        assert_eq!(restored["cfa"], "RG/BW");
        assert_eq!(restored["theta_on"], 0.25);
        // Colour rendering with the CFA restored equals the text file's.
        let (a, b) = (d.join(format!("a_{ext}")), d.join(format!("b_{ext}")));
        ok(&run(&["render", s(&txt), "-o", s(&a), "--mode", "color", "-q"]));
        ok(&run(&[
            "render",
            s(&p),
            "-o",
            s(&b),
            "--mode",
            "color",
            "--sensor",
            "sdavis192",
            "--sensor-size",
            "32x32",
            "-q",
        ]));
        let png = |dir: &Path| std::fs::read(dir.join("frames/000005.png")).unwrap();
        assert_eq!(png(&a), png(&b), "{ext}");
    }
}

#[test]
fn messages_name_the_real_problem() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let ev = d.join("a.txt");
    events(&ev);
    let err = fails(
        &run(&["convert", s(&ev), s(&d.join("a.aedat")), "-q"]),
        2,
        &["--format aedat2"],
    );
    assert!(
        err.contains("invalid output: ") && !err.contains("invalid --format"),
        "{err}"
    );
    let clip = d.join("clip.mp4");
    std::fs::write(&clip, b"\x00\x00\x00\x18ftypmp42\x00\x00\x00\x00mp42isom").unwrap();
    fails(&run(&["info", s(&clip)]), 1, &["clip.mp4", "MP4", "chromadvs simulate"]);
    let png = d.join("p.png");
    image::RgbImage::new(2, 2).save(&png).unwrap();
    fails(&run(&["info", s(&png)]), 1, &["PNG image"]);
}

#[test]
fn the_memory_limit_flag_sets_the_runs_budget() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let ev = d.join("ev.txt");
    events(&ev);
    // The text reader's 2 MiB line buffer does not fit in 1 KiB: a clean error naming the file, the
    // flag and its value, exit 1 (an input that needs more than the run may use).
    let o = run(&["info", s(&ev), "--memory-limit", "1K"]);
    fails(&o, 1, &["ev.txt", "needs about", "--memory-limit 1K"]);
    ok(&run(&["info", s(&ev), "--memory-limit", "64M"]));
    // Reading and rendering share one budget: 4 MiB holds the reader but not also a 32x32 render at
    // scale 64 (32 * 32 * 64 * 64 output pixels).
    ok(&run(&[
        "render",
        s(&ev),
        "-o",
        s(&d.join("r")),
        "-q",
        "--memory-limit",
        "64M",
    ]));
    let o = run(&[
        "render",
        s(&ev),
        "-o",
        s(&d.join("r2")),
        "-q",
        "--scale",
        "64",
        "--memory-limit",
        "4M",
    ]);
    fails(&o, 1, &["ev.txt", "rendering its 32x32 sensor", "--memory-limit 4M"]);
    // The simulation's size is checked against the same flag.
    let o = run(&[
        "simulate",
        "stimulus:checker",
        "-o",
        s(&d.join("s.txt")),
        "-q",
        "--memory-limit",
        "1K",
    ]);
    fails(&o, 2, &["a 32x32 simulation", "--memory-limit 1K"]);
    for bad in ["8 parsecs", "0", "-1G"] {
        let o = run(&["info", s(&ev), &format!("--memory-limit={bad}")]);
        fails(&o, 2, &["--memory-limit"]);
    }
    let help = run(&["render", "--help"]);
    assert!(String::from_utf8_lossy(&help.stdout).contains("--memory-limit <SIZE>"));
}
