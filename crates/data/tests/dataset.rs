//! The reader and the batcher on real HumanML3D data (clip 012314 from `../shared/reference`,
//! laid out as a dataset in a temporary folder) and on deliberately broken datasets.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use burn::data::dataloader::batcher::Batcher;
use data::conditions::{StickFigure, build_item};
use data::{
    ConditionBatcher, ConditionConfig, ConditionDataset, DataError, KeyposeTable, MotionDataset,
    Protocol, ReaderConfig, TRAJECTORY_JOINTS, conditions::condition_stats,
};
use motion::io::{read_features, read_joints};
use motion::skeleton::JOINTS;
use rand::SeedableRng;

fn shared() -> Option<PathBuf> {
    let dir = std::env::var_os("S2A_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared"));
    let found = dir.join("reference/humanml3d").is_dir();
    if !found {
        eprintln!(
            "SKIPPED: {} has no reference/humanml3d (set S2A_SHARED to the shared folder)",
            dir.display()
        );
    }
    found.then_some(dir)
}

const CAPTIONS: &str = "a person kicks with the left foot.#a/DET person/NOUN kick/VERB with/ADP the/DET left/ADJ foot/NOUN#0.0#0.0
someone stands and kicks.#someone/PRON stand/VERB and/CCONJ kick/VERB#0.0#0.0
the man kicks once.#the/DET man/NOUN kick/VERB once/ADV#1.0#4.0
";

/// A one-clip dataset holding the reference clip, split `test`.
fn reference_root(shared: &Path) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let r = dir.path();
    let h = shared.join("reference/humanml3d");
    for d in ["new_joint_vecs", "texts"] {
        std::fs::create_dir_all(r.join(d)).unwrap();
    }
    std::fs::copy(
        h.join("012314_new_joint_vecs.npy"),
        r.join("new_joint_vecs/012314.npy"),
    )
    .unwrap();
    std::fs::copy(h.join("Mean_HumanML3D_repo.npy"), r.join("Mean.npy")).unwrap();
    std::fs::copy(h.join("Std_HumanML3D_repo.npy"), r.join("Std.npy")).unwrap();
    std::fs::write(r.join("texts/012314.txt"), CAPTIONS).unwrap();
    std::fs::write(r.join("test.txt"), "012314\n").unwrap();
    dir
}

fn dist(a: [f32; 3], b: [f32; 3]) -> f32 {
    (0..3).map(|c| (a[c] - b[c]).powi(2)).sum::<f32>().sqrt()
}

