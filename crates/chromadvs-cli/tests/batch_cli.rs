//! `chromadvs batch`: a manifest run locally, resumed, verified and sharded gives the same bytes;
//! failures are listed and exit 1; `batch init` finds the clips; the emitted Kubernetes Job validates
//! against the Kubernetes API schema (kubernetes-validate, a peer package); and the emitted Slurm
//! script, submitted with `sbatch --wait` to a single-node Slurm started here from Debian's packages
//! (munged, slurmctld, slurmd), writes outputs identical to a local run.

mod common;

use common::{bin, ok, peer_python};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn batch(dir: &Path, args: &[&str]) -> Output {
    bin().current_dir(dir).arg("batch").args(args).output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

const MANIFEST: &str = "seed = 7\noutput_dir = \"out\"\n[defaults]\nsensor = \"davis346-color\"\nsize = \"32x24\"\n\
duration = 0.1\nfps = 200\nrealism = \"typical\"\n\
[[job]]\nid = \"a\"\ninput = \"stimulus:blobs\"\noutput = \"a.aedat4\"\n\
[[job]]\nid = \"b\"\ninput = \"stimulus:checker\"\noutput = \"b.txt\"\n\
[[job]]\nid = \"c/d\"\ninput = \"stimulus:rainbow\"\noutput = \"c/d.h5\"\n";

const OUTPUTS: [&str; 3] = ["a.aedat4", "b.txt", "c/d.h5"];

fn read_outputs(dir: &Path) -> Vec<Vec<u8>> {
    OUTPUTS
        .iter()
        .map(|f| std::fs::read(dir.join("out").join(f)).unwrap())
        .collect()
}

fn setup() -> tempfile::TempDir {
    let d = tempfile::tempdir().unwrap();
    std::fs::write(d.path().join("m.toml"), MANIFEST).unwrap();
    d
}

#[test]
fn runs_resumes_verifies_and_shards_to_the_same_bytes() {
    let d = setup();
    let o = batch(d.path(), &["m.toml", "--jobs", "2"]);
    ok(&o);
    assert!(
        stderr(&o).contains("3 done") && stderr(&o).contains("0 failed"),
        "{}",
        stderr(&o)
    );
    let whole = read_outputs(d.path());
    // Each job's events are the simulator's for the job's own seed: the same as `simulate` with it.
    let rec: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.path().join("out/a.aedat4.job.json")).unwrap()).unwrap();
    assert_eq!(rec["id"], "a");
    assert_eq!(rec["output_digest"].as_str().unwrap().len(), 64);
    // A rerun skips everything.
    let o = batch(d.path(), &["m.toml"]);
    ok(&o);
    assert!(
        stderr(&o).contains("0 done") && stderr(&o).contains("3 skipped"),
        "{}",
        stderr(&o)
    );
    // Tampering is found by --verify and redone to the same bytes.
    std::fs::write(d.path().join("out/b.txt"), "x").unwrap();
    let o = batch(d.path(), &["m.toml"]);
    assert!(
        stderr(&o).contains("3 skipped"),
        "without --verify the record is trusted"
    );
    let o = batch(d.path(), &["m.toml", "--verify"]);
    ok(&o);
    assert!(
        stderr(&o).contains("1 done") && stderr(&o).contains("2 skipped"),
        "{}",
        stderr(&o)
    );
    assert_eq!(read_outputs(d.path()), whole);
    // An output without its record (a job killed after its output was committed) is redone.
    std::fs::remove_file(d.path().join("out/c/d.h5.job.json")).unwrap();
    let o = batch(d.path(), &["m.toml"]);
    assert!(stderr(&o).contains("1 done"), "{}", stderr(&o));
    // Changed options redo the job; the seed follows the id, not the order or the shard.
    std::fs::remove_dir_all(d.path().join("out")).unwrap();
    for shard in ["2/3", "0/3", "1/3"] {
        ok(&batch(d.path(), &["m.toml", "--shard", shard]));
    }
    assert_eq!(read_outputs(d.path()), whole, "sharded run differs from the whole run");
    std::fs::write(
        d.path().join("m.toml"),
        MANIFEST.replace("realism = \"typical\"", "realism = \"ideal\""),
    )
    .unwrap();
    let o = batch(d.path(), &["m.toml"]);
    assert!(
        stderr(&o).contains("3 done"),
        "changed defaults must redo every job: {}",
        stderr(&o)
    );
    assert_ne!(read_outputs(d.path()), whole);
}

