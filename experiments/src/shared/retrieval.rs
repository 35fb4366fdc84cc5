//! The Motion Retrieval baseline at test time, and the query inputs it shares with its
//! training stage.
//!
//! - A query is "a person [word]" (TMR's token states of the simplified text) and the
//!   case's 2D keypose and trajectories, through [`model::SketchTmr`].
//! - The database ([`Retriever`]) is every `window`-frame window of the training split,
//!   starting every `stride` frames and at each segment's end, embedded by TMR's motion
//!   encoder.
//! - Each case gets the features of the database window nearest its query (cosine), cut to
//!   the case's length: real motion, as retrieved.

use std::sync::Arc;

use anyhow::{Result, bail};
use burn::prelude::*;
use data::{ConditionBatch, MotionDataset};
use model::tmr::unit_rows;
use model::{ConditionSource, Conditions, SketchTmr, Tmr, TmrBatch};
use text::TextEncoder;

use crate::shared::config::ExperimentConfig;
use crate::shared::generation::conditions;
use crate::shared::motions::{Crop, MotionSampler, window_crops};
use crate::shared::token_texts::TokenTexts;

/// Windows embedded per call of the motion encoder.
const EMBED_BATCH: usize = 256;

/// The simplified texts "a person [word]" of `words`.
pub fn query_texts(words: &[String]) -> Vec<String> {
    words
        .iter()
        .map(|w| data::captions::simplified_text(w))
        .collect()
}

/// TMR's batch of `batch` (its motions, and its action words' token states as the text;
/// every negative kept) and its 2D conditions, on `device`.
pub fn query_inputs(
    texts: &TokenTexts,
    batch: &ConditionBatch,
    device: &Device,
) -> Result<(TmrBatch, Conditions)> {
    let words = query_texts(&batch.action_words);
    let refs: Vec<&str> = words.iter().map(String::as_str).collect();
    let (tokens, token_mask, _) = texts.batch(&refs, device)?;
    let tmr = TmrBatch {
        motions: batch.motion.clone().to_device(device),
        frames: batch.frame_mask.clone().to_device(device),
        tokens,
        token_mask,
        sentences: None,
    };
    Ok((tmr, conditions(batch, ConditionSource::TwoD, device)?))
}

/// Query embeddings `[B, d]` of `batch` under `model`.
pub fn query_embeddings(
    model: &SketchTmr,
    texts: &TokenTexts,
    batch: &ConditionBatch,
    device: &Device,
) -> Result<Tensor<2>> {
    let (q, c) = query_inputs(texts, batch, device)?;
    Ok(model.embed_queries(q.tokens, q.token_mask, &c))
}

/// The baseline with its database of training windows.
pub struct Retriever {
    model: SketchTmr,
    /// Token states of "a person [word]" for the words it is asked about.
    texts: TokenTexts,
    /// The training split, and its batches of windows.
    sampler: MotionSampler,
    /// The database windows, in the order of `embeddings`.
    windows: Vec<Crop>,
    /// Unit motion embeddings of the windows, `[W, d]`.
    embeddings: Tensor<2>,
}

/// The `window`-frame windows of every segment of `data` at least that long, starting every
/// `stride` frames and at the segment's last window ([`window_crops`]).
pub fn database_windows(data: &MotionDataset, window: usize, stride: usize) -> Vec<Crop> {
    data.segments
        .iter()
        .enumerate()
        .flat_map(|(segment, s)| window_crops(segment, s.frames(), window, stride))
        .collect()
}

impl Retriever {
    /// The baseline `model` of a `train-retrieval` run of config `c` (text encoder
    /// `encoder`, on `device`) with the database of `train` (`[retrieval] stride`, the cases'
    /// `conditions.window`) and the texts of `words`.
    pub fn new(
        model: SketchTmr,
        (c, encoder): (&ExperimentConfig, &dyn TextEncoder),
        train: Arc<MotionDataset>,
        words: &[String],
        device: &Device,
    ) -> Result<Self> {
        let window = c.conditions.window;
        let windows = database_windows(&train, window, c.retrieval.stride);
        if windows.is_empty() {
            bail!(
                "Motion Retrieval: split {:?} has no segment of at least {window} frames to \
                 retrieve from",
                c.data.train_split
            );
        }
        let texts = TokenTexts::encode(encoder, query_texts(words))?;
        let sampler = MotionSampler::new(train, &c.data, c.seed);
        let embeddings = embed_windows(&model.tmr, &sampler, &windows, device);
        println!(
            "Motion Retrieval: {} windows of {window} frames (stride {}) from split {:?}",
            windows.len(),
            c.retrieval.stride,
            c.data.train_split
        );
        Ok(Self {
            model,
            texts,
            sampler,
            windows,
            embeddings,
        })
    }

    /// The index of the nearest database window of each case of `batch`.
    pub fn nearest(&self, batch: &ConditionBatch) -> Result<Vec<usize>> {
        let device = self.embeddings.device();
        let q = query_embeddings(&self.model, &self.texts, batch, &device)?;
        Ok(nearest_windows(&self.embeddings, q))
    }

