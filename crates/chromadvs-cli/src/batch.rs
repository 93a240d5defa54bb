//! `chromadvs batch MANIFEST` and `chromadvs batch init DIR`: flags → the library's
//! [`chromadvs::batch`] (run a shard, write a manifest, emit a cluster script), progress and summary
//! on stderr.

use crate::{print_stderr, print_stdout, CliError};
use chromadvs::batch::emit::{kubernetes, slurm, EmitOptions};
use chromadvs::batch::manifest::init_manifest;
use chromadvs::batch::run::{log_path, parse_shard};
use chromadvs::batch::{run_batch, BatchOptions, JobOutcome, Manifest};
use chromadvs::io::output::{write_new, Outputs};
use clap::{Args, Subcommand};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::path::PathBuf;

const AFTER_HELP: &str = "\
A manifest (TOML) lists jobs, each an input, an output and any simulate options, with [defaults]
shared by all and a dataset seed; each job's seed derives from that seed and the job's id, so
outputs are byte-identical however the work is split, ordered or retried:

  seed = 1
  output_dir = \"events\"            # relative to the manifest
  [defaults]                       # any simulate option, as in simulate --config
  sensor = \"davis346-color\"
  [[job]]
  id = \"clip0001\"
  input = \"videos/clip0001.mp4\"    # relative to the manifest
  output = \"clip0001.aedat4\"       # relative to output_dir

