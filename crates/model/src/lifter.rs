//! The lifting network of the Lift-and-Control baseline (supplementary, "Design Details of
//! Competitors"): 2D keyposes and trajectories → 3D, in the style of MotionBERT's DSTformer
//! (Zhu et al., ICCV 2023), whose output feeds the 3D-conditioned generator.
//!
//! Each joint of each frame is a token. The 2D keypose and the 2D trajectory, `(x, y, 1)` on
//! their masks as the encoders read them ([`Conditions::planar`]), get separate input
//! projections, summed with learnable spatial (per joint) and temporal (per frame) encodings.
//! Every layer runs two streams over the `[B, N, 22, d]` tokens, spatial attention (over the
//! joints of a frame) then temporal (over the frames of a joint) and the reverse order, and
//! fuses them with per-token softmax weights. A tanh representation layer and two heads read
//! out the 3D keypose and the 3D trajectory, in the normalised units of the 3D conditions.
//!
//! The loss is MotionBERT's pretraining loss, each term split into keypose and trajectory:
//! mean per-joint 3D position error, velocity error of the trajectories, and the 2D error of
//! the lifted joints re-projected through the case's camera, all in metres on the masks.

use burn::module::Param;
use burn::nn::{Initializer, LayerNorm, Linear, LinearConfig};
use burn::prelude::*;
use burn::tensor::activation::softmax;
use motion::skeleton::JOINTS;
use serde::{Deserialize, Serialize};

use crate::control::Conditions;
use crate::error::{ModelError, Result};
use crate::inference_guidance::project;
use crate::init::xavier;
use crate::skip::{Block, NormPlacement, TransformerShape, norm};

/// The `[lifter]` section: the DSTformer's widths and depth.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LifterConfig {
    /// Token width, feed-forward width, heads, dual-stream layers and dropout; the blocks are
    /// always pre-norm (the DSTformer), whatever `norm` says.
    pub transformer: TransformerShape,
    /// Width of the tanh representation layer before the heads.
    pub d_rep: usize,
    /// Learned temporal encodings available (the longest window).
    pub max_frames: usize,
}

impl Default for LifterConfig {
    /// MotionBERT's pretraining network: d 512, MLP ratio 2, 8 heads, depth 5, no dropout,
    /// representation 512, 243 frames.
    fn default() -> Self {
        Self {
            transformer: TransformerShape {
                d_model: 512,
                d_ff: 1024,
                heads: 8,
                layers: 5,
                dropout: 0.0,
                norm: NormPlacement::Post,
            },
            d_rep: 512,
            max_frames: 243,
        }
    }
}

impl LifterConfig {
    /// Checks sizes against the `frames`-frame window the lifter will read.
    pub fn validate(&self, frames: usize) -> Result<()> {
        self.transformer.validate("lifter.transformer", false)?;
        if self.d_rep == 0 {
            return Err(ModelError::Config("lifter.d_rep: expected > 0".into()));
        }
        if self.max_frames < frames {
            return Err(ModelError::Config(format!(
                "lifter.max_frames {}: shorter than the {frames}-frame window",
                self.max_frames
            )));
        }
        Ok(())
    }

    /// A freshly initialised lifter.
    pub fn init(&self, device: &Device) -> Lifter {
        let s = &self.transformer;
        let d = s.d_model;
        let linear = |i: usize, o: usize| {
            LinearConfig::new(i, o)
                .with_initializer(xavier())
                .init(device)
        };
        let encoding = |rows: usize| {
            Initializer::Normal {
                mean: 0.0,
                std: 0.02,
            }
            .init([rows, d], device)
        };
        Lifter {
            keypose_embedding: linear(3, d),
            trajectory_embedding: linear(3, d),
            spatial_encoding: encoding(JOINTS),
            temporal_encoding: encoding(self.max_frames),
            layers: (0..s.layers).map(|_| DualLayer::new(s, device)).collect(),
            norm: norm(d, device),
            representation: linear(d, self.d_rep),
            keypose_head: linear(self.d_rep, 3),
            trajectory_head: linear(self.d_rep, 3),
        }
    }
}

/// Attention over the joints of each frame: `x` `[B, N, J, d]` → `[B, N, J, d]`.
fn spatial(block: &Block, x: Tensor<4>) -> Tensor<4> {
    let [b, n, j, d] = x.dims();
    block
        .forward(x.reshape([b * n, j, d]), None, None)
        .reshape([b, n, j, d])
}

/// Attention over the frames of each joint, padding frames ignored: `x` `[B, N, J, d]`,
/// `pad` `[B·J, N]` → `[B, N, J, d]`.
fn temporal(block: &Block, x: Tensor<4>, pad: &Tensor<2, Bool>) -> Tensor<4> {
    let [b, n, j, d] = x.dims();
    let x = x.swap_dims(1, 2).reshape([b * j, n, d]);
    block
        .forward(x, Some(pad), None)
        .reshape([b, j, n, d])
        .swap_dims(1, 2)
}

