//! Augmentations of the 2D storyboard view (the paper's supplementary "Dataset Processing"):
//! random cameras, Gaussian joint noise, and the body-proportion perturbation that rescales
//! leg, spine and arm bones along the kinematic chain.

use motion::OrthoCamera;
use motion::skeleton::{JOINTS, PARENTS};
use rand::Rng;
use serde::{Deserialize, Serialize};

/// A body part whose bones the proportion perturbation rescales together (left and right
/// sides by the same factor).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BodyPart {
    /// Thighs and calves: hip→knee, knee→ankle.
    Legs,
    /// Pelvis→spine1→spine2→spine3→neck→head.
    Spine,
    /// Upper arms and forearms: shoulder→elbow, elbow→wrist.
    Arms,
}

impl BodyPart {
    /// Every part.
    pub const ALL: [BodyPart; 3] = [BodyPart::Legs, BodyPart::Spine, BodyPart::Arms];

    /// The child joints of the part's bones (a bone is named by its child).
    pub fn bones(self) -> &'static [usize] {
        match self {
            BodyPart::Legs => &[4, 5, 7, 8],
            BodyPart::Spine => &[3, 6, 9, 12, 15],
            BodyPart::Arms => &[18, 19, 20, 21],
        }
    }
}

/// Rescales bones: bone `j` (parent(j) → j) gets length `factors[j]`× its own, and every joint
/// is placed relative to its parent's new position, so children follow their parents. The root
/// stays. Works for 3D poses and their projections alike (`C` = 3 or 2): a projection is linear,
/// so rescaling projected bones equals projecting rescaled 3D bones.
pub fn rescale_bones<const C: usize>(
    pose: &[[f32; C]; JOINTS],
    factors: &[f32; JOINTS],
) -> [[f32; C]; JOINTS] {
    let mut out = *pose;
    // parents precede children in joint order
    for j in 1..JOINTS {
        let p = PARENTS[j] as usize;
        out[j] = std::array::from_fn(|c| out[p][c] + factors[j] * (pose[j][c] - pose[p][c]));
    }
    out
}

/// Settings of the 2D training augmentation. Angles in degrees.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AugmentConfig {
    /// Pitch range, U(lo, hi).
    pub pitch_deg: [f32; 2],
    /// Yaw range, U(lo, hi).
    pub yaw_deg: [f32; 2],
    /// Scale range, U(lo, hi).
    pub scale: [f32; 2],
    /// Standard deviation of the Gaussian noise on every 2D joint, picture-plane metres.
    pub joint_noise: f32,
    /// Probability that each body part is rescaled.
    pub proportion_probability: f32,
    /// Range of the bone-length factor, U(lo, hi).
    pub proportion_range: [f32; 2],
    /// Parts the perturbation may rescale.
    pub proportion_parts: Vec<BodyPart>,
}

impl Default for AugmentConfig {
    /// The paper's settings: pitch U(0°, 30°), yaw U(−45°, 45°), scale U(0.8, 1.2), noise
    /// σ 0.02, legs/spine/arms each rescaled with probability 0.5 by U(0.6, 1.6).
    fn default() -> Self {
        Self {
            pitch_deg: [0.0, 30.0],
            yaw_deg: [-45.0, 45.0],
            scale: [0.8, 1.2],
            joint_noise: 0.02,
            proportion_probability: 0.5,
            proportion_range: [0.6, 1.6],
            proportion_parts: BodyPart::ALL.to_vec(),
        }
    }
}

/// Uniform draw from `[lo, hi]`; a degenerate range gives `lo`.
pub(crate) fn uniform(rng: &mut impl Rng, [lo, hi]: [f32; 2]) -> f32 {
    if hi > lo {
        rng.random_range(lo..=hi)
    } else {
        lo
    }
}

/// Two independent N(0, 1) draws (Box–Muller).
pub(crate) fn standard_normal_pair(rng: &mut impl Rng) -> [f32; 2] {
    let u: f32 = 1.0 - rng.random::<f32>(); // (0, 1]
    let v: f32 = rng.random();
    let r = (-2.0 * u.ln()).sqrt();
    let (s, c) = (std::f32::consts::TAU * v).sin_cos();
    [r * c, r * s]
}

