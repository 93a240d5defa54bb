//! End-to-end test of `chromadvs demo`: the report is valid HTML, every picture it references exists and
//! decodes at the size the page declares, its numbers equal a fresh `chromadvs eval` of the same folders, and
//! (where Debian's chromium is installed, always in CI) a headless browser loads every image and takes a
//! screenshot.

mod common;

use common::{ok, run};
use scraper::{Html, Selector};
use std::path::{Path, PathBuf};
use std::process::Command;

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

fn eval_json(root: &Path, truth: &str, recon: &str, checker: bool) -> serde_json::Value {
    let (t, r) = (root.join(truth), root.join(recon));
    let mut args = vec!["eval", "--truth", s(&t), "--recon", s(&r), "--json"];
    if checker {
        args.extend(["--checker", "checker-wave"]);
    }
    let o = run(&args);
    ok(&o);
    serde_json::from_slice(&o.stdout).expect("eval --json prints JSON")
}

fn chromium() -> Option<PathBuf> {
    for c in ["/usr/bin/chromium", "/usr/bin/chromium-browser"] {
        if Path::new(c).exists() {
            return Some(PathBuf::from(c));
        }
    }
    if std::env::var("CHROMADVS_REQUIRE_BROWSER").as_deref() == Ok("1") {
        panic!("CHROMADVS_REQUIRE_BROWSER=1 but chromium is not installed");
    }
    chromadvs::test_skips::skip("skipping the browser check: chromium not installed");
    None
}

