//! Foot skating ratio (GMD's `calculate_skating_ratio`, also used by OmniControl and
//! Sketch2Anim), on global joint positions `[T][22][3]` in metres at 20 fps.

use motion::skeleton::Pose;

/// Foot joints the metric watches (left and right foot, not the ankles).
pub const FEET: [usize; 2] = [10, 11];
/// A foot is on the ground below this height (m), in both frames of a step.
pub const CONTACT_HEIGHT: f32 = 0.05;
/// Horizontal speed (m/s) above which a grounded foot skates (the code's "20 cm/s" comment is wrong).
pub const SKATE_SPEED: f32 = 0.5;
/// Frames per second.
pub use motion::FPS;

/// `uniform_filter1d(v, size=5, mode='constant')`: a centred 5-tap mean with zero padding.
fn box5(v: &[f32]) -> Vec<f32> {
    let n = v.len() as isize;
    (0..n)
        .map(|t| {
            (t - 2..=t + 2)
                .filter(|&k| k >= 0 && k < n)
                .map(|k| v[k as usize])
                .sum::<f32>()
                / 5.0
        })
        .collect()
}

/// Fraction of the `T − 1` steps in which either foot skates: both frames below 5 cm, the
/// step's horizontal speed above 0.5 m/s and so is its 5-tap box-filtered speed.
/// Clips with fewer than 2 frames give 0. At HumanML3D's 20 fps; see [`foot_skating_ratio_at`].
pub fn foot_skating_ratio(joints: &[Pose]) -> f32 {
    foot_skating_ratio_at(joints, FPS)
}

/// [`foot_skating_ratio`] of a clip sampled at `fps` frames per second.
pub fn foot_skating_ratio_at(joints: &[Pose], fps: f32) -> f32 {
    if joints.len() < 2 {
        return 0.0;
    }
    let steps = joints.len() - 1;
    let mut skating = vec![false; steps];
    for foot in FEET {
        let speed: Vec<f32> = (0..steps)
            .map(|t| {
                let (a, b) = (joints[t][foot], joints[t + 1][foot]);
                ((b[0] - a[0]).powi(2) + (b[2] - a[2]).powi(2)).sqrt() * fps
            })
            .collect();
        let smooth = box5(&speed);
        for t in 0..steps {
            let grounded =
                joints[t][foot][1] < CONTACT_HEIGHT && joints[t + 1][foot][1] < CONTACT_HEIGHT;
            skating[t] |= grounded && speed[t] > SKATE_SPEED && smooth[t] > SKATE_SPEED;
        }
    }
    skating.iter().filter(|&&s| s).count() as f32 / steps as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    fn clip(foot_y: f32, speed: f32, frames: usize) -> Vec<Pose> {
        (0..frames)
            .map(|t| {
                let mut p = [[0.0f32, 1.0, 0.0]; 22];
                p[10] = [0.0, foot_y, speed * t as f32 / FPS];
                p[11] = [0.2, 0.5, 0.0];
                p
            })
            .collect()
    }

    #[test]
    fn sliding_grounded_feet_skate_and_others_do_not() {
        assert_eq!(foot_skating_ratio(&clip(0.01, 1.0, 21)), 1.0);
        assert_eq!(foot_skating_ratio(&clip(0.01, 0.7, 21)), 18.0 / 20.0); // zero padding damps both ends
        assert_eq!(foot_skating_ratio(&clip(0.01, 0.3, 21)), 0.0);
        assert_eq!(foot_skating_ratio(&clip(0.10, 1.0, 21)), 0.0);
        assert_eq!(foot_skating_ratio(&clip(0.01, 1.0, 1)), 0.0);
    }
}
