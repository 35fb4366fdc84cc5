//! `s2a metrics` on `.npy` files: each metric against the official formulas (the values of
//! `crates/eval/tests/fixtures/conformance.json`, computed with numpy/scipy), `metrics embed`
//! with a checkpoint in the official layout against PyTorch, and a clear error for every kind
//! of bad input.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::LazyLock;

use serde_json::Value;

static FIXTURE: LazyLock<Value> = LazyLock::new(|| {
    let path = repo().join("crates/eval/tests/fixtures/conformance.json");
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
});

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Runs `s2a metrics ARGS`: its JSON on success, its stderr on failure.
fn metrics(args: &[&str]) -> Result<Value, String> {
    let out = Command::new(env!("CARGO_BIN_EXE_s2a"))
        .arg("metrics")
        .args(args)
        .output()
        .expect("run s2a");
    if out.status.success() {
        Ok(serde_json::from_slice(&out.stdout).expect("one JSON object"))
    } else {
        Err(String::from_utf8_lossy(&out.stderr).into_owned())
    }
}

fn ok(args: &[&str]) -> Value {
    metrics(args).unwrap_or_else(|e| panic!("{args:?}: {e}"))
}

/// The error of a run that must fail; asserts it names every one of `needles`.
fn fails(args: &[&str], needles: &[&str]) {
    let e = metrics(args).expect_err("bad input accepted");
    for n in needles {
        assert!(e.contains(n), "{args:?}: {n:?} not in {e}");
    }
}

/// Flattens a nested JSON list of numbers, returning its shape.
fn flatten(v: &Value) -> (Vec<usize>, Vec<f64>) {
    match v {
        Value::Array(items) => {
            let parts: Vec<_> = items.iter().map(flatten).collect();
            let mut shape = vec![items.len()];
            shape.extend(parts.first().map(|p| p.0.clone()).unwrap_or_default());
            (shape, parts.into_iter().flat_map(|p| p.1).collect())
        }
        Value::Bool(b) => (vec![], vec![f64::from(u8::from(*b))]),
        other => (vec![], vec![other.as_f64().unwrap()]),
    }
}

/// Writes the JSON array `v` as float32 `.npy` into `dir/name`.
fn f32_npy(dir: &Path, name: &str, v: &Value) -> String {
    let (shape, data) = flatten(v);
    let data: Vec<f32> = data.into_iter().map(|x| x as f32).collect();
    let path = dir.join(name);
    motion::io::write_npy(&path, &shape, &data).unwrap();
    path.to_str().unwrap().to_string()
}

/// The same values as float64 (they are the float32 values, widened).
fn f64_npy(dir: &Path, name: &str, v: &Value) -> String {
    let (shape, data) = flatten(v);
    let data: Vec<f64> = data.into_iter().map(|x| x as f32 as f64).collect();
    let path = dir.join(name);
    motion::io::write_npy(&path, &shape, &data).unwrap();
    path.to_str().unwrap().to_string()
}

/// Writes integers as int32 or int64.
fn int_npy(dir: &Path, name: &str, v: &Value, wide: bool) -> String {
    let (shape, data) = flatten(v);
    let path = dir.join(name);
    if wide {
        let d: Vec<i64> = data.iter().map(|&x| x as i64).collect();
        motion::io::write_npy(&path, &shape, &d).unwrap();
    } else {
        let d: Vec<i32> = data.iter().map(|&x| x as i32).collect();
        motion::io::write_npy(&path, &shape, &d).unwrap();
    }
    path.to_str().unwrap().to_string()
}

fn close(got: &Value, want: &Value, tol: f64) {
    let (g, w) = (got.as_f64().unwrap(), want.as_f64().unwrap());
    assert!((g - w).abs() <= tol * w.abs().max(1.0), "{g} against {w}");
}

