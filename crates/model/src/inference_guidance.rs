//! Inference guidance on the 2D trajectory (the paper's Sec. 6 and the supplementary's "The
//! details of Inference Guidance"): at a denoising step the noise prediction ε is moved so that
//! the motion its clean estimate decodes to, projected through the case's camera, follows the
//! sketched 2D trajectory.
//!
//! With `z_t` held, `x̂₀(ε) = (z_t − √(1 − ᾱ_t) ε) / √ᾱ_t`, and per case
//! `G = Σ m ‖P(R(D(x̂₀)), v) − T_2D‖² / Σ m` over the controlled (frame, joint) entries, where
//! `D` is the frozen VAE decoder (then de-normalisation), `R` is `recover_from_ric` and `P` the
//! orthographic projection of the storyboard camera `v`. The batch objective is `Σ_b G_b`, so
//! that each case's gradient is its own `G`'s.
//!
//! - **first order** (the form OmniControl and GMD use): `K` steps `ε ← ε − τ₁ ∇_ε G`;
//! - **second order** (the paper): `K` L-BFGS iterations on ε, Burn's port of
//!   `torch.optim.LBFGS` (strong-Wolfe line search, history `h`) with initial step `τ₂`, i.e.
//!   `ε ← ε − τ₂ H⁻¹ ∇_ε G`, one fresh optimiser per denoising step: one per case, each with
//!   its own curvature pairs and line search (the paper's `H⁻¹` of one motion's `G`), or one
//!   over the whole batch's ε (the official code; [`LbfgsScope`]).
//!
//! The paper writes `∇_{z_t} G`; with ε as the variable only `∇_ε G` descends (see
//! `docs/paper-vs-code.md`), and the official code optimises ε with L-BFGS, as here.

use burn::module::{Module, Param};
use burn::optim::{GradientsParams, LBFGSConfig, LineSearchFn};
use burn::prelude::*;
use motion::camera::OrthoCamera;
use serde::{Deserialize, Serialize};

use crate::diffusion::{LatentMap, NoiseSchedule};
use crate::error::{ModelError, Result};
use crate::losses::FeatureNorm;
use crate::sampling::{Direction, StepHook, StepInfo};
use crate::vae::MotionVae;

/// Which optimiser moves ε.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum GuidanceOrder {
    /// No inference guidance.
    None,
    /// Plain gradient steps.
    First,
    /// L-BFGS (the paper).
    #[default]
    Second,
}

impl GuidanceOrder {
    /// The name in configs and file names.
    pub fn name(self) -> &'static str {
        match self {
            GuidanceOrder::None => "none",
            GuidanceOrder::First => "first",
            GuidanceOrder::Second => "second",
        }
    }
}

/// How the trajectory error is averaged.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum TrajectoryObjective {
    /// The paper's `G`: per case, the squared 2D distance summed over x and y and averaged
    /// over the controlled (frame, joint) entries; summed over the cases.
    #[default]
    MaskedMean,
    /// The official code's: the mean over every entry of the batch, `B·N·22·2`, of the masked
    /// squared difference (controlled or not), one objective for the whole batch.
    AllEntries,
}

/// What one L-BFGS optimiser moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum LbfgsScope {
    /// One optimiser per case: `H⁻¹` and the line search's step are that motion's own.
    #[default]
    Case,
    /// One optimiser over the batch's ε `[B, k, d]` (the official code): every case shares
    /// the line search's step and the curvature pairs of `Σ_b G_b`.
    Batch,
}

impl LbfgsScope {
    /// The name in configs and file names.
    pub fn name(self) -> &'static str {
        match self {
            LbfgsScope::Case => "case",
            LbfgsScope::Batch => "batch",
        }
    }
}