impl AugmentConfig {
    /// Checks ranges; errors name the field.
    pub fn validate(&self) -> crate::Result<()> {
        let bad = |what: &str, message: String| {
            Err(crate::DataError::Invalid {
                what: format!("augment.{what}"),
                message,
            })
        };
        for (name, r) in [
            ("pitch_deg", self.pitch_deg),
            ("yaw_deg", self.yaw_deg),
            ("scale", self.scale),
            ("proportion_range", self.proportion_range),
        ] {
            if r[0].is_nan() || r[1].is_nan() || r[0] > r[1] {
                return bad(name, format!("{r:?}: expected [lo, hi] with lo ≤ hi"));
            }
        }
        if self.scale[0] <= 0.0 || self.proportion_range[0] <= 0.0 {
            return bad("scale/proportion_range", "expected positive factors".into());
        }
        if self.joint_noise.is_nan() || self.joint_noise < 0.0 {
            return bad("joint_noise", format!("{}: expected ≥ 0", self.joint_noise));
        }
        if !(0.0..=1.0).contains(&self.proportion_probability) {
            return bad(
                "proportion_probability",
                format!("{}: expected in [0, 1]", self.proportion_probability),
            );
        }
        Ok(())
    }

    /// A random training camera, roll 0.
    pub fn camera(&self, rng: &mut impl Rng) -> OrthoCamera {
        OrthoCamera::from_degrees(
            uniform(rng, self.pitch_deg),
            uniform(rng, self.yaw_deg),
            uniform(rng, self.scale),
        )
    }

    /// Random per-bone factors: each part in `proportion_parts` is picked with
    /// `proportion_probability` and gets one factor; other bones keep factor 1.
    pub fn proportions(&self, rng: &mut impl Rng) -> [f32; JOINTS] {
        let mut f = [1.0; JOINTS];
        for part in &self.proportion_parts {
            if rng.random::<f32>() < self.proportion_probability {
                let s = uniform(rng, self.proportion_range);
                part.bones().iter().for_each(|&j| f[j] = s);
            }
        }
        f
    }

    /// Adds the Gaussian joint noise to a 2D point.
    pub fn jitter(&self, rng: &mut impl Rng, p: [f32; 2]) -> [f32; 2] {
        if self.joint_noise == 0.0 {
            return p;
        }
        let [a, b] = standard_normal_pair(rng);
        [p[0] + self.joint_noise * a, p[1] + self.joint_noise * b]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use motion::skeleton::target_offsets;

    fn rest_pose() -> [[f32; 3]; JOINTS] {
        let offsets = target_offsets();
        let mut pose = [[0.0; 3]; JOINTS];
        pose[0] = [0.1, 0.95, -0.2];
        for j in 1..JOINTS {
            let p = PARENTS[j] as usize;
            pose[j] = std::array::from_fn(|c| pose[p][c] + offsets[j][c]);
        }
        pose
    }

    fn bone<const C: usize>(pose: &[[f32; C]; JOINTS], j: usize) -> [f32; C] {
        let p = PARENTS[j] as usize;
        std::array::from_fn(|c| pose[j][c] - pose[p][c])
    }

    #[test]
    fn rescaling_changes_exactly_the_chosen_bones() {
        let pose = rest_pose();
        let mut factors = [1.0; JOINTS];
        for &j in BodyPart::Arms.bones() {
            factors[j] = 1.4;
        }
        factors[12] = 0.7; // the neck alone
        let out = rescale_bones(&pose, &factors);
        assert_eq!(out[0], pose[0], "the root stays");
        for (j, f) in factors.iter().enumerate().skip(1) {
            let (b0, b1) = (bone(&pose, j), bone(&out, j));
            for c in 0..3 {
                assert!((b1[c] - f * b0[c]).abs() < 1e-6, "bone {j}");
            }
        }
        // children follow: the wrist moves although only the arm bones and the neck changed
        assert!(out[20] != pose[20] && out[15] != pose[15]);
        // the legs are untouched
        for j in [1, 2, 4, 5, 7, 8, 10, 11] {
            assert_eq!(out[j], pose[j]);
        }
    }

    #[test]
    fn rescaling_commutes_with_projection() {
        let pose = rest_pose();
        let cam = OrthoCamera::from_degrees(20.0, 30.0, 1.1);
        let mut factors = [1.0; JOINTS];
        BodyPart::Legs
            .bones()
            .iter()
            .for_each(|&j| factors[j] = 1.5);
        let a = rescale_bones(&pose, &factors).map(|p| cam.project(p));
        let b = rescale_bones(&pose.map(|p| cam.project(p)), &factors);
        for j in 0..JOINTS {
            for c in 0..2 {
                assert!((a[j][c] - b[j][c]).abs() < 1e-5);
            }
        }
    }
}
