//! A procedural walking gait on the HumanML3D target skeleton: joint-angle curves turned into
//! positions bone by bone, with the lowest joint on the floor and the stance foot pinned, so
//! that planted feet do not slide. The seed of the `synth` generator.

use motion::quat::{Quat, Vec3, add, normalize, qmul, qrot, scale, yaw};
use motion::skeleton::{JOINTS, KINEMATIC_CHAIN, Pose, TARGET_BONE_LENGTHS};

/// Frames per second of HumanML3D.
pub const FPS: f32 = 20.0;

/// Parameters of one walking clip.
#[derive(Debug, Clone, PartialEq)]
pub struct GaitParams {
    /// Number of frames.
    pub frames: usize,
    /// Gait cycles (two steps) per second.
    pub cycle_hz: f32,
    /// Peak thigh swing (rad).
    pub hip_amplitude: f32,
    /// Peak knee flexion during swing (rad).
    pub knee_amplitude: f32,
    /// Peak upper-arm swing (rad).
    pub arm_amplitude: f32,
    /// `+1` walks forward, `−1` walks backward.
    pub direction: f32,
    /// Initial heading about +Y (rad); 0 faces +Z.
    pub heading: f32,
    /// Turning rate (rad/s); non-zero walks a circle.
    pub turn_rate: f32,
    /// Uniform scale of all bone lengths (body size).
    pub body_scale: f32,
    /// Phase of the cycle at frame 0 (rad).
    pub phase: f32,
}

impl Default for GaitParams {
    /// A 170-frame (8.5 s) forward walk at about 1.2 m/s.
    fn default() -> Self {
        Self {
            frames: 170,
            cycle_hz: 0.9,
            hip_amplitude: 0.42,
            knee_amplitude: 0.9,
            arm_amplitude: 0.35,
            direction: 1.0,
            heading: 0.0,
            turn_rate: 0.0,
            body_scale: 1.0,
            phase: 0.0,
        }
    }
}

