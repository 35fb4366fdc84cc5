//! Latent diffusion maths: the DDPM noise schedule and training targets, the DDPM posterior,
//! and the DDIM step and its inverse. The guided loop over them is [`crate::sampling`].

use std::sync::Arc;

use burn::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{ModelError, Result};

/// Schedule and sampler settings (the `[diffusion]` config section).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DiffusionConfig {
    /// Training timesteps `T`.
    pub train_steps: usize,
    /// First β of the scaled-linear schedule.
    pub beta_start: f64,
    /// Last β.
    pub beta_end: f64,
    /// The step rule of sampling: DDIM (MLD), or LCM for a distilled network.
    pub sampler: SamplerKind,
    /// Sampling steps (DDIM: 50 in MLD; LCM: 2 in the Sketch2Anim release).
    pub sample_steps: usize,
    /// The distillation's DDIM schedule length that LCM timesteps are picked from
    /// (diffusers' `original_inference_steps`; LCM only).
    pub original_inference_steps: usize,
    /// DDIM η (0: deterministic).
    pub eta: f64,
    /// Classifier-free guidance scale `w` (1: no guidance).
    pub guidance: f64,
    /// Timesteps `[lo, hi]` (inclusive) where `w` applies; the sampler uses 1 elsewhere
    /// (guidance in a limited interval). Absent: every step, as in MLD.
    pub guidance_interval: Option<[usize; 2]>,
    /// Probability of replacing the text by the empty prompt in training.
    pub text_dropout: f64,
    /// Offset added to the DDIM timesteps (diffusers' `steps_offset`).
    pub steps_offset: usize,
    /// Which latent of a training motion the denoiser learns to generate.
    pub train_latent: TrainLatent,
    /// What the denoiser outputs.
    pub prediction: Prediction,
    /// The diffusion runs on `latent_scale · z` of the VAE's latents `z` (Stable Diffusion's
    /// scale factor; 1 in MLD), so that a value near `1 / RMS(z)` gives them unit scale.
    pub latent_scale: f64,
    /// How each element of the VAE's `[k, d]` latent is standardised before `latent_scale`.
    pub latent_norm: LatentNorm,
    /// Training-loss weight per timestep, in `z₀` space: `clamp(SNR_t, lo, hi)` with
    /// `SNR_t = ᾱ_t / (1 − ᾱ_t)`, converted to the prediction's own space (÷ SNR for ε,
    /// ÷ (SNR + 1) for v). Min-SNR-γ (Hang et al., 2023) is `[0, γ]`; `[1, 1]` is the plain
    /// `z₀` MSE under any prediction. Absent: the plain MSE of the prediction's target (MLD).
    pub snr_clamp: Option<[f64; 2]>,
}

/// Checks LCM's `steps` of `original_steps` on `train` training steps; the message names the
/// field and the bound it breaks.
pub(crate) fn lcm_bounds(train: usize, steps: usize, original_steps: usize) -> Result<()> {
    if original_steps == 0 || original_steps > train {
        return Err(ModelError::Config(format!(
            "diffusion.original_inference_steps {original_steps}: expected 1..={train} (the training steps)"
        )));
    }
    if steps == 0 || steps > original_steps {
        return Err(ModelError::Config(format!(
            "diffusion.sample_steps {steps} under the LCM sampler: expected 1..={original_steps} \
             (diffusion.original_inference_steps)"
        )));
    }
    Ok(())
}

/// Which step rule samples (`diffusion.sampler`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SamplerKind {
    /// DDIM with classifier-free guidance (MLD).
    #[default]
    Ddim,
    /// Latent consistency sampling: a distilled network reading the guidance scale through
    /// its w-embedding, one pass per step.
    Lcm,
}

/// The latent `z₀` a training motion gives the denoiser.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum TrainLatent {
    /// A draw from the VAE posterior (the official code's `rsample()`).
    #[default]
    Sample,
    /// The posterior mean, the latent the VAE's reconstructions decode.
    Mean,
}

impl TrainLatent {
    /// This latent of `dist`, `[B, k, d]` (a draw uses the device's generator).
    pub fn of(self, dist: crate::vae::LatentDistribution) -> Tensor<3> {
        match self {
            TrainLatent::Sample => dist.rsample(),
            TrainLatent::Mean => dist.mean,
        }
    }

