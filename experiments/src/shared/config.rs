//! A run configuration: one TOML file whose sections every stage reads (`configs/tiny.toml`,
//! `configs/paper.toml`). Unknown fields are errors naming the file and the field; a run
//! records the resolved file as `config.toml`.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use data::{ConditionConfig, ReaderConfig};
use model::{
    AlignLossConfig, ControlConfig, ControlLossConfig, DenoiserConfig, DiffusionConfig,
    InferenceGuidanceConfig, MapperConfig, MotionVaeConfig, TransformerShape, VaeLossConfig,
    t2m::T2mShape,
};
use serde::{Deserialize, Serialize};

/// Where the data is and how training crops it (`[data]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DataSection {
    /// Dataset root (HumanML3D layout).
    pub root: PathBuf,
    /// Training split name.
    pub train_split: String,
    /// Validation split name.
    pub val_split: String,
    /// Test split name.
    pub test_split: String,
    /// Text-encoder folder (sentence-transformer safetensors + tokenizer.json).
    pub text_model: PathBuf,
    /// Shortest training crop, frames.
    pub crop_min_frames: usize,
    /// Longest training crop, frames.
    pub crop_max_frames: usize,
    /// Crop lengths are rounded down to a multiple of this (HumanML3D's unit length 4).
    pub crop_unit: usize,
}

impl Default for DataSection {
    fn default() -> Self {
        Self {
            root: PathBuf::from("data/mini"),
            train_split: "train".into(),
            val_split: "val".into(),
            test_split: "test".into(),
            text_model: PathBuf::from("models/all-MiniLM-L6-v2"),
            crop_min_frames: 40,
            crop_max_frames: 196,
            crop_unit: 4,
        }
    }
}

/// What the learning rate does after the warm-up.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum LrDecay {
    /// Half-cosine decay to 0 at the last step (diffusers' `cosine` schedule).
    #[default]
    Cosine,
    /// The peak rate to the end (TMR's).
    Constant,
}

/// Optimiser, schedule and loop settings of one training stage (`[train_vae]`, `[train_mld]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Optimiser steps.
    pub steps: usize,
    /// Samples per step.
    pub batch_size: usize,
    /// Peak learning rate.
    pub lr: f64,
    /// Linear warm-up steps before the decay.
    pub warmup_steps: usize,
    /// The decay after the warm-up.
    pub decay: LrDecay,
    /// AdamW β₁.
    pub beta1: f64,
    /// AdamW β₂.
    pub beta2: f64,
    /// AdamW ε (PyTorch: 1e-8; Burn's default differs).
    pub eps: f64,
    /// AdamW decoupled weight decay (set explicitly; Burn's default differs).
    pub weight_decay: f64,
    /// Global gradient-norm clipping threshold, as `torch.nn.utils.clip_grad_norm_` (0: off).
    pub clip_norm: f64,
    /// Validate every this many steps (and at the end).
    pub val_every: usize,
    /// Validation batches (fixed crops of the validation split).
    pub val_batches: usize,
    /// Write a checkpoint every this many steps (and at the end).
    pub checkpoint_every: usize,
    /// Row shards of every batch, computed at once (one thread each, the CPU's cores shared
    /// out) and their gradients summed (`train-vae`, `train-mld`, `train-control`); shard `k`
    /// runs on `--devices`' entry `k` modulo their count (the first two). The numbers depend on
    /// it (each shard draws its own dropout masks; the posterior and noise draws are per
    /// sample, whole or split), not on the thread timing: one CPU repeats a run to the bit.
    /// CPUs with other vector units round differently, and long runs then drift apart (README,
    /// "Training spread"). 1: the batch whole.
    #[serde(skip_serializing_if = "is_one")]
    pub shards: usize,
}

/// Whether `n` is 1 (a field left at its default is not written).
fn is_one(n: &usize) -> bool {
    *n == 1
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            steps: 1000,
            batch_size: 64,
            lr: 1e-4,
            warmup_steps: 1000,
            decay: LrDecay::Cosine,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay: 0.0,
            clip_norm: 1.0,
            val_every: 500,
            val_batches: 4,
            checkpoint_every: 500,
            shards: 1,
        }
    }
}