/// Which timestep's `ᾱ` forms x̂₀ and how often the optimiser runs (`guidance.timing`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum GuidanceTiming {
    /// The paper: x̂₀ at the step's own timestep `t`, `K` iterations per step.
    #[default]
    Step,
    /// The official code: x̂₀ with `ᾱ` of `t − 1`, and L-BFGS's `step()` called once while
    /// `t − 1 > 500` and twice at or below it, on the same optimiser (its history carried over).
    Official,
}

impl GuidanceTiming {
    /// The official code's threshold on `t − 1` for the second optimiser call.
    pub const OFFICIAL_SECOND_CALL: usize = 500;

    /// The timestep whose `ᾱ` forms x̂₀ at a step of timestep `t`, and how many optimiser calls
    /// the step makes.
    pub fn at(self, t: usize) -> (usize, usize) {
        match self {
            GuidanceTiming::Step => (t, 1),
            GuidanceTiming::Official => {
                let origin = t.saturating_sub(1);
                (
                    origin,
                    1 + usize::from(origin <= Self::OFFICIAL_SECOND_CALL),
                )
            }
        }
    }
}

/// The `[guidance]` section: inference guidance of generation from 2D input.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InferenceGuidanceConfig {
    /// `none`, `first` or `second` (the paper's L-BFGS).
    pub order: GuidanceOrder,
    /// `K`: iterations per denoising step (4 in the paper).
    pub iterations: usize,
    /// `τ₂`: the initial L-BFGS step (its `lr`) of second order.
    pub strength: f64,
    /// `τ₁`: the gradient step of first order.
    pub first_order_strength: f64,
    /// L-BFGS history size (10 in the official code).
    pub history: usize,
    /// Strong-Wolfe line search in L-BFGS (else fixed steps of `τ`).
    pub line_search: bool,
    /// Most objective evaluations per denoising step in L-BFGS (default `⌊5K/4⌋`, PyTorch's).
    pub evaluations: Option<usize>,
    /// Guide only at timesteps `[lo, hi]` (inclusive); every denoising step when absent.
    pub timesteps: Option<[usize; 2]>,
    /// How the error is averaged.
    pub objective: TrajectoryObjective,
    /// What one L-BFGS optimiser moves: one case's ε or the batch's.
    pub scope: LbfgsScope,
    /// Which `ᾱ` forms x̂₀ and how many L-BFGS calls a step makes.
    pub timing: GuidanceTiming,
}

impl Default for InferenceGuidanceConfig {
    fn default() -> Self {
        Self {
            order: GuidanceOrder::Second,
            iterations: 4,
            strength: 1.0,
            first_order_strength: 1.0,
            history: 10,
            line_search: true,
            evaluations: None,
            timesteps: None,
            objective: TrajectoryObjective::MaskedMean,
            scope: LbfgsScope::Case,
            timing: GuidanceTiming::Step,
        }
    }
}

impl InferenceGuidanceConfig {
    /// Checks ranges; the message names the field and what was expected.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(ModelError::Config(m));
        if self.order == GuidanceOrder::None {
            return Ok(());
        }
        let order = self.order.name();
        if self.iterations == 0 {
            return bad(format!(
                "guidance.iterations 0 with {order}-order guidance: expected K ≥ 1 (or order \"none\")"
            ));
        }
        for (field, tau) in [
            ("strength", self.strength),
            ("first_order_strength", self.first_order_strength),
        ] {
            if !(tau.is_finite() && tau > 0.0) {
                return bad(format!("guidance.{field} {tau}: expected a finite τ > 0"));
            }
        }
        if self.order == GuidanceOrder::Second && self.history == 0 {
            return bad("guidance.history 0: L-BFGS needs a history of at least 1".into());
        }
        if self.evaluations == Some(0) {
            return bad("guidance.evaluations 0: expected at least 1".into());
        }
        if let Some([lo, hi]) = self.timesteps
            && lo > hi
        {
            return bad(format!("guidance.timesteps [{lo}, {hi}]: expected lo ≤ hi"));
        }
        Ok(())
    }

    /// The step `τ` of the configured order.
    pub fn tau(&self) -> f64 {
        match self.order {
            GuidanceOrder::First => self.first_order_strength,
            _ => self.strength,
        }
    }

    /// The same settings with `τ` of the configured order set to `tau`.
    pub fn with_tau(&self, tau: f64) -> Self {
        let mut c = self.clone();
        match c.order {
            GuidanceOrder::First => c.first_order_strength = tau,
            _ => c.strength = tau,
        }
        c
    }

    /// Whether a step of a sampling run is guided.
    pub fn applies(&self, step: StepInfo) -> bool {
        self.order != GuidanceOrder::None
            && step.direction == Direction::Denoise
            && self
                .timesteps
                .is_none_or(|[lo, hi]| (lo..=hi).contains(&step.t))
    }

    /// The L-BFGS optimiser of one denoising step.
    fn lbfgs(&self) -> LBFGSConfig {
        let search = match self.line_search {
            true => LineSearchFn::StrongWolfe,
            false => LineSearchFn::None,
        };
        LBFGSConfig::new()
            .with_max_iter(self.iterations)
            .with_history_size(self.history)
            .with_line_search_fn(search)
            .with_max_eval(self.evaluations)
    }
}

