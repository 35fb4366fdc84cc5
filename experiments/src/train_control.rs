//! `train-control`: the trajectory ControlNet, keypose adapter and 3D encoders on top of a
//! frozen `train-mld` run (VAE and denoiser frozen), with `L_recon + λ_tr L_tr + λ_key L_key`
//! on the one-step clean estimate decoded by the frozen VAE.

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::Result;
use burn::data::dataloader::batcher::Batcher;
use burn::prelude::*;
use burn::tensor::Distribution;
use data::conditions::condition_stats;
use data::{ConditionBatch, ConditionBatcher, ConditionDataset, KeyposeTable};
use model::diffusion::NoiseSchedule;
use model::{
    ConditionLossSpace, Conditions, ControlLossConfig, ControlVariant, ControlledDenoiser,
    FeatureNorm, MotionVae, PositionNorm, masked_pose_loss, masked_position_loss,
};
use rand::Rng;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

use crate::artifacts::{
    MLD_LINK, VAE_LINK, VaeRun, flat, linked_run, load_denoiser, read_config, save_condition_stats,
    save_stats, write_link,
};
use crate::config::StageKind;
use crate::generation::conditions;
use crate::stage::{Stage, StageArgs};
use crate::texts::{TextTable, action_words};
use crate::train::{Objective, StepLoss, step_rng};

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
}

/// Condition statistics on the device.
#[derive(Debug, Clone)]
pub struct ConditionNorm {
    /// Trajectory (canonical positions).
    pub trajectory: PositionNorm,
    /// Keypose (root-relative positions).
    pub keypose: PositionNorm,
}

impl ConditionNorm {
    /// From the data crate's statistics.
    pub fn new(stats: &data::ConditionStats, device: &Device) -> Self {
        let t = &stats.trajectory;
        let k = &stats.keypose;
        Self {
            trajectory: PositionNorm::new(&flat(&t.mean), &flat(&t.std), device),
            keypose: PositionNorm::new(&flat(&k.mean), &flat(&k.std), device),
        }
    }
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
    /// The training batch of `step` (items depend only on the seed and the step).
    pub fn batch(&self, step: usize) -> Result<ConditionBatch> {
        let n = self.train.cases().len();
        let mut cached: Option<(u64, Vec<usize>)> = None;
        let mut items = Vec::with_capacity(self.batch_size);
        for i in 0..self.batch_size {
            let g = step * self.batch_size + i;
            let epoch = (g / n) as u64;
            if cached.as_ref().is_none_or(|(e, _)| *e != epoch) {
                let mut p: Vec<usize> = (0..n).collect();
                p.shuffle(&mut ChaCha8Rng::seed_from_u64(self.seed ^ 0xC0DE ^ epoch));
                cached = Some((epoch, p));
            }
            self.train.epoch().set(epoch);
            let index = cached.as_ref().expect("set above").1[g % n];
            items.push(self.train.item(index)?);
        }
        Ok(self.batcher.batch(items, &self.device))
    }

    /// In the ControlNet-first phase (`first`) of a chaining variant: a copy of `model` (the
    /// same parameters) with the second branch skipped.
    fn phase_model(&self, model: &ControlledDenoiser, first: bool) -> Option<ControlledDenoiser> {
        (first && model.chains_controlnet()).then(|| {
            let mut m = model.clone();
            m.controlnet_only = true;
            m
        })
    }

    /// Loss terms of `batch` at timesteps `t` with `noise` (`dropped` marks samples whose
    /// text is dropped).
    fn terms(
        &self,
        model: &ControlledDenoiser,
        batch: &ConditionBatch,
        t: &[usize],
        noise: Tensor<3>,
        dropped: &[bool],
    ) -> Result<GeneratorTerms> {
        let device = noise.device();
        let text = self.texts.batch(&batch.action_words, dropped, &device)?;
        Ok(self.loss.terms(
            model,
            batch.motion.clone(),
            batch.frame_mask.clone(),
            text,
            conditions(batch, &device),
            t,
            noise,
        ))
    }
}

