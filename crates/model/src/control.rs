//! The multi-conditional generator of the paper's Sec. 4: a trajectory ControlNet `F_tr` and a
//! trajectory-aware keypose adapter `F_k` on top of the frozen MLD denoiser, with the variants
//! of Table 2.
//!
//! Full method: `r = F_tr(z_t + E_tr(T), t, a)`, `r' = F_k(z_t, t, a + P(E_k(K)), r)`,
//! `ε = ε_θ(z_t, t, a; Z(r'))`: only the adapter's zero-initialised residuals reach the frozen
//! denoiser. `P` (ReLU → Linear(d → D_text)) maps the keypose token to the text width.

use burn::module::{ModuleMapper, Param};
use burn::nn::activation::Relu;
use burn::nn::{Initializer, Linear, LinearConfig};
use burn::prelude::*;
use serde::{Deserialize, Serialize};

use crate::denoiser::{Denoiser, Time};
use crate::encoders::{ConditionEncoder, ConditionEncoderConfig};
use crate::init::xavier;
use crate::kernels;

/// Which generator of the paper's Table 2 (and Table A1) is built (`--variant`, with the
/// config's spelling).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
#[value(rename_all = "snake_case")]
pub enum ControlVariant {
    /// Trajectory ControlNet + trajectory-aware keypose adapter on the action embedding.
    #[default]
    Full,
    /// One ControlNet whose hint holds the keypose and the trajectories in one matrix.
    #[serde(rename = "single_controlnet")]
    #[value(name = "single_controlnet")]
    SingleControlNet,
    /// A trajectory ControlNet and a parallel keypose ControlNet; residuals summed.
    #[serde(rename = "double_controlnet")]
    #[value(name = "double_controlnet")]
    DoubleControlNet,
    /// The adapter takes the keypose on the latent (`z'_t = z_t + E_k(K)`) instead of `a'`.
    GlobalKeypose,
}

/// What the condition encoders read (`control.conditions`, `--conditions`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, clap::ValueEnum)]
pub enum ConditionSource {
    /// Normalised 3D positions `(x, y, z)`: the paper's generator.
    #[default]
    #[serde(rename = "3d")]
    #[value(name = "3d")]
    ThreeD,
    /// Normalised projections `(x, y, 1)`: the Direct 2D-to-Motion baseline, and the mapper's
    /// input.
    #[serde(rename = "2d")]
    #[value(name = "2d")]
    TwoD,
}

impl ConditionSource {
    /// `"3d"` or `"2d"`.
    pub fn name(self) -> &'static str {
        match self {
            ConditionSource::ThreeD => "3d",
            ConditionSource::TwoD => "2d",
        }
    }
}

/// How the full method's keypose term reaches the action embedding.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum TextUpdate {
    /// The paper: the adapter reads `a' = a + P(E_k(K))`; the ControlNet and the frozen
    /// denoiser read `a`.
    #[default]
    Clean,
    /// The official code's in-place `+=`: the frozen denoiser reads `a'` too, and during
    /// sampling the term accumulates across steps (step `s` gives the ControlNet
    /// `a + s·P(E_k(K))` and the adapter and denoiser `a + (s+1)·P(E_k(K))`).
    InPlace,
}

/// The constant third channel of the 2D conditions `(x, y, c)` (`control.planar_channel`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum PlanarChannel {
    /// `c = 1`, as the 2D encoders were trained.
    #[default]
    One,
    /// `c = (1 − μ_z)/σ_z` of each joint, as the official demo normalises all three channels
    /// with `Mean_raw`/`Std_raw` at inference (a train/test mismatch of the release).
    Normalised,
}

/// Which residuals `control_scale` multiplies (`control.scale_at`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ScaleAt {
    /// The residuals that enter the frozen denoiser (the adapter's, in the full method).
    #[default]
    Denoiser,
    /// The trajectory ControlNet's, before the adapter reads them (the official code); what
    /// the adapter emits enters unscaled.
    ControlNet,
}

/// Where the Double ControlNet's keypose branch reads `E_k(K)` (`control.double_keypose`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum DoubleKeypose {
    /// The paper: "the keypose feature is still combined with the action word", the branch
    /// reading `a' = a + P(E_k(K))` on the plain latent `z_t`.
    #[default]
    ActionWord,
    /// On the latent, `z_t + Z(E_k(K))`, as the trajectory ControlNet reads its condition.
    Latent,
}

