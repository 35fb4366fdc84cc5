//! The procedural rig: per-frame body specifications (pelvis, heading, torso, arms, foot
//! targets) turned into HumanML3D joint positions on a scaled target skeleton. Legs are solved
//! by analytic two-bone IK towards their ankle targets, so planted feet stay exactly where the
//! action put them; everything else is forward kinematics from bone rotations.

use motion::quat::{
    IDENTITY, Quat, Vec3, add, cross, dot, norm, normalize, qmul, qrot, scale, sub, yaw,
};
use motion::skeleton::{JOINTS, Pose, TARGET_BONE_LENGTHS};

/// Rest direction of each bone (parent → joint) in the body frame (x left, y up, z forward):
/// a relaxed standing pose with the arms hanging slightly away from the body.
pub const REST_DIRECTIONS: [Vec3; JOINTS] = [
    [0.0, 0.0, 0.0],
    [0.6, -0.8, 0.0],
    [-0.6, -0.8, 0.0],
    [0.0, 1.0, -0.1],
    [0.0, -1.0, 0.0],
    [0.0, -1.0, 0.0],
    [0.0, 1.0, 0.05],
    [0.0, -1.0, 0.0],
    [0.0, -1.0, 0.0],
    [0.0, 1.0, 0.1],
    [0.0, -0.45, 1.0],
    [0.0, -0.45, 1.0],
    [0.0, 1.0, 0.1],
    [0.35, 0.9, 0.0],
    [-0.35, 0.9, 0.0],
    [0.0, 1.0, 0.25],
    [1.0, -0.15, 0.0],
    [-1.0, -0.15, 0.0],
    [0.15, -1.0, 0.0],
    [-0.15, -1.0, 0.0],
    [0.05, -1.0, 0.15],
    [-0.05, -1.0, 0.15],
];

/// Rotation about +X (body left) by `a`: positive swings a hanging limb backwards, negative forwards.
pub fn pitch(a: f32) -> Quat {
    let h = 0.5 * a;
    [h.cos(), h.sin(), 0.0, 0.0]
}

/// Rotation about +Z (forward) by `a`: positive swings a hanging limb towards +X (body left).
pub fn roll(a: f32) -> Quat {
    let h = 0.5 * a;
    [h.cos(), 0.0, 0.0, h.sin()]
}

/// A body: the target skeleton's bone lengths times a uniform size factor.
#[derive(Debug, Clone, PartialEq)]
pub struct Body {
    /// Length of each bone (parent → joint), m; entry 0 is 0.
    pub lengths: [f32; JOINTS],
}

impl Body {
    /// The target skeleton scaled by `size`.
    pub fn new(size: f32) -> Self {
        Self {
            lengths: TARGET_BONE_LENGTHS.map(|l| l * size),
        }
    }

    /// Bone vector of joint `j` at rest.
    fn rest(&self, j: usize) -> Vec3 {
        scale(normalize(REST_DIRECTIONS[j]), self.lengths[j])
    }

    /// Height of a planted ankle on `side` (0 left, 1 right): its foot bone's drop to the toe
    /// plus 2 mm, so the toe rests just above the floor.
    pub fn ankle_height(&self, side: usize) -> f32 {
        -self.rest(10 + side)[1] + 0.002
    }

    /// Hip-to-ankle reach of the leg on `side` (0 left, 1 right), slightly short of straight.
    pub fn leg_reach(&self, side: usize) -> f32 {
        0.995 * (self.lengths[4 + side] + self.lengths[7 + side])
    }

    /// Offset of the hip on `side` from the pelvis, facing +Z.
    pub fn hip_offset(&self, side: usize) -> Vec3 {
        self.rest(1 + side)
    }

    /// Standing pelvis height with almost straight legs.
    pub fn standing_height(&self) -> f32 {
        self.ankle_height(0) - self.hip_offset(0)[1] + 0.97 * (self.lengths[4] + self.lengths[7])
    }
}

/// Shoulder rotation (upper arm, torso frame) and elbow rotation (forearm, upper-arm frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmPose {
    /// Rotation of the upper arm from its hanging rest direction.
    pub shoulder: Quat,
    /// Rotation of the forearm relative to the upper arm.
    pub elbow: Quat,
}

impl ArmPose {
    /// Arm hanging at rest.
    pub const REST: ArmPose = ArmPose {
        shoulder: IDENTITY,
        elbow: IDENTITY,
    };

