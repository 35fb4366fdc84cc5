//! The condition builder: a motion segment → the paper's training/evaluation sample (Overview,
//! "Feature representation"): an `N`-frame window of the motion, the 3D keypose `K_3D` on its
//! first or last frame, joint trajectories `T_3D` on its first or last `t_r` frames, their masks,
//! and the 2D storyboard view of both (`K_2D`, `T_2D`) through an orthographic camera.
//!
//! Two ways to place the conditions ([`ConditionMode`]):
//! - **paper** (default): an `N`-frame window holding the keypose. Either the window starts at
//!   the keypose (keypose on frame 0, trajectories on frames `0..t_r`) or ends at it (keypose on
//!   frame `N−1`, trajectories on `N−t_r..N`). 1..k joints of [`TRAJECTORY_JOINTS`]. The keypose
//!   is root-relative (the pelvis is subtracted: it carries no global placement); trajectories are
//!   positions in the window's own canonical frame (the window's first frame at the origin,
//!   facing +z, which is what `recover_from_ric` of the cropped features gives).
//! - **official**: the released code. The window is the whole segment, cropped to a multiple of
//!   4 frames at a random offset; a random number of joints, each with its own random set of
//!   frames; the keypose is the earliest controlled frame, global, and also written into the
//!   trajectory hint for all 22 joints; the stick-figure joint interpolation is applied to the 3D
//!   conditions too.

use motion::quat::Vec3;
use motion::skeleton::JOINTS;
use motion::{FeatureRow, OrthoCamera, Pose, recover_from_ric};
use rand::Rng;
use rand::seq::SliceRandom;
use serde::{Deserialize, Serialize};

use crate::augment::{AugmentConfig, rescale_bones, uniform};
use crate::error::{DataError, Result};
use crate::keypose::KeyposeTable;
use crate::reader::MotionDataset;
use crate::stats::{ConditionStats, PositionStats};

/// The six trajectory joints of the paper: pelvis, left foot, right foot, head, left wrist,
/// right wrist.
pub const TRAJECTORY_JOINTS: [usize; 6] = [0, 10, 11, 15, 20, 21];

/// How conditions are placed in the window.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ConditionMode {
    /// The paper: keypose on the first or last frame of an `N`-frame window, trajectories on the
    /// first or last `t_r` frames.
    Paper,
    /// The official code: random joints at random frames, keypose = earliest controlled frame.
    Official,
}

/// Which joints get the stick-figure interpolation of sketches, which have no spine2, spine3
/// or shoulder joints: spine2/spine3 at 1/3 and 2/3 of spine1→neck, each shoulder halfway
/// between its collar and elbow (the official `convertKpsJoint`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StickFigure {
    /// Never.
    Off,
    /// The 2D view only (paper default: the 2D input comes from a drawn stick figure).
    TwoD,
    /// The 2D view and the 3D conditions (official: it modifies the joints in place).
    Both,
}

/// Whether the trajectory ends at the keypose or starts from it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Anchor {
    /// The stroke starts at the joint: keypose on the first frame, trajectory on the first `t_r`.
    Start,
    /// The stroke ends at the joint: keypose on the last frame, trajectory on the last `t_r`.
    End,
}

/// Settings of the condition builder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ConditionConfig {
    /// Placement of the conditions.
    pub mode: ConditionMode,
    /// Window length `N` in frames (paper mode).
    pub window: usize,
    /// Joints trajectories are drawn for.
    pub joints: Vec<usize>,
    /// Largest number of trajectory joints per training sample (1..=k).
    pub max_joints: usize,
    /// Shortest trajectory `t_r` in frames; `t_r` ~ U{min..=N} (paper mode).
    pub min_trajectory_frames: usize,
    /// Where the stick-figure interpolation applies.
    pub stick_figure: StickFigure,
    /// 2D training augmentation.
    pub augment: AugmentConfig,
    /// Evaluation camera pitch range in degrees; each test sample gets a fixed draw.
    pub eval_pitch_deg: [f32; 2],
    /// Evaluation camera yaw range in degrees.
    pub eval_yaw_deg: [f32; 2],
}

