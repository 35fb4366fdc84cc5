//! Loading the released evaluator, `text_mot_match/model/finest.tar` (a `torch.save` of
//! `{"movement_encoder", "motion_encoder", "text_encoder"}` state dicts, Adam states, epoch,
//! iteration). Linear weights are transposed; the official key layout is mapped onto
//! [`T2mEvaluator`]'s fields (`main.0` → `conv1`, `gru.weight_ih_l0` → `gru.l0.weight_ih`,
//! `output_net.3` → `output_net.linear_out`, …). Every tensor of the three networks must be
//! present with its official shape.

use std::path::Path;

use burn::prelude::*;
use burn::store::{ModuleSnapshot, PytorchStore};

use super::{T2mEvaluator, T2mShape};
use crate::error::{ModelError, Result};

/// `(PyTorch key pattern, our key)` pairs, applied in order.
const KEY_MAP: [(&str, &str); 7] = [
    (r"^main\.0\.", "conv1."),
    (r"^main\.3\.", "conv2."),
    (r"^output_net\.0\.", "output_net.linear_in."),
    (r"^output_net\.1\.", "output_net.norm."),
    (r"^output_net\.3\.", "output_net.linear_out."),
    (
        r"^gru\.(weight|bias)_(ih|hh)_l0_reverse$",
        "gru.l0_reverse.${1}_$2",
    ),
    (r"^gru\.(weight|bias)_(ih|hh)_l0$", "gru.l0.${1}_$2"),
];

/// Loads the state dict under `key` of the checkpoint `path` into `module`.
fn load_part<M: ModuleSnapshot>(module: &mut M, path: &Path, key: &str) -> Result<()> {
    let mut store = PytorchStore::from_file(path)
        .with_top_level_key(key)
        .map_indices_contiguous(false)
        .allow_partial(true);
    for (pattern, replacement) in KEY_MAP {
        store = store.with_key_remapping(pattern, replacement);
    }
    let applied = module
        .load_from(&mut store)
        .map_err(|e| ModelError::Weights(format!("{}: `{key}`: {e}", path.display())))?;
    // the dropout has no tensors; everything else must come from the file
    if !applied.missing.is_empty() || !applied.errors.is_empty() {
        return Err(ModelError::Weights(format!(
            "{}: `{key}`: missing {:?}, errors {:?} (unused keys in the file: {:?})",
            path.display(),
            applied.missing,
            applied.errors,
            applied.unused
        )));
    }
    Ok(())
}

impl T2mEvaluator {
    /// The released evaluator from `finest.tar` at `path`, on `device`.
    pub fn load_official(path: &Path, device: &Device) -> Result<Self> {
        if !path.is_file() {
            return Err(ModelError::Weights(format!(
                "{}: no such file (the T2M evaluator checkpoint, text_mot_match/model/finest.tar)",
                path.display()
            )));
        }
        let mut evaluator = Self::init(T2mShape::official(), device);
        load_part(&mut evaluator.movement, path, "movement_encoder")?;
        load_part(&mut evaluator.motion, path, "motion_encoder")?;
        load_part(&mut evaluator.text, path, "text_encoder")?;
        Ok(evaluator)
    }
}
