//! The training loop shared by every stage: AdamW with PyTorch's settings, linear warm-up then
//! cosine decay, global-norm gradient clipping, a progress bar, metrics CSVs and a loss plot,
//! periodic validation, atomic checkpoints (model, optimiser, step), exact resume and a
//! NaN/inf guard.
//!
//! Exactness: before step `s` the device generator is re-seeded from `(seed, s)` and every
//! host-side draw of an objective uses [`step_rng`]`(seed, s)` or a per-sample generator of
//! `(seed, s, sample)` ([`crate::parallel::sample_normals`]), so a run resumed from the
//! checkpoint of step `n` repeats the losses of an uninterrupted run bit for bit.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use burn::module::{ModuleMapper, ModuleVisitor, Param, ParamId, ParameterValue};
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use indicatif::{ProgressBar, ProgressStyle};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::artifacts::{load_weights, write_file};
use crate::config::{LrDecay, TrainConfig};
use crate::faults::{NanAt, fault, nan_at};
use crate::parallel::{Shard, step_gradients};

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
const ONE_DEVICE: &str = "this stage trains its batches whole (its loss is contrastive over \
     the batch or normalised over it, which a split by rows would change); shards and --devices \
     apply to train-vae, train-mld and train-control";

/// The host generator of step `step`.
pub fn step_rng(seed: u64, step: usize) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(step as u64 + 1);
    rng
}

/// The host draws of diffusion training step `step` for `b` samples, from
/// [`step_rng`]`(seed, step)`: a timestep in `0..timesteps` per sample, then a text-dropout coin
/// of probability `dropout` per sample.
pub fn diffusion_draws(
    seed: u64,
    step: usize,
    b: usize,
    timesteps: usize,
    dropout: f64,
) -> (Vec<usize>, Vec<bool>) {
    let mut rng = step_rng(seed, step);
    let t = (0..b).map(|_| rng.random_range(0..timesteps)).collect();
    let dropped = (0..b).map(|_| rng.random_bool(dropout)).collect();
    (t, dropped)
}

/// Seed of the device generator before step `step`.
pub(crate) fn device_seed(seed: u64, step: usize) -> u64 {
    seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (step as u64).wrapping_add(0x5DEE_CE66)
}

/// The learning rate of step `step` (0-based): linear warm-up to `lr` over `warmup_steps`,
/// then half-cosine decay to 0 at `steps` (diffusers' `cosine` schedule) or `lr` throughout
/// ([`LrDecay`]).
pub fn learning_rate(config: &TrainConfig, step: usize) -> f64 {
    let (w, n) = (config.warmup_steps, config.steps);
    if step < w {
        return config.lr * (step + 1) as f64 / w as f64;
    }
    if config.decay == LrDecay::Constant {
        return config.lr;
    }
    let progress = (step - w) as f64 / (n.saturating_sub(w)).max(1) as f64;
    config.lr * 0.5 * (1.0 + (std::f64::consts::PI * progress.min(1.0)).cos())
}

/// Sums the squared gradients on the device (one read-back per step, not one per tensor).
struct SquaredNorm<'a> {
    grads: &'a GradientsParams,
    total: Option<Tensor<1>>,
}

impl ModuleVisitor for SquaredNorm<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(g) = self.grads.get::<D>(param.id) {
            let sq = g.powi_scalar(2).sum();
            self.total = Some(match self.total.take() {
                Some(t) => t + sq,
                None => sq,
            });
        }
    }
}

struct Scale<'a> {
    grads: &'a mut GradientsParams,
    factor: f64,
}

impl ModuleVisitor for Scale<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(g) = self.grads.remove::<D>(param.id) {
            self.grads.register(param.id, g.mul_scalar(self.factor));
        }
    }
}

/// Global L2 norm of `grads` over `module`'s parameters; when above `max_norm` (> 0) every
/// gradient is scaled by `max_norm / (norm + 1e-6)`, as `torch.nn.utils.clip_grad_norm_`.
/// Returns the norm before clipping.
pub fn clip_global_norm<M: Module>(module: &M, grads: &mut GradientsParams, max_norm: f64) -> f64 {
    let mut sq = SquaredNorm { grads, total: None };
    module.visit(&mut sq);
    let norm = sq
        .total
        .map_or(0.0, |t| (t.into_scalar::<f32>() as f64).sqrt());
    if max_norm > 0.0 && norm > max_norm {
        let mut scale = Scale {
            grads,
            factor: max_norm / (norm + 1e-6),
        };
        module.visit(&mut scale);
    }
    norm
}

