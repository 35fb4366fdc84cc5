//! `train-mld`: the latent denoiser on latents of the frozen VAE, conditioned on action-word
//! embeddings with text dropout for classifier-free guidance; at the end, guided DDIM samples
//! of every test action word are scored by a nearest-neighbour recogniser.

use std::path::{Path, PathBuf};

use anyhow::{Result, bail};
use burn::prelude::*;
use burn::tensor::Distribution;
use model::diffusion::{LatentMap, NoiseSchedule};
use model::{Denoiser, FeatureNorm, LatentNorm, LatentStats, MotionVae};

use crate::shared::artifacts::{
    LATENT_STATS, MldRun, VAE_LINK, VaeRun, save_stats, write_json, write_link,
};
use crate::shared::config::StageKind;
use crate::shared::generation::generate_labelled;
use crate::shared::motions::{MotionBatch, MotionSampler};
use crate::shared::recognition::{Labelled, recognise};
use crate::shared::texts::{TextTable, action_words};
use crate::train::{objective::Shard, parallel::normal_tensor};
use crate::train::{
    objective::{Objective, StepLoss},
    rng::diffusion_draws,
};
use crate::{
    shared::poses::poses,
    train::stage::{Stage, StageArgs},
};

/// `s2a train-mld` arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct TrainMldArgs {
    #[command(flatten)]
    /// Shared stage arguments.
    pub stage: StageArgs,
    /// The `train-vae` run whose VAE encodes the training latents.
    #[arg(long)]
    pub vae: PathBuf,
    /// Generated samples per test action word for the recognition score.
    #[arg(long, default_value_t = 8)]
    pub samples_per_word: usize,
}

/// A fixed validation batch: its crops, timesteps, VAE latents and noise.
pub struct ValidationBatch {
    /// The crops.
    pub batch: MotionBatch,
    /// One timestep per sample, spread over the schedule.
    pub timesteps: Vec<usize>,
    /// Sampled VAE latents `[B, k, d]`.
    pub z0: Tensor<3>,
    /// Noise `[B, k, d]`.
    pub noise: Tensor<3>,
}

/// The denoising objective.
pub struct MldObjective {
    /// Training crops.
    pub train: MotionSampler,
    /// The frozen VAE (plain device).
    pub vae: MotionVae,
    /// Copies of it on the other `--devices`, made once.
    pub vae_copies: Vec<(Device, MotionVae)>,
    /// Action-word embeddings.
    pub texts: TextTable,
    /// The DDPM schedule.
    pub schedule: NoiseSchedule,
    /// Probability of the empty prompt.
    pub text_dropout: f64,
    /// How a crop's latent becomes `z₀`.
    pub latent: LatentMap,
    /// Samples per step.
    pub batch_size: usize,
    /// Run seed.
    pub seed: u64,
    /// Plain device.
    pub device: Device,
    /// Validation: batches with fixed timesteps and noise.
    pub val: Vec<ValidationBatch>,
}

impl MldObjective {
    /// The denoiser's output `[B, k, d]` at `z0` `[B, k, d]` noised by `noise` at `t`.
    fn predict(
        &self,
        model: &Denoiser,
        z0: Tensor<3>,
        noise: Tensor<3>,
        t: &[usize],
        text: Tensor<2>,
    ) -> Tensor<3> {
        let device = noise.device();
        let z_t = self.schedule.add_noise(z0, noise, t);
        let tf: Vec<f32> = t.iter().map(|&v| v as f32).collect();
        let ts = Tensor::<1>::from_data(TensorData::new(tf, [t.len()]), &device);
        model.forward(z_t, ts, text, None)
    }

    /// Fixed validation inputs for `batches`: timesteps spread over the schedule, noise and
    /// VAE latents (`latent` of each posterior, as `z₀`) from a generator seeded by the run seed.
    pub fn validation_set(
        vae: &MotionVae,
        latent: LatentMap,
        batches: Vec<MotionBatch>,
        steps: usize,
        seed: u64,
        device: &Device,
    ) -> Vec<ValidationBatch> {
        device.seed(seed ^ 0x7A11);
        batches
            .into_iter()
            .enumerate()
            .map(|(k, batch)| {
                let n = batch.lengths.len();
                let timesteps = model::diffusion::spread_timesteps(k * n, n, steps);
                let z0 =
                    latent.to_diffusion(vae.encode(batch.motion.clone(), batch.frame_mask.clone()));
                let noise = Tensor::random(z0.dims(), Distribution::Normal(0.0, 1.0), device);
                ValidationBatch {
                    batch,
                    timesteps,
                    z0,
                    noise,
                }
            })
            .collect()
    }
}