/// The picture-plane map of each case's camera: `s · Rᵀ` restricted to x and y, `[B, 3, 2]`,
/// so that `p · M` is [`OrthoCamera::project`] of a row vector `p`.
pub fn camera_projection(cameras: &[OrthoCamera], device: &Device) -> Tensor<3> {
    let values: Vec<f32> = cameras
        .iter()
        .flat_map(|c| {
            let r = c.rotation();
            (0..3).flat_map(move |k| [c.scale * r[0][k], c.scale * r[1][k]])
        })
        .collect();
    Tensor::from_data(TensorData::new(values, [cameras.len(), 3, 2]), device)
}

/// Projects joints `[B, N, 22, 3]` through `projection` `[B, 3, C]` → `[B, N, 22, C]`.
pub fn project(joints: Tensor<4>, projection: &Tensor<3>) -> Tensor<4> {
    let [b, n, j, _] = joints.dims();
    let c = projection.dims()[2];
    joints
        .reshape([b, n * j, 3])
        .matmul(projection.clone())
        .reshape([b, n, j, c])
}

/// What guidance pulls the motions towards: the sketched 2D trajectory of each case, or
/// (blending's `G_m`) global joint positions themselves.
#[derive(Debug, Clone)]
pub struct TrajectoryTarget {
    /// `T_2D` in picture-plane metres (through the camera, scale included), `[B, N, 22, 2]`;
    /// or global positions in metres, `[B, N, 22, 3]`.
    pub points: Tensor<4>,
    /// 1 on the controlled (frame, joint) entries, `[B, N, 22]`.
    pub mask: Tensor<3>,
    /// [`camera_projection`] of each case, `[B, 3, 2]`, or the identity `[B, 3, 3]`.
    pub projection: Tensor<3>,
}

impl TrajectoryTarget {
    /// The target of `points` `[B, N, 22, 2]` and `mask` `[B, N, 22]` seen by `cameras` (one
    /// per case). A missing camera, or one with non-finite angles or a scale ≤ 0, is an error
    /// naming the case.
    pub fn new(points: Tensor<4>, mask: Tensor<3>, cameras: &[OrthoCamera]) -> Result<Self> {
        let b = points.dims()[0];
        if cameras.len() != b {
            return Err(ModelError::Config(format!(
                "trajectory guidance: {} cameras for {b} cases (case {} has none); every 2D case needs its camera",
                cameras.len(),
                cameras.len().min(b)
            )));
        }
        for (i, c) in cameras.iter().enumerate() {
            let finite = [c.pitch, c.yaw, c.roll, c.scale]
                .iter()
                .all(|v| v.is_finite());
            if !finite || c.scale <= 0.0 {
                return Err(ModelError::Config(format!(
                    "trajectory guidance: case {i}'s camera {c:?}: expected finite angles and a scale > 0"
                )));
            }
        }
        let projection = camera_projection(cameras, &points.device());
        Ok(Self {
            points,
            mask,
            projection,
        })
    }

