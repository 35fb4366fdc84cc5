//! End-to-end: the `s2a` binary as a user runs it.

use std::process::Command;

/// Fails the test with the command's stderr unless it succeeded.
fn assert_ok(out: &std::process::Output) {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn s2a(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_s2a"))
        .args(args)
        .output()
        .expect("run s2a")
}

#[test]
fn synth_then_prepare_produces_a_training_ready_dataset() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("mini");
    let root_s = root.to_str().unwrap();
    let out = s2a(&["synth", "--out", root_s, "--clips", "9", "--seed", "5"]);
    assert_ok(&out);
    let out = s2a(&["prepare", root_s, "--mirror"]);
    assert_ok(&out);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("18 processed, 0 already done, 0 skipped"),
        "{stdout}"
    );
    for f in [
        "Mean.npy",
        "Std.npy",
        "new_joint_vecs/M000004.npy",
        "new_joints/000004.npy",
        "index.csv",
    ] {
        assert!(root.join(f).is_file(), "{f} missing");
    }
    let feats = motion::io::read_features(&root.join("new_joint_vecs/000004.npy")).unwrap();
    assert!(feats.len() >= 39);
    // same seed, same data
    let again = dir.path().join("again");
    assert!(
        s2a(&[
            "synth",
            "--out",
            again.to_str().unwrap(),
            "--clips",
            "9",
            "--seed",
            "5"
        ])
        .status
        .success()
    );
    assert_eq!(
        std::fs::read(root.join("joints/000007.npy")).unwrap(),
        std::fs::read(again.join("joints/000007.npy")).unwrap()
    );
    assert_eq!(
        std::fs::read(root.join("index.csv")).unwrap(),
        std::fs::read(again.join("index.csv")).unwrap()
    );
    // the mirrored clips got keypose rows, and `dataset` loads the split as training does
    let table = std::fs::read_to_string(root.join("keyposes.csv")).unwrap();
    assert!(
        table.lines().any(|l| l.starts_with("M000004,0,")),
        "{table}"
    );
    let report = dir.path().join("report");
    let out = s2a(&[
        "dataset",
        root_s,
        "--split",
        "all",
        "--out",
        report.to_str().unwrap(),
        "--samples",
        "3",
    ]);
    assert_ok(&out);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("[all]: 18 segments from 18 motions"),
        "{stdout}"
    );
    for f in ["manifest_all.csv", "skips_all.csv", "conditions_all.png"] {
        assert!(report.join(f).is_file(), "{f} missing");
    }
    let manifest = std::fs::read_to_string(report.join("manifest_all.csv")).unwrap();
    assert_eq!(manifest.lines().count(), 19);
    // a bad config names the file and the field
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[conditions]\nwindow = 1\n").unwrap();
    let out = s2a(&["dataset", root_s, "--config", bad.to_str().unwrap()]);
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("bad.toml") && stderr.contains("conditions.window"),
        "{stderr}"
    );
}

#[test]
fn prepare_on_a_missing_root_fails_with_the_path() {
    let out = s2a(&["prepare", "/nonexistent/dataset"]);
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("/nonexistent/dataset/joints") && stderr.contains("missing folder"),
        "{stderr}"
    );
}

#[test]
fn bench_prints_one_json_object_per_line() {
    let out = s2a(&["bench", "recover_from_ric"]);
    assert_ok(&out);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<&str> = stdout.lines().collect();
    assert_eq!(lines.len(), 1);
    assert!(
        lines[0].starts_with("{\"name\":\"recover_from_ric_169_rows\",\"value\":")
            && lines[0].ends_with("\"unit\":\"us\"}")
    );
    let bad = s2a(&["bench", "nope"]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("available: process_file"));
}

