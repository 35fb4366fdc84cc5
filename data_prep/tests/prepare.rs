//! `prepare` end to end on generated and deliberately broken datasets.

use std::path::Path;

use data::layout::{MEAN_FILE, NEW_JOINT_VECS_DIR, NEW_JOINTS_DIR, REPORT_FILE, STD_FILE};
use data_prep::{ClipStatus, PrepareOptions, SynthOptions, prepare, synth};
use motion::features::{FEATURE_DIM, FEATURE_GROUPS, RIC};
use motion::io::{npy_bytes, read_features, read_joints, read_npy_f32, write_joints};
use motion::mirror::mirror_joints;
use motion::skeleton::{LEFT_CHAIN, RIGHT_CHAIN};
use motion::{FEET_THRESHOLD, Skeleton, process_file, recover_from_ric};

fn quiet(root: &Path) -> PrepareOptions {
    PrepareOptions {
        progress: false,
        ..PrepareOptions::new(root)
    }
}

fn generated(clips: usize) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    synth(&SynthOptions {
        out: dir.path().to_path_buf(),
        clips,
        seed: 3,
        progress: false,
    })
    .unwrap();
    dir
}

#[test]
fn outputs_are_features_and_their_recovered_joints() {
    let dir = generated(12);
    let summary = prepare(&quiet(dir.path())).unwrap();
    assert_eq!(summary.processed(), 12);
    assert!(summary.skipped().is_empty());
    let target = Skeleton::default();
    for id in ["000000", "000005", "000011"] {
        let raw = read_joints(&dir.path().join(format!("joints/{id}.npy"))).unwrap();
        let vecs =
            read_features(&dir.path().join(format!("{NEW_JOINT_VECS_DIR}/{id}.npy"))).unwrap();
        let joints = read_joints(&dir.path().join(format!("{NEW_JOINTS_DIR}/{id}.npy"))).unwrap();
        assert_eq!(vecs.len(), raw.len() - 1);
        assert_eq!(vecs, process_file(&raw, &target, FEET_THRESHOLD).unwrap());
        assert_eq!(joints, recover_from_ric(&vecs));
    }
    let report = std::fs::read_to_string(dir.path().join(REPORT_FILE)).unwrap();
    assert_eq!(report.lines().count(), 13);
    assert!(report.starts_with("id,status,frames,rows,reason"));
}

#[test]
fn mean_and_std_match_a_direct_computation() {
    let dir = generated(24);
    let summary = prepare(&quiet(dir.path())).unwrap();
    // Direct: concatenate every clip's rows, per-dimension mean and population std in f64,
    // then average the std over each feature group.
    let mut rows = Vec::new();
    for entry in std::fs::read_dir(dir.path().join(NEW_JOINT_VECS_DIR)).unwrap() {
        rows.extend(read_features(&entry.unwrap().path()).unwrap());
    }
    assert_eq!(rows.len() as u64, summary.stats_rows);
    let n = rows.len() as f64;
    let mean: Vec<f64> = (0..FEATURE_DIM)
        .map(|d| rows.iter().map(|r| r[d] as f64).sum::<f64>() / n)
        .collect();
    let std: Vec<f64> = (0..FEATURE_DIM)
        .map(|d| {
            (rows
                .iter()
                .map(|r| (r[d] as f64 - mean[d]).powi(2))
                .sum::<f64>()
                / n)
                .sqrt()
        })
        .collect();
    let mean_file = read_npy_f32(&dir.path().join(MEAN_FILE)).unwrap();
    let std_file = read_npy_f32(&dir.path().join(STD_FILE)).unwrap();
    assert_eq!(mean_file.shape, vec![FEATURE_DIM]);
    assert_eq!(std_file.shape, vec![FEATURE_DIM]);
    for (d, (&got, &want)) in mean_file.data.iter().zip(&mean).enumerate() {
        assert!(
            (got as f64 - want).abs() <= 1e-5 * (1.0 + want.abs()),
            "mean dim {d}"
        );
    }
    for group in FEATURE_GROUPS {
        let expected = std[group.clone()].iter().sum::<f64>() / group.len() as f64;
        for d in group {
            assert!(
                (std_file.data[d] as f64 - expected).abs() <= 1e-5 * (1.0 + expected),
                "std dim {d}"
            );
        }
    }
    // the groups really differ: foot contacts and rotations are not on the same scale
    assert!((std_file.data[260] - std_file.data[100]).abs() > 1e-3);
}

