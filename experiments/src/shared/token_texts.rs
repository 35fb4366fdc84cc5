//! TMR's text input: the frozen encoder's token states of each distinct text, with its unit
//! sentence embedding (the InfoNCE filter), encoded once per run in chunks with a progress
//! bar and batched into padded tensors.

use std::collections::HashMap;

use anyhow::{Context, Result, bail};
use burn::prelude::*;
use indicatif::{ProgressBar, ProgressStyle};
use text::TextEncoder;

/// Texts encoded per call to the encoder.
const CHUNK: usize = 64;

/// One text's states and sentence embedding.
#[derive(Debug, Clone)]
struct Entry {
    /// `tokens · dim` states.
    states: Vec<f32>,
    tokens: usize,
    sentence: Vec<f32>,
}

/// Token states and sentence embeddings keyed by text.
#[derive(Debug, Clone)]
pub struct TokenTexts {
    /// Width `H` of a token state.
    pub dim: usize,
    /// Width `S` of a sentence embedding.
    pub sentence_dim: usize,
    entries: HashMap<String, Entry>,
}

impl TokenTexts {
    /// Encodes every distinct text of `texts` with `encoder`.
    pub fn encode(
        encoder: &dyn TextEncoder,
        texts: impl IntoIterator<Item = String>,
    ) -> Result<Self> {
        let mut distinct: Vec<String> = texts.into_iter().collect();
        distinct.sort();
        distinct.dedup();
        if distinct.is_empty() {
            bail!("TMR texts: nothing to encode");
        }
        let bar = ProgressBar::new(distinct.len() as u64).with_style(
            ProgressStyle::with_template(
                "token states {bar:30} {pos}/{len} texts {per_sec} eta {eta}",
            )
            .expect("valid template"),
        );
        let mut entries = HashMap::with_capacity(distinct.len());
        let (mut dim, mut sentence_dim) = (0, encoder.dim());
        for chunk in distinct.chunks(CHUNK) {
            let refs: Vec<&str> = chunk.iter().map(String::as_str).collect();
            let what = || format!("encoding {} texts with {}", refs.len(), encoder.name());
            let states = encoder.token_states(&refs).with_context(what)?;
            let sentences = encoder.encode(&refs).with_context(what)?;
            (dim, sentence_dim) = (states.dim, sentences.dim);
            for (b, text) in chunk.iter().enumerate() {
                let entry = Entry {
                    states: states.text(b).to_vec(),
                    tokens: states.lengths[b],
                    sentence: sentences.row(b).to_vec(),
                };
                entries.insert(text.clone(), entry);
            }
            bar.inc(chunk.len() as u64);
        }
        bar.finish_and_clear();
        Ok(Self {
            dim,
            sentence_dim,
            entries,
        })
    }

    /// Distinct texts held.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether no text is held.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// The distinct texts held, in no particular order.
    pub fn texts(&self) -> impl Iterator<Item = &str> {
        self.entries.keys().map(String::as_str)
    }

    /// The unit sentence embedding of `text`, if it was encoded.
    pub fn sentence(&self, text: &str) -> Option<&[f32]> {
        self.entries.get(text).map(|e| e.sentence.as_slice())
    }

    /// Token states `[B, L, H]` (zero-padded), their mask `[B, L]` and the sentence
    /// embeddings `[B, S]` of `texts`; a text that was not encoded is an error naming it.
    pub fn batch(
        &self,
        texts: &[&str],
        device: &Device,
    ) -> Result<(Tensor<3>, Tensor<2>, Tensor<2>)> {
        let entries = texts
            .iter()
            .map(|t| {
                self.entries
                    .get(*t)
                    .with_context(|| format!("TMR texts: {t:?} was not encoded"))
            })
            .collect::<Result<Vec<_>>>()?;
        let (b, h) = (entries.len(), self.dim);
        let l = entries.iter().map(|e| e.tokens).max().unwrap_or(1).max(1);
        let mut states = vec![0f32; b * l * h];
        let mut mask = vec![0f32; b * l];
        let mut sentences = Vec::with_capacity(b * self.sentence_dim);
        for (i, e) in entries.iter().enumerate() {
            states[i * l * h..i * l * h + e.states.len()].copy_from_slice(&e.states);
            mask[i * l..i * l + e.tokens].fill(1.0);
            sentences.extend_from_slice(&e.sentence);
        }
        Ok((
            Tensor::from_data(TensorData::new(states, [b, l, h]), device),
            Tensor::from_data(TensorData::new(mask, [b, l]), device),
            Tensor::from_data(TensorData::new(sentences, [b, self.sentence_dim]), device),
        ))
    }
}
