//! Training losses on motions: masked SmoothL1 on features and on joints recovered through the
//! differentiable `recover_from_ric`, and the VAE objective.

use burn::prelude::*;
use serde::{Deserialize, Serialize};

use crate::recover::recover_from_ric;
use crate::vae::LatentDistribution;

/// Feature statistics on the device, for de-normalising network outputs.
#[derive(Debug, Clone)]
pub struct FeatureNorm {
    /// Per-channel mean, `[1, 1, 263]`.
    pub mean: Tensor<3>,
    /// Per-channel std, `[1, 1, 263]`.
    pub std: Tensor<3>,
}

impl FeatureNorm {
    /// From host vectors of equal length `C`.
    pub fn new(mean: &[f32], std: &[f32], device: &Device) -> Self {
        let c = mean.len();
        let t = |v: &[f32]| Tensor::from_data(TensorData::new(v.to_vec(), [1, 1, c]), device);
        Self {
            mean: t(mean),
            std: t(std),
        }
    }

    /// The same statistics on `device`.
    pub fn to_device(&self, device: &Device) -> Self {
        Self {
            mean: self.mean.clone().to_device(device),
            std: self.std.clone().to_device(device),
        }
    }

    /// `x · std + mean`; `[B, T, C]`.
    pub fn denormalize(&self, x: Tensor<3>) -> Tensor<3> {
        x * self.std.clone() + self.mean.clone()
    }

    /// Global joints `[B, T, 22, 3]` of normalised features `[B, T, 263]`.
    pub fn joints(&self, x: Tensor<3>) -> Tensor<4> {
        recover_from_ric(self.denormalize(x))
    }
}

/// Elementwise SmoothL1 with β = 1: `0.5 d²` where `|d| < 1`, else `|d| − 0.5`.
pub fn smooth_l1<const D: usize>(a: Tensor<D>, b: Tensor<D>) -> Tensor<D> {
    let d = (a - b).abs();
    let large = d.clone().greater_equal_elem(1.0);
    d.clone()
        .powi_scalar(2)
        .mul_scalar(0.5)
        .mask_where(large, d.sub_scalar(0.5))
}

/// Mean of `values` `[B, T, …]` over the frames where `frame_mask` `[B, T]` is 1 (and over
/// every trailing element); `[1]`.
pub fn masked_mean<const D: usize>(values: Tensor<D>, frame_mask: &Tensor<2>) -> Tensor<1> {
    let dims = values.dims();
    let per_frame: usize = dims[2..].iter().product();
    let [b, t] = frame_mask.dims();
    let flat: Tensor<3> = values.reshape([b, t, per_frame]);
    let m = frame_mask.clone().unsqueeze_dim::<3>(2);
    let count = frame_mask
        .clone()
        .sum()
        .mul_scalar(per_frame as f64)
        .clamp_min(1.0);
    (flat * m).sum().div(count)
}

/// Weights of the VAE objective (the `[vae_loss]` config section).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VaeLossConfig {
    /// Weight of SmoothL1 on normalised features.
    pub features: f64,
    /// Weight of SmoothL1 on recovered joint positions (metres).
    pub joints: f64,
    /// Weight of the KL term.
    pub kl: f64,
    /// Weight of SmoothL1 on root-relative joint velocities (m/s at [`motion::FPS`]); 0 in the paper
    /// and the official code.
    pub velocity: f64,
    /// Weight of SmoothL1 on the global velocities (m/s) of the ankles and feet over the steps
    /// where the target marks them in contact (MDM's foot-contact loss on HumanML3D's labels);
    /// 0 in the paper and the official code.
    pub foot_contact: f64,
    /// Average over real frames only (true), or over the whole padded batch as the official
    /// code does (false).
    pub mask_padding: bool,
}

impl Default for VaeLossConfig {
    fn default() -> Self {
        Self {
            features: 1.0,
            joints: 1.0,
            kl: 1e-4,
            velocity: 0.0,
            foot_contact: 0.0,
            mask_padding: true,
        }
    }
}

/// The VAE loss and its terms, each `[1]`.
#[derive(Debug, Clone)]
pub struct VaeLoss {
    /// Weighted sum.
    pub total: Tensor<1>,
    /// Feature SmoothL1.
    pub features: Tensor<1>,
    /// Joint SmoothL1.
    pub joints: Tensor<1>,
    /// KL divergence.
    pub kl: Tensor<1>,
    /// Joint-velocity SmoothL1.
    pub velocity: Tensor<1>,
    /// SmoothL1 of the grounded feet's velocities.
    pub foot_contact: Tensor<1>,
}

