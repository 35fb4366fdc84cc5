//! BVH export: a motion of 22 joint positions fitted onto the HumanML3D skeleton as a BVH
//! hierarchy (rest offsets, one local rotation per joint, root translation), and its text.
//!
//! HumanML3D's own IK stores, at each joint, the rotation of the bone *into* it relative to
//! the root's, and restarts the arm chains at the root; a BVH joint instead rotates all its
//! children, relative to its parent. [`BvhMotion::fit`] therefore solves the BVH form directly,
//! per frame, with global rotations `G_j`:
//! - a joint with one child turns its parent's frame by the shortest arc that points the
//!   child's rest offset along the child's actual direction (no twist is invented);
//! - the two hubs, the pelvis (children: both hips and spine1) and spine3 (neck and both
//!   collars), take the frame (a triad) that points spine1 (resp. the neck) exactly and the
//!   hip (resp. collar) axis as closely as it can;
//! - the end joints (feet, head, wrists) keep their parent's frame.
//!
//! The rest offsets are the motion's own ([`rest_offsets`]): each bone's mean length, along
//! HumanML3D's rest directions, except the hubs' children, which take the mean direction
//! they have in their hub's frame. SMPL's hubs are rigid, so real motions fit them closely;
//! [`BvhMotion::joints`] (forward kinematics of the fit, what the BVH file holds) differs from
//! the input only where a generated motion's bones stretch or its hubs bend. Rotations are
//! written as `Zrotation Xrotation Yrotation` (`L = Rz·Rx·Ry`), degrees; positions in metres.

use std::fmt::Write as _;

use crate::error::{MotionError, Result};
use crate::quat::Vec3;
use crate::skeleton::{JOINT_NAMES, JOINTS, PARENTS, Pose, RAW_OFFSETS};

type V3 = [f64; 3];
type M3 = [[f64; 3]; 3];

const IDENTITY: M3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

/// Hub joints and the children that set their frame: `(joint, primary child, axis from, axis to)`.
const HUBS: [(usize, usize, usize, usize); 2] = [(0, 3, 1, 2), (9, 12, 13, 14)];

/// Length of the `End Site` offsets of the end joints, metres.
const END_SITE_M: f64 = 0.05;

/// A motion on a BVH hierarchy of the 22 HumanML3D joints.
#[derive(Debug, Clone, PartialEq)]
pub struct BvhMotion {
    /// Rest offset of each joint from its parent, metres (the root's is 0).
    pub offsets: Pose,
    /// Pelvis position per frame, metres, `[T]`.
    pub root: Vec<Vec3>,
    /// Local rotation of each joint per frame as `(z, x, y)` Euler angles in degrees, with
    /// `L = Rz(z)·Rx(x)·Ry(y)`, `[T][22]`.
    pub euler_zxy: Vec<[[f64; 3]; JOINTS]>,
}

fn v64(v: Vec3) -> V3 {
    v.map(f64::from)
}

fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: V3, b: V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// `a / |a|`, or `None` for a (near) zero vector.
fn unit(a: V3) -> Option<V3> {
    let n = dot(a, a).sqrt();
    (n > 1e-9).then(|| a.map(|x| x / n))
}

fn mat_vec(m: &M3, v: V3) -> V3 {
    [dot(m[0], v), dot(m[1], v), dot(m[2], v)]
}

fn matmul(a: &M3, b: &M3) -> M3 {
    std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| a[i][k] * b[k][j]).sum()))
}

fn transpose(m: &M3) -> M3 {
    std::array::from_fn(|i| std::array::from_fn(|j| m[j][i]))
}

/// The rotation (Rodrigues) taking unit `a` to unit `b` by the shortest arc; the identity
/// when they (nearly) agree, a half turn about an axis normal to `a` when opposite.
fn shortest_arc(a: V3, b: V3) -> M3 {
    let c = dot(a, b);
    let axis = cross(a, b);
    if c < -1.0 + 1e-12 {
        let helper = if a[0].abs() < 0.9 {
            [1.0, 0.0, 0.0]
        } else {
            [0.0, 1.0, 0.0]
        };
        let n = unit(cross(a, helper)).unwrap_or([0.0, 0.0, 1.0]);
        return std::array::from_fn(|i| {
            std::array::from_fn(|j| 2.0 * n[i] * n[j] - f64::from(i == j))
        });
    }
    let k = 1.0 / (1.0 + c);
    let [x, y, z] = axis;
    [
        [c + k * x * x, k * x * y - z, k * x * z + y],
        [k * x * y + z, c + k * y * y, k * y * z - x],
        [k * x * z - y, k * y * z + x, c + k * z * z],
    ]
}

