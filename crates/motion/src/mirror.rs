//! Left/right mirroring of joint positions (`swap_left_right` of `raw_pose_processing.ipynb`),
//! which HumanML3D uses to double its data (`M`-prefixed clips).

use crate::skeleton::{LEFT_CHAIN, Pose, RIGHT_CHAIN};

/// Mirrors a clip across the x = 0 plane: negates x and swaps each left joint with its right
/// partner. `[T][22][3]` → `[T][22][3]`.
pub fn mirror_joints(joints: &[Pose]) -> Vec<Pose> {
    joints
        .iter()
        .map(|pose| {
            let mut out: Pose = pose.map(|[x, y, z]| [-x, y, z]);
            for (&l, &r) in LEFT_CHAIN.iter().zip(&RIGHT_CHAIN) {
                out.swap(l, r);
            }
            out
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mirroring_twice_is_the_identity_and_swaps_sides() {
        let pose: Pose = std::array::from_fn(|j| [j as f32, 2.0 * j as f32, -(j as f32)]);
        let once = mirror_joints(&[pose]);
        assert_eq!(once[0][1], [-2.0, 4.0, -2.0]); // right hip (2) moved to the left-hip slot, x negated
        assert_eq!(once[0][0], [-0.0, 0.0, -0.0]);
        assert_eq!(mirror_joints(&once)[0], pose);
    }
}