impl TrainConfig {
    /// Checks ranges; `what` names the section.
    pub fn validate(&self, what: &str) -> Result<()> {
        if self.steps == 0 || self.batch_size == 0 {
            bail!("{what}: steps and batch_size must be positive");
        }
        if self.shards == 0 || self.shards > self.batch_size {
            bail!(
                "{what}.shards {} must be in 1..={} (the batch size)",
                self.shards,
                self.batch_size
            );
        }
        if !(self.lr > 0.0 && self.lr <= 1.0) {
            bail!("{what}.lr {} must be in (0, 1]", self.lr);
        }
        if self.val_every == 0 || self.checkpoint_every == 0 {
            bail!("{what}: val_every and checkpoint_every must be positive");
        }
        if self.clip_norm < 0.0 || self.weight_decay < 0.0 || self.eps <= 0.0 {
            bail!("{what}: clip_norm and weight_decay must be ≥ 0, eps > 0");
        }
        Ok(())
    }
}

/// Shapes declared once for every stack (`[model]`): a stack's own section overrides single
/// fields. Only what the file spells out is inherited; without it every stack keeps its own
/// defaults (the paper's).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SharedShapes {
    /// Latent tokens `k` of the VAE and the denoiser (`vae.latent_tokens`,
    /// `denoiser.latent_tokens`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub latent_tokens: Option<usize>,
    /// The transformer of the VAE, the denoiser and both condition encoders
    /// (`vae.transformer`, `denoiser.transformer`, `control.*_encoder.transformer`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub transformer: Option<TransformerShape>,
}

/// The sections that inherit `[model] transformer`, as key paths.
const STACKS: [&[&str]; 4] = [
    &["vae"],
    &["denoiser"],
    &["control", "trajectory_encoder"],
    &["control", "keypose_encoder"],
];

/// The table at `path` under `table`, created empty where missing; `None` where a key on the
/// way holds something else than a table (deserialisation then reports it).
fn table_at<'a>(table: &'a mut toml::Table, path: &[&str]) -> Option<&'a mut toml::Table> {
    path.iter().try_fold(table, |t, key| {
        t.entry(key.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            .as_table_mut()
    })
}

/// Copies into each stack what `[model]` spells out and the stack does not: every field of
/// `[model.transformer]` into its `transformer` table, and `latent_tokens` into the VAE and
/// the denoiser.
fn inherit(table: &mut toml::Table) {
    let Some(shared) = table.get("model").and_then(|m| m.as_table()).cloned() else {
        return;
    };
    let transformer = shared.get("transformer").and_then(|t| t.as_table());
    for path in STACKS {
        let (Some(shape), Some(stack)) = (transformer, table_at(table, path)) else {
            continue;
        };
        if let Some(own) = table_at(stack, &["transformer"]) {
            for (k, v) in shape {
                own.entry(k.clone()).or_insert_with(|| v.clone());
            }
        }
    }
    if let Some(k) = shared.get("latent_tokens") {
        for path in [&["vae"][..], &["denoiser"][..]] {
            if let Some(stack) = table_at(table, path) {
                stack
                    .entry("latent_tokens".to_string())
                    .or_insert_with(|| k.clone());
            }
        }
    }
}

/// The T2M evaluator trained on the dataset by `train-evaluator` (`[evaluator]`), with the
/// official recipe: the movement autoencoder first, then the text and motion encoders with the
/// margin loss over the frozen movement encoder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvaluatorConfig {
    /// Network sizes (the official ones by default).
    pub shape: T2mShape,
    /// The first steps of `[train_evaluator]`, which pretrain the movement autoencoder.
    pub movement_steps: usize,
    /// Margin of the contrastive loss (10).
    pub margin: f64,
    /// Weight of the movement codes' magnitude in pretraining (0.001).
    pub sparsity: f64,
    /// Weight of the movement codes' change between steps in pretraining (0.001).
    pub smoothness: f64,
    /// A folder of GloVe files (`our_vab_*`); without it, a seeded vector table of the
    /// training split's words, `shape.d_word` wide.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub glove: Option<PathBuf>,
}

