//! End-to-end: the `s2a` binary as a user runs it.

#[path = "common/browser.rs"]
mod browser;
mod common;

use common::{assert_ok, command, mirrored_dataset, repo, s2a};

/// Every number in the JSON file `path`, with its key path; asserts there is at least one.
fn json_numbers(path: &std::path::Path) -> Vec<(String, f64)> {
    fn walk(v: &serde_json::Value, at: String, out: &mut Vec<(String, f64)>) {
        match v {
            serde_json::Value::Number(n) => out.push((at, n.as_f64().unwrap_or(f64::NAN))),
            serde_json::Value::Object(m) => {
                for (k, v) in m {
                    walk(v, format!("{at}.{k}"), out);
                }
            }
            serde_json::Value::Array(a) => {
                for (i, v) in a.iter().enumerate() {
                    walk(v, format!("{at}[{i}]"), out);
                }
            }
            // serde_json writes NaN and infinities as null
            serde_json::Value::Null => out.push((at, f64::NAN)),
            _ => {}
        }
    }
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut out = Vec::new();
    walk(
        &serde_json::from_str(&text).unwrap(),
        String::new(),
        &mut out,
    );
    assert!(!out.is_empty(), "{}: no numbers", path.display());
    out
}

/// Asserts that every number the report `path` holds is finite.
fn assert_finite(path: &std::path::Path) {
    for (key, v) in json_numbers(path) {
        assert!(v.is_finite(), "{}: {key} = {v}", path.display());
    }
}

/// The number at `key` (a path as [`json_numbers`] spells it) in the JSON file `path`.
fn json_number(path: &std::path::Path, key: &str) -> f64 {
    json_numbers(path)
        .into_iter()
        .find(|(k, _)| k == key)
        .unwrap_or_else(|| panic!("{}: no {key}", path.display()))
        .1
}

/// Outputs recorded on this project's 2-core AVX-512 machine: the samples before the sampler
/// and artifacts refactor (issue 14, the code of 0be98f5), which the refactor reproduced byte
/// for byte; the evaluation reports when `evaluate` gained every column of the tables and
/// per-sequence trajectory errors (issue 15). They are compared within a floating-point
/// tolerance ([`FIXTURE_TOLERANCE`]), since other CPUs round differently. `S2A_BLESS=1`
/// rewrites them (only for a deliberate change of numbers, said in the commit).
const FIXTURES: &str = "tests/fixtures/micro";

