//! What a stage trains: the [`Objective`] the trainer steps, the [`StepLoss`] it returns and
//! the [`Shard`] of a batch that a splitting objective computes.

use std::ops::Range;

use anyhow::{Result, bail};
use burn::optim::GradientsParams;
use burn::prelude::*;

/// A training loss and the terms worth logging, each `[1]`.
#[derive(Debug, Clone)]
pub struct StepLoss {
    /// What is minimised.
    pub total: Tensor<1>,
    /// Logged terms (name, value).
    pub terms: Vec<(&'static str, Tensor<1>)>,
}

impl StepLoss {
    /// The loss and terms read back as numbers, and the gradients of `model`'s parameters.
    pub fn backward<M: Module>(self, model: &M) -> (f64, Vec<f64>, GradientsParams) {
        let loss = self.total.clone().into_scalar::<f32>() as f64;
        let terms = self
            .terms
            .iter()
            .map(|(_, t)| t.clone().into_scalar::<f32>() as f64)
            .collect();
        (
            loss,
            terms,
            GradientsParams::from_grads(self.total.backward(), model),
        )
    }
}

/// What a stage trains and how it is scored.
pub trait Objective {
    /// The trained module.
    type Model: Module + Clone;
    /// Names of [`StepLoss::terms`], in order.
    fn term_names(&self) -> Vec<&'static str>;
    /// Names of the validation metrics, in order; the first is the validation loss.
    fn validation_names(&self) -> Vec<&'static str>;
    /// `model` as step `step` trains it: `model` itself, unless the stage trains in phases, when
    /// what the step's phase leaves out is untracked (it takes no part in the step's graph).
    /// [`Self::loss`] and [`Self::shard_loss`] are given this model.
    fn step_model(&self, model: &Self::Model, _step: usize) -> Self::Model {
        model.clone()
    }
    /// The loss of step `step` (its batch and noise depend only on the seed and the step), for
    /// an objective that does not split; one that does leaves it out ([`Self::whole_loss`]).
    fn loss(&self, _model: &Self::Model, _step: usize) -> Result<StepLoss> {
        bail!(NO_LOSS)
    }
    /// The loss of step `step` over the whole batch, on the plain device `device`:
    /// [`Self::shard_loss`] of one shard holding every row where the objective splits (so one
    /// shard draws what split runs draw), [`Self::loss`] otherwise.
    fn whole_loss(&self, model: &Self::Model, step: usize, device: &Device) -> Result<StepLoss> {
        match Self::SPLITS {
            true => self.shard_loss(model, step, &Shard::whole(self.samples_per_step(), device)),
            false => self.loss(model, step),
        }
    }
    /// Validation metrics of `model` (already in evaluation mode) after `done` steps.
    fn validate(&self, model: &Self::Model, done: usize) -> Result<Vec<f64>>;
    /// Samples per step (for the rate, and the batch that shards split).
    fn samples_per_step(&self) -> usize;
    /// Whether [`Self::shard_loss`] is implemented, so that shards can split batches.
    const SPLITS: bool = false;
    /// [`Self::loss`] of `shard`'s rows of step `step`, weighted by [`Shard::weight`], its
    /// random draws per sample, so that the shards of a step sum to the step's loss.
    fn shard_loss(&self, _model: &Self::Model, _step: usize, _shard: &Shard) -> Result<StepLoss> {
        bail!(ONE_DEVICE)
    }
}

/// Why an objective that does not split must implement [`Objective::loss`].
const NO_LOSS: &str = "an objective implements loss, or shard_loss with SPLITS = true";

/// Why a stage without [`Objective::shard_loss`] refuses shards.
pub(super) const ONE_DEVICE: &str = "this stage trains its batches whole (its loss is contrastive over \
     the batch or normalised over it, which a split by rows would change); shards and --devices \
     apply to train-vae, train-mld and train-control";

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
