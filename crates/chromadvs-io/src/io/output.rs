//! Output paths that never lose a user's data: what is at an output path is looked at before anything
//! is written, every output is written under a unique temporary name in its target's folder and renamed
//! onto the target only when the run succeeded, and the outputs of one run are committed together.
//!
//! # What is at the output path
//!
//! | found                        | what happens                                                                  |
//! |------------------------------|-------------------------------------------------------------------------------|
//! | nothing                      | written under a temporary name, then moved into place without replacing anything that appeared meanwhile |
//! | a regular file               | refused unless [`Outputs::new`] was given `overwrite` (`--overwrite`); refused if read-only or an input of the run; else replaced by a rename, keeping its permission bits |
//! | a symbolic link              | followed: the file it names is the target (temporary file in *its* folder, renamed onto it), the link stays |
//! | a hard link (2+ names)       | replaced like a regular file: the name given gets the new content, the other names keep the old file |
//! | a FIFO or character device (`/dev/null`, `/dev/stdout`) | written directly, streaming (no temporary file, no rename); formats that must go back to patch a header refuse it |
//! | a folder, block device, socket | refused for a file output (never replaced)                                  |
//!
//! Folder outputs ([`super::output_dir::OutputDir`]) are built under a temporary folder and renamed into
//! place: an empty folder is replaced without `--overwrite`; a folder with content only with it, and only
//! when everything in it is what that output writes (its [`super::output_dir::Layout`]), so a folder
//! holding other files is never deleted.
//!
//! # Temporary names
//!
//! A temporary file or folder is `.NAME.<random>.partial` in the target's folder, created exclusively
//! (`O_CREAT | O_EXCL`, which never follows a symbolic link), so two runs writing the same output never
//! share one and a pre-placed link cannot redirect a write. Every temporary path is registered until
//! it is committed or dropped; on SIGINT, SIGTERM or SIGHUP the `chromadvs` binary removes what is
//! registered ([`remove_all_staged`]). A run killed outright (SIGKILL, power loss) can leave a hidden
//! `.NAME.<random>.partial` behind; no later run reads, reuses or trips over it, and it can be deleted.
//!
//! The names are made here rather than with the `tempfile` crate because the files must be created with
//! the mode the final file will have (the umask applied, or the replaced file's bits: `tempfile` makes
//! them 0600), and because the registry for signals must see every one of them.
//!
//! # Committing together
//!
//! [`Outputs::commit_together`] stages every output created inside it (event file, `--save-frames` and
//! `--aps-dir` folders, `--summary-json`) and renames them all only after the whole run succeeded: a
//! failure anywhere (the summary JSON included) leaves none of them.

use crate::error::{Error, Result, ResultExt};
use std::fs::{File, Metadata, OpenOptions};
use std::hash::{BuildHasher, Hasher};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};

/// How a run treats its outputs: may an existing output be replaced, which files are its inputs (never
/// replaced), and whether its outputs are staged to be committed together. Cheap to clone; clones share
/// the staged outputs.
#[derive(Clone, Default)]
pub struct Outputs {
    overwrite: bool,
    inputs: Arc<Vec<FileId>>,
    staged: Option<Arc<Mutex<Vec<Staged>>>>,
}

impl std::fmt::Debug for Outputs {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Outputs")
            .field("overwrite", &self.overwrite)
            .field("inputs", &self.inputs.len())
            .field("staging", &self.staged.is_some())
            .finish()
    }
}

/// What a file output finds at its path, after following symbolic links.
pub(crate) enum Found {
    /// Nothing: a new file.
    Missing,
    /// A regular file with this metadata.
    Regular(Metadata),
    /// A folder with this metadata.
    Folder(Metadata),
    /// A FIFO, a character device or an inherited descriptor (`/dev/stdout`): written directly.
    Stream,
    /// Something that is never written (`"a block device"`).
    Other(&'static str),
}

/// An output path with its symbolic links followed.
pub(crate) struct Resolved {
    /// The path the data ends up under (the link's target for a link).
    pub path: PathBuf,
    /// What is there now.
    pub found: Found,
}

impl Outputs {
    /// Outputs committed as each finishes; `overwrite` allows replacing existing outputs (`--overwrite`).
    pub fn new(overwrite: bool) -> Outputs {
        Outputs {
            overwrite,
            ..Outputs::default()
        }
    }

