//! `chromadvs demo`: one offline HTML report that reproduces the founding paper's figures on the built-in
//! stimuli — Fig. 2 (stimulus, silicon view, DVS histogram, naive reconstruction) for the rainbow and the
//! blobs, Fig. 3 (the SDAVIS192 QE curves), Fig. 4 (the moving ColorChecker: stimulus, colour events, naive and
//! computational reconstructions, per-patch ΔE00), single-pixel traces, and a table of what this run measured.
//!
//! Everything is computed by the run: the simulations, reconstructions and scores are kept under
//! `DIR/data/` (events, ground truth, reconstructions), the pictures under `DIR/img/`, the numbers also in
//! `DIR/results.json`, so every figure and number can be regenerated or checked with `chromadvs eval`.

pub mod html;
pub mod images;
pub mod scene;

use crate::error::{Result, ResultExt};
use crate::io::output::Outputs;
use crate::io::output_dir::{Layout, OutputDir};
use crate::reconstruct::Method;
use crate::rendering::{qe_plot, render, PixelTraceOptions, RenderMode, RenderOptions, Window};
use crate::sensor::presets::preset;
use crate::spectral::selectivity::selectivity;
use crate::spectral::Illuminant;
use images::gif_and_still;
use scene::{methods_for, recon_dir, SceneResult, SceneSpec, Start};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Where to write the report.
#[derive(Clone, Debug)]
pub struct DemoOptions {
    /// Output folder (default `chromadvs-demo`), built under a temporary name and renamed into place when
    /// the report is complete.
    pub out: PathBuf,
    /// Replace an existing report folder (`--overwrite`).
    pub overwrite: bool,
}

/// One picture of the report: its path relative to the report and its size in pixels.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct Picture {
    /// Relative path, e.g. `img/fig2_rainbow_A.gif`.
    pub src: String,
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
}

/// One row of the report's colour-selectivity table.
#[derive(Clone, Debug, serde::Serialize)]
pub struct SelectivityRow {
    /// Illuminant name.
    pub illuminant: &'static str,
    /// IR-cut filter's 50 % point, nm; None without a filter.
    pub ir_cut_nm: Option<f64>,
    /// Condition number of the 24 × 3 (R, G, B) response matrix.
    pub condition_number: Option<f64>,
    /// Condition number of the 24 × 4 matrix, W included.
    pub condition_number_all: f64,
    /// RMS spread of the patches' (r, g) chromaticities.
    pub chromaticity_spread: Option<f64>,
}

/// The SDAVIS192's selectivity under D65, A and the LED, without and with an IR cut at [`IR_CUT_NM`].
pub fn selectivity_rows() -> Result<Vec<SelectivityRow>> {
    let mut rows = Vec::new();
    for light in [Illuminant::D65, Illuminant::A, Illuminant::Led] {
        for cut in [None, Some(IR_CUT_NM)] {
            let mut s = preset("sdavis192")?;
            if let Some(nm) = cut {
                s.qe = s.qe.with_ir_cut(nm)?;
            }
            let sel = selectivity(&s, light);
            rows.push(SelectivityRow {
                illuminant: light.name(),
                ir_cut_nm: cut,
                condition_number: sel.condition_number,
                condition_number_all: sel.condition_number_all,
                chromaticity_spread: sel.chromaticity_spread,
            });
        }
    }
    Ok(rows)
}

/// A finished demo.
#[derive(Clone, Debug)]
pub struct DemoReport {
    /// `DIR/index.html`.
    pub index: PathBuf,
    /// The scenes, with their numbers.
    pub scenes: Vec<SceneResult>,
    /// Every picture the report shows.
    pub pictures: Vec<Picture>,
    /// Wall time, s.
    pub wall_s: f64,
}

