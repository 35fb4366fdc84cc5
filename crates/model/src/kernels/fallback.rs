//! The default bodies of [`Kernels`](super::Kernels): Burn's own operations on any backend.

use burn::backend::tensor::FloatTensor;
use burn::backend::{Backend, TensorMetadata};
use burn::tensor::TensorData;

use super::math;

/// Exact GELU through the backend's own `gelu`.
pub fn gelu<B: Backend>(x: FloatTensor<B>) -> FloatTensor<B> {
    B::gelu(x)
}

/// `grad · GELU'(x)` through the backend's own `gelu_backward`.
pub fn gelu_grad<B: Backend>(x: FloatTensor<B>, grad: FloatTensor<B>) -> FloatTensor<B> {
    B::gelu_backward(x, grad)
}

/// The scaled mask of [`math::kept`], built on the host, times `x`.
pub fn dropout<B: Backend>(x: FloatTensor<B>, keep: f32, seed: u64) -> FloatTensor<B> {
    let shape = x.shape();
    let threshold = math::keep_threshold(keep);
    let scale = 1.0 / keep;
    let mask: Vec<f32> = (0..shape.num_elements())
        .map(|i| match math::kept(i as u32, seed, threshold) {
            true => scale,
            false => 0.0,
        })
        .collect();
    let device = x.device();
    let mask = B::float_from_data(TensorData::new(mask, shape), &device);
    B::float_mul(x, mask)
}

/// Softmax over the last axis through the backend's own `softmax`.
pub fn softmax_last<B: Backend>(x: FloatTensor<B>) -> FloatTensor<B> {
    let last = x.shape().num_dims() - 1;
    B::softmax(x, last)
}

/// `y (grad − Σ_last grad y)`, in four backend operations.
pub fn softmax_last_grad<B: Backend>(y: FloatTensor<B>, grad: FloatTensor<B>) -> FloatTensor<B> {
    let last = y.shape().num_dims() - 1;
    let dot = B::float_sum_dim(B::float_mul(grad.clone(), y.clone()), last);
    B::float_mul(y, B::float_sub(grad, dot))
}
