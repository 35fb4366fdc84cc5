//! The motion VAE: a skip-transformer encoder reading two distribution tokens and the motion,
//! a reparameterised latent `[k, d]`, and a skip-transformer decoder whose per-frame queries
//! cross-attend to the latent.

use burn::module::Param;
use burn::nn::{Initializer, Linear, LinearConfig};
use burn::prelude::*;
use burn::tensor::Distribution;
use motion::FEATURE_DIM;
use serde::{Deserialize, Serialize};

use crate::error::{ModelError, Result};
use crate::init::xavier;
use crate::kernels;
use crate::skip::{PositionInit, SkipTransformer, SkipTransformerConfig, TransformerShape};

/// Architecture of [`MotionVae`] (the `[vae]` config section).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MotionVaeConfig {
    /// Feature channels per frame (263 for HumanML3D).
    pub features: usize,
    /// Latent tokens `k` (1 in the paper); each is `d_model` wide.
    pub latent_tokens: usize,
    /// Longest sequence the learned positions cover (tokens plus frames).
    pub max_positions: usize,
    /// Initial values of the learned positions.
    pub position_init: PositionInit,
    /// Encoder and decoder stacks.
    pub transformer: TransformerShape,
    /// How the log-variance tokens leave the encoder.
    pub log_var: LogVarHead,
}

/// Where the posterior's log-variance comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum LogVarHead {
    /// The log-variance tokens' outputs of the encoder's final LayerNorm, whose gain and bias
    /// they share with the mean tokens (the official code): a narrow posterior needs a
    /// negative bias that shifts the means as well.
    #[default]
    SharedNorm,
    /// A `Linear(d → d)` after that norm, on the log-variance tokens only, so that their
    /// scale and offset are their own.
    Linear,
}

impl Default for MotionVaeConfig {
    fn default() -> Self {
        Self {
            features: FEATURE_DIM,
            latent_tokens: 1,
            max_positions: 500,
            position_init: PositionInit::Uniform,
            transformer: TransformerShape::paper(),
            log_var: LogVarHead::SharedNorm,
        }
    }
}

impl MotionVaeConfig {
    /// Latent shape `[k, d]`.
    pub fn latent_shape(&self) -> [usize; 2] {
        [self.latent_tokens, self.transformer.d_model]
    }

    /// The longest motion the positions allow.
    pub fn max_frames(&self) -> usize {
        self.max_positions.saturating_sub(2 * self.latent_tokens)
    }

    /// Checks sizes; the message names the field.
    pub fn validate(&self) -> Result<()> {
        self.transformer.validate("vae.transformer", true)?;
        if self.features == 0 || self.latent_tokens == 0 {
            return Err(ModelError::Config(
                "vae: features and latent_tokens must be positive".into(),
            ));
        }
        if self.max_frames() == 0 {
            return Err(ModelError::Config(format!(
                "vae.max_positions {} leaves no room for frames",
                self.max_positions
            )));
        }
        Ok(())
    }

    /// A freshly initialised VAE.
    pub fn init(&self, device: &Device) -> MotionVae {
        let [k, d] = self.latent_shape();
        MotionVae {
            embedding: LinearConfig::new(self.features, d)
                .with_initializer(xavier())
                .init(device),
            distribution_tokens: Initializer::Normal {
                mean: 0.0,
                std: 1.0,
            }
            .init([2 * k, d], device),
            positions: self.position_init.table(self.max_positions, d, device),
            encoder: SkipTransformerConfig::encoder(self.transformer).init(device),
            query_positions: self.position_init.table(self.max_positions, d, device),
            decoder: SkipTransformerConfig::decoder(self.transformer).init(device),
            head: LinearConfig::new(d, self.features)
                .with_initializer(xavier())
                .init(device),
            log_var_head: match self.log_var {
                LogVarHead::SharedNorm => None,
                LogVarHead::Linear => Some(
                    LinearConfig::new(d, d)
                        .with_initializer(xavier())
                        .init(device),
                ),
            },
            latent_tokens: k,
        }
    }
}

/// The encoder's diagonal Gaussian over latents.
#[derive(Debug, Clone)]
pub struct LatentDistribution {
    /// Mean, `[B, k, d]`.
    pub mean: Tensor<3>,
    /// Log-variance, `[B, k, d]`.
    pub log_var: Tensor<3>,
}

impl LatentDistribution {
    /// `mean + exp(log_var / 2) · noise`; `noise`: `[B, k, d]` standard normal.
    pub fn sample(&self, noise: Tensor<3>) -> Tensor<3> {
        self.mean.clone() + self.log_var.clone().mul_scalar(0.5).exp() * noise
    }

    /// A sample with noise from the device's generator.
    pub fn rsample(&self) -> Tensor<3> {
        let noise = Tensor::random(
            self.mean.dims(),
            Distribution::Normal(0.0, 1.0),
            &self.mean.device(),
        );
        self.sample(noise)
    }