impl ControlVariant {
    /// Whether the second branch reads the ControlNet's residuals (full method, global
    /// keypose), so that the trajectory reaches the denoiser through both branches.
    pub fn chains_controlnet(self) -> bool {
        matches!(self, ControlVariant::Full | ControlVariant::GlobalKeypose)
    }
}

/// The `[control]` config section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControlConfig {
    /// The generator variant.
    pub variant: ControlVariant,
    /// What the encoders read: 3D conditions (the paper), or 2D ones (Direct 2D-to-Motion).
    pub conditions: ConditionSource,
    /// `E_tr`.
    pub trajectory_encoder: ConditionEncoderConfig,
    /// `E_k`.
    pub keypose_encoder: ConditionEncoderConfig,
    /// Scale of the residuals entering the denoiser (or of the ControlNet's, per `scale_at`).
    pub control_scale: f64,
    /// Which residuals `control_scale` multiplies.
    pub scale_at: ScaleAt,
    /// The third channel of 2D conditions at sampling time.
    pub planar_channel: PlanarChannel,
    /// Clean (paper) or in-place (official) keypose text update.
    pub text_update: TextUpdate,
    /// Training schedule: for this many first steps the trajectory ControlNet trains alone,
    /// its residuals going to the frozen denoiser directly (variants whose second branch reads
    /// them: full and global keypose), before the whole generator trains. 0: everything from
    /// the start, as the paper describes it.
    pub controlnet_first_steps: usize,
    /// Sampling: the classifier-free guidance scale `w_c` of the conditions, apart from the
    /// text's `w` (`ε(∅) + w (ε(a) − ε(∅)) + w_c (ε(a, c) − ε(a))`); absent: `w_c = w`, the
    /// official sampler and the paper's `w_c = 7.5`.
    pub condition_guidance: Option<f64>,
    /// How much of the denoiser each branch copies: its first blocks in forward order, each
    /// emitting one residual for the block of the same index (the paper's supplementary:
    /// four), or `"full"`, the whole stack (the official code).
    pub branch_blocks: BranchDepth,
    /// Where the Double ControlNet's keypose branch reads the keypose (other variants: unused).
    pub double_keypose: DoubleKeypose,
}

/// How much of the denoiser a control branch copies (`control.branch_blocks`: a block count
/// or `"full"`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BranchDepth {
    /// The first `n` blocks (`branch_blocks = 4`).
    Blocks(usize),
    /// Every block (`branch_blocks = "full"`).
    Full,
}

impl Serialize for BranchDepth {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        match self {
            BranchDepth::Blocks(n) => s.serialize_u64(*n as u64),
            BranchDepth::Full => s.serialize_str("full"),
        }
    }
}

impl<'de> Deserialize<'de> for BranchDepth {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        struct Depth;
        impl serde::de::Visitor<'_> for Depth {
            type Value = BranchDepth;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a number of blocks (e.g. 4) or \"full\"")
            }
            fn visit_u64<E: serde::de::Error>(self, n: u64) -> std::result::Result<Self::Value, E> {
                Ok(BranchDepth::Blocks(n as usize))
            }
            fn visit_i64<E: serde::de::Error>(self, n: i64) -> std::result::Result<Self::Value, E> {
                u64::try_from(n)
                    .map(|n| BranchDepth::Blocks(n as usize))
                    .map_err(|_| E::invalid_value(serde::de::Unexpected::Signed(n), &self))
            }
            fn visit_str<E: serde::de::Error>(
                self,
                v: &str,
            ) -> std::result::Result<Self::Value, E> {
                match v {
                    "full" => Ok(BranchDepth::Full),
                    _ => Err(E::invalid_value(serde::de::Unexpected::Str(v), &self)),
                }
            }
        }
        d.deserialize_any(Depth)
    }
}

impl Default for ControlConfig {
    fn default() -> Self {
        Self {
            variant: ControlVariant::Full,
            conditions: ConditionSource::ThreeD,
            trajectory_encoder: ConditionEncoderConfig::default(),
            keypose_encoder: ConditionEncoderConfig::keypose(),
            control_scale: 1.0,
            scale_at: ScaleAt::Denoiser,
            planar_channel: PlanarChannel::One,
            text_update: TextUpdate::Clean,
            controlnet_first_steps: 0,
            condition_guidance: None,
            branch_blocks: BranchDepth::Blocks(4),
            double_keypose: DoubleKeypose::ActionWord,
        }
    }
}

