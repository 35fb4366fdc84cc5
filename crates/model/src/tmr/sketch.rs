//! The Motion Retrieval baseline's query (supplementary, "Design Details of Competitors"):
//! TMR's text encoder beside the mapper's 2D trajectory and keypose encoders, whose
//! embeddings are concatenated with the text embedding.
//!
//! The text encoder's `μ` and `log σ²` `[B, 1, d]` and the 2D condition tokens `[B, 1, d_c]`
//! (trajectory, and keypose where the generator variant has one) are concatenated into
//! `[B, 1, 2d + k·d_c]`. A zero-initialised `Linear(2d + k·d_c → 2d)` adds its output to
//! `(μ, log σ²)`: the query starts as TMR's text latent and training moves it by the sketch.
//! The motion encoder and decoder are TMR's.

use burn::module::Module;
use burn::nn::{Initializer, Linear, LinearConfig};
use burn::prelude::*;

use super::{Tmr, TmrBatch, TmrLossConfig, TmrLossTerms};
use crate::control::{Conditions, FreshIds};
use crate::mapper::Mapper;
use crate::vae::LatentDistribution;

/// TMR with a text-and-sketch query (see the module docs).
#[derive(Module, Debug)]
pub struct SketchTmr {
    /// Text and motion encoders, motion decoder.
    pub tmr: Tmr,
    /// The 2D trajectory and keypose encoders (the mapper's architecture).
    pub sketch: Mapper,
    /// The zero-initialised fusion of the concatenation into `(μ, log σ²)`.
    pub fusion: Linear,
}

impl SketchTmr {
    /// Joins `tmr` and the 2D encoders `sketch` with a fresh (zero) fusion layer.
    pub fn new(tmr: Tmr, sketch: Mapper, device: &Device) -> Self {
        let d = tmr.text_encoder.tokens.dims()[1];
        let d_c = sketch.trajectory.token.dims()[1];
        let k = 1 + usize::from(sketch.keypose.is_some());
        let fusion = LinearConfig::new(2 * d + k * d_c, 2 * d)
            .with_initializer(Initializer::Zeros)
            .init(device);
        Self {
            tmr,
            sketch,
            fusion,
        }
    }

    /// A trainable copy on `device` (fresh parameter ids, so that it shares no ids with the
    /// frozen runs its weights came from).
    pub fn trainable(self, device: &Device) -> Self {
        self.to_device(device).map(&mut FreshIds).train()
    }

    /// The query's Gaussian from text token states `[B, L, H]` over `token_mask` `[B, L]` and
    /// the 2D conditions `c` (`(x, y, 1)` channels): `μ` and `log σ²` `[B, 1, d]`.
    pub fn encode_query(
        &self,
        tokens: Tensor<3>,
        token_mask: Tensor<2>,
        c: &Conditions,
    ) -> LatentDistribution {
        let text = self.tmr.text_encoder.forward(tokens, token_mask);
        let sketch = self.sketch.encode(c);
        let mut parts = vec![text.mean.clone(), text.log_var.clone(), sketch.trajectory];
        parts.extend(sketch.keypose);
        let shift = self.fusion.forward(Tensor::cat(parts, 2));
        let d = text.mean.dims()[2];
        LatentDistribution {
            mean: text.mean + shift.clone().narrow(2, 0, d),
            log_var: text.log_var + shift.narrow(2, d, d),
        }
    }

    /// Retrieval embeddings of queries (the means), `[B, d]`.
    pub fn embed_queries(
        &self,
        tokens: Tensor<3>,
        token_mask: Tensor<2>,
        c: &Conditions,
    ) -> Tensor<2> {
        self.encode_query(tokens, token_mask, c).mean.squeeze_dim(1)
    }

    /// TMR's objective with the sketch query in the text's place (`batch.tokens` are the
    /// query's text, `c` its 2D conditions).
    pub fn loss(&self, config: &TmrLossConfig, batch: &TmrBatch, c: &Conditions) -> TmrLossTerms {
        let query = self.encode_query(batch.tokens.clone(), batch.token_mask.clone(), c);
        config.loss_of_query(&self.tmr, query, batch)
    }
}