/// One dual-stream layer: spatial→temporal and temporal→spatial, fused per token.
#[derive(Module, Debug)]
pub struct DualLayer {
    /// First block of the spatial-first stream (pre-norm, MotionBERT's: `x + Attn(LN x)`,
    /// then `x + MLP(LN x)`).
    pub st_spatial: Block,
    /// Second block of the spatial-first stream.
    pub st_temporal: Block,
    /// First block of the temporal-first stream.
    pub ts_temporal: Block,
    /// Second block of the temporal-first stream.
    pub ts_spatial: Block,
    /// `Linear(2d → 2)`, the fusion weights' logits (all zero at the start).
    pub fusion: Linear,
}

impl DualLayer {
    fn new(shape: &TransformerShape, device: &Device) -> Self {
        // zero weights and biases: the two streams weigh 1/2 each at the start (MotionBERT's
        // equal 0.5 biases give the same softmax)
        let fusion = LinearConfig::new(2 * shape.d_model, 2)
            .with_initializer(Initializer::Zeros)
            .init(device);
        let pre = TransformerShape {
            norm: NormPlacement::Pre,
            ..*shape
        };
        let block = || Block::new(&pre, false, device);
        Self {
            st_spatial: block(),
            st_temporal: block(),
            ts_temporal: block(),
            ts_spatial: block(),
            fusion,
        }
    }

    /// `x` `[B, N, J, d]`, `pad` `[B·J, N]` → `[B, N, J, d]`.
    fn forward(&self, x: Tensor<4>, pad: &Tensor<2, Bool>) -> Tensor<4> {
        let st = temporal(&self.st_temporal, spatial(&self.st_spatial, x.clone()), pad);
        let ts = spatial(&self.ts_spatial, temporal(&self.ts_temporal, x, pad));
        let alpha = softmax(
            self.fusion
                .forward(Tensor::cat(vec![st.clone(), ts.clone()], 3)),
            3,
        );
        st * alpha.clone().slice(s![.., .., .., 0..1]) + ts * alpha.slice(s![.., .., .., 1..2])
    }
}

/// The lifting network (see the module docs).
#[derive(Module, Debug)]
pub struct Lifter {
    /// `Linear(3 → d)` of the 2D keypose's `(x, y, 1)`.
    pub keypose_embedding: Linear,
    /// `Linear(3 → d)` of the 2D trajectory's `(x, y, 1)`.
    pub trajectory_embedding: Linear,
    /// Per-joint encoding, `[22, d]`.
    pub spatial_encoding: Param<Tensor<2>>,
    /// Per-frame encoding, `[max_frames, d]`.
    pub temporal_encoding: Param<Tensor<2>>,
    /// The dual-stream layers.
    pub layers: Vec<DualLayer>,
    /// Final norm.
    pub norm: LayerNorm,
    /// `Linear(d → d_rep)`, then tanh.
    pub representation: Linear,
    /// `Linear(d_rep → 3)`: the 3D keypose.
    pub keypose_head: Linear,
    /// `Linear(d_rep → 3)`: the 3D trajectory.
    pub trajectory_head: Linear,
}

/// What a lifter gives, in the normalised units of the 3D conditions.
#[derive(Debug, Clone)]
pub struct Lifted {
    /// The 3D keypose on every frame (read on the keypose frame), `[B, N, 22, 3]`.
    pub keypose: Tensor<4>,
    /// The 3D trajectory on every frame (read on the controlled entries), `[B, N, 22, 3]`.
    pub trajectory: Tensor<4>,
}

impl Lifter {
    /// The longest window the temporal encodings cover.
    pub fn max_frames(&self) -> usize {
        self.temporal_encoding.dims()[0]
    }

    /// Lifts 2D conditions `c` (`(x, y, 1)` channels, [`Conditions::planar`]) of windows
    /// whose real frames are 1 in `frame_mask` `[B, N]`, `N ≤ max_frames`.
    pub fn forward(&self, c: &Conditions, frame_mask: Tensor<2>) -> Lifted {
        let [b, n, j, _] = c.trajectory.dims();
        let d = self.spatial_encoding.dims()[1];
        let x = self.keypose_embedding.forward(c.keypose.clone())
            + self.trajectory_embedding.forward(c.trajectory.clone())
            + self.spatial_encoding.val().reshape([1, 1, j, d])
            + self
                .temporal_encoding
                .val()
                .slice(s![0..n, ..])
                .reshape([1, n, 1, d]);
        let pad = frame_mask
            .unsqueeze_dim::<3>(1)
            .expand([b, j, n])
            .reshape([b * j, n])
            .lower_equal_elem(0.0);
        let h = self
            .layers
            .iter()
            .fold(x, |h, layer| layer.forward(h, &pad));
        let r = self.representation.forward(self.norm.forward(h)).tanh();
        Lifted {
            keypose: self.keypose_head.forward(r.clone()),
            trajectory: self.trajectory_head.forward(r),
        }
    }
}