/// Gives every parameter a fresh id (a trainable copy must not share ids with its source,
/// since gradients and optimiser state are keyed by them).
pub(crate) struct FreshIds;

impl ModuleMapper for FreshIds {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let (_, value, _) = param.consume();
        Param::from_tensor(value.detach())
    }
}

/// Every residual `[B, S, d]` times `scale`.
fn scaled(residuals: Vec<Tensor<3>>, scale: f64) -> Vec<Tensor<3>> {
    residuals.into_iter().map(|x| x.mul_scalar(scale)).collect()
}

fn zero_linear(i: usize, o: usize, device: &Device) -> Linear {
    LinearConfig::new(i, o)
        .with_initializer(Initializer::Zeros)
        .init(device)
}

/// A trainable copy of the denoiser's first blocks emitting one zero-initialised residual per
/// block, with an optional embedding of a condition token added to the latent tokens.
#[derive(Module, Debug)]
pub struct ControlBranch {
    /// The copy (initialised from the denoiser's weights; its stack truncated to the branch's
    /// depth when that is less than the whole).
    pub copy: Denoiser,
    /// `Linear → Linear → zero Linear` on the condition token (no activations).
    pub cond: Vec<Linear>,
    /// One zero-initialised `Linear(d → d)` per block.
    pub heads: Vec<Linear>,
}

impl ControlBranch {
    /// A branch initialised from `base`, copying as much of it as `depth` says. A whole copy
    /// keeps the stack's final norm frozen: the branch reads its blocks' outputs, never the
    /// normed output, and a parameter without a gradient does not train.
    pub fn from_denoiser(base: &Denoiser, depth: BranchDepth, device: &Device) -> Self {
        let d = base.positions.dims()[1];
        let mut copy = base.clone().map(&mut FreshIds).train();
        copy.encoder = match depth {
            BranchDepth::Blocks(n) => copy.encoder.truncated(n),
            BranchDepth::Full => {
                copy.encoder.norm = copy.encoder.norm.map(|n| n.freeze());
                copy.encoder
            }
        };
        let layers = copy.encoder.layers();
        let lin = |i, o| {
            LinearConfig::new(i, o)
                .with_initializer(xavier())
                .init(device)
        };
        Self {
            copy,
            cond: vec![lin(d, d), lin(d, d), zero_linear(d, d, device)],
            heads: (0..layers).map(|_| zero_linear(d, d, device)).collect(),
        }
    }

    /// The branch with `cond` frozen, for a branch that reads its condition through the action
    /// embedding and never calls [`Self::condition_latent`]: parameters that get no gradient
    /// are not trained (a batch shard's fork of them would be a graph leaf that no backward
    /// pass consumes).
    pub fn without_condition_latent(mut self) -> Self {
        self.cond = self.cond.into_iter().map(|l| l.freeze()).collect();
        self
    }

    /// `z_t + cond(token)` (the token `[B, 1, d]` broadcast over the latent tokens).
    pub fn condition_latent(&self, z_t: Tensor<3>, token: Tensor<3>) -> Tensor<3> {
        let c = self.cond.iter().fold(token, |x, l| kernels::linear(l, x));
        z_t + c
    }

    /// Residuals `L' × [B, S, d]` (one per copied block) of the branch at `z` (already
    /// conditioned), `t`, `text`, with `incoming` residuals added inside its own blocks.
    pub fn residuals(
        &self,
        z: Tensor<3>,
        t: impl Into<Time>,
        text: Tensor<2>,
        incoming: Option<&[Tensor<3>]>,
    ) -> Vec<Tensor<3>> {
        let out = self.copy.forward_blocks(z, t, text, incoming);
        out.blocks
            .into_iter()
            .zip(&self.heads)
            .map(|(b, h)| kernels::linear(h, b))
            .collect()
    }
}

/// Conditions of a batch as the encoders read them, normalised, zero outside their masks:
/// 3D positions `(x, y, z)`, or 2D projections `(x, y, 1)` ([`Conditions::planar`]).
#[derive(Debug, Clone)]
pub struct Conditions {
    /// `T_3D` (or `T_2D`), `[B, N, 22, 3]`.
    pub trajectory: Tensor<4>,
    /// `[B, N, 22]`.
    pub trajectory_mask: Tensor<3>,
    /// `K_3D` (or `K_2D`) on its frame, `[B, N, 22, 3]`.
    pub keypose: Tensor<4>,
    /// `[B, N, 22]`.
    pub keypose_mask: Tensor<3>,
}

