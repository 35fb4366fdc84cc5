//! The T2M evaluator of Guo et al. (CVPR 2022), the standard text–motion embedding every
//! HumanML3D paper reports FID, R-precision, MM-Dist and Diversity with (humanml3d spec §4):
//!
//! - [`movement`]: `MovementConvEncoder` (features `[B, T, 259]` → codes `[B, T/4, 512]`) and
//!   the decoder used only to pretrain it;
//! - [`co_encoder`]: `MotionEncoderBiGRUCo` and `TextEncoderBiGRUCo` → `[B, 512]`;
//! - [`gru`]: the bidirectional GRU with PyTorch's semantics over packed lengths;
//! - [`official`]: loading `text_mot_match/model/finest.tar`.
//!
//! Motion input is the evaluator-normalised 263-dim features without the 4 foot contacts,
//! zero past each length; text input is GloVe word vectors and part-of-speech one-hots
//! (`sos`, up to 20 tokens, `eos`, `unk` padding to 22).

pub mod co_encoder;
pub mod gru;
pub mod movement;
pub mod official;

use burn::prelude::*;

pub use co_encoder::{CoEncoder, CoEncoderShape};
pub use movement::{MovementDecoder, MovementEncoder};

use crate::error::{ModelError, Result};

/// Frames per movement code (the two stride-2 convolutions).
pub const UNIT_LENGTH: usize = 4;

/// Sizes of the evaluator (`[evaluator.shape]`); [`T2mShape::official`] (the default) is the
/// released one.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct T2mShape {
    /// Motion features read (263 − 4 foot contacts).
    pub d_pose: usize,
    /// Movement encoder hidden and output width.
    pub movement: usize,
    /// Motion GRU width.
    pub motion_hidden: usize,
    /// Word vector width.
    pub d_word: usize,
    /// Part-of-speech classes.
    pub pos_classes: usize,
    /// Text GRU width.
    pub text_hidden: usize,
    /// Co-embedding width.
    pub embedding: usize,
    /// Movement encoder dropout (training only).
    pub dropout: f64,
}

impl Default for T2mShape {
    fn default() -> Self {
        Self::official()
    }
}

impl T2mShape {
    /// The released evaluator: 259, 512, 1024, 300, 15, 512, 512, dropout 0.2.
    pub fn official() -> Self {
        Self {
            d_pose: 259,
            movement: 512,
            motion_hidden: 1024,
            d_word: 300,
            pos_classes: 15,
            text_hidden: 512,
            embedding: 512,
            dropout: 0.2,
        }
    }
}

/// What `train-evaluator` trains: the evaluator and the movement decoder its movement encoder
/// is pretrained with.
#[derive(Module, Debug)]
pub struct T2mTraining {
    /// The evaluator.
    pub evaluator: T2mEvaluator,
    /// The movement decoder (pretraining only).
    pub decoder: MovementDecoder,
}

/// The pretraining terms of the movement autoencoder on features `[B, T, D]` with a frame
/// mask `[B, T]` (T a multiple of 4): masked mean |x̂ − x|, mean |code|, and the mean
/// |code_{s+1} − code_s| over the valid codes (the official recipe's L1, sparsity and
/// smoothness terms).
pub struct MovementTerms {
    /// Reconstruction L1.
    pub reconstruction: Tensor<1>,
    /// Code magnitude.
    pub sparsity: Tensor<1>,
    /// Code change between neighbouring steps.
    pub smoothness: Tensor<1>,
}

impl T2mTraining {
    /// A randomly initialised evaluator of `shape` and its decoder.
    pub fn init(shape: T2mShape, device: &Device) -> Self {
        Self {
            evaluator: T2mEvaluator::init(shape, device),
            decoder: MovementDecoder::init(shape.movement, shape.movement, shape.d_pose, device),
        }
    }

    /// The [`MovementTerms`] of `features` `[B, T, D]` with `mask` `[B, T]` (T a multiple
    /// of 4, at least 8).
    pub fn movement_terms(&self, features: Tensor<3>, mask: Tensor<2>) -> MovementTerms {
        let [b, t, d] = features.dims();
        let codes = self.evaluator.movement.forward(features.clone());
        let rec = self.decoder.forward(codes.clone());
        let m3: Tensor<3> = mask.clone().unsqueeze_dim(2);
        let frames = mask.clone().sum().clamp_min(1.0);
        let reconstruction = ((rec - features).abs() * m3).sum() / (frames.clone() * d as f64);
        // a code is valid where all four of its frames are
        let steps = t / UNIT_LENGTH;
        let code_mask: Tensor<3> = mask.reshape([b, steps, UNIT_LENGTH]).min_dim(2);
        let width = codes.dims()[2] as f64;
        let n_codes = code_mask.clone().sum().clamp_min(1.0);
        let sparsity = (codes.clone().abs() * code_mask.clone()).sum() / (n_codes * width);
        let pair_mask =
            code_mask.clone().slice(s![.., 1.., ..]) * code_mask.slice(s![.., ..steps - 1, ..]);
        let change =
            (codes.clone().slice(s![.., 1.., ..]) - codes.slice(s![.., ..steps - 1, ..])).abs();
        let n_pairs = pair_mask.clone().sum().clamp_min(1.0);
        let smoothness = (change * pair_mask).sum() / (n_pairs * width);
        MovementTerms {
            reconstruction,
            sparsity,
            smoothness,
        }
    }
}

