//! The T2M co-embedding encoders, `TextEncoderBiGRUCo` and `MotionEncoderBiGRUCo`: an input
//! projection, a bidirectional GRU from a learned initial state over the valid steps, and
//! `Linear → LayerNorm → LeakyReLU → Linear` on the two final states. The text encoder also
//! adds a projection of the part-of-speech one-hots to the word vectors first.

use burn::module::Param;
use burn::nn::{Initializer, LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::prelude::*;
use burn::tensor::activation::leaky_relu;

use super::gru::BiGru;
use super::movement::LEAKY_SLOPE;
use crate::error::{ModelError, Result};

/// `output_net`: `Linear(2H → H)`, LayerNorm, LeakyReLU, `Linear(H → O)` (official indices
/// 0, 1, 3).
#[derive(Module, Debug)]
pub struct OutputNet {
    /// `output_net.0`.
    pub linear_in: Linear,
    /// `output_net.1`.
    pub norm: LayerNorm,
    /// `output_net.3`.
    pub linear_out: Linear,
}

impl OutputNet {
    fn init(hidden: usize, output: usize, device: &Device) -> Self {
        Self {
            linear_in: LinearConfig::new(2 * hidden, hidden).init(device),
            norm: LayerNormConfig::new(hidden).init(device),
            linear_out: LinearConfig::new(hidden, output).init(device),
        }
    }

    fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        let x = leaky_relu(self.norm.forward(self.linear_in.forward(x)), LEAKY_SLOPE);
        self.linear_out.forward(x)
    }
}

/// Sizes of a [`CoEncoder`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoEncoderShape {
    /// Input width per step (word vectors 300, movement codes 512).
    pub d_input: usize,
    /// Part-of-speech classes added to the input (15 for text; `None` for motion).
    pub pos_classes: Option<usize>,
    /// GRU width per direction (text 512, motion 1024).
    pub hidden: usize,
    /// Embedding width (512).
    pub output: usize,
}

/// A co-embedding encoder: `[B, L, D]` (and one-hots `[B, L, P]` for text) → `[B, O]`.
#[derive(Module, Debug)]
pub struct CoEncoder {
    /// Part-of-speech projection `[P → D]` (text only).
    pub pos_emb: Option<Linear>,
    /// Input projection `[D → H]`.
    pub input_emb: Linear,
    /// Learned initial state `[2, 1, H]`.
    pub hidden: Param<Tensor<3>>,
    /// The GRU.
    pub gru: BiGru,
    /// The head on `[h_fwd; h_bwd]`.
    pub output_net: OutputNet,
}

impl CoEncoder {
    /// An encoder of `shape`, initialised as the official code does (its initial state ~ N(0, 1)).
    pub fn init(shape: CoEncoderShape, device: &Device) -> Self {
        let CoEncoderShape {
            d_input,
            pos_classes,
            hidden,
            output,
        } = shape;
        Self {
            pos_emb: pos_classes.map(|p| LinearConfig::new(p, d_input).init(device)),
            input_emb: LinearConfig::new(d_input, hidden).init(device),
            hidden: Initializer::Normal {
                mean: 0.0,
                std: 1.0,
            }
            .init([2, 1, hidden], device),
            gru: BiGru::init(hidden, hidden, device),
            output_net: OutputNet::init(hidden, output, device),
        }
    }

    /// Embeddings `[B, O]` of `x` `[B, L, D]` whose rows have `lengths` valid steps (each in
    /// `1..=L`); `pos` `[B, L, P]` is given exactly when the encoder has `pos_emb`.
    pub fn forward(
        &self,
        x: Tensor<3>,
        pos: Option<Tensor<3>>,
        lengths: &[usize],
    ) -> Result<Tensor<2>> {
        let [b, l, _] = x.dims();
        if lengths.len() != b || lengths.iter().any(|&n| n == 0 || n > l) {
            return Err(ModelError::Config(format!(
                "T2M encoder: {b} lengths in 1..={l} expected, got {lengths:?}"
            )));
        }
        let x = match (&self.pos_emb, pos) {
            (Some(proj), Some(pos)) => x + proj.forward(pos),
            (None, None) => x,
            _ => {
                return Err(ModelError::Config(
                    "T2M encoder: part-of-speech one-hots go with the text encoder only".into(),
                ));
            }
        };
        let x = self.input_emb.forward(x);
        let [_, _, h] = self.hidden.dims();
        let h0 = self.hidden.val().expand([2, b, h]);
        Ok(self.output_net.forward(self.gru.forward(x, lengths, h0)))
    }
}
