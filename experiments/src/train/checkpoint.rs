//! Checkpoints of a run: the resumable state, deterministic parameter ids and optimiser bytes,
//! and the atomic save and fallback load of `RUN/checkpoint/`.

use std::path::Path;

use anyhow::{Context, Result};
use burn::module::{ModuleMapper, ModuleVisitor, Param, ParamId, ParameterValue};
use burn::optim::ModuleOptimizer;
use burn::prelude::*;
use serde::{Deserialize, Serialize};

use crate::shared::artifacts::load_weights;
use crate::shared::faults::fault;
use crate::train::run_dir::RunDir;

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
pub(super) fn sequential_ids<M: Module>(module: M) -> M {
    module.map(&mut SequentialIds(0))
}

/// Initialises every lazily initialised parameter (Burn draws a parameter's initial values
/// when it is first read), so that the draws happen at the start of training, not in whichever
/// step or `--devices` fork reads the parameter first.
pub(super) struct Materialise;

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

impl RunDir {
    /// Recovers from a crash between the two renames of [`Self::save_checkpoint`].
    pub(super) fn settle(&self) -> Result<()> {
        let (ckpt, old) = (self.checkpoint(), self.previous_checkpoint());
        if !ckpt.exists() && old.exists() {
            std::fs::rename(&old, &ckpt)
                .with_context(|| format!("{}: cannot restore", old.display()))?;
        }
        Ok(())
    }

    pub(super) fn save_checkpoint<M: Module + Clone>(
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
    pub(super) fn has_checkpoint(&self) -> bool {
        self.checkpoint().exists() || self.previous_checkpoint().exists()
    }

    /// Loads the last checkpoint, or the previous one where the last cannot be read (its
    /// failure logged); fails naming the files when neither can. `fresh` gives a new
    /// optimiser for each attempt.
    pub(super) fn load_latest<M: Module>(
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
    pub(super) fn load_checkpoint<M: Module>(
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