    /// True when existing outputs may be replaced.
    pub fn overwrite(&self) -> bool {
        self.overwrite
    }

    /// These outputs, with `input` (a file the run reads) protected: an output that is the same file (by
    /// device and inode, so also through links) is refused, and so is replacing a folder that holds it.
    /// A path that does not exist is ignored.
    pub fn protect(mut self, input: &Path) -> Outputs {
        if let Some(id) = FileId::of(input) {
            Arc::make_mut(&mut self.inputs).push(id);
        }
        self
    }

    /// Runs `work` with every output it creates through the given [`Outputs`] staged, and commits them all
    /// when it succeeds (none when it fails). Inside another `commit_together` it joins the outer one,
    /// which commits.
    pub fn commit_together<T>(&self, work: impl FnOnce(&Outputs) -> Result<T>) -> Result<T> {
        if self.staged.is_some() {
            return work(self);
        }
        let txn = Outputs {
            staged: Some(Arc::default()),
            ..self.clone()
        };
        let value = work(&txn)?;
        txn.commit_staged()?;
        Ok(value)
    }

    /// Checks, before any work, that a file output may be written at `path`: the same checks as creating
    /// it, without creating anything.
    pub fn check_file(&self, path: &Path) -> Result<()> {
        self.plan_file(path).map(|_| ())
    }

    /// Where a file output goes and how it is committed, or why it is refused.
    pub(crate) fn plan_file(&self, shown: &Path) -> Result<(Resolved, Replace)> {
        let r = resolve(shown)?;
        let refuse = |why: String| Err(Error::io(shown, std::io::Error::other(why)));
        let replace = match &r.found {
            // With --overwrite, a file another run puts there meanwhile is replaced too: the last to finish wins.
            Found::Missing if self.overwrite => Replace::NewOrFile,
            Found::Missing => Replace::New,
            Found::Stream => Replace::Direct,
            Found::Folder(_) => return refuse("is a folder; give a file name".into()),
            Found::Other(what) => {
                return refuse(format!(
                    "is {what}; chromadvs writes only files, FIFOs and character devices"
                ))
            }
            Found::Regular(m) => {
                if self.is_input(m) {
                    return refuse(
                        "is an input of this run; refusing to write over it (choose another output name)".into(),
                    );
                }
                if !self.overwrite {
                    return refuse("exists; pass --overwrite to replace it".into());
                }
                if read_only(&r.path, m) {
                    return refuse("is read-only; not replaced (make it writable or choose another name)".into());
                }
                Replace::File(m.permissions())
            }
        };
        Ok((r, replace))
    }

    pub(crate) fn is_input(&self, m: &Metadata) -> bool {
        let id = FileId::from_metadata(m);
        self.inputs.iter().any(|i| Some(i) == id.as_ref())
    }

    pub(crate) fn inputs(&self) -> &[FileId] {
        &self.inputs
    }

    /// Commits `staged` now, or stages it when these outputs commit together.
    pub(crate) fn finish(&self, staged: Staged) -> Result<()> {
        match &self.staged {
            Some(list) => {
                lock(list).push(staged);
                Ok(())
            }
            None => {
                let _commit = lock(&COMMIT);
                crate::io::interrupt::check()?;
                let mut staged = staged;
                staged.commit_now()
            }
        }
    }