    /// This latent of `dist`, `[B, k, d]`, a draw taking the standard-normal `noise` `[B, k, d]`.
    pub fn with_noise(self, dist: crate::vae::LatentDistribution, noise: Tensor<3>) -> Tensor<3> {
        match self {
            TrainLatent::Sample => dist.sample(noise),
            TrainLatent::Mean => dist.mean,
        }
    }
}

/// What the denoiser predicts from `z_t`: the noise (MLD, Stable Diffusion) or the clean
/// latent (MDM's parameterisation). The sampler turns either into ε; the losses compare the
/// output with its own target.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Prediction {
    /// ε.
    #[default]
    Epsilon,
    /// `z₀` itself.
    Sample,
    /// The velocity `v = √ᾱ_t ε − √(1 − ᾱ_t) z₀` (Salimans & Ho, 2022): ε at low noise, `−z₀`
    /// at high noise.
    Velocity,
}

impl Prediction {
    /// The name of the validation column of its MSE.
    pub fn mse_name(self) -> &'static str {
        match self {
            Prediction::Epsilon => "eps_mse",
            Prediction::Sample => "x0_mse",
            Prediction::Velocity => "v_mse",
        }
    }
}

/// Whether the diffusion standardises each element of the VAE's `[k, d]` latent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum LatentNorm {
    /// The latents as they are (MLD).
    #[default]
    None,
    /// Each element minus its mean, over its standard deviation, both over the training
    /// split's posterior means ([`LatentStats`], computed by `train-mld` and kept in its run),
    /// so that every element reaches the noise schedule at unit scale.
    PerElement,
}

/// Mean and standard deviation of each element of a `[k, d]` latent over a set of latents.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LatentStats {
    /// `[k, d]`.
    pub shape: [usize; 2],
    /// `k · d` means, row-major.
    pub mean: Vec<f32>,
    /// `k · d` standard deviations (population), row-major; each at least [`Self::MIN_STD`].
    pub std: Vec<f32>,
}

impl LatentStats {
    /// The floor of a standard deviation, so that a constant element does not divide by 0.
    pub const MIN_STD: f32 = 1e-4;

    /// The statistics of `latents` `[N, k, d]`, `N ≥ 2`.
    pub fn of(latents: Tensor<3>) -> Result<Self> {
        let [n, k, d] = latents.dims();
        if n < 2 {
            return Err(ModelError::Config(format!(
                "latent statistics need at least 2 latents, got {n}"
            )));
        }
        let mean = latents.clone().mean_dim(0);
        let var = (latents - mean.clone()).powi_scalar(2).mean_dim(0);
        let host = |t: Tensor<3>| {
            t.into_data()
                .convert::<f32>()
                .try_to_vec::<f32>()
                .map_err(|e| ModelError::Config(format!("latent statistics: {e:?}")))
        };
        let mean = host(mean)?;
        let std = host(var.sqrt())?
            .into_iter()
            .map(|s| s.max(Self::MIN_STD))
            .collect();
        Ok(Self {
            shape: [k, d],
            mean,
            std,
        })
    }

    /// Mean 0 and standard deviation 1 for every element of a `[k, d]` latent (what a
    /// randomly initialised model, as in the benches, standardises with).
    pub fn identity(shape: [usize; 2]) -> Self {
        let n = shape[0] * shape[1];
        Self {
            shape,
            mean: vec![0.0; n],
            std: vec![1.0; n],
        }
    }

    /// Mean and standard deviation as `[1, k, d]` tensors on `device`.
    fn tensors(&self, device: &Device) -> (Tensor<3>, Tensor<3>) {
        let [k, d] = self.shape;
        let of = |v: &[f32]| Tensor::<1>::from_floats(v, device).reshape([1, k, d]);
        (of(&self.mean), of(&self.std))
    }
}

/// How the VAE's latents and the diffusion's `z₀` map onto each other:
/// `z₀ = scale · (z − μ) / σ`, with `μ = 0`, `σ = 1` unless per-element statistics are given.
#[derive(Debug, Clone, PartialEq)]
pub struct LatentMap {
    /// Which latent of a posterior is `z₀`.
    pub draw: TrainLatent,
    /// The factor applied after standardisation (`diffusion.latent_scale`).
    pub scale: f64,
    /// Per-element `μ` and `σ` ([`LatentNorm::PerElement`]); `None`: `μ = 0`, `σ = 1`.
    pub stats: Option<Arc<LatentStats>>,
}

