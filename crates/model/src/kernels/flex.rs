//! [`Kernels`] on Flex: one parallel, vectorised pass per operation on `f32` data; other
//! dtypes take the [`fallback`] bodies.

use burn::backend::flex::FlexTensor;
use burn::backend::{DType, Flex, TensorMetadata};
use burn::tensor::TensorData;

use super::{AdamWStep, Kernels, fallback, math};

/// A contiguous `f32` view of `x`'s elements, or `None` for other dtypes.
fn f32_data(x: &FlexTensor) -> Option<FlexTensor> {
    (x.dtype() == DType::F32).then(|| x.to_contiguous())
}

/// A new `f32` tensor of `shape` whose elements `fill` writes.
fn filled(shape: burn::tensor::Shape, fill: impl FnOnce(&mut [f32])) -> FlexTensor {
    let mut out = vec![0.0f32; shape.num_elements()];
    fill(&mut out);
    FlexTensor::from_data(TensorData::new(out, shape))
}

/// `x`'s elements as a slice (`x` contiguous `f32` from [`f32_data`]).
fn elems(x: &FlexTensor) -> &[f32] {
    let n = x.layout().num_elements();
    let start = x.layout().start_offset();
    &x.storage::<f32>()[start..start + n]
}

impl Kernels for Flex {
    fn gelu_erf(x: FlexTensor) -> FlexTensor {
        match f32_data(&x) {
            Some(x) => filled(x.shape(), |out| math::map(elems(&x), out, math::gelu)),
            None => fallback::gelu::<Flex>(x),
        }
    }

    fn gelu_erf_grad(x: FlexTensor, grad: FlexTensor) -> FlexTensor {
        match (f32_data(&x), f32_data(&grad)) {
            (Some(x), Some(g)) => filled(x.shape(), |out| {
                math::zip(elems(&x), elems(&g), out, math::gelu_grad_times)
            }),
            _ => fallback::gelu_grad::<Flex>(x, grad),
        }
    }

    fn dropout_hashed(x: FlexTensor, keep: f32, seed: u64) -> FlexTensor {
        match f32_data(&x) {
            Some(x) => filled(x.shape(), |out| math::dropout(elems(&x), out, keep, seed)),
            None => fallback::dropout::<Flex>(x, keep, seed),
        }
    }

    fn softmax_last_grad(y: FlexTensor, grad: FlexTensor) -> FlexTensor {
        let shape = y.shape();
        let n = shape[shape.num_dims() - 1];
        match (f32_data(&y), f32_data(&grad)) {
            (Some(y), Some(g)) => filled(y.shape(), |out| {
                math::softmax_grad(elems(&y), elems(&g), out, n)
            }),
            _ => fallback::softmax_last_grad::<Flex>(y, grad),
        }
    }

    fn adamw(
        p: FlexTensor,
        g: FlexTensor,
        m: FlexTensor,
        v: FlexTensor,
        step: AdamWStep,
    ) -> (FlexTensor, FlexTensor, FlexTensor) {
        match (f32_data(&p), f32_data(&g), f32_data(&m), f32_data(&v)) {
            (Some(p), Some(g), Some(m), Some(v)) => {
                let shape = p.shape();
                let n = shape.num_elements();
                let (mut po, mut mo, mut vo) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
                let inputs = [elems(&p), elems(&g), elems(&m), elems(&v)];
                math::adamw(inputs, [&mut po, &mut mo, &mut vo], |p, g, m, v| {
                    step.apply(p, g, m, v)
                });
                let wrap = |x: Vec<f32>| FlexTensor::from_data(TensorData::new(x, shape.clone()));
                (wrap(po), wrap(mo), wrap(vo))
            }
            _ => fallback::adamw::<Flex>(p, g, m, v, step),
        }
    }
}
