//! `f32` matmul on Flex through `gemm`, written straight into the result's buffer.
//!
//! Flex's own matmul allocates each result as a zeroed byte vector and then copies it into a
//! 16-byte-aligned one (`Bytes::from_bytes_vec`): two single-threaded passes over every output
//! before `gemm` writes it. Here the output is an uninitialised `Vec<f32>` that `gemm` fills
//! (it never reads the destination), so a product costs the multiply alone. The threading
//! follows Flex's choice: `gemm`'s own threads for a large matrix, one thread per matrix for
//! a batch of small ones.

use burn::backend::DType;
use burn::backend::flex::{FlexTensor, Layout};
use burn::tensor::{Bytes, Shape};
use gemm::Parallelism;
use rayon::prelude::*;

/// Multiply-adds per matrix from which `gemm` splits one product over the threads.
const SPLIT_ONE: usize = 192 * 192 * 192;
/// Multiply-adds per batch from which the batch's matrices run on the threads side by side.
const SPLIT_BATCH: usize = 128 * 128 * 128;

/// Element strides of one operand, `[…, M, K]` or `[…, K, N]`: per batch dimension of the
/// output (0 where the operand broadcasts), then rows and columns.
struct Operand<'a> {
    data: &'a [f32],
    start: isize,
    batch: Vec<isize>,
    rows: isize,
    cols: isize,
}

impl<'a> Operand<'a> {
    fn new(x: &'a FlexTensor) -> Self {
        let layout = x.layout();
        let (shape, strides) = (layout.shape(), layout.strides());
        let r = shape.num_dims();
        let batch = (0..r - 2)
            .map(|i| if shape[i] == 1 { 0 } else { strides[i] })
            .collect();
        Self {
            data: x.storage::<f32>(),
            start: layout.start_offset() as isize,
            batch,
            rows: strides[r - 2],
            cols: strides[r - 1],
        }
    }

    /// The first element of matrix `b` of a batch of shape `dims` (row-major).
    fn matrix(&self, mut b: usize, dims: &[usize]) -> *const f32 {
        let mut offset = self.start;
        for (i, &d) in dims.iter().enumerate().rev() {
            offset += (b % d) as isize * self.batch[i];
            b /= d;
        }
        // SAFETY: the layout addresses elements of `data` only.
        unsafe { self.data.as_ptr().offset(offset) }
    }
}

/// Whether [`matmul`] takes `lhs` `[…, M, K]` and `rhs` `[…, K, N]`: `f32`, one rank ≥ 2,
/// and batch dimensions equal or 1.
pub fn supported(lhs: &FlexTensor, rhs: &FlexTensor) -> bool {
    let (l, r) = (lhs.layout().shape(), rhs.layout().shape());
    let rank = l.num_dims();
    lhs.dtype() == DType::F32
        && rhs.dtype() == DType::F32
        && rank >= 2
        && r.num_dims() == rank
        && l[rank - 1] == r[rank - 2]
        && (0..rank - 2).all(|i| l[i] == r[i] || l[i] == 1 || r[i] == 1)
}

/// `lhs @ rhs`: `[…, M, K] × […, K, N] → […, M, N]` (see [`supported`]); any strides.
pub fn matmul(lhs: &FlexTensor, rhs: &FlexTensor) -> FlexTensor {
    let (ls, rs) = (lhs.layout().shape(), rhs.layout().shape());
    let rank = ls.num_dims();
    let (m, k, n) = (ls[rank - 2], ls[rank - 1], rs[rank - 1]);
    let batch: Vec<usize> = (0..rank - 2).map(|i| ls[i].max(rs[i])).collect();
    let count: usize = batch.iter().product();
    let mut dims = batch.clone();
    dims.extend([m, n]);
    let size = m * n;
    let out = if k == 0 {
        vec![0f32; count * size]
    } else {
        let (a, b) = (Operand::new(lhs), Operand::new(rhs));
        let mut out = Vec::<f32>::with_capacity(count * size);
        let one = |dst: *mut f32, i: usize, threads: Parallelism| {
            // SAFETY: `dst` holds `m × n` elements, written (never read) by `gemm`; the
            // operands' pointers and strides stay inside their buffers.
            unsafe {
                gemm::gemm(
                    m,
                    n,
                    k,
                    dst,
                    1,
                    n as isize,
                    false,
                    a.matrix(i, &batch),
                    a.cols,
                    a.rows,
                    b.matrix(i, &batch),
                    b.cols,
                    b.rows,
                    0.0,
                    1.0,
                    false,
                    false,
                    false,
                    threads,
                )
            }
        };
        let spare = &mut out.spare_capacity_mut()[..count * size];
        let work = size * k;
        if size > 0 && count > 1 && work < SPLIT_ONE && count * work >= SPLIT_BATCH {
            spare
                .par_chunks_mut(size)
                .enumerate()
                .for_each(|(i, dst)| one(dst.as_mut_ptr().cast(), i, Parallelism::None));
        } else if size > 0 {
            let threads = match work >= SPLIT_ONE {
                true => Parallelism::Rayon(0),
                false => Parallelism::None,
            };
            for (i, dst) in spare.chunks_mut(size).enumerate() {
                one(dst.as_mut_ptr().cast(), i, threads);
            }
        }
        // SAFETY: every one of the `count` matrices was written in full above.
        unsafe { out.set_len(count * size) };
        out
    };
    FlexTensor::new(
        Bytes::from_elems(out),
        Layout::contiguous(Shape::from(dims)),
        DType::F32,
    )
}
