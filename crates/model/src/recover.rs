//! Differentiable `recover_from_ric` on Burn tensors: features `[B, T, 263]` → global joint
//! positions `[B, T, 22, 3]`. The same maths as `motion::recover_from_ric`, written with tensor
//! ops only (slices, cumulative sums, sin/cos), so losses and guidance backpropagate through it.

use burn::prelude::*;
use motion::features::{RIC, ROOT_LIN_VEL, ROOT_ROT_VEL, ROOT_Y};
use motion::skeleton::JOINTS;

/// Root yaw and position of every frame.
#[derive(Debug, Clone)]
pub struct RootTrajectory {
    /// `cos ang_t` of the accumulated half-angle yaw, `[B, T, 1]`.
    pub cos: Tensor<3>,
    /// `sin ang_t`, `[B, T, 1]`.
    pub sin: Tensor<3>,
    /// Root position `(x, y, z)`, `[B, T, 3]`.
    pub position: Tensor<3>,
}

/// Rotates the vectors `(x, z)` about +Y by the inverse of the yaw quaternion
/// `(cos, 0, sin, 0)`: `x' = x(1 − 2s²) − 2cs·z`, `z' = z(1 − 2s²) + 2cs·x`.
/// All inputs broadcast to one shape.
fn rotate_by_inverse_yaw<const D: usize>(
    x: Tensor<D>,
    z: Tensor<D>,
    cos: Tensor<D>,
    sin: Tensor<D>,
) -> (Tensor<D>, Tensor<D>) {
    let one_minus = sin.clone().powi_scalar(2).mul_scalar(-2.0).add_scalar(1.0);
    let two_cs = cos.mul(sin).mul_scalar(2.0);
    let x_new = x.clone().mul(one_minus.clone()) - z.clone().mul(two_cs.clone());
    let z_new = z.mul(one_minus) + x.mul(two_cs);
    (x_new, z_new)
}

/// Shifts `[B, T, C]` one frame later along time, filling frame 0 with zeros.
fn shift_one_frame(x: Tensor<3>) -> Tensor<3> {
    let [b, t, c] = x.dims();
    let zeros = Tensor::zeros([b, 1, c], &x.device());
    if t <= 1 {
        return zeros.slice(s![.., 0..t, ..]);
    }
    Tensor::cat(vec![zeros, x.slice(s![.., 0..t - 1, ..])], 1)
}

/// `recover_root_rot_pos` on tensors: exclusive cumulative yaw (the stored values are half
/// angles) and cumulative root xz velocity rotated back by the frame's yaw; root y from dim 3.
///
/// `data`: `[B, T, 263]`.
pub fn recover_root_rot_pos(data: Tensor<3>) -> RootTrajectory {
    let rot_vel = data.clone().slice(s![.., .., ROOT_ROT_VEL]);
    let angle = shift_one_frame(rot_vel).cumsum(1); // [B, T, 1]
    let (cos, sin) = (angle.clone().cos(), angle.sin());
    let vel = shift_one_frame(data.clone().slice(s![.., .., ROOT_LIN_VEL])); // [B, T, 2]
    let (vx, vz) = rotate_by_inverse_yaw(
        vel.clone().slice(s![.., .., 0..1]),
        vel.slice(s![.., .., 1..2]),
        cos.clone(),
        sin.clone(),
    );
    let y = data.slice(s![.., .., ROOT_Y]);
    let position = Tensor::cat(vec![vx.cumsum(1), y, vz.cumsum(1)], 2);
    RootTrajectory { cos, sin, position }
}

/// `recover_from_ric` on tensors.
///
/// `data`: `[B, T, 263]` (de-normalised features) → `[B, T, 22, 3]` global positions, joint 0
/// being the root position itself.
pub fn recover_from_ric(data: Tensor<3>) -> Tensor<4> {
    let [b, t, _] = data.dims();
    let root = recover_root_rot_pos(data.clone());
    let ric: Tensor<4> = data.slice(s![.., .., RIC]).reshape([b, t, JOINTS - 1, 3]);
    let cos: Tensor<4> = root.cos.unsqueeze_dim(2);
    let sin: Tensor<4> = root.sin.unsqueeze_dim(2);
    let (x, z) = rotate_by_inverse_yaw(
        ric.clone().slice(s![.., .., .., 0..1]),
        ric.clone().slice(s![.., .., .., 2..3]),
        cos,
        sin,
    );
    let root_pos: Tensor<4> = root.position.unsqueeze_dim(2); // [B, T, 1, 3]
    let x = x + root_pos.clone().slice(s![.., .., .., 0..1]);
    let z = z + root_pos.clone().slice(s![.., .., .., 2..3]);
    let joints = Tensor::cat(vec![x, ric.slice(s![.., .., .., 1..2]), z], 3);
    Tensor::cat(vec![root_pos, joints], 2)
}
