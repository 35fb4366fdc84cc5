//! Seeded Gaussian noise that threads can draw at once. The backend keeps one random state
//! per process: seeding it and drawing are two calls, so two generations running side by side
//! (the animator's workers) would interleave them. Here the pair is one step.

use std::sync::Mutex;

use burn::prelude::*;
use burn::tensor::Distribution;

/// Standard normal noise of `shape` from the backend's generator seeded with `seed`: the same
/// values as `device.seed(seed)` then `Tensor::random`, whatever other threads draw meanwhile.
pub fn seeded_normal<const D: usize>(shape: [usize; D], seed: u64, device: &Device) -> Tensor<D> {
    static DRAW: Mutex<()> = Mutex::new(());
    let _one_at_a_time = DRAW.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
    device.seed(seed);
    Tensor::random(shape, Distribution::Normal(0.0, 1.0), device)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_racing_on_threads_are_the_seeded_ones() {
        let device = Device::flex();
        let values = |t: Tensor<2>| t.into_data().try_to_vec::<f32>().unwrap();
        let alone: Vec<_> = (0..4u64)
            .map(|s| values(seeded_normal([64, 64], s, &device)))
            .collect();
        let raced: Vec<Vec<Vec<f32>>> = std::thread::scope(|scope| {
            let handles: Vec<_> = (0..4u64)
                .map(|s| {
                    let device = device.clone();
                    scope.spawn(move || {
                        (0..50)
                            .map(|_| values(seeded_normal([64, 64], s, &device)))
                            .collect()
                    })
                })
                .collect();
            handles.into_iter().map(|h| h.join().unwrap()).collect()
        });
        for (s, draws) in raced.iter().enumerate() {
            assert!(draws.iter().all(|d| d == &alone[s]), "seed {s}");
        }
        assert_ne!(alone[0], alone[1]);
    }
}