impl Default for EvaluatorConfig {
    fn default() -> Self {
        Self {
            shape: T2mShape::official(),
            movement_steps: 500,
            margin: 10.0,
            sparsity: 0.001,
            smoothness: 0.001,
            glove: None,
        }
    }
}

/// How `s2a evaluate` scores (`[evaluation]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvaluationConfig {
    /// Replications of generation, shuffles and pairs; every column reports its mean and
    /// 95 % CI over them (T2M: 20; MotionLCM's control configs: 1).
    pub replications: usize,
}

impl Default for EvaluationConfig {
    fn default() -> Self {
        Self { replications: 20 }
    }
}

/// The training stages that read a configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StageKind {
    /// `train-vae`.
    Vae,
    /// `train-mld`.
    Mld,
    /// `train-control`.
    Control,
    /// `train-evaluator`.
    Evaluator,
    /// `train-align`.
    Align,
    /// `train-lift`.
    Lift,
    /// `train-tmr`.
    Tmr,
    /// `train-retrieval`.
    Retrieval,
}

impl StageKind {
    /// The sections of [`ExperimentConfig`] the stage trains with. No stage trains with
    /// `[evaluation]` or `[guidance]` (scoring and sampling settings). The frozen generator of
    /// train-align is the control run's, whose shapes the mapper reads; the lifter reads the data
    /// and its conditions alone (the control run's condition statistics are recorded in the
    /// run); TMR and the evaluator read the data alone; the retrieval baseline reads the data,
    /// its conditions and TMR's loss (its shapes are the linked TMR and align runs').
    pub fn sections(self) -> &'static [Section] {
        use Section::*;
        match self {
            StageKind::Vae => &[Seed, Model, Data, Reader, Vae, VaeLoss, TrainVae],
            StageKind::Mld => &[
                Seed, Model, Data, Reader, Vae, Denoiser, Diffusion, TrainMld,
            ],
            StageKind::Control => &[
                Seed,
                Model,
                Data,
                Reader,
                Conditions,
                Vae,
                Denoiser,
                Diffusion,
                Control,
                ControlLoss,
                TrainControl,
            ],
            StageKind::Align => &[
                Seed, Model, Data, Reader, Conditions, Vae, Denoiser, Diffusion, Control, Mapper,
                AlignLoss, TrainAlign,
            ],
            StageKind::Lift => &[Seed, Data, Reader, Conditions, Lifter, LiftLoss, TrainLift],
            StageKind::Tmr => &[Seed, Data, Reader, Tmr, TmrLoss, TrainTmr],
            StageKind::Retrieval => &[
                Seed,
                Data,
                Reader,
                Conditions,
                TmrLoss,
                Retrieval,
                TrainRetrieval,
            ],
            StageKind::Evaluator => &[Seed, Data, Reader, Evaluator, TrainEvaluator],
        }
    }
}

