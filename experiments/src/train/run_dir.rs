//! A run directory and its files.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use crate::train::run_lock::RunLock;

/// A run directory: `config.toml`, `train.log`, `metrics.csv`, `validation.csv`, `loss.png`
/// and `checkpoint/` (`model.bpk`, `optim.bpk`, `state.json`), locked against other processes
/// while any copy of this value lives.
#[derive(Debug, Clone)]
pub struct RunDir {
    /// The directory.
    pub path: PathBuf,
    _lock: std::sync::Arc<RunLock>,
}

impl RunDir {
    /// Creates `path` if needed and takes its [`RunLock`].
    pub fn create(path: &Path) -> Result<Self> {
        std::fs::create_dir_all(path)
            .with_context(|| format!("{}: cannot create the run directory", path.display()))?;
        Ok(Self {
            path: path.to_path_buf(),
            _lock: std::sync::Arc::new(RunLock::acquire(path)?),
        })
    }

    /// The checkpoint folder.
    pub fn checkpoint(&self) -> PathBuf {
        self.path.join("checkpoint")
    }

    /// The checkpoint before the last one, kept so that a torn or corrupt last checkpoint
    /// costs one interval and not the run.
    pub fn previous_checkpoint(&self) -> PathBuf {
        self.path.join("checkpoint.old")
    }

    /// The checkpointed model weights.
    pub fn model_file(&self) -> PathBuf {
        crate::shared::artifacts::model_file(&self.path)
    }

    /// Appends a line to `train.log`.
    pub fn log(&self, line: &str) -> Result<()> {
        use std::io::Write;
        let path = self.path.join("train.log");
        let mut f = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .with_context(|| format!("{}: cannot open", path.display()))?;
        writeln!(f, "{line}").with_context(|| format!("{}: cannot write", path.display()))
    }
}