    /// The target of global joint positions `points` `[B, N, 22, 3]` (metres) on `mask`
    /// `[B, N, 22]`: `G = Σ m ‖R(D(x̂₀)) − points‖² / Σ m` per case, blending's `G_m`.
    pub fn global(points: Tensor<4>, mask: Tensor<3>) -> Self {
        let b = points.dims()[0];
        let eye = Tensor::<2>::eye(3, &points.device()).unsqueeze::<3>();
        Self {
            projection: eye.repeat_dim(0, b),
            points,
            mask,
        }
    }

    /// The target of case `i` alone (batch dimension 1).
    pub fn case(&self, i: usize) -> Self {
        Self {
            points: self.points.clone().slice(s![i..i + 1]),
            mask: self.mask.clone().slice(s![i..i + 1]),
            projection: self.projection.clone().slice(s![i..i + 1]),
        }
    }

    /// The objective of joints `[B, N, 22, 3]`: `Σ_b G_b` or the code's mean; `[1]`.
    pub fn objective(&self, joints: Tensor<4>, objective: TrajectoryObjective) -> Tensor<1> {
        let device = joints.device();
        let on = |t: &Tensor<4>| t.clone().to_device(&device);
        let mask = self.mask.clone().to_device(&device);
        let projected = project(joints, &self.projection.clone().to_device(&device));
        let m = mask.clone().unsqueeze_dim::<4>(3);
        let squared = ((projected - on(&self.points)) * m).powi_scalar(2);
        match objective {
            TrajectoryObjective::AllEntries => squared.mean(),
            TrajectoryObjective::MaskedMean => {
                let [b, ..] = squared.dims();
                let per_case = squared
                    .reshape([b as i32, -1])
                    .sum_dim(1)
                    .squeeze_dim::<1>(1);
                let count = mask.reshape([b as i32, -1]).sum_dim(1).squeeze_dim::<1>(1);
                (per_case / count.clamp_min(1.0)).sum()
            }
        }
    }
}

/// The frozen decoder from a diffusion latent `z₀` `[B, k, d]` to global joints
/// `[B, T, 22, 3]` over `frame_mask` `[B, T]`: VAE decode, de-normalise, `recover_from_ric`.
#[derive(Debug, Clone)]
pub struct LatentDecoder {
    /// The VAE, in evaluation mode (no dropout).
    pub vae: MotionVae,
    /// The diffusion latent's map onto the VAE's.
    pub latents: LatentMap,
    /// The feature statistics.
    pub norm: FeatureNorm,
    /// Frames to decode, `[B, T]`.
    pub frame_mask: Tensor<2>,
}

impl LatentDecoder {
    /// Joints `[B, T, 22, 3]` of `z0` `[B, k, d]` (differentiable in `z0`).
    pub fn joints(&self, z0: Tensor<3>) -> Tensor<4> {
        let device = z0.device();
        let mask = self.frame_mask.clone().to_device(&device);
        let features = self.vae.decode(self.latents.to_vae(z0), mask);
        self.norm.joints(features)
    }

    /// The decoder of case `i` alone (frame mask `[1, T]`).
    pub fn case(&self, i: usize) -> Self {
        Self {
            frame_mask: self.frame_mask.clone().slice(s![i..i + 1]),
            ..self.clone()
        }
    }
}

/// What guidance did at one denoising step.
#[derive(Debug, Clone, PartialEq)]
pub struct GuidanceStep {
    /// The timestep.
    pub t: usize,
    /// The objective at every evaluation, in order (the first is the unguided ε's).
    pub losses: Vec<f64>,
}

/// The noise as the one parameter L-BFGS moves.
#[derive(Module, Debug)]
struct Noise {
    eps: Param<Tensor<3>>,
}

