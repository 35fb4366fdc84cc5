//! Action-word embeddings for the denoiser: "a person [word]" and the empty prompt "" (the
//! classifier-free-guidance condition), looked up in the dataset's embedding cache and encoded
//! with the frozen text encoder when missing, or read from a file of precomputed embeddings
//! (`--text-embeddings FILE.npy`: `(N, D)` float32, row `i` the embedding of line `i` of
//! `FILE.txt` beside it, as `s2a embed --from FILE.txt --out FILE.npy` writes them), which
//! bypasses the encoder.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Context, Result, bail};
use burn::prelude::*;
use data::captions::simplified_text;
use text::EmbeddingCache;

/// Embeddings keyed by action word, plus the empty prompt.
#[derive(Debug, Clone, PartialEq)]
pub struct TextTable {
    /// Embedding width `D`.
    pub dim: usize,
    /// Encoder name.
    pub encoder: String,
    /// `word → embedding of "a person [word]"`.
    pub words: BTreeMap<String, Vec<f32>>,
    /// Embedding of "".
    pub empty: Vec<f32>,
}

impl TextTable {
    /// Embeddings of `words` with the encoder in `model_dir`, through the cache
    /// `<root>/embeddings/<encoder>` (what `s2a embed --dataset` fills; created or extended
    /// as needed).
    pub fn load(model_dir: &Path, root: &Path, words: &[String]) -> Result<Self> {
        let encoder = text::load_encoder(model_dir)
            .with_context(|| format!("loading the text encoder from {}", model_dir.display()))?;
        let dir = data_prep::embed::cache_dir(root, encoder.as_ref());
        let mut cache = EmbeddingCache::open(&dir, encoder.as_ref())?;
        let texts: Vec<String> = words.iter().map(|w| simplified_text(w)).collect();
        let mut all: Vec<&str> = texts.iter().map(String::as_str).collect();
        all.push("");
        let matrix = cache.matrix(&all, encoder.as_ref())?;
        let dim = cache.dim();
        let row = |i: usize| matrix[i * dim..(i + 1) * dim].to_vec();
        let table = words
            .iter()
            .enumerate()
            .map(|(i, w)| (w.clone(), row(i)))
            .collect();
        Ok(Self {
            dim,
            encoder: encoder.name().to_string(),
            words: table,
            empty: row(words.len()),
        })
    }

    /// The embedding of `word`; an unknown word is an error listing the known ones.
    pub fn get(&self, word: &str) -> Result<&[f32]> {
        match self.words.get(word) {
            Some(v) => Ok(v),
            None => bail!(
                "no embedding for action word {word:?}; known: {}",
                self.words.keys().cloned().collect::<Vec<_>>().join(", ")
            ),
        }
    }

    /// `[B, D]` embeddings of `words`; item `i` is the empty prompt where `dropped[i]`.
    pub fn batch(&self, words: &[String], dropped: &[bool], device: &Device) -> Result<Tensor<2>> {
        let mut data = Vec::with_capacity(words.len() * self.dim);
        for (i, w) in words.iter().enumerate() {
            if dropped.get(i).copied().unwrap_or(false) {
                data.extend_from_slice(&self.empty);
            } else {
                data.extend_from_slice(self.get(w)?);
            }
        }
        Ok(Tensor::from_data(
            TensorData::new(data, [words.len(), self.dim]),
            device,
        ))
    }

    /// Embeddings of `words` read from `file` (`(N, D)`) and the texts file beside it (same
    /// stem, `.txt`, one text per line): each word's "a person [word]" and the empty prompt
    /// (an empty line) must be among them; a missing text, a row count that is not the line
    /// count and a non-finite value are errors naming the file.
    pub fn from_file(file: &Path, words: &[String]) -> Result<Self> {
        let list = file.with_extension("txt");
        let text = std::fs::read_to_string(&list).with_context(|| {
            format!(
                "{}: cannot read the texts of {} (one per line, in its row order)",
                list.display(),
                file.display()
            )
        })?;
        let mut lines: Vec<&str> = text.split('\n').map(|l| l.trim_end_matches('\r')).collect();
        if text.ends_with('\n') {
            lines.pop();
        }
        let a = crate::shared::arrays::read_floats(file)?;
        let [n, dim] = a.shape[..] else {
            bail!("{}: shape {:?}, expected (N, D)", file.display(), a.shape);
        };
        if n != lines.len() {
            bail!(
                "{}: {n} rows but {} has {} lines; expected one row per line",
                file.display(),
                list.display(),
                lines.len()
            );
        }
        let row = |t: &str| -> Result<Vec<f32>> {
            let i = lines.iter().position(|l| *l == t).with_context(|| {
                format!(
                    "{}: no line {t:?} (its embedding is needed)",
                    list.display()
                )
            })?;
            Ok(a.data[i * dim..(i + 1) * dim].to_vec())
        };
        let mut table = BTreeMap::new();
        for w in words {
            table.insert(w.clone(), row(&simplified_text(w))?);
        }
        Ok(Self {
            dim,
            encoder: format!("embeddings from {}", file.display()),
            words: table,
            empty: row("")?,
        })
    }

    /// The embeddings of `words` from `embeddings` where given, else with the encoder in
    /// `model_dir` through `root`'s cache ([`Self::load`]).
    pub fn resolve(
        model_dir: &Path,
        root: &Path,
        words: &[String],
        embeddings: Option<&Path>,
    ) -> Result<Self> {
        match embeddings {
            Some(file) => Self::from_file(file, words),
            None => Self::load(model_dir, root, words),
        }
    }

    /// The empty prompt, `[1, D]`.
    pub fn empty(&self, device: &Device) -> Tensor<2> {
        Tensor::from_data(TensorData::new(self.empty.clone(), [1, self.dim]), device)
    }
}

/// Distinct action words of the segments of `splits`, sorted.
pub fn action_words(splits: &[&data::MotionDataset]) -> Vec<String> {
    let mut w: Vec<String> = splits
        .iter()
        .flat_map(|d| d.segments.iter())
        .flat_map(|seg| seg.captions.iter().map(|c| c.action_word.clone()))
        .collect();
    w.sort();
    w.dedup();
    w
}
