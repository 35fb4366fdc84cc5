//! The Lift-and-Control baseline's batches: a lifter's 3D conditions from a batch's 2D views,
//! the 3D ground truth it is trained and scored against, and its lifting errors.

use anyhow::{Result, bail};
use burn::prelude::*;
use data::ConditionBatch;
use model::ConditionSource;
use model::generator_loss::ConditionNorm;
use model::inference_guidance::camera_projection;
use model::lifter::{LiftTarget, Lifted, Lifter, case_distance};

use crate::shared::generation::{cameras, conditions};

/// The lifter's 3D conditions (normalised) from `batch`'s 2D views, on `device`. A window
/// longer than the lifter's temporal encodings is an error naming the batch.
pub fn lift(lifter: &Lifter, batch: &ConditionBatch, device: &Device) -> Result<Lifted> {
    let n = batch.frame_mask.dims()[1];
    if n > lifter.max_frames() {
        bail!(
            "batch starting at segment {:?}: {n}-frame windows, longer than the lifter's {} \
             frames (lifter.max_frames)",
            batch.names.first().map(String::as_str).unwrap_or(""),
            lifter.max_frames()
        );
    }
    let two_d = conditions(batch, ConditionSource::TwoD, device)?;
    Ok(lifter.forward(&two_d, batch.frame_mask.clone().to_device(device)))
}

/// `lifted` in metres: (keypose, trajectory), `[B, N, 22, 3]` each.
pub fn lifted_metres(lifted: &Lifted, norm: &ConditionNorm) -> (Tensor<4>, Tensor<4>) {
    (
        norm.keypose.denormalize(lifted.keypose.clone()),
        norm.trajectory.denormalize(lifted.trajectory.clone()),
    )
}

/// The 3D keypose and trajectories of `batch` in metres with their masks and cameras.
pub fn lift_target(
    batch: &ConditionBatch,
    norm: &ConditionNorm,
    device: &Device,
) -> Result<LiftTarget> {
    let to = |t: &Tensor<4>| t.clone().to_device(device);
    Ok(LiftTarget {
        keypose: norm.keypose.denormalize(to(&batch.keypose_3d)),
        keypose_mask: batch.keypose_mask.clone().to_device(device),
        trajectory: norm.trajectory.denormalize(to(&batch.trajectory_3d)),
        trajectory_mask: batch.trajectory_mask.clone().to_device(device),
        projection: camera_projection(&cameras(batch)?, device),
    })
}

/// `batch` with its 3D conditions replaced by the lifter's (zero outside their masks, as the
/// batcher writes them): what the 3D-conditioned generator reads in Lift-and-Control.
pub fn lifted_batch(lifter: &Lifter, batch: &ConditionBatch) -> Result<ConditionBatch> {
    let device = batch.motion.device();
    let lifted = lift(lifter, batch, &device)?;
    let on = |t: Tensor<4>, m: &Tensor<3>| t * m.clone().unsqueeze_dim::<4>(3);
    let mut out = batch.clone();
    out.keypose_3d = on(lifted.keypose, &batch.keypose_mask);
    out.trajectory_3d = on(lifted.trajectory, &batch.trajectory_mask);
    Ok(out)
}

/// The lifter's errors per case of `batch`, metres: (keypose MPJPE, trajectory Avg.Err).
pub fn case_lifting_errors(
    lifter: &Lifter,
    batch: &ConditionBatch,
    norm: &ConditionNorm,
) -> Result<(Vec<f64>, Vec<f64>)> {
    let device = batch.motion.device();
    let (keypose, trajectory) = lifted_metres(&lift(lifter, batch, &device)?, norm);
    let t = lift_target(batch, norm, &device)?;
    let host = |x: Tensor<1>| -> Result<Vec<f64>> {
        let v = x
            .into_data()
            .try_to_vec::<f32>()
            .map_err(|e| anyhow::anyhow!("lifting errors: {e:?}"))?;
        Ok(v.into_iter().map(f64::from).collect())
    };
    Ok((
        host(case_distance(keypose, t.keypose, &t.keypose_mask))?,
        host(case_distance(trajectory, t.trajectory, &t.trajectory_mask))?,
    ))
}