impl LatentMap {
    /// The diffusion's `z₀` `[B, k, d]` of a VAE posterior.
    pub fn to_diffusion(&self, dist: crate::vae::LatentDistribution) -> Tensor<3> {
        self.of_latent(self.draw.of(dist))
    }

    /// [`Self::to_diffusion`] with the posterior draw's standard-normal `noise` `[B, k, d]`.
    pub fn to_diffusion_with(
        &self,
        dist: crate::vae::LatentDistribution,
        noise: Tensor<3>,
    ) -> Tensor<3> {
        self.of_latent(self.draw.with_noise(dist, noise))
    }

    /// The diffusion's `z₀` `[B, k, d]` of a posterior's mean, whatever [`Self::draw`] is.
    pub fn of_mean(&self, dist: crate::vae::LatentDistribution) -> Tensor<3> {
        self.of_latent(dist.mean)
    }

    /// The diffusion's `z₀` `[B, k, d]` of a VAE latent `z` `[B, k, d]`.
    fn of_latent(&self, z: Tensor<3>) -> Tensor<3> {
        let z = match &self.stats {
            Some(stats) => {
                let (mean, std) = stats.tensors(&z.device());
                (z - mean) / std
            }
            None => z,
        };
        z.mul_scalar(self.scale)
    }

    /// The VAE latent `[B, k, d]` of a diffusion latent `z₀`.
    pub fn to_vae(&self, z0: Tensor<3>) -> Tensor<3> {
        let z = z0.div_scalar(self.scale);
        match &self.stats {
            Some(stats) => {
                let (mean, std) = stats.tensors(&z.device());
                z * std + mean
            }
            None => z,
        }
    }
}

impl Default for DiffusionConfig {
    fn default() -> Self {
        Self {
            train_steps: 1000,
            beta_start: 0.00085,
            beta_end: 0.012,
            sampler: SamplerKind::Ddim,
            sample_steps: 50,
            original_inference_steps: 50,
            eta: 0.0,
            guidance: 7.5,
            guidance_interval: None,
            text_dropout: 0.1,
            steps_offset: 1,
            train_latent: TrainLatent::Sample,
            prediction: Prediction::Epsilon,
            latent_scale: 1.0,
            latent_norm: LatentNorm::None,
            snr_clamp: None,
        }
    }
}

impl DiffusionConfig {
    /// Checks ranges; the message names the field.
    pub fn validate(&self) -> Result<()> {
        if self.train_steps < 2 {
            return Err(ModelError::Config(
                "diffusion.train_steps must be ≥ 2".into(),
            ));
        }
        if !(0.0 < self.beta_start && self.beta_start < self.beta_end && self.beta_end < 1.0) {
            return Err(ModelError::Config(
                "diffusion: expected 0 < beta_start < beta_end < 1".into(),
            ));
        }
        if self.sample_steps == 0 || self.sample_steps > self.train_steps {
            return Err(ModelError::Config(format!(
                "diffusion.sample_steps {} must be in 1..={}",
                self.sample_steps, self.train_steps
            )));
        }
        if !(0.0..=1.0).contains(&self.text_dropout) {
            return Err(ModelError::Config(
                "diffusion.text_dropout must be in [0, 1]".into(),
            ));
        }
        if !(self.latent_scale.is_finite() && self.latent_scale > 0.0) {
            return Err(ModelError::Config(format!(
                "diffusion.latent_scale {} must be positive",
                self.latent_scale
            )));
        }
        if let Some([lo, hi]) = self.guidance_interval
            && (lo > hi || hi >= self.train_steps)
        {
            return Err(ModelError::Config(format!(
                "diffusion.guidance_interval [{lo}, {hi}]: expected lo ≤ hi < train_steps {}",
                self.train_steps
            )));
        }
        if let Some([lo, hi]) = self.snr_clamp
            && !(0.0 <= lo && lo <= hi && hi.is_finite())
        {
            return Err(ModelError::Config(format!(
                "diffusion.snr_clamp [{lo}, {hi}]: expected 0 ≤ lo ≤ hi < ∞"
            )));
        }
        if self.eta < 0.0 {
            return Err(ModelError::Config("diffusion.eta must be ≥ 0".into()));
        }
        if self.sampler == SamplerKind::Lcm {
            lcm_bounds(
                self.train_steps,
                self.sample_steps,
                self.original_inference_steps,
            )?;
        }
        Ok(())
    }