/// Declares [`Section`], a variant per listed field of [`ExperimentConfig`], and
/// `ExperimentConfig::take`, which copies one section from another config: one list for both.
macro_rules! sections {
    ($($variant:ident => $field:ident),* $(,)?) => {
        /// A section of [`ExperimentConfig`] that a training stage may depend on.
        #[derive(Debug, Clone, Copy, PartialEq, Eq)]
        pub enum Section {
            $(#[doc = concat!("`", stringify!($field), "`.")] $variant,)*
        }

        impl ExperimentConfig {
            /// Section `section` of `from`, in place of this config's.
            fn take(&mut self, from: &Self, section: Section) {
                match section {
                    $(Section::$variant => self.$field = from.$field.clone(),)*
                }
            }
        }
    };
}

sections! {
    Seed => seed,
    Model => model,
    Data => data,
    Reader => reader,
    Conditions => conditions,
    Vae => vae,
    VaeLoss => vae_loss,
    Denoiser => denoiser,
    Diffusion => diffusion,
    TrainVae => train_vae,
    TrainMld => train_mld,
    Control => control,
    ControlLoss => control_loss,
    TrainControl => train_control,
    Evaluator => evaluator,
    TrainEvaluator => train_evaluator,
    Mapper => mapper,
    AlignLoss => align_loss,
    TrainAlign => train_align,
    Lifter => lifter,
    LiftLoss => lift_loss,
    TrainLift => train_lift,
    Tmr => tmr,
    TmrLoss => tmr_loss,
    TrainTmr => train_tmr,
    Retrieval => retrieval,
    TrainRetrieval => train_retrieval,
}

/// The whole run configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExperimentConfig {
    /// Seed of every random choice in the run.
    pub seed: u64,
    /// Shapes the stacks inherit.
    pub model: SharedShapes,
    /// Data location and crops.
    pub data: DataSection,
    /// Segment reader.
    pub reader: ReaderConfig,
    /// Condition builder (control stages).
    pub conditions: ConditionConfig,
    /// Motion VAE architecture.
    pub vae: MotionVaeConfig,
    /// VAE loss weights.
    pub vae_loss: VaeLossConfig,
    /// Denoiser architecture.
    pub denoiser: DenoiserConfig,
    /// Noise schedule and sampler.
    pub diffusion: DiffusionConfig,
    /// VAE training.
    pub train_vae: TrainConfig,
    /// Denoiser training.
    pub train_mld: TrainConfig,
    /// ControlNet, adapter and 3D encoders.
    pub control: ControlConfig,
    /// Condition-loss weights of the control stage.
    pub control_loss: ControlLossConfig,
    /// Control training.
    pub train_control: TrainConfig,
    /// Scoring.
    pub evaluation: EvaluationConfig,
    /// The T2M evaluator.
    pub evaluator: EvaluatorConfig,
    /// Evaluator training (movement pretraining, then matching).
    pub train_evaluator: TrainConfig,
    /// The 2D encoders of the mapper.
    pub mapper: MapperConfig,
    /// Weights of `L_align`.
    pub align_loss: AlignLossConfig,
    /// Mapper training.
    pub train_align: TrainConfig,
    /// Inference guidance of generation from 2D input (a sampling setting).
    pub guidance: InferenceGuidanceConfig,
    /// The lifting network of the Lift-and-Control baseline.
    pub lifter: model::LifterConfig,
    /// Weights of the lifting loss.
    pub lift_loss: model::LiftLossConfig,
    /// Lifter training.
    pub train_lift: TrainConfig,
    /// TMR's encoders and decoder.
    pub tmr: model::TmrConfig,
    /// TMR's loss weights and contrastive settings.
    pub tmr_loss: model::TmrLossConfig,
    /// TMR training.
    pub train_tmr: TrainConfig,
    /// The Motion Retrieval baseline's database.
    pub retrieval: RetrievalConfig,
    /// Training of the Motion Retrieval baseline (TMR with the sketch query).
    pub train_retrieval: TrainConfig,
}

/// The `[retrieval]` section: the Motion Retrieval baseline's database of training windows.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RetrievalConfig {
    /// Frames between the starts of consecutive windows of a training segment (each window
    /// is `conditions.window` frames long).
    pub stride: usize,
}

impl Default for RetrievalConfig {
    fn default() -> Self {
        Self { stride: 5 }
    }
}

/// TMR's recipe: AdamW at a constant 1e-4, batch 32, no warm-up, no clipping.
fn tmr_recipe() -> TrainConfig {
    TrainConfig {
        lr: 1e-4,
        batch_size: 32,
        warmup_steps: 0,
        decay: LrDecay::Constant,
        clip_norm: 0.0,
        ..TrainConfig::default()
    }
}

