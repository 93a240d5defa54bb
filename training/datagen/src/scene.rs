//! Moving scenes: textures (natural images or procedural), layers with shapes, and a homography
//! trajectory per layer, rendered to sRGB frames at any time.

use crate::rng::Rng;
use chromadvs::sensor::{linear_to_srgb, srgb_to_linear};
use std::f64::consts::PI;

/// An RGB image, sRGB-encoded values in [0, 1], row-major.
#[derive(Clone)]
pub struct Texture {
    pub w: usize,
    pub h: usize,
    pub rgb: Vec<f32>,
}

impl Texture {
    fn new(w: usize, h: usize) -> Texture {
        Texture {
            w,
            h,
            rgb: vec![0.0; w * h * 3],
        }
    }

    fn from_fn(w: usize, h: usize, mut f: impl FnMut(f64, f64) -> [f32; 3]) -> Texture {
        let mut t = Texture::new(w, h);
        for y in 0..h {
            for x in 0..w {
                let c = f(x as f64, y as f64);
                t.rgb[(y * w + x) * 3..][..3].copy_from_slice(&c);
            }
        }
        t
    }

    #[inline]
    fn texel(&self, x: isize, y: isize) -> &[f32] {
        // Mirror addressing: any coordinate falls inside the texture.
        let fold = |v: isize, n: usize| {
            let n = n as isize;
            let p = v.rem_euclid(2 * n);
            (if p < n { p } else { 2 * n - 1 - p }) as usize
        };
        let i = (fold(y, self.h) * self.w + fold(x, self.w)) * 3;
        &self.rgb[i..i + 3]
    }

    /// Bilinear sample at (x, y), texel centres at integer + 0.5.
    #[inline]
    pub fn sample(&self, x: f64, y: f64) -> [f32; 3] {
        let (fx, fy) = (x - 0.5, y - 0.5);
        let (x0, y0) = (fx.floor(), fy.floor());
        let (ax, ay) = ((fx - x0) as f32, (fy - y0) as f32);
        let (x0, y0) = (x0 as isize, y0 as isize);
        let (a, b) = (self.texel(x0, y0), self.texel(x0 + 1, y0));
        let (c, d) = (self.texel(x0, y0 + 1), self.texel(x0 + 1, y0 + 1));
        std::array::from_fn(|k| {
            let top = a[k] + (b[k] - a[k]) * ax;
            let bot = c[k] + (d[k] - c[k]) * ax;
            top + (bot - top) * ay
        })
    }

    /// A crop of `w` × `h` at (x0, y0), scaled by `scale` (nearest at integer steps is avoided by
    /// bilinear sampling), optionally mirrored.
    fn crop(&self, x0: f64, y0: f64, w: usize, h: usize, scale: f64, flip: bool) -> Texture {
        Texture::from_fn(w, h, |x, y| {
            let sx = if flip { w as f64 - 1.0 - x } else { x };
            self.sample(x0 + (sx + 0.5) / scale, y0 + (y + 0.5) / scale)
        })
    }
}

/// A random colour as sRGB values.
fn colour(rng: &mut Rng) -> [f32; 3] {
    let sat = rng.range(0.0, 1.0).powf(0.7);
    let base = rng.range(0.05, 0.95);
    std::array::from_fn(|_| (base + sat * (rng.unit() - base)).clamp(0.0, 1.0) as f32)
}