/// The orthonormal frame `[u, w, u × w]` (as columns) of `primary` and the part of
/// `secondary` normal to it, or `None` where either degenerates.
fn triad(primary: V3, secondary: V3) -> Option<M3> {
    let u = unit(primary)?;
    let w = unit(sub(secondary, u.map(|x| x * dot(secondary, u))))?;
    let n = cross(u, w);
    Some(std::array::from_fn(|i| [u[i], w[i], n[i]]))
}

/// `Rz(z)·Rx(x)·Ry(y)`, angles in degrees.
fn euler_zxy_matrix([z, x, y]: [f64; 3]) -> M3 {
    let (sz, cz) = z.to_radians().sin_cos();
    let (sx, cx) = x.to_radians().sin_cos();
    let (sy, cy) = y.to_radians().sin_cos();
    let rz = [[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]];
    let rx = [[1.0, 0.0, 0.0], [0.0, cx, -sx], [0.0, sx, cx]];
    let ry = [[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]];
    matmul(&rz, &matmul(&rx, &ry))
}

/// The `(z, x, y)` angles in degrees of a rotation `Rz·Rx·Ry`; at gimbal lock (`x = ±90°`)
/// `y` is 0 and `z` takes the whole turn.
fn matrix_euler_zxy(m: &M3) -> [f64; 3] {
    let x = m[2][1].clamp(-1.0, 1.0).asin();
    let (z, y) = if x.cos() > 1e-7 {
        ((-m[0][1]).atan2(m[1][1]), (-m[2][0]).atan2(m[2][2]))
    } else {
        (m[1][0].atan2(m[0][0]), 0.0)
    };
    [z.to_degrees(), x.to_degrees(), y.to_degrees()]
}

/// The children of each joint, in index order.
fn children() -> [Vec<usize>; JOINTS] {
    std::array::from_fn(|j| (0..JOINTS).filter(|&c| PARENTS[c] == j as isize).collect())
}

/// The global rotations of one frame `p` on rest offsets `o`.
fn global_rotations(
    p: &[V3; JOINTS],
    o: &[V3; JOINTS],
    kids: &[Vec<usize>; JOINTS],
) -> [M3; JOINTS] {
    let mut g = [IDENTITY; JOINTS];
    for j in 0..JOINTS {
        let parent = match PARENTS[j] {
            -1 => IDENTITY,
            q => g[q as usize],
        };
        let hub = HUBS.iter().find(|h| h.0 == j);
        g[j] = match (hub, kids[j].as_slice()) {
            (Some(h), _) => match (hub_rest_frame(o, h), hub_frame(p, h)) {
                (Some(rest), Some(now)) => matmul(&now, &transpose(&rest)),
                _ => parent,
            },
            (None, [c]) => match (unit(mat_vec(&parent, o[*c])), unit(sub(p[*c], p[j]))) {
                (Some(from), Some(to)) => matmul(&shortest_arc(from, to), &parent),
                _ => parent,
            },
            _ => parent,
        };
    }
    g
}

/// The frame of hub `(j, a, l, r)` in pose `p`: `triad(p_a − p_j, p_l − p_r)`.
fn hub_frame(p: &[V3; JOINTS], &(j, a, l, r): &(usize, usize, usize, usize)) -> Option<M3> {
    triad(sub(p[a], p[j]), sub(p[l], p[r]))
}

/// The frame of hub `(j, a, l, r)` at rest, from offsets `o` (relative to the hub):
/// `triad(o_a, o_l − o_r)`.
fn hub_rest_frame(o: &[V3; JOINTS], &(_, a, l, r): &(usize, usize, usize, usize)) -> Option<M3> {
    triad(o[a], sub(o[l], o[r]))
}