/// The bytes of `file`; for an evaluation report, without the line naming the evaluator's
/// folder (a temporary path in these tests).
fn fixture_bytes(file: &std::path::Path) -> Vec<u8> {
    let bytes = std::fs::read(file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
    if file.extension().is_some_and(|e| e == "json") {
        let text = String::from_utf8(bytes).unwrap();
        let kept: Vec<&str> = text
            .lines()
            .filter(|l| !l.trim_start().starts_with("\"evaluator\":"))
            .collect();
        return kept.join("\n").into_bytes();
    }
    bytes
}

/// How far a fixture's numbers may move: `|a − b| ≤ t · (1 + |b|)`. Flex picks its SIMD
/// kernels at run time, so CPUs with other vector units round differently (the micro samples
/// moved by at most 4.1e-6 m between the blessing machine and an AMD EPYC); a change of the
/// code's numbers moves them far more.
const FIXTURE_TOLERANCE: f64 = 1e-4;

/// Whether `a` matches `b` within [`FIXTURE_TOLERANCE`]: the same structure and strings,
/// numbers close. Returns the path of the first difference.
fn json_close(a: &serde_json::Value, b: &serde_json::Value, at: &str) -> Result<(), String> {
    use serde_json::Value::{Array, Number, Object};
    match (a, b) {
        (Number(x), Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            match (x - y).abs() <= FIXTURE_TOLERANCE * (1.0 + y.abs()) {
                true => Ok(()),
                false => Err(format!("{at}: {x} against {y}")),
            }
        }
        (Array(x), Array(y)) if x.len() == y.len() => x
            .iter()
            .zip(y)
            .enumerate()
            .try_for_each(|(i, (x, y))| json_close(x, y, &format!("{at}[{i}]"))),
        (Object(x), Object(y)) if x.keys().eq(y.keys()) => x
            .iter()
            .try_for_each(|(k, v)| json_close(v, &y[k], &format!("{at}.{k}"))),
        _ if a == b => Ok(()),
        _ => Err(format!("{at}: {a} against {b}")),
    }
}

/// Whether `file` matches the fixture bytes `want`: `.npy` arrays and `.json` reports within
/// [`FIXTURE_TOLERANCE`] (a report without the line naming the evaluator's folder), other
/// files byte for byte.
fn fixture_matches(file: &std::path::Path, want: &[u8]) -> Result<(), String> {
    match file.extension().and_then(|e| e.to_str()) {
        Some("npy") => {
            let got = motion::io::read_npy_f32(file).map_err(|e| e.to_string())?;
            let tmp = tempfile::NamedTempFile::new().unwrap();
            std::fs::write(tmp.path(), want).unwrap();
            let want = motion::io::read_npy_f32(tmp.path()).map_err(|e| e.to_string())?;
            if got.shape != want.shape {
                return Err(format!("shape {:?} against {:?}", got.shape, want.shape));
            }
            let to = |v: &[f32]| serde_json::json!(v);
            json_close(&to(&got.data), &to(&want.data), "values")
        }
        Some("json") => {
            let parse = |b: &[u8]| serde_json::from_slice::<serde_json::Value>(b).unwrap();
            json_close(&parse(&fixture_bytes(file)), &parse(want), "")
        }
        _ => match fixture_bytes(file) == want {
            true => Ok(()),
            false => Err("the bytes differ".into()),
        },
    }
}

/// Asserts that `file` matches the fixture `name` (see [`fixture_matches`]).
fn assert_fixture(file: &std::path::Path, name: &str) {
    let fixture = repo().join(FIXTURES).join(name);
    if std::env::var_os("S2A_BLESS").is_some() {
        std::fs::create_dir_all(fixture.parent().unwrap()).unwrap();
        std::fs::write(&fixture, fixture_bytes(file)).unwrap();
        return;
    }
    let want = std::fs::read(&fixture)
        .unwrap_or_else(|e| panic!("{}: {e} (S2A_BLESS=1 writes it)", fixture.display()));
    if let Err(e) = fixture_matches(file, &want) {
        panic!(
            "{} differs from the fixture {}: {e}",
            file.display(),
            fixture.display()
        );
    }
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
    assert_fails_with(out, &["bad.toml", "conditions.window"]);
}

#[test]
fn prepare_on_a_missing_root_fails_with_the_path() {
    let out = s2a(&["prepare", "/nonexistent/dataset"]);
    assert_fails_with(out, &["/nonexistent/dataset/joints", "missing folder"]);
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
    assert_fails_with(bad, &["process_file", "recover_from_ric"]);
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
    assert_fails_with(out, &["fetch_models.sh"]);
}

/// `s2a evaluate --run RUN` on the first 8 cases without pictures, then `extra`.
fn evaluate_eight(run: &str, extra: &[&str]) -> std::process::Output {
    let mut a = vec![
        "evaluate",
        "--run",
        run,
        "--max-cases",
        "8",
        "--pictures",
        "0",
    ];
    a.extend_from_slice(extra);
    s2a(&a)
}

/// Fails unless `out` (a finished `s2a` command) exited non-zero with every one of `expected`
/// in its stderr; returns that stderr for any further check.
fn assert_fails_with(out: std::process::Output, expected: &[&str]) -> String {
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(
        !out.status.success(),
        "succeeded where it should fail with {expected:?}\nstdout:\n{}\nstderr:\n{stderr}",
        String::from_utf8_lossy(&out.stdout)
    );
    for part in expected {
        assert!(
            stderr.contains(part),
            "{part:?} missing from the stderr ({}):\n{stderr}",
            out.status
        );
    }
    stderr
}

/// Fails unless `text` holds every one of `parts`.
fn assert_contains_all(text: &str, parts: &[&str]) {
    for part in parts {
        assert!(text.contains(part), "{part}: {text}");
    }
}

/// `configs/micro.toml` as `edit` changes it, written to `dir/name`: the path and the text.
fn micro_config(
    dir: &std::path::Path,
    name: &str,
    edit: impl FnOnce(String) -> String,
) -> (std::path::PathBuf, String) {
    let micro = std::fs::read_to_string(repo().join("configs/micro.toml")).unwrap();
    let text = edit(micro);
    let path = dir.join(name);
    std::fs::write(&path, &text).unwrap();
    (path, text)
}

#[test]
fn synth_prepare_train_vae_train_mld_sample() {
    let dir = tempfile::tempdir().unwrap();
    let root = mirrored_dataset(dir.path(), "40", "2");
    let root_s = root.to_str().unwrap();
    let (config, micro) = micro_config(dir.path(), "micro.toml", |m| m);
    let cfg = config.to_str().unwrap();
    let vae = dir.path().join("runs/vae");
    let vae_s = vae.to_str().unwrap();
    let train_vae = |extra: &[&str]| {
        let mut a = vec![
            "train-vae",
            "--config",
            cfg,
            "--data",
            root_s,
            "--run",
            vae_s,
        ];
        a.extend_from_slice(extra);
        s2a(&a)
    };
    // interrupted after 100 steps, then resumed to the end
    assert_ok(&train_vae(&["--stop-after", "100"]));
    assert!(!vae.join("test_metrics.json").exists());
    let out = train_vae(&["--resume"]);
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
        201
    );
    assert!(
        std::fs::read_to_string(vae.join("train.log"))
            .unwrap()
            .contains("resumed at step 100")
    );
    let vae_report = vae.join("test_metrics.json");
    assert_finite(&vae_report);
    let (mpjpe, mean_pose) = (
        json_number(&vae_report, ".mpjpe_m"),
        json_number(&vae_report, ".mean_pose_mpjpe_m"),
    );
    assert!(
        mpjpe < mean_pose,
        "the VAE ({mpjpe} m) does not beat the mean pose ({mean_pose} m)"
    );

    let mld = dir.path().join("runs/mld");
    let mld_s = mld.to_str().unwrap();
    let out = s2a(&[
        "train-mld",
        "--config",
        cfg,
        "--data",
        root_s,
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
    assert_finite(&mld.join("test_metrics.json"));

    let samples = dir.path().join("samples");
    // `sample` of kick and jump, 2 × 24 frames each, into `out`, with `extra` flags
    let sample = |out: &std::path::Path, extra: &[&str]| {
        let out = out.to_str().unwrap();
        let mut args = vec![
            "sample", "--run", mld_s, "--frames", "24", "--count", "2", "--out", out,
        ];
        args.extend_from_slice(extra);
        args.extend(["kick", "jump"]);
        s2a(&args)
    };
    let out = sample(&samples, &[]);
    assert_ok(&out);
    let joints = motion::io::read_npy_f32(&samples.join("kick_01.joints.npy")).unwrap();
    assert_eq!(joints.shape, vec![24, 22, 3]);
    assert!(joints.data.iter().all(|v| v.is_finite()));
    let feats = motion::io::read_npy_f32(&samples.join("jump_00.features.npy")).unwrap();
    assert_eq!(feats.shape, vec![24, 263]);
    assert!(samples.join("filmstrip.png").is_file());
    for name in ["kick_00", "kick_01", "jump_00", "jump_01"] {
        for kind in ["joints", "features"] {
            let file = format!("{name}.{kind}.npy");
            assert_fixture(&samples.join(&file), &format!("sample/{file}"));
        }
    }
    // the same texts embedded beforehand (`s2a embed`) bypass the encoder and give the same
    // motions
    let list = dir.path().join("texts.txt");
    std::fs::write(&list, "a person kicks\na person jumps\n\n").unwrap();
    let table = dir.path().join("texts.npy");
    assert_ok(&s2a(&[
        "embed",
        "--from",
        list.to_str().unwrap(),
        "--out",
        table.to_str().unwrap(),
    ]));
    let again = dir.path().join("samples-embedded");
    let sample_with =
        |table: &std::path::Path| sample(&again, &["--text-embeddings", table.to_str().unwrap()]);
    assert_ok(&sample_with(&table));
    for name in ["kick_01.joints.npy", "jump_00.features.npy"] {
        let (a, b) = (samples.join(name), again.join(name));
        assert_eq!(
            std::fs::read(a).unwrap(),
            std::fs::read(b).unwrap(),
            "{name}"
        );
    }
    std::fs::write(&list, "a person kicks\n\n\n").unwrap();
    assert_fails_with(
        sample_with(&table),
        &["texts.txt: no line \"a person jumps\""],
    );

    let control = dir.path().join("runs/control");
    let out = s2a(&[
        "train-control",
        "--config",
        cfg,
        "--data",
        root_s,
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

    let evaluator = dir.path().join("runs/evaluator");
    let out = s2a(&[
        "train-evaluator",
        "--config",
        cfg,
        "--data",
        root_s,
        "--run",
        evaluator.to_str().unwrap(),
    ]);
    assert_ok(&out);
    for file in [
        "glove/our_vab_idx.pkl",
        "meta/std.npy",
        "validation_metrics.json",
        "test_metrics.json",
        "evaluator_sanity.png",
    ] {
        assert!(evaluator.join(file).is_file(), "{file}");
    }
    let csv = std::fs::read_to_string(evaluator.join("metrics.csv")).unwrap();
    assert!(
        csv.starts_with("step,lr,loss,reconstruction,sparsity,smoothness,positive,negative"),
        "{csv}"
    );
    // our run serves `metrics embed` as the official folder does
    let captions = dir.path().join("captions.txt");
    std::fs::write(
        &captions,
        "a/DET person/NOUN kick/VERB\na/DET person/NOUN jump/VERB\n",
    )
    .unwrap();
    let embedded = dir.path().join("captions.npy");
    let out = s2a(&[
        "metrics",
        "embed",
        "--evaluator",
        evaluator.to_str().unwrap(),
        "--texts",
        captions.to_str().unwrap(),
        "--out",
        embedded.to_str().unwrap(),
    ]);
    assert_ok(&out);
    assert_eq!(
        motion::io::read_npy_f32(&embedded).unwrap().shape,
        vec![2, 16]
    );

    // the motion budget of the MLD run: every stage scored against the real windows
    let out = s2a(&[
        "diagnose",
        "--run",
        mld_s,
        "--split",
        "test",
        "--evaluator",
        evaluator.to_str().unwrap(),
        "--guidance",
        "1,3",
        "--steps",
        "4",
        "--timesteps",
        "100,900",
        "--frames",
        "16",
        "--stride",
        "8",
    ]);
    assert_ok(&out);
    let printed = String::from_utf8_lossy(&out.stdout);
    assert_contains_all(
        &printed,
        &[
            "the share of the real joint speed each stage keeps",
            "| word | VAE, posterior mean | x0 at t=100, w=",
            "x0 at t=900, w=",
        ],
    );
    let diagnosis = mld.join("diagnose_test.json");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&diagnosis).unwrap()).unwrap();
    let stages = report["stages"].as_array().unwrap();
    let stage = |name: &str| {
        stages
            .iter()
            .find(|s| s["stage"] == name)
            .unwrap_or_else(|| panic!("no stage {name}: {report}"))
    };
    let column = |name: &str, c: &str| stage(name)["columns"][c].as_f64().unwrap();
    // real windows, VAE twice, x̂₀ at 2 timesteps × 2 scales, the still pose, 2 scales at
    // micro's 10 steps + 4 steps at its w
    assert_eq!(stages.len(), 3 + 4 + 1 + 3, "{report}");
    // a real window is recognised among the other clips' windows, far better than the still
    // pose, which does not move
    let real = column("real windows", "recognition");
    assert!(
        real <= 1.0 && real > column("mean pose, still", "recognition") + 0.2,
        "{real}"
    );
    assert!(column("real windows", "fid").abs() < 1e-6);
    assert_eq!(column("mean pose, still", "joint_speed"), 0.0);
    assert!(column("real windows", "joint_speed") > 0.05);
    assert!(column("VAE, posterior mean", "joint_speed") > 0.0);
    assert!(column("sample w=3 steps=10", "r_precision_top3") >= 0.0);
    for png in ["diagnose_test_guidance.png", "diagnose_test_x0.png"] {
        assert!(mld.join(png).is_file(), "{png}");
    }

    let out = s2a(&[
        "evaluate",
        "--run",
        control.to_str().unwrap(),
        "--max-cases",
        "64",
        "--evaluator",
        evaluator.to_str().unwrap(),
    ]);
    assert_ok(&out);
    let eval = control.join("eval_average_test.json");
    assert_fixture(&eval, "eval_average_test.json");
    let report = std::fs::read_to_string(&eval).unwrap();
    assert!(
        report.contains("keypose_mpjpe_3d_m")
            && report.contains("mld_without_control")
            && report.contains("vae_reconstruction")
            && report.contains("\"separate\""),
        "{report}"
    );
    // every column for the generators, the realism and matching ones for real motion
    for (row, column) in [
        ("Full", "fid"),
        ("Full", "avg_err_3d"),
        ("MLD without control", "r_precision_top3"),
        ("Real motion", "diversity"),
        ("Real motion", "matching_score"),
        ("VAE reconstruction", "kps_fail_50cm"),
    ] {
        let key = format!(".columns.{row}.{column}.ci95");
        assert!(json_number(&eval, &key) >= 0.0, "{key}");
    }
    assert!(report.contains("\"samples\": 64"), "{report}");
    assert_finite(&eval);
    // Student's t over the same 2 replications: the same means, every interval
    // t(0.975, 1)/1.96 · √(2/1) = 9.168× the official one
    assert_ok(&evaluate_64(&control, &evaluator, &["--ci", "student_t"]));
    let read = |p: &std::path::Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
    };
    let (official, t) = (read(&eval), read(&control.join("eval_average_test_t.json")));
    assert_eq!(t["interval"], "student_t");
    assert!(
        official.get("interval").is_none(),
        "the official form is the unmarked default"
    );
    let mut compared = 0;
    for (row, cols) in official["columns"].as_object().unwrap() {
        for (name, stat) in cols.as_object().unwrap() {
            let other = &t["columns"][row][name];
            assert_eq!(stat["mean"], other["mean"], "{row} {name}");
            let (a, b) = (
                stat["ci95"].as_f64().unwrap(),
                other["ci95"].as_f64().unwrap(),
            );
            if a > 1e-9 {
                assert!((b / a - 9.1680).abs() < 1e-3, "{row} {name}: {b} / {a}");
                compared += 1;
            }
        }
    }
    assert!(compared > 10, "{compared} intervals compared");
    let align = mapper_from_2d(
        dir.path(),
        &config,
        root_s,
        mld_s,
        &control,
        &eval,
        &evaluator,
    );
    // η reaches the sampler: 0 reproduces the fixture, 0.5 draws step noise
    for eta in ["0", "0.5"] {
        assert_ok(&evaluate_64(&control, &evaluator, &["--eta", eta]));
    }
    assert_fixture(
        &control.join("eval_average_test_eta0.json"),
        "eval_average_test.json",
    );
    let noisy = control.join("eval_average_test_eta0.5.json");
    assert_finite(&noisy);
    for key in [
        ".controlled.trajectory_error_3d_m",
        ".mld_without_control.keypose_mpjpe_3d_m",
    ] {
        assert_ne!(
            json_number(&noisy, key),
            json_number(&eval, key),
            "{key}: η = 0.5 ignored"
        );
    }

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
    assert_fixture(
        &control.join("eval_average_test_w2_both.json"),
        "eval_average_test_w2_both.json",
    );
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
    assert_fixture(
        &control.join("eval_average_test_c2.5.json"),
        "eval_average_test_c2.5.json",
    );
    // the PNG header's IHDR chunk holds the width and height
    let png = std::fs::read(control.join("overlay_average_test.png")).unwrap();
    let be = |o: usize| u32::from_be_bytes(png[o..o + 4].try_into().unwrap());
    assert_eq!(
        (be(16), be(20)),
        (3 * 300, 4 * 322),
        "three panels for each of four cases"
    );
    let table_a2 = dir.path().join("table_a2.md");
    let mut a2 = vec![
        "tables",
        "--table",
        "a2",
        "--out",
        table_a2.to_str().unwrap(),
    ];
    let direct = dir.path().join("runs/direct");
    a2.extend([
        align.to_str().unwrap(),
        direct.to_str().unwrap(),
        control.to_str().unwrap(),
    ]);
    for run in [&align, &direct, &control] {
        let out = s2a(&[
            "evaluate",
            "--run",
            run.to_str().unwrap(),
            "--protocol",
            "cross",
            "--max-cases",
            "8",
            "--pictures",
            "0",
            "--inference-guidance",
            "none",
        ]);
        assert_ok(&out);
    }
    assert_ok(&s2a(&a2));
    let md = std::fs::read_to_string(&table_a2).unwrap();
    assert!(
        md.contains("Table A2")
            && md.contains("Cross:")
            && md.contains("| Ours (mapper, full L_align) |")
            && md.contains("| Direct 2D-to-Motion |")
            && md.contains("| Generator on 3D conditions (reference) |")
            && md.contains("| MPJPE-2D ↓ | MPJPE-3D ↓ | Avg.Err-2D ↓ | Avg.Err-3D ↓ |")
            && md.contains("One training run per row"),
        "{md}"
    );
    let retrieval = motion_retrieval(dir.path(), &config, root_s, &align);
    animate_storyboards(dir.path(), &align);
    serve_api(dir.path(), &align);
    blending_table(dir.path(), &align, &evaluator);
    let runs = Table1Runs {
        align: &align,
        direct: &direct,
        retrieval: &retrieval,
    };
    lift_and_control(dir.path(), &config, root_s, &control, runs);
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
        md.contains("Table 2")
            && md.contains("Table A1")
            && md.contains("| MLD without control |")
            && md.contains("| Ours (trajectory ControlNet + keypose adapter) |")
            && md.contains("| VAE reconstruction |")
            && md.contains(
                "| FID ↓ | Foot skating ↓ | MPJPE-3D ↓ | Avg.Err-3D ↓ | MM-Dist ↓ | R@3 ↑ |"
            ),
        "{md}"
    );

    // bad input: a misspelt config field is named
    std::fs::write(
        &config,
        micro.replace(
            "val_every = 3\ncheckpoint_every",
            "val_evry = 3\ncheckpoint_every",
        ),
    )
    .unwrap();
    let out = train_vae(&[]);
    assert_fails_with(out, &["val_evry", "micro.toml"]);
}

