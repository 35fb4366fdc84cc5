//! `s2a evaluate`: 3D-conditioned generation with a control run, scored in every column of the
//! paper's tables ([`crate::shared::columns`]): guided DDIM with the controlled generator (the text
//! and the conditions guided, by default both at the MLD's scale) and with its frozen MLD
//! alone, beside the VAE floor (the ground truth through the frozen VAE) and real motion (a
//! second window of each test segment). With an evaluator (`--evaluator`) the realism and
//! matching columns join the control ones; every column is a mean and 95 % CI over the
//! replications, overall and per action word.

use std::collections::BTreeMap;

use anyhow::Result;
use burn::data::dataloader::batcher::Batcher;
use burn::prelude::*;
use data::{ConditionBatch, Protocol};
use model::mapper::{AlignmentScores, batch_alignment};
use model::{
    ConditionGuidance, ConditionSource, GuidanceOrder, InferenceGuidanceConfig, LbfgsScope, Mapper,
};

use crate::evaluate::collect::{Collected, host_features, host_motions, truths};
use crate::shared::artifacts::{
    ALIGN_LINK, AlignRun, AlignmentReport, CONTROL_LINK, ConditionErrors, ControlRun, DIRECT_ROW,
    EvaluationReport, LIFT_LINK, LIFT_ROW, LiftRun, LiftingErrors, MLD_ROW, REAL_ROW,
    RETRIEVAL_ROW, RetrievalRun, RowTable, TokenAlignment, VAE_ROW, linked_run, write_json,
};
use crate::shared::columns::{CaseTruth, Columns, MotionSet, columns, replicate};
use crate::shared::evaluator::{EMBED_BATCH, Evaluator, person_tokens};
use crate::shared::generation::{Row, conditioned_motion, conditions, source_of};
use crate::shared::lifting::{case_lifting_errors, lifted_batch};
use crate::shared::retrieval::Retriever;
use crate::shared::texts::action_words;

/// The cases' references of one evaluation.
struct Reference {
    /// Ground-truth windows (joints, embeddings).
    real: MotionSet,
    /// Their VAE reconstructions.
    floor: MotionSet,
    /// What each case asks for.
    truth: Vec<CaseTruth>,
    /// Action word per case.
    words: Vec<String>,
    /// Embeddings of "a person [word]" per case (empty without an evaluator).
    texts: Vec<Vec<f32>>,
}

/// The scores of an evaluation.
struct Scores {
    /// Every column of every row.
    table: RowTable,
    /// Per action word, [`MLD_ROW`] and [`REAL_ROW`].
    per_word: BTreeMap<String, RowTable>,
}

/// Replications are seeded this far apart.
const REPLICATION_STRIDE: u64 = 1_000_003;

