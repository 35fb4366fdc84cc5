//! Helpers of the end-to-end tests: the `s2a` binary run from the repository root, and a
//! prepared procedural dataset.

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The repository root.
pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// `s2a ARGS`, set to run in the repository root (where `configs/` and `models/` are).
pub fn command<S: AsRef<OsStr>>(args: &[S]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_s2a"));
    c.args(args).current_dir(repo());
    c
}

/// Runs `s2a ARGS` in the repository root to the end.
pub fn s2a<S: AsRef<OsStr>>(args: &[S]) -> Output {
    command(args).output().expect("run s2a")
}

/// Fails the test with the command's stderr unless it succeeded.
pub fn assert_ok(out: &Output) {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A procedural dataset of `clips` clips drawn with `seed`, prepared with mirrored copies,
/// in `dir/mini`.
pub fn mirrored_dataset(dir: &Path, clips: &str, seed: &str) -> PathBuf {
    let root = dir.join("mini");
    let root_s = root.to_str().unwrap();
    assert_ok(&s2a(&[
        "synth", "--out", root_s, "--clips", clips, "--seed", seed,
    ]));
    assert_ok(&s2a(&["prepare", root_s, "--mirror"]));
    root
}
