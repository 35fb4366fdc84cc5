//! Latent consistency sampling (MotionLCM on diffusers' `LCMScheduler`) and the guidance-scale
//! embedding that a distilled network reads in place of classifier-free guidance.
//!
//! An LCM step at timestep `t` turns the step's ε (the sampler's, whatever the network
//! predicts) into `x̂₀`, applies the consistency
//! boundary condition `denoised = c_out(t)·x̂₀ + c_skip(t)·z_t` with
//! `c_skip = σ²/((s·t)² + σ²)`, `c_out = s·t/√((s·t)² + σ²)` (`s` = 10, `σ` = 0.5), and, except
//! on the last step, noises `denoised` afresh to the next timestep:
//! `z_prev = √ᾱ_prev·denoised + √(1 − ᾱ_prev)·n`. The last step returns `denoised`.

use burn::prelude::*;

use crate::diffusion::{DdimStep, NoiseSchedule, lcm_bounds};
use crate::error::Result;

/// The LCM sampler over `steps` timesteps of the distillation's `original_steps`-step schedule.
#[derive(Debug, Clone, PartialEq)]
pub struct Lcm {
    /// The training schedule.
    pub schedule: NoiseSchedule,
    /// Timesteps visited, descending (`999, 499` for 2 of 50 on 1000).
    pub timesteps: Vec<usize>,
}

impl Lcm {
    /// diffusers' `timestep_scaling` default, which MotionLCM keeps.
    pub const TIMESTEP_SCALING: f64 = 10.0;
    /// diffusers' `σ_data`.
    pub const SIGMA_DATA: f64 = 0.5;

    /// `steps` timesteps as `LCMScheduler.set_timesteps` picks them: the distillation schedule
    /// `k·i − 1` for `i = 1..=original_steps` (`k = T / original_steps`), reversed, at the
    /// indices `⌊j·original_steps/steps⌋`. An error names the bound that `steps` or
    /// `original_steps` breaks.
    pub fn new(schedule: NoiseSchedule, steps: usize, original_steps: usize) -> Result<Self> {
        let train = schedule.len();
        lcm_bounds(train, steps, original_steps)?;
        let k = train / original_steps;
        let timesteps = (0..steps)
            .map(|j| {
                let index = j * original_steps / steps;
                (original_steps - index) * k - 1
            })
            .collect();
        Ok(Self {
            schedule,
            timesteps,
        })
    }

    /// `(c_skip, c_out)` of the boundary condition at timestep `t`.
    pub fn boundary(&self, t: usize) -> (f64, f64) {
        let st = t as f64 * Self::TIMESTEP_SCALING;
        let s2 = Self::SIGMA_DATA * Self::SIGMA_DATA;
        (s2 / (st * st + s2), st / (st * st + s2).sqrt())
    }

    /// Whether step `i` noises its result (every step but the last).
    pub fn noises(&self, i: usize) -> bool {
        i + 1 < self.timesteps.len()
    }

    /// Step `i` from `z_t` with the predicted noise `eps` (both `[B, k, d]`; the sampler hands
    /// every rule ε, converted from the network's parameterisation); `noise` `[B, k, d]` (standard normal) re-noises every step but the
    /// last ([`Self::noises`]). `prev` is the next latent, `pred_original` the consistency
    /// estimate `denoised`; on the last step they are the same.
    pub fn step(
        &self,
        z_t: Tensor<3>,
        eps: Tensor<3>,
        i: usize,
        noise: Option<Tensor<3>>,
    ) -> DdimStep {
        let t = self.timesteps[i];
        let b = z_t.dims()[0];
        let x0 = self
            .schedule
            .predicted_origin(z_t.clone(), eps, &vec![t; b]);
        let (c_skip, c_out) = self.boundary(t);
        let denoised = x0.mul_scalar(c_out) + z_t.mul_scalar(c_skip);
        let prev = match (self.timesteps.get(i + 1), noise) {
            (Some(&p), Some(n)) => {
                let a = self.schedule.alphas_cumprod[p];
                denoised.clone().mul_scalar(a.sqrt()) + n.mul_scalar((1.0 - a).sqrt())
            }
            _ => denoised.clone(),
        };
        DdimStep {
            prev,
            pred_original: denoised,
        }
    }
}

/// MotionLCM's guidance-scale embedding of classifier-free scales `w` `[B]` (7.5 in the
/// release): with `w' = (w − 1)·1000` and `f_j = exp(−ln(10⁴)·j/(half − 1))`, the features
/// `[sin(w'·f_j), cos(w'·f_j)]` (sine first, zero-padded to an odd `dim`) → `[B, dim]`.
///
/// The arguments reach thousands of radians, where one `f32` rounding moves a feature by about
/// 10⁻⁴, so they are formed on the host in `f32` in the official code's order (`w'`, then
/// `f_j` from the `f32` exponent step, then the product) and only the sine is taken in `f64`.
pub fn guidance_embedding(w: Tensor<1>, dim: usize) -> Tensor<2> {
    let device = w.device();
    let scales: Vec<f32> = w
        .into_data()
        .convert::<f32>()
        .try_to_vec::<f32>()
        .expect("a float tensor reads back as f32");
    let half = dim / 2;
    let step = 10_000f32.ln() / (half.max(2) - 1) as f32;
    let freqs: Vec<f32> = (0..half).map(|j| (j as f32 * -step).exp()).collect();
    let mut values = Vec::with_capacity(scales.len() * dim);
    for &w in &scales {
        let scaled = (w - 1.0) * 1000.0;
        let args: Vec<f64> = freqs.iter().map(|&f| f64::from(scaled * f)).collect();
        values.extend(args.iter().map(|a| a.sin() as f32));
        values.extend(args.iter().map(|a| a.cos() as f32));
        if dim % 2 == 1 {
            values.push(0.0);
        }
    }
    Tensor::from_data(TensorData::new(values, [scales.len(), dim]), &device)
}