#[test]
fn the_reference_clip_loads_and_becomes_conditions() {
    let Some(shared) = shared() else { return };
    let root = reference_root(&shared);
    let data = MotionDataset::load(root.path(), "test", &ReaderConfig::default()).unwrap();
    assert!(data.skips.is_empty(), "{:?}", data.skips);
    // whole motion (two captions) and the 1–4 s crop
    assert_eq!(data.segments.len(), 2);
    let (whole, crop) = (&data.segments[0], &data.segments[1]);
    assert_eq!(
        (whole.name.as_str(), whole.start, whole.end),
        ("012314", 0, 170)
    );
    assert_eq!(whole.captions.len(), 2);
    assert_eq!(whole.captions[1].action_word, "stand");
    assert_eq!(
        (crop.name.as_str(), crop.start, crop.end),
        ("012314:20-80", 20, 80)
    );
    assert_eq!(crop.captions[0].simplified(), "a person kicks");
    let file =
        read_features(&shared.join("reference/humanml3d/012314_new_joint_vecs.npy")).unwrap();
    assert_eq!(data.features(1), &file[20..80]);

    // a window at frame 0 recovers exactly the shipped joints; a later window is the same motion
    // moved rigidly to the origin (its joint-to-joint distances are unchanged)
    let reference = read_joints(&shared.join("reference/humanml3d/012314_new_joints.npy")).unwrap();
    let config = ConditionConfig {
        stick_figure: StickFigure::Off,
        eval_pitch_deg: [0.0, 0.0],
        eval_yaw_deg: [0.0, 0.0],
        ..ConditionConfig::default()
    };
    let spec = data::conditions::ConditionSpec {
        start: 0,
        frames: 40,
        keypose: 0,
        trajectory: vec![(10, (0..12).collect())],
        anchor: Some(data::conditions::Anchor::Start),
    };
    let c = data::conditions::build_conditions(&config, data.features(0), &spec);
    for (got, want) in c.joints.iter().zip(&reference) {
        for (&g, &w) in got.iter().zip(want) {
            assert!(dist(g, w) < 1e-5);
        }
    }
    let later = data::conditions::ConditionSpec { start: 70, ..spec };
    let c = data::conditions::build_conditions(&config, data.features(0), &later);
    assert!(c.joints[0][0][0].abs() < 1e-6 && c.joints[0][0][2].abs() < 1e-6);
    for f in [0, 17, 39] {
        for (a, b) in [(0, 15), (10, 21), (7, 20)] {
            let d = dist(c.joints[f][a], c.joints[f][b])
                - dist(reference[70 + f][a], reference[70 + f][b]);
            assert!(d.abs() < 1e-4, "frame {f} joints {a}-{b}: {d}");
        }
    }
    // the keypose is root-relative; its front view is its x and y
    assert_eq!(c.keypose[0], [0.0; 3]);
    let view = data::conditions::view_2d(&config, &c, motion::OrthoCamera::FRONT, None);
    for j in 0..JOINTS {
        assert_eq!(view.keypose[j], [c.keypose[j][0], c.keypose[j][1]]);
        assert_eq!(
            view.trajectory[5][j],
            [c.trajectory[5][j][0], c.trajectory[5][j][1]]
        );
    }

    // evaluation cases of both protocols, through the batcher
    let data = Arc::new(data);
    let stats = condition_stats(&config, &data).unwrap();
    let keyposes = Arc::new(KeyposeTable::default());
    let avg = ConditionDataset::eval(
        data.clone(),
        keyposes.clone(),
        config.clone(),
        Protocol::Average,
        1,
    )
    .unwrap();
    assert_eq!(
        burn::data::dataset::Dataset::len(&avg),
        2 * TRAJECTORY_JOINTS.len()
    );
    let device = model::device::Backend::from_env().unwrap().device();
    let items: Vec<_> = (0..avg.cases().len())
        .map(|i| avg.item(i).unwrap())
        .collect();
    let batch = ConditionBatcher::new(stats).batch(items.clone(), &device);
    assert_eq!(batch.motion.dims(), [12, 40, 263]);
    assert_eq!(batch.trajectory_2d.dims(), [12, 40, 22, 2]);
    for (b, item) in items.iter().enumerate() {
        let joint = avg.cases()[b].joints[0];
        let t_mask: Vec<f32> = batch
            .trajectory_mask
            .clone()
            .slice(b..b + 1)
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        let k_mask: Vec<f32> = batch
            .keypose_mask
            .clone()
            .slice(b..b + 1)
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        let frames = &item.spec.trajectory[0].1;
        for f in 0..40 {
            for j in 0..JOINTS {
                let want = j == joint && frames.contains(&f);
                assert_eq!(
                    t_mask[f * JOINTS + j],
                    want as u8 as f32,
                    "item {b} frame {f} joint {j}"
                );
                let want_k = f == item.conditions.keypose_frame;
                assert_eq!(k_mask[f * JOINTS + j], want_k as u8 as f32);
            }
        }
    }
}

fn write_dataset(root: &Path, shared: &Path, texts: &[(&str, &str)], split: &[&str]) {
    let h = shared.join("reference/humanml3d");
    for d in ["new_joint_vecs", "texts"] {
        std::fs::create_dir_all(root.join(d)).unwrap();
    }
    std::fs::copy(h.join("Mean_HumanML3D_repo.npy"), root.join("Mean.npy")).unwrap();
    std::fs::copy(h.join("Std_HumanML3D_repo.npy"), root.join("Std.npy")).unwrap();
    for (id, text) in texts {
        std::fs::copy(
            h.join("012314_new_joint_vecs.npy"),
            root.join(format!("new_joint_vecs/{id}.npy")),
        )
        .unwrap();
        if !text.is_empty() {
            std::fs::write(root.join(format!("texts/{id}.txt")), text).unwrap();
        }
    }
    std::fs::write(root.join("train.txt"), split.join("\n")).unwrap();
}