    /// Upper arm pitched by `raise` (negative = forwards/up), abducted by `abduct` towards the
    /// body's outside (positive for either side), elbow flexed by `flex` (≥ 0, forearm forwards).
    pub fn new(side: usize, raise: f32, abduct: f32, flex: f32) -> Self {
        let out = if side == 0 { 1.0 } else { -1.0 };
        ArmPose {
            shoulder: qmul(roll(out * abduct), pitch(raise)),
            elbow: pitch(-flex),
        }
    }
}

/// One foot's target for a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FootSpec {
    /// World position the ankle should reach.
    pub ankle: Vec3,
    /// Yaw of the foot (rad); the knee points this way.
    pub yaw: f32,
    /// Extra pitch of the foot (positive lifts the toe).
    pub pitch: f32,
    /// Whether the foot is on the ground and must not move.
    pub planted: bool,
}

/// Everything that defines one frame of a procedural clip.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameSpec {
    /// World position of the pelvis; its height is lowered where planted feet would be out of
    /// reach and raised where a body part would go under the floor.
    pub pelvis: Vec3,
    /// Facing of the pelvis about +Y (rad); 0 faces +Z.
    pub heading: f32,
    /// Torso (pitch forward positive, twist left positive, lean left positive), applied a third
    /// at spine1, two thirds at spine2 and fully from spine3 up.
    pub torso: [f32; 3],
    /// Head nod (positive looks down).
    pub nod: f32,
    /// Left and right arms.
    pub arms: [ArmPose; 2],
    /// Left and right feet.
    pub feet: [FootSpec; 2],
}

fn torso_rotation(t: [f32; 3], f: f32) -> Quat {
    qmul(yaw(t[1] * f), qmul(pitch(t[0] * f), roll(-t[2] * f)))
}

/// Knee position of a two-bone chain from `hip` to `ankle` with the knee towards `pole`.
/// An unreachable target is approached along the hip→target line with a straight leg.
fn solve_knee(hip: Vec3, target: Vec3, l1: f32, l2: f32, pole: Vec3) -> (Vec3, Vec3) {
    let to = sub(target, hip);
    let d_full = norm(to).max(1e-6);
    let u = scale(to, 1.0 / d_full);
    let d = d_full.clamp((l1 - l2).abs() + 1e-4, (l1 + l2) * 0.9999);
    let ankle = add(hip, scale(u, d));
    let w = sub(pole, scale(u, dot(pole, u)));
    let w = if norm(w) < 1e-6 {
        normalize(cross(u, [1.0, 0.0, 0.0]))
    } else {
        normalize(w)
    };
    let cos_a = ((l1 * l1 + d * d - l2 * l2) / (2.0 * l1 * d)).clamp(-1.0, 1.0);
    let sin_a = (1.0 - cos_a * cos_a).max(0.0).sqrt();
    (
        add(hip, scale(add(scale(u, cos_a), scale(w, sin_a)), l1)),
        ankle,
    )
}

/// Builds the pose for `spec` with the pelvis at height `pelvis_y`.
fn pose_at(body: &Body, spec: &FrameSpec, pelvis_y: f32) -> Pose {
    let face = yaw(spec.heading);
    let mut p = [[0.0f32; 3]; JOINTS];
    p[0] = [spec.pelvis[0], pelvis_y, spec.pelvis[2]];
    let bone = |rot: Quat, j: usize| qrot(rot, body.rest(j));
    // spine, neck, head, collars, shoulders
    let t1 = qmul(face, torso_rotation(spec.torso, 1.0 / 3.0));
    let t2 = qmul(face, torso_rotation(spec.torso, 2.0 / 3.0));
    let t3 = qmul(face, torso_rotation(spec.torso, 1.0));
    p[3] = add(p[0], bone(t1, 3));
    p[6] = add(p[3], bone(t2, 6));
    p[9] = add(p[6], bone(t3, 9));
    p[12] = add(p[9], bone(t3, 12));
    p[15] = add(p[12], bone(qmul(t3, pitch(spec.nod)), 15));
    for (side, collar, shoulder, elbow, wrist) in [(0, 13, 16, 18, 20), (1, 14, 17, 19, 21)] {
        p[collar] = add(p[9], bone(t3, collar));
        p[shoulder] = add(p[collar], bone(t3, shoulder));
        let upper = qmul(t3, spec.arms[side].shoulder);
        p[elbow] = add(p[shoulder], bone(upper, elbow));
        p[wrist] = add(p[elbow], bone(qmul(upper, spec.arms[side].elbow), wrist));
    }
    // legs
    for (side, hip, knee, ankle, toe) in [(0, 1, 4, 7, 10), (1, 2, 5, 8, 11)] {
        p[hip] = add(p[0], bone(face, hip));
        let foot = spec.feet[side];
        let pole = [foot.yaw.sin(), 0.0, foot.yaw.cos()];
        let (k, a) = solve_knee(
            p[hip],
            foot.ankle,
            body.lengths[knee],
            body.lengths[ankle],
            pole,
        );
        p[knee] = k;
        p[ankle] = a;
        p[toe] = add(a, bone(qmul(yaw(foot.yaw), pitch(-foot.pitch)), toe));
    }
    p
}