/// The mapper on the micro control run `control` (its 3D report `eval`, written before):
/// `train-align`, generation from 2D, the 3D path unchanged, the Direct 2D-to-Motion baseline
/// (`dir/runs/direct`, evaluated on 8 cases), and the align stage's bad inputs. Returns the
/// align run.
/// `s2a evaluate` of the control run's 64 cases without pictures, with `extra` flags.
fn evaluate_64(
    control: &std::path::Path,
    evaluator: &std::path::Path,
    extra: &[&str],
) -> std::process::Output {
    let mut a = vec![
        "evaluate",
        "--run",
        control.to_str().unwrap(),
        "--max-cases",
        "64",
        "--pictures",
        "0",
        "--evaluator",
        evaluator.to_str().unwrap(),
    ];
    a.extend_from_slice(extra);
    s2a(&a)
}

fn mapper_from_2d(
    dir: &std::path::Path,
    config: &std::path::Path,
    root: &str,
    mld: &str,
    control: &std::path::Path,
    eval: &std::path::Path,
    evaluator: &std::path::Path,
) -> std::path::PathBuf {
    let cfg = config.to_str().unwrap();
    let weights = std::fs::read(control.join("checkpoint/model.bpk")).unwrap();
    let report_3d = std::fs::read(eval).unwrap();
    let align = dir.join("runs/align");
    let train_align = |run: &std::path::Path, control: &str, config: &str| {
        s2a(&[
            "train-align",
            "--config",
            config,
            "--data",
            root,
            "--run",
            run.to_str().unwrap(),
            "--control",
            control,
        ])
    };
    assert_ok(&train_align(&align, control.to_str().unwrap(), cfg));
    let csv = std::fs::read_to_string(align.join("metrics.csv")).unwrap();
    assert!(
        csv.starts_with("step,lr,loss,match,recon,contrast,grad_norm"),
        "{csv}"
    );
    let val = std::fs::read_to_string(align.join("validation.csv")).unwrap();
    assert!(
        val.starts_with("step,loss,match,recon,contrast,cos_paired_tr"),
        "{val}"
    );
    // the 3D path is untouched: the same weights, the same 3D evaluation, byte for byte
    assert_eq!(
        std::fs::read(control.join("checkpoint/model.bpk")).unwrap(),
        weights
    );
    assert_ok(&evaluate_64(control, evaluator, &[]));
    let before = dir.join("eval_before_align.json");
    std::fs::write(&before, &report_3d).unwrap();
    assert_eq!(fixture_bytes(eval), fixture_bytes(&before));
    // generation from 2D through the mapper, scored in 2D and 3D, with the alignment
    let out = s2a(&[
        "evaluate",
        "--run",
        align.to_str().unwrap(),
        "--conditions",
        "2d",
        "--max-cases",
        "64",
        "--evaluator",
        evaluator.to_str().unwrap(),
        "--inference-guidance",
        "none",
    ]);
    assert_ok(&out);
    let report = align.join("eval_average_test.json");
    assert_finite(&report);
    for key in [
        ".columns.Full from 2D (mapper).mpjpe_2d.mean",
        ".columns.Full from 2D (mapper).avg_err_2d.mean",
        ".columns.MLD without control.avg_err_2d.mean",
        ".alignment.after.trajectory.top1",
        ".alignment.before.keypose.paired_cosine",
    ] {
        assert!(json_number(&report, key).is_finite(), "{key}");
    }
    assert!(
        std::fs::read_to_string(&report)
            .unwrap()
            .contains("\"conditions\": \"2d\"")
    );
    inference_guidance(dir, &align, control);
    // a 3D-conditioned run cannot be asked for 2D input
    let out = s2a(&[
        "evaluate",
        "--run",
        control.to_str().unwrap(),
        "--conditions",
        "2d",
    ]);
    assert_fails_with(out, &["train-align"]);
    // the Direct 2D-to-Motion baseline: the same generator trained on the 2D views
    let direct = dir.join("runs/direct");
    let out = s2a(&[
        "train-control",
        "--config",
        cfg,
        "--data",
        root,
        "--run",
        direct.to_str().unwrap(),
        "--mld",
        mld,
        "--conditions",
        "2d",
    ]);
    assert_ok(&out);
    let out = s2a(&[
        "evaluate",
        "--run",
        direct.to_str().unwrap(),
        "--max-cases",
        "8",
        "--pictures",
        "0",
        "--inference-guidance",
        "none",
    ]);
    assert_ok(&out);
    let direct_report = direct.join("eval_average_test.json");
    assert!(
        json_number(
            &direct_report,
            ".columns.Direct 2D-to-Motion.avg_err_2d.mean"
        ) >= 0.0
    );
    // bad input: an align run pointed at an MLD run, at the Direct run, or with other widths
    assert_fails_with(
        train_align(&dir.join("runs/bad1"), mld, cfg),
        &["expects a train-control run", "train-mld run"],
    );
    assert_fails_with(
        train_align(&dir.join("runs/bad2"), direct.to_str().unwrap(), cfg),
        &["2D conditions"],
    );
    let (wide, _) = micro_config(dir, "wide.toml", |m| {
        m.replace(
            "[control.trajectory_encoder]\nmax_positions = 24",
            "[control.trajectory_encoder]\nmax_positions = 28",
        )
    });
    assert_fails_with(
        train_align(
            &dir.join("runs/bad3"),
            control.to_str().unwrap(),
            wide.to_str().unwrap(),
        ),
        &["control.trajectory_encoder", "differs"],
    );
    align
}

/// The Motion Retrieval baseline on the micro dataset `root` and mapper `align`: a micro
/// `train-tmr`, then `train-retrieval` from it and the mapper; `evaluate` scores the retrieved
/// training windows in both protocols from 2D input; the bad inputs are named. Returns the run.
fn motion_retrieval(
    dir: &std::path::Path,
    config: &std::path::Path,
    root: &str,
    align: &std::path::Path,
) -> std::path::PathBuf {
    let (tmr, run) = (dir.join("runs/tmr"), dir.join("runs/retrieval"));
    let stage = |name: &str, run: &std::path::Path, extra: &[&str]| {
        let mut a = vec![name, "--config", config.to_str().unwrap(), "--data", root];
        a.extend(["--run", run.to_str().unwrap()]);
        a.extend_from_slice(extra);
        s2a(&a)
    };
    assert_ok(&stage("train-tmr", &tmr, &[]));
    let (tmr_s, align_s) = (tmr.to_str().unwrap(), align.to_str().unwrap());
    assert_ok(&stage(
        "train-retrieval",
        &run,
        &["--tmr", tmr_s, "--align", align_s],
    ));
    let csv = std::fs::read_to_string(run.join("metrics.csv")).unwrap();
    assert!(
        csv.starts_with("step,lr,loss,recons,kl,latent,contrastive"),
        "{csv}"
    );
    let val = std::fs::read_to_string(run.join("validation.csv")).unwrap();
    assert!(
        val.starts_with("step,median_rank,r1,r3,r10,r1_text_only\n"),
        "{val}"
    );
    for protocol in ["average", "cross"] {
        assert_ok(&evaluate_eight(
            run.to_str().unwrap(),
            &["--protocol", protocol],
        ));
        let report = run.join(format!("eval_{protocol}_test.json"));
        let err = json_number(&report, ".columns.Motion Retrieval.avg_err_2d.mean");
        // real training windows: never the test case's own motion
        assert!(err > 0.0, "{protocol}: Avg.Err-2D {err}");
        let text = std::fs::read_to_string(&report).unwrap();
        assert!(text.contains("\"conditions\": \"2d\""), "{text}");
    }
    // --text-embeddings reaches the retrieval run's generator: a table of another width is
    // refused, named
    let kicks = common::text_table(dir, "kick_texts", &["a person kicks", ""]);
    assert_fails_with(
        evaluate_eight(
            run.to_str().unwrap(),
            &[
                "--protocol",
                "average",
                "--text-embeddings",
                kicks.to_str().unwrap(),
            ],
        ),
        &["kick_texts.npy", "24-dim text embeddings"],
    );
    // bad input: guidance on retrieval, the runs swapped
    assert_fails_with(
        evaluate_eight(run.to_str().unwrap(), &["--inference-guidance", "second"]),
        &["samples nothing"],
    );
    let swapped = ["--tmr", align_s, "--align", tmr_s];
    assert_fails_with(
        stage("train-retrieval", &dir.join("runs/bad_ret"), &swapped),
        &["not a train-align run"],
    );
    assert_fails_with(
        stage(
            "train-retrieval",
            &dir.join("runs/bad_ret2"),
            &["--tmr", align_s, "--align", align_s],
        ),
        &["not a train-tmr run"],
    );
    run
}

/// The 2D-input runs Table 1 gathers beside Lift-and-Control.
struct Table1Runs<'a> {
    /// The mapper, with its guided reports.
    align: &'a std::path::Path,
    /// The Direct 2D-to-Motion run.
    direct: &'a std::path::Path,
    /// The Motion Retrieval run.
    retrieval: &'a std::path::Path,
}