/// The weights of the lifting loss (`[lift_loss]`); 1 each in the paper's configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LiftLossConfig {
    /// 3D position error of the keypose.
    pub keypose_position: f64,
    /// 3D position error of the trajectory.
    pub trajectory_position: f64,
    /// Velocity error of the trajectory (consecutive controlled frames).
    pub trajectory_velocity: f64,
    /// 2D re-projection error of the keypose.
    pub keypose_projection: f64,
    /// 2D re-projection error of the trajectory.
    pub trajectory_projection: f64,
}

impl Default for LiftLossConfig {
    fn default() -> Self {
        Self {
            keypose_position: 1.0,
            trajectory_position: 1.0,
            trajectory_velocity: 1.0,
            keypose_projection: 1.0,
            trajectory_projection: 1.0,
        }
    }
}

impl LiftLossConfig {
    /// The weights in [`LiftTerms::NAMES`] order.
    pub fn weights(&self) -> [f64; 5] {
        [
            self.keypose_position,
            self.trajectory_position,
            self.trajectory_velocity,
            self.keypose_projection,
            self.trajectory_projection,
        ]
    }

    /// Every weight finite and ≥ 0.
    pub fn validate(&self) -> Result<()> {
        match self.weights().iter().all(|w| w.is_finite() && *w >= 0.0) {
            true => Ok(()),
            false => Err(ModelError::Config(
                "lift_loss: every weight must be finite and ≥ 0".into(),
            )),
        }
    }
}

/// The ground truth a lifted batch is scored against, metres.
#[derive(Debug, Clone)]
pub struct LiftTarget {
    /// Root-relative 3D keypose on its frame, `[B, N, 22, 3]`.
    pub keypose: Tensor<4>,
    /// `[B, N, 22]`.
    pub keypose_mask: Tensor<3>,
    /// 3D trajectory positions, `[B, N, 22, 3]`.
    pub trajectory: Tensor<4>,
    /// `[B, N, 22]`.
    pub trajectory_mask: Tensor<3>,
    /// Each case's camera as a `[B, 3, 2]` projection
    /// ([`crate::inference_guidance::camera_projection`]).
    pub projection: Tensor<3>,
}

/// The terms of the lifting loss, `[1]` each.
#[derive(Debug, Clone)]
pub struct LiftTerms {
    /// The weighted sum.
    pub total: Tensor<1>,
    /// The terms in [`LiftTerms::NAMES`] order.
    pub terms: [Tensor<1>; 5],
}

impl LiftTerms {
    /// Names of the terms (metrics columns).
    pub const NAMES: [&'static str; 5] = [
        "keypose_position",
        "trajectory_position",
        "trajectory_velocity",
        "keypose_projection",
        "trajectory_projection",
    ];

    /// The terms of `keypose` and `trajectory` (metres, `[B, N, 22, 3]`) against `target`.
    pub fn new(
        keypose: Tensor<4>,
        trajectory: Tensor<4>,
        target: &LiftTarget,
        weights: &LiftLossConfig,
    ) -> Self {
        let (km, tm) = (&target.keypose_mask, &target.trajectory_mask);
        let p = &target.projection;
        let terms = [
            masked_distance(keypose.clone(), target.keypose.clone(), km),
            masked_distance(trajectory.clone(), target.trajectory.clone(), tm),
            velocity_error(trajectory.clone(), target.trajectory.clone(), tm),
            masked_distance(project(keypose, p), project(target.keypose.clone(), p), km),
            masked_distance(
                project(trajectory, p),
                project(target.trajectory.clone(), p),
                tm,
            ),
        ];
        let total = terms
            .iter()
            .zip(weights.weights())
            .map(|(t, w)| t.clone().mul_scalar(w))
            .reduce(|a, b| a + b)
            .expect("five terms");
        Self { total, terms }
    }
}

/// The Euclidean distance of every entry: `pred`, `target` `[B, N, 22, C]` → `[B, N, 22]`.
fn distances(pred: Tensor<4>, target: Tensor<4>) -> Tensor<3> {
    let [b, n, j, _] = pred.dims();
    (pred - target)
        .powi_scalar(2)
        .sum_dim(3)
        .reshape([b, n, j])
        .add_scalar(1e-12)
        .sqrt()
}