/// `s2a evaluate` arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct EvaluateArgs {
    /// A `train-control` run.
    #[arg(long)]
    pub run: std::path::PathBuf,
    /// Precomputed text embeddings `(N, D)` (.npy) with `FILE.txt` beside it naming their texts,
    /// one per line ("a person [word]" of each action word, and an empty line for the empty
    /// prompt): read instead of running the run's text encoder.
    #[arg(long, value_name = "FILE.npy")]
    pub text_embeddings: Option<std::path::PathBuf>,

    /// `average` (each trajectory joint alone) or `cross` (joint subsets).
    #[arg(long, value_enum, default_value_t = Protocol::Average)]
    pub protocol: Protocol,
    /// Split to score.
    #[arg(long, default_value = "test")]
    pub split: String,
    /// Score at most this many cases (0: all).
    #[arg(long, default_value_t = 0)]
    pub max_cases: usize,
    /// Samples per batch.
    #[arg(long, default_value_t = 32)]
    pub batch_size: usize,
    /// Guidance scale, overriding the MLD run's `diffusion.guidance` (the report's name gets
    /// a `_w<W>` suffix).
    #[arg(long)]
    pub guidance: Option<f64>,
    /// Guidance scale of the conditions `w_c`, apart from the text's (`--guidance`, else the
    /// MLD run's): `ε(∅) + w (ε(a) − ε(∅)) + w_c (ε(a, c) − ε(a))`. Without it, the run's
    /// `[control] condition_guidance`, else `w_c = w` (the official sampler). The report's
    /// name gets a `_c<W_C>` suffix.
    #[arg(long)]
    pub condition_guidance: Option<f64>,
    /// Keep the control in the unconditional half of guidance too, so that `w` scales the
    /// text alone and the conditions act at scale 1; the report's name gets a `_both` suffix.
    #[arg(long, conflicts_with = "condition_guidance")]
    pub control_in_uncond: bool,
    /// The conditions the run generates from, checked against it: `2d` for a `train-align`
    /// run (the evaluation cameras, fixed per case) or a train-control run trained on 2D
    /// conditions, `3d` for the others.
    #[arg(long, value_enum)]
    pub conditions: Option<ConditionSource>,
    /// DDIM η, overriding the MLD run's `diffusion.eta` (0: deterministic; > 0 draws step
    /// noise from the seeded generator); the report's name gets an `_eta<η>` suffix.
    #[arg(long)]
    pub eta: Option<f64>,
    /// Test cases drawn in the overlay picture (`RUN/overlay_<protocol>_<split>….png`: the
    /// trajectory condition over the controlled motion, the MLD without control and the
    /// ground truth); 0 draws none.
    #[arg(long, default_value_t = 4)]
    pub pictures: usize,
    /// A further train-control run drawn in the overlay picture beside the evaluated one (the
    /// Direct 2D-to-Motion baseline beside the mapper, say), from the same conditions.
    #[arg(long)]
    pub picture_baseline: Option<std::path::PathBuf>,
    /// How the 95 % intervals over the replications are formed: the official `1.96·σ/√n`
    /// (σ of ddof 0, as papers report) or Student's t (exact for small n).
    #[arg(long, value_enum, default_value = "official")]
    pub ci: eval::IntervalMethod,
    /// The T2M evaluator for FID, matching score, R-precision and Diversity: a
    /// `train-evaluator` run or the official folder (`text_mot_match/model/finest.tar`,
    /// `Comp_v6_KLD01/meta`); without it those columns are left out.
    #[arg(long)]
    pub evaluator: Option<std::path::PathBuf>,
    /// GloVe folder (`our_vab_*`) for the official evaluator, or to replace a run's table.
    #[arg(long)]
    pub glove: Option<std::path::PathBuf>,
    /// Replications (generation noise, shuffles and pairs reseeded), overriding the run's
    /// `[evaluation] replications`; every column reports its mean and 95 % CI.
    #[arg(long)]
    pub replications: Option<usize>,
    /// Inference guidance of generation from 2D input towards the sketched trajectories,
    /// overriding the run's `[guidance] order` (`second`, L-BFGS, in the paper); off for 3D
    /// input. The report's name gets an `_ig<order>` suffix when it is on.
    #[arg(long, value_enum)]
    pub inference_guidance: Option<GuidanceOrder>,
    /// A config file whose `[guidance]` section replaces the evaluated run's (inference
    /// settings tuned after training); the flags below still override it.
    #[arg(long)]
    pub guidance_config: Option<std::path::PathBuf>,
    /// `K`, iterations of inference guidance per denoising step, overriding
    /// `[guidance] iterations` (suffix `_k<K>`).
    #[arg(long)]
    pub guidance_iterations: Option<usize>,
    /// `τ`, the step of inference guidance, overriding `[guidance] strength` (second order)
    /// or `first_order_strength` (first order); suffix `_tau<τ>`.
    #[arg(long)]
    pub guidance_strength: Option<f64>,
    /// What one L-BFGS optimiser of second-order guidance moves, overriding `[guidance]
    /// scope`: `case` (one per case, the paper) or `batch` (the official code); suffix
    /// `_scope<scope>`.
    #[arg(long, value_enum)]
    pub guidance_scope: Option<LbfgsScope>,
}

/// An evaluation: the control run (with the flags' sampler settings), the mapper that feeds it
/// 2D conditions where the run is a `train-align` run, the cases and the batcher.
struct Evaluation {
    run: ControlRun,
    /// The 2D encoders replacing the generator's own (a `train-align` run).
    mapper: Option<Mapper>,
    /// That run's configuration.
    align_config: Option<crate::shared::config::ExperimentConfig>,
    /// The lifter whose 3D conditions replace the cases' (a `train-lift` run) and the
    /// statistics it lifts into.
    lifter: Option<(model::Lifter, model::generator_loss::ConditionNorm)>,
    /// The Motion Retrieval baseline whose retrieved windows replace the controlled row (a
    /// `train-retrieval` run).
    retriever: Option<Retriever>,
    /// The condition builder the cases came from.
    cases_config: data::ConditionConfig,
    /// Inference guidance of the controlled row.
    inference: InferenceGuidanceConfig,
    cases: data::ConditionDataset,
    batcher: data::ConditionBatcher,
    /// The evaluator of the realism and matching columns, if given.
    evaluator: Option<Evaluator>,
}

