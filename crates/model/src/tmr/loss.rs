//! TMR's training objective: TEMOS's reconstruction, KL and latent-matching terms plus a
//! symmetric InfoNCE between the text and motion latents whose negatives exclude pairs with
//! near-identical texts.
//!
//! Per batch of `B` (text, motion) pairs with sampled latents `z_T`, `z_M`:
//! - `recons`: SmoothL1 of the motions decoded from `z_T` and from `z_M` against the truth,
//!   on the normalised features of the real frames;
//! - `kl`: `KL(T‖M) + KL(M‖T) + KL(T‖N(0, I)) + KL(M‖N(0, I))`, each a mean over elements;
//! - `latent`: SmoothL1 between `z_T` and `z_M`;
//! - `contrastive`: `S = cos(z_T, z_M) / τ` `[B, B]`; an off-diagonal entry is dropped
//!   (its logit set to −10⁹) where the two texts' sentence embeddings score above `threshold`, with
//!   TMR's score `(1 + cos) / 2`; the loss is the mean of the row-wise and column-wise
//!   cross-entropies towards the diagonal.

use burn::prelude::*;
use burn::tensor::activation::log_softmax;
use serde::{Deserialize, Serialize};

use super::{Tmr, cosine_similarities};
use crate::error::{ModelError, Result};
use crate::losses::{masked_mean, smooth_l1};
use crate::vae::LatentDistribution;

/// The `[tmr_loss]` section: TMR's weights (its `lmd`) and contrastive settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TmrLossConfig {
    /// Weight of the reconstructions (1).
    pub recons: f64,
    /// Weight of the four KL terms (1e-5).
    pub kl: f64,
    /// Weight of the latent matching (1e-5).
    pub latent: f64,
    /// Weight of the InfoNCE term (0.1).
    pub contrastive: f64,
    /// InfoNCE temperature τ (0.1).
    pub temperature: f64,
    /// Negatives whose texts score above this, `(1 + cos) / 2` of their sentence
    /// embeddings, are left out (0.8, i.e. cos > 0.6).
    pub threshold: f64,
}

impl Default for TmrLossConfig {
    fn default() -> Self {
        Self {
            recons: 1.0,
            kl: 1e-5,
            latent: 1e-5,
            contrastive: 0.1,
            temperature: 0.1,
            threshold: 0.8,
        }
    }
}

/// One training batch of (text, motion) pairs.
#[derive(Debug, Clone)]
pub struct TmrBatch {
    /// Normalised motion features `[B, T, 263]`.
    pub motions: Tensor<3>,
    /// 1 on real frames, `[B, T]`.
    pub frames: Tensor<2>,
    /// The frozen text encoder's token states `[B, L, H]`.
    pub tokens: Tensor<3>,
    /// 1 on real tokens, `[B, L]`.
    pub token_mask: Tensor<2>,
    /// Unit sentence embeddings of the texts `[B, S]`, the negatives' filter; `None` keeps
    /// every negative (the sketch query, which tells apart motions of the same text).
    pub sentences: Option<Tensor<2>>,
}

/// The objective and its terms, each `[1]`.
#[derive(Debug, Clone)]
pub struct TmrLossTerms {
    /// The weighted sum.
    pub total: Tensor<1>,
    /// Both reconstructions.
    pub recons: Tensor<1>,
    /// The four KL terms.
    pub kl: Tensor<1>,
    /// SmoothL1 between the two latents.
    pub latent: Tensor<1>,
    /// Symmetric filtered InfoNCE.
    pub contrastive: Tensor<1>,
}

