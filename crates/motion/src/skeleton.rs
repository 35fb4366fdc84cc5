//! The 22-joint SMPL body skeleton of HumanML3D (`paramUtil.py`, `common/skeleton.py`), its
//! inverse kinematics (positions → per-joint local rotations) and forward kinematics.
//!
//! Axes: y up, +x body-left, +z forward; metres.

use crate::filter::gaussian_filter1d;
use crate::quat::{
    Cont6d, IDENTITY, Mat3, Quat, Vec3, add, cont6d_to_matrix, mat_vec, matmul, norm, normalize,
    qbetween, qbetween_dir, qinv, qmul, qrot, scale, sub,
};

/// Number of body joints.
pub const JOINTS: usize = 22;

/// One pose: the position (or offset) of each of the 22 joints.
pub type Pose = [Vec3; JOINTS];

/// Joint names, in index order.
pub const JOINT_NAMES: [&str; JOINTS] = [
    "pelvis",
    "left_hip",
    "right_hip",
    "spine1",
    "left_knee",
    "right_knee",
    "spine2",
    "left_ankle",
    "right_ankle",
    "spine3",
    "left_foot",
    "right_foot",
    "neck",
    "left_collar",
    "right_collar",
    "head",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
];

/// Parent of each joint (`-1` for the root), derived from the kinematic chains.
pub const PARENTS: [isize; JOINTS] = [
    -1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19,
];

/// `t2m_kinematic_chain`: right leg, left leg, spine to head, right arm, left arm. The order
/// matters: IK and FK walk the chains in this order.
pub const KINEMATIC_CHAIN: [&[usize]; 5] = [
    &[0, 2, 5, 8, 11],
    &[0, 1, 4, 7, 10],
    &[0, 3, 6, 9, 12, 15],
    &[9, 14, 17, 19, 21],
    &[9, 13, 16, 18, 20],
];

/// `t2m_raw_offsets`: unit rest direction of each joint relative to its parent.
pub const RAW_OFFSETS: Pose = [
    [0.0, 0.0, 0.0],
    [1.0, 0.0, 0.0],
    [-1.0, 0.0, 0.0],
    [0.0, 1.0, 0.0],
    [0.0, -1.0, 0.0],
    [0.0, -1.0, 0.0],
    [0.0, 1.0, 0.0],
    [0.0, -1.0, 0.0],
    [0.0, -1.0, 0.0],
    [0.0, 1.0, 0.0],
    [0.0, 0.0, 1.0],
    [0.0, 0.0, 1.0],
    [0.0, 1.0, 0.0],
    [1.0, 0.0, 0.0],
    [-1.0, 0.0, 0.0],
    [0.0, 0.0, 1.0],
    [0.0, -1.0, 0.0],
    [0.0, -1.0, 0.0],
    [0.0, -1.0, 0.0],
    [0.0, -1.0, 0.0],
    [0.0, -1.0, 0.0],
    [0.0, -1.0, 0.0],
];

/// Bone lengths (m) of HumanML3D's target skeleton (clip 000021), bone `i` = parent(i) → i;
/// entry 0 (the root) is 0. Read off `new_joints/012314.npy`, frame 0 (every processed clip is
/// retargeted to these lengths).
pub const TARGET_BONE_LENGTHS: [f32; JOINTS] = [
    0.0, 0.103074, 0.1098834, 0.1315683, 0.3936232, 0.3901881, 0.1431902, 0.432433, 0.4256434,
    0.0573647, 0.1433817, 0.1494187, 0.21936, 0.1374868, 0.1433828, 0.1030393, 0.131614, 0.1229843,
    0.2568398, 0.2630919, 0.2660119, 0.2698763,
];

/// `face_joint_indx = [r_hip, l_hip, r_shoulder, l_shoulder] = [2, 1, 17, 16]`.
///
/// Quirk kept from the official code: [`Skeleton::inverse_kinematics`] unpacks it as
/// `(l_hip, r_hip, sdr_r, sdr_l)`, so its hip term is `left_hip − right_hip` while
/// `process_file`'s initial facing unpacks it correctly.
pub const FACE_JOINT_INDX: [usize; 4] = [2, 1, 17, 16];

/// (ankle, foot) of the left side, used for foot contacts.
pub const FEET_LEFT: [usize; 2] = [7, 10];
/// (ankle, foot) of the right side, used for foot contacts.
pub const FEET_RIGHT: [usize; 2] = [8, 11];
/// Right knee and right ankle (`l_idx1, l_idx2`): the bones whose lengths set the retargeting scale.
pub const LEG_SCALE_BONES: [usize; 2] = [5, 8];
/// Joints whose x-mirror image is the partner joint (left ↔ right), used for mirroring.
pub const LEFT_CHAIN: [usize; 8] = [1, 4, 7, 10, 13, 16, 18, 20];
/// Right partners of [`LEFT_CHAIN`], position by position.
pub const RIGHT_CHAIN: [usize; 8] = [2, 5, 8, 11, 14, 17, 19, 21];