/// The Lift-and-Control baseline on the micro control run `control`: `train-lift` learns
/// (validation loss falls), `evaluate` of the lift run reports its lifting errors and scores the
/// generator on the lifted conditions, Table 1 gathers it with the other `runs`, and the bad
/// inputs are named.
fn lift_and_control(
    dir: &std::path::Path,
    config: &std::path::Path,
    root: &str,
    control: &std::path::Path,
    runs: Table1Runs,
) {
    let Table1Runs {
        align,
        direct,
        retrieval,
    } = runs;
    let lift = dir.join("runs/lift");
    let train_lift = |run: &std::path::Path, control: &std::path::Path, extra: &[&str]| {
        let mut a = vec![
            "train-lift",
            "--config",
            config.to_str().unwrap(),
            "--data",
            root,
        ];
        a.extend([
            "--run",
            run.to_str().unwrap(),
            "--control",
            control.to_str().unwrap(),
        ]);
        a.extend_from_slice(extra);
        s2a(&a)
    };
    assert_ok(&train_lift(&lift, control, &[]));
    let csv = std::fs::read_to_string(lift.join("metrics.csv")).unwrap();
    assert!(
        csv.starts_with("step,lr,loss,keypose_position,trajectory_position,trajectory_velocity"),
        "{csv}"
    );
    // learning happens: the validation loss of the last check is below the first one's
    let val = std::fs::read_to_string(lift.join("validation.csv")).unwrap();
    let losses: Vec<f64> = val
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(1).unwrap().parse().unwrap())
        .collect();
    assert!(
        losses.len() >= 2 && losses[losses.len() - 1] < losses[0],
        "{val}"
    );
    let evaluate = |protocol: &str, extra: &[&str]| {
        let mut a = vec!["--protocol", protocol];
        a.extend_from_slice(extra);
        evaluate_eight(lift.to_str().unwrap(), &a)
    };
    for protocol in ["average", "cross"] {
        assert_ok(&evaluate(protocol, &[]));
    }
    // --text-embeddings reaches the lift run's generator: a table of another width is refused,
    // named
    let kicks = common::text_table(dir, "kick_texts", &["a person kicks", ""]);
    assert_fails_with(
        evaluate("average", &["--text-embeddings", kicks.to_str().unwrap()]),
        &["kick_texts.npy", "24-dim text embeddings"],
    );
    let report = lift.join("eval_average_test.json");
    let mpjpe = json_number(&report, ".lifting.keypose_mpjpe_m.mean");
    // the evaluated lifting error is the lifter's: the trained one lifts the test keyposes
    // better than the same lifter stopped after its first step (0.139 against 0.177 m here)
    let first = dir.join("runs/lift-first-step");
    assert_ok(&train_lift(&first, control, &["--stop-after", "1"]));
    assert_ok(&evaluate_eight(
        first.to_str().unwrap(),
        &["--protocol", "average"],
    ));
    let untrained = json_number(
        &first.join("eval_average_test.json"),
        ".lifting.keypose_mpjpe_m.mean",
    );
    assert!(
        mpjpe > 0.0 && mpjpe < 0.9 * untrained,
        "lifting MPJPE {mpjpe} m trained, {untrained} m after one step"
    );
    assert!(json_number(&report, ".columns.Lift-and-Control.avg_err_2d.mean") >= 0.0);
    assert_eq!(
        std::fs::read_to_string(&report)
            .unwrap()
            .matches("\"conditions\": \"2d\"")
            .count(),
        1,
        "a lift run generates from 2D input"
    );
    let table = dir.join("table_1.md");
    assert_ok(&s2a(&[
        "tables",
        "--table",
        "1",
        "--out",
        table.to_str().unwrap(),
        lift.to_str().unwrap(),
        direct.to_str().unwrap(),
        align.to_str().unwrap(),
        retrieval.to_str().unwrap(),
    ]));
    let md = std::fs::read_to_string(&table).unwrap();
    assert_contains_all(
        &md,
        &[
            "| Motion Retrieval |",
            "| Lift-and-Control |",
            "| Direct 2D-to-Motion |",
            "| Ours (mapper + 2nd-order inf. guidance) |",
            "| Ours without inf. guidance |",
            "| paper: Motion Retrieval |",
            "Cross:",
            "MPJPE",
            "Orderings of the paper (Cross; the full method lowest):",
            "- Avg.Err-2D: Ours (mapper + 2nd-order inf. guidance) < Lift-and-Control: **",
        ],
    );
    // bad input: a lifter for the Direct run, Table 1 with a 3D run, guidance on lifted input
    assert_fails_with(
        train_lift(&dir.join("runs/bad_lift"), direct, &[]),
        &["2D conditions"],
    );
    let out = s2a(&[
        "tables",
        "--table",
        "1",
        "--out",
        table.to_str().unwrap(),
        control.to_str().unwrap(),
    ]);
    assert_fails_with(out, &["3D conditions"]);
    assert_fails_with(
        evaluate("average", &["--inference-guidance", "second"]),
        &["lifted"],
    );
}

/// Inference guidance on the micro mapper `align` (its control run `control`): Table A3's
/// three evaluations per protocol, second order nearer the sketch than none, the table, and
/// the bad inputs (guidance on 3D input, K = 0, τ ≤ 0).
fn inference_guidance(dir: &std::path::Path, align: &std::path::Path, control: &std::path::Path) {
    let run = align.to_str().unwrap();
    let evaluate = evaluate_eight;
    for protocol in ["average", "cross"] {
        for order in ["none", "first", "second"] {
            let extra = ["--protocol", protocol, "--inference-guidance", order];
            assert_ok(&evaluate(run, &extra));
        }
    }
    let report = |suffix: &str| align.join(format!("eval_average_test{suffix}.json"));
    let guided = std::fs::read_to_string(report("_igsecond")).unwrap();
    assert!(guided.contains("\"order\": \"second\""), "{guided}");
    let err_2d = |suffix: &str| {
        json_number(
            &report(suffix),
            ".columns.Full from 2D (mapper).avg_err_2d.mean",
        )
    };
    let (none, second) = (err_2d(""), err_2d("_igsecond"));
    assert!(
        second < none,
        "Avg.Err-2D: {second} guided against {none} unguided"
    );
    // the MLD without control is never guided
    let mld = |suffix: &str| {
        json_number(
            &report(suffix),
            ".columns.MLD without control.avg_err_2d.mean",
        )
    };
    assert_eq!(mld(""), mld("_igsecond"));
    let table = dir.join("table_a3.md");
    assert_ok(&s2a(&[
        "tables",
        "--table",
        "a3",
        "--out",
        table.to_str().unwrap(),
        run,
    ]));
    let md = std::fs::read_to_string(&table).unwrap();
    assert_contains_all(
        &md,
        &[
            "| w/o inf. guidance |",
            "| w/ 2nd order grad. |",
            "| paper: w/ 1st order grad. |",
            "Cross:",
            "One training run per row",
            "Orderings of the paper (Average; more guidance lower):",
            "- Avg.Err-2D: w/ 2nd order grad. < w/o inf. guidance: **",
        ],
    );
    assert_fails_with(
        evaluate(
            control.to_str().unwrap(),
            &["--inference-guidance", "second"],
        ),
        &["3D conditions"],
    );
    assert_fails_with(
        evaluate(run, &["--guidance-iterations", "0"]),
        &["guidance.iterations 0"],
    );
    assert_fails_with(
        evaluate(run, &["--guidance-strength=-1"]),
        &["guidance.strength"],
    );
}

/// Runs a training stage of `s2a` with `args`, then the same stage interrupted after `stop`
/// steps and resumed, and asserts that both logged the same losses, gradient norms and
/// validation, and that `output` (a file `use_run` writes from a run) is the same bytes for
/// both. Checkpoint bytes differ from process to process (they hold parameter ids).
fn assert_resume_is_exact(
    stage: &str,
    args: &[&str],
    runs: &std::path::Path,
    stop: &str,
    use_run: impl Fn(&std::path::Path) -> std::path::PathBuf,
) {
    let whole = runs.join(format!("{stage}-whole"));
    let split = runs.join(format!("{stage}-split"));
    let with_run = |run: &std::path::Path, extra: &[&str]| {
        let mut a = vec![stage, "--run", run.to_str().unwrap()];
        a.extend_from_slice(args);
        a.extend_from_slice(extra);
        let out = s2a(&a);
        assert_ok(&out);
        String::from_utf8_lossy(&out.stdout).to_string()
    };
    with_run(&whole, &[]);
    let stopped = with_run(&split, &["--stop-after", stop]);
    assert!(stopped.contains("continue with --resume"), "{stopped}");
    with_run(&split, &["--resume"]);
    let read = |p: std::path::PathBuf| {
        std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
    };
    for f in ["metrics.csv", "validation.csv"] {
        assert!(
            read(whole.join(f)) == read(split.join(f)),
            "{stage}: {f} differs after --stop-after {stop} and --resume"
        );
    }
    assert!(
        read(use_run(&whole)) == read(use_run(&split)),
        "{stage}: the resumed run's outputs differ"
    );
}