/// The resumable state beside the weights (`checkpoint/state.json`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct CheckpointState {
    /// Steps completed.
    pub step: usize,
    /// The run seed.
    pub seed: u64,
}

impl CheckpointState {
    /// Reads `path`; a missing, unreadable or malformed file is an error naming it.
    pub fn read(path: &Path) -> Result<Self> {
        let bytes =
            std::fs::read(path).with_context(|| format!("{}: cannot read", path.display()))?;
        serde_json::from_slice(&bytes)
            .with_context(|| format!("{}: not a checkpoint state", path.display()))
    }
}

/// Sets the first float parameter it meets to NaN (`S2A_NAN_AT=weights:STEP`).
struct Poison(bool);

impl ModuleMapper for Poison {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        if std::mem::replace(&mut self.0, true) {
            return param;
        }
        param.map(|t| t.mul_scalar(f32::NAN).detach().require_grad())
    }
}

/// Numbers the parameters of a module 0, 1, 2, … in traversal order.
struct SequentialIds(u64);

impl SequentialIds {
    /// `param` with the next number as its id.
    fn renumber<T: ParameterValue>(&mut self, mut param: Param<T>) -> Param<T> {
        param.id = ParamId::from(self.0);
        self.0 += 1;
        param
    }
}

impl ModuleMapper for SequentialIds {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        self.renumber(param)
    }

    fn map_int<const D: usize>(&mut self, param: Param<Tensor<D, Int>>) -> Param<Tensor<D, Int>> {
        self.renumber(param)
    }

    fn map_bool<const D: usize>(
        &mut self,
        param: Param<Tensor<D, Bool>>,
    ) -> Param<Tensor<D, Bool>> {
        self.renumber(param)
    }
}

/// `module` with its parameters numbered in traversal order instead of Burn's random ids, so
/// that the same seed writes the same checkpoint bytes (the optimiser's record is keyed and
/// ordered by these ids).
fn sequential_ids<M: Module>(module: M) -> M {
    module.map(&mut SequentialIds(0))
}

/// Initialises every lazily initialised parameter (Burn draws a parameter's initial values
/// when it is first read), so that the draws happen at the start of training, not in whichever
/// step or `--devices` fork reads the parameter first.
struct Materialise;

impl ModuleVisitor for Materialise {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        drop(param.val());
    }
}

/// Writes the optimiser's state to `path` with its tensors in name order (Burn writes them in
/// the order of a randomly seeded hash map), so that the same state gives the same bytes.
fn save_optimizer(optim: &ModuleOptimizer, path: &Path) -> Result<()> {
    let reader = burn_pack::Reader::from_bytes(optim.into_bytes()?)?;
    let (scalars, metadata) = (reader.scalars().clone(), reader.metadata().clone());
    let mut tensors = reader.into_tensors()?;
    tensors.sort_by(|a, b| a.name.cmp(&b.name));
    let mut writer = burn_pack::Writer::new(tensors);
    for (key, value) in &scalars {
        writer = writer.with_scalar(key, *value);
    }
    for (key, value) in &metadata {
        writer = writer.with_metadata(key, value);
    }
    Ok(writer.write_to_file(path)?)
}

/// The lock file of a run directory.
pub const LOCK: &str = "lock";

/// Exclusive use of a run directory by one process: an OS lock on `RUN/lock`, which holds the
/// holder's pid. The kernel releases the lock when the process ends, however it ends, so a lock
/// left by a killed process is free again and the file is simply taken over.
#[derive(Debug)]
pub struct RunLock {
    _file: std::fs::File,
}

impl RunLock {
    /// Takes the lock of `dir`, or fails naming the process that holds it.
    pub fn acquire(dir: &Path) -> Result<Self> {
        use std::io::Write;
        let path = dir.join(LOCK);
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .with_context(|| format!("{}: cannot open the run lock", path.display()))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                let holder = std::fs::read_to_string(&path).unwrap_or_default();
                anyhow::bail!(
                    "{}: the run directory is in use by process {} (lock {}); wait for it to \
                     finish or choose another --run",
                    dir.display(),
                    holder.trim(),
                    path.display()
                );
            }
            // a filesystem without locks (some network mounts) runs unguarded, with a warning
            Err(std::fs::TryLockError::Error(e)) if e.kind() == std::io::ErrorKind::Unsupported => {
                eprintln!(
                    "warning: {}: this filesystem cannot lock ({e}); nothing stops a second \
                     process on this run directory",
                    path.display()
                );
            }
            Err(std::fs::TryLockError::Error(e)) => {
                return Err(e).with_context(|| format!("{}: cannot lock", path.display()));
            }
        }
        file.set_len(0)
            .and_then(|()| writeln!(file, "{}", std::process::id()))
            .with_context(|| format!("{}: cannot write the holder's pid", path.display()))?;
        Ok(Self { _file: file })
    }
}

