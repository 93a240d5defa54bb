//! Writes a folder of 8-bit RGB PNG frames of a synthetic moving colour scene (the same scene the
//! `end_to_end` benchmark uses), for benchmarks and memory checks:
//!
//! ```sh
//! cargo run --release -p chromadvs --example make_frames -- DIR N [WxH]
//! ```
//!
//! Frames are `DIR/frame_000000.png` … (N of them, default size 1280x720); read them back with
//! `chromadvs simulate DIR --fps 240`.

#[path = "../benches/common/scene.rs"]
mod scene;

use std::path::PathBuf;
use std::process::ExitCode;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 2 || args.len() > 3 {
        eprintln!("usage: make_frames DIR N [WxH]   (default 1280x720)");
        return ExitCode::from(2);
    }
    let dir = PathBuf::from(&args[0]);
    let Ok(n) = args[1].parse::<usize>() else {
        eprintln!("make_frames: N must be a whole number, got '{}'", args[1]);
        return ExitCode::from(2);
    };
    let (w, h) = match args.get(2).map(|s| chromadvs::config::parse_size(s, "WxH")) {
        None => (1280, 720),
        Some(Ok(size)) => size,
        Some(Err(e)) => {
            eprintln!("make_frames: {e}");
            return ExitCode::from(2);
        }
    };
    let start = std::time::Instant::now();
    if let Err(e) = scene::write_folder(&dir, n, w, h) {
        eprintln!("make_frames: {}: {e}", dir.display());
        return ExitCode::from(1);
    }
    eprintln!(
        "make_frames: wrote {n} frames of {w}x{h} to {} in {:.1} s",
        dir.display(),
        start.elapsed().as_secs_f64()
    );
    ExitCode::SUCCESS
}