/// Natural-image statistics in colour: a random 3 × 3 mixing near the identity (hue and saturation
/// change), then brightness and contrast.
fn jitter(t: &mut Texture, rng: &mut Rng, grey: bool) {
    let m: [[f32; 3]; 3] = if grey {
        // A grey image gets a two-colour tone map (dark colour to light colour).
        let (a, b) = (colour(rng), colour(rng));
        let (lo, hi) = if a.iter().sum::<f32>() < b.iter().sum::<f32>() {
            (a, b)
        } else {
            (b, a)
        };
        for px in t.rgb.chunks_exact_mut(3) {
            let g = px[0];
            for k in 0..3 {
                px[k] = lo[k] + (hi[k] - lo[k]) * g;
            }
        }
        return;
    } else {
        let s = rng.range(0.6, 1.4) as f32;
        let hue = rng.range(-0.6, 0.6) as f32;
        let (c, sn) = (hue.cos(), hue.sin());
        // Rotation about the grey axis, then saturation scaling about grey.
        let k = 1.0 / 3.0;
        let rot = |i: usize, j: usize| -> f32 {
            let id = if i == j { 1.0 } else { 0.0 };
            let cross = match (i, j) {
                (0, 1) | (1, 2) | (2, 0) => -1.0,
                (1, 0) | (2, 1) | (0, 2) => 1.0,
                _ => 0.0,
            };
            c * id + (1.0 - c) * k + sn * cross * 3f32.sqrt() * k
        };
        std::array::from_fn(|i| std::array::from_fn(|j| k + s * (rot(i, j) - k)))
    };
    let gain = rng.range(0.7, 1.3) as f32;
    let gamma = rng.range(0.7, 1.4) as f32;
    for px in t.rgb.chunks_exact_mut(3) {
        let v = [px[0], px[1], px[2]];
        for i in 0..3 {
            let mixed = m[i][0] * v[0] + m[i][1] * v[1] + m[i][2] * v[2];
            px[i] = (mixed.clamp(0.0, 1.0).powf(gamma) * gain).clamp(0.0, 1.0);
        }
    }
}

/// A smooth random field in about [−1, 1]: a few oriented cosines.
fn smooth_field(rng: &mut Rng, period: f64) -> impl Fn(f64, f64) -> f64 {
    let waves: Vec<(f64, f64, f64, f64)> = (0..4)
        .map(|_| {
            let a = rng.range(0.0, 2.0 * PI);
            let f = 2.0 * PI / (period * rng.range(0.5, 2.0));
            (f * a.cos(), f * a.sin(), rng.range(0.0, 2.0 * PI), rng.range(0.3, 1.0))
        })
        .collect();
    let norm: f64 = waves.iter().map(|w| w.3).sum();
    move |x, y| {
        waves
            .iter()
            .map(|&(kx, ky, p, a)| a * (kx * x + ky * y + p).cos())
            .sum::<f64>()
            / norm
    }
}

/// Value noise of several octaves, in [0, 1].
fn fractal_noise(rng: &mut Rng, w: usize, h: usize, base: f64) -> Vec<f32> {
    let mut out = vec![0.0f32; w * h];
    let mut amp = 1.0f32;
    let mut cell = base;
    let mut total = 0.0f32;
    for _ in 0..5 {
        let gw = (w as f64 / cell).ceil() as usize + 2;
        let gh = (h as f64 / cell).ceil() as usize + 2;
        let grid: Vec<f32> = (0..gw * gh).map(|_| rng.unit() as f32).collect();
        for y in 0..h {
            for x in 0..w {
                let (fx, fy) = (x as f64 / cell, y as f64 / cell);
                let (ix, iy) = (fx as usize, fy as usize);
                let s = |t: f64| (t * t * (3.0 - 2.0 * t)) as f32;
                let (ax, ay) = (s(fx - ix as f64), s(fy - iy as f64));
                let g = |i: usize, j: usize| grid[j * gw + i];
                let top = g(ix, iy) + (g(ix + 1, iy) - g(ix, iy)) * ax;
                let bot = g(ix, iy + 1) + (g(ix + 1, iy + 1) - g(ix, iy + 1)) * ax;
                out[y * w + x] += amp * (top + (bot - top) * ay);
            }
        }
        total += amp;
        amp *= rng.range(0.35, 0.65) as f32;
        cell = (cell / 2.0).max(1.0);
    }
    out.iter_mut().for_each(|v| *v /= total);
    out
}

/// A palette lookup over [0, 1] through 2 to 4 random colours.
fn palette(rng: &mut Rng) -> impl Fn(f32) -> [f32; 3] {
    let n = 2 + rng.below(3);
    let cols: Vec<[f32; 3]> = (0..n).map(|_| colour(rng)).collect();
    move |v| {
        let p = v.clamp(0.0, 1.0) * (cols.len() - 1) as f32;
        let i = (p as usize).min(cols.len() - 2);
        let a = p - i as f32;
        std::array::from_fn(|k| cols[i][k] + (cols[i + 1][k] - cols[i][k]) * a)
    }
}