impl TmrLossTerms {
    /// The terms' names, in the order of [`Self::into_named`].
    pub const NAMES: [&'static str; 4] = ["recons", "kl", "latent", "contrastive"];

    /// The weighted sum and the named terms.
    pub fn into_named(self) -> (Tensor<1>, Vec<(&'static str, Tensor<1>)>) {
        let terms = [self.recons, self.kl, self.latent, self.contrastive];
        (self.total, Self::NAMES.into_iter().zip(terms).collect())
    }
}

impl TmrLossConfig {
    /// Checks ranges; the message names the field.
    pub fn validate(&self) -> Result<()> {
        let weights = [
            ("recons", self.recons),
            ("kl", self.kl),
            ("latent", self.latent),
            ("contrastive", self.contrastive),
        ];
        for (field, w) in weights {
            if !(w.is_finite() && w >= 0.0) {
                return Err(ModelError::Config(format!(
                    "tmr_loss.{field} {w}: expected a finite weight ≥ 0"
                )));
            }
        }
        if !(self.temperature.is_finite() && self.temperature > 0.0) {
            return Err(ModelError::Config(format!(
                "tmr_loss.temperature {}: expected τ > 0",
                self.temperature
            )));
        }
        if !(0.0..=1.0).contains(&self.threshold) {
            return Err(ModelError::Config(format!(
                "tmr_loss.threshold {}: expected a score in [0, 1]",
                self.threshold
            )));
        }
        Ok(())
    }

    /// The objective of `model` on `batch`, latents sampled with the device's generator.
    pub fn loss(&self, model: &Tmr, batch: &TmrBatch) -> TmrLossTerms {
        let text = model
            .text_encoder
            .forward(batch.tokens.clone(), batch.token_mask.clone());
        self.loss_of_query(model, text, batch)
    }

    /// The objective with `query` `[B, 1, d]` (μ, log σ²) in the place of the text
    /// encoder's Gaussian of `batch.tokens`.
    pub fn loss_of_query(
        &self,
        model: &Tmr,
        text: LatentDistribution,
        batch: &TmrBatch,
    ) -> TmrLossTerms {
        let motion = model
            .motion_encoder
            .forward(batch.motions.clone(), batch.frames.clone());
        let (z_text, z_motion) = (text.rsample(), motion.rsample());
        let decoded = |z: Tensor<3>| model.decoder.forward(z, batch.frames.clone());
        let recons = [decoded(z_text.clone()), decoded(z_motion.clone())]
            .map(|m| masked_mean(smooth_l1(m, batch.motions.clone()), &batch.frames))
            .into_iter()
            .reduce(|a, b| a + b)
            .expect("two reconstructions");
        let kl = text.kl_to(&motion) + motion.kl_to(&text) + text.kl() + motion.kl();
        let latent = smooth_l1(z_text.clone(), z_motion.clone()).mean();
        let contrastive = self.info_nce(
            z_text.squeeze_dim(1),
            z_motion.squeeze_dim(1),
            batch.sentences.clone(),
        );
        let total = recons.clone().mul_scalar(self.recons)
            + kl.clone().mul_scalar(self.kl)
            + latent.clone().mul_scalar(self.latent)
            + contrastive.clone().mul_scalar(self.contrastive);
        TmrLossTerms {
            total,
            recons,
            kl,
            latent,
            contrastive,
        }
    }

    /// Symmetric InfoNCE of paired latents `[B, d]` with the negatives of near-identical
    /// texts (unit sentence embeddings `[B, S]`, where given) left out; `[1]`.
    pub fn info_nce(
        &self,
        text: Tensor<2>,
        motion: Tensor<2>,
        sentences: Option<Tensor<2>>,
    ) -> Tensor<1> {
        let [b, _] = text.dims();
        let device = text.device();
        let logits = cosine_similarities(text, motion).div_scalar(self.temperature);
        let eye = Tensor::<2>::eye(b, &device);
        let logits = match sentences {
            Some(s) => {
                let same_text = s.clone().matmul(s.transpose());
                // the diagonal is the positive, whatever its score
                let dropped = (same_text - eye.clone())
                    .greater_elem(2.0 * self.threshold - 1.0)
                    .bool_and(eye.clone().lower_elem(0.5));
                // −∞ in effect; finite so that the masked products below stay 0, not NaN
                logits.mask_fill(dropped, -1e9)
            }
            None => logits,
        };
        let positive = |log_p: Tensor<2>| -(log_p * eye.clone()).sum().div_scalar(b as f64);
        (positive(log_softmax(logits.clone(), 1)) + positive(log_softmax(logits, 0)))
            .div_scalar(2.0)
    }
}
