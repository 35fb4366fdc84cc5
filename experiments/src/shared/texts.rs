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
        TextSource::open(model_dir, None)?.table(root, words)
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

    /// The empty prompt, `[1, D]`.
    pub fn empty(&self, device: &Device) -> Tensor<2> {
        Tensor::from_data(TensorData::new(self.empty.clone(), [1, self.dim]), device)
    }
}

/// Where embeddings come from, opened once and asked for tables as often as needed (a server
/// embeds each new storyboard's words without reloading anything).
pub enum TextSource {
    /// The frozen text encoder; its embeddings are cached in each run's
    /// `embeddings/<encoder>`.
    Encoder(Box<dyn text::TextEncoder>),
    /// Precomputed embeddings ([`EmbeddingFile`]).
    File(EmbeddingFile),
}

/// A file of precomputed embeddings `(N, D)` and the texts of its rows.
pub struct EmbeddingFile {
    /// The `.npy` file.
    pub path: std::path::PathBuf,
    /// Its texts file (same stem, `.txt`).
    pub list: std::path::PathBuf,
    /// Text of each row.
    pub lines: Vec<String>,
    /// Width `D`.
    pub dim: usize,
    /// The rows, row-major `[N, D]`.
    pub rows: Vec<f32>,
}

impl EmbeddingFile {
    /// Reads `file` (`(N, D)`) and the texts file beside it (same stem, `.txt`, one text per
    /// line); a row count that is not the line count or a non-finite value is an error
    /// naming the file.
    pub fn read(file: &Path) -> Result<Self> {
        let list = file.with_extension("txt");
        let text = std::fs::read_to_string(&list).with_context(|| {
            format!(
                "{}: cannot read the texts of {} (one per line, in its row order)",
                list.display(),
                file.display()
            )
        })?;
        let mut lines: Vec<String> = text
            .split('\n')
            .map(|l| l.trim_end_matches('\r').to_string())
            .collect();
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
        Ok(Self {
            path: file.to_path_buf(),
            list,
            lines,
            dim,
            rows: a.data,
        })
    }

    /// The row of `text`; an error naming the texts file where it has no such line.
    fn row(&self, text: &str) -> Result<Vec<f32>> {
        let i = self.lines.iter().position(|l| l == text).with_context(|| {
            format!(
                "{}: no line {text:?} (its embedding is needed)",
                self.list.display()
            )
        })?;
        Ok(self.rows[i * self.dim..(i + 1) * self.dim].to_vec())
    }
}

impl TextSource {
    /// The file `embeddings` where given ([`EmbeddingFile::read`]), else the encoder in
    /// `model_dir`.
    pub fn open(model_dir: &Path, embeddings: Option<&Path>) -> Result<Self> {
        Ok(match embeddings {
            Some(file) => Self::File(EmbeddingFile::read(file)?),
            None => Self::Encoder(text::load_encoder(model_dir).with_context(|| {
                format!("loading the text encoder from {}", model_dir.display())
            })?),
        })
    }

    /// The table of `words` (each as "a person [word]") and the empty prompt; an encoder
    /// caches what it embeds under `root`.
    pub fn table(&self, root: &Path, words: &[String]) -> Result<TextTable> {
        let (dim, encoder) = match self {
            Self::Encoder(e) => (e.dim(), e.name().to_string()),
            Self::File(f) => (f.dim, format!("embeddings from {}", f.path.display())),
        };
        let mut table = TextTable {
            dim,
            encoder,
            words: BTreeMap::new(),
            empty: Vec::new(),
        };
        let mut all: Vec<String> = words.to_vec();
        all.push(String::new());
        let mut rows = self.embed(root, &all)?;
        table.empty = rows.pop().expect("the empty prompt's row");
        table.words = words.iter().cloned().zip(rows).collect();
        Ok(table)
    }

    /// Adds to `table` those of `words` it lacks (cached under `root` for an encoder).
    pub fn extend(&self, root: &Path, table: &mut TextTable, words: &[String]) -> Result<()> {
        let mut missing: Vec<String> = words
            .iter()
            .filter(|w| !table.words.contains_key(*w))
            .cloned()
            .collect();
        missing.sort();
        missing.dedup();
        if missing.is_empty() {
            return Ok(());
        }
        let rows = self.embed(root, &missing)?;
        table.words.extend(missing.into_iter().zip(rows));
        Ok(())
    }

    /// One embedding per word, of "a person [word]" (the empty word: the empty prompt).
    fn embed(&self, root: &Path, words: &[String]) -> Result<Vec<Vec<f32>>> {
        let texts: Vec<String> = words
            .iter()
            .map(|w| match w.is_empty() {
                true => String::new(),
                false => simplified_text(w),
            })
            .collect();
        match self {
            Self::File(f) => texts.iter().map(|t| f.row(t)).collect(),
            Self::Encoder(e) => {
                let dir = data_prep::embed::cache_dir(root, e.as_ref());
                let mut cache = EmbeddingCache::open(&dir, e.as_ref())?;
                let all: Vec<&str> = texts.iter().map(String::as_str).collect();
                let matrix = cache.matrix(&all, e.as_ref())?;
                let dim = cache.dim();
                Ok(matrix.chunks(dim).map(<[f32]>::to_vec).collect())
            }
        }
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
