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
    let n = (x * LOG2E + ROUND) - ROUND;
    let r = (x - n * LN2_HI) - n * LN2_LO;
    let p = 1.0 / 5040.0;
    let p = p * r + 1.0 / 720.0;
    let p = p * r + 1.0 / 120.0;
    let p = p * r + 1.0 / 24.0;
    let p = p * r + 1.0 / 6.0;
    let p = p * r + 0.5;
    let p = p * r + 1.0;
    let p = p * r + 1.0;
    let scale = f32::from_bits(((n as i32 + 127) as u32) << 23);
    p * scale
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

/// `out[i] = f(input[i])`, in parallel chunks.
pub fn map(input: &[f32], out: &mut [f32], f: impl Fn(f32) -> f32 + Sync) {
    out.par_chunks_mut(CHUNK)
        .zip(input.par_chunks(CHUNK))
        .for_each(|(o, i)| {
            simd(|| {
                for (o, &i) in o.iter_mut().zip(i) {
                    *o = f(i);
                }
            })
        });
}

/// `out[i] = f(a[i], b[i])`, in parallel chunks.
pub fn zip(a: &[f32], b: &[f32], out: &mut [f32], f: impl Fn(f32, f32) -> f32 + Sync) {
    out.par_chunks_mut(CHUNK)
        .zip(a.par_chunks(CHUNK).zip(b.par_chunks(CHUNK)))
        .for_each(|(o, (a, b))| {
            simd(|| {
                for ((o, &a), &b) in o.iter_mut().zip(a).zip(b) {
                    *o = f(a, b);
                }
            })
        });
}

/// `out[i] = scale · x[i]` where element `i` survives [`kept`], else 0.
pub fn dropout(input: &[f32], out: &mut [f32], keep: f32, seed: u64) {
    let threshold = keep_threshold(keep);
    let scale = 1.0 / keep;
    out.par_chunks_mut(CHUNK)
        .zip(input.par_chunks(CHUNK))
        .enumerate()
        .for_each(|(c, (o, x))| {
            let base = (c * CHUNK) as u32;
            simd(|| {
                for (k, (o, &x)) in o.iter_mut().zip(x).enumerate() {
                    let on = kept(base.wrapping_add(k as u32), seed, threshold);
                    *o = if on { x * scale } else { 0.0 };
                }
            })
        });
}

/// Softmax's backward on rows of length `n`: `dx = y (g − Σ g y)` per row.
pub fn softmax_grad(y: &[f32], grad: &[f32], out: &mut [f32], n: usize) {
    let rows = (CHUNK / n.max(1)).max(1) * n;
    out.par_chunks_mut(rows)
        .zip(y.par_chunks(rows).zip(grad.par_chunks(rows)))
        .for_each(|(o, (y, g))| {
            simd(|| {
                for ((o, y), g) in o.chunks_mut(n).zip(y.chunks(n)).zip(g.chunks(n)) {
                    let dot: f32 = y.iter().zip(g).map(|(y, g)| y * g).sum();
                    for ((o, &y), &g) in o.iter_mut().zip(y).zip(g) {
                        *o = y * (g - dot);
                    }
                }
            })
        });
}
