//! A single-layer bidirectional GRU with PyTorch's semantics and parameter layout, over
//! sequences of different lengths.
//!
//! Gates are ordered r, z, n (PyTorch's `weight_ih_l0` is `[3H, D]`), with
//! `n = tanh(W_in x + b_in + r ⊙ (W_hn h + b_hn))` and `h' = (1 − z) ⊙ n + z ⊙ h`. A
//! `pack_padded_sequence` is done as masking: past its length a sequence's state stops
//! changing, so the forward direction ends on its last valid frame and the backward direction
//! starts there, from the initial state. Burn's own `BiGru` has no lengths, hence this module.

use burn::module::Param;
use burn::nn::Initializer;
use burn::prelude::*;
use burn::tensor::activation::{sigmoid, tanh};

/// One direction's weights, named as PyTorch names them.
#[derive(Module, Debug)]
pub struct GruWeights {
    /// Input weights `[3H, D]` (r, z, n).
    pub weight_ih: Param<Tensor<2>>,
    /// Hidden weights `[3H, H]`.
    pub weight_hh: Param<Tensor<2>>,
    /// Input biases `[3H]`.
    pub bias_ih: Param<Tensor<1>>,
    /// Hidden biases `[3H]`.
    pub bias_hh: Param<Tensor<1>>,
}

impl GruWeights {
    /// PyTorch's initialisation, U(−1/√H, 1/√H) for every tensor.
    fn init(d_input: usize, hidden: usize, device: &Device) -> Self {
        let k = 1.0 / (hidden as f64).sqrt();
        let u = Initializer::Uniform { min: -k, max: k };
        let g = 3 * hidden;
        Self {
            weight_ih: u.init([g, d_input], device),
            weight_hh: u.init([g, hidden], device),
            bias_ih: u.init([g], device),
            bias_hh: u.init([g], device),
        }
    }

    /// Runs over `x` `[B, T, D]` from `h` `[B, H]`, with `mask` `[B, T, 1]` (1 on valid
    /// frames), forwards or backwards in time; returns the final state `[B, H]`.
    fn run(&self, x: Tensor<3>, mask: Tensor<3>, mut h: Tensor<2>, backwards: bool) -> Tensor<2> {
        let [b, t, _] = x.dims();
        let hidden = h.dims()[1];
        // the input projections of every frame at once: [B, T, 3H]
        let gx = x.matmul(self.weight_ih.val().transpose().unsqueeze_dim(0))
            + self.bias_ih.val().reshape([1, 1, 3 * hidden]);
        let w_hh = self.weight_hh.val().transpose();
        let b_hh = self.bias_hh.val().unsqueeze_dim(0);
        for step in 0..t {
            let f = if backwards { t - 1 - step } else { step };
            let gx_t = gx
                .clone()
                .slice(s![.., f..f + 1, ..])
                .reshape([b, 3 * hidden]);
            let gh = h.clone().matmul(w_hh.clone()) + b_hh.clone();
            let gate =
                |i: usize, g: &Tensor<2>| g.clone().slice(s![.., i * hidden..(i + 1) * hidden]);
            let r = sigmoid(gate(0, &gx_t) + gate(0, &gh));
            let z = sigmoid(gate(1, &gx_t) + gate(1, &gh));
            let n = tanh(gate(2, &gx_t) + r * gate(2, &gh));
            let next = (z.clone().neg() + 1.0) * n + z * h.clone();
            let m = mask.clone().slice(s![.., f..f + 1, ..]).reshape([b, 1]);
            h = h.clone() + (next - h) * m;
        }
        h
    }
}

/// The bidirectional GRU: `weight_ih_l0` … and their `_reverse` twins in PyTorch's key layout.
#[derive(Module, Debug)]
pub struct BiGru {
    /// Forward direction (`*_l0`).
    pub l0: GruWeights,
    /// Backward direction (`*_l0_reverse`).
    pub l0_reverse: GruWeights,
}

impl BiGru {
    /// A GRU from `d_input` to `hidden` per direction, initialised as PyTorch does.
    pub fn init(d_input: usize, hidden: usize, device: &Device) -> Self {
        Self {
            l0: GruWeights::init(d_input, hidden, device),
            l0_reverse: GruWeights::init(d_input, hidden, device),
        }
    }

    /// The final states `[B, 2H]` (forward, then backward) of `x` `[B, T, D]` whose rows are
    /// `lengths` frames long (each in `1..=T`), from the initial states `h0` `[2, B, H]`.
    pub fn forward(&self, x: Tensor<3>, lengths: &[usize], h0: Tensor<3>) -> Tensor<2> {
        let [b, t, _] = x.dims();
        let device = x.device();
        let valid: Vec<f32> = lengths
            .iter()
            .flat_map(|&len| (0..t).map(move |f| f32::from(u8::from(f < len))))
            .collect();
        let mask = Tensor::<3>::from_data(TensorData::new(valid, [b, t, 1]), &device);
        let [_, _, hidden] = h0.dims();
        let start = |d: usize| h0.clone().slice(s![d..d + 1, .., ..]).reshape([b, hidden]);
        let fwd = self.l0.run(x.clone(), mask.clone(), start(0), false);
        let bwd = self.l0_reverse.run(x, mask, start(1), true);
        Tensor::cat(vec![fwd, bwd], 1)
    }
}
