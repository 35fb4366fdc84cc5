//! `train-align`: the 2D encoders of the mapper (paper Sec. 5) against a frozen `train-control`
//! run. The VAE, the denoiser, the ControlNet, the adapter and the 3D encoders stay frozen;
//! `L_align = L_match + λ_r L_recon + λ_c L_contrast` trains only the 2D encoders, `L_recon`'s
//! gradient reaching them through the frozen generator.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Result, bail};
use burn::data::dataloader::batcher::Batcher;
use burn::prelude::*;
use data::{ConditionBatch, ConditionBatcher, ConditionDataset, FeatureStats, KeyposeTable};
use model::generator_loss::GeneratorLoss;
use model::mapper::{AlignBatch, AlignTerms, align_terms, batch_alignment};
use model::{AlignLossConfig, AlignmentScores, ConditionSource, FeatureNorm, Mapper, MapperConfig};

use crate::shared::artifacts::{
    CONTROL_LINK, ControlRun, MLD_LINK, VAE_LINK, VaeRun, check_control_run, condition_norm,
    linked_run, read_config, save_condition_stats, save_stats, write_link,
};
use crate::shared::config::{ExperimentConfig, StageKind};
use crate::shared::generation::conditions;
use crate::shared::texts::action_words;
use crate::train::stage::{Stage, StageArgs};
use crate::train::{
    objective::{Objective, StepLoss},
    rng::diffusion_draws,
};

/// A term of `L_align` (`--without`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum AlignTerm {
    /// `L_match`.
    Match,
    /// `L_recon`.
    Recon,
    /// `L_contrast`.
    Contrast,
}

/// `s2a train-align` arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct TrainAlignArgs {
    #[command(flatten)]
    /// Shared stage arguments.
    pub stage: StageArgs,
    /// The `train-control` run whose generator and 3D encoders stay frozen.
    #[arg(long)]
    pub control: PathBuf,
    /// Drop a term of `L_align` (its weight set to 0; Table A2's ablations); repeatable.
    #[arg(long, value_enum)]
    pub without: Vec<AlignTerm>,
}

/// The mapper objective.
pub struct AlignObjective {
    /// The frozen generator, its MLD and texts (plain device).
    pub control: ControlRun,
    /// Training items.
    pub train: ConditionDataset,
    /// Pads and normalises items (the control run's statistics).
    pub batcher: ConditionBatcher,
    /// The frozen VAE and the schedule (for `L_recon`).
    pub loss: GeneratorLoss,
    /// Term weights.
    pub weights: AlignLossConfig,
    /// Temperature and form of InfoNCE.
    pub mapper: MapperConfig,
    /// Text dropout probability (as the generator was trained).
    pub text_dropout: f64,
    /// Samples per step.
    pub batch_size: usize,
    /// Run seed.
    pub seed: u64,
    /// Plain device.
    pub device: Device,
    /// Validation batches (fixed evaluation cases).
    pub val: Vec<ConditionBatch>,
}

impl AlignObjective {
    /// The terms of `batch` at timesteps `t` with `noise` (`dropped`: texts dropped).
    fn terms(
        &self,
        mapper: &Mapper,
        batch: &ConditionBatch,
        t: &[usize],
        noise: Tensor<3>,
        dropped: &[bool],
    ) -> Result<AlignTerms> {
        let device = noise.device();
        let three_d = conditions(batch, ConditionSource::ThreeD, &self.device)?;
        let two_d = conditions(batch, ConditionSource::TwoD, &device)?;
        let text = self
            .control
            .texts
            .batch(&batch.action_words, dropped, &device)?;
        let (motion, mask) = (batch.motion.clone(), batch.frame_mask.clone());
        let noised = self.loss.noised(motion, mask, t, noise, None);
        let batch = AlignBatch {
            three_d: &three_d,
            two_d: &two_d,
            noised: &noised,
            text,
        };
        let (schedule, weights) = (&self.loss.schedule, &self.weights);
        let model = &self.control.model;
        Ok(align_terms(
            model,
            mapper,
            schedule,
            batch,
            weights,
            &self.mapper,
        ))
    }