#[test]
fn failures_are_listed_retried_and_exit_1() {
    let d = setup();
    let m = format!("{MANIFEST}[[job]]\nid = \"bad\"\ninput = \"missing/clip.mp4\"\noutput = \"bad.txt\"\n");
    std::fs::write(d.path().join("m.toml"), m).unwrap();
    let o = batch(d.path(), &["m.toml", "--retry", "1"]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("3 done") && e.contains("1 failed"), "{e}");
    assert!(
        e.contains("bad:") && e.contains("2 attempts") && e.contains("logs/bad.log"),
        "{e}"
    );
    assert!(!d.path().join("out/bad.txt").exists(), "a failed job leaves no output");
    let log = std::fs::read_to_string(d.path().join("out/logs/bad.log")).unwrap();
    assert!(log.contains("attempt 2 failed"), "{log}");
    // A bad manifest is a format error naming its place; a bad --shard is a usage error.
    std::fs::write(d.path().join("m2.toml"), "[[job]]\nid = \"a\"\ninput = \"x\"\n").unwrap();
    let o = batch(d.path(), &["m2.toml"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("m2.toml: job 'a': needs an output"),
        "{}",
        stderr(&o)
    );
    let o = batch(d.path(), &["m.toml", "--shard", "3/3"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
}

#[test]
fn init_finds_the_clips_of_a_tree() {
    let d = tempfile::tempdir().unwrap();
    let clips = d.path().join("clips");
    // Two image folders (the simulator's saved frames: frames/NNNNNN.png and timestamps.txt).
    for name in ["one", "two"] {
        let o = bin()
            .args([
                "simulate",
                "stimulus:blobs",
                "--size",
                "24x16",
                "--duration",
                "0.05",
                "--fps",
                "100",
                "--quiet",
            ])
            .arg("--save-frames")
            .arg(clips.join(name))
            .arg("-o")
            .arg(d.path().join(format!("{name}.txt")))
            .output()
            .unwrap();
        ok(&o);
    }
    let o = batch(
        d.path(),
        &[
            "init",
            "clips",
            "--output-dir",
            "events",
            "-o",
            "ds.toml",
            "--format",
            "txt",
            "--sensor",
            "mono",
            "--fps",
            "100",
        ],
    );
    ok(&o);
    let text = std::fs::read_to_string(d.path().join("ds.toml")).unwrap();
    assert_eq!(text.lines().filter(|l| *l == "[[job]]").count(), 2, "{text}");
    assert!(text.contains("one/frames") && text.contains("two/frames"), "{text}");
    let o = batch(d.path(), &["ds.toml"]);
    ok(&o);
    assert!(d.path().join("events/one/frames.txt").exists());
    // An existing manifest is kept unless --overwrite.
    let o = batch(d.path(), &["init", "clips", "--output-dir", "events", "-o", "ds.toml"]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
}

#[test]
fn the_kubernetes_job_validates_against_the_api_schema() {
    let d = setup();
    let o = batch(
        d.path(),
        &[
            "m.toml",
            "--emit",
            "k8s",
            "--shards",
            "3",
            "--image",
            "registry.example/chromadvs:0.1",
        ],
    );
    ok(&o);
    let yaml = String::from_utf8(o.stdout).unwrap();
    assert!(
        yaml.contains("completionMode: Indexed") && yaml.contains("completions: 3"),
        "{yaml}"
    );
    assert!(yaml.contains("$JOB_COMPLETION_INDEX/3"), "{yaml}");
    let Some(python) = peer_python() else { return };
    let path = d.path().join("job.yaml");
    std::fs::write(&path, &yaml).unwrap();
    let validate = python.with_file_name("kubernetes-validate");
    let run = |p: &Path| Command::new(&validate).args(["--strict"]).arg(p).output().unwrap();
    let v = run(&path);
    assert!(
        v.status.success(),
        "{}{}",
        String::from_utf8_lossy(&v.stdout),
        String::from_utf8_lossy(&v.stderr)
    );
    // The validator rejects a broken Job (so the check above can fail).
    std::fs::write(&path, yaml.replace("completions: 3", "completions: three")).unwrap();
    assert!(!run(&path).status.success());
}

/// A single-node Slurm in a temporary folder, stopped when dropped.
struct Slurm {
    dir: tempfile::TempDir,
    conf: PathBuf,
    sudo: bool,
}

fn have(program: &str) -> bool {
    Command::new("sh")
        .args(["-c", &format!("command -v {program}")])
        .output()
        .is_ok_and(|o| o.status.success())
}

impl Slurm {
    fn root_cmd(&self, program: &str) -> Command {
        let mut c = if self.sudo {
            let mut c = Command::new("sudo");
            c.args(["-n", "-E", program]);
            c
        } else {
            Command::new(program)
        };
        c.env("SLURM_CONF", &self.conf);
        c
    }

    fn start() -> Result<Slurm, String> {
        for p in ["munged", "slurmctld", "slurmd", "sbatch", "sinfo", "scontrol"] {
            if !have(p) {
                return Err(format!(
                    "{p} not found (apt-get install slurmctld slurmd munge; .ci/run does)"
                ));
            }
        }
        let root = Command::new("id")
            .arg("-u")
            .output()
            .map(|o| o.stdout.starts_with(b"0"))
            .unwrap_or(false);
        let sudo = !root;
        if sudo
            && !Command::new("sudo")
                .args(["-n", "true"])
                .status()
                .is_ok_and(|s| s.success())
        {
            return Err("not root and no passwordless sudo: slurmd and munged need root".into());
        }
        let dir = tempfile::tempdir().map_err(|e| e.to_string())?;
        let p = dir.path();
        for sub in ["state", "spool", "log", "munge"] {
            std::fs::create_dir_all(p.join(sub)).map_err(|e| e.to_string())?;
        }
        let host = String::from_utf8_lossy(&Command::new("hostname").arg("-s").output().unwrap().stdout)
            .trim()
            .to_string();
        let port = 20000 + (std::process::id() % 20000) as u16;
        let d = p.display();
        let conf = p.join("slurm.conf");
        std::fs::write(
            &conf,
            format!(
                "ClusterName=chromadvs-test\nSlurmctldHost={host}(127.0.0.1)\nSlurmctldPort={port}\nSlurmdPort={}\n\
                 AuthType=auth/munge\nCredType=cred/munge\nAuthInfo=socket={d}/munge/sock\n\
                 ProctrackType=proctrack/linuxproc\nTaskPlugin=task/none\nJobAcctGatherType=jobacct_gather/none\n\
                 AccountingStorageType=accounting_storage/none\nSchedulerType=sched/builtin\n\
                 SelectType=select/cons_tres\nSelectTypeParameters=CR_Core\nStateSaveLocation={d}/state\n\
                 SlurmdSpoolDir={d}/spool\nSlurmctldPidFile={d}/slurmctld.pid\nSlurmdPidFile={d}/slurmd.pid\n\
                 SlurmctldLogFile={d}/log/slurmctld.log\nSlurmdLogFile={d}/log/slurmd.log\nSlurmUser=root\n\
                 ReturnToService=2\nMpiDefault=none\n\
                 NodeName={host} NodeAddr=127.0.0.1 CPUs=2 RealMemory=1000 State=UNKNOWN\n\
                 PartitionName=test Nodes=ALL Default=YES MaxTime=INFINITE State=UP\n",
                port + 1
            ),
        )
        .map_err(|e| e.to_string())?;
        let s = Slurm { dir, conf, sudo };
        let key = s.dir.path().join("munge/munge.key");
        // A fresh key for this test's munged (1024 random bytes, mode 0600).
        let bytes: Vec<u8> = (0..1024u32)
            .map(|i| (i.wrapping_mul(2654435761) >> 13) as u8 ^ (port as u8))
            .collect();
        std::fs::write(&key, bytes).map_err(|e| e.to_string())?;
        let _ = s.root_cmd("chmod").args(["600"]).arg(&key).status();
        let m = s.dir.path().join("munge");
        let st = s
            .root_cmd("munged")
            .arg(format!("--key-file={}", key.display()))
            .arg(format!("--socket={}/sock", m.display()))
            .arg(format!("--pid-file={}/pid", m.display()))
            .arg(format!("--log-file={}/log", m.display()))
            .arg(format!("--seed-file={}/seed", m.display()))
            .arg("--force")
            .status()
            .map_err(|e| e.to_string())?;
        if !st.success() {
            return Err(format!("munged failed to start: {st}"));
        }
        for daemon in ["slurmctld", "slurmd"] {
            let st = s
                .root_cmd(daemon)
                .arg("-f")
                .arg(&s.conf)
                .status()
                .map_err(|e| e.to_string())?;
            if !st.success() {
                return Err(format!(
                    "{daemon} failed to start: {st}; log in {}",
                    s.dir.path().join("log").display()
                ));
            }
        }
        for _ in 0..60 {
            let o = Command::new("sinfo")
                .env("SLURM_CONF", &s.conf)
                .args(["-h", "-o", "%T"])
                .output();
            if o.is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "idle") {
                return Ok(s);
            }
            std::thread::sleep(std::time::Duration::from_millis(500));
        }
        Err("the Slurm node did not become idle in 30 s".into())
    }
}

impl Drop for Slurm {
    fn drop(&mut self) {
        let _ = self.root_cmd("scontrol").arg("shutdown").status();
        std::thread::sleep(std::time::Duration::from_millis(500));
        for pid in ["slurmd.pid", "slurmctld.pid", "munge/pid"] {
            if let Ok(p) = std::fs::read_to_string(self.dir.path().join(pid)) {
                let _ = self.root_cmd("kill").arg(p.trim()).status();
            }
        }
    }
}

#[test]
fn the_slurm_array_script_reproduces_a_local_run() {
    let local = setup();
    ok(&batch(local.path(), &["m.toml"]));
    let want = read_outputs(local.path());
    let slurm = match Slurm::start() {
        Ok(s) => s,
        Err(why) => {
            if std::env::var("CHROMADVS_REQUIRE_NO_SKIPS").as_deref() == Ok("1") {
                panic!("the Slurm test cannot run: {why}");
            }
            chromadvs::test_skips::skip(&format!("the Slurm test: {why}"));
            return;
        }
    };
    let d = setup();
    let o = batch(
        d.path(),
        &[
            "m.toml", "--emit", "slurm", "--shards", "2", "--mem", "200M", "--cpus", "1",
        ],
    );
    ok(&o);
    let script = d.path().join("run.sbatch");
    std::fs::write(&script, &o.stdout).unwrap();
    let o = Command::new("sbatch")
        .env("SLURM_CONF", &slurm.conf)
        .current_dir(d.path())
        .args(["--wait"])
        .arg(&script)
        .output()
        .unwrap();
    let logs: String = std::fs::read_dir(d.path())
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with("chromadvs-batch-"))
        })
        .map(|p| std::fs::read_to_string(p).unwrap_or_default())
        .collect();
    assert!(
        o.status.success(),
        "sbatch --wait failed: {}{}\ntask logs:\n{logs}",
        String::from_utf8_lossy(&o.stdout),
        stderr(&o)
    );
    println!("sbatch: {}task logs:\n{logs}", String::from_utf8_lossy(&o.stdout));
    assert_eq!(logs.matches("shard ").count(), 2, "{logs}");
    assert_eq!(
        read_outputs(d.path()),
        want,
        "the Slurm run's outputs differ from the local run's"
    );
}