    /// The text scale of the sampler: `guidance` inside `guidance_interval`.
    pub fn text_scale(&self) -> TextScale {
        TextScale {
            w: self.guidance,
            interval: self.guidance_interval,
        }
    }

    /// How VAE latents of shape `[k, d]` become `z₀` and back, given the training split's
    /// `stats` where [`Self::latent_norm`] needs them; an error names what is missing or
    /// mismatched.
    pub fn latents(&self, stats: Option<LatentStats>, shape: [usize; 2]) -> Result<LatentMap> {
        let stats = match (self.latent_norm, stats) {
            (LatentNorm::None, _) => None,
            (LatentNorm::PerElement, None) => {
                return Err(ModelError::Config(
                    "diffusion.latent_norm = \"per_element\" needs the latent statistics of train-mld".into(),
                ));
            }
            (LatentNorm::PerElement, Some(s)) => {
                let n = shape[0] * shape[1];
                if s.shape != shape || s.mean.len() != n || s.std.len() != n {
                    return Err(ModelError::Config(format!(
                        "latent statistics of shape {:?} ({} means, {} deviations) do not fit the latent {shape:?}",
                        s.shape,
                        s.mean.len(),
                        s.std.len()
                    )));
                }
                Some(Arc::new(s))
            }
        };
        Ok(LatentMap {
            draw: self.train_latent,
            scale: self.latent_scale,
            stats,
        })
    }

    /// The noise schedule, with the denoiser's parameterisation.
    pub fn schedule(&self) -> NoiseSchedule {
        NoiseSchedule {
            prediction: self.prediction,
            snr_clamp: self.snr_clamp,
            ..NoiseSchedule::scaled_linear(self.train_steps, self.beta_start, self.beta_end)
        }
    }

    /// The DDIM sampler of this config (whatever `diffusion.sampler` says: inversion and
    /// blending are DDIM's).
    pub fn ddim(&self) -> Ddim {
        Ddim::new(
            self.schedule(),
            self.sample_steps,
            self.steps_offset,
            self.eta,
        )
    }
}

/// The text scale of classifier-free guidance at each timestep: `w` inside `interval`
/// (inclusive timesteps `[lo, hi]`, everywhere when `None`) and 1 outside it, which is guidance
/// in a limited interval (Kynkäänniemi et al., NeurIPS 2024).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TextScale {
    /// `w` (1: no guidance).
    pub w: f64,
    /// Timesteps `[lo, hi]` where `w` applies.
    pub interval: Option<[usize; 2]>,
}

impl TextScale {
    /// The scale at timestep `t`.
    pub fn at(&self, t: usize) -> f64 {
        match self.interval {
            Some([lo, hi]) if t < lo || t > hi => 1.0,
            _ => self.w,
        }
    }
}

impl From<f64> for TextScale {
    /// `w` at every timestep.
    fn from(w: f64) -> Self {
        Self { w, interval: None }
    }
}

/// β_t and ᾱ_t = ∏_{s ≤ t} (1 − β_s) for t = 0..T, and what the denoiser under it predicts.
#[derive(Debug, Clone, PartialEq)]
pub struct NoiseSchedule {
    /// β per step.
    pub betas: Vec<f64>,
    /// ᾱ per step.
    pub alphas_cumprod: Vec<f64>,
    /// The denoiser's output.
    pub prediction: Prediction,
    /// The training loss's `z₀`-space SNR clamp ([`DiffusionConfig::snr_clamp`]).
    pub snr_clamp: Option<[f64; 2]>,
}

/// A per-sample coefficient as `[B, 1, 1]`.
fn per_sample(values: Vec<f32>, device: &Device) -> Tensor<3> {
    let b = values.len();
    Tensor::from_data(TensorData::new(values, [b, 1, 1]), device)
}

