//! The columns of the paper's Tables 1 and 2 for one set of motions, through `crates/eval`:
//! FID, foot skating, MPJPE-3D/2D, Avg.Err-3D/2D with the 20/50 cm failure rates, matching score,
//! R-precision top-1/2/3 and Diversity; and their mean and 95 % CI over replications.
//!
//! Protocol (humanml3d spec §4–5, MotionLCM's `TM2TMetrics` for the control tables): the
//! embeddings are shuffled once per replication (seeded) and matched in groups of 32 against
//! "a person [action word]"; FID is against the embeddings of a draw of real test motions;
//! Diversity uses up to 300 seeded pairs; skating and the trajectory errors are averaged over
//! sequences; MPJPE-3D is averaged over keypose frames. The 2D columns project the motion and
//! the ground truth through each case's camera at scale 1, exactly as its 2D conditions were
//! projected (picture-plane metres). Beside the paper's columns, the
//! root-relative joint speed (`eval::root_relative_speed`) says how much the motions move.

use std::collections::BTreeMap;

use anyhow::Result;
use motion::Pose;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Pairs Diversity draws (the protocol's 300, fewer when the set is smaller).
pub const DIVERSITY_TIMES: usize = 300;

/// What one case asks for: its ground-truth window and conditions.
#[derive(Debug, Clone)]
pub struct CaseTruth {
    /// Ground-truth joints of the window, valid frames only.
    pub joints: Vec<Pose>,
    /// The keypose frame (in the window).
    pub keypose_frame: usize,
    /// Controlled joints per frame `[T][22]` (the trajectory mask).
    pub trajectory_mask: Vec<Vec<bool>>,
    /// The case's camera: the 2D columns project through it at scale 1, as the 2D
    /// conditions were projected.
    pub camera: motion::camera::OrthoCamera,
    /// Whether the 2D conditions draw the stick-figure joints (`conditions.stick_figure`).
    pub stick_2d: bool,
}

impl CaseTruth {
    /// `pose` as this case's 2D conditions see it.
    pub fn sketch(&self, pose: &Pose) -> [[f32; 2]; motion::skeleton::JOINTS] {
        data::conditions::sketch_pose(pose, &self.camera, self.stick_2d)
    }
}

/// One set of motions for the cases: joints and evaluator embeddings, in case order.
#[derive(Debug, Clone)]
pub struct MotionSet {
    /// Joints per case, valid frames only.
    pub joints: Vec<Vec<Pose>>,
    /// Evaluator embeddings of the motions (empty without an evaluator).
    pub embeddings: Vec<Vec<f32>>,
}

impl MotionSet {
    /// The motions `idx`, in that order.
    pub fn subset(&self, idx: &[usize]) -> Self {
        Self {
            joints: idx.iter().map(|&i| self.joints[i].clone()).collect(),
            embeddings: if self.embeddings.is_empty() {
                Vec::new()
            } else {
                idx.iter().map(|&i| self.embeddings[i].clone()).collect()
            },
        }
    }
}

/// Frames per second of every motion scored.
const FPS: f64 = motion::FPS as f64;

/// The scores of one set in one replication, by column name.
pub type Columns = BTreeMap<String, f64>;

/// Control columns of `set` against `truth` (case by case).
fn control_columns(set: &MotionSet, truth: &[CaseTruth], out: &mut Columns) -> Result<()> {
    if set.joints.len() != truth.len() {
        anyhow::bail!("{} motions for {} cases", set.joints.len(), truth.len());
    }
    let flat = |p: &Pose| p.to_vec();
    let (mut gt_key, mut pred_key) = (Vec::new(), Vec::new());
    let (mut gt_key_2d, mut pred_key_2d) = (Vec::new(), Vec::new());
    let mut sums = [0.0f64; 6];
    for (motion, case) in set.joints.iter().zip(truth) {
        let f = case.keypose_frame;
        gt_key.push(flat(&case.joints[f]));
        pred_key.push(flat(&motion[f]));
        gt_key_2d.push(case.sketch(&case.joints[f]).to_vec());
        pred_key_2d.push(case.sketch(&motion[f]).to_vec());
        let gt: Vec<_> = case.joints.iter().map(flat).collect();
        let pred: Vec<_> = motion.iter().map(flat).collect();
        let e = eval::trajectory_errors(&pred, &gt, &case.trajectory_mask)?;
        let gt_2d: Vec<_> = case
            .joints
            .iter()
            .map(|p| case.sketch(p).to_vec())
            .collect();
        let pred_2d: Vec<_> = motion.iter().map(|p| case.sketch(p).to_vec()).collect();
        let e2 = eval::trajectory_errors(&pred_2d, &gt_2d, &case.trajectory_mask)?;
        for (s, v) in sums.iter_mut().zip([
            e.avg_err,
            e.traj_fail_20cm,
            e.traj_fail_50cm,
            e.kps_fail_20cm,
            e.kps_fail_50cm,
            e2.avg_err,
        ]) {
            *s += v;
        }
    }
    let n = set.joints.len().max(1) as f64;
    out.insert("mpjpe_3d".into(), eval::mpjpe(&gt_key, &pred_key)?.mean);
    out.insert(
        "mpjpe_2d".into(),
        eval::mpjpe(&gt_key_2d, &pred_key_2d)?.mean,
    );
    for (name, s) in [
        "avg_err_3d",
        "traj_fail_20cm",
        "traj_fail_50cm",
        "kps_fail_20cm",
        "kps_fail_50cm",
        "avg_err_2d",
    ]
    .into_iter()
    .zip(sums)
    {
        out.insert(name.into(), s / n);
    }
    Ok(())
}

/// The columns of `set`: foot skating and root-relative joint speed always; the control
/// columns against `truth` where given; FID against `real` and Diversity where embeddings
/// exist, and matching against `texts` where those are given too. `seed` draws the shuffle
/// and the pairs.
pub fn columns(
    set: &MotionSet,
    truth: Option<&[CaseTruth]>,
    real: &[Vec<f32>],
    texts: &[Vec<f32>],
    seed: u64,
) -> Result<Columns> {
    let mut out = Columns::new();
    let skating: f64 = set
        .joints
        .iter()
        .map(|j| f64::from(eval::foot_skating_ratio(j)))
        .sum();
    let n = set.joints.len().max(1) as f64;
    out.insert("foot_skating".into(), skating / n);
    let speed: f64 = set
        .joints
        .iter()
        .map(|j| eval::root_relative_speed(j, FPS))
        .sum();
    out.insert("joint_speed".into(), speed / n);
    if let Some(truth) = truth {
        control_columns(set, truth, &mut out)?;
    }
    if set.embeddings.is_empty() {
        return Ok(out);
    }
    let e = &set.embeddings;
    out.insert("fid".into(), eval::fid(real, e)?);
    if !texts.is_empty() {
        let m = shuffled_matching(texts, e, seed)?;
        out.insert("matching_score".into(), m.matching_score);
        for (k, r) in m.r_precision.iter().enumerate() {
            out.insert(format!("r_precision_top{}", k + 1), *r);
        }
    }
    let pairs = eval::draw_pairs(e.len(), DIVERSITY_TIMES.min(e.len()), seed ^ 0xD1)?;
    out.insert("diversity".into(), eval::diversity(e, &pairs)?);
    Ok(out)
}

/// Matching score and R@1..3 of `texts[i]` against `motions[i]` under MotionLCM's protocol:
/// the pairs shuffled once (seeded by `seed`), then consecutive groups of 32.
pub fn shuffled_matching(
    texts: &[Vec<f32>],
    motions: &[Vec<f32>],
    seed: u64,
) -> Result<eval::Matching> {
    let mut order: Vec<usize> = (0..texts.len()).collect();
    order.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
    let pick = |v: &[Vec<f32>]| order.iter().map(|&i| v[i].clone()).collect::<Vec<_>>();
    Ok(eval::matching(
        &pick(texts),
        &pick(motions),
        eval::retrieval::GROUP,
    )?)
}

/// A column over replications: mean and 95 % CI half-width.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Stat {
    /// Mean over the replications.
    pub mean: f64,
    /// Half-width of the 95 % interval (`1.96 · std / √R`, std with ddof 0, unless the
    /// evaluation asked for Student's t).
    pub ci95: f64,
}