impl Conditions {
    /// 2D conditions: normalised projections `[B, N, 22, 2]` with the third channel 1 on each
    /// mask `[B, N, 22]` (the official encoders' input).
    pub fn planar(
        trajectory: Tensor<4>,
        trajectory_mask: Tensor<3>,
        keypose: Tensor<4>,
        keypose_mask: Tensor<3>,
    ) -> Self {
        let lift = |v: Tensor<4>, m: &Tensor<3>| {
            let m = m.clone().unsqueeze_dim::<4>(3);
            Tensor::cat(vec![v * m.clone(), m], 3)
        };
        Self {
            trajectory: lift(trajectory, &trajectory_mask),
            keypose: lift(keypose, &keypose_mask),
            trajectory_mask,
            keypose_mask,
        }
    }

    /// 2D conditions with their constant third channel set, on each mask, to `trajectory` and
    /// `keypose` (`[22]` per joint, e.g. `(1 − μ_z)/σ_z`: [`PlanarChannel::Normalised`]).
    pub fn with_planar_channel(mut self, trajectory: Tensor<1>, keypose: Tensor<1>) -> Self {
        let set = |v: Tensor<4>, m: &Tensor<3>, c: Tensor<1>| {
            let [b, n, j, _] = v.dims();
            let channel = m.clone() * c.reshape([1, 1, j]);
            v.slice_assign(s![.., .., .., 2..3], channel.reshape([b, n, j, 1]))
        };
        self.trajectory = set(self.trajectory, &self.trajectory_mask, trajectory);
        self.keypose = set(self.keypose, &self.keypose_mask, keypose);
        self
    }

    /// Whether any value is NaN or infinite (one read-back).
    pub fn has_non_finite(&self) -> bool {
        let bad = |t: &Tensor<4>| t.clone().is_nan().int().sum() + t.clone().is_inf().int().sum();
        let n = bad(&self.trajectory) + bad(&self.keypose);
        n.into_scalar::<i64>() > 0
    }

    /// Trajectory and keypose in one matrix `[B, N, 22, 2C]` with the union of their masks:
    /// the single-ControlNet variant's hint.
    pub fn joint_hint(&self) -> (Tensor<4>, Tensor<3>) {
        let values = Tensor::cat(vec![self.trajectory.clone(), self.keypose.clone()], 3);
        let mask = (self.trajectory_mask.clone() + self.keypose_mask.clone()).clamp_max(1.0);
        (values, mask)
    }
}

/// Encoded conditions: `E_tr(T)` (of trajectory and keypose together in the single-ControlNet
/// variant) and, where the variant has a keypose encoder, `E_k(K)`; `[B, 1, d]` each.
#[derive(Debug, Clone)]
pub struct ConditionTokens {
    /// The trajectory token.
    pub trajectory: Tensor<3>,
    /// The keypose token.
    pub keypose: Option<Tensor<3>>,
}

/// The frozen denoiser with its control branches (see the module docs).
#[derive(Module, Debug)]
pub struct ControlledDenoiser {
    /// The frozen MLD denoiser.
    pub base: Denoiser,
    /// `E_tr` (in the single-ControlNet variant it reads trajectory and keypose channels).
    pub trajectory_encoder: ConditionEncoder,
    /// `E_k` (absent in the single-ControlNet variant).
    pub keypose_encoder: Option<ConditionEncoder>,
    /// `F_tr`.
    pub controlnet: ControlBranch,
    /// `F_k` (the adapter, or the parallel keypose ControlNet).
    pub adapter: Option<ControlBranch>,
    /// `P`: keypose token → text width (the full method, and the Double ControlNet on the
    /// action word).
    pub keypose_proj: Option<Linear>,
    relu: Relu,
    /// The variant.
    #[module(skip)]
    pub variant: ControlVariant,
    /// Where the Double ControlNet's keypose branch reads the keypose.
    #[module(skip)]
    pub double_keypose: DoubleKeypose,
    /// Residual scale.
    pub control_scale: f64,
    /// Which residuals `control_scale` multiplies.
    #[module(skip)]
    pub scale_at: ScaleAt,
    /// Whether the keypose term is added in place (see [`TextUpdate::InPlace`]).
    pub text_in_place: bool,
    /// Whether only the trajectory ControlNet runs, its residuals reaching the frozen
    /// denoiser directly (the first phase of [`ControlConfig::controlnet_first_steps`]).
    pub controlnet_only: bool,
}