impl Default for ConditionConfig {
    fn default() -> Self {
        Self {
            mode: ConditionMode::Paper,
            window: 40,
            joints: TRAJECTORY_JOINTS.to_vec(),
            max_joints: TRAJECTORY_JOINTS.len(),
            min_trajectory_frames: 8,
            stick_figure: StickFigure::TwoD,
            augment: AugmentConfig::default(),
            eval_pitch_deg: [15.0, 30.0],
            eval_yaw_deg: [30.0, 45.0],
        }
    }
}

impl ConditionConfig {
    /// Whether the 2D view draws the stick-figure joints.
    pub fn stick_2d(&self) -> bool {
        self.stick_figure != StickFigure::Off
    }

    /// The official code's variant: random joints at random frames over the whole segment,
    /// stick-figure joints in 3D too.
    pub fn official() -> Self {
        Self {
            mode: ConditionMode::Official,
            stick_figure: StickFigure::Both,
            ..Self::default()
        }
    }

    /// Checks the settings; errors name the field.
    pub fn validate(&self) -> Result<()> {
        let bad = |what: &str, message: String| {
            Err(DataError::Invalid {
                what: format!("conditions.{what}"),
                message,
            })
        };
        if self.window < 2 {
            return bad("window", format!("{}: expected ≥ 2 frames", self.window));
        }
        if self.joints.is_empty() {
            return bad("joints", "expected at least one joint".into());
        }
        if let Some(j) = self.joints.iter().find(|&&j| j >= JOINTS) {
            return bad("joints", format!("joint {j}: expected < {JOINTS}"));
        }
        let mut sorted = self.joints.clone();
        sorted.sort_unstable();
        sorted.dedup();
        if sorted.len() != self.joints.len() {
            return bad("joints", "joints repeat".into());
        }
        if self.max_joints == 0 {
            return bad("max_joints", "expected ≥ 1".into());
        }
        if self.min_trajectory_frames == 0 || self.min_trajectory_frames > self.window {
            return bad(
                "min_trajectory_frames",
                format!(
                    "{}: expected 1..={}",
                    self.min_trajectory_frames, self.window
                ),
            );
        }
        self.augment.validate()
    }

    /// The shortest segment this configuration can use.
    pub fn min_frames(&self) -> usize {
        match self.mode {
            ConditionMode::Paper => self.window,
            ConditionMode::Official => 4,
        }
    }
}

/// Where the conditions of one sample go, in window frames.
#[derive(Debug, Clone, PartialEq)]
pub struct ConditionSpec {
    /// First frame of the window in the segment.
    pub start: usize,
    /// Window length.
    pub frames: usize,
    /// The keypose's frame in the window.
    pub keypose: usize,
    /// Trajectory joints and the window frames each is given on.
    pub trajectory: Vec<(usize, Vec<usize>)>,
    /// Paper mode: which end of the window the keypose is on.
    pub anchor: Option<Anchor>,
}

/// The 3D conditions of one sample, compact: the dense `[N, 22, 3]` matrices and `[N, 22]`
/// masks are expanded by the batcher.
#[derive(Debug, Clone, PartialEq)]
pub struct Conditions3d {
    /// Ground-truth joints of the window in its canonical frame, `[N]` poses, metres.
    pub joints: Vec<Pose>,
    /// The keypose's frame in the window.
    pub keypose_frame: usize,
    /// The keypose: root-relative (paper) or global (official) positions, metres.
    pub keypose: Pose,
    /// Which keypose joints are given (all of them in the dataset; a sketch may draw fewer):
    /// the batcher masks the others out.
    pub keypose_joints: [bool; JOINTS],
    /// Positions the trajectory condition reads, `[N]` poses (the joints, or their stick-figure
    /// version), metres.
    pub trajectory: Vec<Pose>,
    /// Which (frame, joint) entries of the trajectory are given, `[N][22]`.
    pub trajectory_mask: Vec<[bool; JOINTS]>,
}

/// The 2D storyboard view of one sample, picture-plane metres.
#[derive(Debug, Clone, PartialEq)]
pub struct View2d {
    /// The camera (with the augmentation's scale).
    pub camera: OrthoCamera,
    /// Projected keypose, with proportion perturbation and noise in training.
    pub keypose: [[f32; 2]; JOINTS],
    /// Projected trajectory positions `[N]`, with noise in training.
    pub trajectory: Vec<[[f32; 2]; JOINTS]>,
    /// The same keypose through the camera at scale 1, unperturbed.
    pub keypose_clean: [[f32; 2]; JOINTS],
    /// The same trajectory through the camera at scale 1, without noise.
    pub trajectory_clean: Vec<[[f32; 2]; JOINTS]>,
}