impl Evaluation {
    /// The padded batch of the cases `idx`, as built from the data.
    fn cases_batch(&self, idx: &[usize]) -> Result<ConditionBatch> {
        let items = idx
            .iter()
            .map(|&i| self.cases.item(i))
            .collect::<data::Result<Vec<_>>>()?;
        Ok(self.batcher.batch(items, &self.run.mld.device))
    }

    /// The batch the generator reads for the cases `idx`: for Lift-and-Control, their 3D
    /// conditions lifted from the 2D views.
    fn batch(&self, idx: &[usize]) -> Result<ConditionBatch> {
        let batch = self.cases_batch(idx)?;
        match &self.lifter {
            Some((lifter, _)) => lifted_batch(lifter, &batch),
            None => Ok(batch),
        }
    }

    /// The lifter's errors over the first `n` cases (batches of `size`), if there is one.
    fn lifting(&self, n: usize, size: usize) -> Result<Option<LiftingErrors>> {
        let Some((lifter, norm)) = &self.lifter else {
            return Ok(None);
        };
        let (mut keypose, mut trajectory) = (Vec::new(), Vec::new());
        let idx: Vec<usize> = (0..n).collect();
        for chunk in idx.chunks(size) {
            let (k, t) = case_lifting_errors(lifter, &self.cases_batch(chunk)?, norm)?;
            keypose.extend(k);
            trajectory.extend(t);
        }
        Ok(Some(LiftingErrors::of(&keypose, &trajectory)?))
    }

    /// What the evaluated run reads.
    fn input(&self) -> ConditionSource {
        let baseline_2d = self.lifter.is_some() || self.retriever.is_some();
        input_of(&self.run, self.mapper.as_ref(), baseline_2d)
    }

    /// Normalised features `[B, N, 263]` of `row` for `batch`: the retrieved windows for the
    /// controlled row of the Motion Retrieval baseline, else generated (noise seeded by
    /// `seed`).
    fn motions(&self, row: Row, batch: &ConditionBatch, seed: u64) -> Result<Tensor<3>> {
        match (&self.retriever, row) {
            (Some(r), Row::Controlled(_)) => r.motions(batch),
            _ => {
                let mapper = self.mapper.as_ref();
                conditioned_motion(&self.run, mapper, row, batch, seed, &self.inference)
            }
        }
    }

    /// The "Real motion" row's motions in replication `r`: for each case, a random window of
    /// the same length as its window in `truth` from the same test segment (a second draw,
    /// seeded by `r`).
    fn second_draw(&self, truth: &[CaseTruth], r: usize) -> Result<MotionSet> {
        use rand::Rng;
        let data = self.cases.data();
        let mut second = Collected::default();
        for (i, (case, t)) in self.cases.cases().iter().zip(truth).enumerate() {
            let seg = &data.segments[case.sample];
            let frames = t.joints.len().min(seg.frames());
            let mut rng = data::batcher::item_rng(self.run.config.seed ^ REDRAW, r as u64, i);
            let start = seg.start + rng.random_range(0..=seg.frames() - frames);
            let rows = data.motions[seg.motion].features[start..start + frames].to_vec();
            second.joints.push(motion::recover::recover_from_ric(&rows));
            second.features.push(rows);
        }
        second.embed(self.evaluator.as_ref())
    }

    /// The generated motions of `rows` (replication seed `seed`, batch `k` seeded `seed + k`)
    /// over the first `n` cases, in batches of `size`.
    fn generate(
        &self,
        rows: &[Row; 2],
        n: usize,
        size: usize,
        seed: u64,
    ) -> Result<[Collected; 2]> {
        let norm = &self.run.mld.norm;
        let mut out = [Collected::default(), Collected::default()];
        let idx: Vec<usize> = (0..n).collect();
        for (k, chunk) in idx.chunks(size).enumerate() {
            let batch = self.batch(chunk)?;
            let seed = seed.wrapping_add(k as u64);
            for (row, acc) in rows.iter().zip(out.iter_mut()) {
                let features = self.motions(*row, &batch, seed)?;
                acc.extend(host_motions(norm, features, &batch.lengths)?);
            }
        }
        Ok(out)
    }

