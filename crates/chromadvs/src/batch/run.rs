//! Running a shard of a manifest's jobs: job k of the manifest belongs to shard k mod N; each job is
//! skipped when its record matches (and, with `verify`, its output's digest too), else simulated
//! (replacing a stale output), recorded and logged; K jobs run at once, each on its share of the
//! cores; a failed job is retried up to `retry` times; the report lists every outcome.

use super::manifest::{Job, Manifest};
use super::record::{file_digest, input_digest, options_key, Record};
use crate::error::{Error, Result};
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

/// How to run a manifest.
#[derive(Clone, Debug)]
pub struct BatchOptions {
    /// (I, N): run the I-th of N shards (0-based).
    pub shard: (usize, usize),
    /// Jobs at once.
    pub jobs: usize,
    /// Cores to share among the jobs (None: all).
    pub cores: Option<usize>,
    /// Extra attempts for a failed job.
    pub retry: usize,
    /// Recheck the digests of outputs whose record matches.
    pub verify: bool,
}

impl Default for BatchOptions {
    fn default() -> Self {
        BatchOptions {
            shard: (0, 1),
            jobs: 1,
            cores: None,
            retry: 0,
            verify: false,
        }
    }
}

/// What happened to one job.
#[derive(Clone, Debug, PartialEq)]
pub enum JobOutcome {
    /// Simulated now: events written, seconds taken, attempts used.
    Done {
        /// Events written.
        events: u64,
        /// Wall time, s.
        seconds: f64,
        /// Attempts (1 unless retried).
        attempts: usize,
    },
    /// Its record matched: nothing to do.
    Skipped,
    /// Failed on every attempt; the last error.
    Failed {
        /// The last attempt's error message.
        error: String,
        /// Attempts made.
        attempts: usize,
    },
}

/// The outcome of every job of the shard, in manifest order.
#[derive(Clone, Debug)]
pub struct BatchReport {
    /// (job id, outcome).
    pub outcomes: Vec<(String, JobOutcome)>,
    /// Wall time of the shard, s.
    pub seconds: f64,
}

impl BatchReport {
    /// Jobs that failed.
    pub fn failed(&self) -> usize {
        self.outcomes
            .iter()
            .filter(|(_, o)| matches!(o, JobOutcome::Failed { .. }))
            .count()
    }
}

/// Parses `I/N` (0 ≤ I < N).
pub fn parse_shard(s: &str) -> Result<(usize, usize)> {
    let bad = || Error::param("--shard", format!("'{s}' (give I/N with 0 <= I < N, e.g. 0/4)"));
    let (i, n) = s.split_once('/').ok_or_else(bad)?;
    let (i, n): (usize, usize) = (
        i.trim().parse().map_err(|_| bad())?,
        n.trim().parse().map_err(|_| bad())?,
    );
    if n == 0 || i >= n {
        return Err(bad());
    }
    Ok((i, n))
}

/// The jobs of shard `(i, n)`.
pub fn shard_jobs(m: &Manifest, (i, n): (usize, usize)) -> Vec<&Job> {
    m.jobs
        .iter()
        .enumerate()
        .filter(|(k, _)| k % n == i)
        .map(|(_, j)| j)
        .collect()
}

/// The log file of job `id`: `OUTPUT_DIR/logs/ID.log` (`/` in the id as `_`).
pub fn log_path(m: &Manifest, id: &str) -> PathBuf {
    m.output_dir
        .join("logs")
        .join(format!("{}.log", id.replace(['/', '\\'], "_")))
}

/// Runs the shard; `progress(done, total)` after each job. Errors only for what stops the whole
/// shard (a bad option); each job's failure is in its outcome.
pub fn run_batch(m: &Manifest, opts: &BatchOptions, progress: &(dyn Fn(usize, usize) + Sync)) -> Result<BatchReport> {
    let started = Instant::now();
    let jobs = shard_jobs(m, opts.shard);
    let cores = opts
        .cores
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let workers = opts.jobs.clamp(1, jobs.len().max(1));
    let threads = (cores / workers).max(1);
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<JobOutcome>>> = Mutex::new(vec![None; jobs.len()]);
    std::fs::create_dir_all(m.output_dir.join("logs")).map_err(|e| Error::io(m.output_dir.join("logs"), e))?;
    std::thread::scope(|s| {
        for _ in 0..workers {
            s.spawn(|| loop {
                let k = next.fetch_add(1, Ordering::Relaxed);
                let Some(job) = jobs.get(k) else { break };
                let outcome = run_job(m, job, threads, opts);
                results.lock().unwrap_or_else(|e| e.into_inner())[k] = Some(outcome);
                progress(done.fetch_add(1, Ordering::Relaxed) + 1, jobs.len());
            });
        }
    });
    let results = results.into_inner().unwrap_or_else(|e| e.into_inner());
    Ok(BatchReport {
        outcomes: jobs
            .iter()
            .zip(results)
            .map(|(j, o)| (j.id.clone(), o.unwrap_or(JobOutcome::Skipped)))
            .collect(),
        seconds: started.elapsed().as_secs_f64(),
    })
}

/// True when `job`'s record says its output is up to date.
fn up_to_date(job: &Job, key: &str, input: &str, verify: bool) -> bool {
    let Some(out) = job.options.output.as_deref() else {
        return false;
    };
    let Some(r) = Record::read(out) else { return false };
    r.id == job.id
        && r.options == key
        && r.input_digest == input
        && out.exists()
        && (!verify || file_digest(out).is_ok_and(|d| d == r.output_digest))
}

fn run_job(m: &Manifest, job: &Job, threads: usize, opts: &BatchOptions) -> JobOutcome {
    let log = log_path(m, &job.id);
    let mut attempts = 0;
    loop {
        attempts += 1;
        let t0 = Instant::now();
        match attempt(job, threads, opts.verify) {
            Ok(None) => return JobOutcome::Skipped,
            Ok(Some((events, text))) => {
                let _ = std::fs::write(&log, text);
                return JobOutcome::Done {
                    events,
                    seconds: t0.elapsed().as_secs_f64(),
                    attempts,
                };
            }
            Err(e) => {
                let _ = std::fs::write(&log, format!("attempt {attempts} failed: {e}\n"));
                if matches!(e, Error::Interrupted { .. }) || attempts > opts.retry {
                    return JobOutcome::Failed {
                        error: e.to_string(),
                        attempts,
                    };
                }
            }
        }
    }
}

/// Runs `job` unless it is up to date: Some((events, log text)) when it ran.
fn attempt(job: &Job, threads: usize, verify: bool) -> Result<Option<(u64, String)>> {
    let input = job.options.input.clone().unwrap_or_default();
    let key = options_key(&job.options);
    let digest = input_digest(&input)?;
    if up_to_date(job, &key, &digest, verify) {
        return Ok(None);
    }
    let mut o = job.options.clone();
    o.overwrite = Some(true);
    o.quiet = Some(true);
    o.threads = Some(threads);
    let output = o.output.clone().unwrap_or_default();
    if let Some(dir) = output.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    let report = o.prepare()?.run(&mut |_| {})?;
    let record = Record {
        tool: format!("chromadvs {}", env!("CARGO_PKG_VERSION")),
        id: job.id.clone(),
        options: key,
        input_digest: digest,
        output_digest: file_digest(&output)?,
    };
    record.write(&output)?;
    let text = format!(
        "job {}\ninput {}\noutput {}\nevents {}\nseed {}\noutput sha256 {}\n",
        job.id,
        input,
        output.display(),
        report.events_total,
        job.options.seed.unwrap_or(0),
        record.output_digest
    );
    Ok(Some((report.events_total, text)))
}