    fn commit_staged(&self) -> Result<()> {
        let Some(list) = &self.staged else {
            return Ok(());
        };
        let staged: Vec<Staged> = std::mem::take(&mut *lock(list));
        let _commit = lock(&COMMIT);
        crate::io::interrupt::check()?;
        for s in &staged {
            s.still_valid()?;
        }
        for mut s in staged {
            s.commit_now()?;
        }
        Ok(())
    }
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// True when `path` (a regular file) may not be written: no write permission bit at all, or (for users
/// other than root) no permission to open it for writing. Opening without truncation changes nothing.
fn read_only(path: &Path, m: &Metadata) -> bool {
    m.permissions().readonly()
        || matches!(
            OpenOptions::new().write(true).open(path),
            Err(e) if e.kind() == std::io::ErrorKind::PermissionDenied
        )
}

/// The identity of a file: device and inode on Unix, else its canonical path.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct FileId {
    #[cfg(unix)]
    dev_ino: (u64, u64),
    #[cfg(not(unix))]
    canonical: PathBuf,
}

impl FileId {
    fn of(path: &Path) -> Option<FileId> {
        #[cfg(unix)]
        {
            std::fs::metadata(path).ok().and_then(|m| FileId::from_metadata(&m))
        }
        #[cfg(not(unix))]
        {
            std::fs::canonicalize(path).ok().map(|canonical| FileId { canonical })
        }
    }

    #[allow(unused_variables)]
    fn from_metadata(m: &Metadata) -> Option<FileId> {
        #[cfg(unix)]
        {
            use std::os::unix::fs::MetadataExt;
            Some(FileId {
                dev_ino: (m.dev(), m.ino()),
            })
        }
        #[cfg(not(unix))]
        {
            None
        }
    }

    /// True when the file at `path` is this one.
    pub(crate) fn is(&self, path: &Path) -> bool {
        FileId::of(path).as_ref() == Some(self)
    }
}

/// True for paths that name an inherited descriptor (`/dev/stdout`, `/dev/fd/3`, `/proc/self/fd/1`):
/// they are written directly, whatever the descriptor is.
fn is_descriptor_path(p: &Path) -> bool {
    let s = p.to_string_lossy();
    s.starts_with("/dev/fd/")
        || s.starts_with("/proc/self/fd/")
        || s == "/dev/stdout"
        || s == "/dev/stderr"
        || (s.starts_with("/proc/") && s.contains("/fd/"))
}

/// Follows the symbolic links of `shown` (at most 40) to what it names.
pub(crate) fn resolve(shown: &Path) -> Result<Resolved> {
    let mut p = shown.to_path_buf();
    for _ in 0..40 {
        if is_descriptor_path(&p) {
            return Ok(Resolved {
                path: p,
                found: Found::Stream,
            });
        }
        let m = match std::fs::symlink_metadata(&p) {
            Ok(m) => m,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                return Ok(Resolved {
                    path: p,
                    found: Found::Missing,
                })
            }
            Err(e) => return Err(Error::io(shown, e)),
        };
        let t = m.file_type();
        if t.is_symlink() {
            let link = std::fs::read_link(&p).at(shown)?;
            p = if link.is_absolute() {
                link
            } else {
                parent_of(&p).join(link)
            };
            continue;
        }
        let found = if t.is_file() {
            Found::Regular(m)
        } else if t.is_dir() {
            Found::Folder(m)
        } else {
            special_kind(&m)
        };
        return Ok(Resolved { path: p, found });
    }
    Err(Error::io(
        shown,
        std::io::Error::other("too many levels of symbolic links"),
    ))
}

#[cfg(unix)]
fn special_kind(m: &Metadata) -> Found {
    use std::os::unix::fs::FileTypeExt;
    let t = m.file_type();
    if t.is_fifo() || t.is_char_device() {
        Found::Stream
    } else if t.is_block_device() {
        Found::Other("a block device")
    } else if t.is_socket() {
        Found::Other("a socket")
    } else {
        Found::Other("not a regular file")
    }
}

#[cfg(not(unix))]
fn special_kind(_: &Metadata) -> Found {
    Found::Other("not a regular file")
}

