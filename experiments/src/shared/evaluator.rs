//! The T2M evaluator as an artifact: a `train-evaluator` run of ours or the official download,
//! and the embeddings every matching and realism metric is computed from.
//!
//! A run of ours holds `checkpoint/model.bpk`, `config.toml` (its `[evaluator.shape]`),
//! `meta/{mean,std}.npy` (the statistics its input is normalised with) and `glove/our_vab_*`
//! (its word vectors). The official folder holds `text_mot_match/model/finest.tar` and
//! `Comp_v6_KLD01/meta/{mean,std}.npy`; its GloVe folder is given apart.
//!
//! Motions come in as unnormalised feature rows (a generator's output de-normalised with its
//! own statistics, so this is the official `renorm4t2m`); they are normalised with the
//! evaluator's statistics, the 4 foot contacts dropped and zero-padded to whole units of 4
//! frames; the motion encoder reads the first `⌊len/4⌋` codes.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use burn::prelude::*;
use data::{FeatureStats, TextInput, WordVectors};
use model::T2mEvaluator;
use model::t2m::T2mTraining;
use model::t2m::UNIT_LENGTH;
use motion::FEATURE_DIM;
use motion::FeatureRow;

use crate::shared::artifacts::{load_weights, model_file, read_config};

/// The evaluator's meta folder in a run of ours.
pub const META: &str = "meta";
/// The word-vector folder in a run of ours.
pub const GLOVE: &str = "glove";
/// Foot-contact channels dropped from the evaluator's input.
pub const CONTACTS: usize = 4;
/// Motions or captions per evaluator call.
pub const EMBED_BATCH: usize = 64;

/// A loaded evaluator: networks, input statistics and word vectors.
pub struct Evaluator {
    /// The networks (evaluation mode).
    pub net: T2mEvaluator,
    /// Statistics its motion input is normalised with.
    pub stats: FeatureStats,
    /// Its word vectors.
    pub words: WordVectors,
    /// Device.
    pub device: Device,
}

/// Reads `dir/mean.npy` and `dir/std.npy`.
fn read_meta(dir: &Path) -> Result<FeatureStats> {
    Ok(FeatureStats::read(
        &dir.join("mean.npy"),
        &dir.join("std.npy"),
    )?)
}

/// Writes the evaluator statistics of a run of ours.
pub fn save_meta(run: &Path, stats: &FeatureStats) -> Result<()> {
    let dir = run.join(META);
    std::fs::create_dir_all(&dir).with_context(|| format!("{}: cannot create", dir.display()))?;
    for (name, v) in [("mean.npy", &stats.mean), ("std.npy", &stats.std)] {
        motion::io::write_npy(&dir.join(name), &[v.len()], v)?;
    }
    Ok(())
}

impl Evaluator {
    /// The evaluator in `dir`: a `train-evaluator` run, or the official folder (then `glove`
    /// is required).
    pub fn load(dir: &Path, glove: Option<&Path>, device: &Device) -> Result<Self> {
        let official = dir.join("text_mot_match/model/finest.tar");
        let (net, stats, words) = if official.is_file() {
            let Some(glove) = glove else {
                bail!(
                    "{}: the official evaluator needs --glove DIR (our_vab_*)",
                    dir.display()
                );
            };
            let net = T2mEvaluator::load_official(&official, device)?;
            let stats = read_meta(&dir.join("Comp_v6_KLD01/meta"))?;
            (net, stats, WordVectors::load_glove(glove)?)
        } else {
            let config = read_config(dir, "train-evaluator").with_context(|| {
                format!("{}: neither a train-evaluator run nor the official folder (text_mot_match/model/finest.tar)", dir.display())
            })?;
            let file = model_file(dir);
            let net = load_weights(
                T2mTraining::init(config.evaluator.shape, device),
                &file,
                "evaluator",
            )?
            .evaluator;
            let words =
                WordVectors::load_glove(&glove.map_or_else(|| dir.join(GLOVE), PathBuf::from))?;
            (net, read_meta(&dir.join(META))?, words)
        };
        if words.dim() != net.text.pos_emb.as_ref().map_or(0, |p| p.weight.dims()[1]) {
            bail!(
                "{}: word vectors of width {} do not fit the evaluator",
                dir.display(),
                words.dim()
            );
        }
        Ok(Self {
            net: net.valid(),
            stats,
            words,
            device: device.clone(),
        })
    }

    /// Embeddings `[N][512]` of motions given as unnormalised feature rows, each at least
    /// 4 frames long, in batches of `batch`.
    pub fn embed_motions(&self, motions: &[&[FeatureRow]], batch: usize) -> Result<Vec<Vec<f32>>> {
        let lengths: Vec<usize> = motions.iter().map(|m| m.len()).collect();
        self.embed_arrays(motions, &lengths, batch)
    }