    /// What the generated rows are scored against: the cases' ground truth (embedded), their
    /// VAE reconstructions, texts and lengths.
    fn reference(&self, n: usize, size: usize) -> Result<Reference> {
        let (mld, evaluator) = (&self.run.mld, self.evaluator.as_ref());
        let (mut real, mut floor) = (Collected::default(), Collected::default());
        let (mut truth, mut words) = (Vec::new(), Vec::new());
        let idx: Vec<usize> = (0..n).collect();
        for chunk in idx.chunks(size) {
            let batch = self.batch(chunk)?;
            let mask = batch.frame_mask.clone();
            let z = mld.vae.encode(batch.motion.clone(), mask.clone()).mean;
            let decoded = mld.vae.decode(z, mask);
            floor.extend(host_motions(&mld.norm, decoded, &batch.lengths)?);
            // the ground truth's joints are the cases' own; only its features are new here
            let cases = truths(&batch, self.cases_config.stick_2d())?;
            real.extend(Collected {
                joints: cases.iter().map(|c| c.joints.clone()).collect(),
                features: host_features(&mld.norm, batch.motion.clone(), &batch.lengths)?,
            });
            truth.extend(cases);
            words.extend(batch.action_words.iter().cloned());
        }
        let texts = match evaluator {
            Some(e) => {
                let tokens: Vec<_> = words.iter().map(|w| person_tokens(w)).collect();
                e.embed_texts(&tokens, EMBED_BATCH)?
            }
            None => Vec::new(),
        };
        Ok(Reference {
            real: real.embed(evaluator)?,
            floor: floor.embed(evaluator)?,
            truth,
            words,
            texts,
        })
    }

    /// Every column of the rows (`rows`' generators, named `variant` and [`MLD_ROW`], then
    /// [`VAE_ROW`] and [`REAL_ROW`]) over the first `n` cases and `replications`, and per word.
    fn score(
        &self,
        rows: &[Row; 2],
        variant: &str,
        n: usize,
        size: usize,
        (replications, method): (usize, eval::IntervalMethod),
    ) -> Result<Scores> {
        let reference = self.reference(n, size)?;
        let (truth, real, texts) = (&reference.truth, &reference.real, &reference.texts);
        let names = [variant, MLD_ROW, VAE_ROW, REAL_ROW];
        let by_word = word_groups(&reference.words);
        let mut per_row: Vec<Vec<Columns>> = vec![Vec::new(); names.len()];
        let mut per_word: Vec<Vec<[Columns; 2]>> = vec![Vec::new(); by_word.len()];
        let bar = indicatif::ProgressBar::new(replications as u64);
        for r in 0..replications {
            let seed = self
                .run
                .config
                .seed
                .wrapping_add(r as u64 * REPLICATION_STRIDE);
            let [controlled, mld] = self
                .generate(rows, n, size, seed)?
                .map(|set| set.embed(self.evaluator.as_ref()));
            let (controlled, mld) = (controlled?, mld?);
            let second = self.second_draw(truth, r)?;
            let sets = [
                (&controlled, true),
                (&mld, true),
                (&reference.floor, true),
                (&second, false),
            ];
            for ((set, controlled_row), acc) in sets.into_iter().zip(per_row.iter_mut()) {
                let truth = controlled_row.then_some(&truth[..]);
                acc.push(columns(set, truth, &real.embeddings, texts, seed)?);
            }
            for ((_, idx), acc) in by_word.iter().zip(per_word.iter_mut()) {
                let real_w = real.subset(idx).embeddings;
                let truth_w: Vec<CaseTruth> = idx.iter().map(|&i| truth[i].clone()).collect();
                acc.push([
                    columns(&mld.subset(idx), Some(&truth_w), &real_w, &[], seed)?,
                    columns(&second.subset(idx), None, &real_w, &[], seed)?,
                ]);
            }
            bar.inc(1);
        }
        bar.finish_and_clear();
        let mut table = BTreeMap::new();
        for (name, reps) in names.iter().zip(&per_row) {
            table.insert(name.to_string(), replicate(reps, method)?);
        }
        let mut words = BTreeMap::new();
        for ((word, _), reps) in by_word.iter().zip(&per_word) {
            let mut rows_w = BTreeMap::new();
            for (k, name) in [MLD_ROW, REAL_ROW].into_iter().enumerate() {
                let series: Vec<Columns> = reps.iter().map(|r| r[k].clone()).collect();
                rows_w.insert(name.to_string(), replicate(&series, method)?);
            }
            words.insert(word.clone(), rows_w);
        }
        Ok(Scores {
            table,
            per_word: words,
        })
    }

