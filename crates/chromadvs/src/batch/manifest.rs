//! The batch manifest, a TOML file:
//!
//! ```toml
//! seed = 1                      # the dataset's seed (default 0)
//! output_dir = "events"         # where outputs go, relative to the manifest (default ".")
//!
//! [defaults]                    # any `simulate` option, as in a --config file
//! sensor = "davis346-color"
//! realism = "typical"
//!
//! [[job]]
//! id = "clips/0001"             # unique; names the output and derives the job's seed
//! input = "videos/0001.mp4"     # relative to the manifest
//! output = "0001.aedat4"        # relative to output_dir
//! theta_on = 0.3                # any option, overriding the defaults
//! ```
//!
//! A job's seed is [`job_seed`] of the manifest's seed and its id unless the job sets `seed` itself.

use crate::config::SimulateOptions;
use crate::error::{Error, Result};
use std::path::{Path, PathBuf};

/// One job: an input, an output and its options.
#[derive(Clone, Debug)]
pub struct Job {
    /// Unique id.
    pub id: String,
    /// The job's options, defaults applied, paths anchored, `input`, `output` and `seed` set.
    pub options: SimulateOptions,
}

/// A parsed manifest.
#[derive(Clone, Debug)]
pub struct Manifest {
    /// The manifest file.
    pub path: PathBuf,
    /// The dataset's seed.
    pub seed: u64,
    /// Output folder (anchored).
    pub output_dir: PathBuf,
    /// Jobs in manifest order.
    pub jobs: Vec<Job>,
}

/// The seed of job `id` in a dataset seeded `seed`: SplitMix64 of the seed mixed with the FNV-1a
/// hash of the id, so it depends on nothing but the two.
pub fn job_seed(seed: u64, id: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in id.bytes() {
        h = (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3);
    }
    let mut z = seed ^ h;
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

fn bad(path: &Path, place: impl Into<String>, problem: impl Into<String>) -> Error {
    Error::format(path, place, problem)
}

impl Manifest {
    /// Reads and checks the manifest at `path`.
    pub fn load(path: &Path) -> Result<Manifest> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Manifest::parse(&text, path)
    }

    /// Parses a manifest's text; `path` names it in errors and anchors relative paths.
    pub fn parse(text: &str, path: &Path) -> Result<Manifest> {
        let mut table: toml::Table = text.parse().map_err(|e: toml::de::Error| {
            let place = e
                .span()
                .map(|s| format!("line {}", text[..s.start.min(text.len())].matches('\n').count() + 1))
                .unwrap_or_else(|| "toml".into());
            bad(path, place, e.message().trim().replace('\n', " "))
        })?;
        let dir = path.parent().unwrap_or(Path::new(""));
        let seed = match table.remove("seed") {
            None => 0,
            Some(toml::Value::Integer(s)) if s >= 0 => s as u64,
            Some(v) => return Err(bad(path, "seed", format!("{v}: must be an integer >= 0"))),
        };
        let output_dir = match table.remove("output_dir") {
            None => dir.to_path_buf(),
            Some(toml::Value::String(s)) => dir.join(s),
            Some(v) => return Err(bad(path, "output_dir", format!("{v}: must be a string"))),
        };
        let defaults = match table.remove("defaults") {
            None => SimulateOptions::default(),
            Some(toml::Value::Table(t)) => options_of(t, path, "[defaults]")?,
            Some(_) => return Err(bad(path, "defaults", "must be a table ([defaults])")),
        };
        let jobs = match table.remove("job") {
            None => Vec::new(),
            Some(toml::Value::Array(a)) => a,
            Some(_) => return Err(bad(path, "job", "must be an array of tables ([[job]])")),
        };
        if let Some(k) = table.keys().next() {
            return Err(bad(
                path,
                format!("key {k}"),
                "unknown (a manifest has seed, output_dir, [defaults] and [[job]])",
            ));
        }
        let mut out = Vec::with_capacity(jobs.len());
        let mut seen = std::collections::HashSet::new();
        for (k, j) in jobs.into_iter().enumerate() {
            let place = format!("job {}", k + 1);
            let toml::Value::Table(mut t) = j else {
                return Err(bad(path, place, "must be a table"));
            };
            let id = match t.remove("id") {
                Some(toml::Value::String(s)) if !s.trim().is_empty() => s,
                _ => return Err(bad(path, place, "needs an id (a non-empty string)")),
            };
            if !seen.insert(id.clone()) {
                return Err(bad(path, place, format!("id '{id}' is used twice")));
            }
            let output = match t.remove("output") {
                Some(toml::Value::String(s)) => output_dir.join(s),
                _ => return Err(bad(path, format!("job '{id}'"), "needs an output (a file name)")),
            };
            if !t.contains_key("input") {
                return Err(bad(path, format!("job '{id}'"), "needs an input"));
            }
            let own = options_of(t, path, &format!("job '{id}'"))?;
            let mut options = defaults.clone().overlay(own);
            options.output = Some(output);
            options.seed = Some(options.seed.unwrap_or_else(|| job_seed(seed, &id)));
            out.push(Job { id, options });
        }
        Ok(Manifest {
            path: path.to_path_buf(),
            seed,
            output_dir,
            jobs: out,
        })
    }
}

/// `t` read as `simulate` options (the --config file format), paths anchored at the manifest.
fn options_of(t: toml::Table, path: &Path, place: &str) -> Result<SimulateOptions> {
    let text = toml::to_string(&t).map_err(|e| bad(path, place, e.to_string()))?;
    SimulateOptions::from_toml(&text, path).map_err(|e| match e {
        Error::Format { problem, .. } => bad(path, place, problem),
        other => other,
    })
}