/// Inference guidance as a [`StepHook`]: corrects ε at every guided denoising step and keeps
/// a trace of the objective.
pub struct InferenceGuidance<'a> {
    config: &'a InferenceGuidanceConfig,
    schedule: &'a NoiseSchedule,
    decoder: &'a LatentDecoder,
    target: &'a TrajectoryTarget,
    /// One entry per guided step.
    pub trace: Vec<GuidanceStep>,
}

impl<'a> InferenceGuidance<'a> {
    /// Guidance under `config` (validated here) for the sampler of `schedule`, decoding with
    /// `decoder` towards `target`.
    pub fn new(
        config: &'a InferenceGuidanceConfig,
        schedule: &'a NoiseSchedule,
        decoder: &'a LatentDecoder,
        target: &'a TrajectoryTarget,
    ) -> Result<Self> {
        config.validate()?;
        Ok(Self {
            config,
            schedule,
            decoder,
            target,
            trace: Vec::new(),
        })
    }

    /// The objective of ε `[B, k, d]` (autodiff) at `z_t` (autodiff) and timestep `t`, the
    /// motions decoded by `decoder` and scored against `target` (both of the same `B` cases).
    fn objective(
        &self,
        (decoder, target): (&LatentDecoder, &TrajectoryTarget),
        z_t: &Tensor<3>,
        eps: Tensor<3>,
        t: usize,
    ) -> Tensor<1> {
        let b = z_t.dims()[0];
        let x0 = self
            .schedule
            .predicted_origin(z_t.clone(), eps, &vec![t; b]);
        target.objective(decoder.joints(x0), self.config.objective)
    }

    /// The objective and its gradient in ε (`[B, k, d]`) at `z_t` and `eps` (both `[B, k, d]`)
    /// for the denoising step of timestep `t`, x̂₀ taken at [`GuidanceTiming::at`]'s timestep:
    /// what the optimiser of that step starts from.
    pub fn objective_and_gradient(
        &self,
        z_t: &Tensor<3>,
        eps: Tensor<3>,
        t: usize,
    ) -> (f64, Tensor<3>) {
        let origin = self.config.timing.at(t).0;
        let e = eps.autodiff().require_grad();
        let z = z_t.clone().autodiff();
        let loss = self.objective((self.decoder, self.target), &z, e.clone(), origin);
        let value = loss.clone().into_scalar::<f64>();
        let grad = e.grad(&loss.backward()).expect("ε requires its gradient");
        (value, grad)
    }

    /// `K` gradient steps on ε (x̂₀ at [`GuidanceTiming::at`]'s timestep).
    fn first_order(&self, z_t: &Tensor<3>, eps: Tensor<3>, t: usize) -> (Tensor<3>, Vec<f64>) {
        let mut eps = eps;
        let mut losses = Vec::with_capacity(self.config.iterations);
        for _ in 0..self.config.iterations {
            let (value, grad) = self.objective_and_gradient(z_t, eps.clone(), t);
            losses.push(value);
            eps = eps - grad.mul_scalar(self.config.first_order_strength);
        }
        (eps, losses)
    }

    /// `K` L-BFGS iterations on ε, per [`LbfgsScope`]. With one optimiser per case the
    /// trace's `n`-th loss is the sum over the cases of their `n`-th evaluation (a case
    /// that stopped earlier counts with its last).
    fn second_order(&self, z_t: &Tensor<3>, eps: Tensor<3>, t: usize) -> (Tensor<3>, Vec<f64>) {
        if self.config.scope == LbfgsScope::Batch {
            return self.lbfgs((self.decoder, self.target), z_t, eps, t);
        }
        let b = eps.dims()[0];
        let (parts, traces): (Vec<_>, Vec<_>) = (0..b)
            .map(|i| {
                let (decoder, target) = (self.decoder.case(i), self.target.case(i));
                let z = z_t.clone().slice(s![i..i + 1]);
                self.lbfgs((&decoder, &target), &z, eps.clone().slice(s![i..i + 1]), t)
            })
            .unzip();
        let evaluations = traces.iter().map(Vec::len).max().unwrap_or(0);
        let losses = (0..evaluations)
            .map(|n| traces.iter().map(|c| c[n.min(c.len() - 1)]).sum())
            .collect();
        (Tensor::cat(parts, 0), losses)
    }