/// The terms of `L_gen`, each a scalar `[1]`.
#[derive(Debug, Clone)]
pub struct GeneratorTerms {
    /// `L_recon + λ_tr L_tr + λ_key L_key`.
    pub total: Tensor<1>,
    /// `L_recon`: ε-MSE.
    pub recon: Tensor<1>,
    /// `L_tr`.
    pub trajectory: Tensor<1>,
    /// `L_key`.
    pub keypose: Tensor<1>,
}

impl GeneratorTerms {
    /// `[total, recon, trajectory, keypose]` read back as numbers.
    fn values(self) -> [f64; 4] {
        [self.total, self.recon, self.trajectory, self.keypose]
            .map(|t| t.into_scalar::<f32>() as f64)
    }
}

/// `L_gen = L_recon + λ_tr L_tr + λ_key L_key` with the frozen VAE.
pub struct GeneratorLoss {
    /// Frozen VAE (plain device).
    pub vae: MotionVae,
    /// DDPM schedule.
    pub schedule: NoiseSchedule,
    /// Loss weights and space.
    pub config: ControlLossConfig,
    /// Feature statistics.
    pub norm: FeatureNorm,
    /// Condition statistics.
    pub cond_norm: ConditionNorm,
}

impl GeneratorLoss {
    /// Loss terms for normalised `motion` `[B, N, 263]` (plain device) with `frame_mask`
    /// `[B, N]`, `text` `[B, D]` and conditions `c` on the model's device, at timesteps `t`
    /// with `noise` `[B, k, d]`.
    #[allow(clippy::too_many_arguments)]
    pub fn terms(
        &self,
        model: &ControlledDenoiser,
        motion: Tensor<3>,
        frame_mask: Tensor<2>,
        text: Tensor<2>,
        c: Conditions,
        t: &[usize],
        noise: Tensor<3>,
    ) -> GeneratorTerms {
        let device = noise.device();
        let z0 = self
            .vae
            .encode(motion, frame_mask.clone())
            .rsample()
            .to_device(&device);
        let z_t = self.schedule.add_noise(z0, noise.clone(), t);
        let tf: Vec<f32> = t.iter().map(|&v| v as f32).collect();
        let ts = Tensor::<1>::from_data(TensorData::new(tf, [t.len()]), &device);
        let eps = model.forward(z_t.clone(), ts, text, &c);
        let recon = (eps.clone() - noise).powi_scalar(2).mean();
        let x0 = self.schedule.predicted_origin(z_t, eps, t);
        let mask = frame_mask.to_device(&device);
        let joints = self.norm.joints(self.vae.decode(x0, mask));
        let weight = |m: &Tensor<3>| {
            if !self.config.alpha_weighting {
                return m.clone();
            }
            let a: Vec<f32> = t
                .iter()
                .map(|&t| self.schedule.alphas_cumprod[t] as f32)
                .collect();
            m.clone() * Tensor::<3>::from_data(TensorData::new(a, [t.len(), 1, 1]), &device)
        };
        let rel = joints.clone() - joints.clone().slice(s![.., .., 0..1, ..]);
        let (traj, key) = (&self.cond_norm.trajectory, &self.cond_norm.keypose);
        let (l_tr, l_key) = match self.config.space {
            ConditionLossSpace::Metres => {
                let target = |n: &PositionNorm, v: Tensor<4>, m: &Tensor<3>| {
                    n.denormalize(v) * m.clone().unsqueeze_dim::<4>(3)
                };
                let tr_target = target(traj, c.trajectory, &c.trajectory_mask);
                let key_target = target(key, c.keypose, &c.keypose_mask);
                (
                    masked_position_loss(joints, tr_target, &weight(&c.trajectory_mask)),
                    masked_pose_loss(rel, key_target, &weight(&c.keypose_mask)),
                )
            }
            ConditionLossSpace::Normalised => (
                masked_position_loss(
                    traj.normalize(joints),
                    c.trajectory,
                    &weight(&c.trajectory_mask),
                ),
                masked_position_loss(key.normalize(rel), c.keypose, &weight(&c.keypose_mask)),
            ),
        };
        let total = recon.clone()
            + l_tr.clone().mul_scalar(self.config.trajectory)
            + l_key.clone().mul_scalar(self.config.keypose);
        GeneratorTerms {
            total,
            recon,
            trajectory: l_tr,
            keypose: l_key,
        }
    }
}

