//! Filling a gap of a motion by interpolating its joint rotations: spherical linear
//! interpolation (slerp) and spherical quadrangle interpolation (SQUAD, Shoemake 1987), which
//! also reads the frames beside the gap's two ends so that the rotations' rate of change
//! carries through them (Table A4's SQUAD row).
//!
//! The rotations are HumanML3D's local ones ([`Skeleton::inverse_kinematics`]), the root
//! position is interpolated linearly, and [`Skeleton::forward_kinematics`] rebuilds the joints.

use crate::quat::{Quat, qinv, qmul, qnormalize};
use crate::skeleton::{JOINTS, Pose, Skeleton};

/// `q` or `−q`, whichever is nearer `reference` (the same rotation; shortest arcs follow).
fn near(q: Quat, reference: Quat) -> Quat {
    let d: f32 = q.iter().zip(&reference).map(|(a, b)| a * b).sum();
    if d < 0.0 { q.map(|v| -v) } else { q }
}

/// The logarithm `(0, θ n)` of a unit quaternion `(cos θ, sin θ n)`.
fn qlog(q: Quat) -> Quat {
    let v = (q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    let theta = v.atan2(q[0]);
    let k = if v > 1e-9 { theta / v } else { 1.0 };
    [0.0, k * q[1], k * q[2], k * q[3]]
}

/// The exponential of a pure quaternion `(0, θ n)`: `(cos θ, sin θ n)`.
fn qexp(q: Quat) -> Quat {
    let theta = (q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    let k = if theta > 1e-9 {
        theta.sin() / theta
    } else {
        1.0
    };
    [theta.cos(), k * q[1], k * q[2], k * q[3]]
}

/// Spherical linear interpolation between unit quaternions, `t ∈ [0, 1]`, the shorter arc.
pub fn slerp(a: Quat, b: Quat, t: f32) -> Quat {
    let b = near(b, a);
    let step = qlog(qmul(qinv(a), b)).map(|v| v * t);
    qnormalize(qmul(a, qexp(step)))
}

/// SQUAD's inner control point at `q` between its neighbours `prev` and `next`:
/// `q · exp(−(log(q⁻¹ next) + log(q⁻¹ prev)) / 4)`.
fn control(prev: Quat, q: Quat, next: Quat) -> Quat {
    let (prev, next) = (near(prev, q), near(next, q));
    let a = qlog(qmul(qinv(q), next));
    let b = qlog(qmul(qinv(q), prev));
    qnormalize(qmul(q, qexp(std::array::from_fn(|i| -(a[i] + b[i]) / 4.0))))
}

/// SQUAD from `q1` to `q2` (`t ∈ [0, 1]`), their outer neighbours `q0` and `q3`:
/// `slerp(slerp(q1, q2, t), slerp(s1, s2, t), 2t(1 − t))`.
pub fn squad(q0: Quat, q1: Quat, q2: Quat, q3: Quat, t: f32) -> Quat {
    let q2 = near(q2, q1);
    let (s1, s2) = (control(q0, q1, q2), control(q1, q2, q3));
    slerp(slerp(q1, q2, t), slerp(s1, s2, t), 2.0 * t * (1.0 - t))
}

/// How rotations are interpolated across the gap.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RotationInterpolation {
    /// Slerp between the frames just outside the gap.
    Slerp,
    /// SQUAD through them and their outer neighbours.
    Squad,
}

/// `joints` with frames `gap` (`start ≥ 2`, at least two frames after it) rebuilt: each
/// joint's local rotation interpolated between frames `start − 1` and `end` (SQUAD also reads
/// `start − 2` and `end + 1`), the root position linearly, forward kinematics on `skeleton`.
/// The frames outside the gap are returned unchanged. Panics where the gap leaves fewer
/// frames around it (callers check).
pub fn fill_gap(
    joints: &[Pose],
    gap: std::ops::Range<usize>,
    skeleton: &Skeleton,
    how: RotationInterpolation,
) -> Vec<Pose> {
    let (a, b) = (gap.start - 1, gap.end);
    // HumanML3D's IK forces its first frame's root rotation to the identity: a leading copy
    // takes that, and is dropped
    let keys = [a - 1, a - 1, a, b, b + 1];
    let poses: Vec<Pose> = keys.iter().map(|&f| joints[f]).collect();
    let rotations = &Skeleton::inverse_kinematics(&poses, false)[1..];
    let mut out = joints.to_vec();
    let n = (b - a) as f32;
    for f in gap {
        let t = (f - a) as f32 / n;
        let quats: [Quat; JOINTS] = std::array::from_fn(|j| {
            let [q0, q1, q2, q3] = std::array::from_fn(|k| rotations[k][j]);
            match how {
                RotationInterpolation::Slerp => slerp(q1, q2, t),
                RotationInterpolation::Squad => squad(q0, q1, q2, q3, t),
            }
        });
        let root =
            std::array::from_fn(|c| joints[a][0][c] + t * (joints[b][0][c] - joints[a][0][c]));
        out[f] = skeleton.forward_kinematics(&[quats], &[root])[0];
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::quat::{qrot, yaw};

    fn close(a: Quat, b: Quat) -> bool {
        let b = near(b, a);
        a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-5)
    }

    #[test]
    fn slerp_and_squad_follow_a_steady_turn_exactly() {
        // a constant-rate yaw: both interpolants reproduce it between the keys
        let q = |k: f32| yaw(0.3 * k);
        for t in [0.0, 0.25, 0.5, 0.9, 1.0] {
            assert!(close(slerp(q(1.0), q(2.0), t), q(1.0 + t)), "slerp {t}");
            assert!(
                close(squad(q(0.0), q(1.0), q(2.0), q(3.0), t), q(1.0 + t)),
                "squad {t}"
            );
        }
        // the shorter arc: −q is the same rotation
        let m = slerp(q(0.0), q(2.0).map(|v| -v), 0.5);
        let v = [1.0, 0.0, 0.0];
        let (a, b) = (qrot(m, v), qrot(q(1.0), v));
        assert!(a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-5));
    }

    #[test]
    fn a_gap_in_a_still_pose_is_filled_with_that_pose() {
        let skeleton = Skeleton::default();
        let mut rest = [[0.0f32; 3]; JOINTS];
        for j in 1..JOINTS {
            let p = crate::skeleton::PARENTS[j] as usize;
            rest[j] = std::array::from_fn(|c| rest[p][c] + skeleton.offsets[j][c]);
        }
        let mut joints = vec![rest; 12];
        for pose in &mut joints[4..8] {
            *pose = [[9.0; 3]; JOINTS];
        }
        for how in [RotationInterpolation::Slerp, RotationInterpolation::Squad] {
            let filled = fill_gap(&joints, 4..8, &skeleton, how);
            for pose in &filled {
                for j in 0..JOINTS {
                    for c in 0..3 {
                        assert!((pose[j][c] - rest[j][c]).abs() < 1e-4, "{how:?} joint {j}");
                    }
                }
            }
        }
    }
}