#[test]
fn resumed_mld_and_control_runs_equal_uninterrupted_ones() {
    let dir = tempfile::tempdir().unwrap();
    let root = mirrored_dataset(dir.path(), "20", "4");
    let root_s = root.to_str().unwrap();
    // every second text dropped, and control batches of 8 so that the windows' epoch turns
    // over after the interruption
    let (config, _) = micro_config(dir.path(), "resume.toml", |m| {
        let edited = m
            .replace("[diffusion]\n", "[diffusion]\ntext_dropout = 0.5\n")
            .replace(
                "[train_control]\nsteps = 4\nbatch_size = 4\n",
                "[train_control]\nsteps = 6\nbatch_size = 8\n",
            );
        assert_ne!(edited, m);
        edited
    });
    let cfg = config.to_str().unwrap();
    let runs = dir.path().join("runs");
    let vae = runs.join("vae");
    let stage = |extra: &[&str]| {
        let mut a = vec!["--config", cfg, "--data", root_s];
        a.extend_from_slice(extra);
        a.iter().map(|s| s.to_string()).collect::<Vec<_>>()
    };
    let vae_args = stage(&["--run", vae.to_str().unwrap()]);
    let mut a: Vec<&str> = vec!["train-vae"];
    a.extend(vae_args.iter().map(String::as_str));
    assert_ok(&s2a(&a));
    let mld_args = stage(&["--vae", vae.to_str().unwrap(), "--samples-per-word", "1"]);
    let mld_args: Vec<&str> = mld_args.iter().map(String::as_str).collect();
    let sample = |run: &std::path::Path| {
        let out = run.join("samples");
        let r = run.to_str().unwrap();
        let o = out.to_str().unwrap();
        assert_ok(&s2a(&[
            "sample", "--run", r, "--frames", "20", "--out", o, "kick",
        ]));
        out.join("kick_00.joints.npy")
    };
    assert_resume_is_exact("train-mld", &mld_args, &runs, "2", sample);
    // the resumed steps dropped texts
    let csv = std::fs::read_to_string(runs.join("train-mld-split/metrics.csv")).unwrap();
    let dropped: Vec<f64> = csv
        .lines()
        .skip(3)
        .map(|l| l.split(',').nth(3).unwrap().parse().unwrap())
        .collect();
    assert!(dropped.iter().any(|&d| d > 0.0), "{csv}");
    let mld = runs.join("train-mld-whole");
    let control_args = stage(&["--mld", mld.to_str().unwrap()]);
    let control_args: Vec<&str> = control_args.iter().map(String::as_str).collect();
    let windows = {
        let probe = runs.join("probe");
        let mut a = vec![
            "train-control",
            "--run",
            probe.to_str().unwrap(),
            "--stop-after",
            "1",
        ];
        a.extend_from_slice(&control_args);
        let out = s2a(&a);
        assert_ok(&out);
        let stdout = String::from_utf8_lossy(&out.stdout).to_string();
        let n: usize = stdout
            .split(" training windows")
            .next()
            .and_then(|s| s.rsplit(", ").next())
            .and_then(|s| s.parse().ok())
            .unwrap_or_else(|| panic!("{stdout}"));
        n
    };
    // interrupted at step 3 (24 windows) inside the first epoch, which ends before step 6
    assert!(24 < windows && windows < 48, "{windows} training windows");
    let evaluate = |run: &std::path::Path| {
        let r = run.to_str().unwrap();
        assert_ok(&s2a(&[
            "evaluate",
            "--run",
            r,
            "--max-cases",
            "8",
            "--pictures",
            "0",
        ]));
        run.join("eval_average_test.json")
    };
    assert_resume_is_exact("train-control", &control_args, &runs, "3", evaluate);
}

/// `train-tmr` on a micro dataset: a resumed run equals an uninterrupted one, the test
/// report scores every test segment in both directions beside chance, and bad settings are
/// named.
#[test]
fn train_tmr_resumes_exactly_and_reports_retrieval_beside_chance() {
    let dir = tempfile::tempdir().unwrap();
    let root = mirrored_dataset(dir.path(), "20", "5");
    let root_s = root.to_str().unwrap();
    let (config, _) = micro_config(dir.path(), "micro.toml", |m| m);
    let cfg = config.to_str().unwrap();
    let runs = dir.path().join("runs");
    let args = ["--config", cfg, "--data", root_s];
    let report = |run: &std::path::Path| run.join("retrieval_test.json");
    assert_resume_is_exact("train-tmr", &args, &runs, "5", report);
    let run = runs.join("train-tmr-whole");
    let csv = std::fs::read_to_string(run.join("metrics.csv")).unwrap();
    assert!(
        csv.starts_with("step,lr,loss,recons,kl,latent,contrastive"),
        "{csv}"
    );
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(report(&run)).unwrap()).unwrap();
    let pairs = r["pairs"].as_u64().unwrap();
    assert!(pairs > 0, "{r}");
    let whole = &r["whole"];
    assert_eq!(whole["scores"]["candidates"].as_u64(), Some(pairs));
    let chance = whole["chance"]["median_rank"].as_f64().unwrap();
    assert!((chance - (pairs as f64 + 1.0) / 2.0).abs() < 1e-9, "{r}");
    for direction in ["text_to_motion", "motion_to_text"] {
        let recall: Vec<f64> = whole["scores"][direction]["recall"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert_eq!(recall.len(), 5);
        assert!(
            recall.windows(2).all(|w| w[0] <= w[1]),
            "{direction}: {recall:?}"
        );
        assert!(recall.iter().all(|&x| (0.0..=100.0).contains(&x)));
    }
    let (bad, _) = micro_config(dir.path(), "bad.toml", |m| {
        format!("{m}\n[tmr_loss]\ntemperature = 0.0\n")
    });
    let out = s2a(&[
        "train-tmr",
        "--config",
        bad.to_str().unwrap(),
        "--data",
        root_s,
        "--run",
        dir.path().join("runs/bad").to_str().unwrap(),
    ]);
    assert_fails_with(out, &["bad.toml", "tmr_loss.temperature 0", "τ > 0"]);
    select_keyposes(dir.path(), &root, &run);
}

/// `select-keyposes` with the micro TMR `tmr` on the dataset `root`: one row per (segment,
/// caption) of the split with `W` consecutive candidates inside the segment, scored against
/// `synth`'s ground truth; an interrupted run (a partial table) resumes to the same table;
/// an existing table, a window longer than every segment and a missing run are refused.
fn select_keyposes(dir: &std::path::Path, root: &std::path::Path, tmr: &std::path::Path) {
    let out = dir.join("selected.csv");
    let select = |extra: &[&str]| {
        let mut a = vec![
            "select-keyposes",
            root.to_str().unwrap(),
            "--tmr",
            tmr.to_str().unwrap(),
            "--split",
            "test",
            "--window",
            "8",
            "--stride",
            "3",
            "--out",
            out.to_str().unwrap(),
        ];
        a.extend_from_slice(extra);
        s2a(&a)
    };
    let truth = root.join("keyposes.csv");
    assert_ok(&select(&["--truth", truth.to_str().unwrap()]));
    let rows = data::KeyposeTable::read_rows(&out).unwrap();
    let test = data::MotionDataset::load(root, "test", &Default::default()).unwrap();
    let pairs: usize = test.segments.iter().map(|s| s.captions.len()).sum();
    assert_eq!(rows.len(), pairs);
    for r in &rows {
        let frames: Vec<usize> = r.frames.split(' ').map(|f| f.parse().unwrap()).collect();
        assert_eq!(
            frames,
            (r.window_start..r.window_end).collect::<Vec<_>>(),
            "{r:?}"
        );
        assert_eq!(r.window_end - r.window_start, 8);
    }
    let report: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("selected.csv.report.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(report["rows"].as_u64(), Some(pairs as u64));
    let hit = |who: &str| report[who]["hit_rate"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&hit("tmr")), "{report}");
    // the baselines against what they must give on this truth: the middle frame's window
    // (8 frames centred on the segment's middle) hits exactly where it holds the true frame;
    // a random window holds it with probability (windows holding it) / (windows)
    let truth_table = data::KeyposeTable::read(&truth).unwrap();
    let lengths: std::collections::HashMap<(String, usize), usize> = test
        .segments
        .iter()
        .flat_map(|s| {
            let id = test.motions[s.motion].id.clone();
            s.captions
                .iter()
                .map(move |c| ((id.clone(), c.index), s.frames()))
        })
        .collect();
    let (mut middle, mut random, mut scored) = (0usize, 0.0f64, 0usize);
    let mut middle_errors = Vec::new();
    for r in &rows {
        let Some(entry) = truth_table.get(&r.id, r.caption_index) else {
            continue;
        };
        let (t, frames, w) = (
            entry.frames[0],
            lengths[&(r.id.clone(), r.caption_index)],
            8,
        );
        let m = (frames / 2).saturating_sub(w / 2).min(frames - w);
        middle += usize::from((m..m + w).contains(&t));
        middle_errors.push((frames / 2).abs_diff(t));
        let holding = (0..=frames - w)
            .filter(|s| (*s..*s + w).contains(&t))
            .count();
        random += holding as f64 / (frames - w + 1) as f64;
        scored += 1;
    }
    assert_eq!(report["rows"].as_u64(), Some(scored as u64));
    let n = scored as f64;
    assert!(
        (hit("middle_frame") - middle as f64 / n).abs() < 1e-12,
        "middle frame: {report}"
    );
    // its candidate is the middle frame itself: the median distance to the true frame
    middle_errors.sort_unstable();
    let k = middle_errors.len() / 2;
    let median = match middle_errors.len() % 2 {
        1 => middle_errors[k] as f64,
        _ => (middle_errors[k - 1] + middle_errors[k]) as f64 / 2.0,
    };
    assert_eq!(
        report["middle_frame"]["median_frame_error"].as_f64(),
        Some(median),
        "{report}"
    );
    let p = random / n;
    let sigma = (p * (1.0 - p) / n).sqrt();
    assert!(
        (hit("random_window") - p).abs() <= 4.0 * sigma + 1e-9,
        "random window against its expectation {p} ± {sigma}: {report}"
    );
    // resume: the first rows as the partial table of a killed run
    let whole = std::fs::read_to_string(&out).unwrap();
    let partial: String = whole.lines().take(4).map(|l| format!("{l}\n")).collect();
    std::fs::write(dir.join("selected.csv.partial"), partial).unwrap();
    assert_fails_with(select(&[]), &["selected.csv", "--force"]);
    assert_ok(&select(&["--force"]));
    assert_eq!(std::fs::read_to_string(&out).unwrap(), whole);
    assert!(!dir.join("selected.csv.partial").exists());
    let long = s2a(&[
        "select-keyposes",
        root.to_str().unwrap(),
        "--tmr",
        tmr.to_str().unwrap(),
        "--window",
        "100000",
        "--out",
        dir.join("long.csv").to_str().unwrap(),
    ]);
    assert_fails_with(long, &["shorter than the 100000-frame window"]);
    let missing = s2a(&[
        "select-keyposes",
        root.to_str().unwrap(),
        "--tmr",
        dir.join("nowhere").to_str().unwrap(),
        "--out",
        dir.join("nowhere.csv").to_str().unwrap(),
    ]);
    assert_fails_with(missing, &["nowhere", "not a train-tmr run"]);
}

