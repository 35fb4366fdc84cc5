//! Training under SIGKILL: each stage on `configs/micro.toml` is killed at seeded random moments
//! and resumed with `--resume` until it finishes; its checkpoint, `metrics.csv` and
//! `validation.csv` must equal an uninterrupted run's byte for byte. `S2A_KILLS=N` sets the
//! kill points per stage (default 4; `S2A_KILLS=10` is the longer variant). Every stage
//! is also aborted at its first validation pass, and fed a NaN loss and NaN weights. Crashes and full disks placed exactly
//! (`S2A_CRASH_AT`, `S2A_DISK_FULL_AT`) inside a checkpoint write and between its two renames
//! resume to the same bytes too, and so does a run on a real tmpfs that fills up; a read-only
//! one is refused with the path, its checkpoint untouched.

mod common;

use std::path::Path;
use std::process::Stdio;
use std::time::Instant;

use common::{assert_ok, command, mirrored_dataset, repo, s2a};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// `stage` (the command and its flags) on the run `dir`, resumed or not.
fn on_run(stage: &[String], dir: &Path, resume: bool) -> Vec<String> {
    let mut a = stage.to_vec();
    a.extend(["--run".to_string(), dir.to_str().unwrap().to_string()]);
    if resume {
        a.push("--resume".into());
    }
    a
}

/// `s2a NAME --config micro.toml --data ROOT`, then `extra`.
fn micro_stage(name: &str, root: &Path, extra: &[(&str, &Path)]) -> Vec<String> {
    let config = repo().join("configs/micro.toml");
    let mut a: Vec<String> = [name, "--config", config.to_str().unwrap(), "--data"]
        .map(String::from)
        .to_vec();
    a.push(root.to_str().unwrap().into());
    for (flag, dir) in extra {
        a.extend([flag.to_string(), dir.to_str().unwrap().to_string()]);
    }
    a
}

/// The files an uninterrupted run and a killed-and-resumed one must share.
fn outcome(run: &Path) -> Vec<(String, Vec<u8>)> {
    [
        "checkpoint/model.bpk",
        "checkpoint/optim.bpk",
        "checkpoint/state.json",
    ]
    .into_iter()
    .chain(["metrics.csv", "validation.csv"])
    .map(|f| {
        (
            f.to_string(),
            std::fs::read(run.join(f)).unwrap_or_default(),
        )
    })
    .collect()
}

/// Runs `stage` into `run` uninterrupted, then into `killed` under `kills` seeded SIGKILLs
/// (each resuming the last), then to the end; compares the two.
fn killed_equals_uninterrupted(
    stage: &[String],
    run: &Path,
    killed: &Path,
    kills: usize,
    seed: u64,
) {
    let start = Instant::now();
    assert_ok(&s2a(&on_run(stage, run, false)));
    let whole = start.elapsed();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut landed = 0;
    for k in 0..kills {
        // the first kill in the first half of the uninterrupted time, so that it lands even
        // where this machine runs the killed copy up to twice as fast (a later kill may come
        // after the end: the run is then done)
        let last = if k == 0 { 0.5 } else { 1.0 };
        let at = whole.mul_f64(rng.random_range(0.05..last));
        let mut child = command(&on_run(stage, killed, k > 0))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(at);
        if child.try_wait().unwrap().is_none() {
            landed += 1;
        }
        child.kill().ok(); // SIGKILL
        child.wait().unwrap();
    }
    assert_ok(&s2a(&on_run(stage, killed, true)));
    for ((name, want), (_, got)) in outcome(run).into_iter().zip(outcome(killed)) {
        assert!(
            !want.is_empty(),
            "{name} missing from the uninterrupted run"
        );
        assert!(
            want == got,
            "{}: {name} differs after {landed} kills",
            stage[0]
        );
    }
    assert!(
        landed > 0,
        "{}: no kill landed before the run ended",
        stage[0]
    );
}

