//! `train-control`: the trajectory ControlNet, keypose adapter and 3D encoders on top of a
//! frozen `train-mld` run (VAE and denoiser frozen), with `L_recon + λ_tr L_tr + λ_key L_key`
//! on the one-step clean estimate decoded by the frozen VAE.

use std::ops::Range;
use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Result, bail};
use burn::data::dataloader::batcher::Batcher;
use burn::prelude::*;
use data::conditions::condition_stats;
use data::{ConditionBatch, ConditionBatcher, ConditionDataset, KeyposeTable};
use model::generator_loss::{GeneratorBatch, GeneratorLoss, GeneratorTerms};
use model::{ConditionSource, ControlVariant, ControlledDenoiser, FeatureNorm};

use crate::shared::artifacts::{
    MLD_LINK, VAE_LINK, VaeRun, condition_norm, linked_run, load_denoiser, mld_latents,
    read_config, save_condition_stats, save_stats, write_link,
};
use crate::shared::config::StageKind;
use crate::shared::generation::conditions;
use crate::shared::texts::{TextTable, action_words};
use crate::train::stage::{Stage, StageArgs};
use crate::train::{objective::Shard, parallel::normal_tensor};
use crate::train::{
    objective::{Objective, StepLoss},
    rng::diffusion_draws,
};

/// `s2a train-control` arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct TrainControlArgs {
    #[command(flatten)]
    /// Shared stage arguments.
    pub stage: StageArgs,
    /// The `train-mld` run whose denoiser (and VAE) stay frozen.
    #[arg(long)]
    pub mld: PathBuf,
    /// Override `control.variant`.
    #[arg(long, value_enum)]
    pub variant: Option<ControlVariant>,
    /// Set λ_tr = λ_key = 0 (Table A1's "w/o L_key & L_tr").
    #[arg(long)]
    pub without_condition_losses: bool,
    /// Override `control.conditions`: `2d` trains the Direct 2D-to-Motion baseline on the
    /// augmented 2D views.
    #[arg(long, value_enum)]
    pub conditions: Option<ConditionSource>,
}

/// The control objective.
pub struct ControlObjective {
    /// Training items.
    pub train: ConditionDataset,
    /// Pads and normalises items.
    pub batcher: ConditionBatcher,
    /// The loss.
    pub loss: GeneratorLoss,
    /// Action-word embeddings.
    pub texts: TextTable,
    /// Text dropout probability.
    pub text_dropout: f64,
    /// What the encoders read.
    pub source: ConditionSource,
    /// Steps in which the trajectory ControlNet trains alone.
    pub controlnet_first_steps: usize,
    /// Samples per step.
    pub batch_size: usize,
    /// Run seed.
    pub seed: u64,
    /// Plain device.
    pub device: Device,
    /// Validation batches (fixed evaluation cases).
    pub val: Vec<ConditionBatch>,
}

impl ControlObjective {
    /// Rows `rows` of the training batch of `step`, built alone (items depend only on the seed
    /// and the step).
    fn rows(&self, step: usize, rows: Range<usize>) -> Result<ConditionBatch> {
        let items = self
            .train
            .step_rows(step, self.batch_size, rows, self.seed)?;
        Ok(self.batcher.batch(items, &self.device))
    }

    /// In the ControlNet-first phase (`first`) of a chaining variant: a copy of `model` (the
    /// same parameters) with the second branch skipped and untracked.
    fn phase_model(&self, model: &ControlledDenoiser, first: bool) -> Option<ControlledDenoiser> {
        (first && model.chains_controlnet()).then(|| {
            let mut m = model.clone();
            m.controlnet_only = true;
            m.adapter = m.adapter.map(|a| a.no_grad());
            m.keypose_encoder = m.keypose_encoder.map(|e| e.no_grad());
            m.keypose_proj = m.keypose_proj.map(|p| p.no_grad());
            m
        })
    }

    /// Loss terms of `batch` at timesteps `t` with `noise` (`dropped` marks samples whose
    /// text is dropped; `posterior` is [`GeneratorBatch::posterior_noise`]).
    fn terms(
        &self,
        model: &ControlledDenoiser,
        batch: &ConditionBatch,
        (t, dropped): (&[usize], &[bool]),
        noise: Tensor<3>,
        posterior: Option<Tensor<3>>,
    ) -> Result<GeneratorTerms> {
        let device = noise.device();
        let text = self.texts.batch(&batch.action_words, dropped, &device)?;
        // the condition losses' 3D targets; the encoders read them too unless trained on 2D
        let targets = conditions(batch, ConditionSource::ThreeD, &device)?;
        let inputs = match self.source {
            ConditionSource::ThreeD => targets.clone(),
            ConditionSource::TwoD => conditions(batch, ConditionSource::TwoD, &device)?,
        };
        let batch = GeneratorBatch {
            motion: batch.motion.clone(),
            frame_mask: batch.frame_mask.clone(),
            text,
            inputs,
            targets,
            timesteps: t.to_vec(),
            noise,
            posterior_noise: posterior,
        };
        Ok(self.loss.terms(model, batch))
    }
}

/// Why `train-control` refuses a shard on another device.
const OTHER_DEVICE: &str = "train-control splits its batches on its one device (shards = N); \
     --devices with other devices applies to train-vae and train-mld";

impl Objective for ControlObjective {
    type Model = ControlledDenoiser;

