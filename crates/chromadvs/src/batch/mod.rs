//! `chromadvs batch`: a whole dataset of clips to events, reproducibly, on one machine or sharded
//! over a cluster's array jobs.
//!
//! | file | job |
//! |---|---|
//! | [`manifest`] | the manifest (TOML): jobs, shared defaults, the dataset seed; `batch init` |
//! | [`record`] | the record a finished job leaves beside its output (options, input and output digests) |
//! | [`run`] | running a shard of the jobs: skip what is done, K at a time, retries, one log per job |
//! | [`emit`] | the Slurm job-array script and the Kubernetes Indexed Job that run the shards |
//!
//! Each job's seed derives from the manifest's seed and the job's id ([`manifest::job_seed`]), never
//! from its position or shard, so outputs are byte-identical however the work is split, ordered or
//! retried. Outputs are written by `simulate`'s own staged outputs (nothing under the final name until
//! a job succeeds); the record is written after, so a job killed in between is redone.

pub mod emit;
pub mod manifest;
pub mod record;
pub mod run;

pub use manifest::{Job, Manifest};
pub use run::{run_batch, BatchOptions, BatchReport, JobOutcome};
