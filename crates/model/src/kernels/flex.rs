//! [`Kernels`] on Flex: one parallel, vectorised pass per operation on `f32` data, written
//! into the result's own buffer (the input's, when nothing else holds it); other dtypes take
//! the [`fallback`] bodies.

use burn::backend::flex::FlexTensor;
use burn::backend::{DType, Flex};

use burn::backend::ops::FloatTensorOps;

use super::{AdamWStep, Kernels, fallback, gemm, math};

/// Whether every tensor holds `f32`.
fn f32s(xs: &[&FlexTensor]) -> bool {
    xs.iter().all(|x| x.dtype() == DType::F32)
}

/// `x` contiguous over its whole buffer (Flex copies strided or partial views). Taking `x` by
/// value drops it here, so an unshared buffer stays unshared.
fn contiguous(x: FlexTensor) -> FlexTensor {
    x.to_contiguous()
}

/// Rewrites `x`'s `f32` elements in place with `f`; the buffer is copied first only when
/// something else holds it.
fn rewrite(x: FlexTensor, f: impl FnOnce(&mut [f32])) -> FlexTensor {
    let mut x = contiguous(x);
    f(x.storage_mut::<f32>());
    x
}

impl Kernels for Flex {
    fn gelu_erf(x: FlexTensor) -> FlexTensor {
        match f32s(&[&x]) {
            true => rewrite(x, |x| math::map(x, math::gelu)),
            false => fallback::gelu::<Flex>(x),
        }
    }

    fn gelu_erf_grad(x: FlexTensor, grad: FlexTensor) -> FlexTensor {
        if !f32s(&[&x, &grad]) {
            return fallback::gelu_grad::<Flex>(x, grad);
        }
        let x = contiguous(x);
        rewrite(grad, |g| math::zip(g, x.storage(), math::gelu_grad_times))
    }

    fn dropout_hashed(x: FlexTensor, keep: f32, seed: u64) -> FlexTensor {
        match f32s(&[&x]) {
            true => rewrite(x, |x| math::dropout(x, keep, seed)),
            false => fallback::dropout::<Flex>(x, keep, seed),
        }
    }

    fn softmax_last_grad(y: FlexTensor, grad: FlexTensor) -> FlexTensor {
        if !f32s(&[&y, &grad]) {
            return fallback::softmax_last_grad::<Flex>(y, grad);
        }
        let shape = y.layout().shape();
        let n = shape[shape.num_dims() - 1];
        let y = contiguous(y);
        rewrite(grad, |g| math::softmax_grad(y.storage(), g, n))
    }

    fn matmul(lhs: FlexTensor, rhs: FlexTensor) -> FlexTensor {
        match gemm::supported(&lhs, &rhs) {
            true => gemm::matmul(&lhs, &rhs),
            false => Flex::float_matmul(lhs, rhs),
        }
    }

    fn adamw(
        p: FlexTensor,
        g: FlexTensor,
        m: FlexTensor,
        v: FlexTensor,
        step: AdamWStep,
    ) -> (FlexTensor, FlexTensor, FlexTensor) {
        if !f32s(&[&p, &g, &m, &v]) {
            return fallback::adamw::<Flex>(p, g, m, v, step);
        }
        let [mut p, g, mut m, mut v] = [p, g, m, v].map(contiguous);
        let moments = [p.storage_mut(), m.storage_mut(), v.storage_mut()];
        math::adamw(moments, g.storage(), |p, g, m, v| step.apply(p, g, m, v));
        (p, m, v)
    }
}
