//! The learning-rate schedule: linear warm-up, then half-cosine decay or a constant rate.

use crate::shared::config::{LrDecay, TrainConfig};

/// The learning rate of step `step` (0-based): linear warm-up to `lr` over `warmup_steps`,
/// then half-cosine decay to 0 at `steps` (diffusers' `cosine` schedule) or `lr` throughout
/// ([`LrDecay`]).
pub fn learning_rate(config: &TrainConfig, step: usize) -> f64 {
    let (w, n) = (config.warmup_steps, config.steps);
    if step < w {
        return config.lr * (step + 1) as f64 / w as f64;
    }
    if config.decay == LrDecay::Constant {
        return config.lr;
    }
    let progress = (step - w) as f64 / (n.saturating_sub(w)).max(1) as f64;
    config.lr * 0.5 * (1.0 + (std::f64::consts::PI * progress.min(1.0)).cos())
}
