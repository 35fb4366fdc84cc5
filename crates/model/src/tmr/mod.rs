//! TMR (Petrovich et al., ICCV 2023): text–motion retrieval through a shared latent space,
//! trained as a TEMOS VAE with a contrastive term. Sketch2Anim uses it to pick each training
//! motion's keypose segment (supplementary, "Dataset Processing") and bases its Motion
//! Retrieval baseline on it.
//!
//! - Two ACTOR-style encoders ([`ActorEncoder`]), one for motion features `[B, T, 263]` and
//!   one for the frozen text encoder's token states `[B, L, H]`: a per-token projection to
//!   `d`, two learned tokens (μ and log σ²) prepended, fixed sinusoidal positions, post-norm
//!   transformer blocks over the unmasked tokens; the first two outputs are the Gaussian's
//!   `μ` and `log σ²`, `[B, 1, d]`.
//! - A motion decoder ([`MotionDecoder`]): sinusoidal positions of the `T` frames as queries,
//!   the latent as a one-token memory, post-norm decoder blocks, a linear head to features;
//!   padded frames are zero.
//!
//! Retrieval compares the means (dropout off); training samples both latents ([`loss`]).

pub mod loss;
pub mod sketch;

use burn::module::Param;
use burn::nn::{
    Dropout, DropoutConfig, Initializer, Linear, LinearConfig, PositionalEncoding,
    PositionalEncodingConfig,
};
use burn::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{ModelError, Result};
use crate::init::xavier;
use crate::skip::{Block, NormPlacement, TransformerShape};
use crate::vae::LatentDistribution;

pub use loss::{TmrBatch, TmrLossConfig, TmrLossTerms};
pub use sketch::SketchTmr;

/// The `[tmr]` section: widths and depth shared by the three stacks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TmrConfig {
    /// Latent width `d`, feed-forward width, heads, layers of each stack, dropout.
    pub transformer: TransformerShape,
    /// Motion feature width (HumanML3D's 263).
    pub motion_features: usize,
    /// Longest sequence the sinusoidal table covers (frames + 2, or tokens + 2).
    pub max_positions: usize,
}

impl Default for TmrConfig {
    /// TMR's released model: d 256, ff 1024, 4 heads, 6 layers per stack, dropout 0.1.
    fn default() -> Self {
        Self {
            transformer: TransformerShape {
                d_model: 256,
                d_ff: 1024,
                heads: 4,
                layers: 6,
                dropout: 0.1,
                norm: NormPlacement::Post,
            },
            motion_features: motion::features::FEATURE_DIM,
            max_positions: 512,
        }
    }
}

impl TmrConfig {
    /// Checks the sizes; the message names the field.
    pub fn validate(&self) -> Result<()> {
        self.transformer.validate("tmr.transformer", false)?;
        if !self.transformer.d_model.is_multiple_of(2) {
            return Err(ModelError::Config(format!(
                "tmr.transformer.d_model {}: sinusoidal positions need an even width",
                self.transformer.d_model
            )));
        }
        if self.motion_features == 0 || self.max_positions < 3 {
            return Err(ModelError::Config(
                "tmr: motion_features must be positive and max_positions at least 3".into(),
            ));
        }
        Ok(())
    }

    /// A freshly initialised TMR reading text token states of width `text_features`.
    pub fn init(&self, text_features: usize, device: &Device) -> Tmr {
        Tmr {
            motion_encoder: self.encoder(self.motion_features, device),
            text_encoder: self.encoder(text_features, device),
            decoder: MotionDecoder {
                positions: self.positions(device),
                dropout: DropoutConfig::new(self.transformer.dropout).init(),
                blocks: self.blocks(true, device),
                head: linear(self.transformer.d_model, self.motion_features, device),
            },
        }
    }

    fn encoder(&self, features: usize, device: &Device) -> ActorEncoder {
        let d = self.transformer.d_model;
        ActorEncoder {
            projection: linear(features, d, device),
            tokens: Initializer::Normal {
                mean: 0.0,
                std: 1.0,
            }
            .init([2, d], device),
            positions: self.positions(device),
            dropout: DropoutConfig::new(self.transformer.dropout).init(),
            blocks: self.blocks(false, device),
        }
    }

    fn positions(&self, device: &Device) -> PositionalEncoding {
        PositionalEncodingConfig::new(self.transformer.d_model)
            .with_max_sequence_size(self.max_positions)
            .init(device)
    }

    fn blocks(&self, cross: bool, device: &Device) -> Vec<Block> {
        (0..self.transformer.layers)
            .map(|_| Block::new(&self.transformer, cross, device))
            .collect()
    }
}

