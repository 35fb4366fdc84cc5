//! `s2a select-keyposes`: TMR-style keypose selection (supplementary, "Dataset Processing").
//! For every (segment, caption) of a split, a window of `W` frames slides over the segment
//! in steps of `S`; TMR scores each window's motion embedding against "a person [action
//! word]" (cosine of the means), and the best window's frames, in order, are the candidate
//! keyposes (training draws one, evaluation takes the first). The rows go to a keypose table
//! in the data crate's format, rewritten atomically after every chunk so that an interrupted
//! run resumes where it stopped.
//!
//! With `--truth TABLE` (the ground truth `synth` writes) it also reports how often the
//! selected window holds the true key frame and how far its first candidate is from it,
//! against a random window and the middle frame (`<out>.report.json`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use data::keypose::KeyposeRow;
use data::{KeyposeTable, MotionDataset};
use indicatif::{ProgressBar, ProgressStyle};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::shared::artifacts::{TmrRun, write_json};
use crate::shared::evaluator::rows;
use crate::shared::motions::{MotionSampler, window_crops};
use crate::shared::token_texts::TokenTexts;

/// Segments per chunk between two writes of the partial table.
const CHUNK: usize = 64;
/// Windows per TMR batch.
const BATCH: usize = 64;

/// Arguments of `s2a select-keyposes`.
#[derive(Debug, Clone, clap::Args)]
pub struct SelectKeyposesArgs {
    /// Dataset root (features, texts and the split file).
    pub root: PathBuf,
    /// The `train-tmr` run that scores the windows.
    #[arg(long)]
    pub tmr: PathBuf,
    /// Window length `W` in frames. 10 (0.5 s): on the embedded validation split it put
    /// the true key frame inside the window 2.7 times as often as a random window (41.8 %
    /// against 15.5 %), where 20, 30 and 40 frames gained 1.2×, 0.8× and 1.06×.
    #[arg(long, default_value_t = 10)]
    pub window: usize,
    /// Stride `S` between window starts in frames: 2 (0.1 s), a fifth of the window.
    #[arg(long, default_value_t = 2)]
    pub stride: usize,
    /// Split to select for.
    #[arg(long, default_value = "all")]
    pub split: String,
    /// Table to write (default `ROOT/keyposes.csv`, refused where one exists unless
    /// `--force`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Overwrite an existing table.
    #[arg(long)]
    pub force: bool,
    /// A ground-truth table to score the selection against.
    #[arg(long)]
    pub truth: Option<PathBuf>,
    /// Seed of the random-window baseline.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

/// The key of a table row.
fn key(row: &KeyposeRow) -> (String, usize) {
    (row.id.clone(), row.caption_index)
}

impl SelectKeyposesArgs {
    fn out(&self) -> PathBuf {
        self.out
            .clone()
            .unwrap_or_else(|| self.root.join(data::keypose::KEYPOSE_FILE))
    }

    fn partial(&self) -> PathBuf {
        let mut p = self.out().into_os_string();
        p.push(".partial");
        PathBuf::from(p)
    }

    fn check(&self) -> Result<()> {
        if self.window == 0 || self.stride == 0 {
            bail!(
                "--window {} --stride {}: both must be at least 1 frame",
                self.window,
                self.stride
            );
        }
        let out = self.out();
        if out.exists() && !self.force {
            bail!(
                "{}: a keypose table exists; pass --force to replace it, or --out",
                out.display()
            );
        }
        Ok(())
    }

    /// Runs `s2a select-keyposes`.
    pub fn run(&self) -> Result<()> {
        self.check()?;
        let run = TmrRun::load(&self.tmr)?;
        let data = MotionDataset::load(&self.root, &self.split, &run.config.reader).with_context(
            || format!("loading split {:?} of {}", self.split, self.root.display()),
        )?;
        if data.segments.is_empty() {
            bail!(
                "{}: split {:?} has no usable segment",
                self.root.display(),
                self.split
            );
        }
        let words: Vec<String> = data
            .segments
            .iter()
            .flat_map(|s| s.captions.iter().map(|c| c.simplified()))
            .collect();
        let queries = query_embeddings(&run, words)?;
        let sampler = MotionSampler::new(std::sync::Arc::new(data), &run.config.data, 0);
        let rows = self.select(&run, &queries, &sampler)?;
        KeyposeTable::write(&self.out(), &rows)?;
        let _ = std::fs::remove_file(self.partial());
        let skipped = sampler
            .data
            .segments
            .iter()
            .filter(|s| s.frames() < self.window)
            .count();
        println!(
            "select-keyposes: {} rows for {} segments ({} shorter than the {}-frame window, left out) → {}",
            rows.len(),
            sampler.len() - skipped,
            skipped,
            self.window,
            self.out().display()
        );
        if let Some(truth) = &self.truth {
            let report = score(&rows, &KeyposeTable::read(truth)?, &sampler, self)?;
            let mut path = self.out().into_os_string();
            path.push(".report.json");
            write_json(Path::new(&path), &report)?;
            report.print();
        }
        Ok(())
    }

