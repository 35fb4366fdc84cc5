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
