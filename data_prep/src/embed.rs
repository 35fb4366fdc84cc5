//! `embed`: text embeddings from the frozen encoder, for a list of texts (`.npy` rows in input
//! order) or for a whole dataset (its embedding cache: every distinct simplified text
//! "a person [action word]", optionally every caption, and the empty prompt of classifier-free
//! guidance).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use data::{MotionDataset, ReaderConfig};
use motion::io::write_npy;
use text::{EmbeddingCache, TextEncoder, load_encoder};

/// Folder of a dataset's embedding cache for `encoder`: `<root>/embeddings/<name>`, with the
/// encoder name's `:` made file-system safe.
pub fn cache_dir(root: &Path, encoder: &dyn TextEncoder) -> PathBuf {
    root.join("embeddings")
        .join(encoder.name().replace([':', '/'], "_"))
}

/// Loads the encoder in `model` (the default MiniLM folder when `None`).
pub fn encoder(model: Option<&Path>) -> Result<Box<dyn TextEncoder>> {
    let dir = model
        .map(Path::to_path_buf)
        .unwrap_or_else(text::default_model_dir);
    Ok(load_encoder(&dir)?)
}

/// Embeds `texts` and writes them to `out` as a `(n, D)` float32 `.npy`, rows in input order.
pub fn embed_texts(encoder: &dyn TextEncoder, texts: &[String], out: &Path) -> Result<()> {
    if texts.is_empty() {
        bail!("no texts to embed: give them as arguments or with --from FILE");
    }
    let refs: Vec<&str> = texts.iter().map(String::as_str).collect();
    let e = encoder.encode(&refs)?;
    write_npy(out, &[e.rows(), e.dim], &e.data)
        .with_context(|| format!("{}: cannot write", out.display()))?;
    Ok(())
}

/// What [`embed_dataset`] did.
#[derive(Debug, Clone)]
pub struct DatasetEmbedding {
    /// The cache folder.
    pub cache: PathBuf,
    /// Distinct texts the dataset asked for (the empty prompt included).
    pub texts: usize,
    /// Of those, how many were encoded now (the rest were cached).
    pub encoded: usize,
    /// Width of an embedding.
    pub dim: usize,
}

/// Fills the embedding cache of the dataset at `root` with the texts of `split`: the
/// simplified text of every caption, the captions themselves when `captions`, and "".
pub fn embed_dataset(
    encoder: &dyn TextEncoder,
    root: &Path,
    split: &str,
    captions: bool,
) -> Result<DatasetEmbedding> {
    let reader = ReaderConfig {
        progress: true,
        ..ReaderConfig::default()
    };
    let data = MotionDataset::load(root, split, &reader)?;
    let mut texts: Vec<String> = vec![String::new()];
    for seg in &data.segments {
        for c in &seg.captions {
            texts.push(c.simplified());
            if captions {
                texts.push(c.line.caption.clone());
            }
        }
    }
    texts.sort();
    texts.dedup();
    let dir = cache_dir(root, encoder);
    let mut cache = EmbeddingCache::open(&dir, encoder)?;
    let before = cache.len();
    let refs: Vec<&str> = texts.iter().map(String::as_str).collect();
    cache.lookup(&refs, encoder)?;
    Ok(DatasetEmbedding {
        cache: dir,
        texts: texts.len(),
        encoded: cache.len() - before,
        dim: cache.dim(),
    })
}
