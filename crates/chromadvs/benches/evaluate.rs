//! Evaluation throughput at 346×260 (DAVIS346): SSIM (with the luma planes), the mean per-pixel
//! CIEDE2000, and both together, in frame pairs per second (criterion's "elements"). The truth is
//! the ColorChecker stimulus; the "reconstruction" is the truth plus deterministic noise on every
//! pixel, so no pixel takes the equal-pixel shortcut of the ΔE00 mean. The single-pair benches run
//! on one thread; `both_parallel_8` scores 8 pairs on all cores, as `chromadvs eval` does.

use chromadvs::evaluate::ciede2000::{delta_e00, mean_delta_e00_srgb};
use chromadvs::evaluate::colour::{linear_srgb_to_lab, srgb_to_linear_lut};
use chromadvs::evaluate::image::RgbImage;
use chromadvs::evaluate::ssim::ssim;
use chromadvs::frames::stimulus::checker::{pixel, Motion};
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use rayon::prelude::*;

const W: usize = 346;
const H: usize = 260;

/// A hash of (i, seed) mapped to −1..1 (SplitMix64 finaliser).
fn noise(i: usize, seed: u64) -> f32 {
    let mut z = (i as u64).wrapping_add(seed).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 40) as f32 / (1u64 << 23) as f32 - 1.0
}

fn pair(seed: u64) -> (RgbImage, RgbImage) {
    let t = 0.1 + seed as f64 * 0.01;
    let truth: Vec<f32> = (0..H)
        .flat_map(|y| (0..W).flat_map(move |x| pixel(x, y, W, H, Motion::Oscillate, t)))
        .collect();
    let recon = truth
        .iter()
        .enumerate()
        .map(|(i, v)| (v + 0.03 * noise(i, seed)).clamp(0.0, 1.0))
        .collect();
    let img = |data| RgbImage {
        width: W,
        height: H,
        data,
    };
    (img(truth), img(recon))
}

fn score(t: &RgbImage, r: &RgbImage) -> (f64, f64) {
    let s = ssim(&t.luma(), &r.luma(), W, H).unwrap();
    (s, mean_delta_e00_srgb(&t.data, &r.data))
}

fn bench(c: &mut Criterion) {
    let (t, r) = pair(1);
    let mut g = c.benchmark_group("evaluate_346x260");
    g.sample_size(20);
    g.throughput(Throughput::Elements(1));
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    g.bench_function("ssim_with_luma", |b| {
        b.iter(|| one.install(|| ssim(&t.luma(), &r.luma(), W, H).unwrap()))
    });
    g.bench_function("delta_e00_mean", |b| {
        b.iter(|| one.install(|| mean_delta_e00_srgb(&t.data, &r.data)))
    });
    g.bench_function("both", |b| b.iter(|| one.install(|| score(&t, &r))));
    // The two halves of the ΔE00 mean: sRGB → Lab of both frames, and CIEDE2000 on the Labs.
    let lab = |img: &RgbImage| -> Vec<[f64; 3]> {
        img.data
            .chunks_exact(3)
            .map(|p| linear_srgb_to_lab([p[0], p[1], p[2]].map(srgb_to_linear_lut)))
            .collect()
    };
    g.bench_function("lab_of_both", |b| b.iter(|| (lab(&t), lab(&r))));
    let (lt, lr) = (lab(&t), lab(&r));
    g.bench_function("ciede2000_on_labs", |b| {
        b.iter(|| lt.iter().zip(&lr).map(|(a, b)| delta_e00(*a, *b)).sum::<f64>())
    });
    let pairs: Vec<_> = (0..8).map(pair).collect();
    g.throughput(Throughput::Elements(pairs.len() as u64));
    g.bench_function("both_parallel_8", |b| {
        b.iter(|| pairs.par_iter().map(|(t, r)| score(t, r)).collect::<Vec<_>>())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
