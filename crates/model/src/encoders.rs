//! Condition encoders: a learned token prepended to per-frame joint vectors, a transformer
//! masked to the frames that carry a condition, and the token's output as the condition
//! embedding `[B, 1, d]`. The trajectory encoder `E_tr` uses a skip stack; the keypose encoder
//! `E_k` a plain stack (the official code's shapes). 3D inputs carry `(x, y, z)` per joint;
//! 2D inputs `(x, y, 1)`.

use burn::module::Param;
use burn::nn::{Initializer, LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::prelude::*;
use motion::skeleton::JOINTS;
use serde::{Deserialize, Serialize};

use crate::error::{ModelError, Result};
use crate::init::xavier;
use crate::kernels;
use crate::skip::{Block, SkipTransformer, SkipTransformerConfig, TransformerShape};

/// Architecture of a [`ConditionEncoder`] (`[trajectory_encoder]`, `[keypose_encoder]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ConditionEncoderConfig {
    /// Channels per joint of the input (3).
    pub channels: usize,
    /// Long skips (trajectory encoder) or a plain stack (keypose encoder).
    pub skip: bool,
    /// Learned positions available (token + frames).
    pub max_positions: usize,
    /// The stack.
    pub transformer: TransformerShape,
}

impl Default for ConditionEncoderConfig {
    fn default() -> Self {
        Self {
            channels: 3,
            skip: true,
            max_positions: 500,
            transformer: TransformerShape::paper(),
        }
    }
}

impl ConditionEncoderConfig {
    /// The keypose encoder's default: a plain 6-layer stack.
    pub fn keypose() -> Self {
        Self {
            skip: false,
            transformer: TransformerShape {
                layers: 6,
                ..TransformerShape::paper()
            },
            ..Self::default()
        }
    }

    /// Checks sizes; `what` names the section.
    pub fn validate(&self, what: &str) -> Result<()> {
        self.transformer
            .validate(&format!("{what}.transformer"), self.skip)?;
        if self.channels == 0 || self.max_positions < 2 {
            return Err(ModelError::Config(format!(
                "{what}: channels > 0 and max_positions ≥ 2 expected"
            )));
        }
        Ok(())
    }

    /// A freshly initialised encoder.
    pub fn init(&self, device: &Device) -> ConditionEncoder {
        let d = self.transformer.d_model;
        let stack = if self.skip {
            Stack::Skip(SkipTransformerConfig::encoder(self.transformer).init(device))
        } else {
            Stack::Plain(PlainStack {
                blocks: (0..self.transformer.layers)
                    .map(|_| Block::new(&self.transformer, false, device))
                    .collect(),
                norm: LayerNormConfig::new(d).with_epsilon(1e-5).init(device),
            })
        };
        ConditionEncoder {
            embedding: LinearConfig::new(JOINTS * self.channels, d)
                .with_initializer(xavier())
                .init(device),
            token: Initializer::Normal {
                mean: 0.0,
                std: 1.0,
            }
            .init([1, d], device),
            positions: Initializer::Uniform { min: 0.0, max: 1.0 }
                .init([self.max_positions, d], device),
            stack,
            channels: self.channels,
        }
    }
}

/// Blocks without long skips, then a LayerNorm.
#[derive(Module, Debug)]
pub struct PlainStack {
    /// The blocks.
    pub blocks: Vec<Block>,
    /// Final norm.
    pub norm: LayerNorm,
}

/// The encoder's transformer. One value per encoder, so the size gap between the variants
/// costs nothing worth a box.
#[derive(Module, Debug)]
#[allow(clippy::large_enum_variant)]
pub enum Stack {
    /// Skip stack (final norm).
    Skip(SkipTransformer),
    /// Plain stack.
    Plain(PlainStack),
}

/// A condition encoder (see the module docs).
#[derive(Module, Debug)]
pub struct ConditionEncoder {
    /// `Linear(22·C → d)` per frame.
    pub embedding: Linear,
    /// The output token, `[1, d]`.
    pub token: Param<Tensor<2>>,
    /// Learned positions, `[max_positions, d]`.
    pub positions: Param<Tensor<2>>,
    /// The transformer.
    pub stack: Stack,
    /// `C`.
    pub channels: usize,
}

impl ConditionEncoder {
    /// The embedding of `values` `[B, N, 22, C]` where `mask` `[B, N, 22]` is 1 (entries
    /// outside it are zeroed; frames without any masked joint are not attended to) → `[B, 1, d]`.
    pub fn forward(&self, values: Tensor<4>, mask: Tensor<3>) -> Tensor<3> {
        let [b, n, j, c] = values.dims();
        let d = self.token.dims()[1];
        let x = (values * mask.clone().unsqueeze_dim::<4>(3)).reshape([b, n, j * c]);
        let x = kernels::linear(&self.embedding, x); // [B, N, d]
        let token: Tensor<3> = self.token.val().unsqueeze::<3>().expand([b, 1, d]);
        let x = Tensor::cat(vec![token, x], 1);
        let x = x + self
            .positions
            .val()
            .slice(s![0..n + 1, ..])
            .unsqueeze::<3>();
        let device = x.device();
        let frames = mask.sum_dim(2).reshape([b, n]); // [B, N]
        let valid = Tensor::cat(vec![Tensor::ones([b, 1], &device), frames], 1);
        let pad = valid.lower_equal_elem(0.0);
        let h = match &self.stack {
            Stack::Skip(s) => s.forward(x, Some(&pad), None, None).hidden,
            Stack::Plain(p) => {
                let mut h = x;
                for block in &p.blocks {
                    h = block.forward(h, Some(&pad), None);
                }
                p.norm.forward(h)
            }
        };
        h.slice(s![.., 0..1, ..])
    }
}
