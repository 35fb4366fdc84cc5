//! Multi-head attention and the position-wise feed-forward network of the skip-transformer's
//! blocks, on the fused [`kernels`](crate::kernels).
//!
//! The parameters carry burn-nn's names (`query`, `key`, `value`, `output`; `linear_inner`,
//! `linear_outer`) and initialisation order, so checkpoints written with burn-nn's modules load
//! unchanged. What differs is the work per call: one projection for the self-attention's
//! queries, keys and values (the three weights concatenated), the `1/√d_k` scale on the queries
//! instead of the scores, the fused softmax and dropout, and exact GELU in one pass.

use burn::module::Module;
use burn::nn::{Dropout, DropoutConfig, Linear, LinearConfig};
use burn::prelude::*;

use crate::init::xavier;
use crate::kernels;

/// Score given to masked keys before the softmax (burn-nn's `min_float`).
const MASKED: f32 = -1.0e4;

/// Multi-head scaled dot-product attention with dropout on the attention weights.
#[derive(Module, Debug)]
pub struct MultiHeadAttention {
    /// Query projection, `[d, d]`.
    pub query: Linear,
    /// Key projection, `[d, d]`.
    pub key: Linear,
    /// Value projection, `[d, d]`.
    pub value: Linear,
    /// Output projection, `[d, d]`.
    pub output: Linear,
    /// Dropout on the attention weights.
    pub dropout: Dropout,
    /// Number of heads (divides `d`).
    #[module(skip)]
    pub heads: usize,
}

/// `x @ [W₁ … Wₙ] + [b₁ … bₙ]`: several projections of one input `[B, S, d]` as one matmul,
/// `[B, S, n·d]`.
fn project(x: Tensor<3>, layers: &[&Linear]) -> Tensor<3> {
    let [b, s, d] = x.dims();
    let weight = Tensor::cat(layers.iter().map(|l| l.weight.val()).collect(), 1);
    let out = kernels::matmul(x.reshape([b * s, d]), weight);
    let bias: Vec<_> = layers
        .iter()
        .filter_map(|l| l.bias.as_ref())
        .map(|b| b.val())
        .collect();
    let out = match bias.len() == layers.len() {
        true => out + Tensor::cat(bias, 0).unsqueeze::<2>(),
        false => out,
    };
    let width = out.dims()[1];
    out.reshape([b, s, width])
}

impl MultiHeadAttention {
    /// `d`-wide attention with `heads` heads, Xavier-initialised, dropout `p` on the weights.
    pub fn new(d: usize, heads: usize, p: f64, device: &Device) -> Self {
        let linear = || {
            LinearConfig::new(d, d)
                .with_initializer(xavier())
                .init(device)
        };
        Self {
            query: linear(),
            key: linear(),
            value: linear(),
            output: linear(),
            dropout: DropoutConfig::new(p).init(),
            heads,
        }
    }

    /// `[B, S, n·d]` → `n` tensors `[B, H, S, d / H]`.
    fn split_heads(&self, x: Tensor<3>, n: usize) -> Vec<Tensor<4>> {
        let [b, s, width] = x.dims();
        let dk = width / n / self.heads;
        let x = x.reshape([b, s, n * self.heads, dk]).swap_dims(1, 2);
        x.chunk(n, 1)
    }

    /// Attention of `x` (`[B, S, d]`) to `memory` (`[B, M, d]`; `x` itself when `None`), with
    /// `mask_pad` (`[B, M]`, true on keys to ignore). Returns `[B, S, d]`.
    pub fn forward(
        &self,
        x: Tensor<3>,
        memory: Option<&Tensor<3>>,
        mask_pad: Option<&Tensor<2, Bool>>,
    ) -> Tensor<3> {
        let [b, s, d] = x.dims();
        let qkv = match memory {
            None => self.split_heads(project(x, &[&self.query, &self.key, &self.value]), 3),
            Some(m) => {
                let mut q = self.split_heads(kernels::linear(&self.query, x), 1);
                q.extend(self.split_heads(project(m.clone(), &[&self.key, &self.value]), 2));
                q
            }
        };
        let [q, k, v]: [Tensor<4>; 3] = qkv.try_into().expect("three projections");
        let dk = d / self.heads;
        let q = q.mul_scalar(1.0 / (dk as f32).sqrt());
        let mut scores = kernels::matmul(q, k.swap_dims(2, 3));
        if let Some(mask) = mask_pad {
            let [mb, m] = mask.dims();
            scores = scores.mask_fill(mask.clone().reshape([mb, 1, 1, m]), MASKED);
        }
        let weights = kernels::dropout_layer(&self.dropout, kernels::softmax_last(scores));
        let context = kernels::matmul(weights, v)
            .swap_dims(1, 2)
            .reshape([b, s, d]);
        kernels::linear(&self.output, context)
    }
}

/// `Linear → GELU → Dropout → Linear`.
#[derive(Module, Debug)]
pub struct FeedForward {
    /// `[d, d_ff]`.
    pub linear_inner: Linear,
    /// `[d_ff, d]`.
    pub linear_outer: Linear,
    /// Dropout after the activation.
    pub dropout: Dropout,
}

impl FeedForward {
    /// `d → d_ff → d`, Xavier-initialised, dropout `p`.
    pub fn new(d: usize, d_ff: usize, p: f64, device: &Device) -> Self {
        let linear = |i, o| {
            LinearConfig::new(i, o)
                .with_initializer(xavier())
                .init(device)
        };
        Self {
            linear_inner: linear(d, d_ff),
            linear_outer: linear(d_ff, d),
            dropout: DropoutConfig::new(p).init(),
        }
    }

    /// `[B, S, d]` → `[B, S, d]`.
    pub fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        let h = kernels::gelu(kernels::linear(&self.linear_inner, x));
        kernels::linear(&self.linear_outer, kernels::dropout_layer(&self.dropout, h))
    }
}