    /// Draws `pictures` of the first `n` cases (spread over the samples, each one joint
    /// further along) generated by `rows` (named `variant` and [`MLD_ROW`]) into `path`,
    /// and by the `baseline` run (its name) between them: over the ground truth in 3D, or for
    /// 2D input, each motion's projection under the sketch it came from. Returns how many.
    fn picture(
        &self,
        rows: &[Row; 2],
        n: usize,
        pictures: usize,
        (variant, baseline): (&str, Option<(&str, &ControlRun)>),
        path: &std::path::Path,
    ) -> Result<usize> {
        let k = pictures.min(n);
        if k == 0 {
            return Ok(0);
        }
        let picked: Vec<usize> = (0..k).map(|i| (i * n / k + i) % n).collect();
        let batch = self.batch(&picked)?;
        let seed = self.run.config.seed;
        let mapper = self.mapper.as_ref();
        let joints = |run: &ControlRun,
                      mapper: Option<&Mapper>,
                      row: Row,
                      inference: &InferenceGuidanceConfig|
         -> Result<Tensor<4>> {
            let features = conditioned_motion(run, mapper, row, &batch, seed, inference)?;
            Ok(run.mld.norm.joints(features))
        };
        let guided = &self.inference;
        let ours = self
            .run
            .mld
            .norm
            .joints(self.motions(rows[0], &batch, seed)?);
        let mut motions = vec![(variant.to_string(), ours)];
        if let Some((name, run)) = baseline {
            // the baseline is drawn as its own evaluation would sample it, 3D or 2D
            let inference = match run.config.control.conditions {
                ConditionSource::TwoD => guided.clone(),
                ConditionSource::ThreeD => off(),
            };
            motions.push((name.to_string(), joints(run, None, rows[0], &inference)?));
        }
        motions.push((
            MLD_ROW.to_string(),
            joints(&self.run, mapper, rows[1], guided)?,
        ));
        let cases = truths(&batch, self.cases_config.stick_2d())?;
        if self.input() == ConditionSource::TwoD {
            crate::evaluate::overlays::sketch_sheet(&motions, &batch.action_words, &cases, path)?;
        } else {
            crate::evaluate::overlays::trajectory_sheet(
                &motions,
                &batch.action_words,
                &cases,
                path,
            )?;
        }
        Ok(k)
    }
}

impl Evaluation {
    /// How well `mapper`'s 2D tokens of the first `n` cases (batches of `size`) stand in for
    /// the generator's 3D tokens, in groups of 32 within each batch.
    fn alignment(&self, mapper: &Mapper, n: usize, size: usize) -> Result<TokenAlignment> {
        let device = &self.run.mld.device;
        let mut groups: [Vec<(AlignmentScores, usize)>; 2] = Default::default();
        let idx: Vec<usize> = (0..n).collect();
        for chunk in idx.chunks(size) {
            let batch = self.batch(chunk)?;
            let three_d = conditions(&batch, ConditionSource::ThreeD, device)?;
            let two_d = conditions(&batch, ConditionSource::TwoD, device)?;
            let scores = batch_alignment(&self.run.model, mapper, &three_d, &two_d);
            for (acc, g) in groups.iter_mut().zip(scores) {
                acc.extend(g);
            }
        }
        Ok(TokenAlignment {
            trajectory: AlignmentScores::mean(&groups[0]),
            keypose: (!groups[1].is_empty()).then(|| AlignmentScores::mean(&groups[1])),
        })
    }

    /// The alignment of the trained mapper and of a fresh one (initialised as the align run
    /// configures it, from its seed): before and after `train-align`; `None` for a control run.
    fn alignment_report(&self, n: usize, size: usize) -> Result<Option<AlignmentReport>> {
        let (Some(mapper), Some(align)) = (&self.mapper, &self.align_config) else {
            return Ok(None);
        };
        let device = &self.run.mld.device;
        device.seed(align.seed);
        let m = &self.run.model;
        let from = (&m.trajectory_encoder, m.keypose_encoder.as_ref());
        let initial = align
            .mapper
            .init(&align.control, Some(from), device)
            .valid();
        Ok(Some(AlignmentReport {
            before: self.alignment(&initial, n, size)?,
            after: self.alignment(mapper, n, size)?,
        }))
    }
}