#[test]
fn a_locked_run_refuses_a_second_process_and_a_killed_holder_frees_it() {
    let dir = tempfile::tempdir().unwrap();
    let root = mirrored_dataset(dir.path(), "40", "2");
    // long enough to be killed mid-run, before its first checkpoint
    let (config, _) = micro_config(dir.path(), "long.toml", |m| {
        m.replacen("steps = 200", "steps = 1000000", 1).replacen(
            "checkpoint_every = 100",
            "checkpoint_every = 500000",
            1,
        )
    });
    let run = dir.path().join("runs/vae");
    let args = |extra: &[&str]| -> Vec<String> {
        let (config, root, run) = (config.to_str(), root.to_str(), run.to_str());
        let mut a = vec!["train-vae", "--config", config.unwrap()];
        a.extend(["--data", root.unwrap(), "--run", run.unwrap()]);
        a.extend(extra);
        a.into_iter().map(String::from).collect()
    };
    let mut holder = command(&args(&[]))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let pid = holder.id().to_string();
    let lock = run.join("lock");
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    while std::fs::read_to_string(&lock).map_or(true, |s| s.trim() != pid) {
        assert!(std::time::Instant::now() < deadline, "no lock taken");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    // wait until it trains, so that it holds the lock for good
    while !std::fs::read_to_string(run.join("train.log")).is_ok_and(|s| s.contains("started")) {
        assert!(
            std::time::Instant::now() < deadline,
            "the holder never started"
        );
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let second = s2a(&args(&["--resume"]));
    assert_fails_with(second, &[&format!("in use by process {pid}")]);
    holder.kill().unwrap(); // SIGKILL: the lock file stays behind with the dead pid
    holder.wait().unwrap();
    assert_eq!(std::fs::read_to_string(&lock).unwrap().trim(), pid);
    assert_ok(&s2a(&args(&["--resume", "--stop-after", "2"])));
    let csv = std::fs::read_to_string(run.join("metrics.csv")).unwrap();
    assert_eq!(csv.lines().count(), 3, "{csv}");
}

/// A storyboard of micro clips: frame 0 walks along a pelvis stroke from its keypose, frame 1
/// (an untrained action, free text) ends in a head stroke, frame 2 is an editing-loop frame
/// with a 3D pelvis path.
fn micro_storyboard() -> serde_json::Value {
    let keypose = serde_json::json!({
        "pelvis": [128, 150], "spine1": [128, 135], "neck": [128, 100], "head": [128, 85],
        "left_hip": [138, 152], "right_hip": [118, 152], "left_knee": [140, 190],
        "right_knee": [116, 190], "left_ankle": [141, 228], "right_ankle": [115, 228],
        "left_collar": [136, 102], "right_collar": [120, 102], "left_elbow": [150, 128],
        "right_elbow": [106, 128], "left_wrist": [152, 150], "right_wrist": [104, 150]
    });
    let path: Vec<[f32; 3]> = (0..20).map(|f| [0.0, 0.9, 0.02 * f as f32]).collect();
    serde_json::json!({ "frames": [
        { "action": "walk", "canvas": {"width": 256, "height": 256}, "keypose": keypose,
          "trajectories": [{"joint": "pelvis", "points": [[128, 150], [200, 150]], "span": "clip"}],
          "frames": 20, "camera": {"pitch_deg": 10, "yaw_deg": 0, "scale": 1} },
        { "action": "spins around", "canvas": {"width": 256, "height": 256}, "keypose": keypose,
          "trajectories": [{"joint": "head", "points": [[128, 85], [128, 60]], "span": {"end": {"frames": 8}}}],
          "frames": 18, "seed": 7 },
        { "action": "walk", "canvas": {"width": 256, "height": 256},
          "trajectories_3d": [{"joint": "pelvis", "points": path, "span": "clip"}], "frames": 20 }
    ]})
}

/// `s2a animate` on the micro mapper `align`: three clips blended at two junctions, every
/// export present and consistent (the joints' and the BVH's frames, the GIF's frames, the
/// record's ranges), the free-text warning, and bad storyboards refused by frame and field
/// with nothing written.
fn animate_storyboards(dir: &std::path::Path, align: &std::path::Path) {
    let board = dir.join("board.json");
    std::fs::write(&board, micro_storyboard().to_string()).unwrap();
    let out = dir.join("animation");
    let animate_args = |board: &std::path::Path, out: &std::path::Path, extra: &[&str]| {
        let mut a = vec![
            "animate".to_string(),
            board.display().to_string(),
            "--align".into(),
            align.display().to_string(),
            "--out".into(),
            out.display().to_string(),
            "--transition".into(),
            "8".into(),
        ];
        a.extend(extra.iter().map(|e| e.to_string()));
        a
    };
    let animate = |board: &std::path::Path, out: &std::path::Path, extra: &[&str]| {
        s2a(&animate_args(board, out, extra))
    };
    let run = animate(&board, &out, &[]);
    assert_ok(&run);
    // runs record absolute paths (the text encoder, the data, the linked runs), so the same
    // command from another folder animates the same clips
    let elsewhere = dir.join("animation_elsewhere");
    let moved = command(&animate_args(&board, &elsewhere, &[]))
        .current_dir(dir)
        .output()
        .unwrap();
    assert_ok(&moved);
    for name in [
        "animation.features.npy",
        "animation.joints.npy",
        "animation.bvh",
    ] {
        assert!(
            std::fs::read(out.join(name)).unwrap() == std::fs::read(elsewhere.join(name)).unwrap(),
            "{name} differs when animated from {}",
            dir.display()
        );
    }
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        stderr.contains(
            "frame 1: action \"spins around\" is not a trained word; encoded as free text"
        ),
        "{stderr}"
    );
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        stdout.contains("3 clips, 58 frames") && stdout.contains("per junction"),
        "{stdout}"
    );
    let record: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("animation.json")).unwrap())
            .unwrap();
    assert_eq!(record["frames"], 58);
    let ranges: Vec<_> = record["clips"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["frames"].clone())
        .collect();
    assert_eq!(
        ranges,
        vec![
            serde_json::json!([0, 20]),
            serde_json::json!([20, 38]),
            serde_json::json!([38, 58])
        ]
    );
    assert_eq!(
        record["clips"][1]["keypose_frame"], 37,
        "the head stroke ends in the keypose"
    );
    assert_eq!(record["clips"][2]["source"], "3d");
    assert_eq!(
        record["junctions"][0]["frames"],
        serde_json::json!([16, 24])
    );
    assert_eq!(
        record["junctions"][1]["text"],
        "spins around and then walks"
    );
    for j in record["junctions"].as_array().unwrap() {
        let g = j["g_m"].as_array().unwrap();
        assert!(
            g[0].as_f64().unwrap().is_finite() && g[1].as_f64().unwrap().is_finite(),
            "{j}"
        );
    }
    let joints = motion::io::read_joints(&out.join("animation.joints.npy")).unwrap();
    assert_eq!(joints.len(), 58);
    let features = motion::io::read_features(&out.join("animation.features.npy")).unwrap();
    assert_eq!(features.len(), 58);
    let bvh = std::fs::read_to_string(out.join("animation.bvh")).unwrap();
    assert!(
        bvh.starts_with("HIERARCHY\nROOT pelvis")
            && bvh.contains("Frames: 58\nFrame Time: 0.050000")
    );
    assert_eq!(
        bvh.lines()
            .filter(|l| l.trim_start().starts_with("JOINT"))
            .count(),
        21
    );
    let mut gif = gif::DecodeOptions::new()
        .read_info(std::fs::File::open(out.join("animation.gif")).unwrap())
        .unwrap();
    let mut gif_frames = 0;
    while gif.read_next_frame().unwrap().is_some() {
        gif_frames += 1;
    }
    assert_eq!(gif_frames, 58);
    for f in ["animation_sheet.png", "storyboard.json"] {
        assert!(out.join(f).is_file(), "{f}");
    }
    // the editing loop: clip 0's pelvis moved at its frame 10 and regenerated through the 3D
    // path; clip 1's own frames (outside both transitions) come back unchanged
    let edited = dir.join("animation_edited");
    let run = s2a(&[
        "animate",
        "--edit",
        out.to_str().unwrap(),
        "--clip",
        "0",
        "--move",
        "pelvis:10:0.3,0,0.2",
        "--align",
        align.to_str().unwrap(),
        "--out",
        edited.to_str().unwrap(),
        "--transition",
        "8",
    ]);
    assert_ok(&run);
    assert!(edited.join("edit.png").is_file());
    let record: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(edited.join("animation.json")).unwrap())
            .unwrap();
    assert_eq!(record["edited_clip"], 0);
    assert_eq!(record["clips"][0]["source"], "3d");
    let edited_board: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(edited.join("storyboard.json")).unwrap())
            .unwrap();
    let path = &edited_board["frames"][0]["trajectories_3d"][0];
    assert_eq!(path["joint"], "pelvis");
    let before = motion::recover_from_ric(&features[0..20]);
    let moved = path["points"][10].as_array().unwrap();
    for (c, offset) in [0.3, 0.0, 0.2].iter().enumerate() {
        let got = moved[c].as_f64().unwrap();
        assert!(
            (got - (before[10][0][c] as f64 + offset)).abs() < 1e-4,
            "{path}"
        );
    }
    let after = motion::io::read_features(&edited.join("animation.features.npy")).unwrap();
    assert_eq!(
        after[24..34],
        features[24..34],
        "clip 1 unchanged outside the transitions"
    );
    assert_ne!(after[0..16], features[0..16], "clip 0 regenerated");
    // the control run given beside the align run must be its own
    assert_fails_with(
        animate(
            &board,
            &dir.join("other"),
            &["--control", align.to_str().unwrap()],
        ),
        &["is not the control run of --align"],
    );
    // bad storyboards: named by frame and field, and no output folder appears
    let bad = |edit: &dyn Fn(&mut serde_json::Value), parts: &[&str]| {
        let mut b = micro_storyboard();
        edit(&mut b);
        let file = dir.join("bad.json");
        std::fs::write(&file, b.to_string()).unwrap();
        let target = dir.join("bad_animation");
        assert_fails_with(animate(&file, &target, &[]), parts);
        assert!(!target.exists(), "nothing written for {parts:?}");
    };
    bad(
        &|b| b["frames"][1]["keypose"]["left_hnad"] = serde_json::json!([1, 1]),
        &["frame 1", "keypose.left_hnad", "unknown joint"],
    );
    bad(
        &|b| b["frames"][0]["trajectories"][0]["points"] = serde_json::json!([]),
        &["frame 0", "trajectories[0].points", "at least one point"],
    );
    bad(
        &|b| b["frames"][0]["trajectories"][0]["points"][1] = serde_json::json!([300, 10]),
        &[
            "frame 0",
            "trajectories[0].points[1]",
            "off the 256×256 canvas",
        ],
    );
    bad(
        &|b| b["frames"][2]["frames"] = serde_json::json!(12),
        &["frame 2", "frames", "at least 16"],
    );
    bad(
        &|b| {
            b["frames"][0]["trajectories"][0]["span"] =
                serde_json::json!({"frames": {"first": 10, "last": 25}})
        },
        &["frame 0", "trajectories[0].span"],
    );
    bad(
        &|b| b["frames"][0]["frames"] = serde_json::json!(40),
        &["frame 0", "frames", "longer than the 23 frames"],
    );
    let broken = dir.join("broken.json");
    std::fs::write(&broken, "{\"frames\": [\n  {\"action\": NaN}]}").unwrap();
    assert_fails_with(
        animate(&broken, &dir.join("bad_animation"), &[]),
        &["broken.json:2:"],
    );
}

