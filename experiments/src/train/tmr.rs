//! `train-tmr`: TMR on the dataset's (caption, motion crop) pairs, with TMR's recipe (AdamW
//! at a constant 1e-4, batch 32; `[tmr]`, `[tmr_loss]`, `[train_tmr]`). The text input is the
//! frozen text encoder's token states of the crop's caption. Validation reports text→motion
//! and motion→text retrieval on fixed crops of the validation split; at the end the test
//! split's segments (each from its first frame, its first caption) are retrieved over the
//! whole set and in groups of 32, with chance beside them (`retrieval_test.json`).

use std::sync::Arc;

use anyhow::{Context, Result};
use burn::prelude::*;
use data::MotionDataset;
use eval::ranking::{
    RankScores, Retrieval, retrieval, retrieval_in_groups, retrieval_with_threshold,
};
use model::{Tmr, TmrBatch, TmrLossConfig, TmrLossTerms};
use serde::Serialize;

use crate::shared::artifacts::{TMR_TEXT, TmrText, write_json};
use crate::shared::config::StageKind;
use crate::shared::evaluator::rows;
use crate::shared::motions::{Crop, MotionBatch, MotionSampler};
use crate::shared::token_texts::TokenTexts;
use crate::train::objective::{Objective, StepLoss};
use crate::train::stage::{Stage, StageArgs};

/// Pairs per group of TMR's "small batches" protocol.
pub const GROUP: usize = 32;

/// Sentence similarity above which two texts count as the same (TMR's 0.95 score, i.e. a
/// cosine above 0.9).
pub const SAME_TEXT: f64 = 0.9;

/// The report of the test retrieval.
pub const REPORT: &str = "retrieval_test.json";

/// The TMR objective over crops of the training split.
pub struct TmrObjective {
    /// Training crops and their captions.
    pub train: MotionSampler,
    /// Fixed validation crops and their batches.
    pub val: Vec<(Vec<Crop>, MotionBatch)>,
    /// The validation split's sampler.
    pub val_sampler: MotionSampler,
    /// Token states of every caption.
    pub texts: TokenTexts,
    /// Loss weights.
    pub loss: TmrLossConfig,
    /// Samples per step.
    pub batch_size: usize,
    /// Autodiff device.
    pub autodiff: Device,
}

/// The caption of each crop, as written.
fn captions<'a>(sampler: &'a MotionSampler, crops: &[Crop]) -> Vec<&'a str> {
    crops
        .iter()
        .map(|c| {
            sampler.data.segments[c.segment].captions[c.caption]
                .line
                .caption
                .as_str()
        })
        .collect()
}

impl TmrObjective {
    /// The training batch of `crops`.
    fn batch(&self, crops: &[Crop], device: &Device) -> Result<TmrBatch> {
        let motion = self.train.batch(crops, device);
        let (tokens, token_mask, sentences) =
            self.texts.batch(&captions(&self.train, crops), device)?;
        Ok(TmrBatch {
            motions: motion.motion,
            frames: motion.frame_mask,
            tokens,
            token_mask,
            sentences: Some(sentences),
        })
    }
}

/// Paired embedding rows: texts, then motions.
type Pairs = (Vec<Vec<f32>>, Vec<Vec<f32>>);

/// Text and motion embeddings `[B, d]` of `crops` of `sampler`'s split, batched as `batch`.
fn embeddings(
    model: &Tmr,
    texts: &TokenTexts,
    sampler: &MotionSampler,
    crops: &[Crop],
    batch: &MotionBatch,
) -> Result<Pairs> {
    let device = batch.motion.device();
    let (tokens, mask, _) = texts.batch(&captions(sampler, crops), &device)?;
    let text = model.embed_texts(tokens, mask);
    let motion = model.embed_motions(batch.motion.clone(), batch.frame_mask.clone());
    Ok((rows(text)?, rows(motion)?))
}

/// Embeddings of every `(crops, batch)` pair, in order.
fn all_embeddings(
    model: &Tmr,
    texts: &TokenTexts,
    sampler: &MotionSampler,
    batches: &[(Vec<Crop>, MotionBatch)],
) -> Result<Pairs> {
    let (mut t, mut m) = (Vec::new(), Vec::new());
    for (crops, batch) in batches {
        let (a, b) = embeddings(model, texts, sampler, crops, batch)?;
        t.extend(a);
        m.extend(b);
    }
    Ok((t, m))
}

impl Objective for TmrObjective {
    type Model = Tmr;

