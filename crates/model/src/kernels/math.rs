//! Branch-free scalar formulas that the compiler vectorises, and the slice loops that run them
//! in parallel chunks with AVX2 + FMA where the CPU has them.
//!
//! Everything here is plain `f32` arithmetic on one element (or one row) at a time, written so
//! that a loop over a slice becomes SIMD code: no calls into libm, selects instead of branches.

use rayon::prelude::*;

/// Elements per parallel task of an element-wise kernel (256 KiB of `f32`).
const CHUNK: usize = 1 << 16;

/// `e^x` to about 2 ulp: Cody–Waite reduction `x = n ln 2 + r`, a degree-7 Taylor polynomial
/// on `|r| ≤ ln 2 / 2`, and `2^n` built in the exponent bits. Saturates below `-87.3` (to
/// `≈ 1.2e-38`) and above `88.7` (to `+∞`); NaN stays NaN.
#[inline(always)]
pub fn exp(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    const LN2_HI: f32 = 0.693_145_75;
    const LN2_LO: f32 = 1.428_606_8e-6;
    // 1.5 · 2^23: adding and subtracting it rounds to the nearest integer.
    const ROUND: f32 = 12_582_912.0;
    let x = x.clamp(-87.3, 88.7);
    let shifted = x * LOG2E + ROUND;
    let n = shifted - ROUND;
    let r = (x - n * LN2_HI) - n * LN2_LO;
    let p = 1.0 / 5040.0;
    let p = p * r + 1.0 / 720.0;
    let p = p * r + 1.0 / 120.0;
    let p = p * r + 1.0 / 24.0;
    let p = p * r + 1.0 / 6.0;
    let p = p * r + 0.5;
    let p = p * r + 1.0;
    let p = p * r + 1.0;
    // n sits in the low mantissa bits of `shifted`: integer arithmetic, no float-to-int cast
    let biased = shifted
        .to_bits()
        .wrapping_sub(ROUND.to_bits())
        .wrapping_add(127);
    p * f32::from_bits(biased << 23)
}

/// `(erf(x), e^{-x²})` for `x ≥ 0` (or NaN): Abramowitz & Stegun 7.1.26,
/// `erf x = 1 − t (a₁ + t (a₂ + …)) e^{−x²}` with `t = 1 / (1 + p x)`, whose own error is
/// below 1.5e-7. The Gaussian comes back for the derivatives that need it.
#[inline(always)]
fn erf_positive(a: f32) -> (f32, f32) {
    const P: f32 = 0.327_591_1;
    const A: [f32; 5] = [
        0.254_829_6,
        -0.284_496_72,
        1.421_413_8,
        -1.453_152_1,
        1.061_405_4,
    ];
    let t = 1.0 / (1.0 + P * a);
    let poly = ((((A[4] * t + A[3]) * t + A[2]) * t + A[1]) * t + A[0]) * t;
    let gauss = exp(-a * a);
    (1.0 - poly * gauss, gauss)
}

/// The error function, within 1e-6 of libm's over all of `f32` (odd; `±1` at `±∞`).
#[inline(always)]
pub fn erf(x: f32) -> f32 {
    erf_positive(x.abs()).0.copysign(x)
}

/// Exact GELU, `x Φ(x) = x (1 + erf(x / √2)) / 2`.
#[inline(always)]
pub fn gelu(x: f32) -> f32 {
    0.5 * x * (1.0 + erf(x * std::f32::consts::FRAC_1_SQRT_2))
}

/// The derivative of exact GELU, `Φ(x) + x φ(x)`, sharing `e^{−x²/2}` with `Φ`.
#[inline(always)]
pub fn gelu_grad(x: f32) -> f32 {
    const INV_SQRT_2PI: f32 = 0.398_942_3;
    let z = x * std::f32::consts::FRAC_1_SQRT_2;
    let (erf_abs, gauss) = erf_positive(z.abs());
    0.5 * (1.0 + erf_abs.copysign(z)) + x * INV_SQRT_2PI * gauss
}

/// `grad · GELU'(x)`.
#[inline(always)]
pub fn gelu_grad_times(grad: f32, x: f32) -> f32 {
    grad * gelu_grad(x)
}

/// 32-bit integer mixer (a bijection with full avalanche: xor-shift, multiply, twice over).
#[inline(always)]
fn mix(mut h: u32) -> u32 {
    h ^= h >> 16;
    h = h.wrapping_mul(0x7feb_352d);
    h ^= h >> 15;
    h = h.wrapping_mul(0x846c_a68b);
    h ^ (h >> 16)
}

/// Whether element `index` survives dropout under `seed`, kept with probability
/// `threshold / 2^24`: a counter-based hash, so any element's draw is known without the others.
#[inline(always)]
pub fn kept(index: u32, seed: u64, threshold: u32) -> bool {
    let h = mix(mix(index ^ seed as u32) ^ (seed >> 32) as u32);
    (h >> 8) < threshold
}