/// A procedural texture of `w` × `h`.
pub fn procedural(rng: &mut Rng, w: usize, h: usize) -> Texture {
    match rng.pick(&[1.0, 1.5, 1.0, 1.5]) {
        0 => {
            // Smooth colour field.
            let period = rng.range(40.0, 300.0);
            let f: Vec<_> = (0..3).map(|_| smooth_field(rng, period)).collect();
            let (mid, amp) = (colour(rng), rng.range(0.15, 0.5));
            Texture::from_fn(w, h, |x, y| {
                std::array::from_fn(|k| (mid[k] as f64 + amp * f[k](x, y)).clamp(0.0, 1.0) as f32)
            })
        }
        1 => {
            // Fractal noise through a palette.
            let cell = rng.range(8.0, 64.0);
            let n = fractal_noise(rng, w, h, cell);
            let pal = palette(rng);
            let contrast = rng.range(1.0, 3.0) as f32;
            Texture::from_fn(
                w,
                h,
                |x, y| pal(0.5 + (n[y as usize * w + x as usize] - 0.5) * contrast),
            )
        }
        2 => {
            // Stripes or checks, anti-aliased.
            let period = rng.range(4.0, 40.0);
            let a = rng.range(0.0, PI);
            let (ca, cb) = (colour(rng), colour(rng));
            let checks = rng.chance(0.4);
            Texture::from_fn(w, h, |x, y| {
                let u = (x * a.cos() + y * a.sin()) / period;
                let v = (-x * a.sin() + y * a.cos()) / period;
                let s = |t: f64| ((t * 2.0 * PI).sin() * 3.0).clamp(-1.0, 1.0);
                let m = if checks { s(u) * s(v) } else { s(u) };
                let m = (0.5 + 0.5 * m) as f32;
                std::array::from_fn(|k| ca[k] + (cb[k] - ca[k]) * m)
            })
        }
        _ => {
            // Dead leaves: overlapping discs and boxes of flat colour with a little shading.
            let mut t = Texture::from_fn(w, h, |_, _| [0.5; 3]);
            let bg = colour(rng);
            t.rgb.chunks_exact_mut(3).for_each(|p| p.copy_from_slice(&bg));
            let leaves = 30 + rng.below(150);
            for _ in 0..leaves {
                let c = colour(rng);
                let r = rng.log_range(3.0, w.min(h) as f64 / 3.0);
                let (cx, cy) = (rng.range(0.0, w as f64), rng.range(0.0, h as f64));
                let boxy = rng.chance(0.4);
                let shade = rng.range(-0.004, 0.004);
                let (x0, x1) = ((cx - r).max(0.0) as usize, ((cx + r) as usize + 1).min(w));
                let (y0, y1) = ((cy - r).max(0.0) as usize, ((cy + r) as usize + 1).min(h));
                for y in y0..y1 {
                    for x in x0..x1 {
                        let (dx, dy) = (x as f64 + 0.5 - cx, y as f64 + 0.5 - cy);
                        let d = if boxy { dx.abs().max(dy.abs()) } else { dx.hypot(dy) };
                        let cover = (r - d + 0.5).clamp(0.0, 1.0) as f32;
                        if cover > 0.0 {
                            let sh = (shade * (dx + dy)) as f32;
                            let px = &mut t.rgb[(y * w + x) * 3..][..3];
                            for k in 0..3 {
                                px[k] += ((c[k] + sh).clamp(0.0, 1.0) - px[k]) * cover;
                            }
                        }
                    }
                }
            }
            t
        }
    }
}

/// A texture cut from a source image (random region, scale, flip, colour jitter).
pub fn from_image(rng: &mut Rng, src: &Texture, grey: bool, w: usize, h: usize) -> Texture {
    let fit = (w as f64 / src.w as f64).max(h as f64 / src.h as f64);
    let scale = fit * rng.log_range(1.0, 2.5_f64.max(1.0 / fit).min(3.0));
    let (cw, ch) = (w as f64 / scale, h as f64 / scale);
    let x0 = rng.range(0.0, (src.w as f64 - cw).max(0.0));
    let y0 = rng.range(0.0, (src.h as f64 - ch).max(0.0));
    let mut t = src.crop(x0, y0, w, h, scale, rng.chance(0.5));
    jitter(&mut t, rng, grey);
    t
}

/// A 3 × 3 matrix, row-major.
type Mat3 = [[f64; 3]; 3];

fn mul(a: &Mat3, b: &Mat3) -> Mat3 {
    std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| a[i][k] * b[k][j]).sum()))
}

