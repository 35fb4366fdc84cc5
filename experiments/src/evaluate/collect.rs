//! Generated and real motions gathered on the host for scoring: features, joints and each
//! case's truth, shared by `s2a evaluate` and `s2a diagnose`.

use anyhow::Result;
use burn::prelude::*;
use data::ConditionBatch;

use crate::shared::columns::{CaseTruth, MotionSet};
use crate::shared::evaluator::{EMBED_BATCH, Evaluator};
use crate::shared::poses::poses;
use motion::FeatureRow;

/// De-normalised features `[B][len][263]` of each item's valid frames of `features`.
pub(crate) fn host_features(
    norm: &model::FeatureNorm,
    features: Tensor<3>,
    lengths: &[usize],
) -> Result<Vec<Vec<FeatureRow>>> {
    let raw = norm.denormalize(features);
    let [_, t, d] = raw.dims();
    let values = raw
        .into_data()
        .try_to_vec::<f32>()
        .map_err(|e| anyhow::anyhow!("features: {e:?}"))?;
    Ok(lengths
        .iter()
        .enumerate()
        .map(|(i, &n)| {
            (0..n)
                .map(|f| std::array::from_fn(|c| values[(i * t + f) * d + c]))
                .collect()
        })
        .collect())
}

/// Host copies of a batch's generated (or reconstructed) motions: joints and
/// de-normalised features of each item's valid frames.
pub(crate) fn host_motions(
    norm: &model::FeatureNorm,
    features: Tensor<3>,
    lengths: &[usize],
) -> Result<Collected> {
    let all = norm.joints(features.clone());
    let joints = (0..lengths.len())
        .map(|i| poses(&all, i, lengths[i]))
        .collect::<Result<_>>()?;
    Ok(Collected {
        joints,
        features: host_features(norm, features, lengths)?,
    })
}

/// What each case asks for, on the host (`stick_2d`: whether its 2D conditions draw the
/// stick-figure joints).
pub(crate) fn truths(batch: &ConditionBatch, stick_2d: bool) -> Result<Vec<CaseTruth>> {
    let [_, n, j] = batch.trajectory_mask.dims();
    let read = |t: Tensor<2>, what: &str| {
        t.into_data()
            .try_to_vec::<f32>()
            .map_err(|e| anyhow::anyhow!("{what}: {e:?}"))
    };
    let b = batch.lengths.len();
    let mask = read(
        batch.trajectory_mask.clone().reshape([b, n * j]),
        "trajectory mask",
    )?;
    let camera = read(batch.camera.clone(), "cameras")?;
    (0..batch.lengths.len())
        .map(|i| {
            let len = batch.lengths[i].min(n);
            Ok(CaseTruth {
                joints: poses(&batch.joints, i, len)?,
                keypose_frame: batch.keypose_frames[i],
                trajectory_mask: (0..len)
                    .map(|f| (0..j).map(|k| mask[(i * n + f) * j + k] > 0.5).collect())
                    .collect(),
                camera: motion::camera::OrthoCamera {
                    pitch: camera[4 * i],
                    yaw: camera[4 * i + 1],
                    roll: camera[4 * i + 2],
                    scale: camera[4 * i + 3],
                },
                stick_2d,
            })
        })
        .collect()
}

/// Motions of one row over all cases: joints and features (embedded later).
#[derive(Default)]
pub(crate) struct Collected {
    /// Joints per motion, valid frames only.
    pub joints: Vec<Vec<motion::Pose>>,
    /// De-normalised features per motion, valid frames only.
    pub features: Vec<Vec<FeatureRow>>,
}

impl Collected {
    /// Appends `more`.
    pub fn extend(&mut self, more: Collected) {
        self.joints.extend(more.joints);
        self.features.extend(more.features);
    }

    /// The [`MotionSet`] of these motions, embedded by `evaluator` where given.
    pub fn embed(self, evaluator: Option<&Evaluator>) -> Result<MotionSet> {
        let embeddings = match evaluator {
            Some(e) => {
                let refs: Vec<&[FeatureRow]> = self.features.iter().map(Vec::as_slice).collect();
                e.embed_motions(&refs, EMBED_BATCH)?
            }
            None => Vec::new(),
        };
        Ok(MotionSet {
            joints: self.joints,
            embeddings,
        })
    }
}