/// Rest direction of each bone (parent → joint) in the body frame (x left, y up, z forward):
/// legs straight down, feet forward, arms hanging slightly away from the body.
const REST_DIRECTIONS: [Vec3; JOINTS] = [
    [0.0, 0.0, 0.0],
    [0.6, -0.8, 0.0],
    [-0.6, -0.8, 0.0],
    [0.0, 1.0, -0.1],
    [0.05, -1.0, 0.0],
    [-0.05, -1.0, 0.0],
    [0.0, 1.0, 0.05],
    [0.0, -1.0, -0.05],
    [0.0, -1.0, -0.05],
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

/// Rotation about +X by `angle`; a positive angle swings a hanging limb backwards (towards −Z).
fn pitch(angle: f32) -> Quat {
    let h = 0.5 * angle;
    [h.cos(), h.sin(), 0.0, 0.0]
}

/// Body-frame bone rotations of one frame at gait phase `phi`: each entry is the rotation that
/// takes the bone's rest direction to its current direction (before the heading).
fn bone_rotations(p: &GaitParams, phi: f32) -> [Quat; JOINTS] {
    let mut rot = [motion::quat::IDENTITY; JOINTS];
    let swing = p.hip_amplitude * phi.sin();
    // Left leg forward when swing > 0 (a negative pitch moves a hanging limb to +Z).
    for (thigh, shin, foot, sign, swing_phase) in [(4, 7, 10, 1.0f32, phi.cos()), (5, 8, 11, -1.0, -phi.cos())] {
        let hip = -sign * swing;
        let knee = p.knee_amplitude * swing_phase.max(0.0).powf(1.5);
        rot[thigh] = pitch(hip);
        rot[shin] = pitch(hip + knee);
        // keep the sole roughly level: undo thigh and knee, with a small push-off
        rot[foot] = pitch(0.15 * knee);
    }
    // Arms swing against the legs; forearms trail a little.
    for (upper, fore, sign) in [(18, 20, 1.0f32), (19, 21, -1.0)] {
        let arm = sign * p.arm_amplitude * phi.sin();
        rot[upper] = pitch(arm);
        rot[fore] = pitch(arm - 0.25 - 0.1 * phi.cos().abs());
    }
    // A slight torso twist against the pelvis.
    let twist = yaw(-0.08 * phi.sin());
    for j in [9, 12, 13, 14, 15, 16, 17] {
        rot[j] = twist;
    }
    rot
}

/// One pose with the pelvis at the origin, facing `heading`.
fn pose_at(p: &GaitParams, phi: f32, heading: f32) -> Pose {
    let rots = bone_rotations(p, phi);
    let face = yaw(heading);
    let mut pose = [[0.0f32; 3]; JOINTS];
    for chain in KINEMATIC_CHAIN {
        for pair in chain.windows(2) {
            let (a, b) = (pair[0], pair[1]);
            let dir = qrot(qmul(face, rots[b]), normalize(REST_DIRECTIONS[b]));
            pose[b] = add(pose[a], scale(dir, TARGET_BONE_LENGTHS[b] * p.body_scale));
        }
    }
    pose
}

/// Generates the clip `[frames][22][3]` (y up, metres, 20 fps). The lowest joint of every
/// frame touches y = 0 and the stance foot's horizontal position is held between frames, so
/// the body advances by pushing off it.
pub fn walk(p: &GaitParams) -> Vec<Pose> {
    let omega = std::f32::consts::TAU * p.cycle_hz / FPS;
    let mut root = [0.0f32, 0.0, 0.0];
    let mut prev: Option<(Pose, usize)> = None;
    let mut out = Vec::with_capacity(p.frames);
    for t in 0..p.frames {
        // Walking backward runs the cycle in reverse.
        let phi = p.phase + p.direction * omega * t as f32;
        let heading = p.heading + p.turn_rate * t as f32 / FPS;
        let local = pose_at(p, phi, heading);
        let lowest = local.iter().map(|j| j[1]).fold(f32::INFINITY, f32::min);
        // The left foot is in stance while its thigh moves against the direction of travel
        // (cos φ < 0, whichever way the cycle runs), the right foot otherwise.
        let stance = if phi.cos() < 0.0 { 10 } else { 11 };
        if let Some((prev_local, prev_stance)) = prev {
            // keep the stance foot fixed: root moves by minus the foot's motion relative to it
            let foot = if prev_stance == stance { stance } else { prev_stance };
            root[0] -= local[foot][0] - prev_local[foot][0];
            root[2] -= local[foot][2] - prev_local[foot][2];
        }
        root[1] = -lowest;
        out.push(local.map(|j| add(j, root)));
        prev = Some((local, stance));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bones_keep_the_target_lengths_and_feet_touch_the_floor() {
        let clip = walk(&GaitParams::default());
        assert_eq!(clip.len(), 170);
        for pose in &clip {
            let lengths = motion::skeleton::bone_lengths(pose);
            for j in 1..JOINTS {
                assert!((lengths[j] - TARGET_BONE_LENGTHS[j]).abs() < 1e-5);
            }
            let lowest = pose.iter().map(|j| j[1]).fold(f32::INFINITY, f32::min);
            assert!(lowest.abs() < 1e-5);
        }
    }

    #[test]
    fn walking_forward_advances_along_the_heading() {
        let clip = walk(&GaitParams::default());
        let (start, end) = (clip[0][0], clip[clip.len() - 1][0]);
        let speed = (end[2] - start[2]) / (clip.len() as f32 / FPS);
        assert!((0.6..2.0).contains(&speed), "forward speed {speed} m/s");
        assert!((end[0] - start[0]).abs() < 0.3);
        let back = walk(&GaitParams { direction: -1.0, ..GaitParams::default() });
        assert!(back[back.len() - 1][0][2] < back[0][0][2] - 1.0);
    }
}