    /// Embeddings `[N][512]` of motions given as whole arrays of unnormalised feature rows
    /// (`motions`, every frame of which the movement encoder reads, as the official evaluator
    /// reads an array) valid for `lengths` frames each (the motion encoder reads `⌊len/4⌋`
    /// codes), in batches of `batch`.
    pub fn embed_arrays(
        &self,
        motions: &[&[FeatureRow]],
        lengths: &[usize],
        batch: usize,
    ) -> Result<Vec<Vec<f32>>> {
        if motions.len() != lengths.len() {
            bail!(
                "{} motions but {} lengths: expected one length per motion",
                motions.len(),
                lengths.len()
            );
        }
        let mut out = Vec::with_capacity(motions.len());
        let batch = batch.max(1);
        for (chunk, lens) in motions.chunks(batch).zip(lengths.chunks(batch)) {
            let x = self.motion_input(chunk, lens)?;
            out.extend(rows(self.net.embed_motion(x, lens)?)?);
        }
        Ok(out)
    }

    /// The evaluator input `[B, T, 259]` of `motions` (every frame kept, zero-padded to the
    /// longest array rounded up to a multiple of 4 frames), each valid for `lengths` frames.
    fn motion_input(&self, motions: &[&[FeatureRow]], lengths: &[usize]) -> Result<Tensor<3>> {
        if let Some(i) = lengths.iter().position(|&n| n < UNIT_LENGTH) {
            bail!(
                "motion {i}: {} frames; the evaluator needs at least {UNIT_LENGTH}",
                lengths[i]
            );
        }
        let longest = motions.iter().map(|m| m.len()).max().unwrap_or(0);
        let t = longest.div_ceil(UNIT_LENGTH) * UNIT_LENGTH;
        let d = FEATURE_DIM - CONTACTS;
        let mut x = vec![0.0f32; motions.len() * t * d];
        for (i, m) in motions.iter().enumerate() {
            for (f, row) in m.iter().enumerate() {
                let z = self.stats.normalize(row);
                x[(i * t + f) * d..(i * t + f + 1) * d].copy_from_slice(&z[..d]);
            }
        }
        Ok(Tensor::from_data(
            TensorData::new(x, [motions.len(), t, d]),
            &self.device,
        ))
    }

    /// Embeddings `[N][512]` of captions given as `(word, POS)` tokens, in batches of `batch`.
    pub fn embed_texts(
        &self,
        captions: &[Vec<(String, String)>],
        batch: usize,
    ) -> Result<Vec<Vec<f32>>> {
        let mut out = Vec::with_capacity(captions.len());
        for chunk in captions.chunks(batch.max(1)) {
            let inputs: Vec<TextInput> = chunk.iter().map(|c| self.words.encode(c)).collect();
            let (words, pos, lengths) = text_tensors(&inputs, self.words.dim(), &self.device);
            out.extend(rows(self.net.embed_text(words, pos, &lengths)?)?);
        }
        Ok(out)
    }
}

/// The paper's matching text "a person [action word]" as evaluator tokens.
pub fn person_tokens(word: &str) -> Vec<(String, String)> {
    [("a", "DET"), ("person", "NOUN"), (word, "VERB")]
        .map(|(w, p)| (w.to_string(), p.to_string()))
        .to_vec()
}

/// Word vectors `[B, 22, dim]`, one-hots `[B, 22, 15]` and lengths of `inputs`.
pub fn text_tensors(
    inputs: &[TextInput],
    dim: usize,
    device: &Device,
) -> (Tensor<3>, Tensor<3>, Vec<usize>) {
    use data::word_vectors::{MAX_TEXT_ROWS, POS_CLASSES};
    let b = inputs.len();
    let words: Vec<f32> = inputs
        .iter()
        .flat_map(|t| t.words.iter().copied())
        .collect();
    let pos: Vec<f32> = inputs.iter().flat_map(|t| t.pos.iter().copied()).collect();
    (
        Tensor::from_data(TensorData::new(words, [b, MAX_TEXT_ROWS, dim]), device),
        Tensor::from_data(
            TensorData::new(pos, [b, MAX_TEXT_ROWS, POS_CLASSES]),
            device,
        ),
        inputs.iter().map(|t| t.length).collect(),
    )
}

/// The rows of `[N, D]`.
pub fn rows(t: Tensor<2>) -> Result<Vec<Vec<f32>>> {
    let [_, d] = t.dims();
    let v = t
        .into_data()
        .try_to_vec::<f32>()
        .map_err(|e| anyhow::anyhow!("embeddings: {e:?}"))?;
    Ok(v.chunks(d.max(1)).map(<[f32]>::to_vec).collect())
}
