//! End-to-end tests of `chromadvs render` and `chromadvs plot`.

mod common;

use chromadvs::formats::{open_source, read_all, SourceOptions};
use chromadvs::io::npy::read_npy_f32;
use common::{ok, real_sample, run};
use std::path::Path;

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// Histogram frames of a real recording carry, pixel by pixel and window by window, exactly the events in the
/// file (counted here straight from the decoded events), and the pictures follow the counts.
#[test]
fn histogram_frames_count_every_event_of_a_real_recording() {
    let Some(src) = real_sample("gen3_evt2.raw") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("frames_out");
    ok(&run(&[
        "render",
        s(&src),
        "-o",
        s(&out),
        "--mode",
        "histogram",
        "--bin-ms",
        "5",
        "--quiet",
    ]));

    let mut source = open_source(&src, &SourceOptions::default()).unwrap();
    let (w, h) = (source.info().width, source.info().height);
    let ev = read_all(source.as_mut()).unwrap();
    let t0 = ev.t[0];
    let bin = 5000i64;
    let frames = ((ev.t[ev.len() - 1] - t0) / bin + 1) as usize;
    let mut expected = vec![vec![0u32; 2 * w * h]; frames];
    for i in 0..ev.len() {
        let k = ((ev.t[i] - t0) / bin) as usize;
        let plane = usize::from(!ev.p[i]);
        expected[k][plane * w * h + ev.y[i] as usize * w + ev.x[i] as usize] += 1;
    }
    let times = std::fs::read_to_string(out.join("timestamps.txt")).unwrap();
    assert_eq!(times.lines().count(), frames);
    for (k, exp) in expected.iter().enumerate() {
        let (shape, counts) = read_npy_f32(&out.join(format!("counts/{k:06}.npy"))).unwrap();
        assert_eq!(shape, vec![2, h, w]);
        let got: Vec<u32> = counts.iter().map(|&c| c as u32).collect();
        assert!(got == *exp, "frame {k}: per-pixel counts differ from the file's events");
        let png = image::open(out.join(format!("frames/{k:06}.png"))).unwrap().to_rgb8();
        assert_eq!((png.width() as usize, png.height() as usize), (w, h));
        for (i, px) in png.pixels().enumerate() {
            let (on, off) = (exp[i], exp[w * h + i]);
            let want = if on > off {
                255
            } else if off > on {
                0
            } else {
                128
            };
            assert_eq!(px.0, [want; 3], "frame {k} pixel {i}");
        }
    }
}

#[test]
fn render_writes_gif_and_refuses_bad_options() {
    let dir = tempfile::tempdir().unwrap();
    let events = dir.path().join("ev.txt");
    ok(&run(&[
        "simulate",
        "stimulus:rainbow",
        "-o",
        s(&events),
        "--quiet",
        "--duration",
        "0.5",
    ]));
    for mode in ["histogram", "color", "time-surface"] {
        let gif = dir.path().join(format!("{mode}.gif"));
        ok(&run(&[
            "render",
            s(&events),
            "-o",
            s(&gif),
            "--mode",
            mode,
            "--scale",
            "4",
            "--quiet",
        ]));
        let img = image::open(&gif).unwrap();
        assert_eq!((img.width(), img.height()), (128, 128), "{mode}: 32x32 scaled by 4");
    }
    let o = run(&[
        "render",
        s(&events),
        "-o",
        s(&dir.path().join("x.gif")),
        "--mode",
        "sparkle",
    ]);
    assert_eq!(o.status.code(), Some(2));
    let o = run(&[
        "render",
        s(&events),
        "-o",
        s(&dir.path().join("x.gif")),
        "--bin-ms",
        "0",
    ]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn plots_are_written_as_svg_and_png() {
    let dir = tempfile::tempdir().unwrap();
    let svg = dir.path().join("qe.svg");
    ok(&run(&["plot", "qe", "-o", s(&svg)]));
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.contains("<svg") && text.contains("wavelength (nm)") && text.contains("external QE (%)"));
    let png = dir.path().join("qe.png");
    ok(&run(&["plot", "qe", "--sensor", "davis346-color", "-o", s(&png)]));
    assert!(image::open(&png).unwrap().width() > 800);

    let events = dir.path().join("ev.txt");
    let truth = dir.path().join("truth");
    ok(&run(&[
        "simulate",
        "stimulus:rainbow",
        "-o",
        s(&events),
        "--quiet",
        "--duration",
        "0.5",
        "--save-frames",
        s(&truth),
    ]));
    let trace = dir.path().join("pixel.svg");
    ok(&run(&[
        "plot",
        "pixel",
        s(&events),
        "--x",
        "0",
        "--y",
        "0",
        "--truth",
        s(&truth),
        "-o",
        s(&trace),
    ]));
    let text = std::fs::read_to_string(&trace).unwrap();
    for label in [
        "true brightness L",
        "memorised reference",
        "ON events",
        "OFF events",
        "time (s)",
    ] {
        assert!(text.contains(label), "pixel plot lacks {label}");
    }
    let o = run(&["plot", "pixel", s(&events), "--x", "99", "--y", "0", "-o", s(&trace)]);
    assert_eq!(o.status.code(), Some(2), "a pixel off the sensor is a parameter error");
}
