//! [`Kernels`] under autodiff: each operation is one graph node whose backward is the inner
//! backend's fused kernel. States are plain tensors (or the dropout seed), not checkpoints.

use burn::backend::Autodiff;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind, unary};
use burn::backend::tensor::FloatTensor;

use super::Kernels;

/// `grad ↦ backward(kept, grad)`, with `kept` the tensor the forward pass saved.
type KeptGrad<B> = fn(FloatTensor<B>, FloatTensor<B>) -> FloatTensor<B>;

/// The node of an element-wise or row-wise operation whose backward needs one tensor: its
/// input (GELU) or its output (softmax).
#[derive(Debug)]
struct KeepsOne<B: Kernels> {
    backward: KeptGrad<B>,
}

impl<B: Kernels> Backward<B, 1> for KeepsOne<B> {
    type State = FloatTensor<B>;

    fn backward(self, ops: Ops<Self::State, 1>, grads: &mut Gradients, _: &mut Checkpointer) {
        let kept = ops.state;
        unary::<B, _>(ops.parents, ops.node, grads, |g| (self.backward)(kept, g));
    }
}

/// Which tensor a [`KeepsOne`] node saves.
enum Keep {
    Input,
    Output,
}

/// `forward(x)` as a tracked node saving `keep` for `backward`.
fn keeps_one<B: Kernels, C: CheckpointStrategy>(
    x: FloatTensor<Autodiff<B, C>>,
    forward: fn(FloatTensor<B>) -> FloatTensor<B>,
    keep: Keep,
    backward: KeptGrad<B>,
) -> FloatTensor<Autodiff<B, C>> {
    let node = KeepsOne { backward };
    match node.prepare::<C>([x.node()]).compute_bound().stateful() {
        OpsKind::Tracked(prep) => {
            let input = x.into_primitive();
            let (kept, out) = match keep {
                Keep::Input => (input.clone(), forward(input)),
                Keep::Output => {
                    let out = forward(input);
                    (out.clone(), out)
                }
            };
            prep.finish(kept, out)
        }
        OpsKind::UnTracked(prep) => prep.finish(forward(x.into_primitive())),
    }
}

/// Dropout's node; keeps the keep probability and the seed that regenerate its mask.
#[derive(Debug)]
struct Dropout;

impl<B: Kernels> Backward<B, 1> for Dropout {
    type State = (f32, u64);

    fn backward(self, ops: Ops<Self::State, 1>, grads: &mut Gradients, _: &mut Checkpointer) {
        let (keep, seed) = ops.state;
        unary::<B, _>(ops.parents, ops.node, grads, |g| {
            B::dropout_hashed(g, keep, seed)
        });
    }
}

impl<B: Kernels, C: CheckpointStrategy> Kernels for Autodiff<B, C> {
    fn gelu_erf(x: FloatTensor<Self>) -> FloatTensor<Self> {
        keeps_one::<B, C>(x, B::gelu_erf, Keep::Input, B::gelu_erf_grad)
    }

    fn softmax_last(x: FloatTensor<Self>) -> FloatTensor<Self> {
        keeps_one::<B, C>(x, B::softmax_last, Keep::Output, B::softmax_last_grad)
    }

    fn dropout_hashed(x: FloatTensor<Self>, keep: f32, seed: u64) -> FloatTensor<Self> {
        let prep = Dropout.prepare::<C>([x.node()]).compute_bound().stateful();
        let out = B::dropout_hashed(x.into_primitive(), keep, seed);
        match prep {
            OpsKind::Tracked(prep) => prep.finish((keep, seed), out),
            OpsKind::UnTracked(prep) => prep.finish(out),
        }
    }
}
