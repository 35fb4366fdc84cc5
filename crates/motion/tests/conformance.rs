//! Conformance against real HumanML3D files in `../shared/reference/humanml3d/` (written by the
//! official Python code). Skipped, with a message, only when that folder is absent.

use std::path::PathBuf;

use motion::features::FEATURE_DIM;
use motion::io::{read_features, read_joints, read_npy_f32};
use motion::skeleton::{JOINTS, Pose, Skeleton, TARGET_BONE_LENGTHS, bone_lengths};
use motion::{FEET_THRESHOLD, process_file, recover_from_ric, recover_from_rot};

/// `../shared/reference/humanml3d` beside the workspace (or `$S2A_SHARED/reference/humanml3d`).
fn reference_dir() -> Option<PathBuf> {
    let shared = std::env::var_os("S2A_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared"));
    let dir = shared.join("reference/humanml3d");
    if dir.is_dir() {
        Some(dir)
    } else {
        eprintln!(
            "SKIPPED: reference data not found at {} (set S2A_SHARED)",
            dir.display()
        );
        None
    }
}

fn target_skeleton(dir: &std::path::Path) -> Skeleton {
    let offsets = read_npy_f32(&dir.join("tgt_offsets_from_new_joints.npy")).unwrap();
    assert_eq!(offsets.shape, vec![JOINTS, 3]);
    Skeleton::new(std::array::from_fn(|j| {
        [
            offsets.data[3 * j],
            offsets.data[3 * j + 1],
            offsets.data[3 * j + 2],
        ]
    }))
}

fn max_abs_diff_joints(a: &[Pose], b: &[Pose]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .flat_map(|(p, q)| {
            p.as_flattened()
                .iter()
                .zip(q.as_flattened())
                .map(|(x, y)| (x - y).abs())
        })
        .fold(0.0, f32::max)
}

#[test]
fn process_file_matches_the_official_output_on_every_column() {
    let Some(dir) = reference_dir() else { return };
    let joints = read_joints(&dir.join("012314_new_joints.npy")).unwrap();
    let golden = read_features(&dir.join("012314_process_file_from_new_joints.npy")).unwrap();
    let ours = process_file(&joints, &target_skeleton(&dir), FEET_THRESHOLD).unwrap();
    assert_eq!(joints.len(), 170);
    assert_eq!(ours.len(), golden.len());
    assert_eq!(ours.len(), 169);
    let mut worst = (0.0f32, 0usize, 0usize);
    for (t, (a, b)) in ours.iter().zip(&golden).enumerate() {
        for d in 0..FEATURE_DIM {
            let diff = (a[d] - b[d]).abs();
            if diff > worst.0 {
                worst = (diff, t, d);
            }
        }
    }
    eprintln!(
        "process_file vs official: max |Δ| = {:.3e} at row {} dim {}",
        worst.0, worst.1, worst.2
    );
    assert!(
        worst.0 <= 1e-4,
        "max |Δ| {:.3e} at row {} dim {}",
        worst.0,
        worst.1,
        worst.2
    );
}

#[test]
fn recover_from_ric_matches_the_shipped_new_joints() {
    let Some(dir) = reference_dir() else { return };
    let data = read_features(&dir.join("012314_new_joint_vecs.npy")).unwrap();
    let joints = read_joints(&dir.join("012314_new_joints.npy")).unwrap();
    let diff = max_abs_diff_joints(&recover_from_ric(&data), &joints);
    eprintln!("recover_from_ric vs new_joints: max |Δ| = {diff:.3e}");
    assert!(diff <= 1e-5, "max |Δ| {diff:.3e}");
}

#[test]
fn recover_from_rot_matches_the_shipped_new_joints() {
    let Some(dir) = reference_dir() else { return };
    let data = read_features(&dir.join("012314_new_joint_vecs.npy")).unwrap();
    let joints = read_joints(&dir.join("012314_new_joints.npy")).unwrap();
    let diff = max_abs_diff_joints(&recover_from_rot(&data, &target_skeleton(&dir)), &joints);
    eprintln!("recover_from_rot vs new_joints: max |Δ| = {diff:.3e}");
    assert!(diff <= 1e-5, "max |Δ| {diff:.3e}");
}

#[test]
fn target_bone_lengths_match_the_reference_offsets() {
    let Some(dir) = reference_dir() else { return };
    let skel = target_skeleton(&dir);
    let default = Skeleton::default();
    for j in 0..JOINTS {
        for c in 0..3 {
            assert!(
                (skel.offsets[j][c] - default.offsets[j][c]).abs() < 1e-6,
                "joint {j}"
            );
        }
    }
    // every frame of a processed clip carries the target lengths
    let joints = read_joints(&dir.join("012314_new_joints.npy")).unwrap();
    for pose in &joints {
        let lengths = bone_lengths(pose);
        for j in 1..JOINTS {
            assert!((lengths[j] - TARGET_BONE_LENGTHS[j]).abs() < 1e-5);
        }
    }
}

#[test]
fn processing_the_recovered_clip_round_trips_its_joints() {
    // process_file output, decoded by recover_from_ric, lands on the floor at the origin facing +Z
    // and reproduces the processed positions (minus the dropped last frame).
    let Some(dir) = reference_dir() else { return };
    let joints = read_joints(&dir.join("012314_new_joints.npy")).unwrap();
    let feats = process_file(&joints, &target_skeleton(&dir), FEET_THRESHOLD).unwrap();
    let back = recover_from_ric(&feats);
    // new_joints is already processed: on the floor, at the origin, facing +Z, retargeted.
    let diff = max_abs_diff_joints(&back, &joints[..back.len()]);
    eprintln!("recover_from_ric(process_file(new_joints)) vs new_joints: max |Δ| = {diff:.3e}");
    assert!(diff < 1e-4, "max |Δ| {diff:.3e}");
}