/// One sample: features, text, conditions and view.
#[derive(Debug, Clone, PartialEq)]
pub struct ConditionItem {
    /// Segment name.
    pub name: String,
    /// The chosen caption.
    pub caption: String,
    /// Its action word.
    pub action_word: String,
    /// Normalised features of the window, `[N]` rows.
    pub features: Vec<FeatureRow>,
    /// Placement.
    pub spec: ConditionSpec,
    /// 3D conditions.
    pub conditions: Conditions3d,
    /// 2D view.
    pub view: View2d,
}

/// The official `convertKpsJoint`: spine2 (6) and spine3 (9) at 1/3 and 2/3 of spine1 (3) →
/// neck (12); left/right shoulder (16/17) halfway between collar (13/14) and elbow (18/19).
pub fn stick_figure<const C: usize>(pose: &[[f32; C]; JOINTS]) -> [[f32; C]; JOINTS] {
    let mut p = *pose;
    let lerp = |a: [f32; C], b: [f32; C], t: f32| std::array::from_fn(|c| a[c] + t * (b[c] - a[c]));
    p[16] = lerp(pose[13], pose[18], 0.5);
    p[17] = lerp(pose[14], pose[19], 0.5);
    p[6] = lerp(pose[3], pose[12], 1.0 / 3.0);
    p[9] = lerp(pose[3], pose[12], 2.0 / 3.0);
    p
}

/// `pose` with the pelvis subtracted from every joint.
pub fn root_relative(pose: &Pose) -> Pose {
    pose.map(|p| std::array::from_fn(|c| p[c] - pose[0][c]))
}

fn distinct_joints(rng: &mut impl Rng, pool: &[usize], max: usize) -> Vec<usize> {
    let n = rng.random_range(1..=max.min(pool.len()));
    let mut joints = pool.to_vec();
    joints.shuffle(rng);
    joints.truncate(n);
    joints.sort_unstable();
    joints
}

/// Places the paper's window around keypose frame `k` of a `total`-frame segment: the window
/// starts at `k` (anchor start) or ends at it (anchor end). When the drawn anchor does not fit
/// the other is used; when neither fits, the window is pushed inside the segment and the
/// keypose moves to its edge (the nearer of the two choices).
fn place_window(total: usize, n: usize, k: usize, anchor: Anchor) -> (usize, Anchor) {
    let fits = |a: Anchor| match a {
        Anchor::Start => k + n <= total,
        Anchor::End => k + 1 >= n,
    };
    let other = match anchor {
        Anchor::Start => Anchor::End,
        Anchor::End => Anchor::Start,
    };
    let chosen = if fits(anchor) {
        anchor
    } else if fits(other) {
        other
    } else if k - (total - n) <= (n - 1) - k {
        Anchor::Start
    } else {
        Anchor::End
    };
    let start = match chosen {
        Anchor::Start => k.min(total - n),
        Anchor::End => (k + 1).max(n) - n,
    };
    (start, chosen)
}