/// The three networks of the evaluator.
#[derive(Module, Debug)]
pub struct T2mEvaluator {
    /// `movement_encoder`.
    pub movement: MovementEncoder,
    /// `motion_encoder`.
    pub motion: CoEncoder,
    /// `text_encoder`.
    pub text: CoEncoder,
}

impl T2mEvaluator {
    /// A randomly initialised evaluator of `shape`.
    pub fn init(shape: T2mShape, device: &Device) -> Self {
        let motion = CoEncoderShape {
            d_input: shape.movement,
            pos_classes: None,
            hidden: shape.motion_hidden,
            output: shape.embedding,
        };
        let text = CoEncoderShape {
            d_input: shape.d_word,
            pos_classes: Some(shape.pos_classes),
            hidden: shape.text_hidden,
            output: shape.embedding,
        };
        Self {
            movement: MovementEncoder::init(
                shape.d_pose,
                shape.movement,
                shape.movement,
                shape.dropout,
                device,
            ),
            motion: CoEncoder::init(motion, device),
            text: CoEncoder::init(text, device),
        }
    }

    /// Motion embeddings `[B, O]` of movement codes `[B, S, 512]`, rows valid for
    /// `lengths` frames (each ≥ 4; `⌊len/4⌋` codes are read, as the official wrapper does).
    pub fn embed_codes(&self, codes: Tensor<3>, lengths: &[usize]) -> Result<Tensor<2>> {
        let steps: Vec<usize> = lengths.iter().map(|&n| n / UNIT_LENGTH).collect();
        self.motion.forward(codes, None, &steps)
    }

    /// Motion embeddings `[B, O]` of evaluator-normalised features `[B, T, 259]` (zero past
    /// each row's `lengths`, T a multiple of 4).
    pub fn embed_motion(&self, features: Tensor<3>, lengths: &[usize]) -> Result<Tensor<2>> {
        let [_, t, _] = features.dims();
        if t % UNIT_LENGTH != 0 {
            return Err(ModelError::Config(format!(
                "T2M motion input: frames a multiple of {UNIT_LENGTH} expected, got {t}"
            )));
        }
        self.embed_codes(self.movement.forward(features), lengths)
    }

    /// Text embeddings `[B, O]` of word vectors `[B, L, 300]` and part-of-speech one-hots
    /// `[B, L, 15]`, rows valid for `lengths` tokens (`sos` and `eos` included).
    pub fn embed_text(
        &self,
        words: Tensor<3>,
        pos: Tensor<3>,
        lengths: &[usize],
    ) -> Result<Tensor<2>> {
        self.text.forward(words, Some(pos), lengths)
    }
}

/// The official matching loss: `mean((1 − y) d² + y · max(margin − d, 0)²)` with `d = |t − m|`,
/// over the true pairs (`y = 0`) and over texts against the motions shifted by `shift` rows
/// (`y = 1`); `text`, `motion` `[B, O]`, `shift` in `1..B`. Returns `(positive, negative)`.
pub fn contrastive_loss(
    text: Tensor<2>,
    motion: Tensor<2>,
    margin: f64,
    shift: usize,
) -> (Tensor<1>, Tensor<1>) {
    let [b, _] = motion.dims();
    let squared = |a: Tensor<2>, m: Tensor<2>| (a - m).powi_scalar(2).sum_dim(1);
    let positive = squared(text.clone(), motion.clone()).mean();
    let s = shift % b;
    let shifted = Tensor::cat(
        vec![motion.clone().slice(s![s.., ..]), motion.slice(s![..s, ..])],
        0,
    );
    // a floor under the square root keeps its gradient finite at d = 0
    let d = (squared(text, shifted) + 1e-12).sqrt();
    let negative = (d.neg() + margin).clamp_min(0.0).powi_scalar(2).mean();
    (positive, negative)
}
