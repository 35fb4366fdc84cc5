//! `s2a bench candle`: the operations of `s2a bench mld`'s breakdown and one feed-forward
//! training step, on candle's CPU backend and on ours side by side, in one process. Burn 0.22
//! has no candle backend (`burn-candle` stopped at 0.22.0-pre.2, deprecated), so candle is
//! measured as a peer library here, not as a backend the models could run on.

use anyhow::Result;
use candle_core::{Tensor as CTensor, Var};
use model::Backend;

use super::mld::{randn, seconds};
use super::timer::Measurement;

/// Tokens of one paper-sized VAE batch (`64 · 198`).
const TOKENS: usize = 64 * 198;

/// A measurement in milliseconds.
fn ms(name: &str, value_s: f64) -> Measurement {
    Measurement {
        name: name.into(),
        value: value_s * 1e3,
        unit: "ms",
    }
}

/// Median seconds of a fallible candle call (three timed runs after a warm-up); the first
/// error ends the measurement.
fn candle_seconds(mut f: impl FnMut() -> candle_core::Result<()>) -> Result<f64> {
    let mut failed = None;
    let s = seconds(3, || {
        if failed.is_none() {
            failed = f().err();
        }
    });
    match failed {
        Some(e) => Err(e.into()),
        None => Ok(s),
    }
}

/// Candle: matmul `[12672, 256] × [256, 1024]`, exact GELU on `[12672, 1024]`, softmax on
/// `64×4×198×198`, and a feed-forward step (`256 → 1024 → GELU → 256` on `[12672, 256]`, loss
/// = mean square, forward + backward).
fn candle_ops() -> Result<Vec<Measurement>> {
    let dev = candle_core::Device::Cpu;
    let x = CTensor::randn(0f32, 1f32, (TOKENS, 256), &dev)?;
    let w = CTensor::randn(0f32, 1f32, (256, 1024), &dev)?;
    let h = CTensor::randn(0f32, 1f32, (TOKENS, 1024), &dev)?;
    let scores = CTensor::randn(0f32, 1f32, (64, 4, 198, 198), &dev)?;
    let mm = candle_seconds(|| x.matmul(&w).map(drop))?;
    let gelu = candle_seconds(|| h.gelu_erf().map(drop))?;
    let softmax = candle_seconds(|| candle_nn::ops::softmax_last_dim(&scores).map(drop))?;
    let w1 = Var::from_tensor(&(CTensor::randn(0f32, 1f32, (256, 1024), &dev)? * 0.05)?)?;
    let w2 = Var::from_tensor(&(CTensor::randn(0f32, 1f32, (1024, 256), &dev)? * 0.05)?)?;
    let step = candle_seconds(|| {
        let y = x
            .matmul(w1.as_tensor())?
            .gelu_erf()?
            .matmul(w2.as_tensor())?;
        let loss = y.sqr()?.mean_all()?;
        // candle is eager: `backward` computes the gradients
        loss.backward().map(drop)
    })?;
    Ok(vec![
        ms("candle_matmul_12672x256x1024_ms", mm),
        ms("candle_gelu_erf_12672x1024_ms", gelu),
        ms("candle_softmax_64x4x198x198_ms", softmax),
        ms("candle_feedforward_step_12672x256x1024_ms", step),
    ])
}

/// The same feed-forward step on our default backend, with the fused kernels.
fn burn_feedforward_step() -> Result<Measurement> {
    let dev = Backend::from_env()?.device();
    dev.seed(0);
    let ad = dev.autodiff();
    let x = randn([TOKENS, 256], &ad);
    let w1 = randn([256, 1024], &ad).mul_scalar(0.05).require_grad();
    let w2 = randn([1024, 256], &ad).mul_scalar(0.05).require_grad();
    let s = seconds(3, || {
        let y = model::kernels::gelu(x.clone().matmul(w1.clone())).matmul(w2.clone());
        let grads = y.powi_scalar(2).mean().backward();
        let _ = w1.grad(&grads).map(|g| g.into_data());
    });
    Ok(ms("ours_feedforward_step_12672x256x1024_ms", s))
}

/// Candle's measurements, then ours for the feed-forward step.
pub fn bench_candle() -> Result<Vec<Measurement>> {
    let mut out = candle_ops()?;
    out.push(burn_feedforward_step()?);
    Ok(out)
}