/// The scenes of the report: the paper's 32×32 stimuli, and the chart waved in front of white
/// (`stimulus:checker-wave`, Fig. 4's protocol) with ideal and noisy pixels.
pub fn scenes() -> Vec<SceneSpec> {
    let base = |name, input, size, realism, init_white, checker| SceneSpec {
        name,
        input,
        size,
        realism,
        fps: 200.0,
        duration_s: 1.0,
        init_white,
        checker,
    };
    vec![
        base("rainbow", "stimulus:rainbow", "32x32", "ideal", false, false),
        base("blobs", "stimulus:blobs", "32x32", "ideal", false, false),
        base("checker", "stimulus:checker-wave", "120x80", "ideal", true, true),
        base(
            "checker_noisy",
            "stimulus:checker-wave",
            "120x80",
            "typical",
            true,
            true,
        ),
    ]
}

/// Magnification of the pictures of a scene: 32×32 stimuli by 8, the 120×80 chart by 3.
fn scale_for(spec: &SceneSpec) -> usize {
    if spec.size == "32x32" {
        8
    } else {
        3
    }
}

/// Playback rate of the report's GIFs (the scenes are 200 frames/s: 8× slow motion).
pub const GIF_FPS: f64 = 25.0;
/// Size of the single-pixel trace plots as the page shows them, CSS pixels (the PNG has twice as many).
pub const TRACE_SIZE: (u32, u32) = (560, 380);
/// Cut-off of the IR-cut filter the report's selectivity table compares, nm.
pub const IR_CUT_NM: f64 = 700.0;
/// Time of the still frames, s.
pub const STILL_T_S: f64 = 0.5;

struct Steps<'a> {
    done: usize,
    total: usize,
    progress: &'a mut dyn FnMut(usize, usize, &str),
}

impl Steps<'_> {
    fn step(&mut self, what: &str) -> Result<()> {
        crate::io::interrupt::check()?;
        (self.progress)(self.done, self.total, what);
        self.done += 1;
        Ok(())
    }
}