/// `s2a blending` on the micro runs: Table A4's five rows on held-out composites, finite, the
/// interpolations without jerk inside the gap, and bad settings named.
fn blending_table(dir: &std::path::Path, align: &std::path::Path, evaluator: &std::path::Path) {
    let out = dir.join("table_a4");
    let run = |half: &str, gap: &str| {
        s2a(&[
            "blending",
            "--align",
            align.to_str().unwrap(),
            "--evaluator",
            evaluator.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--cases",
            "3",
            "--half",
            half,
            "--gap",
            gap,
            "--bootstrap",
            "5",
        ])
    };
    assert_ok(&run("10", "8"));
    let md = std::fs::read_to_string(out.join("table_a4.md")).unwrap();
    // the header names the window actually used: 2 × --half
    assert!(md.contains("the middle 8 of 20 frames"), "{md}");
    for row in [
        "| Ground truth |",
        "| SQUAD |",
        "| Linear |",
        "| DoubleTake-style |",
        "| Ours |",
        "Orderings of the paper (ours lowest):",
        "- AUJ: Ours < DoubleTake-style: **",
    ] {
        assert!(md.contains(row), "{md}");
    }
    let rows: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("table_a4.json")).unwrap()).unwrap();
    for r in rows.as_array().unwrap() {
        for key in ["fid", "auj", "pj"] {
            assert!(r[key]["value"].as_f64().unwrap().is_finite(), "{r}");
        }
    }
    assert!(
        rows[0]["fid"]["value"].as_f64().unwrap().abs() < 1e-6,
        "the truth against itself"
    );
    assert!(
        rows[2]["pj"]["value"].as_f64().unwrap() < 1e-3,
        "a linear blend has no jerk inside the gap"
    );
    assert_fails_with(run("30", "8"), &["longer than the VAE's"]);
    assert_fails_with(run("10", "2"), &["--gap 2"]);
}

/// `s2a serve` on the micro mapper `align`: the page, the words, a storyboard animated end to
/// end through the queue, the editing loop, and the refusals (bad JSON and fields named, an
/// oversized body, paths that would leave their folders).
fn serve_api(dir: &std::path::Path, align: &std::path::Path) {
    use browser::http;
    let jobs = dir.join("jobs");
    let (mut server, addr) = common::spawn_serve(
        &[
            "serve",
            "--align",
            align.to_str().unwrap(),
            "--port",
            "0",
            "--jobs",
            jobs.to_str().unwrap(),
        ],
        // each clip waits 300 ms first, so that the browser sees the clips stream in
        &[("S2A_SLOW_AT", "animate-clip:300")],
    );
    assert!(
        addr.starts_with("127.0.0.1:"),
        "loopback by default: {addr}"
    );
    let text = |(code, body): (u16, Vec<u8>)| (code, String::from_utf8_lossy(&body).to_string());
    let (code, page) = text(http(&addr, "GET", "/", b""));
    assert!(
        code == 200 && page.contains("Storyboard editor"),
        "{code} {page}"
    );
    assert_eq!(http(&addr, "GET", "/static/editor.js", b"").0, 200);
    let (code, words) = text(http(&addr, "GET", "/api/words", b""));
    assert!(code == 200 && words.contains("\"walk\""), "{words}");
    // refusals
    let (code, e) = text(http(
        &addr,
        "POST",
        "/api/animate",
        b"{\"frames\": [\n {\"action\": NaN}]}",
    ));
    assert!(code == 400 && e.contains("storyboard:2:"), "{code} {e}");
    let mut bad = micro_storyboard();
    bad["frames"][1]["keypose"]["left_hnad"] = serde_json::json!([1, 1]);
    let (code, e) = text(http(
        &addr,
        "POST",
        "/api/animate",
        bad.to_string().as_bytes(),
    ));
    assert!(
        code == 400 && e.contains("frame 1") && e.contains("keypose.left_hnad"),
        "{code} {e}"
    );
    let huge = vec![b' '; 2 << 20];
    assert_eq!(http(&addr, "POST", "/api/animate", &huge).0, 413);
    for path in [
        "/static/..%2F..%2FCargo.toml",
        "/static/../Cargo.toml",
        "/api/jobs/0/files/..%2F..%2FCargo.toml",
        "/api/jobs/0/files/board.json",
    ] {
        assert_eq!(http(&addr, "GET", path, b"").0, 404, "{path}");
    }
    // two jobs: one runs, the other queues; both finish
    let submit = |body: &serde_json::Value| -> u64 {
        let (code, r) = text(http(
            &addr,
            "POST",
            "/api/animate",
            body.to_string().as_bytes(),
        ));
        assert_eq!(code, 200, "{r}");
        serde_json::from_str::<serde_json::Value>(&r).unwrap()["job"]
            .as_u64()
            .unwrap()
    };
    let status = |id: u64| -> serde_json::Value {
        serde_json::from_str(&text(http(&addr, "GET", &format!("/api/jobs/{id}"), b"")).1).unwrap()
    };
    let (first, second) = (submit(&micro_storyboard()), submit(&micro_storyboard()));
    let early = status(second);
    assert!(
        early["state"] == "queued" || status(first)["state"] == "done",
        "{early}"
    );
    let wait = |id: u64| -> serde_json::Value {
        for _ in 0..1200 {
            let s = status(id);
            match s["state"].as_str() {
                Some("done") => return s,
                Some("failed") => panic!("job {id}: {s}"),
                _ => std::thread::sleep(std::time::Duration::from_millis(100)),
            }
        }
        panic!("job {id} did not finish");
    };
    let done = wait(first);
    assert_eq!(done["record"]["frames"], 58);
    wait(second);
    let (code, gif) = http(
        &addr,
        "GET",
        &format!("/api/jobs/{first}/files/animation.gif"),
        b"",
    );
    assert!(code == 200 && gif.starts_with(b"GIF89a"), "{code}");
    // the editing loop through the API
    let edit = serde_json::json!({"clip": 0, "moves": ["pelvis:10:0.2,0,0"]});
    let (code, r) = text(http(
        &addr,
        "POST",
        &format!("/api/jobs/{first}/edit"),
        edit.to_string().as_bytes(),
    ));
    assert_eq!(code, 200, "{r}");
    let id = serde_json::from_str::<serde_json::Value>(&r).unwrap()["job"]
        .as_u64()
        .unwrap();
    assert_eq!(wait(id)["record"]["edited_clip"], 0);
    // a real browser: drag a joint, draw a stroke, Animate; the clips stream in (each clip
    // waits 300 ms, S2A_SLOW_AT) and the player ends on the whole animation
    if let Some(b) = browser::Browser::start() {
        let png = dir.join("editor.png");
        let started = std::time::Instant::now();
        let drive = browser::drive_editor(&b, &format!("http://{addr}/"), Some(20), &png);
        assert_eq!(drive.frames, 60, "three 20-frame clips");
        // two workers generate the first two clips side by side: the player starts with
        // one or two of them, before the third
        assert!(
            matches!(drive.counts.first(), Some(20 | 40)),
            "the first clip was shown before the last was generated: {:?}",
            drive.counts
        );
        assert!(drive.first_clip_ms < drive.whole_ms, "{}", drive.whole_ms);
        assert!(std::fs::read(&png).unwrap().starts_with(b"\x89PNG"));
        // S2A_EDITOR_PNG=docs/results/editor.png keeps the screenshot (the docs' picture)
        if let Some(keep) = std::env::var_os("S2A_EDITOR_PNG") {
            std::fs::copy(&png, repo().join(keep)).unwrap();
        }
        eprintln!(
            "browser test: frame counts shown {:?}, first clip {} ms, whole {} ms, {:.1} s in all",
            drive.counts,
            drive.first_clip_ms,
            drive.whole_ms,
            started.elapsed().as_secs_f64()
        );
    }
    let bad_move = serde_json::json!({"clip": 0, "moves": ["tail:1:0,0,0"]});
    let (code, e) = text(http(
        &addr,
        "POST",
        &format!("/api/jobs/{first}/edit"),
        bad_move.to_string().as_bytes(),
    ));
    assert!(code == 400 && e.contains("unknown joint"), "{code} {e}");
    let _ = server.kill();
    let _ = server.wait();
}

/// The README's editor screenshot against a server already running (`S2A_EDITOR_URL`, e.g.
/// `s2a serve --align runs/tiny-align`), written to `S2A_EDITOR_PNG` (default
/// `docs/results/editor.png`): `S2A_EDITOR_URL=http://127.0.0.1:8080/ cargo test --test cli
/// editor_screenshot -- --ignored --nocapture`.
#[test]
#[ignore = "needs a running s2a serve (S2A_EDITOR_URL)"]
fn editor_screenshot() {
    let Ok(url) = std::env::var("S2A_EDITOR_URL") else {
        eprintln!("SKIPPED: set S2A_EDITOR_URL to a running s2a serve");
        return;
    };
    let png = std::env::var("S2A_EDITOR_PNG").unwrap_or_else(|_| "docs/results/editor.png".into());
    let Some(b) = browser::Browser::start() else {
        return;
    };
    let d = browser::drive_editor(&b, &url, None, std::path::Path::new(&png));
    eprintln!(
        "editor: {} frames (shown as {:?}), first clip {} ms, whole {} ms → {png}",
        d.frames, d.counts, d.first_clip_ms, d.whole_ms
    );
}

/// Every float parameter of `module` with its path (`encoder.blocks.0.self_attn.key.bias`).
fn parameters<M: burn::module::Module>(module: &M) -> Vec<(String, Vec<f32>)> {
    #[derive(Default)]
    struct Collect {
        path: Vec<String>,
        out: Vec<(String, Vec<f32>)>,
    }
    impl burn::module::ModuleVisitor for Collect {
        fn enter_module(&mut self, name: &str, _container: &str) {
            self.path.push(name.to_string());
        }
        fn exit_module(&mut self, _name: &str, _container: &str) {
            self.path.pop();
        }
        fn visit_float<const D: usize>(
            &mut self,
            param: &burn::module::Param<burn::prelude::Tensor<D>>,
        ) {
            let v = param.val().into_data().convert::<f32>();
            let values = v.as_slice::<f32>().unwrap().to_vec();
            self.out.push((self.path.join("."), values));
        }
    }
    let mut c = Collect::default();
    module.visit(&mut c);
    c.out
}