    /// The retrieved motions of `batch`: normalised features `[B, N, 263]`, each case's
    /// nearest window cut to its length, zero beyond.
    pub fn motions(&self, batch: &ConditionBatch) -> Result<Tensor<3>> {
        let nearest = self.nearest(batch)?;
        let device = self.embeddings.device();
        Ok(cut_windows(
            &self.sampler,
            &self.windows,
            (&nearest, &batch.lengths),
            &device,
        ))
    }
}

/// Unit motion embeddings `[W, d]` of `windows` under `tmr`'s motion encoder, in their order.
fn embed_windows(
    tmr: &Tmr,
    sampler: &MotionSampler,
    windows: &[Crop],
    device: &Device,
) -> Tensor<2> {
    let bar = indicatif::ProgressBar::new(windows.len() as u64);
    let mut parts = Vec::new();
    for chunk in windows.chunks(EMBED_BATCH) {
        let b = sampler.batch(chunk, device);
        parts.push(tmr.embed_motions(b.motion, b.frame_mask));
        bar.inc(chunk.len() as u64);
    }
    bar.finish_and_clear();
    unit_rows(Tensor::cat(parts, 0))
}

/// The index of the database row (`database` `[W, d]`, unit rows) of highest cosine with each
/// query `[B, d]`.
fn nearest_windows(database: &Tensor<2>, queries: Tensor<2>) -> Vec<usize> {
    let scores = unit_rows(queries).matmul(database.clone().transpose());
    scores
        .argmax(1)
        .into_data()
        .iter::<i64>()
        .map(|i| usize::try_from(i).unwrap_or(0))
        .collect()
}

/// The features `[B, N, 263]` of window `nearest[b]` of `windows`, cut to `lengths[b]` frames,
/// zero beyond.
fn cut_windows(
    sampler: &MotionSampler,
    windows: &[Crop],
    (nearest, lengths): (&[usize], &[usize]),
    device: &Device,
) -> Tensor<3> {
    let crops: Vec<Crop> = nearest
        .iter()
        .zip(lengths)
        .map(|(&w, &frames)| Crop {
            frames: frames.min(windows[w].frames),
            ..windows[w]
        })
        .collect();
    sampler.batch(&crops, device).motion
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::*;

    #[test]
    fn a_query_of_a_database_window_retrieves_that_window_exactly() {
        let dir = tempfile::tempdir().unwrap();
        let synth = data_prep::SynthOptions {
            out: dir.path().to_path_buf(),
            clips: 12,
            seed: 5,
            progress: false,
        };
        data_prep::synth(&synth).unwrap();
        let prepare = data_prep::PrepareOptions {
            progress: false,
            ..data_prep::PrepareOptions::new(dir.path())
        };
        data_prep::prepare(&prepare).unwrap();
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let c = ExperimentConfig::read(&root.join("configs/micro.toml")).unwrap();
        let train = Arc::new(MotionDataset::load(dir.path(), "train", &c.reader).unwrap());
        let device = Device::flex();
        // any motion encoder: the query stands for a perfectly trained one, its embedding
        // that of its own window
        let tmr = c.tmr.init(8, &device);
        let window = c.conditions.window;
        let windows = database_windows(&train, window, c.retrieval.stride);
        assert!(windows.len() > 20, "{} windows", windows.len());
        let sampler = MotionSampler::new(train, &c.data, 0);
        let database = embed_windows(&tmr, &sampler, &windows, &device);
        // every window as a query, embedded five at a time (not as the database was)
        let queries: Vec<Tensor<2>> = windows
            .chunks(5)
            .map(|chunk| {
                let b = sampler.batch(chunk, &device);
                tmr.embed_motions(b.motion, b.frame_mask)
            })
            .collect();
        let nearest = nearest_windows(&database, Tensor::cat(queries, 0));
        let all: Vec<usize> = (0..windows.len()).collect();
        assert_eq!(nearest, all, "each query finds its own window");
        // retrieved: the window's own features cut to the case's length, zero beyond
        let picks = [0, windows.len() / 2, windows.len() - 1];
        let lengths = [window, window - 3, 5];
        let cut = cut_windows(&sampler, &windows, (&picks, &lengths), &device);
        assert_eq!(cut.dims(), [3, window, motion::FEATURE_DIM]);
        for (b, (&w, &n)) in picks.iter().zip(&lengths).enumerate() {
            let own = sampler.batch(&windows[w..w + 1], &device).motion;
            let got = cut.clone().slice(s![b..b + 1, 0..n]);
            let error = (got - own.slice(s![.., 0..n]))
                .abs()
                .max()
                .into_scalar::<f32>();
            assert_eq!(error, 0.0, "case {b}: window {w}");
            if n < window {
                let beyond = cut.clone().slice(s![b..b + 1, n..window]);
                assert_eq!(beyond.abs().max().into_scalar::<f32>(), 0.0, "case {b}");
            }
        }
    }
}
