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

/// `s2a ARGS` (a `serve` command) started with `env` set, its stdout read up to the address it
/// prints: the process and `HOST:PORT`.
#[allow(dead_code)] // the serve tests' (cli, official); kill.rs shares the module
pub fn spawn_serve(args: &[&str], env: &[(&str, &str)]) -> (std::process::Child, String) {
    use std::io::BufRead;
    let mut server = command(args)
        .envs(env.iter().copied())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("start s2a serve");
    let mut line = String::new();
    std::io::BufReader::new(server.stdout.take().expect("piped stdout"))
        .read_line(&mut line)
        .expect("the address line");
    let addr = line
        .split("http://")
        .nth(1)
        .and_then(|s| s.split('/').next())
        .unwrap_or_else(|| panic!("no address in {line:?}"))
        .to_string();
    (server, addr)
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

/// A 24-dim text-embedding table for `--text-embeddings` at `dir/NAME.npy`, with `NAME.txt`
/// beside it naming its rows `texts` (one per line; "" is the empty prompt).
#[allow(dead_code)] // the cli and official tests'; kill.rs shares the module
pub fn text_table(dir: &Path, name: &str, texts: &[&str]) -> PathBuf {
    let table = dir.join(format!("{name}.npy"));
    let n = texts.len();
    let rows: Vec<f32> = (0..n * 24).map(|i| 0.2 * (0.37 * i as f32).sin()).collect();
    motion::io::write_npy(&table, &[n, 24], &rows).unwrap();
    let list: String = texts.iter().map(|t| format!("{t}\n")).collect();
    std::fs::write(table.with_extension("txt"), list).unwrap();
    table
}