/// Writes the report into `opts.out`. `progress(done, total, what)` is called before each step.
pub fn run_demo(opts: &DemoOptions, progress: &mut dyn FnMut(usize, usize, &str)) -> Result<DemoReport> {
    let start = Instant::now();
    let out = OutputDir::create(&opts.out, &Outputs::new(opts.overwrite), &Layout::DEMO)?;
    let root = &out.path().to_path_buf();
    let img = root.join("img");
    std::fs::create_dir_all(&img).at(&img)?;
    let specs = scenes();
    let mut steps = Steps {
        done: 0,
        total: specs.len() * (1 + Start::ALL.iter().map(|&s| methods_for(s).len()).sum::<usize>()) + 8,
        progress,
    };
    let mut results = Vec::new();
    for spec in &specs {
        steps.step(&format!("simulating {}", spec.name))?;
        let (dir, simulation) = scene::simulate(spec, root)?;
        let mut methods = Vec::new();
        for start in Start::ALL {
            for m in methods_for(start) {
                steps.step(&format!(
                    "{}: {} reconstruction, {} start",
                    spec.name,
                    m.name(),
                    start.name()
                ))?;
                methods.push(scene::reconstruct_and_score(spec, &dir, m, start)?);
            }
        }
        results.push(SceneResult {
            spec: spec.clone(),
            dir,
            simulation,
            methods,
        });
    }
    let mut pictures = Vec::new();
    let sdavis = preset("sdavis192")?;
    let rel = |p: &Path| p.strip_prefix(root).unwrap_or(p).to_string_lossy().replace('\\', "/");
    let add = |pictures: &mut Vec<Picture>, path: &Path, (w, h): (usize, usize)| {
        pictures.push(Picture {
            src: rel(path),
            width: w,
            height: h,
        })
    };
    // Fig. 2 and Fig. 4 panels.
    for r in &results {
        if r.spec.name == "checker_noisy" {
            continue;
        }
        steps.step(&format!("{}: figures", r.spec.name))?;
        let s = scale_for(&r.spec);
        let fig = if r.spec.checker { "fig4" } else { "fig2" };
        let name = r.spec.name;
        let panel = |letter: &str, dir: &Path, silicon: bool, pictures: &mut Vec<Picture>| -> Result<()> {
            let gif = img.join(format!("{fig}_{name}_{letter}.gif"));
            let still = img.join(format!("{fig}_{name}_{letter}.png"));
            let size = gif_and_still(
                dir,
                silicon.then_some((&sdavis.cfa, 1e-3)),
                s,
                GIF_FPS,
                STILL_T_S,
                &gif,
                &still,
            )?;
            add(pictures, &gif, size);
            add(pictures, &still, size);
            Ok(())
        };
        panel("A", &r.dir.join("truth"), false, &mut pictures)?;
        let events = r.dir.join("events.txt");
        let render_opts = |mode| RenderOptions {
            mode,
            window: Window::Time {
                bin_us: (scene::bin_ms(&r.spec) * 1000.0).round() as i64,
            },
            tau_us: None,
            scale: 1,
            playback_fps: GIF_FPS,
            source: Default::default(),
            outputs: Outputs::default(),
        };
        if r.spec.checker {
            let colour = r.dir.join("color_events");
            render(&events, &colour, &render_opts(RenderMode::Color), &mut |_| {})?;
            panel("B", &colour, false, &mut pictures)?;
            let start = scene::figure_start(&r.spec);
            panel("C", &recon_dir(&r.dir, Method::Naive, start), false, &mut pictures)?;
            panel("D", &recon_dir(&r.dir, Method::Poisson, start), false, &mut pictures)?;
            panel(
                "E",
                &recon_dir(&r.dir, Method::Learned, Start::Blind),
                false,
                &mut pictures,
            )?;
        } else {
            panel("B", &r.dir.join("truth"), true, &mut pictures)?;
            let hist = r.dir.join("histogram");
            render(&events, &hist, &render_opts(RenderMode::Histogram), &mut |_| {})?;
            panel("C", &hist, false, &mut pictures)?;
            panel(
                "D",
                &recon_dir(&r.dir, Method::Naive, scene::figure_start(&r.spec)),
                false,
                &mut pictures,
            )?;
            panel(
                "E",
                &recon_dir(&r.dir, Method::Learned, Start::Blind),
                false,
                &mut pictures,
            )?;
        }
    }
    // Fig. 3.
    steps.step("QE curves")?;
    let qe = qe_plot(&sdavis);
    let (svg, png) = (img.join("fig3_qe.svg"), img.join("fig3_qe.png"));
    qe.save(&svg, &Outputs::default())?;
    qe.save(&png, &Outputs::default())?;
    add(&mut pictures, &png, (qe.size.0 as usize * 2, qe.size.1 as usize * 2));
    // Single-pixel traces of the top-left tile of the rainbow.
    steps.step("single-pixel traces")?;
    let rainbow = &results[0];
    for (x, y) in [(0usize, 0usize), (1, 0), (0, 1), (1, 1)] {
        let ch = sdavis.cfa.channel_at(x, y).letter();
        let mut plot = crate::rendering::pixel_trace_plot(
            &rainbow.dir.join("events.txt"),
            &PixelTraceOptions {
                x,
                y,
                truth: Some(rainbow.dir.join("truth")),
                ..Default::default()
            },
        )?;
        // Drawn at the size the page shows it (two per row), so its 14 px labels stay 14 px.
        plot.size = TRACE_SIZE;
        let path = img.join(format!("trace_{ch}.png"));
        plot.save(&path, &Outputs::default())?;
        add(
            &mut pictures,
            &path,
            (plot.size.0 as usize * 2, plot.size.1 as usize * 2),
        );
    }
    steps.step("writing index.html")?;
    let wall_s = start.elapsed().as_secs_f64();
    let index = root.join("index.html");
    let selectivity = selectivity_rows()?;
    html::write_report(root, &index, &results, &pictures, &selectivity, wall_s)?;
    out.commit()?;
    // The report's paths, under the folder's final name.
    let moved = |p: &Path| match p.strip_prefix(root) {
        Ok(rel) => opts.out.join(rel),
        Err(_) => p.to_path_buf(),
    };
    for r in &mut results {
        r.dir = moved(&r.dir);
        for m in &mut r.methods {
            m.dir = moved(&m.dir);
        }
    }
    Ok(DemoReport {
        index: moved(&index),
        scenes: results,
        pictures,
        wall_s,
    })
}