#[test]
fn every_metric_matches_the_official_formulas() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let f = &*FIXTURE;
    for case in f["fid"].as_array().unwrap() {
        let real = f64_npy(d, "real.npy", &case["real"]);
        let generated = f32_npy(d, "gen.npy", &case["generated"]);
        let v = ok(&["fid", "--real", &real, "--generated", &generated]);
        close(&v["fid"], &case["expected"], 1e-4);
    }
    let m = &f["matching"];
    let text = f32_npy(d, "text.npy", &m["text"]);
    let motion = f32_npy(d, "motion.npy", &m["motion"]);
    let v = ok(&[
        "matching", "--text", &text, "--motion", &motion, "--group", "32",
    ]);
    close(&v["matching_score"], &m["matching_score"], 1e-6);
    for k in 0..3 {
        close(&v["r_precision"][k], &m["r_precision"][k], 1e-6);
    }
    let dv = &f["diversity"];
    let feats = f32_npy(d, "feats.npy", &dv["features"]);
    let pairs = int_npy(d, "pairs.npy", &dv["pairs"], false);
    let v = ok(&["diversity", "--features", &feats, "--pairs", &pairs]);
    close(&v["diversity"], &dv["expected"], 1e-6);
    let mm = &f["multimodality"];
    let acts = f32_npy(d, "acts.npy", &mm["activations"]);
    let pairs = int_npy(d, "mm_pairs.npy", &mm["pairs"], true);
    let v = ok(&["multimodality", "--activations", &acts, "--pairs", &pairs]);
    close(&v["multimodality"], &mm["expected"], 1e-6);
    let sk = &f["skating"];
    let joints = f32_npy(d, "skate.npy", &sk["joints"]);
    close(
        &ok(&["skating", "--joints", &joints])["skating_ratio"],
        &sk["expected"],
        1e-6,
    );
    let c = &f["control"];
    let joints = f32_npy(d, "cj.npy", &c["joints"]);
    for (i, case) in c["cases"].as_array().unwrap().iter().enumerate() {
        let hint = f32_npy(d, "hint.npy", &case["hint"]);
        // alternate a (T, 22) float mask and a (T, 22, 1) one
        let (shape, bits) = flatten(&case["mask"]);
        let mask = d.join("mask.npy");
        let bits: Vec<f32> = bits.into_iter().map(|b| b as f32).collect();
        let shape = if i % 2 == 0 {
            shape
        } else {
            vec![shape[0], shape[1], 1]
        };
        motion::io::write_npy(&mask, &shape, &bits).unwrap();
        let v = ok(&[
            "control",
            "--joints",
            &joints,
            "--hint",
            &hint,
            "--mask",
            mask.to_str().unwrap(),
        ]);
        // in calculate_trajectory_error's order
        let want = &case["expected_3d"];
        for (k, key) in [
            "traj_fail_20cm",
            "traj_fail_50cm",
            "kps_fail_20cm",
            "kps_fail_50cm",
            "avg_err",
        ]
        .iter()
        .enumerate()
        {
            close(&v[*key], &want[k], 1e-6);
        }
    }
    for dim in ["3d", "2d"] {
        let mp = &f["mpjpe"][dim];
        let gt = f32_npy(d, "gt.npy", &mp["gt"]);
        let pred = f32_npy(d, "pred.npy", &mp["pred"]);
        let v = ok(&["mpjpe", "--gt", &gt, "--pred", &pred]);
        close(&v["mpjpe"], &mp["mean"], 1e-6);
        for (g, w) in v["per_frame"]
            .as_array()
            .unwrap()
            .iter()
            .zip(mp["per_frame"].as_array().unwrap())
        {
            close(g, w, 1e-6);
        }
    }
    // jerk of one window: its own curve's peak and area against the reference
    let j = &f["jerk"];
    let window = f32_npy(d, "window.npy", &j["windows"][0]);
    let curve: Vec<f64> = j["curves"][0]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let reference = j["reference"].as_f64().unwrap();
    let v = ok(&["jerk", "--joints", &window]);
    close(
        &v["pj"],
        &curve.iter().copied().fold(f64::MIN, f64::max).into(),
        1e-6,
    );
    close(
        &v["auj"],
        &curve
            .iter()
            .map(|c| (c - reference).abs())
            .sum::<f64>()
            .into(),
        1e-6,
    );
    // at 40 fps the per-frame jerk is scaled by 8 to 20-fps units
    let fast = ok(&["jerk", "--joints", &window, "--fps", "40"]);
    close(&fast["pj"], &(8.0 * v["pj"].as_f64().unwrap()).into(), 1e-9);
    let part = ok(&["jerk", "--joints", &window, "--from", "5", "--to", "15"]);
    close(
        &part["pj"],
        &curve[5..12].iter().copied().fold(f64::MIN, f64::max).into(),
        1e-6,
    );
}

#[test]
fn drawn_pairs_are_seeded() {
    let dir = tempfile::tempdir().unwrap();
    let feats = f32_npy(dir.path(), "f.npy", &FIXTURE["diversity"]["features"]);
    let run = |seed: &str| {
        ok(&[
            "diversity",
            "--features",
            &feats,
            "--times",
            "20",
            "--seed",
            seed,
        ])["diversity"]
            .as_f64()
            .unwrap()
    };
    assert_eq!(run("1"), run("1"));
    assert_ne!(run("1"), run("2"));
    let acts = f32_npy(
        dir.path(),
        "a.npy",
        &FIXTURE["multimodality"]["activations"],
    );
    let v = ok(&[
        "multimodality",
        "--activations",
        &acts,
        "--times",
        "3",
        "--seed",
        "4",
    ]);
    assert!(v["multimodality"].as_f64().unwrap() > 0.0);
}