/// A run directory: `config.toml`, `train.log`, `metrics.csv`, `validation.csv`, `loss.png`
/// and `checkpoint/` (`model.bpk`, `optim.bpk`, `state.json`), locked against other processes
/// while any copy of this value lives.
#[derive(Debug, Clone)]
pub struct RunDir {
    /// The directory.
    pub path: PathBuf,
    _lock: std::sync::Arc<RunLock>,
}

impl RunDir {
    /// Creates `path` if needed and takes its [`RunLock`].
    pub fn create(path: &Path) -> Result<Self> {
        std::fs::create_dir_all(path)
            .with_context(|| format!("{}: cannot create the run directory", path.display()))?;
        Ok(Self {
            path: path.to_path_buf(),
            _lock: std::sync::Arc::new(RunLock::acquire(path)?),
        })
    }

    /// The checkpoint folder.
    pub fn checkpoint(&self) -> PathBuf {
        self.path.join("checkpoint")
    }

    /// The checkpoint before the last one, kept so that a torn or corrupt last checkpoint
    /// costs one interval and not the run.
    pub fn previous_checkpoint(&self) -> PathBuf {
        self.path.join("checkpoint.old")
    }

    /// The checkpointed model weights.
    pub fn model_file(&self) -> PathBuf {
        crate::artifacts::model_file(&self.path)
    }

    /// Appends a line to `train.log`.
    pub fn log(&self, line: &str) -> Result<()> {
        use std::io::Write;
        let path = self.path.join("train.log");
        let mut f = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .with_context(|| format!("{}: cannot open", path.display()))?;
        writeln!(f, "{line}").with_context(|| format!("{}: cannot write", path.display()))
    }

    /// Recovers from a crash between the two renames of [`Self::save_checkpoint`].
    fn settle(&self) -> Result<()> {
        let (ckpt, old) = (self.checkpoint(), self.previous_checkpoint());
        if !ckpt.exists() && old.exists() {
            std::fs::rename(&old, &ckpt)
                .with_context(|| format!("{}: cannot restore", old.display()))?;
        }
        Ok(())
    }

    fn save_checkpoint<M: Module + Clone>(
        &self,
        model: &M,
        optim: &ModuleOptimizer,
        state: &CheckpointState,
    ) -> Result<()> {
        let tmp = self.path.join("checkpoint.tmp");
        let written = self.write_checkpoint(&tmp, model, optim, state);
        if written.is_err() {
            // a full disk or a failed write leaves no partial checkpoint behind
            let _ = std::fs::remove_dir_all(&tmp);
        }
        written
    }

    /// [`Self::save_checkpoint`] through the temporary folder `tmp`.
    fn write_checkpoint<M: Module + Clone>(
        &self,
        tmp: &Path,
        model: &M,
        optim: &ModuleOptimizer,
        state: &CheckpointState,
    ) -> Result<()> {
        if tmp.exists() {
            std::fs::remove_dir_all(tmp)?;
        }
        std::fs::create_dir_all(tmp)
            .with_context(|| format!("{}: cannot create", tmp.display()))?;
        model
            .clone()
            .save_file(tmp.join("model.bpk"))
            .with_context(|| format!("{}: cannot save the model", tmp.display()))?;
        let optim_file = tmp.join("optim.bpk");
        fault("checkpoint-write")
            .map_err(anyhow::Error::from)
            .and_then(|()| save_optimizer(optim, &optim_file))
            .with_context(|| format!("{}: cannot save the optimiser", optim_file.display()))?;
        let state_file = tmp.join("state.json");
        std::fs::write(&state_file, serde_json::to_vec_pretty(state)?)
            .with_context(|| format!("{}: cannot write", state_file.display()))?;
        let (ckpt, old) = (self.checkpoint(), self.previous_checkpoint());
        if ckpt.exists() {
            if old.exists() {
                std::fs::remove_dir_all(&old)?;
            }
            std::fs::rename(&ckpt, &old)?;
        }
        fault("between-renames")
            .and_then(|()| std::fs::rename(tmp, &ckpt))
            .with_context(|| format!("{}: cannot move the checkpoint in place", ckpt.display()))?;
        Ok(())
    }