/// Rest offsets of the target skeleton: `RAW_OFFSETS[i] · TARGET_BONE_LENGTHS[i]`.
pub fn target_offsets() -> Pose {
    std::array::from_fn(|i| scale(RAW_OFFSETS[i], TARGET_BONE_LENGTHS[i]))
}

/// Bone lengths of one pose: `|p_i − p_parent(i)|` (0 for the root).
pub fn bone_lengths(pose: &Pose) -> [f32; JOINTS] {
    std::array::from_fn(|i| match PARENTS[i] {
        p if p < 0 => 0.0,
        p => norm(sub(pose[i], pose[p as usize])),
    })
}

/// The per-joint rest offsets derived from a pose's bone lengths along [`RAW_OFFSETS`].
pub fn offsets_from_pose(pose: &Pose) -> Pose {
    let lengths = bone_lengths(pose);
    std::array::from_fn(|i| scale(RAW_OFFSETS[i], lengths[i]))
}

/// A skeleton with the HumanML3D topology and a set of rest offsets (`[22][3]`, m).
#[derive(Debug, Clone, PartialEq)]
pub struct Skeleton {
    /// Rest offset of each joint from its parent.
    pub offsets: Pose,
}

impl Default for Skeleton {
    /// The target skeleton every processed clip is retargeted to.
    fn default() -> Self {
        Self {
            offsets: target_offsets(),
        }
    }
}

impl Skeleton {
    /// A skeleton with the given rest offsets.
    pub fn new(offsets: Pose) -> Self {
        Self { offsets }
    }

    /// Per-frame root facing quaternions (`[T]`), world → facing, as `inverse_kinematics_np`
    /// computes them: across = `(p[1] − p[2]) + (p[17] − p[16])` (the index-swap quirk),
    /// forward = `ŷ × across`, optionally Gaussian-smoothed (σ = 20 frames, nearest edges),
    /// then `qbetween(forward, +Z)`; frame 0 is forced to the identity (quirk).
    pub fn root_facing(joints: &[Pose], smooth_forward: bool) -> Vec<Quat> {
        let [l_hip, r_hip, sdr_r, sdr_l] = FACE_JOINT_INDX;
        // forward = ŷ × across = (across_z, 0, −across_x); only x and z are smoothed (y is 0).
        let forward: Vec<[f64; 2]> = joints
            .iter()
            .map(|p| {
                let across = normalize(add(sub(p[r_hip], p[l_hip]), sub(p[sdr_r], p[sdr_l])));
                [across[2] as f64, -across[0] as f64]
            })
            .collect();
        let forward = if smooth_forward {
            gaussian_filter1d(&forward, 20.0, 4.0)
        } else {
            forward
        };
        let mut quats: Vec<Quat> = forward
            .iter()
            .map(|f| {
                let n = (f[0] * f[0] + f[1] * f[1]).sqrt();
                qbetween([(f[0] / n) as f32, 0.0, (f[1] / n) as f32], [0.0, 0.0, 1.0])
            })
            .collect();
        if let Some(first) = quats.first_mut() {
            *first = IDENTITY;
        }
        quats
    }

    /// HumanML3D inverse kinematics: joint positions `[T][22][3]` → local rotations `[T][22]`.
    ///
    /// Joint 0 holds the root facing ([`Skeleton::root_facing`]). Along each chain, starting
    /// from `R = root` (also for the arm chains that start at joint 9 — a quirk FK mirrors),
    /// `rot = qbetween(raw_offset[b], normalize(p_b − p_a))`, `local[b] = R⁻¹ ⊗ rot`, `R = R ⊗ local[b]`
    /// (which is `rot` up to rounding, so we take `rot`).
    /// Only bone directions are used, so the result does not depend on `self.offsets`.
    pub fn inverse_kinematics(joints: &[Pose], smooth_forward: bool) -> Vec<[Quat; JOINTS]> {
        let roots = Self::root_facing(joints, smooth_forward);
        joints
            .iter()
            .zip(roots)
            .map(|(p, root)| {
                let mut quat = [IDENTITY; JOINTS];
                quat[0] = root;
                for chain in KINEMATIC_CHAIN {
                    let mut r = root;
                    for pair in chain.windows(2) {
                        let (a, b) = (pair[0], pair[1]);
                        let rot = qbetween_dir(RAW_OFFSETS[b], sub(p[b], p[a]));
                        quat[b] = qmul(qinv(r), rot);
                        // The official `R = R ⊗ local` is `rot` in exact arithmetic.
                        r = rot;
                    }
                }
                quat
            })
            .collect()
    }