impl NoiseSchedule {
    /// `β_i = (linspace(√β₀, √β₁, T)_i)²`, for an ε-predicting denoiser.
    pub fn scaled_linear(steps: usize, beta_start: f64, beta_end: f64) -> Self {
        let (a, b) = (beta_start.sqrt(), beta_end.sqrt());
        let betas: Vec<f64> = (0..steps)
            .map(|i| {
                let s = a + (b - a) * i as f64 / (steps - 1) as f64;
                s * s
            })
            .collect();
        let mut prod = 1.0;
        let alphas_cumprod = betas
            .iter()
            .map(|beta| {
                prod *= 1.0 - beta;
                prod
            })
            .collect();
        Self {
            betas,
            alphas_cumprod,
            prediction: Prediction::Epsilon,
            snr_clamp: None,
        }
    }

    /// Number of training timesteps.
    pub fn len(&self) -> usize {
        self.betas.len()
    }

    /// Whether the schedule is empty.
    pub fn is_empty(&self) -> bool {
        self.betas.is_empty()
    }

    fn coefficient(&self, t: &[usize], f: impl Fn(f64) -> f64, device: &Device) -> Tensor<3> {
        per_sample(
            t.iter()
                .map(|&t| f(self.alphas_cumprod[t]) as f32)
                .collect(),
            device,
        )
    }

    /// `z_t = √ᾱ_t z₀ + √(1 − ᾱ_t) ε`; `z0`, `noise`: `[B, k, d]`, `t`: B timesteps.
    pub fn add_noise(&self, z0: Tensor<3>, noise: Tensor<3>, t: &[usize]) -> Tensor<3> {
        let device = z0.device();
        z0 * self.coefficient(t, f64::sqrt, &device)
            + noise * self.coefficient(t, |a| (1.0 - a).sqrt(), &device)
    }

    /// The clean latent implied by a noise prediction:
    /// `x̂₀ = (z_t − √(1 − ᾱ_t) ε̂) / √ᾱ_t`.
    pub fn predicted_origin(&self, z_t: Tensor<3>, eps: Tensor<3>, t: &[usize]) -> Tensor<3> {
        let device = z_t.device();
        (z_t - eps * self.coefficient(t, |a| (1.0 - a).sqrt(), &device))
            / self.coefficient(t, f64::sqrt, &device)
    }

    /// What the denoiser should output for `z₀` noised with `noise` (both `[B, k, d]`) at
    /// timesteps `t`.
    pub fn target(&self, z0: Tensor<3>, noise: Tensor<3>, t: &[usize]) -> Tensor<3> {
        match self.prediction {
            Prediction::Epsilon => noise,
            Prediction::Sample => z0,
            Prediction::Velocity => {
                let device = z0.device();
                noise * self.coefficient(t, f64::sqrt, &device)
                    - z0 * self.coefficient(t, |a| (1.0 - a).sqrt(), &device)
            }
        }
    }

    /// The squared error `[B, k, d]` of a denoiser `output` at `z0` noised by `noise` (all
    /// `[B, k, d]`) at timesteps `t` against [`Self::target`], unweighted.
    pub fn squared_error(
        &self,
        output: Tensor<3>,
        z0: Tensor<3>,
        noise: Tensor<3>,
        t: &[usize],
    ) -> Tensor<3> {
        (output - self.target(z0, noise, t)).powi_scalar(2)
    }

    /// The training loss `[1]`: the mean of [`Self::squared_error`], each sample weighted by
    /// [`Self::loss_weight`].
    pub fn training_loss(
        &self,
        output: Tensor<3>,
        z0: Tensor<3>,
        noise: Tensor<3>,
        t: &[usize],
    ) -> Tensor<1> {
        let device = output.device();
        let squared = self.squared_error(output, z0, noise, t);
        match self.snr_clamp {
            None => squared.mean(),
            Some(_) => {
                let w = t.iter().map(|&t| self.loss_weight(t) as f32).collect();
                (squared * per_sample(w, &device)).mean()
            }
        }
    }