impl EvaluateArgs {
    /// The guidance of the controlled generator the flags ask for, with text scale `w` and
    /// the run's condition scale `configured` (`[control] condition_guidance`).
    pub fn wiring(&self, w: f64, configured: Option<f64>) -> ConditionGuidance {
        if self.control_in_uncond {
            ConditionGuidance::Both
        } else {
            ConditionGuidance::Separate {
                conditions: self.condition_guidance.or(configured).unwrap_or(w),
            }
        }
    }

    /// The report's file-name suffix for the flags that change the sampler.
    fn suffix(&self) -> String {
        let mut suffix = self.guidance.map(|w| format!("_w{w}")).unwrap_or_default();
        if let Some(w) = self.condition_guidance {
            suffix.push_str(&format!("_c{w}"));
        }
        if self.control_in_uncond {
            suffix.push_str("_both");
        }
        if let Some(eta) = self.eta {
            suffix.push_str(&format!("_eta{eta}"));
        }
        if !self.ci.is_official() {
            suffix.push_str("_t");
        }
        suffix
    }

    /// The report-name suffix of inference guidance `g` (empty when off).
    fn guidance_suffix(&self, g: &InferenceGuidanceConfig) -> String {
        if g.order == GuidanceOrder::None {
            return String::new();
        }
        let mut suffix = format!("_ig{}", g.order.name());
        if let Some(k) = self.guidance_iterations {
            suffix.push_str(&format!("_k{k}"));
        }
        if let Some(tau) = self.guidance_strength {
            suffix.push_str(&format!("_tau{tau}"));
        }
        if let Some(scope) = self.guidance_scope {
            suffix.push_str(&format!("_scope{}", scope.name()));
        }
        suffix
    }

    /// The inference guidance of the evaluation: `configured` (the evaluated run's
    /// `[guidance]`) with the flags' overrides, for 2D input; off for 3D input, where asking
    /// for it is an error.
    fn inference(
        &self,
        configured: &InferenceGuidanceConfig,
        source: ConditionSource,
    ) -> Result<InferenceGuidanceConfig> {
        let asked = self.inference_guidance.unwrap_or(configured.order);
        if source == ConditionSource::ThreeD {
            if self
                .inference_guidance
                .is_some_and(|o| o != GuidanceOrder::None)
            {
                anyhow::bail!(
                    "--inference-guidance {}: {} generates from 3D conditions; inference guidance \
                     follows 2D trajectories (a train-align run, or train-control --conditions 2d)",
                    asked.name(),
                    self.run.display()
                );
            }
            return Ok(off());
        }
        let g = InferenceGuidanceConfig {
            order: asked,
            iterations: self.guidance_iterations.unwrap_or(configured.iterations),
            scope: self.guidance_scope.unwrap_or(configured.scope),
            ..configured.clone()
        };
        let g = match self.guidance_strength {
            Some(tau) => g.with_tau(tau),
            None => g,
        };
        g.validate().map_err(|e| {
            anyhow::anyhow!(
                "{e} (--inference-guidance, --guidance-iterations, --guidance-strength)"
            )
        })?;
        Ok(g)
    }

    /// Inference guidance off for a baseline that does not sample from 2D input
    /// (Lift-and-Control's generator reads lifted 3D conditions, Motion Retrieval samples
    /// nothing); asking for it is an error naming `why`.
    fn no_guidance_for(&self, why: &str) -> Result<InferenceGuidanceConfig> {
        match self.inference_guidance {
            Some(o) if o != GuidanceOrder::None => anyhow::bail!(
                "--inference-guidance {}: {} is {why}; the baseline runs without inference \
                 guidance",
                o.name(),
                self.run.display()
            ),
            _ => Ok(off()),
        }
    }

