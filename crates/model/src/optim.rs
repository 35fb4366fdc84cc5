//! AdamW with the whole update of each parameter tensor in one fused pass
//! ([`Kernels::adamw`](crate::kernels::Kernels::adamw)) instead of a dozen element-wise
//! operations. Same arithmetic, op for op, and the same state record as Burn's `AdamW`, so
//! checkpoints of either resume with the other.

use burn::backend::Dispatch;
use burn::optim::{AdamWState, AdaptiveMomentumState, LearningRate, ModuleOptimizer, Optimizer};
use burn::prelude::*;

use crate::kernels::{AdamWStep, Kernels};

/// Decoupled-weight-decay Adam (Loshchilov & Hutter) without AMSGrad or gradient clipping.
#[derive(Debug, Clone, Copy)]
pub struct FusedAdamW {
    /// First-moment decay `β₁`.
    pub beta_1: f32,
    /// Second-moment decay `β₂`.
    pub beta_2: f32,
    /// `ε` added to `√v̂`.
    pub epsilon: f32,
    /// Decoupled weight decay (multiplied by the learning rate).
    pub weight_decay: f32,
}

impl FusedAdamW {
    /// The optimiser over every parameter of a module.
    pub fn init(self) -> ModuleOptimizer {
        ModuleOptimizer::from(self)
    }
}

impl Optimizer for FusedAdamW {
    type State<const D: usize> = AdamWState<D>;

    fn step<const D: usize>(
        &self,
        lr: LearningRate,
        tensor: Tensor<D>,
        grad: Tensor<D>,
        state: Option<Self::State<D>>,
    ) -> (Tensor<D>, Option<Self::State<D>>) {
        let (m, v, time) = match state {
            Some(s) => (
                s.momentum.moment_1,
                s.momentum.moment_2,
                s.momentum.time + 1,
            ),
            None => (grad.zeros_like(), grad.zeros_like(), 1),
        };
        let t = time as i32;
        let step = AdamWStep {
            beta_1: self.beta_1,
            beta_2: self.beta_2,
            correction_1: 1.0 - self.beta_1.powi(t),
            correction_2: 1.0 - self.beta_2.powi(t),
            epsilon: self.epsilon,
            lr: lr as f32,
            decay: (1.0 - lr * self.weight_decay as f64) as f32,
        };
        let (p, m, v) = <Dispatch as Kernels>::adamw(
            tensor.into_dispatch(),
            grad.into_dispatch(),
            m.into_dispatch(),
            v.into_dispatch(),
            step,
        );
        let momentum =
            AdaptiveMomentumState::new(time, Tensor::from_dispatch(m), Tensor::from_dispatch(v));
        (Tensor::from_dispatch(p), Some(AdamWState::new(momentum)))
    }

    fn to_device<const D: usize>(mut state: Self::State<D>, device: &Device) -> Self::State<D> {
        state.momentum = state.momentum.to_device(device);
        state
    }
}
