//! Scripts that run a manifest's shards on a cluster: a Slurm job array (`#SBATCH --array=0-(N-1)`,
//! each task its shard from `SLURM_ARRAY_TASK_ID`) and a Kubernetes Indexed Job (each pod its shard
//! from `JOB_COMPLETION_INDEX`). The values a user edits (partition, time, memory, image, volume)
//! come from [`EmitOptions`] and are marked in the output.

use std::path::Path;

/// What the emitted script asks of the cluster.
#[derive(Clone, Debug)]
pub struct EmitOptions {
    /// Number of shards (array tasks, completions).
    pub shards: usize,
    /// Concurrent jobs per shard (`--jobs`).
    pub jobs_per_shard: usize,
    /// CPU cores per task.
    pub cpus: usize,
    /// Memory per task, e.g. `8G`.
    pub memory: String,
    /// Wall-time limit per task, `HH:MM:SS`.
    pub time: String,
    /// Slurm partition (None: the cluster's default).
    pub partition: Option<String>,
    /// The chromadvs program (Slurm) or container image (Kubernetes).
    pub program: String,
    /// Kubernetes: container image.
    pub image: String,
    /// Kubernetes: the PersistentVolumeClaim holding the data, mounted at `mount`.
    pub volume_claim: String,
    /// Kubernetes: where the claim is mounted (the manifest path is relative to it or absolute in it).
    pub mount: String,
    /// `--retry` per shard.
    pub retry: usize,
}

fn quote(s: &str) -> String {
    if s.chars().all(|c| c.is_ascii_alphanumeric() || "/._-+=:,@".contains(c)) {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

/// The Slurm batch script for `manifest`.
pub fn slurm(manifest: &Path, o: &EmitOptions) -> String {
    let m = quote(&manifest.to_string_lossy());
    let partition = match &o.partition {
        Some(p) => format!("#SBATCH --partition={p}\n"),
        None => "# #SBATCH --partition=NAME\n".into(),
    };
    format!(
        "#!/bin/bash\n\
         # chromadvs batch: {n} shards of {m} as a Slurm job array. Submit with `sbatch THIS_FILE`\n\
         # (or `sbatch --wait` to block until every shard is done). Edit the #SBATCH lines to suit.\n\
         #SBATCH --job-name=chromadvs-batch\n\
         #SBATCH --array=0-{last}\n\
         # Edit to suit: cores, memory and time per task (and the partition below).\n\
         #SBATCH --cpus-per-task={cpus}\n\
         #SBATCH --mem={mem}\n\
         #SBATCH --time={time}\n\
         {partition}\
         #SBATCH --output=chromadvs-batch-%A_%a.log\n\
         set -euo pipefail\n\
         exec {prog} batch {m} --shard \"$SLURM_ARRAY_TASK_ID/{n}\" --jobs {jobs} --retry {retry}\n",
        n = o.shards,
        last = o.shards.saturating_sub(1),
        cpus = o.cpus,
        mem = o.memory,
        time = o.time,
        prog = quote(&o.program),
        jobs = o.jobs_per_shard,
        retry = o.retry,
    )
}

/// The Kubernetes Indexed Job manifest (YAML) for `manifest`.
pub fn kubernetes(manifest: &Path, o: &EmitOptions) -> String {
    let m = manifest.to_string_lossy();
    format!(
        "# chromadvs batch: {n} shards of {m} as a Kubernetes Indexed Job (`kubectl apply -f THIS_FILE`).\n\
         # Edit: image, the volume claim holding the data, resources.\n\
         apiVersion: batch/v1\n\
         kind: Job\n\
         metadata:\n  name: chromadvs-batch\n\
         spec:\n  completionMode: Indexed\n  completions: {n}\n  parallelism: {n}\n  backoffLimit: {backoff}\n\
         \x20 template:\n    spec:\n      restartPolicy: Never\n      containers:\n\
         \x20       - name: chromadvs\n          image: {image}\n\
         \x20         command: [\"/bin/sh\", \"-c\"]\n\
         \x20         args:\n            - exec chromadvs batch '{m}' --shard \"$JOB_COMPLETION_INDEX/{n}\" --jobs {jobs} --retry {retry}\n\
         \x20         resources:\n            requests:\n              cpu: \"{cpus}\"\n              memory: {mem}\n\
         \x20           limits:\n              memory: {mem}\n\
         \x20         volumeMounts:\n            - name: data\n              mountPath: {mount}\n\
         \x20     volumes:\n        - name: data\n          persistentVolumeClaim:\n            claimName: {claim}\n",
        n = o.shards,
        backoff = o.shards * (o.retry + 1),
        image = o.image,
        jobs = o.jobs_per_shard,
        retry = o.retry,
        cpus = o.cpus,
        mem = k8s_memory(&o.memory),
        mount = o.mount,
        claim = o.volume_claim,
    )
}

/// Slurm's `8G` as Kubernetes' `8Gi`.
fn k8s_memory(m: &str) -> String {
    match m.chars().last() {
        Some('G') | Some('M') | Some('K') | Some('T') => format!("{m}i"),
        _ => m.to_string(),
    }
}