/// A layer's motion over time τ (output frames): translation with velocity, acceleration and
/// shake, rotation, zoom and a little perspective, about the frame centre.
#[derive(Clone, Debug)]
pub struct Motion {
    v: [f64; 2],
    a: [f64; 2],
    shake: [f64; 4],
    rot: [f64; 2],
    zoom: [f64; 2],
    persp: [f64; 2],
}

impl Motion {
    /// A random motion; `speed` scales translation in pixels per output frame.
    pub fn random(rng: &mut Rng, speed: f64) -> Motion {
        let ang = rng.range(0.0, 2.0 * PI);
        let s = speed * rng.range(0.3, 1.0);
        let shake = if rng.chance(0.3) {
            [
                rng.range(0.0, 3.0),
                rng.range(0.0, 3.0),
                rng.range(0.2, 1.2),
                rng.range(0.0, 2.0 * PI),
            ]
        } else {
            [0.0; 4]
        };
        Motion {
            v: [s * ang.cos(), s * ang.sin()],
            a: [rng.normal() * 0.05 * speed, rng.normal() * 0.05 * speed],
            shake,
            rot: [rng.normal() * 0.05, rng.normal() * 0.01 * speed.min(4.0) / 4.0],
            zoom: [rng.normal() * 0.05, rng.normal() * 0.006 * speed.min(4.0) / 4.0],
            persp: [rng.normal() * 2e-4, rng.normal() * 2e-4],
        }
    }

    /// No motion at all.
    pub fn still() -> Motion {
        Motion {
            v: [0.0; 2],
            a: [0.0; 2],
            shake: [0.0; 4],
            rot: [0.0; 2],
            zoom: [0.0; 2],
            persp: [0.0; 2],
        }
    }

    /// The map from output pixel coordinates to layer coordinates at time τ, for an output of size
    /// (w, h) and a layer centred at `centre`.
    pub fn inverse_map(&self, tau: f64, w: f64, h: f64, centre: [f64; 2]) -> Mat3 {
        let sh = self.shake;
        let tx = self.v[0] * tau + 0.5 * self.a[0] * tau * tau + sh[0] * (sh[2] * tau + sh[3]).sin();
        let ty = self.v[1] * tau + 0.5 * self.a[1] * tau * tau + sh[1] * (sh[2] * tau * 1.3 + sh[3]).cos();
        let th = self.rot[0] + self.rot[1] * tau;
        let z = (self.zoom[0] + self.zoom[1] * tau).exp();
        let to_centre: Mat3 = [[1.0, 0.0, -w / 2.0], [0.0, 1.0, -h / 2.0], [0.0, 0.0, 1.0]];
        let persp: Mat3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [self.persp[0], self.persp[1], 1.0]];
        let (c, s) = (th.cos() / z, th.sin() / z);
        let rot: Mat3 = [[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]];
        let back: Mat3 = [[1.0, 0.0, centre[0] - tx], [0.0, 1.0, centre[1] - ty], [0.0, 0.0, 1.0]];
        mul(&back, &mul(&rot, &mul(&persp, &to_centre)))
    }
}

/// A layer's shape in its own coordinates, relative to its centre.
#[derive(Clone, Debug)]
pub enum Shape {
    /// Covers everything (a background).
    Full,
    /// An ellipse with semi-axes (a, b), rotated by an angle.
    Ellipse(f64, f64, f64),
    /// A box with half-sides (a, b), rotated by an angle.
    Rect(f64, f64, f64),
    /// A convex polygon (vertices counter-clockwise).
    Polygon(Vec<[f64; 2]>),
}

impl Shape {
    /// A random foreground shape about `size` pixels across.
    pub fn random(rng: &mut Rng, size: f64) -> Shape {
        let (a, b) = (size * rng.range(0.3, 0.6), size * rng.range(0.3, 0.6));
        let ang = rng.range(0.0, PI);
        match rng.pick(&[1.0, 1.0, 1.0]) {
            0 => Shape::Ellipse(a, b, ang),
            1 => Shape::Rect(a, b, ang),
            _ => {
                let n = 3 + rng.below(5);
                let mut angles: Vec<f64> = (0..n).map(|_| rng.range(0.0, 2.0 * PI)).collect();
                angles.sort_by(f64::total_cmp);
                Shape::Polygon(
                    angles
                        .iter()
                        .map(|t| {
                            let r = size * rng.range(0.25, 0.6);
                            [r * t.cos(), r * t.sin()]
                        })
                        .collect(),
                )
            }
        }
    }