/// `shards = 2` computes every batch of train-vae, train-mld and train-control (both of its
/// phases) in two shards at once, with dropout on: a second run repeats the first to the bit,
/// and the VAE learns; train-align, whose loss is contrastive over the batch, refuses to split.
#[test]
fn split_batches_repeat_to_the_bit() {
    let dir = tempfile::tempdir().unwrap();
    let root = mirrored_dataset(dir.path(), "24", "5");
    let root_s = root.to_str().unwrap();
    let (config, _) = micro_config(dir.path(), "micro.toml", |m| {
        let m = m
            .replace(
                "[train_vae]\nsteps = 200\n",
                "[train_vae]\nsteps = 30\nshards = 2\n",
            )
            .replace("[train_mld]\n", "[train_mld]\nshards = 2\n")
            .replace("[train_control]\n", "[train_control]\nshards = 2\n")
            .replace("[train_align]\n", "[train_align]\nshards = 2\n")
            // both phases of the control training: ControlNet alone, then every branch
            .replace("[control]\n", "[control]\ncontrolnet_first_steps = 2\n");
        assert_eq!(m.matches("shards = 2").count(), 4);
        assert_eq!(m.matches("controlnet_first_steps = 2").count(), 1);
        assert!(m.contains("dropout = 0.1"));
        m
    });
    let cfg = config.to_str().unwrap();
    // trains stage `args[0]` into run `name`; its final weights and losses
    let train = |name: &str, args: &[&str]| {
        let run = dir.path().join(name);
        let mut a = vec![args[0], "--config", cfg, "--data", root_s, "--run"];
        a.push(run.to_str().unwrap());
        a.extend_from_slice(&args[1..]);
        let out = s2a(&a);
        assert_ok(&out);
        let log = std::fs::read_to_string(run.join("train.log")).unwrap();
        assert!(log.contains("in 2 shards"), "{log}");
        let weights = std::fs::read(run.join("checkpoint/model.bpk")).unwrap();
        let losses = logged_losses(&run);
        (run, weights, losses)
    };
    let (vae, vae_weights, vae_losses) = train("vae-a", &["train-vae"]);
    let (_, again, again_losses) = train("vae-b", &["train-vae"]);
    assert!(vae_weights == again && vae_losses == again_losses);
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (first, last) = (mean(&vae_losses[..5]), mean(&vae_losses[25..]));
    assert!(
        last < 0.9 * first,
        "the VAE's loss went from {first} to {last}"
    );
    let vae_s = vae.to_str().unwrap();
    let mld_args = ["train-mld", "--vae", vae_s, "--samples-per-word", "1"];
    let (mld, mld_weights, mld_losses) = train("mld-a", &mld_args);
    let (_, again, again_losses) = train("mld-b", &mld_args);
    assert!(mld_weights == again && mld_losses == again_losses);
    let mld_s = mld.to_str().unwrap();
    let control_args = ["train-control", "--mld", mld_s];
    let (control, control_weights, control_losses) = train("control-a", &control_args);
    let (_, again, again_losses) = train("control-b", &control_args);
    assert!(control_weights == again && control_losses == again_losses);
    assert!(control_losses.iter().all(|l| l.is_finite()));
    // train-align's contrastive loss is over the whole batch: it refuses to split it
    let run = dir.path().join("align");
    let out = s2a(&[
        "train-align",
        "--config",
        cfg,
        "--data",
        root_s,
        "--run",
        run.to_str().unwrap(),
        "--control",
        control.to_str().unwrap(),
    ]);
    assert_fails_with(out, &["trains its batches whole"]);
}

/// Weights with their paths and the logged losses of a training run.
type Trained = (Vec<(String, Vec<f32>)>, Vec<f64>);

/// Asserts that `two` trained the weights of `one` within `bound` and logged its losses within
/// 1e-5 relative. Attention key biases get a zero gradient in exact arithmetic (softmax ignores
/// a shift shared by every key), so AdamW's first steps move them by ±lr on rounding noise in
/// either run: for them, at most 2 · `lr` · `steps` apart.
fn assert_trained_alike(one: &Trained, two: &Trained, bound: f32, lr: f32, steps: usize) {
    let ((one, one_losses), (two, two_losses)) = (one, two);
    assert_eq!(one.len(), two.len());
    assert_eq!(one_losses.len(), two_losses.len());
    let (mut worst, mut worst_key_bias, mut key_biases) = (0.0f32, 0.0f32, 0);
    let mut worst_at = String::new();
    for ((path, a), (path_b, b)) in one.iter().zip(two) {
        assert_eq!(path, path_b);
        let d = a
            .iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0f32, f32::max);
        if path.ends_with("key.bias") {
            key_biases += 1;
            worst_key_bias = worst_key_bias.max(d);
        } else if d > worst {
            (worst, worst_at) = (d, path.clone());
        }
    }
    assert!(key_biases > 0 && one.len() > 2 * key_biases);
    assert!(
        worst <= bound,
        "weights differ by up to {worst}, in {worst_at}"
    );
    assert!(
        worst_key_bias <= 2.0 * lr * steps as f32,
        "key biases: {worst_key_bias}"
    );
    for (a, b) in one_losses.iter().zip(two_losses) {
        assert!(
            (a - b).abs() <= 1e-5 * a.abs().max(1.0),
            "losses {a} and {b}"
        );
    }
}

/// The losses column of a run's `metrics.csv`.
fn logged_losses(run: &std::path::Path) -> Vec<f64> {
    std::fs::read_to_string(run.join("metrics.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(2).unwrap().parse().unwrap())
        .collect()
}

/// A micro dataset in `dir` and `micro.toml` with dropout off (its masks are drawn per shard
/// and per device; every other draw is per sample) and four VAE steps, edited further by
/// `more`: the dataset's root and the config's path.
fn micro_without_dropout(
    dir: &std::path::Path,
    more: impl FnOnce(String) -> String,
) -> (std::path::PathBuf, std::path::PathBuf) {
    let root = mirrored_dataset(dir, "24", "5");
    let (config, _) = micro_config(dir, "micro.toml", |m| {
        let m = m
            .replacen("dropout = 0.1", "dropout = 0.0", 1)
            .replace("[train_vae]\nsteps = 200\n", "[train_vae]\nsteps = 4\n");
        assert!(m.contains("layers = 3\ndropout = 0.0\n") && m.contains("steps = 4\n"));
        more(m)
    });
    (root, config)
}

/// With dropout off and crops of one length, train-vae in two shards trains the weights of
/// one shard: every posterior draw is per sample, whole or split.
#[test]
fn train_vae_in_two_shards_gives_the_weights_of_one() {
    let dir = tempfile::tempdir().unwrap();
    let (root, config) = micro_without_dropout(dir.path(), |m| {
        let m = m.replace("crop_min_frames = 20\n", "crop_min_frames = 24\n");
        assert!(m.contains("crop_min_frames = 24\ncrop_max_frames = 24\n"));
        m
    });
    let (root_s, cfg) = (root.to_str().unwrap(), config.to_str().unwrap());
    let train = |name: &str, devices: &[&str]| {
        let run = dir.path().join(name);
        let mut a = vec!["train-vae", "--config", cfg, "--data", root_s, "--run"];
        a.push(run.to_str().unwrap());
        a.extend_from_slice(devices);
        assert_ok(&s2a(&a));
        let device = model::Backend::Flex.device();
        let vae = experiments::shared::artifacts::VaeRun::load(&run, &device).unwrap();
        (parameters(&vae.vae), logged_losses(&run))
    };
    let one = train("one", &[]);
    assert_eq!(one.1.len(), 4);
    let two = train("two", &["--devices", "flex,flex"]);
    assert_trained_alike(&one, &two, 1e-5, 2e-3, 4);
}

#[test]
fn train_mld_on_two_devices_gives_the_weights_of_one() {
    let dir = tempfile::tempdir().unwrap();
    let (root, config) = micro_without_dropout(dir.path(), |m| m);
    let (root_s, cfg) = (root.to_str().unwrap(), config.to_str().unwrap());
    let vae = dir.path().join("vae");
    let vae_s = vae.to_str().unwrap();
    assert_ok(&s2a(&[
        "train-vae",
        "--config",
        cfg,
        "--data",
        root_s,
        "--run",
        vae_s,
    ]));
    // (weights with their paths, the logged losses), or stderr where the run failed
    let train = |name: &str, devices: &[&str]| {
        let run = dir.path().join(name);
        let mut a = vec![
            "train-mld",
            "--config",
            cfg,
            "--data",
            root_s,
            "--run",
            run.to_str().unwrap(),
            "--vae",
            vae_s,
            "--samples-per-word",
            "1",
        ];
        a.extend_from_slice(devices);
        let out = s2a(&a);
        if !out.status.success() {
            return Err(String::from_utf8_lossy(&out.stderr).to_string());
        }
        let weights = experiments::shared::artifacts::MldRun::load(&run, &[]).unwrap();
        Ok((parameters(&weights.denoiser), logged_losses(&run)))
    };
    let one = train("one", &[]).unwrap();
    assert_eq!(one.1.len(), 6);
    let same = |two: Trained, bound: f32| assert_trained_alike(&one, &two, bound, 1e-4, 6);
    // two shards on the CPU, at once
    same(train("two", &["--devices", "flex,flex"]).unwrap(), 1e-5);
    // two devices at once, in two threads: Flex and wgpu on lavapipe (where compiled in).
    // wgpu's gradients run through Burn's composed GELU backward (4.7e-4 from the exact
    // derivative that Flex's fused kernel computes), and AdamW's normalised steps turn that
    // into weight differences of a few 1e-5 (6.7e-5 measured): bound 2e-4 there
    match train("mixed", &["--devices", "flex,wgpu-cpu"]) {
        Ok(run) => same(run, 2e-4),
        Err(e) if e.contains("unknown or disabled backend") => {
            eprintln!("skipping flex + wgpu-cpu: this build has no wgpu ({e})")
        }
        Err(e) => panic!("{e}"),
    }
    // a CPU backend has one device
    let bad = s2a(&[
        "train-mld",
        "--config",
        cfg,
        "--data",
        root_s,
        "--run",
        dir.path().join("bad").to_str().unwrap(),
        "--vae",
        vae_s,
        "--devices",
        "flex:1",
    ]);
    assert_fails_with(bad, &["flex:1", "takes no index"]);
}
