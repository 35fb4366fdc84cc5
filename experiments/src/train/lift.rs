//! `train-lift`: the lifting network of the Lift-and-Control baseline (supplementary, "Design
//! Details of Competitors"). It learns to lift the augmented 2D views of the training windows
//! to their 3D keypose and trajectories, normalised with a `train-control` run's condition
//! statistics, so that `evaluate` can feed its output to that run's frozen 3D-conditioned
//! generator. Nothing else is trained.

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Result, bail};
use burn::data::dataloader::batcher::Batcher;
use burn::prelude::*;
use data::{ConditionBatch, ConditionBatcher, ConditionDataset, KeyposeTable};
use model::generator_loss::ConditionNorm;
use model::lifter::{LiftLossConfig, LiftTerms, Lifter};

use crate::shared::artifacts::{
    LIFT_LINK, check_control_run, condition_norm, read_condition_stats, read_config,
    save_condition_stats, write_link,
};
use crate::shared::config::StageKind;
use crate::shared::lifting::{lift, lift_target, lifted_metres};
use crate::train::stage::{Stage, StageArgs};

/// `s2a train-lift` arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct TrainLiftArgs {
    #[command(flatten)]
    /// Shared stage arguments.
    pub stage: StageArgs,
    /// The `train-control` run (3D conditions) whose generator the lifted conditions will feed;
    /// the lifter normalises as it did.
    #[arg(long)]
    pub control: PathBuf,
}

/// The lifting objective.
pub struct LiftObjective {
    /// Training items.
    pub train: ConditionDataset,
    /// Pads and normalises items (the control run's statistics).
    pub batcher: ConditionBatcher,
    /// The same statistics on the device (back to metres).
    pub norm: ConditionNorm,
    /// Term weights.
    pub weights: LiftLossConfig,
    /// Samples per step.
    pub batch_size: usize,
    /// Run seed.
    pub seed: u64,
    /// Plain device.
    pub device: Device,
    /// Validation batches (fixed evaluation cases).
    pub val: Vec<ConditionBatch>,
}

impl LiftObjective {
    /// The loss terms of `batch`.
    fn terms(&self, lifter: &Lifter, batch: &ConditionBatch) -> Result<LiftTerms> {
        let device = lifter.spatial_encoding.device();
        let (keypose, trajectory) = lifted_metres(&lift(lifter, batch, &device)?, &self.norm);
        let target = lift_target(batch, &self.norm, &device)?;
        Ok(LiftTerms::new(keypose, trajectory, &target, &self.weights))
    }
}

impl crate::train::objective::Objective for LiftObjective {
    type Model = Lifter;

    fn term_names(&self) -> Vec<&'static str> {
        LiftTerms::NAMES.to_vec()
    }

    fn validation_names(&self) -> Vec<&'static str> {
        let mut names = vec!["loss"];
        names.extend(LiftTerms::NAMES);
        names
    }

    fn loss(&self, lifter: &Lifter, step: usize) -> Result<crate::train::objective::StepLoss> {
        let items = self.train.step_items(step, self.batch_size, self.seed)?;
        let batch = self.batcher.batch(items, &self.device);
        let t = self.terms(lifter, &batch)?;
        Ok(crate::train::objective::StepLoss {
            total: t.total,
            terms: LiftTerms::NAMES.into_iter().zip(t.terms).collect(),
        })
    }

    fn validate(&self, lifter: &Lifter, _done: usize) -> Result<Vec<f64>> {
        let mut sums = [0.0f64; 6];
        for batch in &self.val {
            let t = self.terms(lifter, batch)?;
            let values = std::iter::once(t.total).chain(t.terms);
            for (s, v) in sums.iter_mut().zip(values) {
                *s += v.into_scalar::<f32>() as f64;
            }
        }
        let n = self.val.len().max(1) as f64;
        Ok(sums.iter().map(|s| s / n).collect())
    }

    fn samples_per_step(&self) -> usize {
        self.batch_size
    }
}

/// `s2a train-lift`.
pub fn run(args: &TrainLiftArgs) -> Result<()> {
    check_control_run(&args.control, "--control")?;
    let control_config = read_config(&args.control, "train-control")?;
    if control_config.control.conditions != model::ConditionSource::ThreeD {
        bail!(
            "{}: the control run reads 2D conditions (the Direct 2D-to-Motion baseline); \
             Lift-and-Control feeds lifted 3D conditions to a 3D-conditioned generator",
            args.control.display()
        );
    }
    let stage = Stage::open(&args.stage, StageKind::Lift)?;
    let c = &stage.config;
    let train = stage.split(&c.data.train_split)?;
    let val = stage.split(&c.data.val_split)?;
    let keyposes = Arc::new(KeyposeTable::of_root(&c.data.root)?);
    // the generator normalised its conditions with these; the lifted ones must match
    let stats = read_condition_stats(&args.control)?;
    let batcher = ConditionBatcher::new(stats.clone());
    let bs = c.train_lift.batch_size;
    let val_batches = stage.validation_cases(val, keyposes.clone(), &batcher, &c.train_lift)?;
    let objective = LiftObjective {
        train: ConditionDataset::train(train, keyposes, c.conditions.clone(), c.seed)?,
        batcher,
        norm: condition_norm(&stats, &stage.device),
        weights: c.lift_loss.clone(),
        batch_size: bs,
        seed: c.seed,
        device: stage.device.clone(),
        val: val_batches,
    };
    save_condition_stats(&stage.run.path, &stats)?;
    write_link(&stage.run.path, LIFT_LINK, &args.control)?;
    let lifter = c.lifter.init(&stage.autodiff);
    let w = &c.lift_loss;
    let intro = format!(
        "DSTformer lifter ({} dual-stream layers of width {}) for {}, loss = {} pos_k + {} pos_tr \
         + {} vel_tr + {} 2d_k + {} 2d_tr, {} steps of {bs}",
        c.lifter.transformer.layers,
        c.lifter.transformer.d_model,
        args.control.display(),
        w.keypose_position,
        w.trajectory_position,
        w.trajectory_velocity,
        w.keypose_projection,
        w.trajectory_projection,
        c.train_lift.steps
    );
    let trainer = stage.trainer(&c.train_lift, &args.stage);
    stage.train(&trainer, &objective, lifter, "lift", &intro)?;
    Ok(())
}
