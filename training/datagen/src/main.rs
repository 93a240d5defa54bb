//! `chromadvs-datagen`: training data for `--method learned`, made by chromadvs itself.
//!
//! Each sequence is a random scene (a natural image shipped with scikit-image or a procedural
//! texture as background, a few moving foreground objects), moved by random homographies, rendered
//! to 8-bit sRGB frames, simulated with a random sensor (`davis346-color` RGGB or `sdavis192` RGBW,
//! random thresholds, the ideal model, `--realism typical`, or random non-idealities), and cut into
//! the network's voxel grids at the output frame times by the library's own binning and
//! [`VoxelGrid`](chromadvs::reconstruct::learned::voxel::VoxelGrid). It writes, per sequence,
//! `seq_NNNNN/voxels.npy` (float16, T × C × rows × cols), `seq_NNNNN/frames.npy` (uint8, T × H × W ×
//! 3, the sRGB truth at each output time) and `seq_NNNNN/meta.json`. A sequence depends only on the
//! seed and its index; existing sequences are kept, so an interrupted run resumes.
//!
//! This crate is not part of the library: the library only runs the trained network.

mod npy;
mod rng;
mod scene;
mod sequence;

use clap::Parser;
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// Makes training sequences for the learned reconstruction.
#[derive(Parser, Debug)]
#[command(version, about)]
struct Args {
    /// Folder of source images (PNG or JPEG), e.g. scikit-image's samples exported by
    /// training/train.py.
    #[arg(long, value_name = "DIR")]
    images: PathBuf,
    /// Output folder.
    #[arg(short, long, value_name = "DIR")]
    out: PathBuf,
    /// Number of sequences.
    #[arg(long, default_value_t = 16)]
    sequences: usize,
    /// Index of the first sequence (a validation set uses another range or seed).
    #[arg(long, default_value_t = 0)]
    first: usize,
    /// Output frames per sequence.
    #[arg(long, default_value_t = 24)]
    frames: usize,
    /// Sensor size WxH (multiples of 8 keep the network's padding empty).
    #[arg(long, default_value = "128x96")]
    size: String,
    /// Seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

fn load_pool(dir: &Path) -> Result<sequence::Pool, String> {
    let mut paths: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| format!("{}: {e}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension()
                .and_then(|e| e.to_str())
                .is_some_and(|e| ["png", "jpg", "jpeg"].contains(&e.to_ascii_lowercase().as_str()))
        })
        .collect();
    paths.sort();
    paths.iter().map(|p| scene::load_image(p)).collect()
}

fn write(dir: &Path, s: &sequence::Sequence, w: usize, h: usize) -> Result<(), String> {
    let tmp = dir.with_extension("partial");
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).map_err(|e| format!("{}: {e}", tmp.display()))?;
    npy::write_f16(&tmp.join("voxels.npy"), &s.voxel_shape, &s.voxels)?;
    npy::write_u8(&tmp.join("frames.npy"), &[s.voxel_shape[0], h, w, 3], &s.frames)?;
    let meta = serde_json::to_string_pretty(&s.meta).map_err(|e| e.to_string())?;
    std::fs::write(tmp.join("meta.json"), meta).map_err(|e| e.to_string())?;
    std::fs::rename(&tmp, dir).map_err(|e| format!("{}: {e}", dir.display()))
}

fn main() {
    let args = Args::parse();
    let fail = |m: String| -> ! {
        eprintln!("chromadvs-datagen: error: {m}");
        std::process::exit(1)
    };
    let (w, h) = match args
        .size
        .split_once('x')
        .map(|(a, b)| (a.parse::<usize>(), b.parse::<usize>()))
    {
        Some((Ok(w), Ok(h))) if w >= 8 && h >= 8 => (w, h),
        _ => fail(format!("--size: '{}' (use WxH, at least 8x8)", args.size)),
    };
    let pool = load_pool(&args.images).unwrap_or_else(|e| fail(e));
    if pool.is_empty() {
        fail(format!("{}: no PNG or JPEG images", args.images.display()));
    }
    std::fs::create_dir_all(&args.out).unwrap_or_else(|e| fail(format!("{}: {e}", args.out.display())));
    let done = AtomicUsize::new(0);
    let start = std::time::Instant::now();
    let result: Result<(), String> = (args.first..args.first + args.sequences)
        .into_par_iter()
        .try_for_each(|i| {
            let dir = args.out.join(format!("seq_{i:05}"));
            if dir.join("meta.json").exists() {
                return Ok(());
            }
            let s = sequence::make(args.seed, i as u64, &pool, w, h, args.frames).map_err(|e| e.to_string())?;
            write(&dir, &s, w, h)?;
            let n = done.fetch_add(1, Ordering::Relaxed) + 1;
            if n.is_multiple_of(50) {
                eprintln!("{n} sequences, {:.0} s", start.elapsed().as_secs_f64());
            }
            Ok(())
        });
    if let Err(e) = result {
        fail(e);
    }
    eprintln!(
        "{} sequences made ({} images in the pool) in {:.1} s",
        done.load(Ordering::Relaxed),
        pool.len(),
        start.elapsed().as_secs_f64()
    );
}