    /// The alignment scores of `batch` in groups of [`RETRIEVAL_GROUP`]: one per token pair
    /// (trajectory, then keypose), with the group sizes.
    fn scores(
        &self,
        mapper: &Mapper,
        batch: &ConditionBatch,
    ) -> Result<Vec<Vec<(AlignmentScores, usize)>>> {
        let three_d = conditions(batch, ConditionSource::ThreeD, &self.device)?;
        let two_d = conditions(batch, ConditionSource::TwoD, &self.device)?;
        Ok(batch_alignment(
            &self.control.model,
            mapper,
            &three_d,
            &two_d,
        ))
    }
}

/// The validation columns of the scores: per token, paired and unpaired cosine and top-1.
const SCORE_NAMES: [&str; 6] = [
    "cos_paired_tr",
    "cos_unpaired_tr",
    "top1_tr",
    "cos_paired_k",
    "cos_unpaired_k",
    "top1_k",
];

impl Objective for AlignObjective {
    type Model = Mapper;

    fn term_names(&self) -> Vec<&'static str> {
        vec!["match", "recon", "contrast"]
    }

    fn validation_names(&self) -> Vec<&'static str> {
        let mut names = vec!["loss", "match", "recon", "contrast"];
        names.extend(SCORE_NAMES);
        names
    }

    fn loss(&self, mapper: &Mapper, step: usize) -> Result<StepLoss> {
        let items = self.train.step_items(step, self.batch_size, self.seed)?;
        let batch = self.batcher.batch(items, &self.device);
        let b = batch.lengths.len();
        let (t, dropped) = diffusion_draws(
            self.seed,
            step,
            b,
            self.loss.schedule.len(),
            self.text_dropout,
        );
        let noise = self
            .control
            .model
            .base
            .latent_noise(b, &mapper.trajectory.token.device());
        let terms = self.terms(mapper, &batch, &t, noise, &dropped)?;
        Ok(StepLoss {
            total: terms.total,
            terms: vec![
                ("match", terms.matching),
                ("recon", terms.recon),
                ("contrast", terms.contrast),
            ],
        })
    }

    fn validate(&self, mapper: &Mapper, _done: usize) -> Result<Vec<f64>> {
        let mut sums = [0.0f64; 4];
        let mut groups: [Vec<(AlignmentScores, usize)>; 2] = Default::default();
        self.device.seed(self.seed ^ 0xA119);
        for (i, batch) in self.val.iter().enumerate() {
            let b = batch.lengths.len();
            let t = model::diffusion::spread_timesteps(i * b, b, self.loss.schedule.len());
            let noise = self.control.model.base.latent_noise(b, &self.device);
            let terms = self.terms(mapper, batch, &t, noise, &vec![false; b])?;
            let values = [terms.total, terms.matching, terms.recon, terms.contrast]
                .map(|v| v.into_scalar::<f32>() as f64);
            for (s, v) in sums.iter_mut().zip(values) {
                *s += v;
            }
            for (acc, g) in groups.iter_mut().zip(self.scores(mapper, batch)?) {
                acc.extend(g);
            }
        }
        let n = self.val.len().max(1) as f64;
        let mut out: Vec<f64> = sums.iter().map(|s| s / n).collect();
        for g in &groups {
            let m = AlignmentScores::mean(g);
            out.extend([m.paired_cosine, m.unpaired_cosine, m.top1]);
        }
        Ok(out)
    }

    fn samples_per_step(&self) -> usize {
        self.batch_size
    }
}

/// Fails unless the align config describes the encoders of `control`'s generator and that
/// generator reads 3D conditions.
fn check_shapes(
    config: &ExperimentConfig,
    control: &ExperimentConfig,
    run: &std::path::Path,
) -> Result<()> {
    let (a, c) = (&config.control, &control.control);
    if c.conditions != ConditionSource::ThreeD {
        bail!(
            "{}: the control run reads 2D conditions (the Direct 2D-to-Motion baseline); the \
             mapper aligns 2D encoders with a 3D-conditioned generator",
            run.display()
        );
    }
    for (what, mine, theirs) in [
        (
            "trajectory_encoder",
            &a.trajectory_encoder,
            &c.trajectory_encoder,
        ),
        ("keypose_encoder", &a.keypose_encoder, &c.keypose_encoder),
    ] {
        if mine != theirs {
            bail!(
                "{}: control.{what} of the config ({mine:?}) differs from the control run's \
                 ({theirs:?}); the 2D encoders take their 3D twins' shapes",
                run.display()
            );
        }
    }
    if a.variant != c.variant {
        bail!(
            "{}: control.variant {:?} of the config differs from the control run's {:?}",
            run.display(),
            a.variant,
            c.variant
        );
    }
    Ok(())
}

