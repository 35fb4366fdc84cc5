//! What every training stage does before and after its loop: read the config (with command-line
//! overrides), pick the device, record the resolved config in the run, load splits, and turn
//! tensors into pictures.

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Context, Result};
use burn::prelude::*;
use data::{ConditionBatch, ConditionBatcher, ConditionDataset, KeyposeTable, MotionDataset};
use model::Backend;
use model::device::DeviceSpec;

use crate::shared::artifacts::{CONFIG, write_file};
use crate::shared::config::{ExperimentConfig, StageKind, TrainConfig};
use crate::train::{objective::Objective, run_dir::RunDir, trainer::Trainer};

/// What a resumed run of stage `kind` must keep: [`ExperimentConfig::relevant_to`] with the
/// data paths canonicalised, so that one folder named two ways (relative, absolute, through a
/// link) is the same.
fn comparable(config: &ExperimentConfig, kind: StageKind) -> ExperimentConfig {
    let mut c = config.relevant_to(kind);
    for path in [&mut c.data.root, &mut c.data.text_model] {
        if let Ok(p) = std::fs::canonicalize(&*path) {
            *path = p;
        }
    }
    c
}

/// The top-level sections in which two configurations differ.
fn differing_sections(a: &ExperimentConfig, b: &ExperimentConfig) -> Vec<String> {
    let table = |c: &ExperimentConfig| toml::Table::try_from(c).unwrap_or_default();
    let (a, b) = (table(a), table(b));
    a.keys()
        .chain(b.keys().filter(|k| !a.contains_key(*k)))
        .filter(|k| a.get(*k) != b.get(*k))
        .cloned()
        .collect()
}

/// Command-line arguments shared by the training stages.
#[derive(Debug, Clone, clap::Args)]
pub struct StageArgs {
    /// Run configuration (TOML), e.g. configs/tiny.toml.
    #[arg(long)]
    pub config: PathBuf,
    /// Run directory (created; holds config, logs, metrics, plots, checkpoint).
    #[arg(long)]
    pub run: PathBuf,
    /// Dataset root, overriding the config's `data.root`.
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Continue from the run's checkpoint.
    #[arg(long)]
    pub resume: bool,
    /// Stop after this many steps (with a checkpoint), keeping the configured schedule.
    #[arg(long)]
    pub stop_after: Option<usize>,
    /// Override the config's seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Data-parallel devices, comma separated (`cuda:0,cuda:1`; `wgpu:0,wgpu:1` for discrete
    /// GPUs; `flex,flex` runs two shards at once on the CPU, as the config's `shards = 2`
    /// does): each computes a shard of every batch and the first also holds the model and the
    /// optimiser. Default: `$S2A_BACKEND`'s device.
    #[arg(long, value_delimiter = ',')]
    pub devices: Vec<DeviceSpec>,
}

/// A prepared stage: config, run directory and devices.
pub struct Stage {
    /// The resolved configuration.
    pub config: ExperimentConfig,
    /// The run directory.
    pub run: RunDir,
    /// The plain device (data, frozen models).
    pub device: Device,
    /// The same device with autodiff (trained models).
    pub autodiff: Device,
    /// The `--devices` of data-parallel training (plain), the first being `device`.
    pub devices: Vec<Device>,
}

impl Stage {
    /// Reads the config, applies overrides, creates the run and writes `config.toml`. A resumed
    /// run must keep the sections its stage depends on.
    pub fn open(args: &StageArgs, kind: StageKind) -> Result<Self> {
        Self::open_with(args, kind, |_| Ok(()))
    }