#[test]
fn second_run_resumes_and_redoes_only_missing_outputs() {
    let dir = generated(6);
    prepare(&quiet(dir.path())).unwrap();
    let again = prepare(&quiet(dir.path())).unwrap();
    assert_eq!((again.processed(), again.already_done()), (0, 6));
    std::fs::remove_file(dir.path().join(format!("{NEW_JOINT_VECS_DIR}/000002.npy"))).unwrap();
    let third = prepare(&quiet(dir.path())).unwrap();
    assert_eq!((third.processed(), third.already_done()), (1, 5));
    assert_eq!(third.clips[2].id, "000002");
    assert!(matches!(
        third.clips[2].status,
        ClipStatus::Processed { .. }
    ));
    let forced = prepare(&PrepareOptions {
        force: true,
        ..quiet(dir.path())
    })
    .unwrap();
    assert_eq!(forced.processed(), 6);
}

#[test]
fn bad_clips_are_skipped_with_reasons_and_never_abort_the_run() {
    let dir = generated(2);
    let joints = dir.path().join("joints");
    let good = std::fs::read(joints.join("000000.npy")).unwrap();
    std::fs::write(joints.join("truncated.npy"), &good[..good.len() / 2]).unwrap();
    std::fs::write(
        joints.join("int64.npy"),
        npy_bytes(&[30, 22, 3], &vec![1i64; 30 * 66]).unwrap(),
    )
    .unwrap();
    std::fs::write(
        joints.join("joints21.npy"),
        npy_bytes(&[30, 21, 3], &vec![0.1f32; 30 * 63]).unwrap(),
    )
    .unwrap();
    std::fs::write(
        joints.join("empty.npy"),
        npy_bytes::<f32>(&[0, 22, 3], &[]).unwrap(),
    )
    .unwrap();
    std::fs::write(
        joints.join("single.npy"),
        npy_bytes(&[1, 22, 3], &vec![0.1f32; 66]).unwrap(),
    )
    .unwrap();
    let mut nan = read_joints(&joints.join("000001.npy")).unwrap();
    nan[7][4][1] = f32::NAN;
    write_joints(&joints.join("nan.npy"), &nan).unwrap();
    // coincident joints: every bone has zero length
    write_joints(
        &joints.join("collapsed.npy"),
        &vec![[[0.3f32, 0.5, 0.1]; 22]; 10],
    )
    .unwrap();
    std::fs::write(dir.path().join("train.txt"), "000000\nghost\n").unwrap();

    let summary = prepare(&quiet(dir.path())).unwrap();
    assert_eq!(summary.processed(), 2);
    let skipped: std::collections::BTreeMap<&str, &str> = summary.skipped().into_iter().collect();
    let expect = |id: &str, words: &[&str]| {
        let reason = skipped
            .get(id)
            .unwrap_or_else(|| panic!("{id} not skipped: {skipped:?}"));
        assert!(reason.contains(&format!("{id}.npy")), "{id}: {reason}");
        for w in words {
            assert!(reason.contains(w), "{id}: {reason:?} lacks {w:?}");
        }
    };
    expect("truncated", &["truncated"]);
    expect("int64", &["<i8", "float32"]);
    expect("joints21", &["[30, 21, 3]", "(T, 22, 3)"]);
    expect("empty", &["empty clip"]);
    expect("single", &["too short", "1 frames"]);
    expect("nan", &["NaN", "frame 7"]);
    expect("collapsed", &["not finite"]);
    assert_eq!(skipped.len(), 7);
    assert_eq!(
        summary.missing_in_splits,
        vec![("train.txt".to_string(), "ghost".to_string())]
    );
    let report = std::fs::read_to_string(dir.path().join(REPORT_FILE)).unwrap();
    assert!(report.contains("truncated,skipped") && report.contains("000000,processed"));
    assert!(!dir.path().join("new_joint_vecs/nan.npy").exists());
}