#[test]
fn every_stage_killed_at_random_moments_or_in_validation_resumes_to_the_same_bytes() {
    let kills: usize = std::env::var("S2A_KILLS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(4);
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let root = mirrored_dataset(d, "40", "2");
    let (vae, mld, control) = (d.join("vae"), d.join("mld"), d.join("control"));
    let (align, tmr) = (d.join("align"), d.join("tmr"));
    let runs = [
        (micro_stage("train-vae", &root, &[]), vae.clone()),
        (
            micro_stage("train-mld", &root, &[("--vae", &vae)]),
            mld.clone(),
        ),
        (
            micro_stage("train-evaluator", &root, &[]),
            d.join("evaluator"),
        ),
        (
            micro_stage("train-control", &root, &[("--mld", &mld)]),
            control.clone(),
        ),
        (
            micro_stage("train-align", &root, &[("--control", &control)]),
            align.clone(),
        ),
        (
            micro_stage("train-lift", &root, &[("--control", &control)]),
            d.join("lift"),
        ),
        (micro_stage("train-tmr", &root, &[]), tmr.clone()),
        (
            micro_stage(
                "train-retrieval",
                &root,
                &[("--tmr", &tmr), ("--align", &align)],
            ),
            d.join("retrieval"),
        ),
    ];
    for (k, (stage, run)) in runs.iter().enumerate() {
        let killed = d.join(format!("killed-{k}"));
        killed_equals_uninterrupted(stage, run, &killed, kills, k as u64);
        crashed_in_validation_equals_uninterrupted(stage, run, &d.join(format!("crashed-{k}")));
        nan_stops_before_the_step(stage, run, &d.join(format!("nan-{k}")));
    }
}

/// The `[train_*]` section micro.toml gives the stage `name` (`train-vae`, …).
fn micro_training(name: &str) -> experiments::shared::config::TrainConfig {
    let c = experiments::shared::config::ExperimentConfig::read(&repo().join("configs/micro.toml"))
        .unwrap();
    match name {
        "train-vae" => c.train_vae,
        "train-mld" => c.train_mld,
        "train-control" => c.train_control,
        "train-align" => c.train_align,
        "train-evaluator" => c.train_evaluator,
        "train-lift" => c.train_lift,
        "train-tmr" => c.train_tmr,
        "train-retrieval" => c.train_retrieval,
        other => panic!("no training section for {other}"),
    }
}

/// A NaN in the loss, then in the weights, at the step after `stage`'s first checkpoint
/// stops the run before its optimiser step, naming the step and keeping that checkpoint; the
/// run resumed from it reaches the uninterrupted `run`'s bytes.
fn nan_stops_before_the_step(stage: &[String], run: &Path, dir: &Path) {
    let first = micro_training(&stage[0]).checkpoint_every;
    for what in ["loss", "weights"] {
        let nan = dir.join(what);
        let failed = command(&on_run(stage, &nan, false))
            .env("S2A_NAN_AT", format!("{what}:{}", first + 1))
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&failed.stderr);
        assert!(
            !failed.status.success(),
            "{}: a NaN {what} trained on",
            stage[0]
        );
        assert!(
            stderr.contains("NaN") && stderr.contains(&format!("step {}", first + 1)),
            "{}: {stderr}",
            stage[0]
        );
        let state = std::fs::read_to_string(nan.join("checkpoint/state.json")).unwrap();
        assert!(
            state.contains(&format!("\"step\": {first}")),
            "{}: {state}",
            stage[0]
        );
    }
    assert_ok(&s2a(&on_run(stage, &dir.join("loss"), true)));
    for ((name, want), (_, got)) in outcome(run).into_iter().zip(outcome(&dir.join("loss"))) {
        assert!(want == got, "{}: {name} differs after a NaN", stage[0]);
    }
}

/// Runs `stage` into `crashed` with an abort at its first validation pass, then resumes it;
/// its outcome must equal the uninterrupted `run`'s.
fn crashed_in_validation_equals_uninterrupted(stage: &[String], run: &Path, crashed: &Path) {
    let failed = command(&on_run(stage, crashed, false))
        .env("S2A_CRASH_AT", "validation:1")
        .output()
        .unwrap();
    assert!(!failed.status.success(), "{}: did not abort", stage[0]);
    assert_ok(&s2a(&on_run(stage, crashed, true)));
    for ((name, want), (_, got)) in outcome(run).into_iter().zip(outcome(crashed)) {
        assert!(
            want == got,
            "{}: {name} differs after a crash in validation",
            stage[0]
        );
    }
}