    /// The loss weight at timestep `t` in the prediction's own space: 1 without a clamp,
    /// else `clamp(SNR_t, lo, hi)` divided by SNR_t (ε) or SNR_t + 1 (v).
    pub fn loss_weight(&self, t: usize) -> f64 {
        let Some([lo, hi]) = self.snr_clamp else {
            return 1.0;
        };
        let a = self.alphas_cumprod[t];
        let snr = a / (1.0 - a);
        let in_z0 = snr.clamp(lo, hi);
        match self.prediction {
            Prediction::Sample => in_z0,
            Prediction::Epsilon => in_z0 / snr,
            Prediction::Velocity => in_z0 / (snr + 1.0),
        }
    }

    /// The noise prediction ε̂ `[B, k, d]` of a denoiser `output` at `z_t` (`t`: B timesteps):
    /// the output itself, `(z_t − √ᾱ_t x̂₀) / √(1 − ᾱ_t)`, or `√(1 − ᾱ_t) z_t + √ᾱ_t v̂`.
    pub fn eps_of(&self, output: Tensor<3>, z_t: Tensor<3>, t: &[usize]) -> Tensor<3> {
        let device = z_t.device();
        let (root, rest) = (
            self.coefficient(t, f64::sqrt, &device),
            self.coefficient(t, |a| (1.0 - a).sqrt(), &device),
        );
        match self.prediction {
            Prediction::Epsilon => output,
            Prediction::Sample => (z_t - output * root) / rest,
            Prediction::Velocity => z_t * rest + output * root,
        }
    }

    /// The clean estimate x̂₀ `[B, k, d]` of a denoiser `output` at `z_t`.
    pub fn origin_of(&self, output: Tensor<3>, z_t: Tensor<3>, t: &[usize]) -> Tensor<3> {
        match self.prediction {
            Prediction::Epsilon => self.predicted_origin(z_t, output, t),
            Prediction::Sample => output,
            // x̂₀ = √ᾱ_t z_t − √(1 − ᾱ_t) v̂
            Prediction::Velocity => {
                let device = z_t.device();
                z_t * self.coefficient(t, f64::sqrt, &device)
                    - output * self.coefficient(t, |a| (1.0 - a).sqrt(), &device)
            }
        }
    }

    /// Mean of the DDPM posterior q(z_{t−1} | z_t, x₀):
    /// `√ᾱ_{t−1} β_t/(1 − ᾱ_t) · x₀ + √α_t (1 − ᾱ_{t−1})/(1 − ᾱ_t) · z_t` (ᾱ_{−1} = 1).
    pub fn posterior_mean(&self, x0: Tensor<3>, z_t: Tensor<3>, t: usize) -> Tensor<3> {
        let a_t = self.alphas_cumprod[t];
        let a_prev = if t == 0 {
            1.0
        } else {
            self.alphas_cumprod[t - 1]
        };
        let beta = self.betas[t];
        let c0 = a_prev.sqrt() * beta / (1.0 - a_t);
        let ct = (1.0 - beta).sqrt() * (1.0 - a_prev) / (1.0 - a_t);
        x0.mul_scalar(c0) + z_t.mul_scalar(ct)
    }
}

/// A motion's latent noised for training: `z₀`, `z_t` and the noise `[B, k, d]`, and the
/// timesteps as a tensor `[B]`.
#[derive(Debug, Clone)]
pub struct Noised {
    /// The clean latent.
    pub z0: Tensor<3>,
    /// `√ᾱ_t z₀ + √(1−ᾱ_t) ε`.
    pub z_t: Tensor<3>,
    /// `ε`.
    pub noise: Tensor<3>,
    /// `t` per sample.
    pub timesteps: Tensor<1>,
    /// The same timesteps as indices.
    pub steps: Vec<usize>,
}

impl Noised {
    /// `L_recon`: the schedule's training loss of the network's `out` `[B, k, d]` (the MSE
    /// against ε, z₀ under `prediction = "sample"` or v under `"velocity"`, SNR-weighted
    /// under `snr_clamp`) → `[1]`.
    pub fn recon(&self, schedule: &NoiseSchedule, out: Tensor<3>) -> Tensor<1> {
        schedule.training_loss(out, self.z0.clone(), self.noise.clone(), &self.steps)
    }
}

/// The outcome of one DDIM step.
#[derive(Debug, Clone)]
pub struct DdimStep {
    /// `z_{t_prev}`, `[B, k, d]`.
    pub prev: Tensor<3>,
    /// `x̂₀` at this step, `[B, k, d]`.
    pub pred_original: Tensor<3>,
}