fn linear(i: usize, o: usize, device: &Device) -> Linear {
    LinearConfig::new(i, o)
        .with_initializer(xavier())
        .init(device)
}

/// An ACTOR-style sequence encoder to a diagonal Gaussian.
#[derive(Module, Debug)]
pub struct ActorEncoder {
    /// `Linear(F → d)` per token.
    pub projection: Linear,
    /// The μ and log σ² tokens, `[2, d]`.
    pub tokens: Param<Tensor<2>>,
    /// Fixed sinusoids (Vaswani et al.), added after the tokens are prepended.
    pub positions: PositionalEncoding,
    /// Dropout after the positions.
    pub dropout: Dropout,
    /// Post-norm self-attention blocks.
    pub blocks: Vec<Block>,
}

impl ActorEncoder {
    /// `x` `[B, L, F]` with `valid` `[B, L]` (1 on real tokens) → μ and log σ², `[B, 1, d]`.
    pub fn forward(&self, x: Tensor<3>, valid: Tensor<2>) -> LatentDistribution {
        let [b, _, _] = x.dims();
        let device = x.device();
        let d = self.tokens.dims()[1];
        let tokens = self.tokens.val().unsqueeze::<3>().expand([b, 2, d]);
        let h = Tensor::cat(vec![tokens, self.projection.forward(x)], 1);
        let mut h = crate::kernels::dropout_layer(&self.dropout, self.positions.forward(h));
        let keep = Tensor::cat(vec![Tensor::ones([b, 2], &device), valid], 1);
        let pad = keep.lower_elem(0.5);
        for block in &self.blocks {
            h = block.forward(h, Some(&pad), None);
        }
        LatentDistribution {
            mean: h.clone().narrow(1, 0, 1),
            log_var: h.narrow(1, 1, 1),
        }
    }
}

/// The TEMOS motion decoder: frame positions attend to the latent.
#[derive(Module, Debug)]
pub struct MotionDecoder {
    /// Fixed sinusoids of the frames (the queries).
    pub positions: PositionalEncoding,
    /// Dropout after the positions.
    pub dropout: Dropout,
    /// Post-norm decoder blocks (self-attention, then cross-attention to the latent).
    pub blocks: Vec<Block>,
    /// `Linear(d → F)` per frame.
    pub head: Linear,
}

impl MotionDecoder {
    /// `z` `[B, 1, d]`, `valid` `[B, T]` → features `[B, T, F]`, zero on padded frames.
    pub fn forward(&self, z: Tensor<3>, valid: Tensor<2>) -> Tensor<3> {
        let [b, t] = valid.dims();
        let d = z.dims()[2];
        let queries = Tensor::zeros([b, t, d], &z.device());
        let mut h = crate::kernels::dropout_layer(&self.dropout, self.positions.forward(queries));
        let pad = valid.clone().lower_elem(0.5);
        for block in &self.blocks {
            h = block.forward(h, Some(&pad), Some(&z));
        }
        self.head.forward(h) * valid.unsqueeze_dim::<3>(2)
    }
}

/// TMR: motion and text encoders into one latent space, and the motion decoder.
#[derive(Module, Debug)]
pub struct Tmr {
    /// Motion features → latent.
    pub motion_encoder: ActorEncoder,
    /// Text token states → latent.
    pub text_encoder: ActorEncoder,
    /// Latent → motion features.
    pub decoder: MotionDecoder,
}

impl Tmr {
    /// Retrieval embeddings of motions `[B, T, 263]` over `valid` `[B, T]`: the means,
    /// `[B, d]`.
    pub fn embed_motions(&self, features: Tensor<3>, valid: Tensor<2>) -> Tensor<2> {
        self.motion_encoder
            .forward(features, valid)
            .mean
            .squeeze_dim(1)
    }

    /// Retrieval embeddings of texts, token states `[B, L, H]` over `valid` `[B, L]`: the
    /// means, `[B, d]`.
    pub fn embed_texts(&self, tokens: Tensor<3>, valid: Tensor<2>) -> Tensor<2> {
        self.text_encoder.forward(tokens, valid).mean.squeeze_dim(1)
    }
}

/// The rows of `x` `[N, d]` scaled to unit length (a zero row stays zero).
pub fn unit_rows(x: Tensor<2>) -> Tensor<2> {
    let norm = x.clone().powi_scalar(2).sum_dim(1).sqrt().clamp_min(1e-12);
    x / norm
}

/// Cosine similarities `[N, M]` between rows of `a` `[N, d]` and `b` `[M, d]`.
pub fn cosine_similarities(a: Tensor<2>, b: Tensor<2>) -> Tensor<2> {
    unit_rows(a).matmul(unit_rows(b).transpose())
}