impl Default for ExperimentConfig {
    fn default() -> Self {
        Self {
            seed: 1,
            model: SharedShapes::default(),
            data: DataSection::default(),
            reader: ReaderConfig::default(),
            conditions: ConditionConfig::default(),
            vae: MotionVaeConfig::default(),
            vae_loss: VaeLossConfig::default(),
            denoiser: DenoiserConfig::default(),
            diffusion: DiffusionConfig::default(),
            train_vae: TrainConfig::default(),
            train_mld: TrainConfig::default(),
            control: ControlConfig::default(),
            control_loss: ControlLossConfig::default(),
            train_control: TrainConfig {
                lr: 1e-5,
                ..TrainConfig::default()
            },
            evaluation: EvaluationConfig::default(),
            evaluator: EvaluatorConfig::default(),
            train_evaluator: TrainConfig {
                steps: 2000,
                batch_size: 32,
                warmup_steps: 0,
                clip_norm: 0.0,
                ..TrainConfig::default()
            },
            mapper: MapperConfig::default(),
            align_loss: AlignLossConfig::default(),
            train_align: TrainConfig {
                lr: 1e-5,
                ..TrainConfig::default()
            },
            guidance: InferenceGuidanceConfig::default(),
            lifter: model::LifterConfig::default(),
            lift_loss: model::LiftLossConfig::default(),
            train_lift: TrainConfig {
                lr: 5e-4,
                ..TrainConfig::default()
            },
            tmr: model::TmrConfig::default(),
            tmr_loss: model::TmrLossConfig::default(),
            train_tmr: tmr_recipe(),
            retrieval: RetrievalConfig::default(),
            // the supplementary gives the baseline TMR's lr and batch
            train_retrieval: tmr_recipe(),
        }
    }
}