/// DDIM (Song et al.) over a sub-sequence of the training timesteps, with
/// `set_alpha_to_one = false` (the last step uses ᾱ₀).
#[derive(Debug, Clone, PartialEq)]
pub struct Ddim {
    /// The training schedule.
    pub schedule: NoiseSchedule,
    /// Timesteps visited, descending (`981, 961, …, 1` for 50 of 1000 with offset 1).
    pub timesteps: Vec<usize>,
    /// η.
    pub eta: f64,
}

impl Ddim {
    /// `steps` evenly spaced timesteps: `i · (T / steps) + offset`, descending.
    pub fn new(schedule: NoiseSchedule, steps: usize, offset: usize, eta: f64) -> Self {
        let ratio = schedule.len() / steps;
        let last = schedule.len() - 1;
        let timesteps = (0..steps)
            .rev()
            .map(|i| (i * ratio + offset).min(last))
            .collect();
        Self {
            schedule,
            timesteps,
            eta,
        }
    }

    /// The timestep after `timesteps[i]` (`None` after the last).
    fn prev_timestep(&self, i: usize) -> Option<usize> {
        self.timesteps.get(i + 1).copied()
    }

    /// Step `i` from `z_t` with noise prediction `eps` (`[B, k, d]`); `noise` (`[B, k, d]`
    /// standard normal) is used only when η > 0.
    pub fn step(
        &self,
        z_t: Tensor<3>,
        eps: Tensor<3>,
        i: usize,
        noise: Option<Tensor<3>>,
    ) -> DdimStep {
        let t = self.timesteps[i];
        let a_t = self.schedule.alphas_cumprod[t];
        let a_prev = match self.prev_timestep(i) {
            Some(p) => self.schedule.alphas_cumprod[p],
            None => self.schedule.alphas_cumprod[0],
        };
        let b = z_t.dims()[0];
        let x0 = self
            .schedule
            .predicted_origin(z_t, eps.clone(), &vec![t; b]);
        let sigma = self.eta * ((1.0 - a_prev) / (1.0 - a_t) * (1.0 - a_t / a_prev)).sqrt();
        let dir = (1.0 - a_prev - sigma * sigma).max(0.0).sqrt();
        let mut prev = x0.clone().mul_scalar(a_prev.sqrt()) + eps.mul_scalar(dir);
        if sigma > 0.0
            && let Some(n) = noise
        {
            prev = prev + n.mul_scalar(sigma);
        }
        DdimStep {
            prev,
            pred_original: x0,
        }
    }

    /// The deterministic inverse of step `i`: from `z` at the level after it (`ᾱ` of the next
    /// timestep, or `ᾱ₀` after the last) up to `timesteps[i]`, with `eps` predicted at that
    /// timestep: `x̂₀ = (z − √(1 − ᾱ_prev) ε)/√ᾱ_prev`, `z_t = √ᾱ_t x̂₀ + √(1 − ᾱ_t) ε`. With
    /// the same ε it undoes [`Self::step`] at η = 0 exactly (up to rounding).
    pub fn invert_step(&self, z: Tensor<3>, eps: Tensor<3>, i: usize) -> DdimStep {
        let t = self.timesteps[i];
        let a_t = self.schedule.alphas_cumprod[t];
        let a_prev = match self.prev_timestep(i) {
            Some(p) => self.schedule.alphas_cumprod[p],
            None => self.schedule.alphas_cumprod[0],
        };
        let x0 = (z - eps.clone().mul_scalar((1.0 - a_prev).sqrt())).div_scalar(a_prev.sqrt());
        let prev = x0.clone().mul_scalar(a_t.sqrt()) + eps.mul_scalar((1.0 - a_t).sqrt());
        DdimStep {
            prev,
            pred_original: x0,
        }
    }
}

/// Timesteps in `0..steps` for the evaluation cases `first..first + n`, spread evenly over the
/// range by the golden-ratio sequence (any number of cases covers it without clumping).
pub fn spread_timesteps(first: usize, n: usize, steps: usize) -> Vec<usize> {
    const PHI: f64 = 0.618_033_988_749_894_9;
    (first..first + n)
        .map(|i| (((i as f64 + 0.5) * PHI).fract() * steps as f64) as usize)
        .collect()
}