    fn term_names(&self) -> Vec<&'static str> {
        vec!["recon", "trajectory", "keypose"]
    }

    fn validation_names(&self) -> Vec<&'static str> {
        vec!["loss", "recon", "trajectory", "keypose"]
    }

    const SPLITS: bool = true;

    fn step_model(&self, model: &ControlledDenoiser, step: usize) -> ControlledDenoiser {
        self.phase_model(model, step < self.controlnet_first_steps)
            .unwrap_or_else(|| model.clone())
    }

    /// The shard's rows with their own noise and posterior draws. `L_recon` is a mean over
    /// samples, so the shards sum to the whole batch's; `L_tr` and `L_key` are means over the
    /// shard's conditioned frames, so the sum weights each shard's mean by its rows, not by
    /// its frames (equal where the shards' condition masks hold as many frames).
    fn shard_loss(
        &self,
        model: &ControlledDenoiser,
        step: usize,
        shard: &Shard,
    ) -> Result<StepLoss> {
        if shard.device != self.device {
            bail!(OTHER_DEVICE);
        }
        let rows = shard.rows.clone();
        let batch = self.rows(step, rows.clone())?;
        let (t, dropped) = diffusion_draws(
            self.seed,
            step,
            self.batch_size,
            self.loss.schedule.len(),
            self.text_dropout,
        );
        let shape = model.base.latent_shape(rows.len());
        let draw =
            |stream| normal_tensor(self.seed, step, stream, rows.clone(), shape, &self.device);
        let draws = (&t[rows.clone()], &dropped[rows.clone()]);
        let terms = self.terms(model, &batch, draws, draw(2).autodiff(), Some(draw(1)))?;
        Ok(shard.weighted(StepLoss {
            total: terms.total,
            terms: vec![
                ("recon", terms.recon),
                ("trajectory", terms.trajectory),
                ("keypose", terms.keypose),
            ],
        }))
    }

    fn validate(&self, model: &ControlledDenoiser, done: usize) -> Result<Vec<f64>> {
        // during the ControlNet-first phase, validate what that phase trains
        let phase = self.phase_model(model, done <= self.controlnet_first_steps);
        let model = phase.as_ref().unwrap_or(model);
        let mut sums = [0.0f64; 4];
        self.device.seed(self.seed ^ 0x7A11);
        for (i, batch) in self.val.iter().enumerate() {
            let b = batch.lengths.len();
            let t = model::diffusion::spread_timesteps(i * b, b, self.loss.schedule.len());
            let noise = model.base.latent_noise(b, &self.device);
            let terms = self.terms(model, batch, (&t, &vec![false; b]), noise, None)?;
            for (s, v) in sums.iter_mut().zip(terms.values()) {
                *s += v;
            }
        }
        let n = self.val.len().max(1) as f64;
        Ok(sums.iter().map(|s| s / n).collect())
    }

    fn samples_per_step(&self) -> usize {
        self.batch_size
    }
}

/// `s2a train-control`.
pub fn run(args: &TrainControlArgs) -> Result<()> {
    let stage = Stage::open_with(&args.stage, StageKind::Control, |c| {
        if let Some(v) = args.variant {
            c.control.variant = v;
        }
        if let Some(s) = args.conditions {
            c.control.conditions = s;
        }
        if args.without_condition_losses {
            c.control_loss.trajectory = 0.0;
            c.control_loss.keypose = 0.0;
        }
        if !c.control.variant.chains_controlnet() {
            // nothing to train first: the resolved config records what runs
            c.control.controlnet_first_steps = 0;
        }
        Ok(())
    })?;
    stage.config.validate_control()?;
    let c = &stage.config;
    let mld_config = read_config(&args.mld, "train-mld")?;
    let vae_run = VaeRun::load(&linked_run(&args.mld, VAE_LINK)?, &stage.device)?;
    let (vae, vae_shape) = (vae_run.vae, vae_run.config.vae.latent_shape());
    let train = stage.split(&c.data.train_split)?;
    let val = stage.split(&c.data.val_split)?;
    let keyposes = Arc::new(KeyposeTable::of_root(&c.data.root)?);
    let stats = condition_stats(&c.conditions, &train)?;
    let words = action_words(&[&train, &val]);
    let texts = TextTable::load(&c.data.text_model, &c.data.root, &words)?;
    let base = load_denoiser(&mld_config.denoiser, texts.dim, &args.mld, &stage.autodiff)?;
    let batcher = ConditionBatcher::new(stats.clone());
    let bs = c.train_control.batch_size;
    let val_batches =
        stage.validation_cases(val.clone(), keyposes.clone(), &batcher, &c.train_control)?;
    let objective = ControlObjective {
        train: ConditionDataset::train(train.clone(), keyposes, c.conditions.clone(), c.seed)?,
        batcher,
        loss: GeneratorLoss {
            vae,
            schedule: mld_config.diffusion.schedule(),
            latent: mld_latents(&args.mld, &mld_config.diffusion, vae_shape)?,
            config: c.control_loss.clone(),
            norm: FeatureNorm::new(&train.stats.mean, &train.stats.std, &stage.device),
            cond_norm: condition_norm(&stats, &stage.device),
        },
        texts,
        text_dropout: c.diffusion.text_dropout,
        source: c.control.conditions,
        controlnet_first_steps: c.control.controlnet_first_steps,
        batch_size: bs,
        seed: c.seed,
        device: stage.device.clone(),
        val: val_batches,
    };
    save_stats(&stage.run.path, &train.stats)?;
    save_condition_stats(&stage.run.path, &stats)?;
    write_link(&stage.run.path, MLD_LINK, &args.mld)?;
    let model = c.control.init(base, &stage.autodiff);
    let trainer = stage.trainer(&c.train_control, &args.stage);
    let intro = format!(
        "variant {:?} on {} conditions, {} training windows, {} steps of {bs}",
        c.control.variant,
        c.control.conditions.name(),
        objective.train.cases().len(),
        c.train_control.steps
    );
    stage.train(&trainer, &objective, model, "control", &intro)?;
    Ok(())
}
