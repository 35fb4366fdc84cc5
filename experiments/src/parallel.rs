//! Data-parallel training steps (`--devices`): a step's batch is split by rows into one shard
//! per listed device; each device computes its shard's loss and gradients on a fork of the
//! model (Burn's `Module::fork`), the gradients move to the first device
//! (`GradientsParams::to_device`) and are summed there (`GradientsAccumulator`), and the
//! optimiser steps once on the first device. This is Burn's main-device strategy; it runs on
//! every backend (Burn's own collective all-reduce is implemented for CUDA only in 0.22.1).
//!
//! Exactness: a shard's loss is its rows' mean loss times its share of the batch, and its
//! random draws are per sample ([`sample_normals`]), so the shards' gradients sum to the
//! one-device gradient of the same batch up to floating-point rounding.

use std::ops::Range;

use anyhow::{Result, anyhow};
use burn::optim::{GradientsAccumulator, GradientsParams};
use burn::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::train::{Objective, StepLoss};

/// Rows `rows` of a step's batch of `of` samples, computed on the plain device `device`.
#[derive(Debug, Clone)]
pub struct Shard {
    /// The batch rows of this shard.
    pub rows: Range<usize>,
    /// Samples in the whole batch.
    pub of: usize,
    /// The shard's plain device (`.autodiff()` for the trained model).
    pub device: Device,
}

impl Shard {
    /// The whole batch of `of` samples on `device`.
    pub fn whole(of: usize, device: &Device) -> Self {
        Self {
            rows: 0..of,
            of,
            device: device.clone(),
        }
    }

    /// The shard's share of the batch, the weight of its mean loss.
    pub fn weight(&self) -> f64 {
        self.rows.len() as f64 / self.of.max(1) as f64
    }

    /// `loss` (a mean over the shard's rows) weighted by [`Self::weight`].
    pub fn weighted(&self, loss: StepLoss) -> StepLoss {
        let w = self.weight();
        StepLoss {
            total: loss.total.mul_scalar(w),
            terms: loss
                .terms
                .into_iter()
                .map(|(n, t)| (n, t.mul_scalar(w)))
                .collect(),
        }
    }
}

/// A batch of `of` samples split into `devices.len()` contiguous shards of near-equal size,
/// shard `k` on `devices[k]`.
pub fn shards(of: usize, devices: &[Device]) -> Vec<Shard> {
    let n = devices.len().max(1);
    devices
        .iter()
        .enumerate()
        .map(|(k, d)| Shard {
            rows: k * of / n..(k + 1) * of / n,
            of,
            device: d.clone(),
        })
        .collect()
}

/// Standard-normal draws `[rows.len() · per_sample]` (row-major) for the samples `rows` of
/// step `step`'s batch. Sample `i` draws from its own generator of `(seed, step, i, stream)`,
/// so the values do not depend on how the batch is split, nor on the device.
pub fn sample_normals(
    seed: u64,
    step: usize,
    stream: u64,
    rows: Range<usize>,
    per_sample: usize,
) -> Vec<f32> {
    let mut out = Vec::with_capacity(rows.len() * per_sample);
    for i in rows {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ stream.wrapping_mul(0xA076_1D64_78BD_642F));
        rng.set_stream(((step as u64) << 24) ^ i as u64);
        out.extend((0..per_sample).map(|_| {
            let v: f32 = StandardNormal.sample(&mut rng);
            v
        }));
    }
    out
}

/// [`sample_normals`] as a tensor `[rows, dims…]` on `device`.
pub fn normal_tensor<const D: usize>(
    seed: u64,
    step: usize,
    stream: u64,
    rows: Range<usize>,
    dims: [usize; D],
    device: &Device,
) -> Tensor<D> {
    let per_sample = dims[1..].iter().product();
    let values = sample_normals(seed, step, stream, rows, per_sample);
    Tensor::from_data(TensorData::new(values, dims), device)
}

/// One shard's result: its index, loss, logged terms and gradients (on the first device).
type ShardResult = (usize, f64, Vec<f64>, GradientsParams);

/// The loss, terms and summed gradients (on `main`, an autodiff device) of step `step` split
/// over `devices`. One thread per distinct device runs its shards in order, re-seeding the
/// device before each with `seed_of(k)`, so repeated runs draw the same dropout masks.
pub fn step_gradients<O>(
    objective: &O,
    model: &O::Model,
    step: usize,
    devices: &[Device],
    main: &Device,
    seed_of: impl Fn(usize) -> u64 + Sync,
) -> Result<(f64, Vec<f64>, GradientsParams)>
where
    O: Objective + Sync,
{
    let mut groups: Vec<(Device, Vec<(usize, Shard)>)> = Vec::new();
    for (k, s) in shards(objective.samples_per_step(), devices)
        .into_iter()
        .enumerate()
    {
        match groups.iter_mut().find(|(d, _)| *d == s.device) {
            Some((_, list)) => list.push((k, s)),
            None => groups.push((s.device.clone(), vec![(k, s)])),
        }
    }
    let seed_of = &seed_of;
    let mut results: Vec<ShardResult> = std::thread::scope(|scope| {
        let handles: Vec<_> = groups
            .into_iter()
            .map(|(device, list)| {
                let local = model.clone().fork(&device.clone().autodiff());
                scope.spawn(move || -> Result<Vec<ShardResult>> {
                    list.into_iter()
                        .map(|(k, shard)| {
                            device.seed(seed_of(k));
                            device.clone().autodiff().seed(seed_of(k));
                            let out = objective.shard_loss(&local, step, &shard)?;
                            let (loss, terms, grads) = out.backward(&local);
                            Ok((k, loss, terms, grads.to_device(main, &local)))
                        })
                        .collect()
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .map_err(|_| anyhow!("a data-parallel shard's thread panicked"))?
            })
            .collect::<Result<Vec<_>>>()
            .map(|v| v.into_iter().flatten().collect())
    })?;
    results.sort_by_key(|r| r.0);
    let mut accumulator = GradientsAccumulator::<O::Model>::new();
    let (mut loss, mut terms) = (0.0, Vec::new());
    for (_, l, t, grads) in results {
        loss += l;
        terms.resize(t.len(), 0.0);
        terms.iter_mut().zip(&t).for_each(|(a, b)| *a += b);
        accumulator.accumulate(model, grads);
    }
    Ok((loss, terms, accumulator.grads()))
}