impl ControlConfig {
    /// Builds the generator around `base`, which is frozen; the branches start from its
    /// weights with zero heads, so at initialisation the output equals `base`'s.
    pub fn init(&self, base: Denoiser, device: &Device) -> ControlledDenoiser {
        let text_dim = base.text_proj.weight.dims()[0];
        let d = base.positions.dims()[1];
        let single = self.variant == ControlVariant::SingleControlNet;
        let (trajectory_encoder, keypose_encoder) = self.init_encoders(device);
        ControlledDenoiser {
            trajectory_encoder,
            keypose_encoder,
            controlnet: ControlBranch::from_denoiser(&base, self.branch_blocks, device),
            adapter: (!single).then(|| {
                let adapter = ControlBranch::from_denoiser(&base, self.branch_blocks, device);
                match self.keypose_on_action_word() {
                    true => adapter.without_condition_latent(),
                    false => adapter,
                }
            }),
            keypose_proj: self.keypose_on_action_word().then(|| {
                LinearConfig::new(d, text_dim)
                    .with_initializer(xavier())
                    .init(device)
            }),
            base: base.freeze(),
            relu: Relu::new(),
            variant: self.variant,
            double_keypose: self.double_keypose,
            control_scale: self.control_scale,
            scale_at: self.scale_at,
            text_in_place: self.text_update == TextUpdate::InPlace,
            controlnet_only: false,
        }
    }
}

impl ControlConfig {
    /// Whether the keypose reaches a branch through the action embedding (`P` exists).
    fn keypose_on_action_word(&self) -> bool {
        match self.variant {
            ControlVariant::Full => true,
            ControlVariant::DoubleControlNet => self.double_keypose == DoubleKeypose::ActionWord,
            _ => false,
        }
    }

    /// Fresh condition encoders of the variant: `E_tr` (reading trajectory and keypose
    /// channels in the single-ControlNet variant) and `E_k` where the variant has one.
    pub fn init_encoders(&self, device: &Device) -> (ConditionEncoder, Option<ConditionEncoder>) {
        let single = self.variant == ControlVariant::SingleControlNet;
        let mut traj = self.trajectory_encoder.clone();
        if single {
            traj.channels *= 2;
        }
        (
            traj.init(device),
            (!single).then(|| self.keypose_encoder.init(device)),
        )
    }
}

impl ControlledDenoiser {
    /// Whether the second branch reads the ControlNet's residuals (see
    /// [`ControlVariant::chains_controlnet`]).
    pub fn chains_controlnet(&self) -> bool {
        self.variant.chains_controlnet()
    }

    /// `E_tr(T)` (of trajectory and keypose together in the single-ControlNet variant).
    fn encode_trajectory(&self, c: &Conditions) -> Tensor<3> {
        match self.variant {
            ControlVariant::SingleControlNet => {
                let (values, mask) = c.joint_hint();
                self.trajectory_encoder.forward(values, mask)
            }
            _ => self
                .trajectory_encoder
                .forward(c.trajectory.clone(), c.trajectory_mask.clone()),
        }
    }

    /// The condition tokens of `c`. They depend on neither `z_t` nor `t`, so a sampler
    /// encodes once per sample and passes them to every [`Self::step`].
    pub fn encode(&self, c: &Conditions) -> ConditionTokens {
        ConditionTokens {
            trajectory: self.encode_trajectory(c),
            keypose: self
                .keypose_encoder
                .as_ref()
                .map(|e| e.forward(c.keypose.clone(), c.keypose_mask.clone())),
        }
    }

    /// The trajectory ControlNet's residuals `L × [B, S, d]` at `z_t + cond(E_tr(T))`, scaled by
    /// `control_scale` under [`ScaleAt::ControlNet`]: what the adapter reads (full method) or
    /// what joins the keypose branch's (the other variants).
    pub fn controlnet_residuals(
        &self,
        z_t: Tensor<3>,
        t: impl Into<Time>,
        text: Tensor<2>,
        c: &Conditions,
        tokens: Option<&ConditionTokens>,
    ) -> Vec<Tensor<3>> {
        let traj = match tokens {
            Some(tk) => tk.trajectory.clone(),
            None => self.encode_trajectory(c),
        };
        let z_tr = self.controlnet.condition_latent(z_t, traj);
        let r = self.controlnet.residuals(z_tr, t, text, None);
        self.scaled_at(ScaleAt::ControlNet, r)
    }