#[test]
fn bad_input_gets_an_error_naming_the_file_and_the_expected_shape() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let write = |name: &str, shape: &[usize], data: &[f32]| {
        let p = d.join(name);
        motion::io::write_npy(&p, shape, data).unwrap();
        p.to_str().unwrap().to_string()
    };
    let a = write("a.npy", &[4, 3], &[0.5; 12]);
    let b = write("b.npy", &[4, 2], &[0.5; 8]);
    // mismatched widths, and mismatched row counts for paired rows
    fails(
        &["fid", "--real", &a, "--generated", &b],
        &["b.npy", "(N, 3)", "a.npy"],
    );
    let c = write("c.npy", &[3, 3], &[0.5; 9]);
    fails(
        &["matching", "--text", &a, "--motion", &c],
        &["c.npy", "(4, 3)"],
    );
    // a rank the metric does not take
    let flat = write("flat.npy", &[12], &[0.5; 12]);
    fails(
        &["fid", "--real", &flat, "--generated", &a],
        &["flat.npy", "(N, D)"],
    );
    fails(&["skating", "--joints", &a], &["a.npy", "(T, 22, 3)"]);
    // NaN and inf
    let mut values = vec![0.5f32; 12];
    values[7] = f32::NAN;
    let nan = write("nan.npy", &[4, 3], &values);
    fails(
        &["fid", "--real", &nan, "--generated", &a],
        &["nan.npy", "element 7", "finite"],
    );
    values[7] = f32::INFINITY;
    let inf = write("inf.npy", &[4, 3], &values);
    fails(
        &["diversity", "--features", &inf, "--times", "2"],
        &["inf.npy", "finite"],
    );
    // too few rows for the pairs asked, and pair indices out of range
    fails(
        &["diversity", "--features", &a, "--times", "5"],
        &["a.npy", "5", "4"],
    );
    let p = d.join("p.npy");
    motion::io::write_npy(&p, &[1, 2], &[0i64, 9]).unwrap();
    fails(
        &[
            "diversity",
            "--features",
            &a,
            "--pairs",
            p.to_str().unwrap(),
        ],
        &["p.npy", "index 9"],
    );
    // too few rows for one group
    fails(
        &["matching", "--text", &a, "--motion", &a],
        &["a.npy", "groups of 32"],
    );
    // empty and wrong-dtype files
    let empty = d.join("empty.npy");
    std::fs::write(&empty, b"").unwrap();
    fails(
        &["fid", "--real", empty.to_str().unwrap(), "--generated", &a],
        &["empty.npy"],
    );
    let ints = d.join("ints.npy");
    motion::io::write_npy(&ints, &[4, 3], &[1i32; 12]).unwrap();
    fails(
        &["fid", "--real", ints.to_str().unwrap(), "--generated", &a],
        &["ints.npy", "float32 or float64"],
    );
    let float_pairs = write("fp.npy", &[2, 2], &[0.0, 1.0, 2.0, 3.0]);
    fails(
        &["diversity", "--features", &a, "--pairs", &float_pairs],
        &["fp.npy", "int32 or int64"],
    );
    // a mask with nothing controlled, a mask of the wrong shape, frames that disagree
    let joints = write("j.npy", &[2, 22, 3], &[0.1; 132]);
    let none = write("none.npy", &[2, 22], &[0.0; 44]);
    fails(
        &[
            "control", "--joints", &joints, "--hint", &joints, "--mask", &none,
        ],
        &["none.npy", "controlled"],
    );
    let wrong = write("wrong.npy", &[2, 21], &[1.0; 42]);
    fails(
        &[
            "control", "--joints", &joints, "--hint", &joints, "--mask", &wrong,
        ],
        &["wrong.npy", "(2, 22)"],
    );
    let short = write("short.npy", &[1, 22, 3], &[0.1; 66]);
    fails(
        &[
            "control", "--joints", &joints, "--hint", &short, "--mask", &none,
        ],
        &["short.npy", "2 of"],
    );
    fails(
        &["mpjpe", "--gt", &joints, "--pred", &short],
        &["short.npy", "[2, 22, 3]"],
    );
    fails(
        &["jerk", "--joints", &joints],
        &["j.npy", "at least 4 frames"],
    );
}