impl Objective for MldObjective {
    type Model = Denoiser;

    fn term_names(&self) -> Vec<&'static str> {
        vec!["text_dropped"]
    }

    fn validation_names(&self) -> Vec<&'static str> {
        vec![self.schedule.prediction.mse_name()]
    }

    const SPLITS: bool = true;

    fn shard_loss(&self, model: &Denoiser, step: usize, shard: &Shard) -> Result<StepLoss> {
        let crops = self.train.train_crops(step, self.batch_size);
        let rows = shard.rows.clone();
        let device = &shard.device;
        let batch = self.train.batch(&crops[rows.clone()], device);
        let vae = self
            .vae_copies
            .iter()
            .find(|(d, _)| d == device)
            .map_or(&self.vae, |(_, v)| v);
        let dist = vae.encode(batch.motion, batch.frame_mask);
        let dims = dist.mean.dims();
        let draw = |stream| normal_tensor(self.seed, step, stream, rows.clone(), dims, device);
        let z0 = self.latent.to_diffusion_with(dist, draw(1)).autodiff();
        let (t, dropped) = diffusion_draws(
            self.seed,
            step,
            crops.len(),
            self.schedule.len(),
            self.text_dropout,
        );
        let (t, dropped) = (&t[rows.clone()], &dropped[rows.clone()]);
        let ad = z0.device();
        let text = self.texts.batch(&batch.action_words, dropped, &ad)?;
        let noise = draw(2).autodiff();
        let out = self.predict(model, z0.clone(), noise.clone(), t, text);
        let loss = self.schedule.training_loss(out, z0, noise, t);
        let frac = dropped.iter().filter(|&&d| d).count() as f32 / rows.len().max(1) as f32;
        Ok(shard.weighted(StepLoss {
            total: loss,
            terms: vec![("text_dropped", Tensor::<1>::from_floats([frac], &ad))],
        }))
    }

    fn validate(&self, model: &Denoiser, _done: usize) -> Result<Vec<f64>> {
        let mut sum = 0.0;
        for v in &self.val {
            let t = &v.timesteps;
            let none = vec![false; t.len()];
            let text = self
                .texts
                .batch(&v.batch.action_words, &none, &self.device)?;
            // the plain MSE of the target, whatever the training weights
            let out = self.predict(model, v.z0.clone(), v.noise.clone(), t, text);
            let l = self
                .schedule
                .squared_error(out, v.z0.clone(), v.noise.clone(), t);
            sum += l.mean().into_scalar::<f32>() as f64;
        }
        Ok(vec![sum / self.val.len().max(1) as f64])
    }

    fn samples_per_step(&self) -> usize {
        self.batch_size
    }
}

/// `s2a train-mld`.
pub fn run(args: &TrainMldArgs) -> Result<()> {
    let stage = Stage::open(&args.stage, StageKind::Mld)?;
    let c = &stage.config;
    let vae_run = load_vae(&args.vae, &stage)?;
    let latent = vae_run.config.vae.latent_shape();
    let vae = vae_run.vae;
    write_link(&stage.run.path, VAE_LINK, &args.vae)?;
    let train = stage.split(&c.data.train_split)?;
    let val = stage.split(&c.data.val_split)?;
    let test = stage.split(&c.data.test_split)?;
    let sampler = MotionSampler::new(train, &c.data, c.seed);
    let val_sampler = MotionSampler::new(val, &c.data, c.seed);
    let test_sampler = MotionSampler::new(test, &c.data, c.seed);
    let words = action_words(&[&sampler.data, &val_sampler.data, &test_sampler.data]);
    let texts = TextTable::load(&c.data.text_model, &c.data.root, &words)?;
    let bs = c.train_mld.batch_size;
    let stats = latent_stats(c.diffusion.latent_norm, &vae, &sampler, bs, &stage.device)?;
    if let Some(s) = &stats {
        write_json(&stage.run.path.join(LATENT_STATS), s)?;
    }
    let latents = c.diffusion.latents(stats, latent)?;
    let val_batches = val_sampler.fixed_batches(c.train_mld.val_batches * bs, bs, &stage.device);
    let objective = MldObjective {
        val: MldObjective::validation_set(
            &vae,
            latents.clone(),
            val_batches,
            c.diffusion.train_steps,
            c.seed,
            &stage.device,
        ),
        train: sampler.clone(),
        vae_copies: stage
            .devices
            .iter()
            .filter(|d| **d != stage.device)
            .map(|d| (d.clone(), vae.clone().to_device(d)))
            .collect(),
        vae: vae.clone(),
        texts: texts.clone(),
        schedule: c.diffusion.schedule(),
        text_dropout: c.diffusion.text_dropout,
        latent: latents.clone(),
        batch_size: bs,
        seed: c.seed,
        device: stage.device.clone(),
    };
    let trainer = stage.trainer(&c.train_mld, &args.stage);
    let intro = format!(
        "{} action words ({}), {} steps of {bs}",
        words.len(),
        texts.encoder,
        c.train_mld.steps
    );
    let model = c.denoiser.init(texts.dim, &stage.autodiff);
    let Some(trained) = stage.train(&trainer, &objective, model, "mld", &intro)? else {
        return Ok(());
    };
    // Recognition of guided samples of every test word.
    let denoiser = trained.valid();
    let generator = MldRun {
        denoiser,
        vae,
        diffusion: c.diffusion.clone(),
        latents,
        texts,
        norm: FeatureNorm::new(
            &sampler.data.stats.mean,
            &sampler.data.stats.std,
            &stage.device,
        ),
        device: stage.device.clone(),
    };
    save_stats(&stage.run.path, &sampler.data.stats)?;
    recognition_report(&stage, &generator, &test_sampler, args.samples_per_word)
}

