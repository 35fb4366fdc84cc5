//! Host poses read back from joint tensors.

use anyhow::Result;
use burn::prelude::*;
use motion::skeleton::{JOINTS, Pose};

/// Poses of item `b` of joints `[B, T, 22, 3]`, its first `frames` frames.
pub fn poses(joints: &Tensor<4>, b: usize, frames: usize) -> Result<Vec<Pose>> {
    let one = joints.clone().slice(s![b..b + 1, 0..frames, .., ..]);
    let data = one
        .into_data()
        .try_to_vec::<f32>()
        .map_err(|e| anyhow::anyhow!("reading joints: {e:?}"))?;
    Ok(data
        .chunks(JOINTS * 3)
        .map(|f| std::array::from_fn(|j| [f[3 * j], f[3 * j + 1], f[3 * j + 2]]))
        .collect())
}