#[test]
fn bad_input_is_reported_not_panicked() {
    let Some(shared) = shared() else { return };
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    let good = "a person walks.#a/DET person/NOUN walk/VERB#0#0\n";
    write_dataset(
        root,
        &shared,
        &[
            ("000001", good),
            ("000002", ""), // no caption file
            (
                "000003",
                "a person walks.#a/DET person/NOUN walk/VERB#5.0#2.0\n",
            ),
            ("000004", "nothing happens.#nothing/PRON happen/AUX#0#0\n"),
            (
                "000005",
                "a person walks.#a/DET person/NOUN walk/VERB#0.5#1.5\n",
            ),
        ],
        &["000001", "000002", "000003", "000004", "000005", "999999"],
    );
    let data = MotionDataset::load(root, "train", &ReaderConfig::default()).unwrap();
    assert_eq!(data.segments.len(), 1);
    let reason = |id: &str| -> String {
        data.skips
            .iter()
            .filter(|s| s.id == id)
            .map(|s| format!("{} {}", s.what, s.reason))
            .collect::<Vec<_>>()
            .join("; ")
    };
    assert!(
        reason("000002").contains("caption file is missing"),
        "{}",
        reason("000002")
    );
    assert!(
        reason("000003").contains("000003.txt:1") && reason("000003").contains("not before end")
    );
    assert!(reason("000004").contains("no token tagged VERB"));
    assert!(
        reason("000005").contains("20 frames") && reason("000005").contains("outside 40..=196")
    );
    assert!(reason("999999").contains("listed in the split but the file is missing"));
    data.write_skips(&root.join("skips.csv")).unwrap();
    let skips = std::fs::read_to_string(root.join("skips.csv")).unwrap();
    assert_eq!(skips.lines().count(), 1 + data.skips.len());

    // a malformed line is an error naming the file and the line
    std::fs::write(
        root.join("texts/000001.txt"),
        format!("{good}broken line without fields\n"),
    )
    .unwrap();
    let e = MotionDataset::load(root, "train", &ReaderConfig::default()).unwrap_err();
    assert!(matches!(e, DataError::Caption { line: 2, .. }), "{e}");
    assert!(e.to_string().contains("000001.txt:2"), "{e}");

    // segments shorter than the window are counted and left out
    std::fs::write(root.join("texts/000001.txt"), good).unwrap();
    let data = Arc::new(MotionDataset::load(root, "train", &ReaderConfig::default()).unwrap());
    let config = ConditionConfig {
        window: 180,
        min_trajectory_frames: 8,
        ..ConditionConfig::default()
    };
    let ds = ConditionDataset::train(
        data.clone(),
        Arc::new(KeyposeTable::default()),
        config.clone(),
        0,
    )
    .unwrap();
    assert_eq!(
        (ds.too_short, burn::data::dataset::Dataset::len(&ds)),
        (1, 0)
    );
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let e = build_item(
        &config,
        &data,
        &KeyposeTable::default(),
        0,
        None,
        false,
        &mut rng,
    )
    .unwrap_err();
    assert!(
        e.to_string().contains("000001")
            && e.to_string().contains("shorter than the 180-frame window"),
        "{e}"
    );

    // bad statistics and configurations name the file or the field
    std::fs::write(root.join("Std.npy"), b"not a npy").unwrap();
    let e = MotionDataset::load(root, "train", &ReaderConfig::default()).unwrap_err();
    assert!(e.to_string().contains("Std.npy"), "{e}");
    let bad = ConditionConfig {
        joints: vec![0, 30],
        ..ConditionConfig::default()
    };
    assert!(
        bad.validate()
            .unwrap_err()
            .to_string()
            .contains("conditions.joints")
    );
}
