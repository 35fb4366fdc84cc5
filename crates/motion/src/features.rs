//! The 263-dimensional HumanML3D feature representation and `process_file`
//! (`motion_representation.ipynb`), joints → features.
//!
//! Row `t` of a clip with `T` raw frames (`t = 0..T−2`, one frame is dropped):
//!
//! | dims | content |
//! |---|---|
//! | `[0]` | root yaw velocity: `asin(y)` of `r_rot[t+1] ⊗ r_rot[t]⁻¹`, i.e. the **half** yaw increment (rad/frame) |
//! | `[1:3]` | root linear velocity (x, z), rotated by `r_rot[t+1]` (m/frame) |
//! | `[3]` | root height |
//! | `[4:67]` | root-relative, facing-aligned positions of joints 1..21 (y is the absolute height) |
//! | `[67:193]` | 6D local rotations of joints 1..21 |
//! | `[193:259]` | velocities of all 22 joints, rotated by `r_rot[t]` (not `t+1`) |
//! | `[259:263]` | foot contacts of joints 7, 10, 8, 11 |

use std::ops::Range;

use crate::error::{MotionError, Result};
use crate::quat::{
    add, normalize, qbetween, qbetween_dir, qinv, qmul, qrot, qrot_yaw, quat_to_cont6d, scale, sub,
};
use crate::skeleton::{
    FEET_LEFT, FEET_RIGHT, JOINTS, KINEMATIC_CHAIN, LEG_SCALE_BONES, Pose, RAW_OFFSETS, Skeleton,
    offsets_from_pose,
};

/// Width of a feature row.
pub const FEATURE_DIM: usize = 263;
/// One frame of features.
pub type FeatureRow = [f32; FEATURE_DIM];

/// Root yaw velocity (half-angle, rad/frame).
pub const ROOT_ROT_VEL: Range<usize> = 0..1;
/// Root linear velocity in the next frame's facing frame (x, z).
pub const ROOT_LIN_VEL: Range<usize> = 1..3;
/// Root height.
pub const ROOT_Y: Range<usize> = 3..4;
/// Root-relative joint positions of joints 1..21.
pub const RIC: Range<usize> = 4..67;
/// 6D rotations of joints 1..21.
pub const ROT: Range<usize> = 67..193;
/// Local velocities of joints 0..21.
pub const LOCAL_VEL: Range<usize> = 193..259;
/// Foot contacts (left ankle, left foot, right ankle, right foot).
pub const FOOT_CONTACT: Range<usize> = 259..263;
/// The groups whose standard deviations `cal_mean_variance` averages.
pub const FEATURE_GROUPS: [Range<usize>; 7] = [
    ROOT_ROT_VEL,
    ROOT_LIN_VEL,
    ROOT_Y,
    RIC,
    ROT,
    LOCAL_VEL,
    FOOT_CONTACT,
];

/// HumanML3D's foot-contact threshold on the squared per-frame displacement (m²).
pub const FEET_THRESHOLD: f32 = 0.002;

/// Retargets a clip to `target`'s bone lengths (`uniform_skeleton`): the root trajectory is
/// scaled by the ratio of right-thigh + right-shin lengths (target over frame 0 of the source);
/// each bone keeps its direction and takes the target offset.
///
/// The official code runs IK (unsmoothed) and then FK with the target offsets. Along every
/// chain FK's accumulated rotation `R ⊗ (R⁻¹ ⊗ rot_b)` is, in exact arithmetic, the bone's
/// shortest-arc rotation `rot_b = qbetween(raw_offset_b, dir_b)`, so we apply `rot_b` to the
/// target offset directly: the same result to float rounding (see the conformance test), in a
/// fraction of the time.
///
/// `positions`: `[T][22][3]`. Returns `[T][22][3]`.
pub fn uniform_skeleton(positions: &[Pose], target: &Skeleton) -> Vec<Pose> {
    let Some(first) = positions.first() else {
        return Vec::new();
    };
    let leg = |o: &Pose| -> f32 {
        LEG_SCALE_BONES
            .iter()
            .map(|&j| o[j].iter().fold(0.0f32, |m, v| m.max(v.abs())))
            .sum()
    };
    let ratio = leg(&target.offsets) / leg(&offsets_from_pose(first));
    positions
        .iter()
        .map(|p| {
            let mut out = [[0.0f32; 3]; JOINTS];
            out[0] = scale(p[0], ratio);
            for chain in KINEMATIC_CHAIN {
                for pair in chain.windows(2) {
                    let (a, b) = (pair[0], pair[1]);
                    let rot = qbetween_dir(RAW_OFFSETS[b], sub(p[b], p[a]));
                    out[b] = add(out[a], qrot(rot, target.offsets[b]));
                }
            }
            out
        })
        .collect()
}

