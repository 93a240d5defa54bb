//! The report page: `index.html` (relative links only, no network, a small inline script that reports whether
//! every image loaded) and `results.json` with the same numbers.

use super::scene::{SceneResult, Start};
use super::SelectivityRow;
use super::{Picture, GIF_FPS, STILL_T_S};
use crate::error::{Error, Result};
use crate::io::atomic::write_atomic;
use std::fmt::Write as _;
use std::path::Path;

fn rel(root: &Path, p: &Path) -> String {
    p.strip_prefix(root).unwrap_or(p).to_string_lossy().replace('\\', "/")
}

/// An image at its natural size (`width`/`height`), shown at most `show_w` CSS pixels wide and never
/// wider than its column (CSS `max-width:100%`), linking to the full-size file.
fn img_tag(pictures: &[Picture], src: &str, alt: &str, show_w: Option<usize>) -> String {
    let (w, h) = pictures
        .iter()
        .find(|p| p.src == src)
        .map(|p| (p.width, p.height))
        .unwrap_or((0, 0));
    let style = show_w.map(|s| format!(r#" style="width:{s}px""#)).unwrap_or_default();
    format!(r#"<a href="{src}"><img src="{src}" width="{w}" height="{h}" alt="{alt}"{style}></a>"#)
}

/// A number with its exact value in `data-value`, so tests can compare it with `chromadvs eval`.
fn metric_cell(root: &Path, r: &SceneResult, k: usize, metric: &str, value: Option<f64>, digits: usize) -> String {
    let m = &r.methods[k];
    let (shown, exact) = match value {
        Some(v) => (format!("{v:.digits$}"), format!("{v:e}")),
        None => ("∞".to_string(), "inf".to_string()),
    };
    format!(
        r#"<td class="metric" data-truth="{}" data-recon="{}" data-metric="{metric}" data-value="{exact}">{shown}</td>"#,
        rel(root, &r.dir.join("truth")),
        rel(root, &m.dir)
    )
}

const STYLE: &str =
    "*{box-sizing:border-box}body{font-family:sans-serif;max-width:1200px;margin:2em auto;padding:0 1em;color:#222}
figure{margin:0;text-align:center;min-width:0}
.row{display:flex;gap:0.5em;align-items:flex-start;margin:0.5em 0}.row figure{flex:1 1 0}
.kind{font-weight:bold;margin:0.8em 0 0.2em}figcaption{font-size:0.85em}
table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;padding:0.25em 0.6em;text-align:right}
th{background:#eee}td.l{text-align:left}img{image-rendering:pixelated;border:1px solid #ccc;max-width:100%;height:auto}
img.plot{image-rendering:auto}.ok{color:#070}.bad{color:#b00}code{background:#f4f4f4;padding:0 0.2em}
.wide{overflow-x:auto}";

/// Marks the page, for the headless-browser check, with the number of images that loaded
/// (`data-images-loaded`, `data-images-total`), the page's width beyond the window
/// (`data-overflow-px`: document scroll width − window width) and the number of images wider than the
/// body's column or reaching past its right edge (`data-images-outside`, with their names in
/// `data-outside-list`), and says it on the page.
const CHECK_SCRIPT: &str = "window.addEventListener('load',function(){var im=document.images,ok=0,out=[];
var b=document.body,col=b.getBoundingClientRect(),cs=getComputedStyle(b);
var right=col.right-parseFloat(cs.paddingRight)+0.5,left=col.left+parseFloat(cs.paddingLeft)-0.5;
for(var i=0;i<im.length;i++){if(im[i].complete&&im[i].naturalWidth>0)ok++;
var r=im[i].getBoundingClientRect();if(r.right>right||r.left<left)out.push(im[i].getAttribute('src'));}
b.setAttribute('data-images-loaded',ok);b.setAttribute('data-images-total',im.length);
b.setAttribute('data-overflow-px',Math.max(0,document.documentElement.scrollWidth-window.innerWidth));
b.setAttribute('data-images-outside',out.length);b.setAttribute('data-outside-list',out.join(' '));
var s=document.getElementById('image-check');s.textContent=ok+' of '+im.length+' images loaded';
s.className=(ok==im.length)?'ok':'bad';});";

/// Caption of the learned network's panel, shown next to the paper's methods.
const LEARNED_CAPTION: &str = "chromadvs' learned network (--method learned), from events alone: no start frame, its output is relative intensity in sRGB (MODEL_CARD.md)";

/// One row of panels: the animations (`gif`) or the stills, labelled as such; each panel scales to
/// its share of the column.
fn panels(out: &mut String, pictures: &[Picture], fig: &str, name: &str, captions: &[(&str, &str)], gif: bool) {
    let kind = if gif {
        format!("Animations ({GIF_FPS} frames/s, 8× slow motion; click one for its full size)")
    } else {
        format!("Stills at t = {STILL_T_S} s")
    };
    let _ = writeln!(out, "<p class=\"kind\">{kind}</p>");
    out.push_str("<div class=\"row\">");
    for (letter, caption) in captions {
        let src = format!("img/{fig}_{name}_{letter}.{}", if gif { "gif" } else { "png" });
        let w = pictures.iter().find(|p| p.src == src).map_or(0, |p| p.width);
        let what = if gif { "animation" } else { "still" };
        let _ = writeln!(
            out,
            "<figure style=\"max-width:{w}px\">{}<figcaption><b>{letter}</b> ({what}) {caption}</figcaption></figure>",
            img_tag(pictures, &src, &format!("{fig} {name} {letter} {what}"), None)
        );
    }
    out.push_str("</div>\n");
}

/// Writes `index` and `root/results.json`.
pub fn write_report(
    root: &Path,
    index: &Path,
    scenes: &[SceneResult],
    pictures: &[Picture],
    selectivity: &[SelectivityRow],
    wall_s: f64,
) -> Result<()> {
    let mut h = String::new();
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>chromadvs demo</title>\
         <style>{STYLE}</style><script>{CHECK_SCRIPT}</script></head><body>\n\
         <h1>chromadvs demo: colour events from a colour DVS</h1>\n\
         <p>Everything on this page was computed by <code>chromadvs demo</code> ({}) in {wall_s:.1} s: the \
         built-in stimuli were simulated on the SDAVIS192 model (RGBW <code>RG/BW</code> CFA, θ<sub>ON</sub> \
         0.25, θ<sub>OFF</sub> 0.20, 200 frames/s for 1 s), reconstructed with every method and scored against \
         the ground truth. Animations play at {GIF_FPS} frames/s (8× slow motion); stills are at t = \
         {STILL_T_S} s. The events, ground truth and reconstructions are in <code>data/</code> and the numbers \
         in <code>results.json</code>. <span id=\"image-check\">checking images…</span></p>\n",
        crate::formats::StreamInfo::mono(1, 1).tool
    );
    let fig2 = [
        ("A", "the stimulus"),
        ("B", "as the silicon sees it: each pixel's photocurrent after its colour filter and QE, in its channel's colour (W grey), scaled so the brightest is full scale"),
        ("C", "DVS 2D histogram of the events between two frames: ON white, OFF black, no event grey"),
        ("D", "naive reconstruction (paper III.A) from the true first frame"),
        ("E", LEARNED_CAPTION),
    ];
    h.push_str("<h2>Fig. 2: colour events from the paper's stimuli</h2>\n");
    for name in ["rainbow", "blobs"] {
        let _ = writeln!(h, "<h3>stimulus:{name}, 32 × 32</h3>");
        panels(&mut h, pictures, "fig2", name, &fig2, true);
        panels(&mut h, pictures, "fig2", name, &fig2, false);
    }
    h.push_str("<h2>Fig. 3: spectral quantum efficiency of the SDAVIS192 channels</h2>\n<figure>");
    h.push_str(&img_tag(pictures, "img/fig3_qe.png", "QE curves", Some(800)).replace("<img ", "<img class=\"plot\" "));
    h.push_str("<figcaption>R, G, B and W external QE against wavelength (the built-in model; <a href=\"img/fig3_qe.svg\">SVG</a>)</figcaption></figure>\n");
    let fig4 = [
        ("A", "stimulus:checker-wave: the frame starts pure white, the ColorChecker enters from the left and is waved in front of the white background"),
        (
            "B",
            "colour events: an ON event in its channel's colour (R, G, B, W white), every OFF event black",
        ),
        ("C", "naive reconstruction from a white start (the paper's protocol)"),
        ("D", "computational (Poisson) reconstruction from a white start"),
        ("E", LEARNED_CAPTION),
    ];
    h.push_str("<h2>Fig. 4: the ColorChecker waved in front of a white background, 120 × 80</h2>\n");
    h.push_str("<p>As in the paper, “objects moving in front of a white background, where the initial frame could be pure white”: the paper's methods (C, D) start from white, which is right before the chart enters. The colour pipeline undoes the sensor model's channel crosstalk, then applies the paper's white balance (grey world and W scaling). E, the learned network, knows no start frame: it is scored with the blind start below. A patch is scored only in frames where it is wholly in view.</p>\n");
    panels(&mut h, pictures, "fig4", "checker", &fig4, true);
    panels(&mut h, pictures, "fig4", "checker", &fig4, false);
    // Per-patch ΔE00.
    h.push_str(
        "<h3>ΔE<sub>00</sub> of each patch, white start (mean colour over the patch, every frame where it is wholly in view)</h3>\n<table><tr><th>patch</th>",
    );
    let charts: Vec<&SceneResult> = scenes.iter().filter(|s| s.spec.checker).collect();
    let white = |c: &SceneResult| -> Vec<usize> {
        (0..c.methods.len())
            .filter(|&k| c.methods[k].start == Start::White)
            .collect()
    };
    for c in &charts {
        for m in white(c).into_iter().map(|k| &c.methods[k]) {
            let _ = write!(h, "<th>{} {}</th>", m.method.name(), c.spec.realism);
        }
    }
    h.push_str("</tr>\n");
    if let Some(first) = charts.first() {
        let n = first.methods[0].eval.overall.patches.as_ref().map_or(0, |p| p.len());
        for i in 0..n {
            let name = &first.methods[0].eval.overall.patches.as_ref().unwrap()[i].name;
            let _ = write!(h, "<tr><td class=\"l\">{} {name}</td>", i + 1);
            for c in &charts {
                for m in white(c).into_iter().map(|k| &c.methods[k]) {
                    let v = m
                        .eval
                        .overall
                        .patches
                        .as_ref()
                        .and_then(|p| p.get(i))
                        .and_then(|p| p.delta_e00);
                    match v {
                        Some(v) => {
                            let _ = write!(h, "<td>{v:.2}</td>");
                        }
                        None => h.push_str("<td>–</td>"),
                    }
                }
            }
            h.push_str("</tr>\n");
        }
    }
    h.push_str("</table>\n");
    h.push_str(&selectivity_section(selectivity));
    h.push_str("<h2>Single pixels: brightness, reference and events</h2>\n<p>The top-left RGBW tile of the rainbow stimulus: each pixel's true brightness L, the reference level its events imply (θ per event) and its ON and OFF events.</p>\n");
    for pair in [["R", "G"], ["B", "W"]] {
        h.push_str("<div class=\"row\">");
        for ch in pair {
            let src = format!("img/trace_{ch}.png");
            let _ = writeln!(
                h,
                "<figure style=\"max-width:{}px\">{}<figcaption>channel {ch}</figcaption></figure>",
                super::TRACE_SIZE.0,
                img_tag(pictures, &src, &format!("trace {ch}"), None).replace("<img ", "<img class=\"plot\" ")
            );
        }
        h.push_str("</div>\n");
    }
    // What was measured.
    h.push_str(
        "<h2>What this run measured</h2>\n<h3>Events</h3>\n<table><tr><th>scene</th><th>pixels</th><th>realism</th>",
    );
    for ch in ["R", "G", "B", "W"] {
        let _ = write!(h, "<th>{ch} ON</th><th>{ch} OFF</th>");
    }
    h.push_str("<th>ON share</th><th>simulation (s)</th></tr>\n");
    for s in scenes {
        let sim = &s.simulation;
        let _ = write!(
            h,
            "<tr><td class=\"l\">{}</td><td>{}x{}</td><td class=\"l\">{}</td>",
            s.spec.name, sim.width, sim.height, s.spec.realism
        );
        for ch in ["R", "G", "B", "W"] {
            let c = sim.channels.iter().find(|c| c.channel == ch);
            let _ = write!(
                h,
                "<td>{}</td><td>{}</td>",
                c.map_or(0, |c| c.on),
                c.map_or(0, |c| c.off)
            );
        }
        let share = sim.events_on as f64 / (sim.events_total.max(1)) as f64;
        let _ = writeln!(h, "<td>{:.1} %</td><td>{:.3}</td></tr>", 100.0 * share, sim.run.wall_s);
    }
    h.push_str("</table>\n<h3>Reconstruction quality</h3>\n<p>Against the ground truth, frames matched by time, one table per start so that every table compares the methods under one protocol. PSNR (dB, data range 1; higher is better, ∞ when identical) and SSIM on luminance (Gaussian window σ 1.5, as EVREAL; 1 is identical); mean CIEDE2000 over the pixels and, for the chart, over the 24 patch means (ΔE<sub>00</sub> ≈ 1 is a just-noticeable difference, above 10 a different colour). A reconstruction starting from a wrong frame carries that error wherever the scene never changes, so the white and grey starts score low on scenes that are in view from t = 0. The same numbers come out of <code>chromadvs eval --truth data/SCENE/truth --recon data/SCENE/METHOD_START --json</code> (add <code>--checker checker-wave</code> for the chart).</p>\n");
    for start in Start::ALL {
        let _ = writeln!(h, "<h4>Start {}</h4>", start.describe());
        h.push_str("<table><tr><th>scene</th><th>method</th><th>frames</th><th>PSNR</th><th>SSIM</th><th>ΔE<sub>00</sub> mean</th><th>patch ΔE<sub>00</sub> mean</th><th>wall (s)</th></tr>\n");
        for s in scenes {
            for (k, m) in s.methods.iter().enumerate().filter(|(_, m)| m.start == start) {
                let o = &m.eval.overall;
                let _ = write!(
                    h,
                    "<tr><td class=\"l\">{}</td><td class=\"l\">{}</td><td>{}</td>",
                    s.spec.name,
                    m.method.name(),
                    o.frames_matched
                );
                h.push_str(&metric_cell(root, s, k, "psnr", o.psnr, 2));
                h.push_str(&metric_cell(root, s, k, "ssim", Some(o.ssim), 4));
                h.push_str(&metric_cell(root, s, k, "delta_e00_mean", Some(o.delta_e00_mean), 2));
                match o.patches_delta_e00_mean {
                    Some(v) => h.push_str(&metric_cell(root, s, k, "patches_delta_e00_mean", Some(v), 2)),
                    None => h.push_str("<td>–</td>"),
                }
                let _ = writeln!(h, "<td>{:.3}</td></tr>", m.reconstruction.wall_s);
            }
        }
        h.push_str("</table>\n");
    }
    h.push_str("</body></html>\n");
    write_atomic(index, h.as_bytes(), &Default::default())?;

    let json = serde_json::json!({
        "tool": crate::formats::StreamInfo::mono(1, 1).tool,
        "wall_s": wall_s,
        "pictures": pictures,
        "selectivity": selectivity,
        "scenes": scenes.iter().map(|s| serde_json::json!({
            "name": s.spec.name,
            "input": s.spec.input,
            "size": s.spec.size,
            "realism": s.spec.realism,
            "events": s.simulation.events_total,
            "on": s.simulation.events_on,
            "off": s.simulation.events_off,
            "channels": s.simulation.channels,
            "methods": s.methods.iter().map(|m| serde_json::json!({
                "method": m.method.name(),
                "start": m.start.name(),
                "truth": rel(root, &s.dir.join("truth")),
                "recon": rel(root, &m.dir),
                "overall": m.eval.overall,
            })).collect::<Vec<_>>(),
        })).collect::<Vec<_>>(),
    });
    let text = serde_json::to_string_pretty(&json).map_err(|e| Error::External(format!("results.json: {e}")))?;
    write_atomic(
        &root.join("results.json"),
        format!("{text}\n").as_bytes(),
        &Default::default(),
    )
}

/// The colour-selectivity table: the SDAVIS192's channels under each illuminant, with and without
/// the IR cut.
fn selectivity_section(rows: &[SelectivityRow]) -> String {
    let mut h = String::from(
        "<h2>Colour selectivity: real spectra and an IR-cut filter</h2>\n<p>The paper sees “no immediately visible \
         difference in the separated DVS channel outputs” for real colours, whose spectra are much wider than a \
         primary, and suggests an NIR-blocking filter “could increase color selectivity”. Here the 24 ColorChecker \
         reflectances (measured 380–730 nm, held at their end values beyond) under each light are integrated \
         against the SDAVIS192 QE over 300–1100 nm, white balanced per channel. <b>κ</b> is the condition number \
         of the 24 × 3 response matrix of the colour channels R, G, B (1 is ideal; larger means the channels see \
         more of the same thing and noise is amplified more when colours are recovered), <b>spread</b> the RMS \
         spread of the patches' (r, g) chromaticities (larger separates colours better). <b>κ with W</b> adds the \
         unfiltered W column; it rises with the filter, because the cleaner R, G and B become, the more nearly W \
         (which sees about their sum) is their combination. Same numbers: \
         <code>chromadvs sensors selectivity sdavis192 --illuminant a --ir-cut 700</code>.</p>\n\
         <table><tr><th>illuminant</th><th>IR cut</th><th>κ (R, G, B)</th><th>spread</th><th>κ with W</th></tr>\n",
    );
    for r in rows {
        let cut = r.ir_cut_nm.map_or("none".to_string(), |nm| format!("{nm} nm"));
        let spread = r.chromaticity_spread.map_or("–".to_string(), |v| format!("{v:.4}"));
        let kappa = r.condition_number.map_or("–".to_string(), |v| format!("{v:.1}"));
        let _ = writeln!(
            h,
            "<tr><td class=\"l\">{}</td><td class=\"l\">{cut}</td><td>{kappa}</td><td>{spread}</td><td>{:.1}</td></tr>",
            r.illuminant, r.condition_number_all
        );
    }
    h.push_str("</table>\n");
    h
}