/// The rest offsets of a motion (`[T]` poses, finite): per bone its mean length over the
/// frames, along [`RAW_OFFSETS`]; a hub's children along their mean direction in the hub's
/// frame, placed in the frame the raw offsets give the hub at rest.
pub fn rest_offsets(joints: &[Pose]) -> Pose {
    let poses: Vec<[V3; JOINTS]> = joints.iter().map(|p| p.map(v64)).collect();
    let raw = RAW_OFFSETS.map(v64);
    let mut directions = raw;
    for hub in &HUBS {
        let rest = hub_rest_frame(&raw, hub).unwrap_or(IDENTITY);
        for c in (0..JOINTS).filter(|&c| PARENTS[c] == hub.0 as isize) {
            let mut sum = [0.0; 3];
            for p in &poses {
                if let (Some(f), Some(d)) = (hub_frame(p, hub), unit(sub(p[c], p[hub.0]))) {
                    let local = mat_vec(&transpose(&f), d);
                    sum = std::array::from_fn(|i| sum[i] + local[i]);
                }
            }
            if let Some(mean) = unit(sum) {
                directions[c] = mat_vec(&rest, mean);
            }
        }
    }
    std::array::from_fn(|j| {
        let Ok(q) = usize::try_from(PARENTS[j]) else {
            return [0.0; 3];
        };
        let mean = poses
            .iter()
            .map(|p| dot(sub(p[j], p[q]), sub(p[j], p[q])).sqrt())
            .sum::<f64>()
            / poses.len().max(1) as f64;
        directions[j].map(|x| (x * mean) as f32)
    })
}

impl BvhMotion {
    /// Fits `joints` (`[T]` poses, metres, y up) onto their [`rest_offsets`]. Fails on an
    /// empty motion or a non-finite coordinate, naming the frame and joint.
    pub fn fit(joints: &[Pose]) -> Result<Self> {
        if joints.is_empty() {
            return Err(MotionError::TooShort { frames: 0, min: 1 });
        }
        if let Some((t, j)) = joints.iter().enumerate().find_map(|(t, p)| {
            p.iter()
                .position(|v| !v.iter().all(|x| x.is_finite()))
                .map(|j| (t, j))
        }) {
            return Err(MotionError::NonFinite {
                what: JOINT_NAMES[j],
                frame: t,
            });
        }
        let offsets = rest_offsets(joints);
        let o = offsets.map(v64);
        let kids = children();
        let euler_zxy = joints
            .iter()
            .map(|pose| {
                let g = global_rotations(&pose.map(v64), &o, &kids);
                std::array::from_fn(|j| {
                    let local = match PARENTS[j] {
                        -1 => g[j],
                        q => matmul(&transpose(&g[q as usize]), &g[j]),
                    };
                    matrix_euler_zxy(&local)
                })
            })
            .collect();
        Ok(Self {
            offsets,
            root: joints.iter().map(|p| p[0]).collect(),
            euler_zxy,
        })
    }

    /// Frames.
    pub fn frames(&self) -> usize {
        self.root.len()
    }

    /// Forward kinematics: the joint positions the BVH describes, `[T]` poses, metres.
    pub fn joints(&self) -> Vec<Pose> {
        let o = self.offsets.map(v64);
        self.root
            .iter()
            .zip(&self.euler_zxy)
            .map(|(root, angles)| {
                let mut g = [IDENTITY; JOINTS];
                let mut p = [[0.0f64; 3]; JOINTS];
                for j in 0..JOINTS {
                    let local = euler_zxy_matrix(angles[j]);
                    (g[j], p[j]) = match PARENTS[j] {
                        -1 => (local, v64(*root)),
                        q => {
                            let q = q as usize;
                            let step = mat_vec(&g[q], o[j]);
                            (
                                matmul(&g[q], &local),
                                std::array::from_fn(|c| p[q][c] + step[c]),
                            )
                        }
                    };
                }
                p.map(|v| v.map(|x| x as f32))
            })
            .collect()
    }

    /// The BVH file at `fps` frames per second: the hierarchy in joint-index order (depth
    /// first), an `End Site` on each end joint, and one motion line per frame.
    pub fn text(&self, fps: f32) -> String {
        let mut out = String::from("HIERARCHY\n");
        let kids = children();
        self.write_joint(&mut out, &kids, 0, 0);
        let _ = writeln!(out, "MOTION\nFrames: {}", self.frames());
        let _ = writeln!(out, "Frame Time: {:.6}", 1.0 / f64::from(fps));
        for (root, angles) in self.root.iter().zip(&self.euler_zxy) {
            let mut values: Vec<f64> = v64(*root).to_vec();
            for j in depth_first(&kids) {
                values.extend(angles[j]);
            }
            let line: Vec<String> = values.iter().map(|v| format!("{v:.6}")).collect();
            let _ = writeln!(out, "{}", line.join(" "));
        }
        out
    }

