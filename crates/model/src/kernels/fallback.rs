//! The default bodies of [`Kernels`](super::Kernels): Burn's own operations on any backend.

use burn::backend::tensor::FloatTensor;
use burn::backend::{Backend, TensorMetadata};
use burn::tensor::TensorData;

use super::{AdamWStep, math};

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

/// [`AdamWStep`] in the backend's element-wise operations (Burn's `AdamW`, op for op).
pub fn adamw<B: Backend>(
    p: FloatTensor<B>,
    g: FloatTensor<B>,
    m: FloatTensor<B>,
    v: FloatTensor<B>,
    s: AdamWStep,
) -> (FloatTensor<B>, FloatTensor<B>, FloatTensor<B>) {
    let m = B::float_add(
        B::float_mul_scalar(m, s.beta_1.into()),
        B::float_mul_scalar(g.clone(), (1.0 - s.beta_1).into()),
    );
    let g2 = B::float_mul(g.clone(), g);
    let v = B::float_add(
        B::float_mul_scalar(v, s.beta_2.into()),
        B::float_mul_scalar(g2, (1.0 - s.beta_2).into()),
    );
    let m_hat = B::float_div_scalar(m.clone(), s.correction_1.into());
    let v_hat = B::float_div_scalar(v.clone(), s.correction_2.into());
    let denom = B::float_add_scalar(B::float_sqrt(v_hat), s.epsilon.into());
    let delta = B::float_mul_scalar(B::float_div(m_hat, denom), s.lr.into());
    let p = B::float_sub(B::float_mul_scalar(p, s.decay.into()), delta);
    (p, m, v)
}