    /// `KL(self ‖ other)` of diagonal Gaussians, mean over all elements, `[1]`.
    pub fn kl_to(&self, other: &LatentDistribution) -> Tensor<1> {
        let diff = self.log_var.clone() - other.log_var.clone();
        let mean =
            (other.mean.clone() - self.mean.clone()).powi_scalar(2) / other.log_var.clone().exp();
        (diff.clone().exp() + mean - diff)
            .sub_scalar(1.0)
            .mul_scalar(0.5)
            .mean()
    }

    /// `KL(N(μ, σ²) ‖ N(0, 1))`, mean over all elements, `[1]`.
    pub fn kl(&self) -> Tensor<1> {
        let var = self.log_var.clone().exp();
        (self.mean.clone().powi_scalar(2) + var - self.log_var.clone())
            .sub_scalar(1.0)
            .mul_scalar(0.5)
            .mean()
    }
}

/// The motion VAE (see the module docs). Motions are normalised features `[B, T, 263]` with a
/// frame mask `[B, T]` (1 on real frames, 0 on padding).
#[derive(Module, Debug)]
pub struct MotionVae {
    /// `Linear(263 → d)` per frame.
    pub embedding: Linear,
    /// The μ and log-variance tokens, `[2k, d]`.
    pub distribution_tokens: Param<Tensor<2>>,
    /// Learned positions of the encoder sequence, `[max_positions, d]`.
    pub positions: Param<Tensor<2>>,
    /// Encoder stack (final norm).
    pub encoder: SkipTransformer,
    /// Learned decoder queries, `[max_positions, d]`.
    pub query_positions: Param<Tensor<2>>,
    /// Decoder stack (cross-attention to the latent, final norm).
    pub decoder: SkipTransformer,
    /// `Linear(d → 263)` per frame.
    pub head: Linear,
    /// The log-variance tokens' own `Linear(d → d)` ([`LogVarHead::Linear`]).
    pub log_var_head: Option<Linear>,
    /// `k`.
    pub latent_tokens: usize,
}

/// Padding mask of a frame mask: true where `frame_mask` is 0. `[B, T]` → `[B, T]`.
pub fn padding(frame_mask: &Tensor<2>) -> Tensor<2, Bool> {
    frame_mask.clone().lower_equal_elem(0.5)
}

impl MotionVae {
    /// The longest motion the learned positions cover (tokens take `2k` of them).
    pub fn max_frames(&self) -> usize {
        self.positions.dims()[0].saturating_sub(2 * self.latent_tokens)
    }

    /// The latent distribution of `motion` `[B, T, 263]` with `frame_mask` `[B, T]`.
    pub fn encode(&self, motion: Tensor<3>, frame_mask: Tensor<2>) -> LatentDistribution {
        let [b, t, _] = motion.dims();
        let k2 = 2 * self.latent_tokens;
        let d = self.distribution_tokens.dims()[1];
        let x = kernels::linear(&self.embedding, motion); // [B, T, d]
        let tokens: Tensor<3> = self
            .distribution_tokens
            .val()
            .unsqueeze::<3>()
            .expand([b, k2, d]);
        let x = Tensor::cat(vec![tokens, x], 1); // [B, 2k + T, d]
        let pos = self
            .positions
            .val()
            .slice(s![0..k2 + t, ..])
            .unsqueeze::<3>();
        let x = x + pos;
        let valid = Tensor::cat(vec![Tensor::ones([b, k2], &x.device()), frame_mask], 1);
        let mask = padding(&valid);
        let h = self.encoder.forward(x, Some(&mask), None, None).hidden;
        let k = self.latent_tokens;
        let log_var = h.clone().slice(s![.., k..k2, ..]);
        LatentDistribution {
            mean: h.slice(s![.., 0..k, ..]),
            log_var: match &self.log_var_head {
                Some(head) => kernels::linear(head, log_var),
                None => log_var,
            },
        }
    }

    /// Features `[B, T, 263]` (zero on padding) decoded from latents `z` `[B, k, d]` for the
    /// frames of `frame_mask` `[B, T]`.
    pub fn decode(&self, z: Tensor<3>, frame_mask: Tensor<2>) -> Tensor<3> {
        let [b, t] = frame_mask.dims();
        let d = self.distribution_tokens.dims()[1];
        let queries: Tensor<3> = self
            .query_positions
            .val()
            .slice(s![0..t, ..])
            .unsqueeze::<3>()
            .expand([b, t, d]);
        let mask = padding(&frame_mask);
        let h = self
            .decoder
            .forward(queries, Some(&mask), Some(&z), None)
            .hidden;
        kernels::linear(&self.head, h) * frame_mask.unsqueeze_dim::<3>(2)
    }

    /// Encode, sample with `noise` `[B, k, d]`, decode: `(reconstruction [B, T, 263],
    /// distribution)`.
    pub fn reconstruct(
        &self,
        motion: Tensor<3>,
        frame_mask: Tensor<2>,
        noise: Tensor<3>,
    ) -> (Tensor<3>, LatentDistribution) {
        let dist = self.encode(motion, frame_mask.clone());
        let z = dist.sample(noise);
        (self.decode(z, frame_mask), dist)
    }
}