#[test]
fn a_root_without_joints_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let err = prepare(&quiet(dir.path())).unwrap_err().to_string();
    assert!(
        err.contains("joints") && err.contains("missing folder") && err.contains("(T, 22, 3)"),
        "{err}"
    );
    std::fs::create_dir(dir.path().join("joints")).unwrap();
    let err = prepare(&quiet(dir.path())).unwrap_err().to_string();
    assert!(err.contains("no .npy clips"), "{err}");
    let bad = tempfile::tempdir().unwrap();
    std::fs::create_dir(bad.path().join("joints")).unwrap();
    std::fs::write(bad.path().join("joints/a.npy"), b"garbage").unwrap();
    let err = prepare(&quiet(bad.path())).unwrap_err().to_string();
    assert!(err.contains("no clip could be processed"), "{err}");
    assert!(bad.path().join(REPORT_FILE).is_file());
}

#[test]
fn mirrored_clips_mirror_features_captions_and_splits() {
    let dir = generated(3);
    let summary = prepare(&PrepareOptions {
        mirror: true,
        ..quiet(dir.path())
    })
    .unwrap();
    assert_eq!(summary.processed(), 6);
    let a = read_features(&dir.path().join("new_joint_vecs/000001.npy")).unwrap();
    let m = read_features(&dir.path().join("new_joint_vecs/M000001.npy")).unwrap();
    assert_eq!(a.len(), m.len());
    let partner = |j: usize| {
        LEFT_CHAIN
            .iter()
            .position(|&l| l == j)
            .map(|i| RIGHT_CHAIN[i])
            .or_else(|| {
                RIGHT_CHAIN
                    .iter()
                    .position(|&r| r == j)
                    .map(|i| LEFT_CHAIN[i])
            })
            .unwrap_or(j)
    };
    // M000001 is by definition process_file of the mirrored raw joints.
    let raw = read_joints(&dir.path().join("joints/000001.npy")).unwrap();
    let expected =
        process_file(&mirror_joints(&raw), &Skeleton::default(), FEET_THRESHOLD).unwrap();
    assert_eq!(m, expected);
    // It is the mirror image of 000001 up to the target skeleton's left/right asymmetry
    // (HumanML3D's target legs differ by ~1 %, and retargeting scales by the right leg only).
    for (ra, rm) in a.iter().zip(&m) {
        assert!(
            (ra[0] + rm[0]).abs() < 0.03 * ra[0].abs() + 2e-3,
            "yaw velocity negated: {} vs {}",
            ra[0],
            rm[0]
        );
        assert!(
            (ra[1] + rm[1]).abs() < 0.03 * ra[1].abs() + 2e-3,
            "root x velocity negated: {} vs {}",
            ra[1],
            rm[1]
        );
        assert!(
            (ra[2] - rm[2]).abs() < 0.03 * ra[2].abs() + 2e-3,
            "root z velocity kept"
        );
        assert!((ra[3] - rm[3]).abs() < 0.03, "height kept");
        for j in 1..22 {
            let (oa, om) = (RIC.start + 3 * (partner(j) - 1), RIC.start + 3 * (j - 1));
            assert!((ra[oa] + rm[om]).abs() < 0.03, "ric x of joint {j}");
            assert!(
                (ra[oa + 1] - rm[om + 1]).abs() < 0.03 && (ra[oa + 2] - rm[om + 2]).abs() < 0.03
            );
        }
    }
    // foot contacts swap sides (a frame may flip where the asymmetric bones change a speed)
    let swapped = a
        .iter()
        .zip(&m)
        .filter(|(ra, rm)| {
            [ra[259], ra[260], ra[261], ra[262]] == [rm[261], rm[262], rm[259], rm[260]]
        })
        .count();
    assert!(
        swapped as f32 >= 0.9 * a.len() as f32,
        "contacts swap sides in {swapped} of {} frames",
        a.len()
    );
    let text = std::fs::read_to_string(dir.path().join("texts/M000001.txt")).unwrap();
    let orig = std::fs::read_to_string(dir.path().join("texts/000001.txt")).unwrap();
    assert_eq!(text.lines().count(), orig.lines().count());
    let all = std::fs::read_to_string(dir.path().join("all.txt")).unwrap();
    for id in [
        "000000", "000001", "000002", "M000000", "M000001", "M000002",
    ] {
        assert!(all.lines().any(|l| l == id), "all.txt lacks {id}");
    }
    // idempotent: a second run adds nothing twice
    prepare(&PrepareOptions {
        mirror: true,
        ..quiet(dir.path())
    })
    .unwrap();
    let again = std::fs::read_to_string(dir.path().join("all.txt")).unwrap();
    assert_eq!(all, again);
}
