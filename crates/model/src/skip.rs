//! The skip transformer: a stack of transformer blocks (post-norm by default, or pre-norm) with
//! U-Net style long skips, shared by the motion VAE, the denoiser, the ControlNet, the keypose
//! adapter and the trajectory encoder.
//!
//! With `L = 2n + 1` layers there are `n` input blocks, one middle block and `n` output blocks.
//! Each output block first merges the current hidden state with the output of its mirror input
//! block (`Linear(2d → d)` of the concatenation). The forward pass exposes every block's
//! output and accepts one additive residual per block (ControlNet injection).

use crate::attention::{FeedForward, MultiHeadAttention};
use crate::error::{ModelError, Result};
use crate::init::xavier;
use crate::kernels::{self, dropout_layer};
use burn::module::Param;
use burn::nn::{
    Dropout, DropoutConfig, Initializer, LayerNorm, LayerNormConfig, Linear, LinearConfig,
};
use burn::prelude::*;
use serde::{Deserialize, Serialize};

/// Width, depth and regularisation of one transformer stack (a config section).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TransformerShape {
    /// Token width `d`.
    pub d_model: usize,
    /// Hidden width of the feed-forward layers.
    pub d_ff: usize,
    /// Attention heads (`d_model` must be a multiple).
    pub heads: usize,
    /// Blocks; odd for skip stacks.
    pub layers: usize,
    /// Dropout on attention weights and residual branches.
    pub dropout: f64,
    /// Where each block's LayerNorms sit.
    #[serde(default)]
    pub norm: NormPlacement,
}

/// Where a block's LayerNorms sit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum NormPlacement {
    /// After each residual add, `x = LN(x + f(x))` (the official code's default,
    /// `normalize_before = False`; the paper does not say).
    #[default]
    Post,
    /// Before each sub-layer, `x = x + f(LN(x))` (the official code's `normalize_before =
    /// True`): the residual stream is never normalised inside the stack, which trains faster
    /// in short runs.
    Pre,
}

impl TransformerShape {
    /// The paper's stack: d 256, ff 1024, 4 heads, 9 layers, dropout 0.1.
    pub fn paper() -> Self {
        Self {
            d_model: 256,
            d_ff: 1024,
            heads: 4,
            layers: 9,
            dropout: 0.1,
            norm: NormPlacement::Post,
        }
    }

    /// Checks the shape; `what` names the config section in the message.
    pub fn validate(&self, what: &str, skip: bool) -> Result<()> {
        if self.d_model == 0 || self.d_ff == 0 || self.heads == 0 || self.layers == 0 {
            return Err(ModelError::Config(format!(
                "{what}: every size must be positive"
            )));
        }
        if !self.d_model.is_multiple_of(self.heads) {
            return Err(ModelError::Config(format!(
                "{what}: d_model {} is not a multiple of heads {}",
                self.d_model, self.heads
            )));
        }
        if skip && self.layers.is_multiple_of(2) {
            return Err(ModelError::Config(format!(
                "{what}: a skip stack needs an odd number of layers, found {}",
                self.layers
            )));
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return Err(ModelError::Config(format!(
                "{what}: dropout {} is not in [0, 1)",
                self.dropout
            )));
        }
        Ok(())
    }
}

impl Default for TransformerShape {
    fn default() -> Self {
        Self::paper()
    }
}

/// Initial values of a learned position table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum PositionInit {
    /// U(0, 1) in every entry (the official code).
    #[default]
    Uniform,
    /// The sinusoidal table of Vaswani et al. (`sin`/`cos` of `p / 10000^(2i/d)`), still
    /// trained: frames start distinguishable, which speeds up short CPU runs.
    Sinusoidal,
}

impl PositionInit {
    /// A learned table `[n, d]`.
    pub fn table(self, n: usize, d: usize, device: &Device) -> Param<Tensor<2>> {
        match self {
            PositionInit::Uniform => {
                Initializer::Uniform { min: 0.0, max: 1.0 }.init([n, d], device)
            }
            PositionInit::Sinusoidal => {
                let data: Vec<f32> = (0..n * d)
                    .map(|k| {
                        let (p, i) = ((k / d) as f64, k % d);
                        let f = p / 10_000f64.powf((i - i % 2) as f64 / d as f64);
                        (if i % 2 == 0 { f.sin() } else { f.cos() }) as f32
                    })
                    .collect();
                Param::from_tensor(Tensor::from_data(TensorData::new(data, [n, d]), device))
            }
        }
    }
}