/// Draws a placement for a `total`-frame segment. `candidates` are keypose frames of the
/// segment from the keypose table; `joints` fixes the trajectory joints (evaluation
/// protocols); `eval` takes the first candidate instead of a random one. Without candidates the
/// keypose is a random frame (training) or the middle frame (evaluation) in paper mode, and
/// frame 0 of the controlled set in official mode.
pub fn draw_spec(
    config: &ConditionConfig,
    rng: &mut impl Rng,
    total: usize,
    candidates: Option<&[usize]>,
    joints: Option<&[usize]>,
    eval: bool,
) -> Result<ConditionSpec> {
    if total < config.min_frames() {
        return Err(DataError::Invalid {
            what: "segment".into(),
            message: format!(
                "{total} frames, shorter than the {}-frame window",
                config.min_frames()
            ),
        });
    }
    match config.mode {
        ConditionMode::Paper => {
            let n = config.window;
            let k = match candidates.filter(|c| !c.is_empty()) {
                Some(c) if eval => c[0],
                Some(c) => c[rng.random_range(0..c.len())],
                None if eval => total / 2,
                None => rng.random_range(0..total),
            }
            .min(total - 1);
            let drawn = if rng.random_bool(0.5) {
                Anchor::Start
            } else {
                Anchor::End
            };
            let (start, anchor) = place_window(total, n, k, drawn);
            let t_r = rng.random_range(config.min_trajectory_frames..=n);
            let frames: Vec<usize> = match anchor {
                Anchor::Start => (0..t_r).collect(),
                Anchor::End => (n - t_r..n).collect(),
            };
            let joints = match joints {
                Some(j) => j.to_vec(),
                None => distinct_joints(rng, &config.joints, config.max_joints),
            };
            Ok(ConditionSpec {
                start,
                frames: n,
                keypose: match anchor {
                    Anchor::Start => 0,
                    Anchor::End => n - 1,
                },
                trajectory: joints.into_iter().map(|j| (j, frames.clone())).collect(),
                anchor: Some(anchor),
            })
        }
        ConditionMode::Official => {
            // crop to a multiple of 4 frames, one unit shorter with probability 1/3
            let units = total / 4;
            let units = if units > 1 && rng.random_range(0..3) == 2 {
                units - 1
            } else {
                units
            };
            let len = 4 * units;
            let start = rng.random_range(0..=total - len);
            let joints = match joints {
                Some(j) => j.to_vec(),
                None if eval => distinct_joints(rng, &config.joints, config.max_joints),
                None => distinct_joints(rng, &config.joints, config.joints.len()),
            };
            let trajectory: Vec<(usize, Vec<usize>)> = joints
                .into_iter()
                .map(|j| {
                    if eval {
                        (j, (0..len).collect())
                    } else {
                        let c = rng.random_range(1..len.max(2));
                        let mut f: Vec<usize> = (0..len).collect();
                        f.shuffle(rng);
                        f.truncate(c);
                        f.sort_unstable();
                        (j, f)
                    }
                })
                .collect();
            let keypose = trajectory.iter().map(|(_, f)| f[0]).min().unwrap_or(0);
            Ok(ConditionSpec {
                start,
                frames: len,
                keypose,
                trajectory,
                anchor: None,
            })
        }
    }
}

/// Builds the 3D conditions of `spec` from the segment's unnormalised features.
pub fn build_conditions(
    config: &ConditionConfig,
    features: &[FeatureRow],
    spec: &ConditionSpec,
) -> Conditions3d {
    let window = &features[spec.start..spec.start + spec.frames];
    let joints = recover_from_ric(window);
    let stick_3d = config.stick_figure == StickFigure::Both;
    let source: Vec<Pose> = if stick_3d {
        joints.iter().map(stick_figure).collect()
    } else {
        joints.clone()
    };
    let mut mask = vec![[false; JOINTS]; spec.frames];
    for (j, frames) in &spec.trajectory {
        frames.iter().for_each(|&f| mask[f][*j] = true);
    }
    let keypose = match config.mode {
        ConditionMode::Paper => root_relative(&source[spec.keypose]),
        ConditionMode::Official => {
            mask[spec.keypose] = [true; JOINTS];
            source[spec.keypose]
        }
    };
    Conditions3d {
        joints,
        keypose_frame: spec.keypose,
        keypose,
        keypose_joints: [true; JOINTS],
        trajectory: source,
        trajectory_mask: mask,
    }
}

/// `pose` as a clean 2D condition sees it: the stick-figure joints where `stick` (see
/// [`StickFigure`]), through `camera`'s rotation at scale 1, picture-plane metres.
pub fn sketch_pose(pose: &Pose, camera: &OrthoCamera, stick: bool) -> [[f32; 2]; JOINTS] {
    let p = if stick { stick_figure(pose) } else { *pose };
    let cam = OrthoCamera {
        scale: 1.0,
        ..*camera
    };
    let r = cam.rotation();
    p.map(|x: Vec3| cam.project_with(&r, x))
}

