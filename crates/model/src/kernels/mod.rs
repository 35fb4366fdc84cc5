//! Fused kernels for the transformer's hot paths, as a Burn backend extension.
//!
//! - [`gelu`]: exact GELU (`erf`-based), vectorised, with its own backward;
//! - [`dropout`]: inverted dropout whose mask is a counter-based hash of the element index and a
//!   seed drawn from the device RNG, so the backward pass regenerates it instead of storing it;
//! - [`softmax_last`]: softmax over the last axis with a one-pass fused backward;
//! - [`matmul`] and [`linear`]: products whose results `gemm` writes in place (see [`gemm`]).
//!
//! On Flex ([`flex`]) each is one parallel pass over the data. Every other backend runs the
//! default bodies ([`fallback`]), composed of Burn's own operations, which compute the same
//! function (the dropout mask is bit-identical everywhere). Under autodiff ([`autodiff`]) each
//! is a single graph node.

mod autodiff;
pub mod fallback;
#[cfg(feature = "flex")]
mod flex;
#[cfg(feature = "flex")]
pub mod gemm;
pub mod math;

use std::cell::Cell;

use burn::backend::tensor::FloatTensor;
use burn::backend::{Backend as BurnBackend, Dispatch, backend_extension};
use burn::prelude::*;
use burn::tensor::Distribution;

/// The fused operations, one implementation per backend.
#[backend_extension(
    Flex: cfg(feature = "flex"),
    NdArray: cfg(feature = "ndarray"),
    Cube: cfg(any(feature = "wgpu", feature = "cuda")),
    Autodiff
)]
pub trait Kernels: BurnBackend {
    /// Exact GELU, element-wise; any shape.
    fn gelu_erf(x: FloatTensor<Self>) -> FloatTensor<Self> {
        fallback::gelu::<Self>(x)
    }

    /// `grad · GELU'(x)`, element-wise; `x` and `grad` of one shape.
    fn gelu_erf_grad(x: FloatTensor<Self>, grad: FloatTensor<Self>) -> FloatTensor<Self> {
        fallback::gelu_grad::<Self>(x, grad)
    }

    /// `x / keep` where the element survives under `seed` (see [`math::kept`]), else 0; any
    /// shape, elements counted in row-major order.
    fn dropout_hashed(x: FloatTensor<Self>, keep: f32, seed: u64) -> FloatTensor<Self> {
        fallback::dropout::<Self>(x, keep, seed)
    }

    /// Softmax over the last axis; any shape.
    fn softmax_last(x: FloatTensor<Self>) -> FloatTensor<Self> {
        fallback::softmax_last::<Self>(x)
    }

    /// Softmax's backward over the last axis from its output `y`: `y (grad − Σ grad y)`.
    fn softmax_last_grad(y: FloatTensor<Self>, grad: FloatTensor<Self>) -> FloatTensor<Self> {
        fallback::softmax_last_grad::<Self>(y, grad)
    }

    /// `lhs @ rhs`: `[…, M, K] × […, K, N] → […, M, N]`, one rank, batch dimensions equal
    /// or 1 (broadcast).
    fn matmul(lhs: FloatTensor<Self>, rhs: FloatTensor<Self>) -> FloatTensor<Self> {
        Self::float_matmul(lhs, rhs)
    }

    /// One AdamW step on a parameter `p`, its gradient `g` and moments `m`, `v` (one shape):
    /// returns the new `(p, m, v)`.
    fn adamw(
        p: FloatTensor<Self>,
        g: FloatTensor<Self>,
        m: FloatTensor<Self>,
        v: FloatTensor<Self>,
        step: AdamWStep,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>) {
        fallback::adamw::<Self>(p, g, m, v, step)
    }
}

/// The scalars of one AdamW step, in the order Burn's `AdamW` applies them:
/// `m ← β₁ m + (1 − β₁) g`, `v ← β₂ v + (1 − β₂) g²`,
/// `p ← p · decay − lr · (m / c₁) / (√(v / c₂) + ε)`.
#[derive(Debug, Clone, Copy)]
pub struct AdamWStep {
    /// `β₁`.
    pub beta_1: f32,
    /// `β₂`.
    pub beta_2: f32,
    /// `1 − β₁ᵗ`.
    pub correction_1: f32,
    /// `1 − β₂ᵗ`.
    pub correction_2: f32,
    /// `ε`.
    pub epsilon: f32,
    /// Learning rate.
    pub lr: f32,
    /// `1 − lr · weight decay`.
    pub decay: f32,
}

impl AdamWStep {
    /// `(p, g, m, v)` → `(p, m, v)` for one element.
    #[inline(always)]
    pub fn apply(&self, p: f32, g: f32, m: f32, v: f32) -> (f32, f32, f32) {
        let m = m * self.beta_1 + g * (1.0 - self.beta_1);
        let v = v * self.beta_2 + (g * g) * (1.0 - self.beta_2);
        let delta = (m / self.correction_1) / ((v / self.correction_2).sqrt() + self.epsilon);
        (p * self.decay - delta * self.lr, m, v)
    }
}