impl ExperimentConfig {
    /// Parses and validates `path`.
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("{}: cannot read config", path.display()))?;
        let config = Self::parse(&text)
            .map_err(|e| anyhow::anyhow!("{}: invalid config: {e}", path.display()))?;
        config
            .validate()
            .with_context(|| format!("{}: invalid config", path.display()))?;
        Ok(config)
    }

    /// This config with its paths (`data.root`, `data.text_model`, `evaluator.glove`) made
    /// absolute against the working directory: a run records them so, and so its later users
    /// (`evaluate`, `animate`, `serve`, the next stage) find them from any folder.
    pub fn with_absolute_paths(mut self) -> Result<Self> {
        let absolute = |p: &Path| {
            std::path::absolute(p)
                .with_context(|| format!("{}: cannot make the path absolute", p.display()))
        };
        self.data.root = absolute(&self.data.root)?;
        self.data.text_model = absolute(&self.data.text_model)?;
        if let Some(glove) = &self.evaluator.glove {
            self.evaluator.glove = Some(absolute(glove)?);
        }
        Ok(self)
    }

    /// Parses TOML text, the stacks inheriting what `[model]` declares.
    pub fn parse(text: &str) -> std::result::Result<Self, toml::de::Error> {
        let mut table: toml::Table = toml::from_str(text)?;
        inherit(&mut table);
        table.try_into()
    }

    /// Checks every section.
    pub fn validate(&self) -> Result<()> {
        self.vae.validate()?;
        self.denoiser.validate()?;
        self.diffusion.validate()?;
        if self.diffusion.sampler == model::SamplerKind::Lcm
            && self.denoiser.guidance_embedding.is_none()
        {
            bail!(
                "diffusion.sampler = \"lcm\" needs a distilled (LCM) denoiser, but \
                 denoiser.guidance_embedding is absent: use sampler = \"ddim\""
            );
        }
        if self.diffusion.sampler == model::SamplerKind::Lcm
            && self.control.condition_guidance.is_some()
        {
            bail!(
                "control.condition_guidance: an LCM sample is one pass at diffusion.guidance \
                 through the w-embedding, with no classifier-free batch to scale the conditions \
                 apart; remove it under sampler = \"lcm\""
            );
        }
        self.conditions.validate()?;
        self.train_vae.validate("train_vae")?;
        self.train_mld.validate("train_mld")?;
        self.train_control.validate("train_control")?;
        self.train_evaluator.validate("train_evaluator")?;
        self.train_align.validate("train_align")?;
        self.train_lift.validate("train_lift")?;
        self.train_tmr.validate("train_tmr")?;
        self.train_retrieval.validate("train_retrieval")?;
        if self.retrieval.stride == 0 {
            bail!("retrieval.stride 0: expected at least 1 frame between windows");
        }
        self.tmr.validate()?;
        self.tmr_loss.validate()?;
        self.guidance.validate()?;
        self.lift_loss.validate()?;
        self.lifter.validate(self.conditions.window)?;
        let t = self.mapper.temperature;
        if !(t.is_finite() && t > 0.0) {
            bail!("mapper.temperature {t}: expected a finite value > 0");
        }
        let a = &self.align_loss;
        if [a.matching, a.recon, a.contrast]
            .iter()
            .any(|w| !(w.is_finite() && *w >= 0.0))
        {
            bail!("align_loss: matching, recon and contrast must be finite and ≥ 0");
        }
        let e = &self.evaluator;
        if e.movement_steps >= self.train_evaluator.steps {
            bail!(
                "evaluator.movement_steps {} must be below train_evaluator.steps {}",
                e.movement_steps,
                self.train_evaluator.steps
            );
        }
        if self.data.crop_min_frames < 8
            || !self.data.crop_unit.is_multiple_of(model::t2m::UNIT_LENGTH)
        {
            bail!(
                "data: the evaluator needs crops of ≥ 8 frames in units of 4 (crop_min_frames, crop_unit)"
            );
        }
        let d = &self.data;
        if d.crop_unit == 0 || d.crop_min_frames == 0 || d.crop_min_frames > d.crop_max_frames {
            bail!("data: expected 0 < crop_min_frames ≤ crop_max_frames and crop_unit > 0");
        }
        if d.crop_max_frames > self.vae.max_frames() {
            bail!(
                "data.crop_max_frames {} exceeds the VAE's {} positions",
                d.crop_max_frames,
                self.vae.max_frames()
            );
        }
        if self.conditions.window > self.vae.max_frames() {
            bail!(
                "conditions.window {} exceeds the VAE's {} positions",
                self.conditions.window,
                self.vae.max_frames()
            );
        }
        if self.denoiser.latent_tokens != self.vae.latent_tokens
            || self.denoiser.transformer.d_model != self.vae.transformer.d_model
        {
            bail!(
                "denoiser latent [{}, {}] differs from the VAE's [{}, {}]",
                self.denoiser.latent_tokens,
                self.denoiser.transformer.d_model,
                self.vae.latent_tokens,
                self.vae.transformer.d_model
            );
        }
        Ok(())
    }

    /// Checks that the control sections fit the denoiser and the window (what `train-control`
    /// needs; other stages ignore these sections).
    pub fn validate_control(&self) -> Result<()> {
        self.control
            .trajectory_encoder
            .validate("control.trajectory_encoder")?;
        self.control
            .keypose_encoder
            .validate("control.keypose_encoder")?;
        let layers = self.denoiser.transformer.layers;
        if let model::BranchDepth::Blocks(n) = self.control.branch_blocks
            && !(1..=layers).contains(&n)
        {
            bail!(
                "control.branch_blocks {n}: expected 1..={layers} (the denoiser's blocks) or \"full\""
            );
        }
        if let Some(w) = self.control.condition_guidance
            && !(w.is_finite() && w >= 0.0)
        {
            bail!("control.condition_guidance {w}: expected a finite scale ≥ 0");
        }
        for (what, e) in [
            ("trajectory_encoder", &self.control.trajectory_encoder),
            ("keypose_encoder", &self.control.keypose_encoder),
        ] {
            if e.transformer.d_model != self.denoiser.transformer.d_model {
                bail!(
                    "control.{what}.transformer.d_model {} differs from the denoiser's {}",
                    e.transformer.d_model,
                    self.denoiser.transformer.d_model
                );
            }
            if e.max_positions <= self.conditions.window {
                bail!(
                    "control.{what}.max_positions {} must exceed the window of {} frames",
                    e.max_positions,
                    self.conditions.window
                );
            }
        }
        Ok(())
    }

    /// The sections stage `stage` depends on ([`StageKind::sections`]), the others reset to
    /// their defaults: what a resumed run must keep unchanged.
    pub fn relevant_to(&self, stage: StageKind) -> Self {
        let mut c = Self::default();
        for &section in stage.sections() {
            c.take(self, section);
        }
        // a sampling setting: evaluation reads it, training does not
        if matches!(stage, StageKind::Control | StageKind::Align) {
            c.control.condition_guidance = None;
        }
        c
    }

    /// The resolved configuration as TOML.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("experiment config serialises")
    }
}
