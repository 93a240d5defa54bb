//! Pictures for the demo report: the silicon's view of a stimulus, stills and animated GIFs made from the
//! frame folders that the simulator, `render` and `reconstruct` write, magnified with nearest neighbour.

use crate::error::{Error, Result, ResultExt};
use crate::io::atomic::write_atomic;
use crate::io::frames_out::{open_writer, OutFrame, WriterOptions};
use crate::io::npy::read_npy_f32;
use crate::sensor::{Cfa, Channel};
use std::path::{Path, PathBuf};

/// Display colour of each channel for the silicon view (linear, 0–1): a pixel shows its photocurrent in it.
fn channel_tint(ch: Channel) -> [f32; 3] {
    match ch {
        Channel::R => [1.0, 0.0, 0.0],
        Channel::G => [0.0, 1.0, 0.0],
        Channel::B => [0.0, 0.0, 1.0],
        Channel::W => [1.0, 1.0, 1.0],
    }
}

fn srgb_encode(v: f32) -> u8 {
    let v = v.clamp(0.0, 1.0);
    let e = if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    };
    (e * 255.0).round() as u8
}

/// The frames of a folder written like the simulator's `--save-frames`: (time s, PNG path, npy path).
pub fn folder_frames(dir: &Path) -> Result<Vec<(f64, PathBuf, PathBuf)>> {
    let ts = dir.join("timestamps.txt");
    let text = std::fs::read_to_string(&ts).at(&ts)?;
    let mut out = Vec::new();
    for (i, line) in text.lines().filter(|l| !l.trim().is_empty()).enumerate() {
        let t: f64 = line
            .split_whitespace()
            .next()
            .and_then(|v| v.parse().ok())
            .ok_or_else(|| Error::format(&ts, format!("line {}", i + 1), "not a time in seconds"))?;
        out.push((
            t,
            dir.join("frames").join(format!("{i:06}.png")),
            dir.join("log").join(format!("{i:06}.npy")),
        ));
    }
    if out.is_empty() {
        return Err(Error::format(&ts, "line 1", "no frames"));
    }
    Ok(out)
}

/// Index of the frame nearest to `t_s`.
pub fn nearest(frames: &[(f64, PathBuf, PathBuf)], t_s: f64) -> usize {
    let mut best = 0;
    for (i, f) in frames.iter().enumerate() {
        if (f.0 - t_s).abs() < (frames[best].0 - t_s).abs() {
            best = i;
        }
    }
    best
}

/// The stimulus as the silicon sees it: each pixel's photocurrent I = exp(L) − ε (from the truth's mosaic
/// brightness L), times `gain`, drawn in its CFA channel's colour, sRGB encoded.
pub fn silicon_rgb(log: &[f32], width: usize, cfa: &Cfa, log_eps: f64, gain: f64) -> Vec<u8> {
    let mut out = Vec::with_capacity(log.len() * 3);
    for (i, &l) in log.iter().enumerate() {
        let photocurrent = (gain * ((l as f64).exp() - log_eps)).max(0.0) as f32;
        let tint = channel_tint(cfa.channel_at(i % width, i / width));
        out.extend(tint.iter().map(|&c| srgb_encode(c * photocurrent)));
    }
    out
}

fn load_rgb(path: &Path) -> Result<(usize, usize, Vec<u8>)> {
    let img = image::open(path)
        .map_err(|e| Error::format(path, "image", e.to_string()))?
        .to_rgb8();
    Ok((img.width() as usize, img.height() as usize, img.into_raw()))
}

/// Magnifies `rgb` by `scale` and writes it as a PNG.
pub fn write_still(rgb: &[u8], w: usize, h: usize, scale: usize, path: &Path) -> Result<()> {
    let (sw, sh) = (w * scale, h * scale);
    let mut big = vec![0u8; sw * sh * 3];
    for y in 0..sh {
        for x in 0..sw {
            let s = ((y / scale) * w + x / scale) * 3;
            big[(y * sw + x) * 3..(y * sw + x) * 3 + 3].copy_from_slice(&rgb[s..s + 3]);
        }
    }
    let mut bytes = Vec::new();
    image::ImageEncoder::write_image(
        image::codecs::png::PngEncoder::new(&mut bytes),
        &big,
        sw as u32,
        sh as u32,
        image::ExtendedColorType::Rgb8,
    )
    .map_err(|e| Error::External(format!("{}: PNG encoding: {e}", path.display())))?;
    write_atomic(path, &bytes, &Default::default())
}

/// An animated GIF (magnified by `scale`, at `fps`) of every frame of `dir`, or of the silicon view of its
/// log mosaics when `silicon` is given (one gain for the whole sequence, so the brightest photocurrent shows
/// as full scale); plus a still of the frame nearest `still_t_s`. Returns the image size.
pub fn gif_and_still(
    dir: &Path,
    silicon: Option<(&Cfa, f64)>,
    scale: usize,
    fps: f64,
    still_t_s: f64,
    gif: &Path,
    still: &Path,
) -> Result<(usize, usize)> {
    let frames = folder_frames(dir)?;
    let pick = nearest(&frames, still_t_s);
    let mut gain = 1.0f64;
    if let Some((_, eps)) = silicon {
        let mut peak = 0.0f64;
        for (_, _, npy) in &frames {
            let (_, log) = read_npy_f32(npy)?;
            peak = log.iter().fold(peak, |m, &l| m.max((l as f64).exp() - eps));
        }
        if peak > 0.0 {
            gain = 1.0 / peak;
        }
    }
    let mut writer = None;
    let mut size = (0, 0);
    for (k, (t, png, npy)) in frames.iter().enumerate() {
        let (w, h, rgb) = match silicon {
            None => load_rgb(png)?,
            Some((cfa, eps)) => {
                let (shape, log) = read_npy_f32(npy)?;
                if shape.len() != 2 {
                    return Err(Error::format(npy, "header", "expected an H×W array"));
                }
                (shape[1], shape[0], silicon_rgb(&log, shape[1], cfa, eps, gain))
            }
        };
        let wr = match &mut writer {
            Some(wr) => wr,
            None => {
                size = (w, h);
                writer.insert(open_writer(
                    gif,
                    &WriterOptions {
                        width: w,
                        height: h,
                        playback_fps: fps,
                        scale,
                        outputs: Default::default(),
                        gif_stride: 1,
                    },
                )?)
            }
        };
        wr.write(&OutFrame {
            t_s: *t,
            rgb: &rgb,
            log: None,
        })?;
        if k == pick {
            write_still(&rgb, w, h, scale, still)?;
        }
    }
    if let Some(wr) = writer {
        wr.finish()?;
    }
    Ok((size.0 * scale, size.1 * scale))
}