/// The folder holding `p` (`.` for a bare name).
pub(crate) fn parent_of(p: &Path) -> PathBuf {
    match p.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// How a staged output is put in place.
#[derive(Debug)]
pub(crate) enum Replace {
    /// Nothing was there: move in without replacing anything that appeared meanwhile.
    New,
    /// Nothing was there and replacing is allowed (`--overwrite`): move in, replacing a regular file that
    /// appeared meanwhile (another run's complete output), but nothing else.
    NewOrFile,
    /// A regular file is replaced by a rename; the new file gets these permissions.
    File(std::fs::Permissions),
    /// An empty folder is replaced by a rename.
    EmptyFolder(std::fs::Permissions),
    /// A folder of this output's own files: moved aside, the new one renamed in, the old one removed.
    Folder(std::fs::Permissions),
    /// Written directly (a FIFO or device): nothing to move.
    Direct,
    /// A scratch file: never committed, removed when dropped.
    Discard,
}

/// A temporary file or folder beside its target, registered for removal on a signal, removed when
/// dropped unless committed.
pub(crate) struct Staged {
    id: u64,
    /// The temporary path.
    pub temp: PathBuf,
    folder: bool,
    /// The output as the user named it (for messages).
    pub shown: PathBuf,
    /// Where it goes.
    pub target: PathBuf,
    replace: Replace,
    done: bool,
}

static COUNTER: AtomicU64 = AtomicU64::new(0);

/// Serialises commits with the removal of staged paths on a signal, so a signal never lands between the
/// renames of one commit.
static COMMIT: Mutex<()> = Mutex::new(());

/// Temporary paths not yet committed or removed: (id, path, is a folder).
static LIVE: Mutex<Vec<(u64, PathBuf, bool)>> = Mutex::new(Vec::new());

fn random_u64() -> u64 {
    let mut h = std::collections::hash_map::RandomState::new().build_hasher();
    h.write_u64(COUNTER.fetch_add(1, Ordering::Relaxed));
    h.write_u32(std::process::id());
    if let Ok(d) = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH) {
        h.write_u128(d.as_nanos());
    }
    h.finish()
}

/// `.NAME.<random>.TAG` in `target`'s folder (NAME cut to 120 bytes so the whole name fits file systems).
pub(crate) fn temp_path(target: &Path, tag: &str) -> PathBuf {
    let name = target
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut cut = name.len().min(120);
    while !name.is_char_boundary(cut) {
        cut -= 1;
    }
    parent_of(target).join(format!(".{}.{:016x}.{tag}", &name[..cut], random_u64()))
}

/// Removes every registered temporary file and folder (on a signal, just before the process exits);
/// waits for a commit in progress to end first.
pub fn remove_all_staged() {
    let _commit = lock(&COMMIT);
    let live = std::mem::take(&mut *lock(&LIVE));
    for (_, path, folder) in live {
        let _ = if folder {
            std::fs::remove_dir_all(&path)
        } else {
            std::fs::remove_file(&path)
        };
    }
}

impl Staged {
    /// Creates a temporary file beside `target` (exclusively, with `mode` on Unix) and opens it for
    /// writing (and reading, for scratch files read back).
    pub(crate) fn new_file(shown: &Path, target: &Path, replace: Replace, read: bool) -> Result<(Staged, File)> {
        let mode = match &replace {
            Replace::File(p) => permission_bits(p),
            _ => 0o666,
        };
        for _ in 0..64 {
            let temp = temp_path(
                target,
                if matches!(replace, Replace::Discard) {
                    "spool"
                } else {
                    "partial"
                },
            );
            let mut o = OpenOptions::new();
            o.write(true).read(read).create_new(true);
            #[cfg(unix)]
            {
                use std::os::unix::fs::OpenOptionsExt;
                o.mode(mode);
            }
            #[cfg(not(unix))]
            let _ = mode;
            match o.open(&temp) {
                Ok(f) => return Ok((Staged::register(temp, false, shown, target, replace), f)),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
                Err(e) => return Err(Error::io(shown, e)),
            }
        }
        Err(Error::io(
            shown,
            std::io::Error::other("cannot make a unique temporary name"),
        ))
    }

    /// Creates a temporary folder beside `target`.
    pub(crate) fn new_folder(shown: &Path, target: &Path, replace: Replace) -> Result<Staged> {
        for _ in 0..64 {
            let temp = temp_path(target, "partial");
            match std::fs::create_dir(&temp) {
                Ok(()) => return Ok(Staged::register(temp, true, shown, target, replace)),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
                Err(e) => return Err(Error::io(shown, e)),
            }
        }
        Err(Error::io(
            shown,
            std::io::Error::other("cannot make a unique temporary name"),
        ))
    }

