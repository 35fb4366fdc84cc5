//! Training under SIGKILL: each stage on `configs/micro.toml` is killed at seeded random moments
//! and resumed with `--resume` until it finishes; its checkpoint, `metrics.csv` and
//! `validation.csv` must equal an uninterrupted run's byte for byte. `S2A_KILLS=N` sets the
//! kill points per stage (default 4; `S2A_KILLS=10` is the longer variant). Crashes and
//! full disks placed exactly (`S2A_CRASH_AT`, `S2A_DISK_FULL_AT`) inside a checkpoint write and
//! between its two renames resume to the same bytes too.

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
        let at = whole.mul_f64(rng.random_range(0.05..1.0));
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
fn every_stage_killed_at_random_moments_resumes_to_the_same_bytes() {
    let kills: usize = std::env::var("S2A_KILLS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(4);
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let root = mirrored_dataset(d, "40", "2");
    let (vae, mld, control) = (d.join("vae"), d.join("mld"), d.join("control"));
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
            d.join("align"),
        ),
    ];
    for (k, (stage, run)) in runs.iter().enumerate() {
        let killed = d.join(format!("killed-{k}"));
        killed_equals_uninterrupted(stage, run, &killed, kills, k as u64);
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