    /// The residuals `r` (`L × [B, S, d]`) scaled by `control_scale` where that applies at
    /// `at`, unchanged elsewhere.
    fn scaled_at(&self, at: ScaleAt, r: Vec<Tensor<3>>) -> Vec<Tensor<3>> {
        match self.scale_at == at {
            true => scaled(r, self.control_scale),
            false => r,
        }
    }

    /// The residuals that reach the frozen denoiser, `L × [B, S, d]`, and (full method) the
    /// grounded action embedding `a' = a + P(E_k(K))` `[B, D]` the adapter read. `tokens` are
    /// `c` already encoded ([`Self::encode`]); without them the encoders run here, each just
    /// before the branch that reads it.
    pub fn residuals(
        &self,
        z_t: Tensor<3>,
        t: impl Into<Time>,
        text: Tensor<2>,
        c: &Conditions,
        tokens: Option<&ConditionTokens>,
    ) -> (Vec<Tensor<3>>, Option<Tensor<2>>) {
        let t: Time = t.into();
        let r = self.controlnet_residuals(z_t.clone(), t.clone(), text.clone(), c, tokens);
        let (Some(adapter), Some(kenc)) = (&self.adapter, &self.keypose_encoder) else {
            return (r, None);
        };
        if self.controlnet_only {
            return (r, None);
        }
        let k = match tokens.and_then(|tk| tk.keypose.clone()) {
            Some(k) => k,
            None => kenc.forward(c.keypose.clone(), c.keypose_mask.clone()),
        };
        match (self.variant, self.double_keypose) {
            (ControlVariant::Full, _) => {
                let grounded = self.grounded(text, k);
                let out = adapter.residuals(z_t, t, grounded.clone(), Some(&r));
                (out, Some(grounded))
            }
            (ControlVariant::GlobalKeypose, _) => {
                let z_k = adapter.condition_latent(z_t, k);
                (adapter.residuals(z_k, t, text, Some(&r)), None)
            }
            (_, keypose) => {
                let rk = match keypose {
                    DoubleKeypose::ActionWord => {
                        adapter.residuals(z_t, t, self.grounded(text, k), None)
                    }
                    DoubleKeypose::Latent => {
                        let z_k = adapter.condition_latent(z_t, k);
                        adapter.residuals(z_k, t, text, None)
                    }
                };
                (r.into_iter().zip(rk).map(|(a, b)| a + b).collect(), None)
            }
        }
    }

    /// The action embedding grounded by the keypose token `k` `[B, 1, d]`:
    /// `a' = a + P(ReLU(k))`, `[B, D]`.
    fn grounded(&self, text: Tensor<2>, k: Tensor<3>) -> Tensor<2> {
        let proj = self
            .keypose_proj
            .as_ref()
            .expect("a variant with the keypose on the action word has P");
        text + kernels::linear(proj, self.relu.forward(k)).squeeze_dim::<2>(1)
    }

    /// Predicted noise `[B, k, d]` under the conditions `c` (optionally already encoded, see
    /// [`Self::residuals`]), and the action embedding the next denoising step starts from:
    /// `text` itself, or `a'` under the in-place update.
    pub fn step(
        &self,
        z_t: Tensor<3>,
        t: impl Into<Time>,
        text: Tensor<2>,
        c: &Conditions,
        tokens: Option<&ConditionTokens>,
    ) -> (Tensor<3>, Tensor<2>) {
        let t: Time = t.into();
        let (r, grounded) = self.residuals(z_t.clone(), t.clone(), text.clone(), c, tokens);
        let r = self.scaled_at(ScaleAt::Denoiser, r);
        let next = match grounded {
            Some(g) if self.text_in_place => g,
            _ => text,
        };
        (self.base.forward(z_t, t, next.clone(), Some(&r)), next)
    }

    /// Predicted noise `[B, k, d]` under the conditions `c` (one step of [`Self::step`]).
    pub fn forward(
        &self,
        z_t: Tensor<3>,
        t: impl Into<Time>,
        text: Tensor<2>,
        c: &Conditions,
    ) -> Tensor<3> {
        self.step(z_t, t, text, c, None).0
    }
}