    /// The control run with the flags' sampler settings (and, for a `train-align` run, its
    /// mapper; for a `train-lift` run, its lifter) and the evaluation cases.
    fn open(&self) -> Result<Evaluation> {
        use std::sync::Arc;
        let retrieval = RetrievalRun::is_retrieval_run(&self.run);
        let align = AlignRun::is_align_run(&self.run);
        let lift = LiftRun::is_lift_run(&self.run);
        let control_dir = match (retrieval, align, lift) {
            (true, _, _) => linked_run(&linked_run(&self.run, ALIGN_LINK)?, CONTROL_LINK)?,
            (_, true, _) => linked_run(&self.run, CONTROL_LINK)?,
            (_, _, true) => linked_run(&self.run, LIFT_LINK)?,
            _ => self.run.clone(),
        };
        crate::shared::artifacts::check_control_run(&control_dir, "--run")?;
        // the cases are the control run's, so that 3D and 2D evaluations score the same ones
        let config = crate::shared::artifacts::read_config(&control_dir, "train-control")?;
        let mut reader = config.reader.clone();
        reader.progress = true;
        let root = &config.data.root;
        let test = Arc::new(data::MotionDataset::load(root, &self.split, &reader)?);
        let words = action_words(&[&test]);
        let (mut run, mapper, lifter, retriever) = match (retrieval, align, lift) {
            (true, _, _) => {
                let (control, retriever) = self.retriever(&words, &reader)?;
                (control, None, None, Some(retriever))
            }
            (_, true, _) => {
                let a = AlignRun::load_with(&self.run, &words, self.text_embeddings.as_deref())?;
                (a.control, Some((a.mapper, a.config)), None, None)
            }
            (_, _, true) => {
                let l = LiftRun::load_with(&self.run, &words, self.text_embeddings.as_deref())?;
                (l.control, None, Some((l.lifter, l.norm)), None)
            }
            _ => {
                let embeddings = self.text_embeddings.as_deref();
                (
                    ControlRun::load_with(&self.run, &words, embeddings)?,
                    None,
                    None,
                    None,
                )
            }
        };
        let baseline_2d = lifter.is_some() || retriever.is_some();
        let source = input_of(&run, mapper.as_ref().map(|m| &m.0), baseline_2d);
        if let Some(asked) = self.conditions
            && asked != source
        {
            anyhow::bail!(
                "--conditions {}: {} generates from {} conditions (2D input needs a train-align \
                 run, or a train-control run trained with --conditions 2d)",
                asked.name(),
                self.run.display(),
                source.name()
            );
        }
        if let Some(w) = self.guidance {
            run.mld.diffusion.guidance = w;
        }
        if let Some(eta) = self.eta {
            run.mld.diffusion.eta = eta;
        }
        run.mld.diffusion.validate()?;
        let keyposes = Arc::new(data::KeyposeTable::of_root(root)?);
        let cases = data::ConditionDataset::eval(
            test,
            keyposes,
            config.conditions.clone(),
            self.protocol,
            config.seed,
        )?;
        let batcher = data::ConditionBatcher::new(run.stats.clone());
        let evaluator = match &self.evaluator {
            Some(dir) => Some(Evaluator::load(
                dir,
                self.glove.as_deref(),
                &run.mld.device,
            )?),
            None => None,
        };
        let configured = match (&self.guidance_config, &mapper) {
            (Some(file), _) => crate::shared::config::ExperimentConfig::read(file)?.guidance,
            (None, Some((_, align))) => align.guidance.clone(),
            (None, None) => run.config.guidance.clone(),
        };
        let inference = match (&lifter, &retriever) {
            (Some(_), _) => self
                .no_guidance_for("Lift-and-Control, whose generator reads lifted 3D conditions")?,
            (_, Some(_)) => self.no_guidance_for("Motion Retrieval, which samples nothing")?,
            _ => self.inference(&configured, source)?,
        };
        let (mapper, align_config) = mapper.unzip();
        Ok(Evaluation {
            run,
            mapper,
            align_config,
            lifter,
            retriever,
            inference,
            cases_config: config.conditions,
            cases,
            batcher,
            evaluator,
        })
    }

    /// The Motion Retrieval baseline of the `train-retrieval` run `--run`, with its database
    /// of the training split (read with `reader`), and the control run of its align run.
    fn retriever(
        &self,
        words: &[String],
        reader: &data::ReaderConfig,
    ) -> Result<(ControlRun, Retriever)> {
        let r = RetrievalRun::load_with(&self.run, words, self.text_embeddings.as_deref())?;
        let c = &r.config;
        let train = data::MotionDataset::load(&c.data.root, &c.data.train_split, reader)?;
        let device = r.align.control.mld.device.clone();
        let text = (c, r.encoder.as_ref());
        let retriever = Retriever::new(r.model, text, std::sync::Arc::new(train), words, &device)?;
        Ok((r.align.control, retriever))
    }

    /// The replications asked for: the flag, else the run's `[evaluation] replications`.
    fn replications(&self, configured: usize) -> Result<usize> {
        match self.replications.unwrap_or(configured) {
            0 => anyhow::bail!("--replications: at least 1 expected"),
            r => Ok(r),
        }
    }

