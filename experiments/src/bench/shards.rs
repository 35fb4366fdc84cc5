//! `s2a bench shards`: one training step of the tiny VAE (`configs/tiny.toml`'s shape and
//! loss, batch 32 of 40 frames) with its batch whole, as one shard computes it, and split in
//! two shards computed at once (`shards = 2`, [`crate::train::parallel::step_gradients`]).

use anyhow::Result;
use burn::optim::GradientsParams;
use burn::prelude::*;
use std::path::Path;

use anyhow::Context;
use model::{Backend, FeatureNorm, MotionVae, VaeLossConfig};

use super::mld::{randn, seconds};
use super::timer::Measurement;
use crate::shared::config::ExperimentConfig;
use crate::train::objective::{Objective, StepLoss};
use crate::train::{objective::Shard, parallel::step_gradients};

/// Samples per step and frames per sample.
const BATCH: [usize; 2] = [32, 40];

/// The VAE loss on fixed motions `[B, N, 263]` (plain device), reconstructed from the posterior
/// mean.
struct Reconstruction {
    motion: Tensor<3>,
    norm: FeatureNorm,
    loss: VaeLossConfig,
}

impl Objective for Reconstruction {
    type Model = MotionVae;

    fn term_names(&self) -> Vec<&'static str> {
        Vec::new()
    }

    fn validation_names(&self) -> Vec<&'static str> {
        vec!["loss"]
    }

    fn validate(&self, _model: &MotionVae, _done: usize) -> Result<Vec<f64>> {
        Ok(vec![0.0])
    }

    fn samples_per_step(&self) -> usize {
        BATCH[0]
    }

    const SPLITS: bool = true;

    fn shard_loss(&self, model: &MotionVae, _step: usize, shard: &Shard) -> Result<StepLoss> {
        let ad = shard.device.clone().autodiff();
        let x = self.motion.clone().slice(shard.rows.clone()).to_device(&ad);
        let mask = Tensor::<2>::ones([shard.rows.len(), BATCH[1]], &ad);
        let dist = model.encode(x.clone(), mask.clone());
        let rec = model.decode(dist.mean.clone(), mask.clone());
        let total = self.loss.loss(rec, x, &mask, &dist, &self.norm).total;
        Ok(shard.weighted(StepLoss {
            total,
            terms: Vec::new(),
        }))
    }
}

/// Milliseconds per step, whole and in two shards, and the speed-up.
pub fn bench_shards() -> Result<Vec<Measurement>> {
    let path = Path::new("configs/tiny.toml");
    let config = ExperimentConfig::read(path).with_context(|| {
        format!(
            "bench shards reads {} (run it from the repository root)",
            path.display()
        )
    })?;
    let dev = Backend::from_env()?.device();
    dev.seed(0);
    let ad = dev.clone().autodiff();
    let objective = Reconstruction {
        motion: randn([BATCH[0], BATCH[1], 263], &dev).mul_scalar(0.5),
        norm: FeatureNorm::new(&[0.0; 263], &[1.0; 263], &dev),
        loss: config.vae_loss.clone(),
    };
    let model = config.vae.init(&ad);
    let mut optim = super::adamw(0.0);
    let mut whole = model.clone();
    let one = seconds(20, || {
        let out = objective
            .whole_loss(&whole, 0, &dev)
            .expect("the benchmark's loss");
        let grads = GradientsParams::from_grads(out.total.backward(), &whole);
        whole = optim.step(1e-4, whole.clone(), grads);
    });
    let mut optim = super::adamw(0.0);
    let mut split = model;
    let plain = [dev.clone()];
    let two = seconds(20, || {
        let (_, _, grads) = step_gradients(&objective, &split, 0, (2, &plain), &ad, |k| k as u64)
            .expect("the benchmark's shards");
        split = optim.step(1e-4, split.clone(), grads);
    });
    let ms = |name: &str, s: f64| Measurement {
        name: format!("tiny_vae_step_b32_{name}_ms"),
        value: s * 1e3,
        unit: "ms",
    };
    Ok(vec![
        ms("whole", one),
        ms("two_shards", two),
        Measurement {
            name: "tiny_vae_step_two_shards_speedup".into(),
            value: one / two,
            unit: "x",
        },
    ])
}