/// Index of the first frame of `joints` holding a non-finite value.
fn first_non_finite(joints: &[Pose]) -> Option<usize> {
    joints
        .iter()
        .position(|p| p.as_flattened().iter().any(|v| !v.is_finite()))
}

/// HumanML3D `process_file`: raw joint positions `[T][22][3]` (y up, m) → features `[T−1][263]`.
///
/// Steps: retarget to `target` ([`uniform_skeleton`]); put the lowest joint of the clip on the
/// floor; move the frame-0 root to the xz origin; rotate so that frame 0 faces +Z (hips and
/// shoulders in the correct order); foot contacts from squared displacements `< feet_threshold`;
/// IK with the smoothed root facing; assemble the rows described in the module docs.
///
/// Errors: fewer than 2 frames, non-finite input, or non-finite output (a degenerate skeleton,
/// e.g. two coincident joints).
pub fn process_file(
    positions: &[Pose],
    target: &Skeleton,
    feet_threshold: f32,
) -> Result<Vec<FeatureRow>> {
    if positions.len() < 2 {
        return Err(MotionError::TooShort {
            frames: positions.len(),
            min: 2,
        });
    }
    if let Some(frame) = first_non_finite(positions) {
        return Err(MotionError::NonFinite {
            what: "input joint positions",
            frame,
        });
    }
    let mut pos = uniform_skeleton(positions, target);

    let floor = pos
        .iter()
        .flat_map(|p| p.iter().map(|j| j[1]))
        .fold(f32::INFINITY, f32::min);
    let origin = pos[0][0];
    let (dx, dz) = (origin[0], origin[2]);
    for p in pos.iter_mut() {
        for j in p.iter_mut() {
            *j = [j[0] - dx, j[1] - floor, j[2] - dz];
        }
    }

    // Initial facing with the correct joint order: r_hip 2, l_hip 1, r_shoulder 17, l_shoulder 16.
    let p0 = pos[0];
    let across = normalize(add(sub(p0[2], p0[1]), sub(p0[17], p0[16])));
    let forward_init = normalize([across[2], 0.0, -across[0]]);
    let face_init = qbetween(forward_init, [0.0, 0.0, 1.0]);
    for p in pos.iter_mut() {
        for j in p.iter_mut() {
            *j = qrot(face_init, *j);
        }
    }
    let global = pos.clone();
    let frames = pos.len();

    let contact = |t: usize, j: usize| -> f32 {
        let d = sub(global[t + 1][j], global[t][j]);
        if d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < feet_threshold {
            1.0
        } else {
            0.0
        }
    };

    // The root facing is a pure yaw (qbetween of two horizontal vectors), so rotations by it
    // take the yaw shortcut.
    let quats = Skeleton::inverse_kinematics(&pos, true);
    let r_rot: Vec<_> = quats.iter().map(|q| q[0]).collect();

    let mut rows: Vec<FeatureRow> = vec![[0.0f32; FEATURE_DIM]; frames - 1];
    for (t, row) in rows.iter_mut().enumerate() {
        let r_vel = qmul(r_rot[t + 1], qinv(r_rot[t]));
        row[0] = r_vel[2].asin();
        let velocity = qrot_yaw(r_rot[t + 1], sub(pos[t + 1][0], pos[t][0]));
        row[1] = velocity[0];
        row[2] = velocity[2];
        row[3] = pos[t][0][1];
        let root = pos[t][0];
        for j in 1..JOINTS {
            let p = pos[t][j];
            let ric = qrot_yaw(r_rot[t], [p[0] - root[0], p[1], p[2] - root[2]]);
            row[RIC.start + 3 * (j - 1)..][..3].copy_from_slice(&ric);
            row[ROT.start + 6 * (j - 1)..][..6].copy_from_slice(&quat_to_cont6d(quats[t][j]));
        }
        for j in 0..JOINTS {
            let v = qrot_yaw(r_rot[t], sub(global[t + 1][j], global[t][j]));
            row[LOCAL_VEL.start + 3 * j..][..3].copy_from_slice(&v);
        }
        row[FOOT_CONTACT.start] = contact(t, FEET_LEFT[0]);
        row[FOOT_CONTACT.start + 1] = contact(t, FEET_LEFT[1]);
        row[FOOT_CONTACT.start + 2] = contact(t, FEET_RIGHT[0]);
        row[FOOT_CONTACT.start + 3] = contact(t, FEET_RIGHT[1]);
        if !row.iter().fold(true, |ok, v| ok & v.is_finite()) {
            return Err(MotionError::NonFinite {
                what: "features (degenerate skeleton?)",
                frame: t,
            });
        }
    }
    Ok(rows)
}