    /// Every row, resuming from the partial table.
    fn select(
        &self,
        run: &TmrRun,
        queries: &Queries,
        sampler: &MotionSampler,
    ) -> Result<Vec<KeyposeRow>> {
        let partial = self.partial();
        let mut rows = match partial.is_file() {
            true => KeyposeTable::read_rows(&partial)?,
            false => Vec::new(),
        };
        let done: std::collections::HashSet<_> = rows.iter().map(key).collect();
        let todo: Vec<usize> = (0..sampler.len())
            .filter(|&s| {
                let seg = &sampler.data.segments[s];
                let id = &sampler.data.motions[seg.motion].id;
                seg.frames() >= self.window
                    && seg
                        .captions
                        .iter()
                        .any(|c| !done.contains(&(id.clone(), c.index)))
            })
            .collect();
        if todo.is_empty() && rows.is_empty() {
            bail!(
                "{}: every segment of split {:?} is shorter than the {}-frame window",
                self.root.display(),
                self.split,
                self.window
            );
        }
        let bar = ProgressBar::new(todo.len() as u64).with_style(
            ProgressStyle::with_template(
                "select-keyposes {bar:30} {pos}/{len} segments {per_sec} eta {eta}",
            )
            .expect("valid template"),
        );
        for chunk in todo.chunks(CHUNK) {
            rows.extend(self.chunk(run, queries, sampler, chunk)?);
            KeyposeTable::write(&partial, &rows)?;
            bar.inc(chunk.len() as u64);
        }
        bar.finish_and_clear();
        Ok(rows)
    }