/// Projects the conditions through `camera`. With `augment`, the keypose gets the
/// proportion perturbation and every point the joint noise; the clean copies use the same
/// rotation at scale 1 without either.
pub fn view_2d(
    config: &ConditionConfig,
    conditions: &Conditions3d,
    camera: OrthoCamera,
    augment: Option<&mut dyn rand::RngCore>,
) -> View2d {
    let stick_2d = config.stick_2d();
    let prep = |p: &Pose| if stick_2d { stick_figure(p) } else { *p };
    let rotation = camera.rotation();
    let project = |cam: &OrthoCamera, p: &Pose| p.map(|x: Vec3| cam.project_with(&rotation, x));
    let keypose_clean = sketch_pose(&conditions.keypose, &camera, stick_2d);
    let trajectory_clean: Vec<_> = conditions
        .trajectory
        .iter()
        .map(|p| sketch_pose(p, &camera, stick_2d))
        .collect();
    let (keypose, trajectory) = match augment {
        None => (keypose_clean, trajectory_clean.clone()),
        Some(mut rng) => {
            let a = &config.augment;
            let factors = a.proportions(&mut rng);
            let k = rescale_bones(&project(&camera, &prep(&conditions.keypose)), &factors)
                .map(|p| a.jitter(&mut rng, p));
            let t = conditions
                .trajectory
                .iter()
                .map(|p| project(&camera, &prep(p)).map(|q| a.jitter(&mut rng, q)))
                .collect();
            (k, t)
        }
    };
    View2d {
        camera,
        keypose,
        trajectory,
        keypose_clean,
        trajectory_clean,
    }
}

/// A fixed evaluation camera: pitch and yaw drawn from the evaluation ranges, scale 1.
pub fn eval_camera(config: &ConditionConfig, rng: &mut impl Rng) -> OrthoCamera {
    OrthoCamera::from_degrees(
        uniform(rng, config.eval_pitch_deg),
        uniform(rng, config.eval_yaw_deg),
        1.0,
    )
}

/// Builds sample `segment` of `data`: picks a caption (random in training, the first in
/// evaluation), its keypose candidates from `keyposes`, a placement, the 3D conditions and the
/// 2D view (augmented in training, through a fixed evaluation camera otherwise).
pub fn build_item<R: Rng>(
    config: &ConditionConfig,
    data: &MotionDataset,
    keyposes: &KeyposeTable,
    segment: usize,
    joints: Option<&[usize]>,
    eval: bool,
    rng: &mut R,
) -> Result<ConditionItem> {
    let seg = &data.segments[segment];
    let caption = if eval {
        &seg.captions[0]
    } else {
        &seg.captions[rng.random_range(0..seg.captions.len())]
    };
    let id = &data.motions[seg.motion].id;
    let candidates = keyposes.get(id, caption.index).map(|e| e.frames.as_slice());
    let features = data.features(segment);
    let spec = draw_spec(config, rng, features.len(), candidates, joints, eval).map_err(|e| {
        DataError::Invalid {
            what: seg.name.clone(),
            message: e.to_string(),
        }
    })?;
    let conditions = build_conditions(config, features, &spec);
    let view = if eval {
        let cam = eval_camera(config, rng);
        view_2d(config, &conditions, cam, None)
    } else {
        let cam = config.augment.camera(rng);
        view_2d(
            config,
            &conditions,
            cam,
            Some(rng as &mut dyn rand::RngCore),
        )
    };
    Ok(ConditionItem {
        name: seg.name.clone(),
        caption: caption.line.caption.clone(),
        action_word: caption.action_word.clone(),
        features: features[spec.start..spec.start + spec.frames]
            .iter()
            .map(|r| data.stats.normalize(r))
            .collect(),
        spec,
        conditions,
        view,
    })
}