    fn write_joint(&self, out: &mut String, kids: &[Vec<usize>; JOINTS], j: usize, depth: usize) {
        let pad = "  ".repeat(depth);
        let o = v64(self.offsets[j]);
        let (keyword, channels) = match j {
            0 => (
                "ROOT",
                "6 Xposition Yposition Zposition Zrotation Xrotation Yrotation",
            ),
            _ => ("JOINT", "3 Zrotation Xrotation Yrotation"),
        };
        let _ = writeln!(out, "{pad}{keyword} {}\n{pad}{{", JOINT_NAMES[j]);
        let _ = writeln!(out, "{pad}  OFFSET {:.6} {:.6} {:.6}", o[0], o[1], o[2]);
        let _ = writeln!(out, "{pad}  CHANNELS {channels}");
        for &c in &kids[j] {
            self.write_joint(out, kids, c, depth + 1);
        }
        if kids[j].is_empty() {
            let end = unit(o).unwrap_or([0.0, 1.0, 0.0]).map(|x| x * END_SITE_M);
            let _ = writeln!(out, "{pad}  End Site\n{pad}  {{");
            let _ = writeln!(
                out,
                "{pad}    OFFSET {:.6} {:.6} {:.6}",
                end[0], end[1], end[2]
            );
            let _ = writeln!(out, "{pad}  }}");
        }
        let _ = writeln!(out, "{pad}}}");
    }
}

/// The joints in the hierarchy's depth-first order (the order of the motion channels).
fn depth_first(kids: &[Vec<usize>; JOINTS]) -> Vec<usize> {
    let mut order = Vec::with_capacity(JOINTS);
    let mut stack = vec![0];
    while let Some(j) = stack.pop() {
        order.push(j);
        stack.extend(kids[j].iter().rev());
    }
    order
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn euler_angles_round_trip_including_gimbal_lock() {
        for angles in [
            [10.0, -35.0, 170.0],
            [-120.0, 89.0, 33.0],
            [45.0, 90.0, 0.0],
            [0.0, -90.0, 0.0],
        ] {
            let m = euler_zxy_matrix(angles);
            let back = euler_zxy_matrix(matrix_euler_zxy(&m));
            for (r, s) in m.iter().zip(&back) {
                for (a, b) in r.iter().zip(s) {
                    assert!((a - b).abs() < 1e-9, "{angles:?}: {m:?} vs {back:?}");
                }
            }
        }
    }

    #[test]
    fn the_rest_pose_fits_with_identity_rotations_and_a_bent_arm_keeps_its_directions() {
        let skeleton = crate::Skeleton::default();
        let kids = children();
        let mut rest = [[0.0f32; 3]; JOINTS];
        for j in 1..JOINTS {
            let q = PARENTS[j] as usize;
            rest[j] = std::array::from_fn(|c| rest[q][c] + skeleton.offsets[j][c]);
        }
        let fit = BvhMotion::fit(&[rest]).unwrap();
        assert!(fit.euler_zxy[0].iter().flatten().all(|a| a.abs() < 1e-6));
        // bend the left elbow forward: the wrist moves, every bone keeps its direction
        let mut bent = rest;
        let forearm = crate::quat::norm(skeleton.offsets[20]);
        bent[20] = [bent[18][0], bent[18][1], bent[18][2] + forearm];
        let joints = BvhMotion::fit(&[bent]).unwrap().joints();
        for j in 0..JOINTS {
            for c in 0..3 {
                assert!((joints[0][j][c] - bent[j][c]).abs() < 1e-5, "joint {j}");
            }
        }
        assert_eq!(depth_first(&kids).len(), JOINTS);
        let err = BvhMotion::fit(&[[[f32::NAN; 3]; JOINTS]]).unwrap_err();
        assert!(
            err.to_string().contains("pelvis is not finite at frame 0"),
            "{err}"
        );
    }
}
