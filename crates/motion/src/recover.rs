//! The inverse of `process_file`: features `[T][263]` → global joint positions `[T][22][3]`
//! (`recover_root_rot_pos`, `recover_from_ric`, `recover_from_rot`).

use crate::features::{FeatureRow, RIC, ROT};
use crate::quat::{Cont6d, Quat, Vec3, qinv, qrot, quat_to_cont6d};
use crate::skeleton::{JOINTS, Pose, Skeleton};

/// Root rotations `[T]` (world → facing, pure yaw) and root positions `[T][3]` of a clip.
///
/// The yaw angle is the exclusive cumulative sum of dim 0 (`ang[0] = 0`), used directly as the
/// quaternion's half-angle: `q_t = (cos ang_t, 0, sin ang_t, 0)`. Root xz is the cumulative sum,
/// from `r_0 = 0`, of row `t−1`'s velocity rotated back by `q_t⁻¹`; root y is dim 3.
/// Sums accumulate in `f64`, as torch's CPU `cumsum` does for `f32`.
pub fn recover_root_rot_pos(data: &[FeatureRow]) -> (Vec<Quat>, Vec<Vec3>) {
    let mut rots = Vec::with_capacity(data.len());
    let mut pos = Vec::with_capacity(data.len());
    let mut angle = 0.0f64;
    let (mut x, mut z) = (0.0f64, 0.0f64);
    for (t, row) in data.iter().enumerate() {
        if t > 0 {
            angle += data[t - 1][0] as f64;
        }
        let a = angle as f32;
        let q = [a.cos(), 0.0, a.sin(), 0.0];
        if t > 0 {
            let v = qrot(qinv(q), [data[t - 1][1], 0.0, data[t - 1][2]]);
            x += v[0] as f64;
            z += v[2] as f64;
        }
        rots.push(q);
        pos.push([x as f32, row[3], z as f32]);
    }
    (rots, pos)
}

/// Global joint positions from the root trajectory and the rotation-invariant positions
/// (dims 4..67): `p_j = qrot(q_t⁻¹, ric_j) + (r_x, 0, r_z)`, joint 0 = the root itself.
///
/// `data`: `[T][263]` → `[T][22][3]`.
pub fn recover_from_ric(data: &[FeatureRow]) -> Vec<Pose> {
    let (rots, root) = recover_root_rot_pos(data);
    data.iter()
        .zip(rots.iter().zip(&root))
        .map(|(row, (&q, &r))| {
            let inv = qinv(q);
            std::array::from_fn(|j| {
                if j == 0 {
                    return r;
                }
                let o = RIC.start + 3 * (j - 1);
                let p = qrot(inv, [row[o], row[o + 1], row[o + 2]]);
                [p[0] + r[0], p[1], p[2] + r[2]]
            })
        })
        .collect()
}

/// Global joint positions from the root trajectory and the 6D rotations (dims 67..193) through
/// forward kinematics with `skeleton`'s offsets; the root's 6D rotation is that of `q_t`.
///
/// `data`: `[T][263]` → `[T][22][3]`.
pub fn recover_from_rot(data: &[FeatureRow], skeleton: &Skeleton) -> Vec<Pose> {
    let (rots, root) = recover_root_rot_pos(data);
    let cont6d: Vec<[Cont6d; JOINTS]> = data
        .iter()
        .zip(&rots)
        .map(|(row, &q)| {
            std::array::from_fn(|j| match j {
                0 => quat_to_cont6d(q),
                _ => row[ROT.start + 6 * (j - 1)..][..6]
                    .try_into()
                    .expect("6 values"),
            })
        })
        .collect();
    skeleton.forward_kinematics_cont6d(&cont6d, &root)
}