#[test]
fn crashes_and_full_disks_inside_a_checkpoint_write_resume_to_the_same_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let vae = micro_stage("train-vae", &mirrored_dataset(d, "40", "2"), &[]);
    let whole = d.join("whole");
    assert_ok(&s2a(&on_run(&vae, &whole, false)));
    // micro's VAE writes checkpoints at steps 100 and 200; a full disk stops the run with an
    // error naming the file, and once there is room again it resumes like a crash does
    for (fault, message) in [
        ("S2A_CRASH_AT", None),
        ("S2A_DISK_FULL_AT", Some("no space left")),
    ] {
        for (point, file) in [
            ("checkpoint-write", "optim.bpk"),
            ("between-renames", "checkpoint"),
        ] {
            for n in 1..=2 {
                let run = d.join(format!("{fault}-{point}-{n}"));
                let failed = command(&on_run(&vae, &run, false))
                    .env(fault, format!("{point}:{n}"))
                    .output()
                    .unwrap();
                assert!(!failed.status.success(), "{fault}={point}:{n} did not fail");
                if let Some(message) = message {
                    let stderr = String::from_utf8_lossy(&failed.stderr);
                    assert!(
                        stderr.contains(message) && stderr.contains(file),
                        "{stderr}"
                    );
                }
                assert_ok(&s2a(&on_run(&vae, &run, true)));
                for ((name, want), (_, got)) in outcome(&whole).into_iter().zip(outcome(&run)) {
                    assert!(want == got, "{fault}={point}:{n}: {name} differs");
                }
            }
        }
    }
}

/// A tmpfs mounted on a fresh folder for the test's life, unmounted on drop; `None` where this
/// process cannot mount (not root, or no mount namespace to change).
struct Tmpfs {
    path: std::path::PathBuf,
}

impl Tmpfs {
    fn mount(path: &Path, bytes: u64) -> Option<Self> {
        std::fs::create_dir_all(path).ok()?;
        let ok = std::process::Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={bytes}")])
            .arg("tmpfs")
            .arg(path)
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        ok.then(|| Self {
            path: path.to_path_buf(),
        })
    }

    /// Remounts with `options` (`size=…`, `ro`).
    fn remount(&self, options: &str) {
        let status = std::process::Command::new("mount")
            .args(["-o", &format!("remount,{options}")])
            .arg(&self.path)
            .status()
            .unwrap();
        assert!(status.success(), "remount {options}");
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = std::process::Command::new("umount")
            .arg(&self.path)
            .status();
    }
}

/// Bytes of every file under `dir`.
fn bytes_under(dir: &Path) -> u64 {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .map(|p| match p.is_dir() {
            true => bytes_under(&p),
            false => std::fs::metadata(&p).unwrap().len(),
        })
        .sum()
}

#[test]
fn a_full_or_read_only_filesystem_fails_cleanly_and_keeps_the_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let vae = micro_stage("train-vae", &mirrored_dataset(d, "40", "2"), &[]);
    let whole = d.join("whole");
    assert_ok(&s2a(&on_run(&vae, &whole, false)));
    // room for the run's files and half a checkpoint more: the first checkpoint fits, the
    // second (written beside the first) does not
    let checkpoint = bytes_under(&whole.join("checkpoint"));
    let one = bytes_under(&whole) - bytes_under(&whole.join("checkpoint.old"));
    let size = (one + checkpoint / 2).div_ceil(4096) * 4096 + 16 * 4096;
    eprintln!("checkpoint {checkpoint} bytes, a run with one {one}: a tmpfs of {size}");
    let Some(fs) = Tmpfs::mount(&d.join("small"), size) else {
        // CI (.ci/run) sets S2A_NO_SKIP: there a test that cannot run fails
        let why = "this process cannot mount a tmpfs (needs root)";
        assert!(
            std::env::var_os("S2A_NO_SKIP").is_none(),
            "S2A_NO_SKIP: {why}"
        );
        eprintln!("skipped: {why}");
        return;
    };
    let run = fs.path.join("run");
    let failed = s2a(&on_run(&vae, &run, false));
    assert!(!failed.status.success(), "a full disk did not stop the run");
    let stderr = String::from_utf8_lossy(&failed.stderr);
    assert!(
        stderr.contains("No space left") && stderr.contains(run.to_str().unwrap()),
        "{stderr}"
    );
    assert!(!run.join("checkpoint.tmp").exists(), "a partial checkpoint");
    let kept = std::fs::read(run.join("checkpoint/state.json")).unwrap();
    assert!(String::from_utf8_lossy(&kept).contains("\"step\": 100"));
    // read-only: refused with the path, the checkpoint untouched
    fs.remount("ro");
    let refused = s2a(&on_run(&vae, &run, true));
    assert!(!refused.status.success());
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(
        stderr.contains("Read-only") && stderr.contains(run.to_str().unwrap()),
        "{stderr}"
    );
    assert_eq!(
        std::fs::read(run.join("checkpoint/state.json")).unwrap(),
        kept
    );
    // room again: the resumed run reaches the uninterrupted one's bytes
    fs.remount("rw,size=64m");
    assert_ok(&s2a(&on_run(&vae, &run, true)));
    for ((name, want), (_, got)) in outcome(&whole).into_iter().zip(outcome(&run)) {
        assert!(want == got, "{name} differs after the full disk");
    }
}