/// The 24-bit threshold of [`kept`] for keep probability `keep`.
pub fn keep_threshold(keep: f32) -> u32 {
    (keep as f64 * (1u64 << 24) as f64).round() as u32
}

/// Runs `body`, compiled for AVX2 + FMA when this CPU has them (the same code either way;
/// only the instruction set the compiler may use differs).
#[inline(always)]
fn simd<R>(body: impl FnOnce() -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx2,fma")]
        fn avx2<R>(body: impl FnOnce() -> R) -> R {
            body()
        }
        if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
            // SAFETY: the CPU was just found to support both features.
            return unsafe { avx2(body) };
        }
    }
    body()
}

/// `x[i] = f(x[i])`, in place, in parallel chunks.
pub fn map(x: &mut [f32], f: impl Fn(f32) -> f32 + Sync + Copy) {
    x.par_chunks_mut(CHUNK)
        .for_each(|x| simd(|| map_chunk(x, f)));
}

#[inline(always)]
fn map_chunk(x: &mut [f32], f: impl Fn(f32) -> f32) {
    for x in x {
        *x = f(*x);
    }
}

/// `a[i] = f(a[i], b[i])`, in place, in parallel chunks.
pub fn zip(a: &mut [f32], b: &[f32], f: impl Fn(f32, f32) -> f32 + Sync + Copy) {
    a.par_chunks_mut(CHUNK)
        .zip(b.par_chunks(CHUNK))
        .for_each(|(a, b)| simd(|| zip_chunk(a, b, f)));
}

#[inline(always)]
fn zip_chunk(a: &mut [f32], b: &[f32], f: impl Fn(f32, f32) -> f32) {
    for (a, &b) in a.iter_mut().zip(b) {
        *a = f(*a, b);
    }
}

/// `x[i] ← x[i] / keep` where element `i` survives [`kept`], else 0; in place.
pub fn dropout(x: &mut [f32], keep: f32, seed: u64) {
    let threshold = keep_threshold(keep);
    x.par_chunks_mut(CHUNK).enumerate().for_each(|(c, x)| {
        let base = (c * CHUNK) as u32;
        simd(|| dropout_chunk(x, base, seed, threshold, 1.0 / keep))
    });
}

#[inline(always)]
fn dropout_chunk(x: &mut [f32], base: u32, seed: u64, threshold: u32, scale: f32) {
    for (k, x) in x.iter_mut().enumerate() {
        let on = kept(base.wrapping_add(k as u32), seed, threshold);
        *x = if on { *x * scale } else { 0.0 };
    }
}

/// Softmax's backward on rows of length `n`, in place on the gradient:
/// `g ← y (g − Σ g y)` per row.
pub fn softmax_grad(y: &[f32], g: &mut [f32], n: usize) {
    let rows = (CHUNK / n.max(1)).max(1) * n;
    g.par_chunks_mut(rows)
        .zip(y.par_chunks(rows))
        .for_each(|(g, y)| simd(|| softmax_grad_rows(y, g, n)));
}

#[inline(always)]
fn softmax_grad_rows(y: &[f32], g: &mut [f32], n: usize) {
    for (g, y) in g.chunks_mut(n).zip(y.chunks(n)) {
        let dot = dot(y, g);
        for (g, &y) in g.iter_mut().zip(y) {
            *g = y * (*g - dot);
        }
    }
}

/// `Σ a b` with eight independent partial sums (so that it vectorises).
#[inline(always)]
fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0.0f32; 8];
    let (ac, bc) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f32 = ac
        .remainder()
        .iter()
        .zip(bc.remainder())
        .map(|(a, b)| a * b)
        .sum();
    for (a, b) in ac.zip(bc) {
        for l in 0..8 {
            acc[l] += a[l] * b[l];
        }
    }
    acc.iter().sum::<f32>() + tail
}

/// `(p, m, v)[i] ← f(p[i], g[i], m[i], v[i])`, in place, in parallel chunks (the optimiser's
/// update).
pub fn adamw(
    [p, m, v]: [&mut [f32]; 3],
    g: &[f32],
    f: impl Fn(f32, f32, f32, f32) -> (f32, f32, f32) + Sync + Copy,
) {
    let [p, m, v] = [p, m, v].map(|x| x.par_chunks_mut(CHUNK));
    (p.zip(m).zip(v))
        .zip(g.par_chunks(CHUNK))
        .for_each(|(((p, m), v), g)| simd(|| adamw_chunk([p, m, v], g, f)));
}

#[inline(always)]
fn adamw_chunk(
    [p, m, v]: [&mut [f32]; 3],
    g: &[f32],
    f: impl Fn(f32, f32, f32, f32) -> (f32, f32, f32),
) {
    let n = p.len();
    let (g, m, v) = (&g[..n], &mut m[..n], &mut v[..n]);
    for i in 0..n {
        (p[i], m[i], v[i]) = f(p[i], g[i], m[i], v[i]);
    }
}