    /// Runs `s2a evaluate`.
    pub fn run(&self) -> Result<()> {
        let eval = self.open()?;
        let config = &eval.run.config;
        let available = eval.cases.cases().len();
        let n = match self.max_cases {
            0 => available,
            m => m.min(available),
        };
        let size = self.batch_size.max(1);
        let w = eval.run.mld.diffusion.guidance;
        let wiring = self.wiring(w, config.control.condition_guidance);
        let rows = [Row::Controlled(wiring), Row::Mld];
        let replications = self.replications(config.evaluation.replications)?;
        let variant = match (&eval.mapper, &eval.lifter, config.control.conditions) {
            _ if eval.retriever.is_some() => RETRIEVAL_ROW.to_string(),
            (Some(_), _, _) => format!("{:?} from 2D (mapper)", config.control.variant),
            (None, Some(_), _) => LIFT_ROW.to_string(),
            (None, None, ConditionSource::TwoD) => DIRECT_ROW.to_string(),
            (None, None, ConditionSource::ThreeD) => format!("{:?}", config.control.variant),
        };
        let conditions = eval.input();
        let alignment = eval.alignment_report(n, size)?;
        let lifting = eval.lifting(n, size)?;
        let reps = (replications, self.ci);
        let Scores { table, per_word } = eval.score(&rows, &variant, n, size, reps)?;
        let errors = |name: &str| ConditionErrors::of(&table[name], n);
        let report = EvaluationReport {
            protocol: self.protocol,
            split: self.split.clone(),
            variant: variant.clone(),
            text_guidance: w,
            guidance: wiring,
            controlled: errors(&variant),
            mld_without_control: errors(MLD_ROW),
            vae_reconstruction: errors(VAE_ROW),
            replications,
            interval: self.ci,
            conditions,
            alignment,
            lifting,
            inference_guidance: (eval.inference.order != GuidanceOrder::None)
                .then(|| eval.inference.clone()),
            evaluator: self.evaluator.clone(),
            columns: table,
            per_word,
        };
        let suffix = self.suffix() + &self.guidance_suffix(&eval.inference);
        let name = format!("{}_{}{suffix}", self.protocol.name(), self.split);
        let out = self.run.join(format!("eval_{name}.json"));
        write_json(&out, &report)?;
        if self.pictures > 0 {
            let picture = self.run.join(format!("overlay_{name}.png"));
            let baseline = match &self.picture_baseline {
                Some(dir) => Some(ControlRun::load(dir, &action_words(&[eval.cases.data()]))?),
                None => None,
            };
            let named = baseline.as_ref().map(|b| (baseline_name(b), b));
            let drawn =
                eval.picture(&rows, n, self.pictures, (&report.variant, named), &picture)?;
            println!("overlay of {drawn} cases → {}", picture.display());
        }
        println!(
            "evaluate ({n} cases, {replications} replications, {variant}) → {}",
            out.display()
        );
        print!("{}", report.markdown());
        Ok(())
    }
}

/// The row name of a generator run drawn as a picture baseline.
fn baseline_name(run: &ControlRun) -> &'static str {
    match run.config.control.conditions {
        ConditionSource::TwoD => DIRECT_ROW,
        ConditionSource::ThreeD => "3D-conditioned generator",
    }
}

/// What an evaluation of `run` reads: 2D for a mapper, a 2D baseline (`baseline_2d`: the
/// lifter or retrieval) or the Direct baseline, else the run's 3D conditions.
fn input_of(run: &ControlRun, mapper: Option<&Mapper>, baseline_2d: bool) -> ConditionSource {
    match baseline_2d {
        true => ConditionSource::TwoD,
        false => source_of(run, mapper),
    }
}

/// Inference guidance off.
fn off() -> InferenceGuidanceConfig {
    InferenceGuidanceConfig {
        order: GuidanceOrder::None,
        ..InferenceGuidanceConfig::default()
    }
}

/// Seed offset of the real row's second draw.
const REDRAW: u64 = 0x005E_C0D0;

/// The case indices of each action word, words in sorted order.
fn word_groups(words: &[String]) -> Vec<(String, Vec<usize>)> {
    let mut groups: std::collections::BTreeMap<&str, Vec<usize>> = Default::default();
    for (i, w) in words.iter().enumerate() {
        groups.entry(w).or_default().push(i);
    }
    groups
        .into_iter()
        .map(|(w, idx)| (w.to_string(), idx))
        .collect()
}