    /// Whether there is a checkpoint to resume from (the last or the previous one).
    fn has_checkpoint(&self) -> bool {
        self.checkpoint().exists() || self.previous_checkpoint().exists()
    }

    /// Loads the last checkpoint, or the previous one where the last cannot be read (its
    /// failure logged); fails naming the files when neither can. `fresh` gives a new
    /// optimiser for each attempt.
    fn load_latest<M: Module>(
        &self,
        model: M,
        fresh: impl Fn() -> ModuleOptimizer,
    ) -> Result<(M, ModuleOptimizer, CheckpointState)> {
        let last = self.load_checkpoint(&self.checkpoint(), model.clone(), fresh());
        let previous = self.previous_checkpoint();
        match last {
            Ok(loaded) => Ok(loaded),
            Err(e) if previous.join("state.json").exists() => {
                let note = format!("{e:#}; resuming from {} instead", previous.display());
                eprintln!("warning: {note}");
                self.log(&format!("warning: {note}"))?;
                self.load_checkpoint(&previous, model, fresh())
                    .with_context(|| format!("after: {e:#}"))
            }
            Err(e) => Err(e),
        }
    }

    /// Loads the checkpoint in `dir`: its state, model and optimiser.
    fn load_checkpoint<M: Module>(
        &self,
        dir: &Path,
        model: M,
        optim: ModuleOptimizer,
    ) -> Result<(M, ModuleOptimizer, CheckpointState)> {
        let state = CheckpointState::read(&dir.join("state.json"))?;
        let model = load_weights(model, &dir.join("model.bpk"), "model")?;
        let optim = optim.load(dir.join("optim.bpk")).with_context(|| {
            format!(
                "{}: cannot load the optimiser",
                dir.join("optim.bpk").display()
            )
        })?;
        Ok((model, optim, state))
    }
}

/// A table of numeric rows with a `step` first column, written as CSV.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// Column names.
    pub header: Vec<String>,
    /// Rows (first entry: step).
    pub rows: Vec<Vec<f64>>,
}

impl Table {
    fn new(header: Vec<String>) -> Self {
        Self {
            header,
            rows: Vec::new(),
        }
    }

    fn to_csv(&self) -> String {
        let mut s = self.header.join(",");
        s.push('\n');
        for r in &self.rows {
            let cells: Vec<String> = r.iter().map(|v| v.to_string()).collect();
            let _ = writeln!(s, "{}", cells.join(","));
        }
        s
    }

    /// Reads `path` keeping rows with step ≤ `max_step`; a missing file gives no rows.
    fn read_until(path: &Path, header: Vec<String>, max_step: usize) -> Result<Self> {
        let mut table = Self::new(header);
        if !path.exists() {
            return Ok(table);
        }
        let mut reader = csv::Reader::from_path(path)
            .with_context(|| format!("{}: cannot read", path.display()))?;
        for (i, rec) in reader.records().enumerate() {
            let rec = rec.with_context(|| format!("{}: row {}", path.display(), i + 2))?;
            let row = rec
                .iter()
                .map(|c| c.parse::<f64>())
                .collect::<std::result::Result<Vec<f64>, _>>()
                .with_context(|| format!("{}: row {} is not numeric", path.display(), i + 2))?;
            if row.first().is_some_and(|&s| s <= max_step as f64) {
                table.rows.push(row);
            }
        }
        Ok(table)
    }

    /// Column `name` as `(step, value)` points.
    pub fn series(&self, name: &str) -> Vec<(f64, f64)> {
        let Some(c) = self.header.iter().position(|h| h == name) else {
            return Vec::new();
        };
        self.rows.iter().map(|r| (r[0], r[c])).collect()
    }
}

/// How a [`Trainer`] runs.
#[derive(Debug, Clone)]
pub struct Trainer {
    /// Loop settings.
    pub config: TrainConfig,
    /// Run seed.
    pub seed: u64,
    /// Continue from the run's checkpoint when there is one.
    pub resume: bool,
    /// Stop (with a checkpoint) once this many steps are done, keeping the schedule of
    /// `config.steps`; `--resume` continues.
    pub stop_after: Option<usize>,
    /// Show a progress bar.
    pub progress: bool,
    /// The autodiff device the model lives on.
    pub device: Device,
    /// Plain devices of a data-parallel run, one batch shard each (the first is `device`'s);
    /// empty or one: `device` alone.
    pub devices: Vec<Device>,
}