/// The joints of the feature layout's four foot-contact labels (left ankle, left foot,
/// right ankle, right foot).
const CONTACT_JOINTS: [usize; 4] = [
    motion::skeleton::FEET_LEFT[0],
    motion::skeleton::FEET_LEFT[1],
    motion::skeleton::FEET_RIGHT[0],
    motion::skeleton::FEET_RIGHT[1],
];

/// Velocities `[B, T−1, J, 3]` (m/s at [`motion::FPS`]) between consecutive frames of
/// positions `[B, T, J, 3]`.
fn frame_velocity(x: Tensor<4>) -> Tensor<4> {
    let t = x.dims()[1];
    (x.clone().slice(s![.., 1..t, .., ..]) - x.slice(s![.., 0..t - 1, .., ..]))
        .mul_scalar(motion::FPS)
}

/// `[B, T−1]`: 1 on the steps between two frames where `mask` `[B, T]` is 1.
fn step_mask(mask: &Tensor<2>) -> Tensor<2> {
    let t = mask.dims()[1];
    mask.clone().slice(s![.., 1..t]) * mask.clone().slice(s![.., 0..t - 1])
}

/// SmoothL1 against zero of the global velocities (m/s) of the contact joints of `joints`
/// `[B, T, 22, 3]`, over the steps `t → t+1` where `contact` `[B, T, 4]` (0/1 labels of frame
/// `t`) marks them grounded and `mask` `[B, T]` holds both frames; `[1]` (0 without any).
pub fn foot_contact_loss(joints: Tensor<4>, contact: Tensor<3>, mask: &Tensor<2>) -> Tensor<1> {
    let [b, t, _, _] = joints.dims();
    let device = mask.device();
    if t < 2 {
        return Tensor::zeros([1], &device);
    }
    let index = Tensor::<1, Int>::from_ints(CONTACT_JOINTS.map(|j| j as i64), &device);
    let velocity = frame_velocity(joints.select(2, index));
    let grounded = contact
        .slice(s![.., 0..t - 1, ..])
        .greater_elem(0.5)
        .float()
        * step_mask(mask).reshape([b, t - 1, 1]);
    let weight = grounded.unsqueeze_dim::<4>(3);
    let count = weight.clone().sum().mul_scalar(3.0).clamp_min(1.0);
    (smooth_l1(velocity.clone(), velocity.zeros_like()) * weight)
        .sum()
        .div(count)
}

/// Root-relative velocities `[B, T−1, 21, 3]` (m/s) of joints `[B, T, 22, 3]` at
/// [`motion::FPS`].
pub fn relative_velocity(joints: Tensor<4>) -> Tensor<4> {
    let j = joints.dims()[2];
    frame_velocity(joints.clone().slice(s![.., .., 1..j, ..]) - joints.slice(s![.., .., 0..1, ..]))
}

/// SmoothL1 between the root-relative joint velocities of `pred` and `target` (joints
/// `[B, T, 22, 3]`) over the steps between two frames where `mask` `[B, T]` is 1; `[1]` (0
/// for fewer than 2 frames).
fn velocity_loss(pred: Tensor<4>, target: Tensor<4>, mask: &Tensor<2>) -> Tensor<1> {
    if mask.dims()[1] < 2 {
        return Tensor::zeros([1], &mask.device());
    }
    masked_mean(
        smooth_l1(relative_velocity(pred), relative_velocity(target)),
        &step_mask(mask),
    )
}

