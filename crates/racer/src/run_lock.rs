//! One process per run directory: `racer train` and `racer pipeline` hold an advisory lock
//! on `DIR/.racer.lock` while they write into DIR.
//!
//! The lock is `flock(2)` (std's `File::try_lock`), which the kernel drops when the holding
//! process dies, however it dies: a lock file left behind by a killed run is therefore stale
//! by construction, and the next run takes it over without asking. The file holds the
//! holder's PID and host only so that the error can say who holds it.

use anyhow::{bail, Context};
use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::Path;

/// The lock file's name inside a run directory.
pub const LOCK_FILE: &str = ".racer.lock";

/// A held run-directory lock; dropping it releases the lock.
#[derive(Debug)]
pub struct RunLock {
    file: File,
}

impl RunLock {
    /// Locks `dir` (created if missing) for this process, or says which process holds it.
    pub fn acquire(dir: &Path) -> anyhow::Result<RunLock> {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let path = dir.join(LOCK_FILE);
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .with_context(|| format!("opening the run lock {}", path.display()))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                let mut holder = String::new();
                let _ = file.read_to_string(&mut holder);
                let holder = holder.trim();
                let who = if holder.is_empty() {
                    "another process".to_string()
                } else {
                    format!("process {holder}")
                };
                bail!(
                    "run directory {} is in use by {who}: wait for it to finish or stop it, or choose \
                     another output directory",
                    dir.display()
                );
            }
            Err(std::fs::TryLockError::Error(e)) => {
                return Err(e).with_context(|| format!("locking {}", path.display()));
            }
        }
        // Ours now (a previous holder, if any, is dead): record who we are.
        let me = format!("{}\n", std::process::id());
        file.set_len(0)
            .and_then(|_| file.seek(SeekFrom::Start(0)))
            .and_then(|_| file.write_all(me.as_bytes()))
            .and_then(|_| file.flush())
            .with_context(|| format!("writing {}", path.display()))?;
        Ok(RunLock { file })
    }
}

/// The PID of the process that holds `dir`'s run lock now, if any: whether a run is
/// training there, asked without taking the lock (taking it, even for a moment, could make a
/// run that starts at that moment fail). Read from the kernel's lock table, `/proc/locks`,
/// so it is right for a holder in this very process too; `None` where that table does not
/// exist (not Linux) or the lock file does not.
pub fn holder(dir: &Path) -> Option<u32> {
    use std::os::unix::fs::MetadataExt;
    let meta = std::fs::metadata(dir.join(LOCK_FILE)).ok()?;
    let locks = std::fs::read_to_string("/proc/locks").ok()?;
    let (major, minor) = (libc::major(meta.dev()), libc::minor(meta.dev()));
    locks.lines().find_map(|line| {
        // `1: FLOCK  ADVISORY  WRITE 1234 fd:01:5678 0 EOF`; a blocked waiter's line reads
        // `1: -> FLOCK ...`, so the second field also drops waiters.
        let f: Vec<&str> = line.split_whitespace().collect();
        if f.get(1) != Some(&"FLOCK") {
            return None;
        }
        let pid: u32 = f.get(4)?.parse().ok()?;
        let mut id = f.get(5)?.split(':');
        let maj = u32::from_str_radix(id.next()?, 16).ok()?;
        let min = u32::from_str_radix(id.next()?, 16).ok()?;
        let ino: u64 = id.next()?.parse().ok()?;
        (maj == major && min == minor && ino == meta.ino()).then_some(pid)
    })
}

impl Drop for RunLock {
    fn drop(&mut self) {
        let _ = self.file.unlock();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_names_the_holder_and_a_stale_file_is_taken_over() {
        let dir = std::env::temp_dir().join(format!("racer-lock-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        // A lock file left by a killed process (no flock held): taken over.
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join(LOCK_FILE), "999999999\n").unwrap();
        let held = RunLock::acquire(&dir).expect("a stale lock file is taken over");
        assert_eq!(
            std::fs::read_to_string(dir.join(LOCK_FILE)).unwrap().trim(),
            std::process::id().to_string()
        );
        // flock locks belong to the open file description: a second acquire in the same
        // process conflicts just as another process would.
        let e = format!("{:#}", RunLock::acquire(&dir).unwrap_err());
        assert!(
            e.contains("is in use by process") && e.contains(&std::process::id().to_string()),
            "{e}"
        );
        assert_eq!(
            holder(&dir),
            Some(std::process::id()),
            "the kernel's lock table names us"
        );
        drop(held);
        assert_eq!(holder(&dir), None, "nobody holds it after the drop");
        assert!(RunLock::acquire(&dir).is_ok(), "released on drop");
        let _ = std::fs::remove_dir_all(dir);
    }
}
