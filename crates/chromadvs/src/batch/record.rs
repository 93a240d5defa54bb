//! The record a finished job leaves beside its output (`OUTPUT.job.json`): the tool and version,
//! the job's id, its resolved options, and SHA-256 digests of its input and output. A rerun skips a
//! job whose record matches its current options and input; `--verify` also rechecks the output's
//! digest.

use crate::config::SimulateOptions;
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::io::Read;
use std::path::{Path, PathBuf};

/// What a finished job recorded.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Record {
    /// `chromadvs X.Y.Z`.
    pub tool: String,
    /// The job's id.
    pub id: String,
    /// The job's options as JSON (defaults applied, seed set).
    pub options: String,
    /// SHA-256 of the input (a file's bytes; a folder's file names and bytes in sorted order; a
    /// stimulus's spec).
    pub input_digest: String,
    /// SHA-256 of the output file.
    pub output_digest: String,
}

/// The record's path for `output`.
pub fn record_path(output: &Path) -> PathBuf {
    let mut s = output.as_os_str().to_os_string();
    s.push(".job.json");
    PathBuf::from(s)
}

/// The options as recorded: JSON of everything that changes the output (not `overwrite`, `quiet`
/// or `threads`, which do not).
pub fn options_key(o: &SimulateOptions) -> String {
    let mut o = o.clone();
    o.overwrite = None;
    o.quiet = None;
    o.threads = None;
    serde_json::to_string(&o).unwrap_or_default()
}

fn hex(d: impl AsRef<[u8]>) -> String {
    d.as_ref().iter().map(|b| format!("{b:02x}")).collect()
}

fn hash_file(h: &mut Sha256, path: &Path) -> Result<()> {
    let mut f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let n = f.read(&mut buf).map_err(|e| Error::io(path, e))?;
        if n == 0 {
            return Ok(());
        }
        h.update(&buf[..n]);
    }
}

/// SHA-256 of the file at `path`.
pub fn file_digest(path: &Path) -> Result<String> {
    let mut h = Sha256::new();
    hash_file(&mut h, path)?;
    Ok(hex(h.finalize()))
}

/// SHA-256 of an input: a stimulus's spec, a file's bytes, or a folder's (sorted) file names and bytes.
pub fn input_digest(input: &str) -> Result<String> {
    let mut h = Sha256::new();
    let p = Path::new(input);
    if input.starts_with("stimulus:") || !p.exists() {
        h.update(input.as_bytes());
    } else if p.is_dir() {
        let mut files: Vec<PathBuf> = std::fs::read_dir(p)
            .map_err(|e| Error::io(p, e))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|f| f.is_file())
            .collect();
        files.sort();
        for f in files {
            h.update(
                f.file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default()
                    .as_bytes(),
            );
            h.update([0]);
            hash_file(&mut h, &f)?;
        }
    } else {
        hash_file(&mut h, p)?;
    }
    Ok(hex(h.finalize()))
}

impl Record {
    /// Reads the record beside `output`, if there is a readable one.
    pub fn read(output: &Path) -> Option<Record> {
        let text = std::fs::read_to_string(record_path(output)).ok()?;
        serde_json::from_str(&text).ok()
    }

    /// Writes the record beside `output` (atomically).
    pub fn write(&self, output: &Path) -> Result<()> {
        let path = record_path(output);
        let json = serde_json::to_string_pretty(self).map_err(|e| Error::External(format!("job record: {e}")))?;
        crate::io::atomic::write_atomic(
            &path,
            format!("{json}\n").as_bytes(),
            &crate::io::output::Outputs::new(true),
        )
    }
}