/// Statistics of `data` for normalising conditions: trajectories over every frame of every
/// segment in its canonical frame, keyposes over every frame made root-relative (and
/// stick-figure joints where `config` applies them in 3D).
pub fn condition_stats(config: &ConditionConfig, data: &MotionDataset) -> Result<ConditionStats> {
    let stick = config.stick_figure == StickFigure::Both;
    let poses: Vec<Pose> = (0..data.segments.len())
        .flat_map(|s| recover_from_ric(data.features(s)))
        .map(|p| if stick { stick_figure(&p) } else { p })
        .collect();
    let empty = || DataError::Invalid {
        what: format!("{} split of {}", data.split, data.root.display()),
        message: "no frames to compute condition statistics from".into(),
    };
    let trajectory = PositionStats::compute(&poses).ok_or_else(empty)?;
    let relative: Vec<Pose> = poses.iter().map(root_relative).collect();
    let keypose = PositionStats::compute(&relative).ok_or_else(empty)?;
    Ok(ConditionStats {
        trajectory,
        keypose,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn window_placement() {
        // fits either way
        assert_eq!(
            place_window(100, 40, 50, Anchor::Start),
            (50, Anchor::Start)
        );
        assert_eq!(place_window(100, 40, 50, Anchor::End), (11, Anchor::End));
        // start does not fit near the end, end does not fit near the beginning
        assert_eq!(place_window(100, 40, 90, Anchor::Start), (51, Anchor::End));
        assert_eq!(place_window(100, 40, 5, Anchor::End), (5, Anchor::Start));
        // neither fits: the keypose moves to the nearer edge
        // (frame 20 → window [10, 50) keypose 10 moves 10 frames; [0, 40) keypose 39 moves 19)
        assert_eq!(place_window(50, 40, 20, Anchor::Start), (10, Anchor::Start));
        assert_eq!(place_window(50, 40, 30, Anchor::Start), (0, Anchor::End));
        assert_eq!(place_window(40, 40, 7, Anchor::Start), (0, Anchor::Start));
    }

    #[test]
    fn paper_specs_put_the_keypose_and_trajectory_on_one_end() {
        let config = ConditionConfig::default();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..200 {
            let total = rng.random_range(40..=196);
            let s = draw_spec(&config, &mut rng, total, None, None, false).unwrap();
            assert_eq!(s.frames, 40);
            assert!(s.start + 40 <= total);
            assert!((1..=6).contains(&s.trajectory.len()));
            for (j, f) in &s.trajectory {
                assert!(TRAJECTORY_JOINTS.contains(j));
                let t_r = f.len();
                assert!((8..=40).contains(&t_r));
                match s.anchor.unwrap() {
                    Anchor::Start => {
                        assert_eq!(s.keypose, 0);
                        assert_eq!(*f, (0..t_r).collect::<Vec<_>>());
                    }
                    Anchor::End => {
                        assert_eq!(s.keypose, 39);
                        assert_eq!(*f, (40 - t_r..40).collect::<Vec<_>>());
                    }
                }
            }
        }
        let e = draw_spec(&config, &mut rng, 39, None, None, false).unwrap_err();
        assert!(
            e.to_string().contains("shorter than the 40-frame window"),
            "{e}"
        );
    }

    #[test]
    fn official_specs_follow_the_release() {
        let config = ConditionConfig::official();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for _ in 0..200 {
            let total = rng.random_range(40..=196);
            let s = draw_spec(&config, &mut rng, total, None, None, false).unwrap();
            assert_eq!(s.frames % 4, 0);
            assert!(s.frames == 4 * (total / 4) || s.frames == 4 * (total / 4 - 1));
            assert!(s.start + s.frames <= total);
            let first = s.trajectory.iter().map(|(_, f)| f[0]).min().unwrap();
            assert_eq!(s.keypose, first);
            for (_, f) in &s.trajectory {
                assert!(!f.is_empty() && f.len() < s.frames);
            }
            let e = draw_spec(&config, &mut rng, total, None, Some(&[0, 20]), true).unwrap();
            assert_eq!(e.keypose, 0);
            assert!(e.trajectory.iter().all(|(_, f)| f.len() == e.frames));
        }
    }

    #[test]
    fn stick_figure_interpolates_the_missing_joints() {
        let mut pose = [[0.0f32; 2]; JOINTS];
        for (j, p) in pose.iter_mut().enumerate() {
            *p = [j as f32, 2.0 * j as f32];
        }
        let s = stick_figure(&pose);
        assert_eq!(s[16], [15.5, 31.0]);
        assert_eq!(s[17], [16.5, 33.0]);
        assert_eq!(s[6], [6.0, 12.0]);
        assert_eq!(s[9], [9.0, 18.0]);
        for j in (0..JOINTS).filter(|j| ![6, 9, 16, 17].contains(j)) {
            assert_eq!(s[j], pose[j]);
        }
    }
}
