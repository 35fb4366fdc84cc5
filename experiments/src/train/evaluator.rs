//! `train-evaluator`: the T2M evaluator on the dataset, with the official recipe. The first
//! `evaluator.movement_steps` steps pretrain the movement autoencoder (L1 reconstruction plus
//! the codes' sparsity and smoothness); the rest train the text and motion encoders with the
//! margin loss over the frozen movement encoder: true pairs pulled together, each text pushed
//! from the motion `k` rows further (`k` drawn in `1..B` per step). Validation reports the
//! R-precision top-3 and matching score on fixed crops of the validation split.

use anyhow::Result;
use burn::prelude::*;
use data::{MotionDataset, WordVectors};
use model::t2m::{T2mTraining, contrastive_loss};
use rand::Rng;
use serde::Serialize;

use crate::shared::artifacts::write_json;
use crate::shared::config::{EvaluatorConfig, ExperimentConfig, StageKind};
use crate::shared::evaluator::{CONTACTS, Evaluator, GLOVE, rows, save_meta, text_tensors};
use crate::shared::motions::{Crop, MotionBatch, MotionSampler};
use crate::train::evaluator_checks;
use crate::train::stage::{Stage, StageArgs};
use crate::train::{
    objective::{Objective, StepLoss},
    rng::step_rng,
};

/// The evaluator objective over crops of the training split.
pub struct EvaluatorObjective {
    /// Training crops (with their captions).
    pub train: MotionSampler,
    /// Fixed validation crops and their batches.
    pub val: Vec<(Vec<Crop>, MotionBatch)>,
    /// Validation crops' sampler.
    pub val_sampler: MotionSampler,
    /// Word vectors.
    pub words: WordVectors,
    /// Recipe.
    pub config: EvaluatorConfig,
    /// Samples per step.
    pub batch_size: usize,
    /// Run seed.
    pub seed: u64,
    /// Plain device (the frozen movement encoder).
    pub device: Device,
    /// Autodiff device.
    pub autodiff: Device,
}

/// Features without the foot contacts, `[B, T, 259]`.
fn evaluator_input(batch: &MotionBatch) -> Tensor<3> {
    let [_, _, d] = batch.motion.dims();
    batch.motion.clone().slice(s![.., .., 0..d - CONTACTS])
}

impl EvaluatorObjective {
    /// Text inputs of `crops` (their captions' tokens) from `sampler`'s split.
    fn texts(
        &self,
        sampler: &MotionSampler,
        crops: &[Crop],
        device: &Device,
    ) -> (Tensor<3>, Tensor<3>, Vec<usize>) {
        let inputs: Vec<_> = crops
            .iter()
            .map(|c| {
                let seg = &sampler.data.segments[c.segment];
                self.words.encode(&seg.captions[c.caption].line.tokens)
            })
            .collect();
        text_tensors(&inputs, self.words.dim(), device)
    }

    /// Text and motion embeddings of a batch, the movement encoder frozen.
    fn embeddings(
        &self,
        model: &T2mTraining,
        sampler: &MotionSampler,
        crops: &[Crop],
        batch: &MotionBatch,
        device: &Device,
    ) -> Result<(Tensor<2>, Tensor<2>)> {
        let frozen = model.evaluator.movement.clone().valid();
        let codes = frozen.forward(evaluator_input(batch));
        let codes = Tensor::from_data(codes.into_data(), device);
        let motion = model.evaluator.embed_codes(codes, &batch.lengths)?;
        let (words, pos, lengths) = self.texts(sampler, crops, device);
        Ok((model.evaluator.embed_text(words, pos, &lengths)?, motion))
    }
}

impl Objective for EvaluatorObjective {
    type Model = T2mTraining;