    /// One L-BFGS optimiser over ε `[B, k, d]` of the cases of `decoder` and `target`, at the
    /// step of timestep `t` ([`GuidanceTiming::at`]: x̂₀'s timestep and the optimiser calls).
    fn lbfgs(
        &self,
        part: (&LatentDecoder, &TrajectoryTarget),
        z_t: &Tensor<3>,
        eps: Tensor<3>,
        t: usize,
    ) -> (Tensor<3>, Vec<f64>) {
        let (origin, calls) = self.config.timing.at(t);
        let mut losses = Vec::new();
        let mut noise = Noise {
            eps: Param::from_tensor(eps.autodiff()),
        };
        let mut optimiser = self.config.lbfgs().init();
        for _ in 0..calls {
            (noise, _) = optimiser.step(self.config.strength, noise, |m: Noise| {
                let loss = self.objective(part, z_t, m.eps.val(), origin);
                let value = loss.clone().into_scalar::<f64>();
                losses.push(value);
                (value, GradientsParams::from_grads(loss.backward(), &m))
            });
        }
        (noise.eps.val().inner(), losses)
    }
}

impl StepHook for InferenceGuidance<'_> {
    fn correct(&mut self, step: StepInfo, z_t: &Tensor<3>, eps: Tensor<3>) -> Tensor<3> {
        if !self.config.applies(step) {
            return eps;
        }
        let z = z_t.clone().autodiff();
        let (eps, losses) = match self.config.order {
            GuidanceOrder::First => self.first_order(&z, eps, step.t),
            GuidanceOrder::Second => self.second_order(&z, eps, step.t),
            GuidanceOrder::None => return eps,
        };
        self.trace.push(GuidanceStep { t: step.t, losses });
        eps
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_projection_matches_the_camera() {
        let device = Device::flex();
        let cams = [
            OrthoCamera::from_degrees(20.0, 30.0, 1.0),
            OrthoCamera::from_degrees(-10.0, 75.0, 1.7),
        ];
        let points: Vec<[f32; 3]> = (0..22)
            .map(|j| [0.1 * j as f32 - 1.0, 0.05 * j as f32, 0.3 - 0.02 * j as f32])
            .collect();
        let flat: Vec<f32> = points.iter().chain(&points).flatten().copied().collect();
        let joints = Tensor::<4>::from_data(TensorData::new(flat, [2, 1, 22, 3]), &device);
        let got: Vec<f32> = project(joints, &camera_projection(&cams, &device))
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        for (b, cam) in cams.iter().enumerate() {
            for (j, p) in points.iter().enumerate() {
                let want = cam.project(*p);
                for c in 0..2 {
                    let g = got[(b * 22 + j) * 2 + c];
                    assert!(
                        (g - want[c]).abs() < 1e-6,
                        "case {b} joint {j}: {g} vs {want:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn the_official_timing_reads_t_minus_one_and_calls_twice_at_or_below_500() {
        assert_eq!(GuidanceTiming::Step.at(999), (999, 1));
        assert_eq!(GuidanceTiming::Step.at(499), (499, 1));
        assert_eq!(GuidanceTiming::Official.at(999), (998, 1));
        assert_eq!(GuidanceTiming::Official.at(502), (501, 1));
        assert_eq!(GuidanceTiming::Official.at(501), (500, 2));
        assert_eq!(GuidanceTiming::Official.at(499), (498, 2));
        assert_eq!(GuidanceTiming::Official.at(0), (0, 2));
    }

    #[test]
    fn bad_settings_and_missing_cameras_are_named() {
        let err = |c: InferenceGuidanceConfig| c.validate().unwrap_err().to_string();
        let k0 = InferenceGuidanceConfig {
            iterations: 0,
            ..Default::default()
        };
        assert!(err(k0).contains("guidance.iterations 0"));
        for tau in [0.0, -1.0, f64::NAN] {
            let c = InferenceGuidanceConfig {
                strength: tau,
                ..Default::default()
            };
            assert!(err(c).contains("guidance.strength"));
            let c = InferenceGuidanceConfig {
                order: GuidanceOrder::First,
                first_order_strength: tau,
                ..Default::default()
            };
            assert!(err(c).contains("guidance.first_order_strength"));
        }
        let off = InferenceGuidanceConfig {
            order: GuidanceOrder::None,
            iterations: 0,
            ..Default::default()
        };
        assert!(off.validate().is_ok());
        let device = Device::flex();
        let points = Tensor::<4>::zeros([2, 3, 22, 2], &device);
        let mask = Tensor::<3>::ones([2, 3, 22], &device);
        let one = [OrthoCamera::FRONT];
        let e = TrajectoryTarget::new(points.clone(), mask.clone(), &one).unwrap_err();
        assert!(e.to_string().contains("case 1 has none"), "{e}");
        let flat = [OrthoCamera::FRONT, OrthoCamera::from_degrees(0.0, 0.0, 0.0)];
        let e = TrajectoryTarget::new(points, mask, &flat).unwrap_err();
        assert!(e.to_string().contains("case 1's camera"), "{e}");
    }

    #[test]
    fn the_masked_mean_is_per_case_and_the_code_form_over_every_entry() {
        let device = Device::flex();
        // case 0: one controlled entry 0.3 m off in x; case 1: two entries 0.1 m off in y
        let mut joints = vec![0.0f32; 2 * 2 * 22 * 3];
        joints[0] = 0.3;
        joints[(2 * 22 + 5) * 3 + 1] = 0.1;
        joints[(3 * 22 + 5) * 3 + 1] = 0.1;
        let joints = Tensor::<4>::from_data(TensorData::new(joints, [2, 2, 22, 3]), &device);
        let mut mask = vec![0.0f32; 2 * 2 * 22];
        mask[0] = 1.0;
        mask[22 + 3] = 1.0; // controlled, exact
        mask[2 * 22 + 5] = 1.0;
        mask[3 * 22 + 5] = 1.0;
        let mask = Tensor::<3>::from_data(TensorData::new(mask, [2, 2, 22]), &device);
        let target = TrajectoryTarget::new(
            Tensor::zeros([2, 2, 22, 2], &device),
            mask,
            &[OrthoCamera::FRONT; 2],
        )
        .unwrap();
        let g = |o| target.objective(joints.clone(), o).into_scalar::<f32>();
        let want = 0.09 / 2.0 + 0.01;
        assert!((g(TrajectoryObjective::MaskedMean) - want).abs() < 1e-6);
        let all = (0.09 + 0.02) / (2.0 * 2.0 * 22.0 * 2.0);
        assert!((g(TrajectoryObjective::AllEntries) - all).abs() < 1e-8);
        // the global form compares all three coordinates: a 0.2 m offset in z now counts
        let mut moved: Vec<f32> = joints.clone().into_data().try_to_vec().unwrap();
        moved[2] = 0.2;
        let moved = Tensor::<4>::from_data(TensorData::new(moved, [2, 2, 22, 3]), &device);
        let global =
            TrajectoryTarget::global(Tensor::zeros([2, 2, 22, 3], &device), target.mask.clone());
        let g = global
            .objective(moved, TrajectoryObjective::MaskedMean)
            .into_scalar::<f32>();
        assert!((g - ((0.09 + 0.04) / 2.0 + 0.01)).abs() < 1e-6, "{g}");
    }
}
