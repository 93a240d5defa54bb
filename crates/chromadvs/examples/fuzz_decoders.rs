//! A mutation fuzzer for every event-file decoder that runs on stable Rust.
//!
//! It seeds from real or generated files, mutates them (bit flips, interesting integers, truncation, spliced and
//! deleted spans), decodes each mutant completely and fails on any panic, any event off the sensor, or any single
//! allocation larger than `--max-alloc-mib` (a header value trusted without a bound). Decoders run with a
//! memory budget of the same size, so a size they refuse is reported apart from corruption: the summary
//! counts the mutants by outcome (decoded, truncated, malformed, unsupported, limit). Crashing inputs are
//! saved to `fuzz-crashes/` for replay (`--replay FILE`). Runs are reproducible from `--seed`.
//!
//! ```text
//! cargo run --release --example fuzz_decoders -- --seconds 60 ../shared/data/real/*
//! cargo run --release --example fuzz_decoders -- --format evt3 --iterations 100000 ../shared/data/real/gen41_evt3.raw
//! cargo run --release --example fuzz_decoders -- --replay fuzz-crashes/crash-0001.raw --format evt3
//! ```

use chromadvs::formats::fuzzing::{checked_decode, Mutator, Outcome};
use chromadvs::formats::SourceOptions;
use chromadvs::limits::Limits;
use std::alloc::{GlobalAlloc, Layout, System};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// The system allocator, recording the largest single request since the last reset.
struct Tracking;

static LARGEST: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Tracking {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        LARGEST.fetch_max(layout.size(), Ordering::Relaxed);
        System.alloc(layout)
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        System.dealloc(ptr, layout)
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        LARGEST.fetch_max(new_size, Ordering::Relaxed);
        System.realloc(ptr, layout, new_size)
    }
}

#[global_allocator]
static GLOBAL: Tracking = Tracking;

struct Args {
    seeds: Vec<PathBuf>,
    format: Option<chromadvs::formats::Format>,
    sensor_size: Option<(usize, usize)>,
    iterations: u64,
    seconds: f64,
    seed: u64,
    max_alloc: usize,
    replay: Option<PathBuf>,
}

fn parse_args() -> Result<Args, String> {
    let mut a = Args {
        seeds: Vec::new(),
        format: None,
        sensor_size: None,
        iterations: u64::MAX,
        seconds: 30.0,
        seed: 1,
        max_alloc: 256 << 20,
        replay: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(arg) = it.next() {
        let mut val = |name: &str| it.next().ok_or(format!("{name} needs a value"));
        match arg.as_str() {
            "--format" => a.format = Some(val("--format")?.parse().map_err(|e: chromadvs::Error| e.to_string())?),
            "--sensor-size" => {
                let v = val("--sensor-size")?;
                a.sensor_size = Some(chromadvs::config::parse_size(&v, "--sensor-size").map_err(|e| e.to_string())?)
            }
            "--iterations" => a.iterations = val("--iterations")?.parse().map_err(|e| format!("--iterations: {e}"))?,
            "--seconds" => a.seconds = val("--seconds")?.parse().map_err(|e| format!("--seconds: {e}"))?,
            "--seed" => a.seed = val("--seed")?.parse().map_err(|e| format!("--seed: {e}"))?,
            "--max-alloc-mib" => {
                a.max_alloc = val("--max-alloc-mib")?
                    .parse::<usize>()
                    .map_err(|e| format!("--max-alloc-mib: {e}"))?
                    << 20
            }
            "--replay" => a.replay = Some(PathBuf::from(val("--replay")?)),
            "-h" | "--help" => {
                println!(
                    "fuzz_decoders [--format F] [--sensor-size WxH] [--iterations N] [--seconds S] [--seed N] \
                     [--max-alloc-mib M] [--replay FILE] SEED_FILES..."
                );
                std::process::exit(0);
            }
            _ if arg.starts_with("--") => return Err(format!("unknown option {arg}")),
            _ => a.seeds.push(PathBuf::from(arg)),
        }
    }
    Ok(a)
}

/// One decode: a failure description, or what the decoder gave (`decoded`, or the error's kind).
fn run_one(name: &str, data: Vec<u8>, opts: &SourceOptions, max_alloc: usize) -> Result<String, String> {
    LARGEST.store(0, Ordering::Relaxed);
    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| checked_decode(name, data, opts)));
    let largest = LARGEST.load(Ordering::Relaxed);
    match r {
        Err(_) => Err("panic".into()),
        Ok(Err(v)) => Err(v),
        Ok(Ok(_)) if largest > max_alloc => Err(format!("a single allocation of {} MiB", largest >> 20)),
        Ok(Ok(Outcome::Events(_))) => Ok("decoded".into()),
        Ok(Ok(Outcome::Error(kind, _))) => Ok(format!("{kind:?}").to_lowercase()),
    }
}

fn main() {
    let args = match parse_args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("fuzz_decoders: error: {e}");
            std::process::exit(2);
        }
    };
    let opts = SourceOptions {
        format: args.format,
        sensor_size: args.sensor_size,
        limits: Limits::with_max_bytes(args.max_alloc as u64),
        ..Default::default()
    };
    // Panics are expected findings: keep their messages short.
    std::panic::set_hook(Box::new(|info| eprintln!("  panic: {info}")));
    if let Some(path) = &args.replay {
        let data = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("input");
        match run_one(name, data, &opts, args.max_alloc) {
            Err(f) => {
                eprintln!("{}: FAIL: {f}", path.display());
                std::process::exit(1);
            }
            Ok(outcome) => eprintln!("{}: ok ({outcome})", path.display()),
        }
        return;
    }
    if args.seeds.is_empty() {
        eprintln!("fuzz_decoders: error: give at least one seed file (see --help)");
        std::process::exit(2);
    }
    let seeds: Vec<(String, Vec<u8>)> = args
        .seeds
        .iter()
        .map(|p| {
            let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("input").to_string();
            (
                name,
                std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display())),
            )
        })
        .collect();
    let mut m = Mutator::new(args.seed);
    let start = Instant::now();
    let limit = Duration::from_secs_f64(args.seconds);
    let (mut runs, mut failures) = (0u64, 0u64);
    let mut outcomes: BTreeMap<String, u64> = BTreeMap::new();
    while runs < args.iterations && start.elapsed() < limit {
        let (name, seed) = &seeds[m.below(seeds.len())];
        let mutant = m.mutate(seed);
        let r = run_one(name, mutant.clone(), &opts, args.max_alloc);
        if let Ok(outcome) = &r {
            *outcomes.entry(outcome.clone()).or_default() += 1;
        }
        if let Err(f) = r {
            failures += 1;
            let dir = Path::new("fuzz-crashes");
            let _ = std::fs::create_dir_all(dir);
            let ext = Path::new(name).extension().and_then(|e| e.to_str()).unwrap_or("bin");
            let out = dir.join(format!("crash-{failures:04}.{ext}"));
            let _ = std::fs::write(&out, &mutant);
            eprintln!(
                "FAIL after {runs} runs on a mutant of {name}: {f} (saved {})",
                out.display()
            );
        }
        runs += 1;
    }
    let tally: Vec<String> = outcomes.iter().map(|(k, n)| format!("{k} {n}")).collect();
    eprintln!(
        "{runs} mutants in {:.1} s ({:.0}/s), {failures} failures; outcomes: {}",
        start.elapsed().as_secs_f64(),
        runs as f64 / start.elapsed().as_secs_f64().max(1e-9),
        tally.join(", ")
    );
    if failures > 0 {
        std::process::exit(1);
    }
}