/// `s2a train-align`.
pub fn run(args: &TrainAlignArgs) -> Result<()> {
    check_control_run(&args.control, "--control")?;
    let control_config = read_config(&args.control, "train-control")?;
    let stage = open_stage(args)?;
    let c = &stage.config;
    check_shapes(c, &control_config, &args.control)?;
    let train = stage.split(&c.data.train_split)?;
    let val = stage.split(&c.data.val_split)?;
    let words = action_words(&[&train, &val]);
    let control = ControlRun::load(&args.control, &words)?;
    let keyposes = Arc::new(KeyposeTable::of_root(&c.data.root)?);
    // the generator normalised with these; the mapper's 2D views must match them
    let stats = control.stats.clone();
    let batcher = ConditionBatcher::new(stats.clone());
    let bs = c.train_align.batch_size;
    let val_batches =
        stage.validation_cases(val.clone(), keyposes.clone(), &batcher, &c.train_align)?;
    let loss = generator_loss(
        &stage,
        &args.control,
        &control,
        &control_config,
        &train.stats,
    )?;
    let model = &control.model;
    let from = (&model.trajectory_encoder, model.keypose_encoder.as_ref());
    let mapper = c.mapper.init(&c.control, Some(from), &stage.autodiff);
    let objective = AlignObjective {
        train: ConditionDataset::train(train.clone(), keyposes, c.conditions.clone(), c.seed)?,
        batcher,
        loss,
        weights: c.align_loss.clone(),
        mapper: c.mapper.clone(),
        text_dropout: c.diffusion.text_dropout,
        batch_size: bs,
        seed: c.seed,
        device: stage.device.clone(),
        val: val_batches,
        control,
    };
    save_stats(&stage.run.path, &train.stats)?;
    save_condition_stats(&stage.run.path, &stats)?;
    write_link(&stage.run.path, CONTROL_LINK, &args.control)?;
    let trainer = stage.trainer(&c.train_align, &args.stage);
    let w = &c.align_loss;
    let intro = format!(
        "2D encoders ({:?} init) for {}, L_align = {} L_match + {} L_recon + {} L_contrast, \
         {} steps of {bs}",
        c.mapper.init,
        args.control.display(),
        w.matching,
        w.recon,
        w.contrast,
        c.train_align.steps
    );
    stage.train(&trainer, &objective, mapper, "align", &intro)?;
    Ok(())
}

/// The stage with the `--without` terms' weights set to 0.
fn open_stage(args: &TrainAlignArgs) -> Result<Stage> {
    Stage::open_with(&args.stage, StageKind::Align, |c| {
        for term in &args.without {
            match term {
                AlignTerm::Match => c.align_loss.matching = 0.0,
                AlignTerm::Recon => c.align_loss.recon = 0.0,
                AlignTerm::Contrast => c.align_loss.contrast = 0.0,
            }
        }
        Ok(())
    })
}

/// The frozen generator's loss: the control run's VAE, schedule, latents and loss weights,
/// with the training split's feature statistics `features`.
fn generator_loss(
    stage: &Stage,
    control_path: &Path,
    control: &ControlRun,
    control_config: &ExperimentConfig,
    features: &FeatureStats,
) -> Result<GeneratorLoss> {
    let mld_run = linked_run(control_path, MLD_LINK)?;
    let mld_config = read_config(&mld_run, "train-mld")?;
    let vae = VaeRun::load(&linked_run(&mld_run, VAE_LINK)?, &stage.device)?.vae;
    Ok(GeneratorLoss {
        vae,
        schedule: mld_config.diffusion.schedule(),
        latent: control.mld.latents.clone(),
        config: control_config.control_loss.clone(),
        norm: FeatureNorm::new(&features.mean, &features.std, &stage.device),
        cond_norm: condition_norm(&control.stats, &stage.device),
    })
}
