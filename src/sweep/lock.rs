//! One writer per run directory, by advisory file locks (flock on Unix, LockFileEx on Windows,
//! through std's `File::try_lock`). The kernel drops a lock when its process exits, however it
//! exits, so a lock left by a killed sweep never blocks `--resume`; the lock files themselves
//! stay and mean nothing without a holder.
//!
//! - an unsharded sweep and `merge` hold `DIR/.lock` exclusively;
//! - shard i/N holds `DIR/.lock` shared (shards of one sweep run side by side, an unsharded
//!   sweep or a merge cannot start beside them) and `DIR/shards/shard-i-of-N.lock` exclusively
//!   (the same shard cannot run twice at once).
//!
//! On network file systems flock is as good as the file system's lock support (NFSv4 and
//! Lustre with `flock` mounts support it).

use crate::error::{Error, Result};
use std::fs::{File, OpenOptions, TryLockError};
use std::path::{Path, PathBuf};

/// Held locks; dropping it releases them.
#[derive(Debug)]
pub struct DirLock {
    _files: Vec<File>,
}

fn open(path: &Path) -> Result<File> {
    OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(path)
        .map_err(|e| Error::write(path, e))
}

fn refused(dir: &Path, path: &Path) -> Error {
    Error::input(format!(
        "'{}' is in use by another pdesync sweep or merge (it holds {}); wait for it to finish, or choose another --out",
        dir.display(),
        path.display()
    ))
}

fn try_lock(dir: &Path, path: &Path, shared: bool) -> Result<File> {
    let f = open(path)?;
    let got = if shared {
        f.try_lock_shared()
    } else {
        f.try_lock()
    };
    match got {
        Ok(()) => Ok(f),
        Err(TryLockError::WouldBlock) => Err(refused(dir, path)),
        Err(TryLockError::Error(e)) => Err(Error::lock(path, e)),
    }
}

pub fn dir_lock_path(dir: &Path) -> PathBuf {
    dir.join(".lock")
}

pub fn shard_lock_path(dir: &Path, index: u64, count: u64) -> PathBuf {
    dir.join("shards")
        .join(format!("shard-{index:05}-of-{count:05}.lock"))
}

/// The whole directory, for an unsharded sweep or a merge.
pub fn exclusive(dir: &Path) -> Result<DirLock> {
    let f = try_lock(dir, &dir_lock_path(dir), false)?;
    Ok(DirLock { _files: vec![f] })
}

/// One shard of the directory (the `shards` folder must exist).
pub fn shard(dir: &Path, index: u64, count: u64) -> Result<DirLock> {
    let whole = try_lock(dir, &dir_lock_path(dir), true)?;
    let mine = try_lock(dir, &shard_lock_path(dir, index, count), false)?;
    Ok(DirLock {
        _files: vec![whole, mine],
    })
}
