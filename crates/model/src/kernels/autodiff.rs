//! [`Kernels`] under autodiff: each operation is one graph node whose backward is the inner
//! backend's fused kernel. States are plain tensors (or the dropout seed), not checkpoints.

use burn::backend::Autodiff;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind, binary, unary};
use burn::backend::tensor::FloatTensor;
use burn::backend::{Shape, TensorMetadata};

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

/// The matmul's node: each operand kept where the other one's gradient needs it, and both
/// shapes, to sum a broadcast operand's gradient over the batch dimensions it was spread on.
#[derive(Debug)]
struct Matmul;

/// `grad` (of the product's shape) summed to `shape` over the batch dimensions where `shape`
/// is 1.
fn unbroadcast<B: Kernels>(mut grad: FloatTensor<B>, shape: &Shape) -> FloatTensor<B> {
    let out = grad.shape();
    for i in 0..shape.num_dims() - 2 {
        if shape[i] == 1 && out[i] != 1 {
            grad = B::float_sum_dim(grad, i);
        }
    }
    grad
}

/// `x` with its last two dimensions swapped (a view on Flex).
fn transposed<B: Kernels>(x: FloatTensor<B>) -> FloatTensor<B> {
    let r = x.shape().num_dims();
    B::float_swap_dims(x, r - 2, r - 1)
}

impl<B: Kernels> Backward<B, 2> for Matmul {
    type State = (Option<FloatTensor<B>>, Option<FloatTensor<B>>, Shape, Shape);

    fn backward(self, ops: Ops<Self::State, 2>, grads: &mut Gradients, _: &mut Checkpointer) {
        let (lhs, rhs, lhs_shape, rhs_shape) = ops.state;
        binary::<B, _, _>(
            ops.parents,
            ops.node,
            grads,
            |g| {
                unbroadcast::<B>(
                    B::matmul(g, transposed::<B>(rhs.expect("rhs kept"))),
                    &lhs_shape,
                )
            },
            |g| {
                unbroadcast::<B>(
                    B::matmul(transposed::<B>(lhs.expect("lhs kept")), g),
                    &rhs_shape,
                )
            },
        );
    }
}

impl<B: Kernels, C: CheckpointStrategy> Kernels for Autodiff<B, C> {
    fn matmul(lhs: FloatTensor<Self>, rhs: FloatTensor<Self>) -> FloatTensor<Self> {
        let (lhs_tracked, rhs_tracked) = (lhs.is_tracked(), rhs.is_tracked());
        let prep = Matmul
            .prepare::<C>([lhs.node(), rhs.node()])
            .compute_bound()
            .stateful();
        let (lhs, rhs) = (lhs.into_primitive(), rhs.into_primitive());
        match prep {
            OpsKind::Tracked(prep) => {
                let shapes = (lhs.shape(), rhs.shape());
                let kept = (
                    rhs_tracked.then(|| lhs.clone()),
                    lhs_tracked.then(|| rhs.clone()),
                );
                let out = B::matmul(lhs, rhs);
                prep.finish((kept.0, kept.1, shapes.0, shapes.1), out)
            }
            OpsKind::UnTracked(prep) => prep.finish(B::matmul(lhs, rhs)),
        }
    }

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