    /// Coverage in [0, 1] of point (x, y) (relative to the centre), with a one-pixel soft edge.
    fn coverage(&self, x: f64, y: f64) -> f32 {
        let signed = match self {
            Shape::Full => return 1.0,
            Shape::Ellipse(a, b, t) => {
                let (u, v) = (x * t.cos() + y * t.sin(), -x * t.sin() + y * t.cos());
                let r = ((u / a).powi(2) + (v / b).powi(2)).sqrt();
                (1.0 - r) * a.min(*b)
            }
            Shape::Rect(a, b, t) => {
                let (u, v) = (x * t.cos() + y * t.sin(), -x * t.sin() + y * t.cos());
                (a - u.abs()).min(b - v.abs())
            }
            Shape::Polygon(p) => {
                let mut d = f64::INFINITY;
                for i in 0..p.len() {
                    let (a, b) = (p[i], p[(i + 1) % p.len()]);
                    let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
                    let len = ex.hypot(ey).max(1e-9);
                    // Inside is to the left of each counter-clockwise edge.
                    d = d.min((ex * (y - a[1]) - ey * (x - a[0])) / len);
                }
                d
            }
        };
        (signed + 0.5).clamp(0.0, 1.0) as f32
    }
}

/// A textured, shaped, moving layer.
pub struct Layer {
    pub texture: Texture,
    pub shape: Shape,
    pub motion: Motion,
    /// Where the layer's centre starts, in output pixels from the output's centre.
    pub offset: [f64; 2],
}

/// A scene: layers back to front, and a global illumination gain over time.
pub struct Scene {
    pub layers: Vec<Layer>,
    /// Linear gain at τ: g0 · (1 + amp · sin(ω τ + φ)) · e^(slope τ).
    pub light: [f64; 5],
}

impl Scene {
    /// The frame at time τ (output frames) as 8-bit sRGB, `w` × `h`.
    pub fn render(&self, tau: f64, w: usize, h: usize) -> Vec<u8> {
        let mut acc = vec![0.0f32; w * h * 3];
        for layer in &self.layers {
            let t = &layer.texture;
            let centre = [t.w as f64 / 2.0, t.h as f64 / 2.0];
            let m = layer.motion.inverse_map(tau, w as f64, h as f64, centre);
            for y in 0..h {
                for x in 0..w {
                    // Output pixel centre, moved so the layer centre starts at its offset.
                    let (px, py) = (x as f64 + 0.5 - layer.offset[0], y as f64 + 0.5 - layer.offset[1]);
                    let wq = m[2][0] * px + m[2][1] * py + m[2][2];
                    let qx = (m[0][0] * px + m[0][1] * py + m[0][2]) / wq;
                    let qy = (m[1][0] * px + m[1][1] * py + m[1][2]) / wq;
                    let cover = layer.shape.coverage(qx - centre[0], qy - centre[1]);
                    if cover <= 0.0 {
                        continue;
                    }
                    let c = t.sample(qx, qy);
                    let px = &mut acc[(y * w + x) * 3..][..3];
                    for k in 0..3 {
                        px[k] += (c[k] - px[k]) * cover;
                    }
                }
            }
        }
        let l = self.light;
        let gain = (l[0] * (1.0 + l[1] * (l[2] * tau + l[3]).sin()) * (l[4] * tau).exp()) as f32;
        acc.iter()
            .map(|&v| {
                let lin = srgb_to_linear(v.clamp(0.0, 1.0)) * gain;
                (linear_to_srgb(lin.clamp(0.0, 1.0)) * 255.0).round() as u8
            })
            .collect()
    }
}

/// Loads an image file as a texture; `true` when it is grey (all channels equal).
pub fn load_image(path: &std::path::Path) -> Result<(Texture, bool), String> {
    let img = image::open(path)
        .map_err(|e| format!("{}: {e}", path.display()))?
        .to_rgb8();
    let (w, h) = (img.width() as usize, img.height() as usize);
    let rgb: Vec<f32> = img.as_raw().iter().map(|&v| v as f32 / 255.0).collect();
    let grey = rgb.chunks_exact(3).all(|p| p[0] == p[1] && p[1] == p[2]);
    Ok((Texture { w, h, rgb }, grey))
}