    fn term_names(&self) -> Vec<&'static str> {
        vec![
            "reconstruction",
            "sparsity",
            "smoothness",
            "positive",
            "negative",
        ]
    }

    fn validation_names(&self) -> Vec<&'static str> {
        vec!["r_precision_top3", "matching_score", "reconstruction"]
    }

    fn loss(&self, model: &T2mTraining, step: usize) -> Result<StepLoss> {
        let crops = self.train.train_crops(step, self.batch_size);
        let zero = || Tensor::<1>::zeros([1], &self.autodiff);
        if step < self.config.movement_steps {
            let batch = self.train.batch(&crops, &self.autodiff);
            let t = model.movement_terms(evaluator_input(&batch), batch.frame_mask.clone());
            let total = t.reconstruction.clone()
                + t.sparsity.clone() * self.config.sparsity
                + t.smoothness.clone() * self.config.smoothness;
            return Ok(StepLoss {
                total,
                terms: vec![
                    ("reconstruction", t.reconstruction),
                    ("sparsity", t.sparsity),
                    ("smoothness", t.smoothness),
                    ("positive", zero()),
                    ("negative", zero()),
                ],
            });
        }
        let batch = self.train.batch(&crops, &self.device);
        let (text, motion) = self.embeddings(model, &self.train, &crops, &batch, &self.autodiff)?;
        let shift = step_rng(self.seed, step).random_range(1..self.batch_size.max(2));
        let (positive, negative) = contrastive_loss(text, motion, self.config.margin, shift);
        Ok(StepLoss {
            total: positive.clone() + negative.clone(),
            terms: vec![
                ("reconstruction", zero()),
                ("sparsity", zero()),
                ("smoothness", zero()),
                ("positive", positive),
                ("negative", negative),
            ],
        })
    }

    fn validate(&self, model: &T2mTraining, _done: usize) -> Result<Vec<f64>> {
        let (mut texts, mut motions, mut rec) = (Vec::new(), Vec::new(), 0.0);
        for (crops, batch) in &self.val {
            let (t, m) = self.embeddings(model, &self.val_sampler, crops, batch, &self.device)?;
            texts.extend(rows(t)?);
            motions.extend(rows(m)?);
            let terms = model.movement_terms(evaluator_input(batch), batch.frame_mask.clone());
            rec += terms.reconstruction.into_scalar::<f32>() as f64 / self.val.len() as f64;
        }
        let m = eval::matching(&texts, &motions, texts.len().min(eval::retrieval::GROUP))?;
        Ok(vec![m.r_precision[2], m.matching_score, rec])
    }

    fn samples_per_step(&self) -> usize {
        self.batch_size
    }
}

/// The trained evaluator's validation scores (`validation_metrics.json`).
#[derive(Debug, Clone, Serialize)]
pub struct EvaluatorReport {
    /// Validation pairs scored.
    pub pairs: usize,
    /// R-precision top-1/2/3 of the validation crops against their own captions.
    pub r_precision: [f64; 3],
    /// Chance level of R-precision top-3 in groups of this size.
    pub chance_top3: f64,
    /// Matching score (MM-Dist).
    pub matching_score: f64,
}

/// `s2a train-evaluator`.
pub fn run(args: &StageArgs) -> Result<()> {
    let stage = Stage::open(args, StageKind::Evaluator)?;
    let c = &stage.config;
    let train = stage.split(&c.data.train_split)?;
    let val = stage.split(&c.data.val_split)?;
    let words = word_vectors(c, &train)?;
    words.save_glove(&stage.run.path.join(GLOVE))?;
    save_meta(&stage.run.path, &train.stats)?;
    let bs = c.train_evaluator.batch_size;
    let sampler = MotionSampler::new(train, &c.data, c.seed);
    let val_sampler = MotionSampler::new(val, &c.data, c.seed);
    let val_crops = val_sampler.fixed_crops(c.train_evaluator.val_batches * bs);
    let val_batches = val_crops
        .chunks(bs)
        .map(|ch| (ch.to_vec(), val_sampler.batch(ch, &stage.device)))
        .collect();
    let objective = EvaluatorObjective {
        train: sampler.clone(),
        val: val_batches,
        val_sampler,
        words,
        config: c.evaluator.clone(),
        batch_size: bs,
        seed: c.seed,
        device: stage.device.clone(),
        autodiff: stage.autodiff.clone(),
    };
    let trainer = stage.trainer(&c.train_evaluator, args);
    let intro = format!(
        "{} training segments, {} movement steps then {} matching steps of {bs}",
        sampler.len(),
        c.evaluator.movement_steps,
        c.train_evaluator.steps - c.evaluator.movement_steps
    );
    let model = T2mTraining::init(c.evaluator.shape, &stage.autodiff);
    let Some(trained) = stage.train(&trainer, &objective, model, "evaluator", &intro)? else {
        return Ok(());
    };
    validation_report(&stage, &objective, &trained.valid())?;
    sanity_report(&stage)
}