    /// The rows of the segments `chunk`.
    fn chunk(
        &self,
        run: &TmrRun,
        queries: &Queries,
        sampler: &MotionSampler,
        chunk: &[usize],
    ) -> Result<Vec<KeyposeRow>> {
        // the windows of every segment of the chunk, and each segment's span among them
        let (mut windows, mut spans) = (Vec::new(), Vec::with_capacity(chunk.len()));
        for &segment in chunk {
            let frames = sampler.data.segments[segment].frames();
            let start = windows.len();
            windows.extend(window_crops(segment, frames, self.window, self.stride));
            spans.push(start..windows.len());
        }
        let mut embeddings = Vec::with_capacity(windows.len());
        for batch in windows.chunks(BATCH) {
            let b = sampler.batch(batch, &run.device);
            embeddings.extend(rows(run.tmr.embed_motions(b.motion, b.frame_mask))?);
        }
        let mut out = Vec::new();
        for (&segment, span) in chunk.iter().zip(spans) {
            let seg = &sampler.data.segments[segment];
            for caption in &seg.captions {
                let text = &queries[&caption.simplified()];
                let best = span
                    .clone()
                    .max_by(|&a, &b| {
                        cosine(text, &embeddings[a]).total_cmp(&cosine(text, &embeddings[b]))
                    })
                    .expect("segments in a chunk hold a window");
                let start = windows[best].offset;
                out.push(KeyposeRow {
                    id: sampler.data.motions[seg.motion].id.clone(),
                    caption_index: caption.index,
                    action_word: caption.action_word.clone(),
                    frames: (start..start + self.window)
                        .map(|f| f.to_string())
                        .collect::<Vec<_>>()
                        .join(" "),
                    window_start: start,
                    window_end: start + self.window,
                });
            }
        }
        Ok(out)
    }
}

/// TMR's embedding of each distinct "a person [word]" text, keyed by the text.
type Queries = std::collections::HashMap<String, Vec<f32>>;

/// The text embeddings of every distinct text of `texts`, encoded once, in one batch each
/// of [`BATCH`].
fn query_embeddings(run: &TmrRun, texts: Vec<String>) -> Result<Queries> {
    let tokens = TokenTexts::encode(run.encoder.as_ref(), texts)?;
    let mut distinct: Vec<String> = tokens.texts().map(str::to_string).collect();
    distinct.sort();
    let mut out = Queries::with_capacity(distinct.len());
    for batch in distinct.chunks(BATCH) {
        let refs: Vec<&str> = batch.iter().map(String::as_str).collect();
        let (states, mask, _) = tokens.batch(&refs, &run.device)?;
        let embedded = rows(run.tmr.embed_texts(states, mask))?;
        out.extend(batch.iter().cloned().zip(embedded));
    }
    Ok(out)
}

fn cosine(a: &[f32], b: &[f32]) -> f64 {
    let dot: f64 = a.iter().zip(b).map(|(x, y)| *x as f64 * *y as f64).sum();
    let norm = |v: &[f32]| {
        v.iter()
            .map(|x| (*x as f64).powi(2))
            .sum::<f64>()
            .sqrt()
            .max(1e-12)
    };
    dot / (norm(a) * norm(b))
}

/// One selector's agreement with the ground truth.
#[derive(Debug, Clone, Serialize)]
pub struct Agreement {
    /// Share of rows whose window holds the true key frame.
    pub hit_rate: f64,
    /// Its 95 % CI half-width, `1.96 √(p (1 − p) / n)`.
    pub hit_rate_ci95: f64,
    /// Median of |first candidate − true key frame|, frames.
    pub median_frame_error: f64,
}

/// `<out>.report.json`: the selection against a ground-truth table.
#[derive(Debug, Clone, Serialize)]
pub struct SelectionReport {
    /// Rows with a ground-truth entry.
    pub rows: usize,
    /// Window and stride.
    pub window: usize,
    /// Stride.
    pub stride: usize,
    /// TMR's windows.
    pub tmr: Agreement,
    /// A window drawn uniformly per row (seeded); its first frame as the candidate.
    pub random_window: Agreement,
    /// The segment's middle frame (its window: `W` frames centred on it).
    pub middle_frame: Agreement,
    /// The same per action word (TMR only).
    pub per_word: BTreeMap<String, Agreement>,
}

impl SelectionReport {
    fn print(&self) {
        let line = |name: &str, a: &Agreement| {
            println!(
                "select-keyposes: {name}: window holds the true key frame {:.1} ± {:.1} %, first candidate {:.1} frames off (median)",
                100.0 * a.hit_rate,
                100.0 * a.hit_rate_ci95,
                a.median_frame_error
            )
        };
        println!(
            "select-keyposes: {} rows against the ground truth (W {}, S {})",
            self.rows, self.window, self.stride
        );
        line("TMR", &self.tmr);
        line("random window", &self.random_window);
        line("middle frame", &self.middle_frame);
    }
}

/// Hits and frame errors of `(window start, candidate)` choices against true frames.
fn agreement(choices: &[((usize, usize), usize)], window: usize) -> Agreement {
    let n = choices.len().max(1) as f64;
    let hits = choices
        .iter()
        .filter(|((s, _), t)| (*s..*s + window).contains(t))
        .count();
    let errors: Vec<f64> = choices
        .iter()
        .map(|((_, c), t)| (*c as f64 - *t as f64).abs())
        .collect();
    let median = eval::ranking::median(&errors).unwrap_or(0.0);
    let p = hits as f64 / n;
    Agreement {
        hit_rate: p,
        hit_rate_ci95: 1.96 * (p * (1.0 - p) / n).sqrt(),
        median_frame_error: median,
    }
}

/// The selection `rows` against `truth` (its first frame per row), beside the baselines.
fn score(
    rows: &[KeyposeRow],
    truth: &KeyposeTable,
    sampler: &MotionSampler,
    args: &SelectKeyposesArgs,
) -> Result<SelectionReport> {
    let lengths: std::collections::HashMap<(String, usize), usize> = sampler
        .data
        .segments
        .iter()
        .flat_map(|s| {
            let id = sampler.data.motions[s.motion].id.clone();
            s.captions
                .iter()
                .map(move |c| ((id.clone(), c.index), s.frames()))
        })
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(args.seed);
    let (w, mut tmr, mut random, mut middle) = (args.window, Vec::new(), Vec::new(), Vec::new());
    let mut words: BTreeMap<String, Vec<_>> = BTreeMap::new();
    for row in rows {
        let Some(entry) = truth.get(&row.id, row.caption_index) else {
            continue;
        };
        let t = entry.frames[0];
        let frames = lengths[&key(row)];
        let choice = ((row.window_start, row.window_start), t);
        tmr.push(choice);
        words
            .entry(row.action_word.clone())
            .or_default()
            .push(choice);
        let start = rng.random_range(0..=frames - w);
        random.push(((start, start), t));
        let mid = frames / 2;
        middle.push(((mid.saturating_sub(w / 2).min(frames - w), mid), t));
    }
    if tmr.is_empty() {
        bail!("the ground-truth table has no entry for any selected row");
    }
    Ok(SelectionReport {
        rows: tmr.len(),
        window: w,
        stride: args.stride,
        tmr: agreement(&tmr, w),
        random_window: agreement(&random, w),
        middle_frame: agreement(&middle, w),
        per_word: words
            .into_iter()
            .map(|(k, v)| (k, agreement(&v, w)))
            .collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn agreement_counts_hits_and_takes_the_median_error() {
        let a = agreement(&[((0, 0), 10), ((20, 20), 10), ((5, 5), 44)], 40);
        assert!((a.hit_rate - 2.0 / 3.0).abs() < 1e-12);
        assert_eq!(a.median_frame_error, 10.0);
    }
}
