//! `train-retrieval`: the Motion Retrieval baseline of Table 1 (supplementary, "Design
//! Details of Competitors"). A trained TMR (`--tmr RUN`) keeps its text encoder, motion
//! encoder and decoder; its text query is extended with 2D trajectory and keypose encoders of
//! the mapper's architecture, started from a `train-align` run's (`--align RUN`), whose
//! embeddings are concatenated with the text's ([`model::SketchTmr`]).
//!
//! It trains with TMR's objective (`[tmr_loss]`: TEMOS's terms and InfoNCE) on the align
//! run's items: a window, its action word's "a person [word]" and its augmented 2D views.
//! Every negative counts, since the sketch tells apart windows of one word. Validation
//! ranks each fixed validation case's own window among all of theirs (R@1/3/10, median
//! rank; cases of one segment with one keypose placement share a window, and any of them is
//! a hit), beside R@1 of TMR's text embedding alone. `s2a evaluate --run` of the run retrieves each test case's nearest training window
//! ([`crate::shared::retrieval`]).

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Context, Result, bail};
use burn::data::dataloader::batcher::Batcher;
use burn::prelude::*;
use data::{ConditionBatch, ConditionBatcher, ConditionDataset, KeyposeTable};
use eval::ranking::retrieval_with_threshold;
use model::{ConditionSource, SketchTmr, TmrLossConfig, TmrLossTerms};

use crate::shared::artifacts::{
    ALIGN_LINK, AlignRun, TMR_LINK, TmrRun, read_config, save_condition_stats, write_link,
};
use crate::shared::config::StageKind;
use crate::shared::evaluator::rows;
use crate::shared::retrieval::{query_inputs, query_texts};
use crate::shared::texts::action_words;
use crate::shared::token_texts::TokenTexts;
use crate::train::objective::{Objective, StepLoss};
use crate::train::stage::{Stage, StageArgs};

/// `s2a train-retrieval` arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct TrainRetrievalArgs {
    #[command(flatten)]
    /// Shared stage arguments.
    pub stage: StageArgs,
    /// The `train-tmr` run whose text encoder, motion encoder and decoder the baseline starts
    /// from.
    #[arg(long)]
    pub tmr: PathBuf,
    /// The `train-align` run whose 2D encoders the sketch query starts from; its control run
    /// gives the condition statistics and, in `evaluate`, the cases.
    #[arg(long)]
    pub align: PathBuf,
}

/// The baseline's objective over the training split's items.
pub struct RetrievalObjective {
    /// Training items.
    pub train: ConditionDataset,
    /// Pads and normalises items (the control run's statistics).
    pub batcher: ConditionBatcher,
    /// Token states of "a person [word]" of every word.
    pub texts: TokenTexts,
    /// TMR's loss weights (its negative filter unused).
    pub loss: TmrLossConfig,
    /// Samples per step.
    pub batch_size: usize,
    /// Run seed.
    pub seed: u64,
    /// Plain device.
    pub device: Device,
    /// Autodiff device.
    pub autodiff: Device,
    /// Fixed validation cases.
    pub val: Vec<ConditionBatch>,
}

impl Objective for RetrievalObjective {
    type Model = SketchTmr;