/// Cross-attention sub-layer of a decoder block.
#[derive(Module, Debug)]
pub struct CrossAttention {
    /// Attention from the tokens (queries) to the memory (keys, values).
    pub attention: MultiHeadAttention,
    /// Its LayerNorm (after the residual add, or before the sub-layer).
    pub norm: LayerNorm,
}

/// One block: self-attention, optional cross-attention to a memory, feed-forward; each
/// sub-layer is `x = LN(x + Dropout(f(x)))` (post-norm) or `x = x + Dropout(f(LN(x)))`
/// (pre-norm; the memory is not normalised).
#[derive(Module, Debug)]
pub struct Block {
    /// Self-attention over the tokens.
    pub self_attention: MultiHeadAttention,
    /// Norm of the self-attention sub-layer.
    pub norm_self: LayerNorm,
    /// Cross-attention (decoder blocks only).
    pub cross: Option<CrossAttention>,
    /// Feed-forward network (GELU).
    pub feed_forward: FeedForward,
    /// Norm of the feed-forward sub-layer.
    pub norm_ff: LayerNorm,
    /// Dropout on the residual branches.
    pub dropout: Dropout,
    /// Where the norms sit.
    #[module(skip)]
    pub placement: NormPlacement,
}

pub(crate) fn attention(shape: &TransformerShape, device: &Device) -> MultiHeadAttention {
    MultiHeadAttention::new(shape.d_model, shape.heads, shape.dropout, device)
}

pub(crate) fn norm(d: usize, device: &Device) -> LayerNorm {
    LayerNormConfig::new(d).with_epsilon(1e-5).init(device)
}

impl Block {
    /// A block of `shape`, with cross-attention when `cross`.
    pub fn new(shape: &TransformerShape, cross: bool, device: &Device) -> Self {
        Self {
            self_attention: attention(shape, device),
            norm_self: norm(shape.d_model, device),
            cross: cross.then(|| CrossAttention {
                attention: attention(shape, device),
                norm: norm(shape.d_model, device),
            }),
            feed_forward: FeedForward::new(shape.d_model, shape.d_ff, shape.dropout, device),
            norm_ff: norm(shape.d_model, device),
            dropout: DropoutConfig::new(shape.dropout).init(),
            placement: shape.norm,
        }
    }

    /// One sub-layer `f` on `x` with its norm and the residual add, in this block's placement.
    fn sublayer(
        &self,
        x: Tensor<3>,
        norm: &LayerNorm,
        f: impl FnOnce(Tensor<3>) -> Tensor<3>,
    ) -> Tensor<3> {
        match self.placement {
            NormPlacement::Post => norm.forward(x.clone() + dropout_layer(&self.dropout, f(x))),
            NormPlacement::Pre => x.clone() + dropout_layer(&self.dropout, f(norm.forward(x))),
        }
    }

    /// `x`: `[B, S, d]`; `mask_pad`: `[B, S]`, true on keys to ignore; `memory`: `[B, M, d]`
    /// for decoder blocks. Returns `[B, S, d]`.
    pub fn forward(
        &self,
        x: Tensor<3>,
        mask_pad: Option<&Tensor<2, Bool>>,
        memory: Option<&Tensor<3>>,
    ) -> Tensor<3> {
        let x = self.sublayer(x, &self.norm_self, |h| {
            self.self_attention.forward(h, None, mask_pad)
        });
        let x = match (&self.cross, memory) {
            (Some(cross), Some(memory)) => self.sublayer(x, &cross.norm, |h| {
                cross.attention.forward(h, Some(memory), None)
            }),
            _ => x,
        };
        self.sublayer(x, &self.norm_ff, |h| self.feed_forward.forward(h))
    }
}

/// A skip stack: its shape, whether blocks cross-attend to a memory, and whether a final
/// LayerNorm follows.
#[derive(Debug, Clone, Copy)]
pub struct SkipTransformerConfig {
    /// Widths and depth.
    pub shape: TransformerShape,
    /// Decoder blocks (cross-attention to a memory).
    pub cross_attention: bool,
    /// A LayerNorm on the final hidden state.
    pub final_norm: bool,
}

impl SkipTransformerConfig {
    /// An encoder stack (self-attention only) with a final norm.
    pub fn encoder(shape: TransformerShape) -> Self {
        Self {
            shape,
            cross_attention: false,
            final_norm: true,
        }
    }