/// The result of [`Trainer::run`].
#[derive(Debug)]
pub struct TrainOutcome<M> {
    /// The model after the last step.
    pub model: M,
    /// Steps completed.
    pub steps: usize,
    /// Training metrics of the whole run (resumed part included).
    pub metrics: Table,
    /// Validation metrics.
    pub validation: Table,
}

impl Trainer {
    fn optimizer(&self) -> ModuleOptimizer {
        let c = &self.config;
        model::optim::FusedAdamW {
            beta_1: c.beta1 as f32,
            beta_2: c.beta2 as f32,
            epsilon: c.eps as f32,
            weight_decay: c.weight_decay as f32,
        }
        .init()
    }

    /// The loss, logged terms and gradients of step `step`: on `device`, or split over
    /// `devices`; `nan` is the fault injection of the tests (`S2A_NAN_AT`).
    fn gradients<O: Objective + Sync>(
        &self,
        objective: &O,
        model: &O::Model,
        step: usize,
        nan: Option<NanAt>,
        title: &str,
    ) -> Result<(f64, Vec<f64>, GradientsParams)> {
        let count = self.shard_count();
        let model = &objective.step_model(model, step);
        if count > 1 {
            let seed_of = |k: usize| device_seed(self.seed, step).wrapping_add(k as u64);
            let plain = [self.device.clone().inner()];
            let devices = match self.devices.is_empty() {
                true => &plain[..],
                false => &self.devices[..],
            };
            let (loss, terms, grads) = step_gradients(
                objective,
                model,
                step,
                (count, devices),
                &self.device,
                seed_of,
            )
            .with_context(|| format!("{title}: step {} in {count} shards", step + 1))?;
            let loss = if nan == Some(NanAt::Loss) {
                f64::NAN
            } else {
                loss
            };
            return Ok((loss, terms, grads));
        }
        let mut out = objective.whole_loss(model, step, &self.device.clone().inner())?;
        if nan == Some(NanAt::Loss) {
            out.total = out.total.mul_scalar(f32::NAN);
        }
        Ok(out.backward(model))
    }

    /// Shards of every batch: the config's, or one per `--devices` entry if they are more.
    fn shard_count(&self) -> usize {
        self.config.shards.max(self.devices.len())
    }

