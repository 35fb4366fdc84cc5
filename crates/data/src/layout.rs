//! The HumanML3D folder layout, relative to a dataset root.

use std::path::{Path, PathBuf};

/// Raw joint positions, `joints/<id>.npy`, `(T, 22, 3)`.
pub const JOINTS_DIR: &str = "joints";
/// Processed joint positions, `new_joints/<id>.npy`, `(T−1, 22, 3)` = `recover_from_ric(features)`.
pub const NEW_JOINTS_DIR: &str = "new_joints";
/// Features, `new_joint_vecs/<id>.npy`, `(T−1, 263)`.
pub const NEW_JOINT_VECS_DIR: &str = "new_joint_vecs";
/// Captions, `texts/<id>.txt`, one `caption#tokens#start#end` per line.
pub const TEXTS_DIR: &str = "texts";
/// Split files holding one clip id per line.
pub const SPLIT_FILES: [&str; 5] = [
    "train.txt",
    "val.txt",
    "test.txt",
    "train_val.txt",
    "all.txt",
];
/// Feature mean, `(263,)` float32.
pub const MEAN_FILE: &str = "Mean.npy";
/// Group-averaged feature standard deviation, `(263,)` float32.
pub const STD_FILE: &str = "Std.npy";
/// Per-clip outcome of `prepare`, CSV.
pub const REPORT_FILE: &str = "prepare_report.csv";
/// Prefix of left/right mirrored clips.
pub const MIRROR_PREFIX: &str = "M";

/// Paths of one dataset root.
#[derive(Debug, Clone)]
pub struct Layout {
    /// The dataset root.
    pub root: PathBuf,
}

impl Layout {
    /// The layout under `root`.
    pub fn new(root: impl Into<PathBuf>) -> Self {
        Self { root: root.into() }
    }

    /// `root/<dir>`.
    pub fn dir(&self, dir: &str) -> PathBuf {
        self.root.join(dir)
    }

    /// `root/<dir>/<id>.<ext>`.
    pub fn file(&self, dir: &str, id: &str, ext: &str) -> PathBuf {
        self.root.join(dir).join(format!("{id}.{ext}"))
    }

    /// `root/<name>`.
    pub fn path(&self, name: &str) -> PathBuf {
        self.root.join(name)
    }
}

/// Clip ids (file stems) of the `*.npy` files in `dir`, sorted.
pub fn npy_ids(dir: &Path) -> std::io::Result<Vec<String>> {
    let mut ids: Vec<String> = std::fs::read_dir(dir)?
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "npy") && p.is_file())
        .filter_map(|p| p.file_stem().map(|s| s.to_string_lossy().into_owned()))
        .collect();
    ids.sort();
    Ok(ids)
}
