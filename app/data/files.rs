//! The filesystem operations that datasets, checkpoints and reports are written with: atomic
//! replacement (temporary file, `fsync`, rename, `fsync` of the directory), an advisory
//! exclusive lock, and a fault injector that makes any one of these operations fail or "kill"
//! the process, so the tests can interrupt a save at every step in turn.
//!
//! Every operation here counts as one step for the injector; code that must survive a crash
//! writes only through these functions.

use std::cell::Cell;
use std::io::Write;
use std::path::{Path, PathBuf};

/// How an injected fault behaves.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FaultKind {
    /// The operation fails with "no space left on device"; the caller sees an error and may
    /// clean up as it would after a real full disk.
    NoSpace,
    /// The process dies at this operation: the caller sees an error, but every later
    /// operation fails too (nothing more reaches the disk, no clean-up runs), as after a kill.
    Kill,
    /// The process really dies here (`abort`): for tests that run the binary.
    Abort,
}

/// A fault planned at the `at`-th operation (0-based) counted from [`inject`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Fault {
    pub kind: FaultKind,
    pub at: u64,
}

thread_local! {
    static PLAN: Cell<Option<Fault>> = const { Cell::new(None) };
    static DONE: Cell<u64> = const { Cell::new(0) };
    static KILLED: Cell<bool> = const { Cell::new(false) };
}

/// Plans a fault for this thread (`None` clears it) and restarts the operation count.
pub fn inject(fault: Option<Fault>) {
    PLAN.set(fault);
    DONE.set(0);
    KILLED.set(false);
}

/// Operations run on this thread since [`inject`] (how many a save has, for the tests).
pub fn operations() -> u64 {
    DONE.get()
}

/// A fault plan from `PITLANE_FAULT` (`nospace:K`, `kill:K` or `abort:K`): how the tests
/// interrupt the real binary. Unset, nothing is injected.
pub fn inject_from_env() -> std::result::Result<(), String> {
    let Ok(text) = std::env::var("PITLANE_FAULT") else { return Ok(()) };
    let bad = || format!("PITLANE_FAULT={text:?}: expected nospace:K, kill:K or abort:K (K the operation to fail, from 0)");
    let (kind, at) = text.split_once(':').ok_or_else(bad)?;
    let kind = match kind {
        "nospace" => FaultKind::NoSpace,
        "kill" => FaultKind::Kill,
        "abort" => FaultKind::Abort,
        _ => return Err(bad()),
    };
    inject(Some(Fault { kind, at: at.parse().map_err(|_| bad())? }));
    Ok(())
}

/// Counts one operation on `path` and fails it if a fault is planned here.
fn step(path: &Path) -> std::io::Result<()> {
    if KILLED.get() {
        return Err(std::io::Error::other(format!("{}: the process was killed (injected)", path.display())));
    }
    let n = DONE.get();
    DONE.set(n + 1);
    match PLAN.get() {
        Some(Fault { kind, at }) if at == n => match kind {
            FaultKind::NoSpace => Err(std::io::Error::from_raw_os_error(libc::ENOSPC)),
            FaultKind::Kill => {
                KILLED.set(true);
                Err(std::io::Error::other(format!("{}: the process was killed (injected)", path.display())))
            }
            FaultKind::Abort => std::process::abort(),
        },
        _ => Ok(()),
    }
}

/// Whether an injected kill happened on this thread: code that cleans up after a failure
/// skips it then, as a dead process would.
pub fn killed() -> bool {
    KILLED.get()
}

/// An error with the path it happened on.
#[derive(Debug, thiserror::Error)]
#[error("{}: {error}{}", path.display(), advice(error))]
pub struct FileError {
    pub path: PathBuf,
    /// Not `source`: the message already says it, and a chain would say it twice.
    pub error: std::io::Error,
}

/// What a person can do about an I/O error.
fn advice(err: &std::io::Error) -> &'static str {
    match err.raw_os_error() {
        Some(libc::ENOSPC) => " (the disk is full: free some space and try again)",
        Some(libc::EDQUOT) => " (the disk quota is used up: free some space and try again)",
        Some(libc::EROFS) => " (the filesystem is read-only)",
        Some(libc::EACCES) | Some(libc::EPERM) => " (permission denied: check the folder's owner and permissions)",
        _ => "",
    }
}

pub type Result<T> = std::result::Result<T, FileError>;

fn at(path: &Path) -> impl FnOnce(std::io::Error) -> FileError + '_ {
    move |error| FileError { path: path.to_path_buf(), error }
}

/// The temporary name `path` is written under before it is renamed into place: hidden, and not
/// ending in `.parquet` or `.json`, so no reader (lerobot globs `data/*/*.parquet`) sees it.
pub fn temp_name(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp"))
}

/// Whether `name` is one of [`temp_name`]'s.
pub fn is_temp_name(name: &str) -> bool {
    name.starts_with('.') && name.ends_with(".tmp")
}

pub fn create_dir_all(dir: &Path) -> Result<()> {
    step(dir).map_err(at(dir))?;
    std::fs::create_dir_all(dir).map_err(at(dir))
}

