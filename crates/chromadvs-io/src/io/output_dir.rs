//! Folder outputs (`reconstruct -o DIR`, `render -o DIR`, `demo`, `--save-frames`, `--aps-dir`), built under
//! a temporary folder `.DIR.<random>.partial` beside the target and renamed into place on success, so a
//! failure, a full disk or a signal never leaves a half-written folder under the final name.
//!
//! An existing empty folder is replaced without `--overwrite` (it holds nothing to lose). A folder with
//! content is replaced only with `--overwrite`, and only when every file in it is one this output writes
//! (its [`Layout`]: `frames/000012.png`, `timestamps.txt`, ...) and none is an input of the run: a
//! folder holding anything else (notes, another program's files, the home folder by mistake) is refused,
//! never deleted. The old folder is moved aside, the new one renamed in, and only then is the old one
//! removed.

use super::output::{resolve, Found, Outputs, Replace, Staged};
use crate::error::{Error, Result, ResultExt};
use std::path::{Path, PathBuf};

/// The files a folder output writes, as patterns of `/`-separated names: `*` is any one name, `**` any
/// run of names, `#.EXT` a numbered file (`000012.EXT`), anything else itself.
#[derive(Clone, Copy, Debug)]
pub struct Layout {
    /// What the folder is, for messages.
    pub name: &'static str,
    /// The patterns.
    pub patterns: &'static [&'static str],
}

impl Layout {
    /// `reconstruct` and `render` frame folders.
    pub const FRAMES: Layout = Layout {
        name: "frame folder",
        patterns: &["frames/#.png", "log/#.npy", "counts/#.npy", "timestamps.txt"],
    };
    /// `simulate --save-frames`.
    pub const TRUTH: Layout = Layout {
        name: "ground-truth folder",
        patterns: &["frames/#.png", "log/#.npy", "timestamps.txt"],
    };
    /// `simulate --aps-dir`.
    pub const APS: Layout = Layout {
        name: "APS frame folder",
        patterns: &["#.png", "timestamps.txt"],
    };
    /// `chromadvs demo`.
    pub const DEMO: Layout = Layout {
        name: "demo report",
        patterns: &["index.html", "results.json", "img/*", "data/**"],
    };

    /// True when the file (or, with `folder`, the folder) at relative path `parts` belongs to this output.
    fn allows(&self, parts: &[String], folder: bool) -> bool {
        self.patterns.iter().any(|p| {
            let pat: Vec<&str> = p.split('/').collect();
            matches(&pat, parts, folder)
        })
    }
}

fn matches(pat: &[&str], parts: &[String], folder: bool) -> bool {
    match (pat.first(), parts.first()) {
        (Some(&"**"), _) => true,
        // A folder on the way to a pattern's files.
        (Some(_), None) => folder,
        (None, None) => !folder,
        (None, Some(_)) => false,
        (Some(seg), Some(name)) => segment(seg, name) && matches(&pat[1..], &parts[1..], folder),
    }
}

fn segment(pat: &str, name: &str) -> bool {
    if pat == "*" {
        return true;
    }
    if let Some(ext) = pat.strip_prefix("#.") {
        return name
            .strip_suffix(ext)
            .and_then(|s| s.strip_suffix('.'))
            .is_some_and(|stem| !stem.is_empty() && stem.bytes().all(|b| b.is_ascii_digit()));
    }
    pat == name
}

/// The first entry of `dir` (relative path) that `layout` does not allow or that is an input of the run,
/// walking without following links.
fn foreign_entry(dir: &Path, layout: &Layout, outputs: &Outputs, prefix: &mut Vec<String>) -> Result<Option<String>> {
    let entries = std::fs::read_dir(dir).at(dir)?;
    for e in entries {
        let e = e.map_err(|err| Error::io(dir, err))?;
        let m = std::fs::symlink_metadata(e.path()).map_err(|err| Error::io(e.path(), err))?;
        prefix.push(e.file_name().to_string_lossy().into_owned());
        let folder = m.file_type().is_dir();
        if !layout.allows(prefix, folder) || (m.file_type().is_file() && outputs.is_input(&m)) {
            return Ok(Some(prefix.join("/")));
        }
        if folder {
            if let Some(f) = foreign_entry(&e.path(), layout, outputs, prefix)? {
                return Ok(Some(f));
            }
        }
        prefix.pop();
    }
    Ok(None)
}

