//! The official `.ckpt`: a `torch.save` zip whose `state_dict` entry holds the tensors
//! (`dict(state_dict=…)` as MotionLCM's training scripts write it, or Lightning's checkpoint with
//! further top-level entries, which are skipped). Read with burn-store's PyTorch reader.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use burn::store::pytorch_reader::{DType, PytorchReader};

use crate::error::{ModelError, Result};

/// One tensor of the checkpoint, as `f32`.
#[derive(Debug, Clone, PartialEq)]
pub struct OfficialTensor {
    /// Its shape.
    pub shape: Vec<usize>,
    /// Row-major values.
    pub values: Vec<f32>,
}

/// Every tensor of a checkpoint's `state_dict`, by key.
#[derive(Debug, Clone)]
pub struct Checkpoint {
    /// The file.
    pub path: PathBuf,
    /// Tensors by official key.
    pub tensors: BTreeMap<String, OfficialTensor>,
}

/// Little-endian `bytes` of `dtype` as `f32`; `None` for a dtype that is not floating point.
fn floats(bytes: &[u8], dtype: DType) -> Option<Vec<f32>> {
    let v = match dtype {
        DType::F32 => bytes
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect(),
        DType::F64 => bytes
            .chunks_exact(8)
            .map(|b| f64::from_le_bytes(b.try_into().expect("8 bytes")) as f32)
            .collect(),
        _ => return None,
    };
    Some(v)
}

impl Checkpoint {
    /// The `state_dict` of the checkpoint at `path`. A file that is missing, truncated or not
    /// a PyTorch checkpoint, one without a `state_dict`, and a tensor that is not `f32`/`f64`
    /// or cannot be read are errors naming the file (and the key).
    pub fn read(path: &Path) -> Result<Self> {
        let bad = |what: String| ModelError::Weights(format!("{}: {what}", path.display()));
        if !path.is_file() {
            return Err(bad("no such file (an official .ckpt)".into()));
        }
        let reader = PytorchReader::with_top_level_key(path, "state_dict").map_err(|e| {
            bad(format!(
                "not a readable PyTorch checkpoint with a `state_dict` entry ({e})"
            ))
        })?;
        let mut tensors = BTreeMap::new();
        for (key, t) in reader.tensors() {
            let bytes = t
                .read()
                .map_err(|e| bad(format!("`{key}`: cannot read its data ({e}): truncated?")))?;
            let values = floats(&bytes, t.dtype()).ok_or_else(|| {
                bad(format!(
                    "`{key}` is {:?}; expected float32 weights",
                    t.dtype()
                ))
            })?;
            let shape = t.shape().to_vec();
            if values.len() != shape.iter().product::<usize>() {
                return Err(bad(format!(
                    "`{key}`: {} values for shape {shape:?}",
                    values.len()
                )));
            }
            tensors.insert(key.clone(), OfficialTensor { shape, values });
        }
        if tensors.is_empty() {
            return Err(bad("its `state_dict` holds no tensors".into()));
        }
        Ok(Self {
            path: path.to_path_buf(),
            tensors,
        })
    }

    /// This checkpoint with the tensors of `other` that it lacks (the release's
    /// `--pretrained` file fills what the main one does not hold); returns the keys taken.
    pub fn fill_from(&mut self, other: Checkpoint) -> Vec<String> {
        let mut taken = Vec::new();
        for (key, t) in other.tensors {
            if let std::collections::btree_map::Entry::Vacant(e) = self.tensors.entry(key) {
                taken.push(e.key().clone());
                e.insert(t);
            }
        }
        taken
    }

    /// Whether any key starts with `prefix`.
    pub fn has_prefix(&self, prefix: &str) -> bool {
        self.tensors.keys().any(|k| k.starts_with(prefix))
    }
}