    fn register(temp: PathBuf, folder: bool, shown: &Path, target: &Path, replace: Replace) -> Staged {
        let id = COUNTER.fetch_add(1, Ordering::Relaxed);
        lock(&LIVE).push((id, temp.clone(), folder));
        Staged {
            id,
            temp,
            folder,
            shown: shown.to_path_buf(),
            target: target.to_path_buf(),
            replace,
            done: false,
        }
    }

    /// How it will be put in place.
    pub(crate) fn replace_ref(&self) -> &Replace {
        &self.replace
    }

    fn unregister(&self) {
        lock(&LIVE).retain(|(id, _, _)| *id != self.id);
    }

    fn appeared(&self) -> Error {
        let why = if matches!(self.replace, Replace::NewOrFile) {
            "appeared while this run was writing it and is not a regular file; it was not replaced"
        } else {
            "appeared while this run was writing it (another run?); it was not replaced: pass --overwrite to \
             replace it"
        };
        Error::io(&self.shown, std::io::Error::other(why))
    }

    /// Checks, just before committing, that the target is still what it was when the output was created.
    fn still_valid(&self) -> Result<()> {
        match &self.replace {
            Replace::New if std::fs::symlink_metadata(&self.target).is_ok() && !self.folder => Err(self.appeared()),
            _ => Ok(()),
        }
    }

    /// Puts the temporary path in place.
    pub(crate) fn commit_now(&mut self) -> Result<()> {
        let io = |e| Error::io(&self.shown, e);
        match &self.replace {
            Replace::Discard | Replace::Direct => {}
            Replace::New if !self.folder => match std::fs::hard_link(&self.temp, &self.target) {
                // A link fails where the name exists, so nothing that appeared meanwhile is replaced.
                Ok(()) => {
                    let _ = std::fs::remove_file(&self.temp);
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => return Err(self.appeared()),
                Err(_) => {
                    // File systems without hard links: check, then rename.
                    if std::fs::symlink_metadata(&self.target).is_ok() {
                        return Err(self.appeared());
                    }
                    std::fs::rename(&self.temp, &self.target).map_err(io)?;
                }
            },
            Replace::New => {
                // rename(2) replaces at most an empty folder, so a folder that appeared with content is kept.
                if let Err(e) = std::fs::rename(&self.temp, &self.target) {
                    return Err(if std::fs::symlink_metadata(&self.target).is_ok() {
                        self.appeared()
                    } else {
                        io(e)
                    });
                }
            }
            Replace::File(_) => std::fs::rename(&self.temp, &self.target).map_err(io)?,
            Replace::NewOrFile => match std::fs::symlink_metadata(&self.target) {
                Ok(m) if !m.is_file() => return Err(self.appeared()),
                _ => std::fs::rename(&self.temp, &self.target).map_err(io)?,
            },
            Replace::EmptyFolder(perms) => {
                let _ = std::fs::set_permissions(&self.temp, perms.clone());
                std::fs::rename(&self.temp, &self.target).map_err(|_| self.appeared())?;
            }
            Replace::Folder(perms) => {
                let _ = std::fs::set_permissions(&self.temp, perms.clone());
                let old = temp_path(&self.target, "old");
                std::fs::rename(&self.target, &old).map_err(io)?;
                if let Err(e) = std::fs::rename(&self.temp, &self.target) {
                    let _ = std::fs::rename(&old, &self.target);
                    return Err(io(e));
                }
                // The old folder held only this output's files (checked when the output was created).
                let _ = std::fs::remove_dir_all(&old);
            }
        }
        self.done = true;
        self.unregister();
        Ok(())
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        if !self.done {
            let _ = if self.folder {
                std::fs::remove_dir_all(&self.temp)
            } else {
                std::fs::remove_file(&self.temp)
            };
            self.unregister();
        }
    }
}

#[cfg(unix)]
fn permission_bits(p: &std::fs::Permissions) -> u32 {
    use std::os::unix::fs::PermissionsExt;
    p.mode() & 0o7777
}

#[cfg(not(unix))]
fn permission_bits(_: &std::fs::Permissions) -> u32 {
    0o666
}

/// A file output whose bytes another party writes by path (e.g. the `ffmpeg` program): a temporary file
/// beside the target, committed with [`StagedFile::commit`].
pub struct StagedFile {
    staged: Staged,
    outputs: Outputs,
}

impl StagedFile {
    /// Checks `path` (see the module docs) and creates its temporary file (empty). A FIFO or device at
    /// `path` is refused: the writer needs a file it can name.
    pub fn create(path: &Path, outputs: &Outputs) -> Result<StagedFile> {
        let (r, replace) = outputs.plan_file(path)?;
        if matches!(replace, Replace::Direct) {
            return Err(Error::io(
                path,
                std::io::Error::other("is a FIFO or device; this output needs a regular file"),
            ));
        }
        let (staged, _file) = Staged::new_file(path, &r.path, replace, false)?;
        Ok(StagedFile {
            staged,
            outputs: outputs.clone(),
        })
    }