    fn term_names(&self) -> Vec<&'static str> {
        TmrLossTerms::NAMES.to_vec()
    }

    fn validation_names(&self) -> Vec<&'static str> {
        vec!["median_rank_t2m", "r1_t2m", "r5_t2m", "r1_m2t", "r5_m2t"]
    }

    fn loss(&self, model: &Tmr, step: usize) -> Result<StepLoss> {
        let crops = self.train.train_crops(step, self.batch_size);
        let t = self.loss.loss(model, &self.batch(&crops, &self.autodiff)?);
        let (total, terms) = t.into_named();
        Ok(StepLoss { total, terms })
    }

    fn validate(&self, model: &Tmr, _done: usize) -> Result<Vec<f64>> {
        let (t, m) = all_embeddings(model, &self.texts, &self.val_sampler, &self.val)?;
        let r = retrieval(&t, &m)?;
        let (a, b) = (&r.text_to_motion, &r.motion_to_text);
        Ok(vec![
            a.median_rank,
            a.recall[0],
            a.recall[3],
            b.recall[0],
            b.recall[3],
        ])
    }

    fn samples_per_step(&self) -> usize {
        self.batch_size
    }
}

/// One protocol's scores beside chance.
#[derive(Debug, Clone, Serialize)]
pub struct ProtocolReport {
    /// Both directions.
    pub scores: Retrieval,
    /// A random ranking of as many candidates.
    pub chance: RankScores,
}

/// `retrieval_test.json`.
#[derive(Debug, Clone, Serialize)]
pub struct RetrievalReport {
    /// The split scored.
    pub split: String,
    /// Segments (pairs) scored.
    pub pairs: usize,
    /// Distinct captions among them (identical texts cannot be told apart).
    pub distinct_texts: usize,
    /// Over the whole split.
    pub whole: ProtocolReport,
    /// Over the whole split, a candidate whose caption is near-identical to the query's
    /// (sentence cosine above [`SAME_TEXT`]) counting as its pair (TMR's threshold protocol).
    pub whole_threshold: ProtocolReport,
    /// Mean over groups of 32 of a permutation seeded with 0 (TMR's small batches).
    pub groups: Option<ProtocolReport>,
}

fn protocol(scores: Retrieval) -> ProtocolReport {
    let chance = RankScores::chance(scores.candidates);
    ProtocolReport { scores, chance }
}

/// Each segment of `sampler`'s split from its first frame (at most `max_frames`), with its
/// first caption, in batches of `size`.
fn whole_segments(
    sampler: &MotionSampler,
    max_frames: usize,
    size: usize,
    device: &Device,
) -> Vec<(Vec<Crop>, MotionBatch)> {
    let crops: Vec<Crop> = (0..sampler.len())
        .map(|segment| Crop {
            segment,
            offset: 0,
            frames: sampler.data.segments[segment].frames().min(max_frames),
            caption: 0,
        })
        .collect();
    crops
        .chunks(size.max(1))
        .map(|c| (c.to_vec(), sampler.batch(c, device)))
        .collect()
}

/// `s2a train-tmr`.
pub fn run(args: &StageArgs) -> Result<()> {
    let stage = Stage::open(args, StageKind::Tmr)?;
    let c = &stage.config;
    let (train, val, test) = (
        stage.split(&c.data.train_split)?,
        stage.split(&c.data.val_split)?,
        stage.split(&c.data.test_split)?,
    );
    let (encoder, texts) = caption_texts(&stage, [&train, &val, &test])?;
    let bs = c.train_tmr.batch_size;
    let sampler = MotionSampler::new(train, &c.data, c.seed);
    let val_sampler = MotionSampler::new(val, &c.data, c.seed);
    let val = val_sampler
        .fixed_crops(c.train_tmr.val_batches * bs)
        .chunks(bs)
        .map(|ch| (ch.to_vec(), val_sampler.batch(ch, &stage.device)))
        .collect();
    let objective = TmrObjective {
        train: sampler.clone(),
        val,
        val_sampler,
        texts,
        loss: c.tmr_loss.clone(),
        batch_size: bs,
        autodiff: stage.autodiff.clone(),
    };
    let w = &c.tmr_loss;
    let intro = format!(
        "TMR (3 stacks of {} layers, d {}) on {} token states of {} ({} texts), loss = {} recons + {} kl + {} latent + {} InfoNCE (τ {}, filter {}), {} steps of {bs}",
        c.tmr.transformer.layers,
        c.tmr.transformer.d_model,
        objective.texts.dim,
        encoder.name(),
        objective.texts.len(),
        w.recons,
        w.kl,
        w.latent,
        w.contrastive,
        w.temperature,
        w.threshold,
        c.train_tmr.steps
    );
    let model = c.tmr.init(objective.texts.dim, &stage.autodiff);
    let trainer = stage.trainer(&c.train_tmr, args);
    let Some(trained) = stage.train(&trainer, &objective, model, "tmr", &intro)? else {
        return Ok(());
    };
    retrieval_report(&stage, &trained.valid(), &objective.texts, test)
}

