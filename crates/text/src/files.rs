//! Model folders: where the default encoder lives, and loading a folder's `config.json`,
//! `tokenizer.json` and `.safetensors` weights with errors that name the file.

use std::path::{Path, PathBuf};

use candle_core::{DType, Device, Tensor};
use candle_nn::VarBuilder;
use serde::de::DeserializeOwned;
use tokenizers::Tokenizer;

use crate::error::{FETCH_HINT, Result, TextError};

/// Folder name of the default encoder (sentence-transformers/all-MiniLM-L6-v2) under `models/`.
pub const DEFAULT_MODEL: &str = "all-MiniLM-L6-v2";

/// The default encoder's folder: `$S2A_TEXT_MODEL` when set, else `models/all-MiniLM-L6-v2`
/// in the current directory when it exists, else the one in this source checkout.
pub fn default_model_dir() -> PathBuf {
    if let Some(p) = std::env::var_os("S2A_TEXT_MODEL").filter(|p| !p.is_empty()) {
        return PathBuf::from(p);
    }
    let local = Path::new("models").join(DEFAULT_MODEL);
    if local.is_dir() {
        return local;
    }
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../models")
        .join(DEFAULT_MODEL)
}

/// A model folder.
#[derive(Debug, Clone)]
pub struct ModelDir {
    /// The folder.
    pub path: PathBuf,
}

impl ModelDir {
    /// The folder at `path`; an error when it does not exist (saying how to get the default).
    pub fn open(path: &Path) -> Result<Self> {
        if !path.is_dir() {
            return Err(TextError::Missing {
                path: path.to_path_buf(),
                hint: FETCH_HINT.into(),
            });
        }
        Ok(Self {
            path: path.to_path_buf(),
        })
    }

    /// `folder/name`, which must exist.
    pub fn file(&self, name: &str) -> Result<PathBuf> {
        let p = self.path.join(name);
        if p.is_file() {
            Ok(p)
        } else {
            Err(TextError::Missing {
                path: p,
                hint: format!(
                    "a model folder holds config.json, model.safetensors and tokenizer.json; for the default encoder, {FETCH_HINT}"
                ),
            })
        }
    }

    /// Parses the JSON file `name`.
    pub fn json<T: DeserializeOwned>(&self, name: &str) -> Result<T> {
        let path = self.file(name)?;
        let text = std::fs::read_to_string(&path).map_err(|source| TextError::Io {
            path: path.clone(),
            source,
        })?;
        serde_json::from_str(&text).map_err(|e| TextError::Config {
            path,
            message: e.to_string(),
        })
    }

    /// Loads `tokenizer.json`, with any padding or truncation it configures turned off (the
    /// encoders pad batches and truncate to their context length themselves).
    pub fn tokenizer(&self) -> Result<(Tokenizer, PathBuf)> {
        let path = self.file("tokenizer.json")?;
        let err = |e: tokenizers::Error| TextError::Tokenizer {
            path: path.clone(),
            message: e.to_string(),
        };
        let mut tok = Tokenizer::from_file(&path).map_err(err)?;
        tok.with_padding(None);
        tok.with_truncation(None).map_err(err)?;
        Ok((tok, path))
    }

    /// Reads the safetensors file `name` (F32, CPU); corrupt or truncated files fail here.
    pub fn weights(&self, name: &str) -> Result<(VarBuilder<'static>, PathBuf)> {
        let path = self.file(name)?;
        let bytes = std::fs::read(&path).map_err(|source| TextError::Io {
            path: path.clone(),
            source,
        })?;
        let vb = VarBuilder::from_buffered_safetensors(bytes, DType::F32, &Device::Cpu)
            .map_err(|e| weights_error(&path, e))?;
        Ok((vb, path))
    }
}

/// A candle error while reading or binding the weights in `path`.
pub(crate) fn weights_error(path: &Path, e: candle_core::Error) -> TextError {
    TextError::Weights {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// Token ids of a batch, padded with `pad` to the longest, and the attention mask (1 on
/// real tokens): `[B, L]` u32 tensors.
pub(crate) struct TokenBatch {
    pub ids: Tensor,
    pub mask: Tensor,
}

/// Tokenises `texts` (special tokens added), truncating to `max_len` tokens.
pub(crate) fn tokenize(
    tokenizer: &Tokenizer,
    path: &Path,
    texts: &[&str],
    max_len: usize,
    pad: u32,
) -> Result<TokenBatch> {
    let err = |message: String| TextError::Tokenizer {
        path: path.to_path_buf(),
        message,
    };
    let ids: Vec<Vec<u32>> = texts
        .iter()
        .map(|t| {
            tokenizer
                .encode(*t, true)
                .map(|e| e.get_ids().iter().copied().take(max_len).collect())
                .map_err(|e| err(format!("{t:?}: {e}")))
        })
        .collect::<Result<_>>()?;
    let l = ids.iter().map(Vec::len).max().unwrap_or(0).max(1);
    let mut flat = Vec::with_capacity(ids.len() * l);
    let mut mask = Vec::with_capacity(ids.len() * l);
    for row in &ids {
        flat.extend(row.iter().copied().chain(std::iter::repeat(pad)).take(l));
        mask.extend((0..l).map(|i| (i < row.len()) as u32));
    }
    let b = ids.len();
    let t = |v: Vec<u32>| Tensor::from_vec(v, (b, l), &Device::Cpu).map_err(|e| err(e.to_string()));
    Ok(TokenBatch {
        ids: t(flat)?,
        mask: t(mask)?,
    })
}

/// The token ids `tokenizer` gives `text` (special tokens added).
pub fn token_ids(tokenizer: &Tokenizer, path: &Path, text: &str) -> Result<Vec<u32>> {
    tokenizer
        .encode(text, true)
        .map(|e| e.get_ids().to_vec())
        .map_err(|e| TextError::Tokenizer {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
}