    /// The temporary path to write.
    pub fn temp_path(&self) -> &Path {
        &self.staged.temp
    }

    /// Puts the file in place (or stages it, when the run commits its outputs together).
    pub fn commit(self) -> Result<()> {
        if let Replace::File(perms) = &self.staged.replace {
            let _ = std::fs::set_permissions(&self.staged.temp, perms.clone());
        }
        self.outputs.finish(self.staged)
    }
}

/// A scratch file beside an output (e.g. the event spool of an `.npz`): created exclusively, removed when
/// dropped and on a signal.
pub struct ScratchFile {
    /// The open file, for reading and writing.
    pub file: File,
    staged: Staged,
}

impl ScratchFile {
    /// Creates a scratch file in the folder of the output `beside` (following a link to its target).
    pub fn create(beside: &Path) -> Result<ScratchFile> {
        let target = match resolve(beside)? {
            Resolved {
                found: Found::Stream, ..
            } => std::env::temp_dir().join("chromadvs"),
            r => r.path,
        };
        let (staged, file) = Staged::new_file(beside, &target, Replace::Discard, true)?;
        Ok(ScratchFile { file, staged })
    }

    /// Its path (for messages).
    pub fn path(&self) -> &Path {
        &self.staged.temp
    }
}

/// Writes `bytes` to a new file at `path` (inside a temporary folder being built): created exclusively,
/// never following a link.
pub fn write_new(path: &Path, bytes: &[u8]) -> Result<()> {
    use std::io::Write;
    let mut f = OpenOptions::new().write(true).create_new(true).open(path).at(path)?;
    f.write_all(bytes).at(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn temporary_names_are_unique_hidden_and_beside_the_target() {
        let a = temp_path(Path::new("d/out.txt"), "partial");
        let b = temp_path(Path::new("d/out.txt"), "partial");
        assert_ne!(a, b);
        assert_eq!(a.parent(), Some(Path::new("d")));
        let name = a.file_name().unwrap().to_string_lossy().into_owned();
        assert!(name.starts_with(".out.txt.") && name.ends_with(".partial"), "{name}");
        let long = "é".repeat(200);
        let c = temp_path(Path::new(&long), "partial");
        assert!(c.file_name().unwrap().len() < 160);
        assert_eq!(temp_path(Path::new("x"), "old").parent(), Some(Path::new(".")));
    }

    #[test]
    fn the_transaction_commits_all_or_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (dir.path().join("a.txt"), dir.path().join("b.txt"));
        let outputs = Outputs::new(false);
        let r: Result<()> = outputs.commit_together(|o| {
            super::super::atomic::write_atomic(&a, b"a", o)?;
            assert!(!a.exists(), "staged, not yet committed");
            Err(Error::param("x", "fails after the first output"))
        });
        assert!(r.is_err());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0, "nothing left");
        outputs
            .commit_together(|o| {
                super::super::atomic::write_atomic(&a, b"a", o)?;
                super::super::atomic::write_atomic(&b, b"b", o)
            })
            .unwrap();
        assert_eq!(std::fs::read(&a).unwrap(), b"a");
        assert_eq!(std::fs::read(&b).unwrap(), b"b");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 2);
    }
}
