//! The orthographic storyboard camera: Euler angles and a scale, projecting y-up world points
//! onto the picture plane.
//!
//! The camera rotates the world by `R = Rz(roll)·Rx(pitch)·Ry(yaw)` (angles in radians) and
//! keeps the scaled x and y of the rotated point: `p2 = s·(R·p).xy`. With pitch, yaw and roll 0
//! and scale 1 the projection is the world x, y (a front view of a body facing +z). A positive
//! pitch tilts the view down onto the floor; a positive yaw turns the body's left side (its +x)
//! away from the viewer. This is the official code's `R = Rx·Ry` with roll added for generality.

use crate::quat::{Mat3, Vec3, mat_vec, matmul};

/// An orthographic camera. Angles in radians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrthoCamera {
    /// Rotation about the x axis, applied after yaw.
    pub pitch: f32,
    /// Rotation about the y (up) axis, applied first.
    pub yaw: f32,
    /// Rotation about the viewing axis, applied last (0 in the paper).
    pub roll: f32,
    /// Uniform scale of the picture-plane coordinates.
    pub scale: f32,
}

impl Default for OrthoCamera {
    fn default() -> Self {
        Self::FRONT
    }
}

impl OrthoCamera {
    /// The front view: no rotation, scale 1.
    pub const FRONT: Self = Self {
        pitch: 0.0,
        yaw: 0.0,
        roll: 0.0,
        scale: 1.0,
    };

    /// A camera from angles in degrees and a scale, roll 0.
    pub fn from_degrees(pitch: f32, yaw: f32, scale: f32) -> Self {
        Self {
            pitch: pitch.to_radians(),
            yaw: yaw.to_radians(),
            roll: 0.0,
            scale,
        }
    }

    /// The world-to-camera rotation `Rz(roll)·Rx(pitch)·Ry(yaw)`.
    pub fn rotation(&self) -> Mat3 {
        let (sp, cp) = self.pitch.sin_cos();
        let (sy, cy) = self.yaw.sin_cos();
        let (sr, cr) = self.roll.sin_cos();
        let rx = [[1.0, 0.0, 0.0], [0.0, cp, -sp], [0.0, sp, cp]];
        let ry = [[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]];
        let rz = [[cr, -sr, 0.0], [sr, cr, 0.0], [0.0, 0.0, 1.0]];
        matmul(&rz, &matmul(&rx, &ry))
    }

    /// Projects one world point to the picture plane: `s·(R·p).xy`.
    pub fn project(&self, p: Vec3) -> [f32; 2] {
        self.project_with(&self.rotation(), p)
    }

    /// Projects with a rotation computed once by [`OrthoCamera::rotation`].
    pub fn project_with(&self, rotation: &Mat3, p: Vec3) -> [f32; 2] {
        let q = mat_vec(rotation, p);
        [self.scale * q[0], self.scale * q[1]]
    }

    /// Projects every point of `points`.
    pub fn project_all(&self, points: &[Vec3]) -> Vec<[f32; 2]> {
        let r = self.rotation();
        points.iter().map(|&p| self.project_with(&r, p)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn front_view_keeps_x_and_y() {
        let cam = OrthoCamera::FRONT;
        assert_eq!(cam.project([0.3, 1.2, -4.0]), [0.3, 1.2]);
    }

    #[test]
    fn yaw_and_pitch_turn_the_view() {
        // yaw 90°: a point on the body's left (+x) goes behind, the one in front (+z) comes to +x
        let cam = OrthoCamera::from_degrees(0.0, 90.0, 1.0);
        let p = cam.project([0.0, 0.0, 1.0]);
        assert!((p[0] - 1.0).abs() < 1e-6 && p[1].abs() < 1e-6, "{p:?}");
        // pitch 90°: looking straight down, points near the viewer (+z) go to the picture's bottom
        let cam = OrthoCamera::from_degrees(90.0, 0.0, 2.0);
        let p = cam.project([0.0, 0.0, 1.0]);
        assert!(p[0].abs() < 1e-6 && (p[1] + 2.0).abs() < 1e-6, "{p:?}");
        // the rotation is orthonormal
        let r = OrthoCamera::from_degrees(23.0, -37.0, 1.0).rotation();
        for i in 0..3 {
            for j in 0..3 {
                let d: f32 = (0..3).map(|k| r[i][k] * r[j][k]).sum();
                assert!((d - if i == j { 1.0 } else { 0.0 }).abs() < 1e-6);
            }
        }
    }
}
