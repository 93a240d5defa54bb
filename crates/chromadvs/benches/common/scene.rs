//! A synthetic, natural-looking moving colour scene for benchmarks and the frame generator
//! (`examples/make_frames.rs`): smooth colour fields plus a few octaves of finer texture, all
//! panning by [`PAN_PX_PER_FRAME`] pixels per frame (right and a little down), 8-bit sRGB. At 240 fps
//! on the davis346-color preset it gives a few hundredths of an event per pixel per frame, the order
//! of real video at that frame rate. Shared by `#[path]` include, so it has no crate of its own.

#![allow(dead_code)]

use std::path::Path;

/// Horizontal pan, pixels per frame (the vertical pan is 0.35 of this).
pub const PAN_PX_PER_FRAME: f32 = 1.0;

/// Shared brightness texture: (amplitude, kx, ky, phase), frequencies in radians per pixel, from
/// broad shading to a 20-pixel grain.
const LUMA: [(f32, f32, f32, f32); 6] = [
    (0.16, 0.0061, 0.0043, 0.0),
    (0.08, 0.0210, -0.0150, 1.3),
    (0.07, -0.0470, 0.0410, 0.2),
    (0.045, 0.1300, -0.0900, 0.4),
    (0.025, 0.2900, 0.2100, 5.0),
    (0.025, -0.2700, 0.2300, 1.1),
];

/// Per-channel colour variation on top (smooth, large-scale), same layout.
const CHROMA: [[(f32, f32, f32, f32); 2]; 3] = [
    [(0.12, -0.0050, 0.0070, 0.7), (0.05, 0.0170, 0.0230, 2.9)],
    [(0.10, 0.0072, -0.0031, 2.2), (0.05, -0.0240, -0.0130, 0.5)],
    [(0.12, 0.0039, 0.0081, 4.0), (0.05, 0.0290, -0.0110, 1.8)],
];

fn waves(list: &[(f32, f32, f32, f32)], u: f32, v: f32) -> f32 {
    list.iter()
        .map(|&(a, kx, ky, ph)| a * (kx * u + ky * v + ph).sin())
        .sum()
}

/// Writes frame `k` (row-major RGB8, `w` × `h`) into `out` (resized to w·h·3).
pub fn render_frame(k: usize, w: usize, h: usize, out: &mut Vec<u8>) {
    out.clear();
    out.reserve(w * h * 3);
    let dx = k as f32 * PAN_PX_PER_FRAME;
    let dy = 0.35 * dx;
    for y in 0..h {
        let v = y as f32 + dy;
        for x in 0..w {
            let u = x as f32 + dx;
            let l = 0.5 + waves(&LUMA, u, v);
            for chroma in &CHROMA {
                let s = l + waves(chroma, u, v);
                out.push((s.clamp(0.0, 1.0) * 255.0 + 0.5) as u8);
            }
        }
    }
}

/// Frame `k` as an owned RGB8 buffer.
pub fn frame(k: usize, w: usize, h: usize) -> Vec<u8> {
    let mut v = Vec::new();
    render_frame(k, w, h, &mut v);
    v
}

/// Writes frames `0..n` as `DIR/frame_NNNNNN.png` (8-bit RGB, the `image` crate's default PNG
/// compression), in parallel on the rayon pool.
pub fn write_folder(dir: &Path, n: usize, w: usize, h: usize) -> std::io::Result<()> {
    use rayon::prelude::*;
    std::fs::create_dir_all(dir)?;
    (0..n).into_par_iter().try_for_each(|k| {
        let buf = frame(k, w, h);
        let path = dir.join(format!("frame_{k:06}.png"));
        image::save_buffer(&path, &buf, w as u32, h as u32, image::ExtendedColorType::Rgb8)
            .map_err(std::io::Error::other)
    })
}