/// The checkpoint fixture of the model crate laid out as the official download, with
/// identity statistics and a 300-wide word table.
fn official_folder(dir: &Path) -> (PathBuf, PathBuf) {
    use std::io::Read;
    let root = dir.join("t2m");
    let model = root.join("text_mot_match/model");
    let meta = root.join("Comp_v6_KLD01/meta");
    std::fs::create_dir_all(&model).unwrap();
    std::fs::create_dir_all(&meta).unwrap();
    let gz = repo().join("crates/model/tests/fixtures/t2m/finest.tar.gz");
    let mut bytes = Vec::new();
    flate2::read::GzDecoder::new(std::fs::File::open(gz).unwrap())
        .read_to_end(&mut bytes)
        .unwrap();
    std::fs::write(model.join("finest.tar"), bytes).unwrap();
    motion::io::write_npy(&meta.join("mean.npy"), &[263], &[0.0f32; 263]).unwrap();
    motion::io::write_npy(&meta.join("std.npy"), &[263], &[1.0f32; 263]).unwrap();
    let glove = dir.join("glove");
    let words = ["person", "kick", "walk"].map(String::from);
    data::WordVectors::random(words, 300, 3)
        .save_glove(&glove)
        .unwrap();
    (root, glove)
}

fn read_npy(path: &Path) -> (Vec<usize>, Vec<f32>) {
    let bytes = std::fs::read(path).unwrap();
    let f = npyz::NpyFile::new(&bytes[..]).unwrap();
    let shape = f.shape().iter().map(|&d| d as usize).collect();
    (shape, f.into_vec::<f32>().unwrap())
}

#[test]
fn embed_with_the_official_layout_reproduces_pytorch() {
    let dir = tempfile::tempdir().unwrap();
    let (root, glove) = official_folder(dir.path());
    let fixtures = repo().join("crates/model/tests/fixtures/t2m");
    let f = dir.path().join("features.npy");
    let out = dir.path().join("emb.npy");
    let args = |extra: &[&str]| {
        let mut a = vec![
            "embed",
            "--evaluator",
            root.to_str().unwrap(),
            "--glove",
            glove.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ];
        a.extend_from_slice(extra);
        a.into_iter().map(String::from).collect::<Vec<_>>()
    };
    // `s2a metrics embed` of a fixture's 259-dim inputs (four contact channels appended:
    // identity statistics make them the de-normalised features too) and lengths, against its
    // PyTorch embeddings: max |Δ|
    let embed = |features: &str, lengths: &str, embeddings: &str| {
        let (shape, x) = read_npy(&fixtures.join(features));
        let rows: Vec<f32> = x
            .chunks(259)
            .flat_map(|row| row.iter().copied().chain([0.0; 4]))
            .collect();
        motion::io::write_npy(&f, &[shape[0], shape[1], 263], &rows).unwrap();
        let lengths = fixtures.join(lengths);
        let a = args(&[
            "--features",
            f.to_str().unwrap(),
            "--lengths",
            lengths.to_str().unwrap(),
        ]);
        ok(&a.iter().map(String::as_str).collect::<Vec<_>>());
        let (got_shape, got) = read_npy(&out);
        let (want_shape, want) = read_npy(&fixtures.join(embeddings));
        assert_eq!(got_shape, want_shape);
        got.iter()
            .zip(&want)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max)
    };
    let diff = embed("features.npy", "lengths.npy", "motion_embedding.npy");
    assert!(diff < 1e-4, "max |Δ| {diff}");
    // values past every length (48, 40, 26 of 64 frames): the movement encoder reads the whole
    // array, as the official evaluator does
    let diff = embed(
        "features_tail.npy",
        "lengths_tail.npy",
        "motion_embedding_tail.npy",
    );
    eprintln!("whole arrays with tails: max |Δ| {diff}");
    assert!(diff < 1e-4, "with values past the lengths: max |Δ| {diff}");
    // captions in token form, one per line; a malformed token names its line
    let texts = dir.path().join("texts.txt");
    std::fs::write(
        &texts,
        "a/DET person/NOUN kick/VERB\nsomeone/PRON walk/VERB forward/ADV\n",
    )
    .unwrap();
    let a = args(&["--texts", texts.to_str().unwrap()]);
    ok(&a.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(read_npy(&out).0, vec![2, 512]);
    std::fs::write(&texts, "a/DET person/NOUN\nkick\n").unwrap();
    let a = args(&["--texts", texts.to_str().unwrap()]);
    fails(
        &a.iter().map(String::as_str).collect::<Vec<_>>(),
        &["texts.txt:2", "word/POS"],
    );
    // the official folder needs its GloVe files
    fails(
        &[
            "embed",
            "--evaluator",
            root.to_str().unwrap(),
            "--texts",
            texts.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        &["--glove"],
    );
}