/// Highest pelvis height at which every planted ankle of `spec` is within reach.
fn reachable_height(body: &Body, spec: &FrameSpec) -> f32 {
    let face = yaw(spec.heading);
    let mut limit = spec.pelvis[1];
    for side in 0..2 {
        let foot = spec.feet[side];
        if !foot.planted {
            continue;
        }
        let off = qrot(face, body.hip_offset(side));
        let dx = spec.pelvis[0] + off[0] - foot.ankle[0];
        let dz = spec.pelvis[2] + off[2] - foot.ankle[2];
        let r = body.leg_reach(side);
        let horizontal = (dx * dx + dz * dz).min(r * r * 0.98);
        limit = limit.min(foot.ankle[1] - off[1] + (r * r - horizontal).sqrt());
    }
    limit
}

/// Joint positions for one frame: the pelvis is lowered until planted feet are in reach, then
/// raised if any joint other than a planted foot would sink below the floor.
pub fn build_pose(body: &Body, spec: &FrameSpec) -> Pose {
    let mut y = reachable_height(body, spec);
    let mut pose = pose_at(body, spec, y);
    for _ in 0..4 {
        let planted = |j: usize| match j {
            7 | 10 => spec.feet[0].planted,
            8 | 11 => spec.feet[1].planted,
            _ => false,
        };
        let lowest = (0..JOINTS)
            .filter(|&j| !planted(j))
            .map(|j| pose[j][1])
            .fold(f32::INFINITY, f32::min);
        if lowest >= 0.0 {
            break;
        }
        y += 0.002 - lowest;
        pose = pose_at(body, spec, y);
    }
    pose
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_bone_ik_reaches_reachable_targets_with_the_knee_forward() {
        let (k, a) = solve_knee([0.0, 0.9, 0.0], [0.0, 0.3, 0.2], 0.4, 0.43, [0.0, 0.0, 1.0]);
        assert!(norm(sub(a, [0.0, 0.3, 0.2])) < 1e-5);
        assert!((norm(sub(k, [0.0, 0.9, 0.0])) - 0.4).abs() < 1e-5);
        assert!((norm(sub(a, k)) - 0.43).abs() < 1e-5);
        assert!(k[2] > 0.2, "knee in front: {k:?}");
    }

    #[test]
    fn standing_pose_keeps_lengths_and_stands_on_the_floor() {
        let body = Body::new(1.03);
        let h = [body.ankle_height(0), body.ankle_height(1)];
        let spec = FrameSpec {
            pelvis: [0.0, body.standing_height(), 0.0],
            heading: 0.4,
            torso: [0.0; 3],
            nod: 0.0,
            arms: [ArmPose::REST; 2],
            feet: [0, 1].map(|s| FootSpec {
                ankle: add(
                    qrot(yaw(0.4), [if s == 0 { 0.1 } else { -0.1 }, 0.0, 0.0]),
                    [0.0, h[s], 0.0],
                ),
                yaw: 0.4,
                pitch: 0.0,
                planted: true,
            }),
        };
        let pose = build_pose(&body, &spec);
        let lengths = motion::skeleton::bone_lengths(&pose);
        for (j, (got, want)) in lengths.iter().zip(&body.lengths).enumerate().skip(1) {
            assert!((got - want).abs() < 1e-5, "bone {j}");
        }
        let lowest = pose.iter().map(|j| j[1]).fold(f32::INFINITY, f32::min);
        assert!((0.0..0.005).contains(&lowest), "lowest {lowest}");
        assert!(norm(sub(pose[7], spec.feet[0].ankle)) < 1e-5);
    }
}
