//! The embedding cache: every distinct text embedded once. A cache folder holds
//! `embeddings.npy` (`[n, D]` float32, one row per text) and `embeddings.csv` (`row,text`), plus
//! `encoder.txt` naming the encoder that wrote it, so rows from two encoders never mix.
//! Lookups of unseen texts encode them and append them, rewriting the files atomically.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use motion::io::{read_npy_f32, write_atomic, write_npy};

use crate::encoder::TextEncoder;
use crate::error::{Result, TextError};

/// Rows of embeddings keyed by text.
#[derive(Debug, Clone)]
pub struct EmbeddingCache {
    dir: PathBuf,
    encoder: String,
    dim: usize,
    texts: Vec<String>,
    index: HashMap<String, usize>,
    data: Vec<f32>,
}

impl EmbeddingCache {
    /// Opens the cache in `dir` for `encoder` (creating an empty one when the folder has none).
    /// A cache written by another encoder, or whose files disagree, is an error naming the file.
    pub fn open(dir: &Path, encoder: &dyn TextEncoder) -> Result<Self> {
        let mut cache = Self {
            dir: dir.to_path_buf(),
            encoder: encoder.name().to_string(),
            dim: encoder.dim(),
            texts: Vec::new(),
            index: HashMap::new(),
            data: Vec::new(),
        };
        let (npy, csv_path, who) = (cache.npy_path(), cache.csv_path(), dir.join("encoder.txt"));
        if !npy.is_file() {
            return Ok(cache);
        }
        let bad = |path: &Path, message: String| TextError::Cache {
            path: path.to_path_buf(),
            message,
        };
        let written_by = std::fs::read_to_string(&who).map_err(|source| TextError::Io {
            path: who.clone(),
            source,
        })?;
        if written_by.trim() != cache.encoder {
            return Err(bad(
                &who,
                format!(
                    "written by encoder {:?}, not {:?}: use another cache folder",
                    written_by.trim(),
                    cache.encoder
                ),
            ));
        }
        let matrix = read_npy_f32(&npy).map_err(|e| bad(&npy, e.to_string()))?;
        if matrix.shape.len() != 2 || matrix.shape[1] != cache.dim {
            return Err(bad(
                &npy,
                format!("shape {:?}, expected (n, {})", matrix.shape, cache.dim),
            ));
        }
        let mut reader =
            csv::Reader::from_path(&csv_path).map_err(|e| bad(&csv_path, e.to_string()))?;
        for (i, rec) in reader.records().enumerate() {
            let rec = rec.map_err(|e| bad(&csv_path, format!("row {}: {e}", i + 1)))?;
            let row: usize = rec.get(0).and_then(|r| r.parse().ok()).ok_or_else(|| {
                bad(
                    &csv_path,
                    format!("row {}: column row is not a number", i + 1),
                )
            })?;
            if row != i {
                return Err(bad(
                    &csv_path,
                    format!("row {}: expected row index {i}, found {row}", i + 1),
                ));
            }
            let text = rec.get(1).unwrap_or_default().to_string();
            cache.index.insert(text.clone(), i);
            cache.texts.push(text);
        }
        if cache.texts.len() != matrix.shape[0] {
            return Err(bad(
                &csv_path,
                format!(
                    "{} texts for {} embedding rows",
                    cache.texts.len(),
                    matrix.shape[0]
                ),
            ));
        }
        cache.data = matrix.data;
        Ok(cache)
    }

    fn npy_path(&self) -> PathBuf {
        self.dir.join("embeddings.npy")
    }

    fn csv_path(&self) -> PathBuf {
        self.dir.join("embeddings.csv")
    }

    /// Width of a row.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Number of cached texts.
    pub fn len(&self) -> usize {
        self.texts.len()
    }

    /// Whether the cache is empty.
    pub fn is_empty(&self) -> bool {
        self.texts.is_empty()
    }

    /// The row of `text`, if cached.
    pub fn get(&self, text: &str) -> Option<&[f32]> {
        self.index
            .get(text)
            .map(|&i| &self.data[i * self.dim..(i + 1) * self.dim])
    }

    /// Row indices of `texts`, encoding (in one batch) and appending those not cached yet, and
    /// saving when anything was added.
    pub fn lookup(&mut self, texts: &[&str], encoder: &dyn TextEncoder) -> Result<Vec<usize>> {
        let mut missing: Vec<&str> = texts
            .iter()
            .copied()
            .filter(|t| !self.index.contains_key(*t))
            .collect();
        missing.sort_unstable();
        missing.dedup();
        if !missing.is_empty() {
            let e = encoder.encode(&missing)?;
            for (k, t) in missing.iter().enumerate() {
                self.index.insert(t.to_string(), self.texts.len());
                self.texts.push(t.to_string());
                self.data.extend_from_slice(e.row(k));
            }
            self.save()?;
        }
        Ok(texts.iter().map(|t| self.index[*t]).collect())
    }

    /// The rows of `texts` as one `[n, D]` row-major matrix (encoding the unseen ones).
    pub fn matrix(&mut self, texts: &[&str], encoder: &dyn TextEncoder) -> Result<Vec<f32>> {
        let rows = self.lookup(texts, encoder)?;
        Ok(rows
            .iter()
            .flat_map(|&i| self.data[i * self.dim..(i + 1) * self.dim].iter().copied())
            .collect())
    }

    /// Writes the three files atomically (the matrix first, the index last).
    pub fn save(&self) -> Result<()> {
        std::fs::create_dir_all(&self.dir).map_err(|source| TextError::Io {
            path: self.dir.clone(),
            source,
        })?;
        let io = |path: PathBuf| {
            move |e: motion::MotionError| TextError::Cache {
                path: path.clone(),
                message: e.to_string(),
            }
        };
        write_atomic(
            &self.dir.join("encoder.txt"),
            format!("{}\n", self.encoder).as_bytes(),
        )
        .map_err(io(self.dir.join("encoder.txt")))?;
        write_npy(&self.npy_path(), &[self.texts.len(), self.dim], &self.data)
            .map_err(io(self.npy_path()))?;
        let mut w = csv::Writer::from_writer(Vec::new());
        let csv_err = |e: String| TextError::Cache {
            path: self.csv_path(),
            message: e,
        };
        w.write_record(["row", "text"])
            .map_err(|e| csv_err(e.to_string()))?;
        for (i, t) in self.texts.iter().enumerate() {
            w.write_record([i.to_string().as_str(), t.as_str()])
                .map_err(|e| csv_err(e.to_string()))?;
        }
        let bytes = w.into_inner().map_err(|e| csv_err(e.to_string()))?;
        write_atomic(&self.csv_path(), &bytes).map_err(io(self.csv_path()))?;
        Ok(())
    }
}