/// Writes `bytes` to `path`'s temporary name and syncs it; the file is not yet visible.
pub fn write_temp(path: &Path, bytes: &[u8]) -> Result<PathBuf> {
    let dir = path.parent().unwrap_or(Path::new("."));
    create_dir_all(dir)?;
    let tmp = temp_name(path);
    step(&tmp).map_err(at(&tmp))?;
    let mut file = std::fs::File::create(&tmp).map_err(at(&tmp))?;
    step(&tmp).map_err(at(&tmp))?;
    file.write_all(bytes).map_err(at(&tmp))?;
    step(&tmp).map_err(at(&tmp))?;
    file.sync_all().map_err(at(&tmp))?;
    Ok(tmp)
}

/// Renames `from` to `to` (replacing it) and syncs the directory, so the rename survives a
/// power cut.
pub fn rename(from: &Path, to: &Path) -> Result<()> {
    step(to).map_err(at(to))?;
    std::fs::rename(from, to).map_err(at(to))?;
    sync_dir(to.parent().unwrap_or(Path::new(".")))
}

/// Renames `from` to `to`, refusing to replace a file that is already there.
pub fn rename_new(from: &Path, to: &Path) -> Result<()> {
    if to.exists() {
        return Err(FileError {
            path: to.to_path_buf(),
            error: std::io::Error::new(std::io::ErrorKind::AlreadyExists, "already exists; it is never written over"),
        });
    }
    rename(from, to)
}

/// `fsync` of a directory: makes the renames and removals in it durable.
pub fn sync_dir(dir: &Path) -> Result<()> {
    step(dir).map_err(at(dir))?;
    std::fs::File::open(dir).and_then(|d| d.sync_all()).map_err(at(dir))
}

/// Removes a file; one that is not there counts as removed.
pub fn remove_file(path: &Path) -> Result<()> {
    step(path).map_err(at(path))?;
    match std::fs::remove_file(path) {
        Err(err) if err.kind() != std::io::ErrorKind::NotFound => Err(at(path)(err)),
        _ => Ok(()),
    }
}

/// Writes `bytes` to `path` atomically: readers see the old file or the new one, never a part.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = write_temp(path, bytes)?;
    rename(&tmp, path)
}

/// An exclusive advisory lock (`flock`) on a file, released when dropped or when the process
/// dies, however it dies: a lock left by a killed process is never in the way.
#[derive(Debug)]
pub struct Lock {
    _file: std::fs::File,
}

/// Why a lock could not be taken.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    /// Another process holds it; `holder` is what it wrote into the lock file.
    #[error("{}: held by {holder}", path.display())]
    Held { path: PathBuf, holder: String },
    #[error(transparent)]
    File(#[from] FileError),
}

impl Lock {
    /// Takes the lock at `path` without waiting, and writes `holder` (who we are) into it for
    /// the error another process will see.
    pub fn try_take(path: &Path, holder: &str) -> std::result::Result<Lock, LockError> {
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(at(dir))?;
        }
        let mut file = std::fs::OpenOptions::new().read(true).write(true).create(true).truncate(false).open(path).map_err(at(path))?;
        // A child process this one starts shares the lock between its fork and its exec; give
        // such a moment a little time before calling the lock held.
        let mut tries = 0;
        let taken = loop {
            match file.try_lock() {
                Err(std::fs::TryLockError::WouldBlock) if tries < 25 => {
                    tries += 1;
                    std::thread::sleep(std::time::Duration::from_millis(20));
                }
                other => break other,
            }
        };
        match taken {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                let holder =
                    std::fs::read_to_string(path).ok().map(|t| t.trim().to_string()).filter(|t| !t.is_empty()).unwrap_or_else(|| "another process".into());
                return Err(LockError::Held { path: path.to_path_buf(), holder });
            }
            Err(std::fs::TryLockError::Error(err)) => return Err(at(path)(err).into()),
        }
        // Ours now: say who holds it (the file may still name a dead holder).
        let _ = file.set_len(0).and_then(|()| file.write_all(holder.as_bytes())).and_then(|()| file.sync_data());
        Ok(Lock { _file: file })
    }
}

/// Who this process is, for a lock file: `` `pitlane record --out d` (pid 1234, since 2026-12-16 02:31 UTC) ``.
pub fn holder_description() -> String {
    let mut command = std::env::args().map(|a| a.rsplit('/').next().unwrap_or_default().to_string()).next().unwrap_or_default();
    for arg in std::env::args().skip(1) {
        command.push(' ');
        command.push_str(&arg);
    }
    if command.chars().count() > 160 {
        command = command.chars().take(157).collect::<String>() + "…";
    }
    let since = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
    format!("`{command}` (pid {}, since {})", std::process::id(), utc(since))
}

/// Unix seconds as `YYYY-MM-DD HH:MM UTC` (the civil calendar from days, after Howard Hinnant).
fn utc(seconds: u64) -> String {
    let days = (seconds / 86_400) as i64;
    let (hour, minute) = ((seconds % 86_400) / 3600, (seconds % 3600) / 60);
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!("{year:04}-{month:02}-{day:02} {hour:02}:{minute:02} UTC")
}