/// The evaluator's word vectors: GloVe from `[evaluator] glove`, or random vectors of the
/// training captions' words.
fn word_vectors(c: &ExperimentConfig, train: &MotionDataset) -> Result<WordVectors> {
    let words = match &c.evaluator.glove {
        Some(dir) => WordVectors::load_glove(dir)?,
        None => {
            let vocabulary = train.segments.iter().flat_map(|s| {
                s.captions
                    .iter()
                    .flat_map(|cap| cap.line.tokens.iter().map(|(w, _)| w.clone()))
            });
            WordVectors::random(vocabulary, c.evaluator.shape.d_word, c.seed)
        }
    };
    if words.dim() != c.evaluator.shape.d_word {
        anyhow::bail!(
            "evaluator.shape.d_word {} differs from the word vectors' {}",
            c.evaluator.shape.d_word,
            words.dim()
        );
    }
    Ok(words)
}

/// Text-to-motion matching of the trained evaluator on the validation batches, written to
/// `validation_metrics.json` and printed.
fn validation_report(
    stage: &Stage,
    objective: &EvaluatorObjective,
    trained: &T2mTraining,
) -> Result<()> {
    let (mut texts, mut motions) = (Vec::new(), Vec::new());
    for (crops, batch) in &objective.val {
        let (t, m) =
            objective.embeddings(trained, &objective.val_sampler, crops, batch, &stage.device)?;
        texts.extend(rows(t)?);
        motions.extend(rows(m)?);
    }
    let group = texts.len().min(eval::retrieval::GROUP);
    let m = eval::matching(&texts, &motions, group)?;
    let report = EvaluatorReport {
        pairs: m.pairs,
        r_precision: m.r_precision,
        chance_top3: 3.0 / group as f64,
        matching_score: m.matching_score,
    };
    let out = stage.run.path.join("validation_metrics.json");
    write_json(&out, &report)?;
    println!(
        "train-evaluator: validation R-precision top-1/2/3 {:.3}/{:.3}/{:.3} (chance {:.3}), matching score {:.3} → {}",
        m.r_precision[0],
        m.r_precision[1],
        m.r_precision[2],
        report.chance_top3,
        m.matching_score,
        out.display()
    );
    Ok(())
}

/// The trained evaluator's sanity checks on the test split, written to `test_metrics.json`
/// and `evaluator_sanity.png` and printed.
fn sanity_report(stage: &Stage) -> Result<()> {
    let c = &stage.config;
    let test = stage.split(&c.data.test_split)?;
    let evaluator = Evaluator::load(&stage.run.path, None, &stage.device)?;
    let sanity = evaluator_checks::check(
        &evaluator,
        &test,
        &c.data,
        c.seed,
        c.evaluation.replications,
    )?;
    write_json(&stage.run.path.join("test_metrics.json"), &sanity)?;
    evaluator_checks::plot(&sanity, &stage.run.path.join("evaluator_sanity.png"))?;
    println!(
        "train-evaluator: test real-vs-real FID {:.4} ± {:.4}; R@3 {:.3} ± {:.3} against the captions, {:.3} against \"a person [word]\" (chance {:.3}); FID against noise {} ({})",
        sanity.real_vs_real_fid.mean,
        sanity.real_vs_real_fid.ci95,
        sanity.r_precision[2].mean,
        sanity.r_precision[2].ci95,
        sanity.r_precision_simplified[2].mean,
        sanity.chance[2],
        sanity
            .fid_against_noise
            .iter()
            .map(|(s, f)| format!("σ {s}: {:.3}", f.mean))
            .collect::<Vec<_>>()
            .join(", "),
        if sanity.monotonic {
            "rising"
        } else {
            "NOT monotonic"
        }
    );
    Ok(())
}