/// How the folder output at `path` is committed, or why it is refused.
fn plan(path: &Path, outputs: &Outputs, layout: &Layout) -> Result<(PathBuf, Replace)> {
    let refuse = |why: String| Err(Error::io(path, std::io::Error::other(why)));
    let r = resolve(path)?;
    let replace = match &r.found {
        Found::Missing => Replace::New,
        Found::Folder(m) => {
            let empty = std::fs::read_dir(&r.path).at(path)?.next().is_none();
            if empty {
                Replace::EmptyFolder(m.permissions())
            } else if !outputs.overwrite() {
                return refuse("exists and is not empty; pass --overwrite to replace it".into());
            } else if let Some(f) = foreign_entry(&r.path, layout, outputs, &mut Vec::new())? {
                return refuse(format!(
                    "holds '{f}', which is not part of a {}; not replaced (remove it or choose another folder)",
                    layout.name
                ));
            } else if outputs.inputs().iter().any(|i| i.is(&r.path)) {
                return refuse("is an input of this run".into());
            } else {
                Replace::Folder(m.permissions())
            }
        }
        Found::Regular(_) => return refuse("is a file; give a folder name".into()),
        Found::Stream | Found::Other(_) => return refuse("is not a folder".into()),
    };
    Ok((r.path, replace))
}

/// A folder output being built under a temporary name.
pub struct OutputDir {
    staged: Staged,
    outputs: Outputs,
}

impl OutputDir {
    /// Checks `path` (see the module docs) and creates its temporary folder. Missing parent folders are
    /// created.
    pub fn create(path: &Path, outputs: &Outputs, layout: &Layout) -> Result<OutputDir> {
        let (target, replace) = plan(path, outputs, layout)?;
        if let Some(parent) = target.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent).at(parent)?;
        }
        Ok(OutputDir {
            staged: Staged::new_folder(path, &target, replace)?,
            outputs: outputs.clone(),
        })
    }

    /// Checks, before any work, that the folder output `path` may be written.
    pub fn check(path: &Path, outputs: &Outputs, layout: &Layout) -> Result<()> {
        plan(path, outputs, layout).map(|_| ())
    }

    /// The folder to write into now (the temporary one).
    pub fn path(&self) -> &Path {
        &self.staged.temp
    }

    /// The folder's final name, as given.
    pub fn final_path(&self) -> &Path {
        &self.staged.shown
    }

    /// Renames the folder into place (or stages it, when the run commits its outputs together).
    pub fn commit(self) -> Result<()> {
        self.outputs.finish(self.staged)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layouts_allow_their_own_files_only() {
        let p = |s: &str| s.split('/').map(String::from).collect::<Vec<_>>();
        let l = Layout::FRAMES;
        assert!(l.allows(&p("frames/000012.png"), false));
        assert!(l.allows(&p("frames"), true));
        assert!(l.allows(&p("timestamps.txt"), false));
        assert!(!l.allows(&p("frames/notes.txt"), false));
        assert!(!l.allows(&p("frames/x12.png"), false));
        assert!(!l.allows(&p("timestamps.txt"), true));
        assert!(!l.allows(&p("events.txt"), false));
        assert!(Layout::DEMO.allows(&p("data/checker/truth/frames/000001.png"), false));
        assert!(Layout::DEMO.allows(&p("img/fig3_qe.svg"), false));
        assert!(!Layout::DEMO.allows(&p("img/sub/x.png"), false));
    }

    #[test]
    fn a_folder_is_built_aside_and_replaces_only_its_own_kind() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("rec");
        let d = OutputDir::create(&out, &Outputs::default(), &Layout::APS).unwrap();
        std::fs::write(d.path().join("000000.png"), b"png").unwrap();
        assert!(!out.exists());
        d.commit().unwrap();
        assert_eq!(std::fs::read(out.join("000000.png")).unwrap(), b"png");
        // Not empty: needs --overwrite.
        let e = OutputDir::create(&out, &Outputs::default(), &Layout::APS)
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("--overwrite"), "{e}");
        let d = OutputDir::create(&out, &Outputs::new(true), &Layout::APS).unwrap();
        std::fs::write(d.path().join("000001.png"), b"new").unwrap();
        d.commit().unwrap();
        assert!(!out.join("000000.png").exists(), "the old run's frames are gone");
        assert_eq!(std::fs::read(out.join("000001.png")).unwrap(), b"new");
        // A foreign file: never replaced.
        std::fs::write(out.join("notes.txt"), b"mine").unwrap();
        let e = OutputDir::create(&out, &Outputs::new(true), &Layout::APS)
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("notes.txt"), "{e}");
        assert_eq!(std::fs::read(out.join("notes.txt")).unwrap(), b"mine");
        // Dropped uncommitted: nothing left beside it.
        let d = OutputDir::create(&dir.path().join("other"), &Outputs::default(), &Layout::APS).unwrap();
        drop(d);
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }
}
