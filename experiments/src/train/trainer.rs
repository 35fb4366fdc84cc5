//! The training loop shared by every stage: AdamW with PyTorch's settings, linear warm-up then
//! cosine decay, global-norm gradient clipping, a progress bar, metrics CSVs and a loss plot,
//! periodic validation, atomic checkpoints (model, optimiser, step), exact resume and a
//! NaN/inf guard.
//!
//! Exactness: before step `s` the device generator is re-seeded from `(seed, s)` and every
//! host-side draw of an objective uses [`step_rng`]`(seed, s)` or a per-sample generator of
//! `(seed, s, sample)` ([`crate::train::parallel::sample_normals`]), so a run resumed from the
//! checkpoint of step `n` repeats the losses of an uninterrupted run bit for bit.

use std::time::Instant;

use anyhow::{Context, Result, bail};
use burn::module::{ModuleMapper, Param};
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use indicatif::{ProgressBar, ProgressStyle};

use crate::shared::artifacts::write_file;
use crate::shared::config::TrainConfig;
use crate::shared::faults::{NanAt, fault, nan_at};
use crate::train::checkpoint::{CheckpointState, Materialise, sequential_ids};
use crate::train::clip::clip_global_norm;
use crate::train::objective::{ONE_DEVICE, Objective};
use crate::train::parallel::step_gradients;
use crate::train::rng::device_seed;
use crate::train::run_dir::RunDir;
use crate::train::schedule::learning_rate;
use crate::train::table::Table;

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
        if self.shard_count() > 1 && !O::SPLITS {
            bail!("{title}: shards or --devices: {ONE_DEVICE}");
        }
        let (mut model, optim, start) = self.start(model, run)?;
        let (header, val_header) = headers(objective);
        let mut progress = Progress {
            optim,
            tables: Tables {
                metrics: Table::read_until(&run.path.join("metrics.csv"), header, start)?,
                validation: Table::read_until(&run.path.join("validation.csv"), val_header, start)?,
            },
            last_saved: start,
        };
        let end = self
            .stop_after
            .map_or(self.config.steps, |s| s.min(self.config.steps));
        let report = Report {
            run,
            title,
            bar: self.progress_bar(title, start),
        };
        let timer = Instant::now();
        for step in start..end {
            let (loss, lr);
            (model, loss, lr) = self.step(objective, model, step, &mut progress, &report)?;
            let done = step + 1;
            let rate = (done - start) as f64 * objective.samples_per_step() as f64
                / timer.elapsed().as_secs_f64().max(1e-9);
            report
                .bar
                .set_message(format!("loss {loss:.4} lr {lr:.2e} {rate:.0} samples/s"));
            report.bar.inc(1);
            if done % self.config.val_every == 0 || done == self.config.steps {
                validate(
                    objective,
                    &model,
                    done,
                    &mut progress.tables.validation,
                    run,
                )?;
            }
            if done % self.config.checkpoint_every == 0 || done == end {
                self.save(&model, done, &progress, &report)?;
                progress.last_saved = done;
            }
        }
        report.bar.finish_and_clear();
        match end == self.config.steps {
            true => run.log(&format!("finished: {} steps", self.config.steps))?,
            false => run.log(&format!("stopped after step {end} (resume with --resume)"))?,
        }
        Ok(TrainOutcome {
            model,
            steps: end,
            metrics: progress.tables.metrics,
            validation: progress.tables.validation,
        })
    }

    /// The model, optimiser and steps done where `run` starts: `model` with sequential ids and
    /// its parameters drawn, or the run's checkpoint under [`Self::resume`]; logs which.
    fn start<M: Module>(&self, model: M, run: &RunDir) -> Result<(M, ModuleOptimizer, usize)> {
        let model = sequential_ids(model);
        model.visit(&mut Materialise);
        let optim = self.optimizer();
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
            run.log(&format!("resumed at step {}", state.step))?;
            return Ok((m, o, state.step));
        }
        let on = match (self.shard_count(), self.devices.len()) {
            (1, _) => String::new(),
            (n, 0 | 1) => format!(" in {n} shards"),
            (n, d) => format!(" in {n} shards on {d} devices"),
        };
        run.log(&format!("started: {} steps{on}", self.config.steps))?;
        Ok((model, optim, 0))
    }

    /// The progress bar of a run at step `start` (hidden unless [`Self::progress`]).
    fn progress_bar(&self, title: &str, start: usize) -> ProgressBar {
        let bar = match self.progress {
            true => ProgressBar::new(self.config.steps as u64),
            false => ProgressBar::hidden(),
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
        bar
    }

    /// Step `step`: seeds the device generators, computes the gradients, clips them, stops on a
    /// non-finite loss or norm (the last good checkpoint kept) and steps the optimiser; the
    /// metrics row goes to `progress`. Returns the model, the loss and the learning rate.
    fn step<O: Objective + Sync>(
        &self,
        objective: &O,
        mut model: O::Model,
        step: usize,
        progress: &mut Progress,
        report: &Report,
    ) -> Result<(O::Model, f64, f64)> {
        let title = report.title;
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
        let norm = clip_global_norm(&model, &mut grads, self.config.clip_norm);
        if !loss.is_finite() || !norm.is_finite() {
            let msg = format!(
                "{title}: the loss is {loss} (gradient norm {norm}) at step {}; stopped. \
                 The last good checkpoint (step {}) is kept in {}",
                step + 1,
                progress.last_saved,
                report.run.checkpoint().display()
            );
            report.run.log(&msg)?;
            report.bar.abandon();
            bail!(msg);
        }
        let lr = learning_rate(&self.config, step);
        let model = progress.optim.step(lr, model, grads);
        let mut row = vec![(step + 1) as f64, lr, loss];
        row.extend(terms);
        row.push(norm);
        progress.tables.metrics.rows.push(row);
        Ok((model, loss, lr))
    }

    /// Writes the tables, the checkpoint of `step` and the loss plot.
    fn save<M: Module + Clone>(
        &self,
        model: &M,
        step: usize,
        progress: &Progress,
        report: &Report,
    ) -> Result<()> {
        let Tables {
            metrics,
            validation,
        } = &progress.tables;
        let (run, title) = (report.run, report.title);
        // the tables first: a process killed before the checkpoint lands leaves rows past the
        // last checkpoint, which resuming drops; the other order would lose rows
        write_file(&run.path.join("metrics.csv"), metrics.to_csv().as_bytes())?;
        write_file(
            &run.path.join("validation.csv"),
            validation.to_csv().as_bytes(),
        )?;
        run.save_checkpoint(
            model,
            &progress.optim,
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

/// A run's metrics and validation tables.
struct Tables {
    metrics: Table,
    validation: Table,
}

/// What a run carries from step to step: the optimiser, the tables and the last checkpoint's
/// step.
struct Progress {
    optim: ModuleOptimizer,
    tables: Tables,
    last_saved: usize,
}

/// Where a run reports: its folder (log and checkpoints), its title and its progress bar.
struct Report<'a> {
    run: &'a RunDir,
    title: &'a str,
    bar: ProgressBar,
}

/// The column names of a run's metrics and validation tables for `objective`.
fn headers<O: Objective>(objective: &O) -> (Vec<String>, Vec<String>) {
    let mut header: Vec<String> = vec!["step".into(), "lr".into(), "loss".into()];
    header.extend(objective.term_names().iter().map(|s| s.to_string()));
    header.push("grad_norm".into());
    let mut val_header: Vec<String> = vec!["step".into()];
    val_header.extend(objective.validation_names().iter().map(|s| s.to_string()));
    (header, val_header)
}

/// Validates `model` after `done` steps: a row of `validation` and a line of the run's log.
fn validate<O: Objective>(
    objective: &O,
    model: &O::Model,
    done: usize,
    validation: &mut Table,
    run: &RunDir,
) -> Result<()> {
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
    Ok(())
}