    /// A decoder stack (cross-attention to a memory) with a final norm.
    pub fn decoder(shape: TransformerShape) -> Self {
        Self {
            shape,
            cross_attention: true,
            final_norm: true,
        }
    }

    /// Builds the stack. `shape.layers` must be odd (see [`TransformerShape::validate`]).
    pub fn init(&self, device: &Device) -> SkipTransformer {
        let n = self.shape.layers / 2;
        let d = self.shape.d_model;
        let block = || Block::new(&self.shape, self.cross_attention, device);
        SkipTransformer {
            input_blocks: (0..n).map(|_| block()).collect(),
            middle: Some(block()),
            output_blocks: (0..n).map(|_| block()).collect(),
            merges: (0..n)
                .map(|_| {
                    LinearConfig::new(2 * d, d)
                        .with_initializer(xavier())
                        .init(device)
                })
                .collect(),
            norm: self.final_norm.then(|| norm(d, device)),
        }
    }
}

/// What a skip stack returns.
#[derive(Debug, Clone)]
pub struct SkipOutput {
    /// The last block's output, after the final norm if there is one, `[B, S, d]`.
    pub hidden: Tensor<3>,
    /// Every block's output in order (input blocks, middle, output blocks), each after its
    /// residual was added and before the final norm; `L` tensors `[B, S, d]`.
    pub blocks: Vec<Tensor<3>>,
}

/// The skip stack (see the module docs).
#[derive(Module, Debug)]
pub struct SkipTransformer {
    /// The `n` blocks before the middle one.
    pub input_blocks: Vec<Block>,
    /// The middle block (absent in a stack truncated before it).
    pub middle: Option<Block>,
    /// The `n` blocks after it.
    pub output_blocks: Vec<Block>,
    /// `Linear(2d → d)` merging each output block's input with its mirror's output.
    pub merges: Vec<Linear>,
    /// Optional final LayerNorm.
    pub norm: Option<LayerNorm>,
}

impl SkipTransformer {
    /// Number of blocks `L`.
    pub fn layers(&self) -> usize {
        self.input_blocks.len() + usize::from(self.middle.is_some()) + self.output_blocks.len()
    }

    /// The stack's first `blocks` blocks in forward order (input blocks, middle, output
    /// blocks with their merges), without the final norm: what a ControlNet branch of that
    /// depth copies.
    pub fn truncated(mut self, blocks: usize) -> Self {
        let n = self.input_blocks.len();
        self.input_blocks.truncate(blocks.min(n));
        if blocks <= n {
            self.middle = None;
        }
        let outputs = blocks.saturating_sub(n + 1);
        self.output_blocks.truncate(outputs);
        self.merges.truncate(outputs);
        self.norm = None;
        self
    }

    /// Runs the stack.
    ///
    /// - `x`: `[B, S, d]` tokens;
    /// - `mask_pad`: `[B, S]`, true on tokens that must not be attended to;
    /// - `memory`: `[B, M, d]` for decoder stacks;
    /// - `residuals`: up to `L` tensors `[B, S, d]`; residual `i` is added right after block
    ///   `i` (the skip stack keeps the sum); blocks past the last residual get none.
    pub fn forward(
        &self,
        x: Tensor<3>,
        mask_pad: Option<&Tensor<2, Bool>>,
        memory: Option<&Tensor<3>>,
        residuals: Option<&[Tensor<3>]>,
    ) -> SkipOutput {
        let mut blocks = Vec::with_capacity(self.layers());
        let add = |i: usize, h: Tensor<3>| match residuals.and_then(|r| r.get(i)) {
            Some(r) => h + r.clone(),
            None => h,
        };
        let mut h = x;
        for block in &self.input_blocks {
            h = add(blocks.len(), block.forward(h, mask_pad, memory));
            blocks.push(h.clone());
        }
        if let Some(middle) = &self.middle {
            h = add(blocks.len(), middle.forward(h, mask_pad, memory));
            blocks.push(h.clone());
        }
        let n = self.input_blocks.len();
        for (k, (block, merge)) in self.output_blocks.iter().zip(&self.merges).enumerate() {
            let skip = blocks[n - 1 - k].clone();
            h = kernels::linear(merge, Tensor::cat(vec![h, skip], 2));
            h = add(blocks.len(), block.forward(h, mask_pad, memory));
            blocks.push(h.clone());
        }
        let hidden = match &self.norm {
            Some(norm) => norm.forward(h),
            None => h,
        };
        SkipOutput { hidden, blocks }
    }
}
