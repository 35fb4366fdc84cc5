//! Data-parallel training steps (`shards`, `--devices`): a step's batch is split by rows into
//! shards, placed on the listed devices in turn and computed at once. Each shard computes its
//! loss and gradients on a fork of the model's trainable parameters ([`fork_trainable`]:
//! fresh leaves of the same values; the frozen ones are shared), the gradients move to
//! the first device (`GradientsParams::to_device`) and are summed there
//! (`GradientsAccumulator`), and the optimiser steps once on the first device. This is Burn's
//! main-device strategy; it runs on every backend (Burn's own collective all-reduce is
//! implemented for CUDA only in 0.22.1).
//!
//! Exactness: a shard's loss is its rows' mean loss times its share of the batch, and its
//! random draws are per sample ([`sample_normals`]), so where a stage's loss is a mean over
//! samples (`train-mld`; `train-vae` on crops of one length) the shards' gradients sum to the
//! one-device gradient of the same batch up to floating-point rounding. Dropout masks are
//! drawn per shard, so with dropout on the two only agree in distribution.

use std::ops::Range;

use anyhow::{Result, anyhow};
use burn::module::{ModuleMapper, Param};
use burn::optim::{GradientsAccumulator, GradientsParams};
use burn::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use model::kernels::with_mask_seeds;

use crate::train::objective::{Objective, Shard};

/// A batch of `of` samples split into `count` contiguous shards of near-equal size, shard `k`
/// on `devices[k % devices.len()]` (`devices` not empty).
pub fn shards(of: usize, count: usize, devices: &[Device]) -> Vec<Shard> {
    let n = count.max(1);
    (0..n)
        .map(|k| Shard {
            rows: k * of / n..(k + 1) * of / n,
            of,
            device: devices[k % devices.len()].clone(),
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

/// Moves a module to an autodiff device, each trainable tensor a fresh leaf (its graph is the
/// shard's alone), each frozen one as it is (no copy where the device is the same).
struct ForkTrainable(Device);

impl ModuleMapper for ForkTrainable {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let device = self.0.clone();
        param.map(move |t| match t.is_require_grad() {
            true => t.to_device(&device).detach().require_grad(),
            false => t.to_device(&device),
        })
    }
}

/// `model` on the autodiff device `device` for one shard's step: like `Module::fork`, but
/// frozen tensors are not re-created. Forking a frozen model part every step leaves a trace
/// of each copy in Burn 0.22's autodiff graph registry, so steps slow down as a run goes on
/// (train-control's frozen MLD: 15-18 s per 100 steps at the start, 37-39 s after 2,300).
pub fn fork_trainable<M: Module>(model: M, device: &Device) -> M {
    model.map(&mut ForkTrainable(device.clone()))
}

/// One shard's result: its index, loss, logged terms and gradients (on the first device).
type ShardResult = (usize, f64, Vec<f64>, GradientsParams);

/// The loss, terms and summed gradients (on `main`, an autodiff device) of step `step` split
/// into `count` shards over `devices`. Every shard runs at once on its own thread, with its
/// dropout masks seeded by `seed_of(k)` ([`model::kernels::with_mask_seeds`]). The shards on
/// one CPU share its cores out: each gets a thread pool of its share, so that a shard's
/// operations do not queue behind another's in the global pool.
pub fn step_gradients<O>(
    objective: &O,
    model: &O::Model,
    step: usize,
    (count, devices): (usize, &[Device]),
    main: &Device,
    seed_of: impl Fn(usize) -> u64 + Sync,
) -> Result<(f64, Vec<f64>, GradientsParams)>
where
    O: Objective + Sync,
{
    let list = shards(objective.samples_per_step(), count, devices);
    let cores = rayon::current_num_threads();
    let seed_of = &seed_of;
    let mut results: Vec<ShardResult> = std::thread::scope(|scope| {
        let handles: Vec<_> = list
            .iter()
            .enumerate()
            .map(|(k, shard)| {
                let sharing = list.iter().filter(|s| s.device == shard.device).count();
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads((cores / sharing).max(1))
                    .build()
                    .map_err(|e| anyhow!("a data-parallel shard's thread pool: {e}"))?;
                let local = fork_trainable(model.clone(), &shard.device.clone().autodiff());
                let shard = shard.clone();
                Ok(scope.spawn(move || -> Result<ShardResult> {
                    pool.install(move || {
                        with_mask_seeds(seed_of(k), || {
                            let out = objective.shard_loss(&local, step, &shard)?;
                            let (loss, terms, grads) = out.backward(&local);
                            Ok((k, loss, terms, grads.to_device(main, &local)))
                        })
                    })
                }))
            })
            .collect::<Result<_>>()?;
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .map_err(|_| anyhow!("a data-parallel shard's thread panicked"))?
            })
            .collect::<Result<Vec<_>>>()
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
