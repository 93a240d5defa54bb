//! Writes a panning natural-statistics scene as 8-bit grey frames, for the end-to-end throughput
//! benchmark (`scripts/bench_throughput.sh`, issue 17):
//!
//! ```sh
//! cargo run --release -p chromadvs --example make_pan_frames -- DIR N [WxH] [--tiff]
//! ```
//!
//! The scene is a *dead-leaves* image (Matheron's model, the standard procedural model of natural
//! image statistics: opaque discs of random grey, radii drawn from a 1/r³ density between 24 and
//! 500 pixels, dropped until the canvas is covered, so the picture has occlusion edges at many
//! scales and a close to 1/f² power spectrum), with a mild smooth shading and a faint deterministic
//! grain on top. The canvas is generated once, wider than a frame, and each frame is a crop of it
//! panned by 1 pixel right and 0.35 down per frame, sampled bilinearly (so sub-pixel motion blends
//! edges as a camera does). Everything is seeded: the same arguments give the same files. At
//! 1280 × 720 the 100 frames give 8,279,572 events with `--sensor mono --theta-on 0.2 --theta-off
//! 0.2` (0.090 per pixel per frame; issue 17's case has about 8.2 M).
//!
//! Frames are `DIR/frame_000000.png` … (8-bit grey, the `image` crate's default PNG compression),
//! or `.tif` (uncompressed 8-bit grey) with `--tiff`.

use std::path::PathBuf;
use std::process::ExitCode;

/// Pan per frame, pixels (x right, y down).
const PAN: (f32, f32) = (1.0, 0.35);

/// SplitMix64: a small, fixed generator so the scene never depends on a crate's version.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    fn unit(&mut self) -> f32 {
        (self.next() >> 40) as f32 / (1u64 << 24) as f32
    }
}

/// The dead-leaves canvas (`cw` × `ch`, values 0..1), leaves dropped front to back: a pixel keeps
/// the first leaf that covers it.
fn dead_leaves(cw: usize, ch: usize, seed: u64) -> Vec<f32> {
    let mut rng = Rng(seed);
    let mut canvas = vec![f32::NAN; cw * ch];
    let mut uncovered = cw * ch;
    let (rmin, rmax) = (24.0f32, 500.0f32);
    // Radii with density ∝ 1/r³ on [rmin, rmax], by inverting the distribution function.
    let (a, b) = (1.0 / (rmin * rmin), 1.0 / (rmax * rmax));
    let mut leaves = 0usize;
    while uncovered > cw * ch / 2000 && leaves < 3_000_000 {
        leaves += 1;
        let r = 1.0 / (a - rng.unit() * (a - b)).sqrt();
        let cx = rng.unit() * (cw as f32 + 2.0 * r) - r;
        let cy = rng.unit() * (ch as f32 + 2.0 * r) - r;
        // Grey levels spread over most of the range, a little biased to mid-tones.
        let g = 0.08 + 0.84 * (0.5 * (rng.unit() + rng.unit()));
        let (x0, x1) = ((cx - r).max(0.0) as usize, ((cx + r).ceil() as usize).min(cw));
        let (y0, y1) = ((cy - r).max(0.0) as usize, ((cy + r).ceil() as usize).min(ch));
        for y in y0..y1 {
            let dy = y as f32 + 0.5 - cy;
            let row = &mut canvas[y * cw..(y + 1) * cw];
            for (x, p) in row.iter_mut().enumerate().take(x1).skip(x0) {
                let dx = x as f32 + 0.5 - cx;
                if p.is_nan() && dx * dx + dy * dy <= r * r {
                    *p = g;
                    uncovered -= 1;
                }
            }
        }
    }
    for (i, p) in canvas.iter_mut().enumerate() {
        let (x, y) = ((i % cw) as f32, (i / cw) as f32);
        let base = if p.is_nan() { 0.5 } else { *p };
        // Smooth shading (an illumination gradient) and a fine grain (texture on the leaves).
        let shade = 0.85 + 0.15 * (0.0021 * x + 0.0013 * y).sin();
        let grain = 0.006 * ((0.91 * x + 0.37 * y).sin() * (0.53 * x - 0.77 * y).cos());
        *p = (base * shade + grain).clamp(0.0, 1.0);
    }
    canvas
}

/// Frame `k`: the canvas crop at the pan offset, bilinear, as 8-bit grey.
fn frame(canvas: &[f32], cw: usize, k: usize, w: usize, h: usize) -> Vec<u8> {
    let (ox, oy) = (PAN.0 * k as f32, PAN.1 * k as f32);
    let (ix, iy) = (ox.floor() as usize, oy.floor() as usize);
    let (fx, fy) = (ox - ox.floor(), oy - oy.floor());
    let mut out = Vec::with_capacity(w * h);
    for y in 0..h {
        let r0 = &canvas[(iy + y) * cw + ix..];
        let r1 = &canvas[(iy + y + 1) * cw + ix..];
        for x in 0..w {
            let top = r0[x] * (1.0 - fx) + r0[x + 1] * fx;
            let bot = r1[x] * (1.0 - fx) + r1[x + 1] * fx;
            let v = top * (1.0 - fy) + bot * fy;
            out.push((v * 255.0 + 0.5) as u8);
        }
    }
    out
}

fn main() -> ExitCode {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let tiff = if let Some(i) = args.iter().position(|a| a == "--tiff") {
        args.remove(i);
        true
    } else {
        false
    };
    if args.len() < 2 || args.len() > 3 {
        eprintln!("usage: make_pan_frames DIR N [WxH] [--tiff]   (default 1280x720)");
        return ExitCode::from(2);
    }
    let dir = PathBuf::from(&args[0]);
    let Ok(n) = args[1].parse::<usize>() else {
        eprintln!("make_pan_frames: N must be a whole number, got '{}'", args[1]);
        return ExitCode::from(2);
    };
    let (w, h) = match args.get(2).map(|s| chromadvs::config::parse_size(s, "WxH")) {
        None => (1280, 720),
        Some(Ok(size)) => size,
        Some(Err(e)) => {
            eprintln!("make_pan_frames: {e}");
            return ExitCode::from(2);
        }
    };
    let start = std::time::Instant::now();
    let cw = w + (PAN.0 * n as f32).ceil() as usize + 2;
    let ch = h + (PAN.1 * n as f32).ceil() as usize + 2;
    let canvas = dead_leaves(cw, ch, 17);
    if let Err(e) = std::fs::create_dir_all(&dir) {
        eprintln!("make_pan_frames: {}: {e}", dir.display());
        return ExitCode::from(1);
    }
    use rayon::prelude::*;
    let ext = if tiff { "tif" } else { "png" };
    let written = (0..n).into_par_iter().try_for_each(|k| {
        let buf = frame(&canvas, cw, k, w, h);
        let path = dir.join(format!("frame_{k:06}.{ext}"));
        image::save_buffer(&path, &buf, w as u32, h as u32, image::ExtendedColorType::L8)
            .map_err(|e| format!("{}: {e}", path.display()))
    });
    if let Err(e) = written {
        eprintln!("make_pan_frames: {e}");
        return ExitCode::from(1);
    }
    eprintln!(
        "make_pan_frames: wrote {n} {ext} frames of {w}x{h} to {} in {:.1} s",
        dir.display(),
        start.elapsed().as_secs_f64()
    );
    ExitCode::SUCCESS
}
