//! The seeded generators of a training step: the host generator of each step, the diffusion
//! draws it makes, and the seed of the device generator.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The host generator of step `step`.
pub fn step_rng(seed: u64, step: usize) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(step as u64 + 1);
    rng
}

/// The host draws of diffusion training step `step` for `b` samples, from
/// [`step_rng`]`(seed, step)`: a timestep in `0..timesteps` per sample, then a text-dropout coin
/// of probability `dropout` per sample.
pub fn diffusion_draws(
    seed: u64,
    step: usize,
    b: usize,
    timesteps: usize,
    dropout: f64,
) -> (Vec<usize>, Vec<bool>) {
    let mut rng = step_rng(seed, step);
    let t = (0..b).map(|_| rng.random_range(0..timesteps)).collect();
    let dropped = (0..b).map(|_| rng.random_bool(dropout)).collect();
    (t, dropped)
}

/// Seed of the device generator before step `step`.
pub(crate) fn device_seed(seed: u64, step: usize) -> u64 {
    seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (step as u64).wrapping_add(0x5DEE_CE66)
}