impl Objective for ControlObjective {
    type Model = ControlledDenoiser;

    fn term_names(&self) -> Vec<&'static str> {
        vec!["recon", "trajectory", "keypose"]
    }

    fn validation_names(&self) -> Vec<&'static str> {
        vec!["loss", "recon", "trajectory", "keypose"]
    }

    fn loss(&self, model: &ControlledDenoiser, step: usize) -> Result<StepLoss> {
        let phase = self.phase_model(model, step < self.controlnet_first_steps);
        let model = phase.as_ref().unwrap_or(model);
        let mut rng = step_rng(self.seed, step);
        let batch = self.batch(step)?;
        let b = batch.lengths.len();
        let t: Vec<usize> = (0..b)
            .map(|_| rng.random_range(0..self.loss.schedule.len()))
            .collect();
        let dropped: Vec<bool> = (0..b).map(|_| rng.random_bool(self.text_dropout)).collect();
        let ad = model.base.positions.device();
        let [k, d] = [model.base.latent_tokens, model.base.positions.dims()[1]];
        let noise = Tensor::random([b, k, d], Distribution::Normal(0.0, 1.0), &ad);
        let terms = self.terms(model, &batch, &t, noise, &dropped)?;
        Ok(StepLoss {
            total: terms.total,
            terms: vec![
                ("recon", terms.recon),
                ("trajectory", terms.trajectory),
                ("keypose", terms.keypose),
            ],
        })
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
            let [k, d] = [model.base.latent_tokens, model.base.positions.dims()[1]];
            let noise = Tensor::random([b, k, d], Distribution::Normal(0.0, 1.0), &self.device);
            let terms = self.terms(model, batch, &t, noise, &vec![false; b])?;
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
    let vae = VaeRun::load(&linked_run(&args.mld, VAE_LINK)?, &stage.device)?.vae;
    let train = stage.split(&c.data.train_split)?;
    let val = stage.split(&c.data.val_split)?;
    let keyposes = Arc::new(KeyposeTable::of_root(&c.data.root)?);
    let stats = condition_stats(&c.conditions, &train)?;
    let words = action_words(&[&train, &val]);
    let texts = TextTable::load(&c.data.text_model, &c.data.root, &words)?;
    let base = load_denoiser(&mld_config.denoiser, texts.dim, &args.mld, &stage.autodiff)?;
    let batcher = ConditionBatcher::new(stats.clone());
    let bs = c.train_control.batch_size;
    let val_set = ConditionDataset::eval(
        val.clone(),
        keyposes.clone(),
        c.conditions.clone(),
        data::Protocol::Average,
        c.seed,
    )?;
    let cases = val_set.cases().len().min(c.train_control.val_batches * bs);
    let val_batches = (0..cases)
        .collect::<Vec<_>>()
        .chunks(bs)
        .map(|idx| {
            let items = idx
                .iter()
                .map(|&i| val_set.item(i))
                .collect::<data::Result<Vec<_>>>()?;
            Ok(batcher.batch(items, &stage.device))
        })
        .collect::<Result<Vec<_>>>()?;
    let objective = ControlObjective {
        train: ConditionDataset::train(train.clone(), keyposes, c.conditions.clone(), c.seed)?,
        batcher,
        loss: GeneratorLoss {
            vae,
            schedule: mld_config.diffusion.schedule(),
            config: c.control_loss.clone(),
            norm: FeatureNorm::new(&train.stats.mean, &train.stats.std, &stage.device),
            cond_norm: ConditionNorm::new(&stats, &stage.device),
        },
        texts,
        text_dropout: c.diffusion.text_dropout,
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
        "variant {:?}, {} training windows, {} steps of {bs}",
        c.control.variant,
        objective.train.cases().len(),
        c.train_control.steps
    );
    stage.train(&trainer, &objective, model, "control", &intro)?;
    Ok(())
}