    /// Forward kinematics from local quaternions `[T][22]` and root positions `[T][3]` to joint
    /// positions `[T][22][3]`: along each chain `R = q_0`, `R = R ⊗ q_j`,
    /// `p_j = qrot(R, offset_j) + p_parent`.
    pub fn forward_kinematics(&self, quats: &[[Quat; JOINTS]], root: &[Vec3]) -> Vec<Pose> {
        quats
            .iter()
            .zip(root)
            .map(|(q, &root)| {
                let mut pose = [[0.0; 3]; JOINTS];
                pose[0] = root;
                for chain in KINEMATIC_CHAIN {
                    let mut r = q[0];
                    for pair in chain.windows(2) {
                        let (a, b) = (pair[0], pair[1]);
                        r = qmul(r, q[b]);
                        pose[b] = add(qrot(r, self.offsets[b]), pose[a]);
                    }
                }
                pose
            })
            .collect()
    }

    /// Forward kinematics from 6D rotations `[T][22][6]` (joint 0 = root) and root positions:
    /// the matrix form of [`Skeleton::forward_kinematics`] (`R = M_0`, `R = R · M_j`).
    pub fn forward_kinematics_cont6d(&self, rots: &[[Cont6d; JOINTS]], root: &[Vec3]) -> Vec<Pose> {
        rots.iter()
            .zip(root)
            .map(|(c, &root)| {
                let mats: [Mat3; JOINTS] = std::array::from_fn(|j| cont6d_to_matrix(&c[j]));
                let mut pose = [[0.0; 3]; JOINTS];
                pose[0] = root;
                for chain in KINEMATIC_CHAIN {
                    let mut r = mats[0];
                    for pair in chain.windows(2) {
                        let (a, b) = (pair[0], pair[1]);
                        r = matmul(&r, &mats[b]);
                        pose[b] = add(mat_vec(&r, self.offsets[b]), pose[a]);
                    }
                }
                pose
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parents_follow_the_chains() {
        for chain in KINEMATIC_CHAIN {
            for pair in chain.windows(2) {
                assert_eq!(PARENTS[pair[1]], pair[0] as isize);
            }
        }
        let covered: usize = KINEMATIC_CHAIN.iter().map(|c| c.len() - 1).sum();
        assert_eq!(covered, JOINTS - 1);
    }

    #[test]
    fn left_and_right_chains_mirror_in_rest_pose() {
        for (l, r) in LEFT_CHAIN.iter().zip(RIGHT_CHAIN) {
            let (a, b) = (RAW_OFFSETS[*l], RAW_OFFSETS[r]);
            assert_eq!([a[0], a[1], a[2]], [-b[0], b[1], b[2]]);
        }
    }

    #[test]
    fn ik_then_fk_reproduces_a_pose_with_its_own_lengths() {
        // A pose built by FK from arbitrary rotations; IK must recover the same positions.
        let skel = Skeleton::default();
        let q: [Quat; JOINTS] = std::array::from_fn(|j| {
            let a = 0.1 * j as f32;
            crate::quat::qnormalize([1.0, 0.3 * a.sin(), 0.2 * a.cos(), 0.25 * (2.0 * a).sin()])
        });
        let mut q0 = q;
        q0[0] = IDENTITY;
        let poses = skel.forward_kinematics(&[q0], &[[0.1, 0.9, -0.2]]);
        let back = Skeleton::inverse_kinematics(&poses, false);
        let again = skel.forward_kinematics(&back, &[poses[0][0]]);
        for j in 0..JOINTS {
            for c in 0..3 {
                assert!((again[0][j][c] - poses[0][j][c]).abs() < 2e-5, "joint {j}");
            }
        }
        let lengths = bone_lengths(&poses[0]);
        for j in 1..JOINTS {
            assert!((lengths[j] - TARGET_BONE_LENGTHS[j]).abs() < 1e-5);
        }
    }

    #[test]
    fn cont6d_fk_equals_quaternion_fk() {
        let skel = Skeleton::default();
        let q: [Quat; JOINTS] = std::array::from_fn(|j| {
            let a = 0.37 * j as f32;
            crate::quat::qnormalize([0.8, a.sin(), 0.5 * a.cos(), -0.3])
        });
        let c: [Cont6d; JOINTS] = std::array::from_fn(|j| crate::quat::quat_to_cont6d(q[j]));
        let root = [[0.5, 1.0, 0.2]];
        let a = skel.forward_kinematics(&[q], &root);
        let b = skel.forward_kinematics_cont6d(&[c], &root);
        for j in 0..JOINTS {
            for k in 0..3 {
                assert!((a[0][j][k] - b[0][j][k]).abs() < 1e-5);
            }
        }
    }
}