/// Mean Euclidean distance over the masked entries: `pred`, `target` `[B, N, 22, C]`, `mask`
/// `[B, N, 22]` → `[1]` (MPJPE on the keypose, Avg.Err on a trajectory).
pub fn masked_distance(pred: Tensor<4>, target: Tensor<4>, mask: &Tensor<3>) -> Tensor<1> {
    (distances(pred, target) * mask.clone()).sum() / mask.clone().sum().clamp_min(1.0)
}

/// [`masked_distance`] per case → `[B]` (0 for a case without masked entries).
pub fn case_distance(pred: Tensor<4>, target: Tensor<4>, mask: &Tensor<3>) -> Tensor<1> {
    let b = pred.dims()[0];
    let per_case = |t: Tensor<3>| t.sum_dim(2).sum_dim(1).reshape([b]);
    per_case(distances(pred, target) * mask.clone()) / per_case(mask.clone()).clamp_min(1.0)
}

/// [`masked_distance`] of the frame-to-frame displacements, on pairs of consecutive frames
/// both in `mask`; `[1]`.
pub fn velocity_error(pred: Tensor<4>, target: Tensor<4>, mask: &Tensor<3>) -> Tensor<1> {
    let n = pred.dims()[1];
    if n < 2 {
        return Tensor::zeros([1], &pred.device());
    }
    let delta = |x: Tensor<4>| x.clone().slice(s![.., 1..n]) - x.slice(s![.., 0..n - 1]);
    let both = mask.clone().slice(s![.., 1..n]) * mask.clone().slice(s![.., 0..n - 1]);
    masked_distance(delta(pred), delta(target), &both)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small() -> LifterConfig {
        LifterConfig {
            transformer: TransformerShape {
                d_model: 16,
                d_ff: 32,
                heads: 2,
                layers: 2,
                dropout: 0.0,
                norm: NormPlacement::Post,
            },
            d_rep: 16,
            max_frames: 8,
        }
    }

    #[test]
    fn shapes_and_padding() {
        let dev = Device::default();
        let lifter = small().init(&dev);
        let (b, n) = (2, 6);
        let values =
            Tensor::<4>::random([b, n, JOINTS, 2], burn::tensor::Distribution::Default, &dev);
        let mask = Tensor::<3>::ones([b, n, JOINTS], &dev);
        let c = Conditions::planar(values.clone(), mask.clone(), values, mask);
        let frames = Tensor::<2>::ones([b, n], &dev);
        let out = lifter.forward(&c, frames.clone());
        assert_eq!(out.keypose.dims(), [b, n, JOINTS, 3]);
        assert_eq!(out.trajectory.dims(), [b, n, JOINTS, 3]);
        // a padding frame's values do not reach the real frames
        let mut changed = c.clone();
        let last = s![.., n - 1..n];
        changed.trajectory = changed
            .trajectory
            .slice_assign(last, Tensor::ones([b, 1, JOINTS, 3], &dev).mul_scalar(9.0));
        let padded = frames.slice_assign(s![.., n - 1..n], Tensor::zeros([b, 1], &dev));
        let a = lifter
            .forward(&c, padded.clone())
            .trajectory
            .slice(s![.., 0..n - 1]);
        let z = lifter
            .forward(&changed, padded)
            .trajectory
            .slice(s![.., 0..n - 1]);
        let diff = (a - z).abs().max().into_scalar::<f32>();
        assert!(diff < 1e-5, "padding leaked into real frames: {diff}");
    }

    #[test]
    fn distances_and_validation() {
        let dev = Device::default();
        let zeros = Tensor::<4>::zeros([1, 3, JOINTS, 3], &dev);
        // every joint 3-4-0 away: distance 5; one masked entry
        let moved =
            zeros.clone() + Tensor::<1>::from_floats([3.0, 4.0, 0.0], &dev).reshape([1, 1, 1, 3]);
        let mut m = vec![0.0f32; 3 * JOINTS];
        m[0] = 1.0;
        let mask = Tensor::<3>::from_data(TensorData::new(m, [1, 3, JOINTS]), &dev);
        let d = masked_distance(moved.clone(), zeros.clone(), &mask).into_scalar::<f32>();
        assert!((d - 5.0).abs() < 1e-5);
        // a constant offset has no velocity error
        let all = Tensor::<3>::ones([1, 3, JOINTS], &dev);
        assert!(velocity_error(moved, zeros, &all).into_scalar::<f32>() < 1e-5);
        assert!(
            small()
                .validate(9)
                .unwrap_err()
                .to_string()
                .contains("lifter.max_frames")
        );
        let bad = LiftLossConfig {
            trajectory_velocity: -1.0,
            ..LiftLossConfig::default()
        };
        assert!(
            bad.validate()
                .unwrap_err()
                .to_string()
                .contains("lift_loss")
        );
    }
}