/// The VAE run at `path`, its latent checked against the denoiser's.
fn load_vae(path: &Path, stage: &Stage) -> Result<VaeRun> {
    let c = &stage.config;
    let run = VaeRun::load(path, &stage.device)?;
    let latent = run.config.vae.latent_shape();
    if latent != [c.denoiser.latent_tokens, c.denoiser.transformer.d_model] {
        bail!(
            "{}: the VAE's latent {latent:?} differs from the denoiser's [{}, {}]",
            path.display(),
            c.denoiser.latent_tokens,
            c.denoiser.transformer.d_model
        );
    }
    Ok(run)
}

/// Nearest-neighbour recognition of `generator`'s guided samples of every test word against
/// the test windows, written to `test_metrics.json` and printed.
fn recognition_report(
    stage: &Stage,
    generator: &MldRun,
    test_sampler: &MotionSampler,
    samples_per_word: usize,
) -> Result<()> {
    let c = &stage.config;
    let bs = c.train_mld.batch_size;
    let test_words = action_words(&[&test_sampler.data]);
    let frames = c.data.crop_min_frames;
    let generated = generate_labelled(generator, &test_words, samples_per_word, frames, c.seed)?;
    let mut references = Vec::new();
    for batch in test_sampler.fixed_batches(test_sampler.len(), bs, &stage.device) {
        let joints = generator.norm.joints(batch.motion.clone());
        for (b, word) in batch.action_words.iter().enumerate() {
            references.push(Labelled {
                word: word.clone(),
                joints: poses(&joints, b, batch.lengths[b])?,
            });
        }
    }
    let report = recognise(&generated, &references);
    write_json(&stage.run.path.join("test_metrics.json"), &report)?;
    println!(
        "train-mld: nearest-neighbour recognition of {} guided samples: accuracy {:.3} (chance {:.3}, {} classes)",
        report.samples, report.accuracy, report.chance, report.classes
    );
    Ok(())
}

/// The per-element statistics of the training segments' posterior means (one fixed crop each,
/// in batches of `batch`) where `norm` asks for them; their spread is printed.
fn latent_stats(
    norm: LatentNorm,
    vae: &MotionVae,
    sampler: &MotionSampler,
    batch: usize,
    device: &Device,
) -> Result<Option<LatentStats>> {
    if norm == LatentNorm::None {
        return Ok(None);
    }
    let vae = vae.clone().valid();
    let means: Vec<Tensor<3>> = sampler
        .fixed_batches(sampler.len(), batch, device)
        .into_iter()
        .map(|b| vae.encode(b.motion, b.frame_mask).mean)
        .collect();
    let stats = LatentStats::of(Tensor::cat(means, 0))?;
    let mut sd = stats.std.clone();
    sd.sort_by(f32::total_cmp);
    let at = |q: f64| sd[((sd.len() - 1) as f64 * q).round() as usize];
    println!(
        "train-mld: per-element latent sd over {} segments: min {:.3}, quartiles {:.3} / {:.3} / {:.3}, max {:.3}",
        sampler.len(),
        at(0.0),
        at(0.25),
        at(0.5),
        at(0.75),
        at(1.0)
    );
    Ok(Some(stats))
}