#[cfg(feature = "ndarray")]
#[allow(deprecated)]
impl Kernels for burn::backend::NdArray {}

#[cfg(any(feature = "wgpu", feature = "cuda"))]
impl Kernels for burn::backend::Cube {}

/// Exact GELU of `x` (any shape), `x Φ(x)`.
pub fn gelu<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    Tensor::from_dispatch(<Dispatch as Kernels>::gelu_erf(x.into_dispatch()))
}

/// Inverted dropout with drop probability `p` on `x` (any shape): each element is zeroed with
/// probability `p` and the rest scaled by `1 / (1 − p)`. The mask's seed comes from the
/// device's RNG, or from this thread's stream inside [`with_mask_seeds`], so seeded runs
/// repeat. `p = 0` returns `x`.
pub fn dropout<const D: usize>(x: Tensor<D>, p: f64) -> Tensor<D> {
    if p <= 0.0 {
        return x;
    }
    let seed = next_mask_seed().unwrap_or_else(|| device_mask_seed(&x.device()));
    let keep = (1.0 - p) as f32;
    Tensor::from_dispatch(<Dispatch as Kernels>::dropout_hashed(
        x.into_dispatch(),
        keep,
        seed,
    ))
}

/// A mask seed from `device`'s RNG: four 16-bit draws (an int tensor of any width holds them).
fn device_mask_seed(device: &Device) -> u64 {
    let draws = Distribution::Uniform(0.0, 65_536.0);
    Tensor::<1, Int>::random([4], draws, device)
        .into_data()
        .convert::<i64>()
        .try_into_vec::<i64>()
        .map(|w| w.iter().fold(0u64, |s, &w| (s << 16) | (w as u64 & 0xffff)))
        .unwrap_or(0)
}

thread_local! {
    /// The state of this thread's mask-seed stream while [`with_mask_seeds`] runs.
    static MASK_SEEDS: Cell<Option<u64>> = const { Cell::new(None) };
}

/// Runs `f` with the [`dropout`] masks drawn on this thread seeded from a stream of `seed`
/// (SplitMix64) instead of the device's RNG, which every thread of a device shares: batch
/// shards computed at once on one device then draw their own masks, the same in every run.
pub fn with_mask_seeds<R>(seed: u64, f: impl FnOnce() -> R) -> R {
    let previous = MASK_SEEDS.replace(Some(seed));
    let out = f();
    MASK_SEEDS.set(previous);
    out
}

/// The next seed of this thread's [`with_mask_seeds`] stream, if one runs.
fn next_mask_seed() -> Option<u64> {
    MASK_SEEDS.with(|state| {
        let s = state.get()?.wrapping_add(0x9E37_79B9_7F4A_7C15);
        state.set(Some(s));
        let z = (s ^ (s >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        let z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        Some(z ^ (z >> 31))
    })
}

/// burn-nn's `Dropout` layer with the hashed-mask kernel: [`dropout`] with the layer's
/// probability while the layer trains on an autodiff device, the identity otherwise (as
/// `Dropout::forward` decides).
pub fn dropout_layer<const D: usize>(layer: &burn::nn::Dropout, x: Tensor<D>) -> Tensor<D> {
    match layer.training.is_enabled() && x.device().is_autodiff() {
        true => dropout(x, layer.prob),
        false => x,
    }
}

/// `lhs @ rhs` (`[…, M, K] × […, K, N] → […, M, N]`, batch dimensions equal or 1), the
/// same product as `Tensor::matmul`.
pub fn matmul<const D: usize>(lhs: Tensor<D>, rhs: Tensor<D>) -> Tensor<D> {
    Tensor::from_dispatch(<Dispatch as Kernels>::matmul(
        lhs.into_dispatch(),
        rhs.into_dispatch(),
    ))
}

/// `layer` applied to `x` `[…, d_in]` → `[…, d_out]`: every leading dimension folded into
/// the rows of one [`matmul`], then the bias.
pub fn linear<const D: usize>(layer: &burn::nn::Linear, x: Tensor<D>) -> Tensor<D> {
    let mut dims = x.dims();
    let d_in = dims[D - 1];
    let weight = layer.weight.val();
    let d_out = weight.dims()[1];
    let rows = x.shape().num_elements() / d_in.max(1);
    let out = matmul(x.reshape([rows, d_in]), weight);
    let out = match &layer.bias {
        Some(bias) => out + bias.val().unsqueeze::<2>(),
        None => out,
    };
    dims[D - 1] = d_out;
    out.reshape(dims)
}

/// Softmax of `x` over its last axis.
pub fn softmax_last<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    Tensor::from_dispatch(<Dispatch as Kernels>::softmax_last(x.into_dispatch()))
}