/// File extensions `batch init` takes as videos.
pub const VIDEO_EXTENSIONS: [&str; 8] = ["mp4", "mkv", "mov", "avi", "webm", "m4v", "mpg", "gif"];
/// File extensions that make a folder an image sequence.
pub const IMAGE_EXTENSIONS: [&str; 6] = ["png", "jpg", "jpeg", "tif", "tiff", "exr"];

/// The jobs of a folder tree: every video file and every folder holding images, as (id, input
/// relative to `root`), in sorted order.
pub fn scan(root: &Path) -> Result<Vec<(String, PathBuf)>> {
    let mut found = Vec::new();
    walk(root, root, &mut found)?;
    found.sort();
    Ok(found)
}

fn walk(root: &Path, dir: &Path, found: &mut Vec<(String, PathBuf)>) -> Result<()> {
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .map_err(|e| Error::io(dir, e))?
        .collect::<std::io::Result<_>>()
        .map_err(|e| Error::io(dir, e))?;
    entries.sort_by_key(|e| e.file_name());
    let ext = |p: &Path| p.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase());
    let mut has_images = false;
    for e in &entries {
        let p = e.path();
        if p.is_dir() {
            walk(root, &p, found)?;
        } else if let Some(x) = ext(&p) {
            if VIDEO_EXTENSIONS.contains(&x.as_str()) {
                let rel = p.strip_prefix(root).unwrap_or(&p).to_path_buf();
                let id = rel.with_extension("").to_string_lossy().replace('\\', "/");
                found.push((id, rel));
            } else if IMAGE_EXTENSIONS.contains(&x.as_str()) {
                has_images = true;
            }
        }
    }
    if has_images && dir != root {
        let rel = dir.strip_prefix(root).unwrap_or(dir).to_path_buf();
        found.push((rel.to_string_lossy().replace('\\', "/"), rel));
    }
    Ok(())
}

/// The manifest text for the clips under `root`: one job per clip, outputs `ID.EXT` under
/// `output_dir`, `defaults` as the [defaults] table.
pub fn init_manifest(root: &Path, output_dir: &Path, ext: &str, seed: u64, defaults: &toml::Table) -> Result<String> {
    let jobs = scan(root)?;
    if jobs.is_empty() {
        return Err(Error::param(
            "DIR",
            format!("{}: no video files or image folders found", root.display()),
        ));
    }
    let mut doc = toml::Table::new();
    doc.insert("seed".into(), toml::Value::Integer(seed as i64));
    doc.insert("output_dir".into(), output_dir.to_string_lossy().into_owned().into());
    doc.insert("defaults".into(), toml::Value::Table(defaults.clone()));
    let mut arr = Vec::new();
    for (id, rel) in jobs {
        let mut j = toml::Table::new();
        j.insert("input".into(), root.join(rel).to_string_lossy().into_owned().into());
        j.insert("output".into(), format!("{id}.{ext}").into());
        j.insert("id".into(), id.into());
        arr.push(toml::Value::Table(j));
    }
    doc.insert("job".into(), toml::Value::Array(arr));
    let body = toml::to_string(&doc).map_err(|e| Error::External(format!("manifest as TOML: {e}")))?;
    Ok(format!(
        "# chromadvs batch manifest: one [[job]] per clip; [defaults] holds simulate options for all.\n{body}"
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeds_depend_on_the_seed_and_id_only() {
        assert_eq!(job_seed(1, "a"), job_seed(1, "a"));
        assert_ne!(job_seed(1, "a"), job_seed(1, "b"));
        assert_ne!(job_seed(1, "a"), job_seed(2, "a"));
    }

    #[test]
    fn jobs_take_defaults_and_their_own_options() {
        let m = Manifest::parse(
            "seed = 3\noutput_dir = \"out\"\n[defaults]\nsensor = \"mono\"\ntheta_on = 0.3\n\
             [[job]]\nid = \"a\"\ninput = \"stimulus:checker\"\noutput = \"a.txt\"\ntheta_on = 0.4\n\
             [[job]]\nid = \"b\"\ninput = \"clips/b.mp4\"\noutput = \"b.txt\"\nseed = 5\n",
            Path::new("/data/m.toml"),
        )
        .unwrap();
        let (a, b) = (&m.jobs[0].options, &m.jobs[1].options);
        assert_eq!((a.sensor.as_deref(), a.theta_on), (Some("mono"), Some(0.4)));
        assert_eq!(b.theta_on, Some(0.3));
        assert_eq!(a.output.as_deref(), Some(Path::new("/data/out/a.txt")));
        assert_eq!(a.input.as_deref(), Some("stimulus:checker"));
        assert_eq!(b.input.as_deref(), Some("/data/clips/b.mp4"));
        assert_eq!((a.seed, b.seed), (Some(job_seed(3, "a")), Some(5)));
    }

    #[test]
    fn bad_manifests_name_the_place() {
        for (text, want) in [
            ("[[job]]\ninput = \"x\"\noutput = \"o.txt\"\n", "job 1"),
            ("[[job]]\nid = \"a\"\ninput = \"x\"\n", "job 'a'"),
            ("[[job]]\nid = \"a\"\ninput = \"x\"\noutput = \"o\"\ntheta-on = 1\n", "job 'a'"),
            ("[[job]]\nid = \"a\"\ninput = \"x\"\noutput = \"o\"\n[[job]]\nid = \"a\"\ninput = \"y\"\noutput = \"p\"\n", "used twice"),
            ("colour = 1\n", "key colour"),
        ] {
            let e = Manifest::parse(text, Path::new("m.toml")).unwrap_err().to_string();
            assert!(e.starts_with("m.toml: ") && e.contains(want), "{e}");
        }
    }
}
