//! Exclusive use of a run directory by one process.

use std::path::Path;

use anyhow::{Context, Result};

/// The lock file of a run directory.
pub const LOCK: &str = "lock";

/// Exclusive use of a run directory by one process: an OS lock on `RUN/lock`, which holds the
/// holder's pid. The kernel releases the lock when the process ends, however it ends, so a lock
/// left by a killed process is free again and the file is simply taken over.
#[derive(Debug)]
pub struct RunLock {
    _file: std::fs::File,
}

impl RunLock {
    /// Takes the lock of `dir`, or fails naming the process that holds it.
    pub fn acquire(dir: &Path) -> Result<Self> {
        use std::io::Write;
        let path = dir.join(LOCK);
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .with_context(|| format!("{}: cannot open the run lock", path.display()))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                let holder = std::fs::read_to_string(&path).unwrap_or_default();
                anyhow::bail!(
                    "{}: the run directory is in use by process {} (lock {}); wait for it to \
                     finish or choose another --run",
                    dir.display(),
                    holder.trim(),
                    path.display()
                );
            }
            // a filesystem without locks (some network mounts) runs unguarded, with a warning
            Err(std::fs::TryLockError::Error(e)) if e.kind() == std::io::ErrorKind::Unsupported => {
                eprintln!(
                    "warning: {}: this filesystem cannot lock ({e}); nothing stops a second \
                     process on this run directory",
                    path.display()
                );
            }
            Err(std::fs::TryLockError::Error(e)) => {
                return Err(e).with_context(|| format!("{}: cannot lock", path.display()));
            }
        }
        file.set_len(0)
            .and_then(|()| writeln!(file, "{}", std::process::id()))
            .with_context(|| format!("{}: cannot write the holder's pid", path.display()))?;
        Ok(Self { _file: file })
    }
}