impl Stat {
    /// The mean and CI of one value per replication (the official formula).
    pub fn of(values: &[f64]) -> Result<Self> {
        Self::of_with(values, eval::IntervalMethod::Official)
    }

    /// The mean and 95 % interval of one value per replication under `method`.
    pub fn of_with(values: &[f64], method: eval::IntervalMethod) -> Result<Self> {
        let r = eval::replicated_with(values, method)?;
        Ok(Self {
            mean: r.mean,
            ci95: r.ci95,
        })
    }
}

impl From<Stat> for eval::Replicated {
    fn from(s: Stat) -> Self {
        Self {
            mean: s.mean,
            ci95: s.ci95,
        }
    }
}

/// Mean and 95 % interval under `method` of every column of `replications` (each with the
/// same columns).
pub fn replicate(
    replications: &[Columns],
    method: eval::IntervalMethod,
) -> Result<BTreeMap<String, Stat>> {
    let Some(first) = replications.first() else {
        anyhow::bail!("no replication to report");
    };
    first
        .keys()
        .map(|name| {
            let values: Vec<f64> = replications.iter().map(|r| r[name]).collect();
            Ok((name.clone(), Stat::of_with(&values, method)?))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A still pose at height 1 m, `frames` long, moved by `dx` along x.
    fn clip(frames: usize, dx: f32) -> Vec<Pose> {
        vec![std::array::from_fn(|j| [dx + 0.01 * j as f32, 1.0, 0.0]); frames]
    }

    #[test]
    fn control_columns_score_each_case_against_its_truth() {
        let truth: Vec<CaseTruth> = (0..2)
            .map(|_| CaseTruth {
                joints: clip(5, 0.0),
                keypose_frame: 2,
                trajectory_mask: (0..5)
                    .map(|f| (0..22).map(|j| j == 0 && f < 3).collect())
                    .collect(),
                camera: motion::camera::OrthoCamera::from_degrees(0.0, 90.0, 1.0),
                stick_2d: true,
            })
            .collect();
        // case 0 exact, case 1 shifted by 0.3 m: its root error is 0.3 on 3 frames, its
        // root-aligned pose error 0
        let set = MotionSet {
            joints: vec![clip(5, 0.0), clip(5, 0.3)],
            embeddings: Vec::new(),
        };
        let c = columns(&set, Some(&truth), &[], &[], 1).unwrap();
        let near = |k: &str, v: f64| assert!((c[k] - v).abs() < 1e-6, "{k}: {} against {v}", c[k]);
        near("avg_err_3d", 0.15);
        near("traj_fail_20cm", 0.5);
        near("traj_fail_50cm", 0.0);
        near("kps_fail_20cm", 0.5);
        near("mpjpe_3d", 0.0);
        // seen from the side (yaw 90°), a shift along x is along the viewing axis: no 2D error
        near("avg_err_2d", 0.0);
        near("mpjpe_2d", 0.0);
        near("foot_skating", 0.0);
        near("joint_speed", 0.0);
        assert!(!c.contains_key("fid"), "no embeddings, no FID");
        // a mask with nothing controlled is an error, not a zero
        let mut empty = truth.clone();
        empty[1].trajectory_mask = vec![vec![false; 22]; 5];
        assert!(columns(&set, Some(&empty), &[], &[], 1).is_err());
    }

    #[test]
    fn replications_give_a_mean_and_ci_per_column() {
        let reps: Vec<Columns> = [1.0, 3.0]
            .iter()
            .map(|&v| [("fid".to_string(), v)].into_iter().collect())
            .collect();
        let r = replicate(&reps, eval::IntervalMethod::Official).unwrap();
        assert_eq!(r["fid"].mean, 2.0);
        assert!((r["fid"].ci95 - 1.96 / 2f64.sqrt()).abs() < 1e-12);
        assert!(replicate(&[], eval::IntervalMethod::Official).is_err());
    }
}