#[test]
fn embed_writes_rows_in_input_order() {
    let dir = tempfile::tempdir().unwrap();
    let list = dir.path().join("texts.txt");
    std::fs::write(&list, "a person jumps\na person sits down\n").unwrap();
    let out_path = dir.path().join("e.npy");
    let out = s2a(&[
        "embed",
        "--out",
        out_path.to_str().unwrap(),
        "a person kicks",
        "--from",
        list.to_str().unwrap(),
    ]);
    assert_ok(&out);
    let e = motion::io::read_npy_f32(&out_path).unwrap();
    assert_eq!(e.shape, vec![3, 384]);
    // row 0 is "a person kicks" on its own
    let single = dir.path().join("one.npy");
    assert!(
        s2a(&["embed", "--out", single.to_str().unwrap(), "a person kicks"])
            .status
            .success()
    );
    let one = motion::io::read_npy_f32(&single).unwrap();
    let d = one
        .data
        .iter()
        .zip(&e.data[..384])
        .map(|(a, b)| (a - b).abs())
        .fold(0f32, f32::max);
    assert!(d < 1e-5, "{d}");
    // a missing model folder says how to get one
    let out = s2a(&[
        "embed",
        "--out",
        single.to_str().unwrap(),
        "--model",
        "/nonexistent/model",
        "x",
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("fetch_models.sh"));
}

/// A micro run configuration for the end-to-end test (seconds on a CPU).
fn micro_config(root: &std::path::Path) -> String {
    format!(
        r#"seed = 3
[data]
root = "{root}"
val_split = "test"
text_model = "{model}"
crop_min_frames = 20
crop_max_frames = 24
[vae]
max_positions = 32
[vae.transformer]
d_model = 16
d_ff = 32
heads = 2
layers = 3
dropout = 0.1
[denoiser]
time_features = 16
max_positions = 4
[denoiser.transformer]
d_model = 16
d_ff = 32
heads = 2
layers = 3
dropout = 0.1
[diffusion]
sample_steps = 10
[train_vae]
steps = 6
batch_size = 4
warmup_steps = 2
val_every = 3
checkpoint_every = 3
val_batches = 1
[train_mld]
steps = 6
batch_size = 4
warmup_steps = 2
val_every = 3
checkpoint_every = 3
val_batches = 1
[conditions]
window = 20
[control.trajectory_encoder]
max_positions = 24
[control.trajectory_encoder.transformer]
d_model = 16
d_ff = 32
heads = 2
layers = 3
dropout = 0.1
[control.keypose_encoder]
skip = false
max_positions = 24
[control.keypose_encoder.transformer]
d_model = 16
d_ff = 32
heads = 2
layers = 2
dropout = 0.1
[train_control]
steps = 4
batch_size = 4
warmup_steps = 2
val_every = 2
checkpoint_every = 2
val_batches = 1
"#,
        root = root.display(),
        model = text::default_model_dir().display()
    )
}

#[test]
fn synth_prepare_train_vae_train_mld_sample() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("mini");
    let root_s = root.to_str().unwrap();
    assert_ok(&s2a(&[
        "synth", "--out", root_s, "--clips", "40", "--seed", "2",
    ]));
    assert_ok(&s2a(&["prepare", root_s]));
    let config = dir.path().join("micro.toml");
    std::fs::write(&config, micro_config(&root)).unwrap();
    let cfg = config.to_str().unwrap();
    let vae = dir.path().join("runs/vae");
    let vae_s = vae.to_str().unwrap();
    // interrupted after 3 steps, then resumed to the end
    assert_ok(&s2a(&[
        "train-vae",
        "--config",
        cfg,
        "--run",
        vae_s,
        "--stop-after",
        "3",
    ]));
    assert!(!vae.join("test_metrics.json").exists());
    let out = s2a(&["train-vae", "--config", cfg, "--run", vae_s, "--resume"]);
    assert_ok(&out);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("test MPJPE") && stdout.contains("mean-pose baseline"),
        "{stdout}"
    );
    for f in [
        "config.toml",
        "metrics.csv",
        "validation.csv",
        "loss.png",
        "train.log",
        "test_metrics.json",
        "reconstruction.png",
        "checkpoint/model.bpk",
        "checkpoint/optim.bpk",
        "Mean.npy",
    ] {
        assert!(vae.join(f).is_file(), "{f} missing");
    }
    assert_eq!(
        std::fs::read_to_string(vae.join("metrics.csv"))
            .unwrap()
            .lines()
            .count(),
        7
    );
    assert!(
        std::fs::read_to_string(vae.join("train.log"))
            .unwrap()
            .contains("resumed at step 3")
    );

    let mld = dir.path().join("runs/mld");
    let mld_s = mld.to_str().unwrap();
    let out = s2a(&[
        "train-mld",
        "--config",
        cfg,
        "--run",
        mld_s,
        "--vae",
        vae_s,
        "--samples-per-word",
        "2",
    ]);
    assert_ok(&out);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("nearest-neighbour recognition"), "{stdout}");
    assert!(mld.join("test_metrics.json").is_file());

    let samples = dir.path().join("samples");
    let out = s2a(&[
        "sample",
        "--run",
        mld_s,
        "--frames",
        "24",
        "--count",
        "2",
        "--out",
        samples.to_str().unwrap(),
        "kick",
        "jump",
    ]);
    assert_ok(&out);
    let joints = motion::io::read_npy_f32(&samples.join("kick_01.joints.npy")).unwrap();
    assert_eq!(joints.shape, vec![24, 22, 3]);
    assert!(joints.data.iter().all(|v| v.is_finite()));
    let feats = motion::io::read_npy_f32(&samples.join("jump_00.features.npy")).unwrap();
    assert_eq!(feats.shape, vec![24, 263]);
    assert!(samples.join("filmstrip.png").is_file());

    let control = dir.path().join("runs/control");
    let out = s2a(&[
        "train-control",
        "--config",
        cfg,
        "--run",
        control.to_str().unwrap(),
        "--mld",
        mld_s,
    ]);
    assert_ok(&out);
    let csv = std::fs::read_to_string(control.join("metrics.csv")).unwrap();
    assert!(
        csv.starts_with("step,lr,loss,recon,trajectory,keypose,grad_norm"),
        "{csv}"
    );
    assert_eq!(csv.lines().count(), 5);
    assert!(
        control.join("condition_stats.json").is_file()
            && control.join("checkpoint/model.bpk").is_file()
    );

    let out = s2a(&[
        "evaluate",
        "--run",
        control.to_str().unwrap(),
        "--max-cases",
        "6",
        "--batch-size",
        "3",
    ]);
    assert_ok(&out);
    let report = std::fs::read_to_string(control.join("eval_average_test.json")).unwrap();
    assert!(
        report.contains("keypose_mpjpe_3d_m")
            && report.contains("mld_without_control")
            && report.contains("vae_reconstruction")
            && report.contains("\"separate\""),
        "{report}"
    );
    assert!(report.contains("\"samples\": 6"), "{report}");

    let out = s2a(&[
        "evaluate",
        "--run",
        control.to_str().unwrap(),
        "--max-cases",
        "3",
        "--guidance",
        "2",
        "--control-in-uncond",
    ]);
    assert_ok(&out);
    assert!(control.join("eval_average_test_w2_both.json").is_file());
    let out = s2a(&[
        "evaluate",
        "--run",
        control.to_str().unwrap(),
        "--max-cases",
        "3",
        "--pictures",
        "0",
        "--condition-guidance",
        "2.5",
    ]);
    assert_ok(&out);
    assert!(control.join("eval_average_test_c2.5.json").is_file());
    // the PNG header's IHDR chunk holds the width and height
    let png = std::fs::read(control.join("overlay_average_test.png")).unwrap();
    let be = |o: usize| u32::from_be_bytes(png[o..o + 4].try_into().unwrap());
    assert_eq!(
        (be(16), be(20)),
        (3 * 300, 4 * 322),
        "three panels for each of four cases"
    );
    let table = dir.path().join("table.md");
    let out = s2a(&[
        "tables",
        "--out",
        table.to_str().unwrap(),
        control.to_str().unwrap(),
    ]);
    assert_ok(&out);
    let md = std::fs::read_to_string(&table).unwrap();
    assert!(
        md.contains("| MLD without control |")
            && md.contains("| Ours (trajectory ControlNet + keypose adapter) |")
            && md.contains("| ground truth through the VAE (floor) |"),
        "{md}"
    );

    // bad input: a misspelt config field is named
    std::fs::write(
        &config,
        micro_config(&root).replace("crop_unit", "x").replace(
            "val_every = 3\ncheckpoint_every",
            "val_evry = 3\ncheckpoint_every",
        ),
    )
    .unwrap();
    let out = s2a(&["train-vae", "--config", cfg, "--run", vae_s]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("val_evry") && err.contains("micro.toml"),
        "{err}"
    );
}