    /// Trains `model` on `objective` in `run`, writing metrics, plots and checkpoints there.
    pub fn run<O: Objective + Sync>(
        &self,
        objective: &O,
        model: O::Model,
        run: &RunDir,
        title: &str,
    ) -> Result<TrainOutcome<O::Model>> {
        let c = &self.config;
        let mut header: Vec<String> = vec!["step".into(), "lr".into(), "loss".into()];
        header.extend(objective.term_names().iter().map(|s| s.to_string()));
        header.push("grad_norm".into());
        let mut val_header: Vec<String> = vec!["step".into()];
        val_header.extend(objective.validation_names().iter().map(|s| s.to_string()));
        let (metrics_path, val_path) = (
            run.path.join("metrics.csv"),
            run.path.join("validation.csv"),
        );

        if self.shard_count() > 1 && !O::SPLITS {
            bail!("{title}: shards or --devices: {ONE_DEVICE}");
        }
        let mut model = sequential_ids(model);
        model.visit(&mut Materialise);
        let mut optim = self.optimizer();
        let mut start = 0;
        run.settle()?;
        if !self.resume && run.checkpoint().exists() {
            bail!(
                "{}: the run already has a checkpoint; resume it or use another run directory",
                run.path.display()
            );
        }
        if self.resume && run.has_checkpoint() {
            let (m, o, state) = run.load_latest(model, || self.optimizer())?;
            if state.seed != self.seed {
                bail!(
                    "{}: checkpoint seed {} differs from the config's {}",
                    run.checkpoint().display(),
                    state.seed,
                    self.seed
                );
            }
            (model, optim, start) = (m, o, state.step);
            run.log(&format!("resumed at step {start}"))?;
        } else {
            let on = match (self.shard_count(), self.devices.len()) {
                (1, _) => String::new(),
                (n, 0 | 1) => format!(" in {n} shards"),
                (n, d) => format!(" in {n} shards on {d} devices"),
            };
            run.log(&format!("started: {} steps{on}", c.steps))?;
        }
        let mut metrics = Table::read_until(&metrics_path, header, start)?;
        let mut validation = Table::read_until(&val_path, val_header, start)?;
        let end = self.stop_after.map_or(c.steps, |s| s.min(c.steps));

        let bar = if self.progress {
            ProgressBar::new(c.steps as u64)
        } else {
            ProgressBar::hidden()
        };
        bar.set_style(
            ProgressStyle::with_template(
                "{prefix} [{bar:30}] {pos}/{len} {msg} ({per_sec}, eta {eta})",
            )
            .expect("valid template")
            .progress_chars("=> "),
        );
        bar.set_prefix(title.to_string());
        bar.set_position(start as u64);
        let timer = Instant::now();
        let mut last_saved = start;
        for step in start..end {
            self.device.seed(device_seed(self.seed, step));
            self.device
                .clone()
                .inner()
                .seed(device_seed(self.seed, step));
            let nan = nan_at(step + 1);
            if nan == Some(NanAt::Weights) {
                model = model.map(&mut Poison(false));
            }
            let (loss, terms, mut grads) = self.gradients(objective, &model, step, nan, title)?;
            let norm = clip_global_norm(&model, &mut grads, c.clip_norm);
            if !loss.is_finite() || !norm.is_finite() {
                let msg = format!(
                    "{title}: the loss is {loss} (gradient norm {norm}) at step {}; stopped. \
                     The last good checkpoint (step {last_saved}) is kept in {}",
                    step + 1,
                    run.checkpoint().display()
                );
                run.log(&msg)?;
                bar.abandon();
                bail!(msg);
            }
            let lr = learning_rate(c, step);
            model = optim.step(lr, model, grads);
            let mut row = vec![(step + 1) as f64, lr, loss];
            row.extend(terms);
            row.push(norm);
            metrics.rows.push(row);
            let done = step + 1;
            let rate = (done - start) as f64 * objective.samples_per_step() as f64
                / timer.elapsed().as_secs_f64().max(1e-9);
            bar.set_message(format!("loss {loss:.4} lr {lr:.2e} {rate:.0} samples/s"));
            bar.inc(1);
            if done % c.val_every == 0 || done == c.steps {
                fault("validation")?;
                let values = objective.validate(&model.valid(), done)?;
                run.log(&format!(
                    "step {done}: validation {}",
                    validation
                        .header
                        .iter()
                        .skip(1)
                        .zip(&values)
                        .map(|(n, v)| format!("{n} {v:.5}"))
                        .collect::<Vec<_>>()
                        .join(", ")
                ))?;
                let mut row = vec![done as f64];
                row.extend(values);
                validation.rows.push(row);
            }
            if done % c.checkpoint_every == 0 || done == end {
                self.save(run, &model, &optim, done, &metrics, &validation, title)?;
                last_saved = done;
            }
        }
        bar.finish_and_clear();
        if end == c.steps {
            run.log(&format!("finished: {} steps", c.steps))?;
        } else {
            run.log(&format!("stopped after step {end} (resume with --resume)"))?;
        }
        Ok(TrainOutcome {
            model,
            steps: end,
            metrics,
            validation,
        })
    }

    #[allow(clippy::too_many_arguments)]
    fn save<M: Module + Clone>(
        &self,
        run: &RunDir,
        model: &M,
        optim: &ModuleOptimizer,
        step: usize,
        metrics: &Table,
        validation: &Table,
        title: &str,
    ) -> Result<()> {
        // the tables first: a process killed before the checkpoint lands leaves rows past the
        // last checkpoint, which resuming drops; the other order would lose rows
        write_file(&run.path.join("metrics.csv"), metrics.to_csv().as_bytes())?;
        write_file(
            &run.path.join("validation.csv"),
            validation.to_csv().as_bytes(),
        )?;
        run.save_checkpoint(
            model,
            optim,
            &CheckpointState {
                step,
                seed: self.seed,
            },
        )?;
        let mut series = vec![render::Series {
            name: "train loss".into(),
            points: metrics.series("loss"),
        }];
        if let Some(name) = validation.header.get(1) {
            series.push(render::Series {
                name: format!("validation {name}"),
                points: validation.series(name),
            });
        }
        render::curves(
            &series,
            &format!("{title}: loss"),
            "step",
            &run.path.join("loss.png"),
        )?;
        run.log(&format!("checkpoint at step {step}"))
    }
}