    /// [`Self::open`] with stage-specific overrides applied to the config before it is
    /// recorded.
    pub fn open_with(
        args: &StageArgs,
        kind: StageKind,
        overrides: impl FnOnce(&mut ExperimentConfig) -> Result<()>,
    ) -> Result<Self> {
        let mut config = ExperimentConfig::read(&args.config)?;
        overrides(&mut config)?;
        if let Some(root) = &args.data {
            config.data.root = root.clone();
        }
        if let Some(seed) = args.seed {
            config.seed = seed;
        }
        let config = config.with_absolute_paths()?;
        let run = RunDir::create(&args.run)?;
        let recorded = run.path.join(CONFIG);
        if !args.resume && run.checkpoint().exists() {
            anyhow::bail!(
                "{}: the run already has a checkpoint; pass --resume to continue it, or choose \
                 another --run",
                run.path.display()
            );
        }
        if args.resume && recorded.exists() {
            let before = ExperimentConfig::read(&recorded)?.with_absolute_paths()?;
            let before = comparable(&before, kind);
            let now = comparable(&config, kind);
            if before != now {
                anyhow::bail!(
                    "{}: the run was started with another configuration (sections {} differ); \
                     resume with the same --config and overrides, or start a new --run",
                    recorded.display(),
                    differing_sections(&before, &now).join(", ")
                );
            }
        }
        write_file(&recorded, config.to_toml().as_bytes())?;
        let devices: Vec<Device> = args.devices.iter().map(|d| d.device()).collect();
        let device = match devices.first() {
            Some(d) => d.clone(),
            None => Backend::from_env()?.device(),
        };
        device.seed(config.seed);
        let autodiff = device.clone().autodiff();
        Ok(Self {
            config,
            run,
            device,
            autodiff,
            devices,
        })
    }

    /// The trainer of a stage with loop settings `config`, on the autodiff device.
    pub fn trainer(&self, config: &TrainConfig, args: &StageArgs) -> Trainer {
        Trainer {
            config: config.clone(),
            seed: self.config.seed,
            resume: args.resume,
            stop_after: args.stop_after,
            progress: true,
            device: self.autodiff.clone(),
            devices: self.devices.clone(),
        }
    }

    /// Trains `model` in the run under `name`, after printing `intro` with its parameter
    /// count; `None` when the run stopped before its configured steps (`--stop-after`).
    pub fn train<O: Objective + Sync>(
        &self,
        trainer: &Trainer,
        objective: &O,
        model: O::Model,
        name: &str,
        intro: &str,
    ) -> Result<Option<O::Model>> {
        println!("{name}: {} parameters, {intro}", model.num_params());
        let out = trainer.run(objective, model, &self.run, name)?;
        if out.steps < trainer.config.steps {
            println!(
                "{name}: stopped after {} steps; continue with --resume",
                out.steps
            );
            return Ok(None);
        }
        Ok(Some(out.model))
    }

    /// Loads `split` of the configured dataset.
    pub fn split(&self, split: &str) -> Result<Arc<MotionDataset>> {
        let mut reader = self.config.reader.clone();
        reader.progress = true;
        let root = &self.config.data.root;
        let data = MotionDataset::load(root, split, &reader)
            .with_context(|| format!("loading split {split:?} of {}", root.display()))?;
        if data.segments.is_empty() {
            anyhow::bail!(
                "{}: split {split:?} has no usable segment ({} skipped)",
                root.display(),
                data.skips.len()
            );
        }
        Ok(Arc::new(data))
    }

    /// The fixed validation batches of a conditioned stage: the first `train.val_batches`
    /// batches of `train.batch_size` Average-protocol cases of `val`, padded by `batcher`.
    pub fn validation_cases(
        &self,
        val: Arc<MotionDataset>,
        keyposes: Arc<KeyposeTable>,
        batcher: &ConditionBatcher,
        train: &TrainConfig,
    ) -> Result<Vec<ConditionBatch>> {
        let c = &self.config;
        let cases = ConditionDataset::eval(
            val,
            keyposes,
            c.conditions.clone(),
            data::Protocol::Average,
            c.seed,
        )?;
        let bs = train.batch_size;
        Ok(cases.case_batches(batcher, train.val_batches * bs, bs, &self.device)?)
    }
}