    fn term_names(&self) -> Vec<&'static str> {
        TmrLossTerms::NAMES.to_vec()
    }

    fn validation_names(&self) -> Vec<&'static str> {
        vec!["median_rank", "r1", "r3", "r10", "r1_text_only"]
    }

    fn loss(&self, model: &SketchTmr, step: usize) -> Result<StepLoss> {
        let items = self.train.step_items(step, self.batch_size, self.seed)?;
        let batch = self.batcher.batch(items, &self.device);
        let (tmr, c) = query_inputs(&self.texts, &batch, &self.autodiff)?;
        let (total, terms) = model.loss(&self.loss, &tmr, &c).into_named();
        Ok(StepLoss { total, terms })
    }

    fn validate(&self, model: &SketchTmr, _done: usize) -> Result<Vec<f64>> {
        let (mut queries, mut texts, mut motions, mut names) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for batch in &self.val {
            // a case's window: its segment and where in it the keypose falls
            names.extend(batch.names.iter().zip(&batch.keypose_frames));
            let (q, c) = query_inputs(&self.texts, batch, &self.device)?;
            let (tokens, mask) = (q.tokens, q.token_mask);
            texts.extend(rows(model.tmr.embed_texts(tokens.clone(), mask.clone()))?);
            queries.extend(rows(model.embed_queries(tokens, mask, &c))?);
            motions.extend(rows(model.tmr.embed_motions(q.motions, q.frames))?);
        }
        // the Average protocol's cases of one segment and keypose share a window: any of them
        // is a hit
        let same: Vec<Vec<bool>> = names
            .iter()
            .map(|a| names.iter().map(|b| a == b).collect())
            .collect();
        let r = retrieval_with_threshold(&queries, &motions, &same)?.text_to_motion;
        let text_only = retrieval_with_threshold(&texts, &motions, &same)?.text_to_motion;
        Ok(vec![
            r.median_rank,
            r.recall[0],
            r.recall[2],
            r.recall[4],
            text_only.recall[0],
        ])
    }

    fn samples_per_step(&self) -> usize {
        self.batch_size
    }
}

/// Fails unless `align` is a `train-align` run whose generator reads 3D conditions through
/// its mapper (the 2D encoders the baseline starts from).
fn check_align_run(align: &std::path::Path) -> Result<()> {
    if !AlignRun::is_align_run(align) {
        bail!(
            "--align {}: not a train-align run (no {})",
            align.display(),
            crate::shared::artifacts::CONTROL_LINK
        );
    }
    let c = read_config(align, "train-align")?;
    if c.control.conditions != ConditionSource::ThreeD {
        bail!(
            "--align {}: its generator reads 2D conditions; the baseline takes a mapper's 2D \
             encoders",
            align.display()
        );
    }
    Ok(())
}

/// `s2a train-retrieval`.
pub fn run(args: &TrainRetrievalArgs) -> Result<()> {
    check_align_run(&args.align)?;
    let stage = Stage::open(&args.stage, StageKind::Retrieval)?;
    let c = &stage.config;
    let train = stage.split(&c.data.train_split)?;
    let val = stage.split(&c.data.val_split)?;
    let words = action_words(&[&train, &val]);
    let tmr = TmrRun::load(&args.tmr).with_context(|| format!("--tmr {}", args.tmr.display()))?;
    let align = AlignRun::load(&args.align, &words)?;
    let stats = align.control.stats.clone();
    let batcher = ConditionBatcher::new(stats.clone());
    let keyposes = Arc::new(KeyposeTable::of_root(&c.data.root)?);
    let tr = &c.train_retrieval;
    let val = stage.validation_cases(val, keyposes.clone(), &batcher, tr)?;
    let texts = TokenTexts::encode(tmr.encoder.as_ref(), query_texts(&words))?;
    let objective = RetrievalObjective {
        train: ConditionDataset::train(train, keyposes, c.conditions.clone(), c.seed)?,
        batcher,
        texts,
        loss: c.tmr_loss.clone(),
        batch_size: tr.batch_size,
        seed: c.seed,
        device: stage.device.clone(),
        autodiff: stage.autodiff.clone(),
        val,
    };
    save_condition_stats(&stage.run.path, &stats)?;
    write_link(&stage.run.path, TMR_LINK, &args.tmr)?;
    write_link(&stage.run.path, ALIGN_LINK, &args.align)?;
    let model = SketchTmr::new(tmr.tmr, align.mapper, &stage.device).trainable(&stage.autodiff);
    let w = &c.tmr_loss;
    let intro = format!(
        "Motion Retrieval: TMR of {} with 2D encoders of {}, loss = {} recons + {} kl + {} \
         latent + {} InfoNCE (τ {}, every negative), {} steps of {}",
        args.tmr.display(),
        args.align.display(),
        w.recons,
        w.kl,
        w.latent,
        w.contrastive,
        w.temperature,
        tr.steps,
        tr.batch_size
    );
    let trainer = stage.trainer(tr, &args.stage);
    stage.train(&trainer, &objective, model, "retrieval", &intro)?;
    Ok(())
}