#[test]
fn demo_report_is_complete_and_its_numbers_are_reproducible() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("report");
    let started = std::time::Instant::now();
    let o = run(&["demo", "-o", s(&out), "--quiet"]);
    ok(&o);
    // What the README says the demo prints: per-channel ON/OFF counts and Mpixel/s for each scene.
    let err = String::from_utf8_lossy(&o.stderr);
    for scene in ["rainbow", "blobs", "checker", "checker_noisy"] {
        let line = err
            .lines()
            .find(|l| l.starts_with(&format!("{scene} ")))
            .unwrap_or_else(|| panic!("{err}"));
        assert!(
            line.contains("R ") && line.contains("W ") && line.ends_with("Mpixel/s"),
            "{line}"
        );
    }
    eprintln!("demo took {:.1} s", started.elapsed().as_secs_f64());

    let text = std::fs::read_to_string(out.join("index.html")).unwrap();
    let doc = Html::parse_document(&text);
    assert!(doc.errors.is_empty(), "HTML parse errors: {:?}", doc.errors);

    // Every picture exists, decodes, and has the size the page declares.
    let imgs = Selector::parse("img").unwrap();
    let mut n = 0;
    for img in doc.select(&imgs) {
        let src = img.value().attr("src").expect("img has src");
        assert!(
            !src.contains("://") && !src.starts_with('/'),
            "{src}: links must be relative"
        );
        let path = out.join(src);
        let decoded = image::open(&path).unwrap_or_else(|e| panic!("{src}: {e}"));
        let w: u32 = img.value().attr("width").unwrap().parse().unwrap();
        let h: u32 = img.value().attr("height").unwrap().parse().unwrap();
        assert_eq!((decoded.width(), decoded.height()), (w, h), "{src}");
        n += 1;
    }
    assert!(n >= 35, "only {n} pictures");
    // The learned network's panel (E) beside the paper's methods, in Fig. 2 and Fig. 4.
    for fig in [
        "fig2_rainbow_C.gif",
        "fig2_blobs_D.gif",
        "fig2_blobs_E.gif",
        "fig4_checker_E.png",
        "fig3_qe.png",
        "fig4_checker_B.png",
        "trace_W.png",
    ] {
        assert!(text.contains(&format!("img/{fig}")), "missing {fig}");
    }
    // Animations and stills are labelled as such, and each protocol has its own table whose every
    // number comes from a reconstruction with that start.
    assert!(text.contains("(animation)") && text.contains("(still)"));
    let tables = Selector::parse("h4 + table").unwrap();
    let heads = Selector::parse("h4").unwrap();
    let starts: Vec<String> = doc.select(&heads).map(|h| h.text().collect()).collect();
    assert_eq!(starts.len(), 3, "{starts:?}");
    let cell = Selector::parse("td.metric").unwrap();
    let protocols = [("known", "true first frame"), ("white", "white"), ("blind", "grey")];
    for (table, (head, (start, words))) in doc.select(&tables).zip(starts.iter().zip(protocols)) {
        assert!(head.contains(words), "{head}");
        let (mut n, mut learned) = (0, 0);
        for td in table.select(&cell) {
            let recon = td.value().attr("data-recon").unwrap();
            assert!(recon.ends_with(&format!("_{start}")), "{recon} in the {start} table");
            n += 1;
            learned += recon.ends_with("learned_blind") as usize;
        }
        assert!(n >= 4 * 3 * 3, "{start}: {n} numbers");
        // The learned network starts from events alone: it is scored in the blind table, every scene.
        assert_eq!(learned > 0, start == "blind", "{start}: {learned} learned numbers");
        if start == "blind" {
            assert!(learned >= 4 * 3, "{learned} learned numbers");
        }
    }
    // The selectivity table shows both filter settings.
    assert!(text.contains("IR cut") && text.contains("700 nm"));
    let links = Selector::parse("a[href]").unwrap();
    for a in doc.select(&links) {
        let href = a.value().attr("href").unwrap();
        assert!(out.join(href).exists(), "{href}");
    }

    // Each number in the table equals a fresh `chromadvs eval` of the folders the cell names.
    let cells = Selector::parse("td.metric").unwrap();
    let mut checked = 0;
    let mut cache = std::collections::HashMap::new();
    for td in doc.select(&cells) {
        let v = td.value();
        let (truth, recon, metric) = (
            v.attr("data-truth").unwrap(),
            v.attr("data-recon").unwrap(),
            v.attr("data-metric").unwrap(),
        );
        let checker = truth.contains("checker");
        let j = cache
            .entry((truth.to_string(), recon.to_string()))
            .or_insert_with(|| eval_json(&out, truth, recon, checker));
        let fresh = &j["overall"][metric];
        let shown: f64 = v.attr("data-value").unwrap().parse().unwrap();
        match fresh.as_f64() {
            Some(f) => assert!(
                (shown - f).abs() <= 1e-9 * f.abs().max(1.0),
                "{recon} {metric}: page {shown}, eval {f}"
            ),
            None => assert!(shown.is_infinite(), "{recon} {metric}: eval says {fresh}"),
        }
        checked += 1;
    }
    assert!(checked >= 120, "only {checked} numbers checked");

    // A real browser loads every image.
    let Some(chrome) = chromium() else { return };
    let profile = dir.path().join("profile");
    let url = format!("file://{}", s(&std::fs::canonicalize(out.join("index.html")).unwrap()));
    let flags = [
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--virtual-time-budget=10000",
    ];
    let o = Command::new(&chrome)
        .args(flags)
        .arg(format!("--user-data-dir={}", s(&profile)))
        .arg("--window-size=1280,3000")
        .arg("--dump-dom")
        .arg(&url)
        .output()
        .unwrap();
    let dom = String::from_utf8_lossy(&o.stdout);
    let attr = |name: &str| -> Option<usize> {
        let i = dom.find(&format!("{name}=\""))? + name.len() + 2;
        dom[i..].split('"').next()?.parse().ok()
    };
    let (loaded, total) = (attr("data-images-loaded"), attr("data-images-total"));
    assert!(
        total.is_some() && total == loaded,
        "browser loaded {loaded:?} of {total:?} images; stderr: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    // Layout at a 1280 px window: nothing scrolls sideways and every image lies within the column.
    assert_eq!(
        attr("data-overflow-px"),
        Some(0),
        "the page is wider than a 1280 px window"
    );
    let outside = dom
        .split("data-outside-list=\"")
        .nth(1)
        .and_then(|r| r.split('"').next())
        .unwrap_or("?");
    assert_eq!(
        attr("data-images-outside"),
        Some(0),
        "images outside the column: {outside}"
    );
    let shot = dir.path().join("screenshot.png");
    let o = Command::new(&chrome)
        .args(flags)
        .arg(format!("--user-data-dir={}", s(&profile)))
        .arg(format!("--screenshot={}", s(&shot)))
        .arg("--window-size=1280,3000")
        .arg(&url)
        .output()
        .unwrap();
    let img =
        image::open(&shot).unwrap_or_else(|e| panic!("no screenshot ({e}): {}", String::from_utf8_lossy(&o.stderr)));
    assert_eq!((img.width(), img.height()), (1280, 3000));
    if let Ok(keep) = std::env::var("CHROMADVS_SCREENSHOT_DIR") {
        let _ = std::fs::create_dir_all(&keep);
        let _ = std::fs::copy(&shot, Path::new(&keep).join("demo.png"));
    }
}