A finished job leaves OUTPUT.job.json (tool, options, input and output SHA-256) and a log in
output_dir/logs/; a rerun skips jobs whose record matches and redoes those whose input or options
changed (--verify also rechecks the outputs' digests). A killed job leaves nothing under its name.

Clusters: --emit slurm prints a job-array script (each task runs its shard from
SLURM_ARRAY_TASK_ID; submit with sbatch); --emit k8s prints a Kubernetes Indexed Job (each pod its
shard from JOB_COMPLETION_INDEX). Edit the marked lines (partition, time, memory, image, volume).

Examples:
  chromadvs batch init videos/ --output-dir events -o dataset.toml --sensor davis346-color
  chromadvs batch dataset.toml --jobs 2
  chromadvs batch dataset.toml --shard 0/4          # the first of 4 disjoint parts
  chromadvs batch dataset.toml --emit slurm --shards 16 --time 02:00:00 > run.sbatch
  sbatch run.sbatch
  chromadvs batch dataset.toml --emit k8s --shards 16 --image registry/chromadvs:0.1 > job.yaml

Exit status: 0 every job done or skipped, 1 a job failed (listed at the end), 2 bad usage.";

#[derive(Args, Debug)]
#[command(after_help = AFTER_HELP, args_conflicts_with_subcommands = true)]
pub struct BatchArgs {
    #[command(subcommand)]
    init: Option<BatchCommand>,

    /// The manifest (TOML).
    #[arg(value_name = "MANIFEST")]
    manifest: Option<PathBuf>,

    /// Run the I-th of N disjoint parts (0 <= I < N): job k belongs to part k mod N.
    #[arg(long, value_name = "I/N")]
    shard: Option<String>,

    /// Jobs at once on this machine (the cores are shared among them).
    #[arg(long, default_value_t = 1, value_name = "K")]
    jobs: usize,

    /// Extra attempts for a failed job.
    #[arg(long, default_value_t = 0, value_name = "N")]
    retry: usize,

    /// Recheck the SHA-256 of outputs whose record matches (redo those that differ).
    #[arg(long)]
    verify: bool,

    /// Print a cluster script instead of running: slurm (job array) or k8s (Indexed Job).
    #[arg(long, value_name = "slurm|k8s")]
    emit: Option<String>,

    /// --emit: number of shards (array tasks / completions).
    #[arg(long, default_value_t = 4, value_name = "N")]
    shards: usize,

    /// --emit: CPU cores per task.
    #[arg(long, default_value_t = 2, value_name = "N")]
    cpus: usize,

    /// --emit: memory per task.
    #[arg(long, default_value = "8G", value_name = "SIZE")]
    mem: String,

    /// --emit: time limit per task.
    #[arg(long, default_value = "01:00:00", value_name = "HH:MM:SS")]
    time: String,

    /// --emit slurm: partition.
    #[arg(long, value_name = "NAME")]
    partition: Option<String>,

    /// --emit slurm: the chromadvs program the tasks run [default: this one].
    #[arg(long, value_name = "PATH")]
    program: Option<String>,

    /// --emit k8s: container image with chromadvs.
    #[arg(long, default_value = "chromadvs:latest", value_name = "IMAGE")]
    image: String,

    /// --emit k8s: PersistentVolumeClaim holding the data.
    #[arg(long, default_value = "chromadvs-data", value_name = "NAME")]
    volume_claim: String,

    /// --emit k8s: where the claim is mounted in the container.
    #[arg(long, default_value = "/data", value_name = "DIR")]
    mount: String,

    /// No progress bar and no summary.
    #[arg(short, long)]
    quiet: bool,
}

#[derive(Subcommand, Debug)]
enum BatchCommand {
    /// Write a manifest with one job per video file or image folder under DIR.
    Init(InitArgs),
}

#[derive(Args, Debug)]
struct InitArgs {
    /// Folder tree of clips (video files, or folders of images).
    #[arg(value_name = "DIR")]
    dir: PathBuf,
    /// Output folder of the jobs, relative to the manifest.
    #[arg(long, value_name = "OUT")]
    output_dir: PathBuf,
    /// The manifest to write [default: print it].
    #[arg(short = 'o', long, value_name = "FILE.toml")]
    output: Option<PathBuf>,
    /// Output format (extension of every job's output).
    #[arg(long, default_value = "aedat4", value_name = "EXT")]
    format: String,
    /// The dataset's seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Sensor preset or TOML, for [defaults].
    #[arg(long, value_name = "NAME|FILE.toml")]
    sensor: Option<String>,
    /// ideal or typical, for [defaults].
    #[arg(long, value_name = "ideal|typical")]
    realism: Option<String>,
    /// Frame rate of image folders without timestamps.txt, for [defaults].
    #[arg(long, value_name = "F")]
    fps: Option<f64>,
    /// Replace an existing manifest.
    #[arg(long)]
    overwrite: bool,
}

pub fn run(args: BatchArgs) -> Result<(), CliError> {
    if let Some(BatchCommand::Init(a)) = args.init {
        return init(a);
    }
    let path = args
        .manifest
        .clone()
        .ok_or_else(|| chromadvs::Error::param("MANIFEST", "missing (give a manifest, or `batch init DIR`)"))?;
    let manifest = Manifest::load(&path)?;
    if let Some(kind) = &args.emit {
        return emit(&args, &path, kind);
    }
    let shard = args.shard.as_deref().map(parse_shard).transpose()?.unwrap_or((0, 1));
    if args.jobs == 0 {
        return Err(chromadvs::Error::param("--jobs", "0 (must be at least 1)").into());
    }
    let opts = BatchOptions {
        shard,
        jobs: args.jobs,
        cores: None,
        retry: args.retry,
        verify: args.verify,
    };
    let n = chromadvs::batch::run::shard_jobs(&manifest, shard).len();
    let bar = if args.quiet || !std::io::stderr().is_terminal() {
        ProgressBar::with_draw_target(Some(n as u64), ProgressDrawTarget::hidden())
    } else {
        let b = ProgressBar::new(n as u64);
        b.set_style(
            ProgressStyle::with_template("batch [{bar:30}] {pos}/{len} jobs, {elapsed} elapsed, ETA {eta}")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        b
    };
    let report = run_batch(&manifest, &opts, &|done, _| bar.set_position(done as u64))?;
    bar.finish_and_clear();
    let (mut done, mut skipped, mut events) = (0, 0, 0u64);
    let mut failures = Vec::new();
    for (id, o) in &report.outcomes {
        match o {
            JobOutcome::Done { events: e, .. } => {
                done += 1;
                events += e;
            }
            JobOutcome::Skipped => skipped += 1,
            JobOutcome::Failed { error, attempts } => failures.push(format!(
                "  {id}: {error} ({attempts} attempt{}; log {})",
                if *attempts == 1 { "" } else { "s" },
                log_path(&manifest, id).display()
            )),
        }
    }
    if !args.quiet {
        print_stderr(&format!(
            "batch {}: shard {}/{} of {} jobs: {} jobs in this shard, {done} done ({events} events), {skipped} skipped \
             (up to date), {} failed, {:.2} s\n",
            path.display(),
            shard.0,
            shard.1,
            manifest.jobs.len(),
            report.outcomes.len(),
            failures.len(),
            report.seconds
        ));
    }
    if !failures.is_empty() {
        return Err(
            chromadvs::Error::External(format!("{} job(s) failed:\n{}", failures.len(), failures.join("\n"))).into(),
        );
    }
    Ok(())
}

fn emit(args: &BatchArgs, path: &std::path::Path, kind: &str) -> Result<(), CliError> {
    if args.shards == 0 {
        return Err(chromadvs::Error::param("--shards", "0 (must be at least 1)").into());
    }
    let program = match &args.program {
        Some(p) => p.clone(),
        None => std::env::current_exe()
            .map(|p| p.to_string_lossy().into_owned())
            .unwrap_or_else(|_| "chromadvs".into()),
    };
    let manifest = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
    let o = EmitOptions {
        shards: args.shards,
        jobs_per_shard: args.jobs,
        cpus: args.cpus,
        memory: args.mem.clone(),
        time: args.time.clone(),
        partition: args.partition.clone(),
        program,
        image: args.image.clone(),
        volume_claim: args.volume_claim.clone(),
        mount: args.mount.clone(),
        retry: args.retry,
    };
    let text = match kind.trim().to_ascii_lowercase().as_str() {
        "slurm" => slurm(&manifest, &o),
        "k8s" | "kubernetes" => kubernetes(path, &o),
        other => return Err(chromadvs::Error::param("--emit", format!("'{other}' (use slurm or k8s)")).into()),
    };
    print_stdout(&text)
}

fn init(a: InitArgs) -> Result<(), CliError> {
    let mut defaults = toml::Table::new();
    if let Some(s) = a.sensor {
        defaults.insert("sensor".into(), s.into());
    }
    if let Some(r) = a.realism {
        defaults.insert("realism".into(), r.into());
    }
    if let Some(f) = a.fps {
        defaults.insert("fps".into(), f.into());
    }
    let text = init_manifest(
        &a.dir,
        &a.output_dir,
        a.format.trim_start_matches('.'),
        a.seed,
        &defaults,
    )?;
    match a.output {
        None => print_stdout(&text),
        Some(p) => {
            if a.overwrite {
                chromadvs::io::atomic::write_atomic(&p, text.as_bytes(), &Outputs::new(true))?;
            } else {
                write_new(&p, text.as_bytes())?;
            }
            let jobs = text.lines().filter(|l| *l == "[[job]]").count();
            print_stderr(&format!("wrote {} ({jobs} jobs)\n", p.display()));
            Ok(())
        }
    }
}