/// Every caption of the `splits` through the text encoder, and its record written to the run.
fn caption_texts(
    stage: &Stage,
    splits: [&Arc<MotionDataset>; 3],
) -> Result<(Box<dyn text::TextEncoder>, TokenTexts)> {
    let c = &stage.config;
    let encoder = text::load_encoder(&c.data.text_model).with_context(|| {
        format!(
            "loading the text encoder from {}",
            c.data.text_model.display()
        )
    })?;
    let all = splits
        .into_iter()
        .flat_map(|s| {
            s.segments
                .iter()
                .flat_map(|seg| seg.captions.iter().map(|cap| cap.line.caption.clone()))
        })
        .collect::<Vec<_>>();
    let texts = TokenTexts::encode(encoder.as_ref(), all)?;
    let record = TmrText {
        encoder: encoder.name().to_string(),
        token_dim: texts.dim,
    };
    write_json(&stage.run.path.join(TMR_TEXT), &record)?;
    Ok((encoder, texts))
}

/// Text-to-motion retrieval of the trained model on the whole test segments, written to the
/// run's report and printed.
fn retrieval_report(
    stage: &Stage,
    trained: &Tmr,
    token_texts: &TokenTexts,
    test: Arc<MotionDataset>,
) -> Result<()> {
    let c = &stage.config;
    let bs = c.train_tmr.batch_size;
    let test_sampler = MotionSampler::new(test, &c.data, c.seed);
    let batches = whole_segments(&test_sampler, c.tmr.max_positions - 2, bs, &stage.device);
    let (t, m) = all_embeddings(trained, token_texts, &test_sampler, &batches)?;
    let texts: Vec<&str> = batches
        .iter()
        .flat_map(|(crops, _)| captions(&test_sampler, crops))
        .collect();
    let same = same_texts(token_texts, &texts)?;
    let distinct: std::collections::BTreeSet<&str> = texts.iter().copied().collect();
    let report = RetrievalReport {
        split: c.data.test_split.clone(),
        pairs: t.len(),
        distinct_texts: distinct.len(),
        whole: protocol(retrieval(&t, &m)?),
        whole_threshold: protocol(retrieval_with_threshold(&t, &m, &same)?),
        groups: (t.len() >= GROUP)
            .then(|| retrieval_in_groups(&t, &m, GROUP, 0))
            .transpose()?
            .map(protocol),
    };
    let out = stage.run.path.join(REPORT);
    write_json(&out, &report)?;
    print_report(&report);
    println!("train-tmr: → {}", out.display());
    Ok(())
}

/// Which pairs of `captions` count as the same text: sentence cosine above [`SAME_TEXT`].
fn same_texts(texts: &TokenTexts, captions: &[&str]) -> Result<Vec<Vec<bool>>> {
    let unit = captions
        .iter()
        .map(|c| {
            texts
                .sentence(c)
                .with_context(|| format!("TMR texts: {c:?} was not encoded"))
        })
        .collect::<Result<Vec<_>>>()?;
    let dot = |a: &[f32], b: &[f32]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| *x as f64 * *y as f64)
            .sum::<f64>()
    };
    Ok(unit
        .iter()
        .map(|a| unit.iter().map(|b| dot(a, b) > SAME_TEXT).collect())
        .collect())
}

/// The report as lines of recalls beside chance.
fn print_report(r: &RetrievalReport) {
    let line = |name: &str, s: &RankScores, chance: &RankScores| {
        let recall = |v: &[f64; 5]| v.map(|x| format!("{x:.1}")).join("/");
        println!(
            "train-tmr: {name}: R@1/2/3/5/10 {} (chance {}), median rank {:.1} (chance {:.1})",
            recall(&s.recall),
            recall(&chance.recall),
            s.median_rank,
            chance.median_rank
        );
    };
    println!(
        "train-tmr: {} test pairs, {} distinct captions",
        r.pairs, r.distinct_texts
    );
    let protocols = [
        ("whole set", Some(&r.whole)),
        (
            "whole set, near-identical captions as pairs",
            Some(&r.whole_threshold),
        ),
        ("groups of 32", r.groups.as_ref()),
    ];
    for (name, p) in protocols {
        let Some(p) = p else { continue };
        line(
            &format!("{name}, text→motion"),
            &p.scores.text_to_motion,
            &p.chance,
        );
        line(
            &format!("{name}, motion→text"),
            &p.scores.motion_to_text,
            &p.chance,
        );
    }
}