impl VaeLossConfig {
    /// The loss of `reconstruction` against `target` (both normalised `[B, T, 263]`).
    pub fn loss(
        &self,
        reconstruction: Tensor<3>,
        target: Tensor<3>,
        frame_mask: &Tensor<2>,
        dist: &LatentDistribution,
        norm: &FeatureNorm,
    ) -> VaeLoss {
        let mask = if self.mask_padding {
            frame_mask.clone()
        } else {
            frame_mask.ones_like()
        };
        let target_joints = norm.joints(target.clone()).detach();
        let rec_joints = norm.joints(reconstruction.clone());
        // unweighted, a term is only logged: no gradient path, the same graph as without it
        let tracked = |weight: f64| match weight {
            0.0 => rec_joints.clone().detach(),
            _ => rec_joints.clone(),
        };
        let velocity = velocity_loss(tracked(self.velocity), target_joints.clone(), &mask);
        let contact = norm
            .denormalize(target.clone())
            .slice(s![.., .., motion::features::FOOT_CONTACT])
            .detach();
        let foot_contact = foot_contact_loss(tracked(self.foot_contact), contact, &mask);
        let joints = masked_mean(smooth_l1(rec_joints, target_joints), &mask);
        let features = masked_mean(smooth_l1(reconstruction, target), &mask);
        let kl = dist.kl();
        let total = features.clone().mul_scalar(self.features)
            + joints.clone().mul_scalar(self.joints)
            + kl.clone().mul_scalar(self.kl)
            + velocity.clone().mul_scalar(self.velocity)
            + foot_contact.clone().mul_scalar(self.foot_contact);
        VaeLoss {
            total,
            features,
            joints,
            kl,
            velocity,
            foot_contact,
        }
    }
}

/// Per-joint position statistics on the device, `[1, 1, 22, 3]` each (condition
/// normalisation).
#[derive(Debug, Clone)]
pub struct PositionNorm {
    /// Mean.
    pub mean: Tensor<4>,
    /// Standard deviation.
    pub std: Tensor<4>,
}

impl PositionNorm {
    /// From row-major `22 × 3` host values.
    pub fn new(mean: &[f32], std: &[f32], device: &Device) -> Self {
        let t = |v: &[f32]| Tensor::from_data(TensorData::new(v.to_vec(), [1, 1, 22, 3]), device);
        Self {
            mean: t(mean),
            std: t(std),
        }
    }

    /// `(p − mean) / std`; `[B, N, 22, 3]`.
    pub fn normalize(&self, p: Tensor<4>) -> Tensor<4> {
        (p - self.mean.clone()) / self.std.clone()
    }

    /// `p · std + mean` (metres again); `[B, N, 22, 3]`.
    pub fn denormalize(&self, p: Tensor<4>) -> Tensor<4> {
        p * self.std.clone() + self.mean.clone()
    }
}

/// `Σ_masked Σ_xyz (pred − target)² / #masked` over `[B, N, 22, 3]` with `mask` `[B, N, 22]`
/// (the official "sum" condition loss); `[1]`.
pub fn masked_position_loss(pred: Tensor<4>, target: Tensor<4>, mask: &Tensor<3>) -> Tensor<1> {
    let m = mask.clone().unsqueeze_dim::<4>(3);
    let count = mask.clone().sum().clamp_min(1.0);
    ((pred - target).powi_scalar(2) * m).sum().div(count)
}

/// `Σ_masked Σ_xyz (pred − target)² / #frames holding any masked joint` over `[B, N, 22, 3]`
/// with `mask` `[B, N, 22]`: the paper's keypose loss, a squared distance between whole poses
/// per keypose frame; `[1]`.
pub fn masked_pose_loss(pred: Tensor<4>, target: Tensor<4>, mask: &Tensor<3>) -> Tensor<1> {
    let m = mask.clone().unsqueeze_dim::<4>(3);
    let frames = mask
        .clone()
        .sum_dim(2)
        .greater_elem(0.0)
        .float()
        .sum()
        .clamp_min(1.0);
    ((pred - target).powi_scalar(2) * m).sum().div(frames)
}

/// Where the generator's condition losses compare positions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ConditionLossSpace {
    /// Metres, as the paper writes them: `L_tr` per masked joint-frame, `L_key` per keypose
    /// frame summed over its joints.
    #[default]
    Metres,
    /// The official code: positions z-normalised by the condition statistics, both losses per
    /// masked joint-frame.
    Normalised,
}

/// Weights of the generator's condition losses (the `[control_loss]` config section).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControlLossConfig {
    /// λ_tr on the trajectory loss (0 for Table A1's "w/o L_key & L_tr").
    pub trajectory: f64,
    /// λ_key on the keypose loss.
    pub keypose: f64,
    /// Weight each sample's condition losses by ᾱ_t, the confidence of its one-step x̂₀
    /// (false: every timestep counts alike, as the paper writes them).
    pub alpha_weighting: bool,
    /// Metres (paper) or normalised positions (official code).
    pub space: ConditionLossSpace,
}

impl Default for ControlLossConfig {
    fn default() -> Self {
        Self {
            trajectory: 1.0,
            keypose: 1.0,
            alpha_weighting: false,
            space: ConditionLossSpace::Metres,
        }
    }
}
