//! The dataset reader: a prepared HumanML3D-layout root (real or from `synth`) → motion
//! segments with their captions and action words, in memory.
//!
//! A split file lists clip ids. Each clip's `new_joint_vecs/<id>.npy` is one motion; each line
//! of its `texts/<id>.txt` describes either the whole motion (`#0#0`) or the frames
//! `[⌊start·20⌋, ⌊end·20⌋)`, which become a segment of their own. Lines covering the same frames
//! share a segment. Segments outside the length range, lines without a `VERB` token, and clips
//! with missing or unreadable files are skipped and counted, each with its reason; a malformed
//! caption line is an error naming the file and line.

use std::path::{Path, PathBuf};

use indicatif::{ProgressBar, ProgressStyle};
use motion::FeatureRow;
use motion::io::read_features;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::captions::{CaptionLine, read_caption_file, simplified_text};
use crate::error::{DataError, Result, io_error};
use crate::layout::{Layout, MEAN_FILE, NEW_JOINT_VECS_DIR, STD_FILE, TEXTS_DIR};
use crate::stats::FeatureStats;

/// Settings of the reader.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReaderConfig {
    /// Shortest segment kept, in frames.
    pub min_frames: usize,
    /// Longest segment kept, in frames.
    pub max_frames: usize,
    /// Show a progress bar while loading.
    pub progress: bool,
}

impl Default for ReaderConfig {
    fn default() -> Self {
        Self {
            min_frames: 40,
            max_frames: 196,
            progress: false,
        }
    }
}

/// One description of a segment.
#[derive(Debug, Clone, PartialEq)]
pub struct Caption {
    /// Position of the line among the file's caption lines, from 0 (the keypose table's key).
    pub index: usize,
    /// The parsed line.
    pub line: CaptionLine,
    /// Lemma of its first `VERB` token.
    pub action_word: String,
}

impl Caption {
    /// "a person [action word]" in the third person.
    pub fn simplified(&self) -> String {
        simplified_text(&self.action_word)
    }
}

/// A stretch of one motion with the captions that describe it.
#[derive(Debug, Clone, PartialEq)]
pub struct Segment {
    /// `<id>` for a whole motion, `<id>:<start>-<end>` for a crop.
    pub name: String,
    /// Index of its motion in [`MotionDataset::motions`].
    pub motion: usize,
    /// First frame, in the motion.
    pub start: usize,
    /// One past the last frame.
    pub end: usize,
    /// Its captions (at least one).
    pub captions: Vec<Caption>,
}

impl Segment {
    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.end - self.start
    }
}

/// One clip's features, `(T, 263)`, unnormalised.
#[derive(Debug, Clone, PartialEq)]
pub struct MotionClip {
    /// Clip id (file stem).
    pub id: String,
    /// Feature rows.
    pub features: Vec<FeatureRow>,
}

/// Something the reader left out, and why.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Skip {
    /// Clip id.
    pub id: String,
    /// The file (and line) concerned.
    pub what: String,
    /// Why it was left out.
    pub reason: String,
}

/// One split of a dataset, loaded.
#[derive(Debug, Clone)]
pub struct MotionDataset {
    /// The dataset root.
    pub root: PathBuf,
    /// The split's name (`train`, `val`, `test`, …).
    pub split: String,
    /// Feature statistics of the root.
    pub stats: FeatureStats,
    /// Motions with at least one kept segment.
    pub motions: Vec<MotionClip>,
    /// Kept segments, in split-file order, then by start frame.
    pub segments: Vec<Segment>,
    /// What was left out.
    pub skips: Vec<Skip>,
}

/// One row of the segment manifest.
#[derive(Debug, Serialize)]
struct ManifestRow<'a> {
    name: &'a str,
    id: &'a str,
    start: usize,
    end: usize,
    frames: usize,
    captions: usize,
    action_words: String,
    caption: &'a str,
}

enum ClipOutcome {
    Kept(MotionClip, Vec<Segment>, Vec<Skip>),
    Skipped(Vec<Skip>),
}

impl MotionDataset {
    /// Loads split `split` (the file `<root>/<split>.txt`) of the dataset at `root`.
    pub fn load(root: &Path, split: &str, config: &ReaderConfig) -> Result<Self> {
        let layout = Layout::new(root);
        let stats = FeatureStats::read(&layout.path(MEAN_FILE), &layout.path(STD_FILE))?;
        let split_path = layout.path(&format!("{split}.txt"));
        let text = std::fs::read_to_string(&split_path).map_err(io_error(&split_path))?;
        let ids: Vec<&str> = text
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty())
            .collect();
        if config.min_frames < 2 || config.min_frames > config.max_frames {
            return Err(DataError::Invalid {
                what: "reader.min_frames/max_frames".into(),
                message: format!(
                    "{}..{}: expected 2 ≤ min ≤ max",
                    config.min_frames, config.max_frames
                ),
            });
        }
        let bar = if config.progress {
            ProgressBar::new(ids.len() as u64)
        } else {
            ProgressBar::hidden()
        };
        bar.set_style(
            ProgressStyle::with_template(
                "load {msg} {bar:40} {pos}/{len} clips  {per_sec}  ETA {eta}",
            )
            .expect("valid template"),
        );
        bar.set_message(split.to_string());
        let outcomes: Vec<ClipOutcome> = ids
            .par_iter()
            .map(|id| {
                let r = load_clip(&layout, id, config);
                bar.inc(1);
                r
            })
            .collect::<Result<_>>()?;
        bar.finish_and_clear();
        let mut data = Self {
            root: root.to_path_buf(),
            split: split.to_string(),
            stats,
            motions: Vec::new(),
            segments: Vec::new(),
            skips: Vec::new(),
        };
        for outcome in outcomes {
            match outcome {
                ClipOutcome::Kept(clip, segments, skips) => {
                    let m = data.motions.len();
                    data.motions.push(clip);
                    data.segments
                        .extend(segments.into_iter().map(|s| Segment { motion: m, ..s }));
                    data.skips.extend(skips);
                }
                ClipOutcome::Skipped(skips) => data.skips.extend(skips),
            }
        }
        Ok(data)
    }

    /// The unnormalised feature rows of segment `index`.
    pub fn features(&self, index: usize) -> &[FeatureRow] {
        let s = &self.segments[index];
        &self.motions[s.motion].features[s.start..s.end]
    }

    /// Writes the segment manifest (`name, id, start, end, frames, captions, action_words,
    /// caption`) as CSV, atomically.
    pub fn write_manifest(&self, path: &Path) -> Result<()> {
        let mut w = csv::Writer::from_writer(Vec::new());
        for s in &self.segments {
            let mut words: Vec<&str> = s.captions.iter().map(|c| c.action_word.as_str()).collect();
            words.dedup();
            w.serialize(ManifestRow {
                name: &s.name,
                id: &self.motions[s.motion].id,
                start: s.start,
                end: s.end,
                frames: s.frames(),
                captions: s.captions.len(),
                action_words: words.join(" "),
                caption: &s.captions[0].line.caption,
            })
            .map_err(|e| csv_error(path, e))?;
        }
        write_csv(path, w)
    }

    /// Writes the skipped items (`id, what, reason`) as CSV, atomically.
    pub fn write_skips(&self, path: &Path) -> Result<()> {
        let mut w = csv::Writer::from_writer(Vec::new());
        for s in &self.skips {
            w.serialize(s).map_err(|e| csv_error(path, e))?;
        }
        write_csv(path, w)
    }
}

fn csv_error(path: &Path, e: csv::Error) -> DataError {
    DataError::Table {
        file: path.to_path_buf(),
        message: e.to_string(),
    }
}

fn write_csv(path: &Path, w: csv::Writer<Vec<u8>>) -> Result<()> {
    let bytes = w.into_inner().map_err(|e| DataError::Table {
        file: path.to_path_buf(),
        message: e.to_string(),
    })?;
    motion::io::write_atomic(path, &bytes)?;
    Ok(())
}

fn load_clip(layout: &Layout, id: &str, config: &ReaderConfig) -> Result<ClipOutcome> {
    let skip = |what: &Path, reason: String| Skip {
        id: id.to_string(),
        what: what.display().to_string(),
        reason,
    };
    let vec_path = layout.file(NEW_JOINT_VECS_DIR, id, "npy");
    let text_path = layout.file(TEXTS_DIR, id, "txt");
    if !vec_path.is_file() {
        return Ok(ClipOutcome::Skipped(vec![skip(
            &vec_path,
            "listed in the split but the file is missing".into(),
        )]));
    }
    if !text_path.is_file() {
        return Ok(ClipOutcome::Skipped(vec![skip(
            &text_path,
            "caption file is missing".into(),
        )]));
    }
    let features = match read_features(&vec_path) {
        Ok(f) => f,
        Err(e) => return Ok(ClipOutcome::Skipped(vec![skip(&vec_path, e.to_string())])),
    };
    if let Some(t) = features
        .iter()
        .position(|r| r.iter().any(|v| !v.is_finite()))
    {
        return Ok(ClipOutcome::Skipped(vec![skip(
            &vec_path,
            format!("frame {t} is not finite"),
        )]));
    }
    let lines = read_caption_file(&text_path)?;
    let total = features.len();
    let mut skips = Vec::new();
    let mut segments: Vec<Segment> = Vec::new();
    for (index, line) in lines.into_iter().enumerate() {
        let at = || format!("{}:{}", text_path.display(), line.line);
        let Some(action_word) = line.action_word() else {
            skips.push(Skip {
                id: id.into(),
                what: at(),
                reason: "no token tagged VERB".into(),
            });
            continue;
        };
        let (start, end) = match line.frames() {
            None => (0, total),
            Some((s, _)) if line.start >= line.end => {
                skips.push(Skip {
                    id: id.into(),
                    what: at(),
                    reason: format!(
                        "start {} s is not before end {} s (frame {s})",
                        line.start, line.end
                    ),
                });
                continue;
            }
            Some((s, e)) => (s.min(total), e.min(total)),
        };
        let frames = end - start;
        if frames < config.min_frames || frames > config.max_frames {
            skips.push(Skip {
                id: id.into(),
                what: at(),
                reason: format!(
                    "{frames} frames [{start}, {end}) outside {}..={}",
                    config.min_frames, config.max_frames
                ),
            });
            continue;
        }
        let caption = Caption {
            index,
            line,
            action_word,
        };
        match segments
            .iter_mut()
            .find(|s| s.start == start && s.end == end)
        {
            Some(s) => s.captions.push(caption),
            None => segments.push(Segment {
                name: if (start, end) == (0, total) {
                    id.to_string()
                } else {
                    format!("{id}:{start}-{end}")
                },
                motion: 0,
                start,
                end,
                captions: vec![caption],
            }),
        }
    }
    segments.sort_by_key(|s| (s.start, s.end));
    if segments.is_empty() {
        skips.push(skip(&vec_path, "no segment kept".into()));
        return Ok(ClipOutcome::Skipped(skips));
    }
    Ok(ClipOutcome::Kept(
        MotionClip {
            id: id.to_string(),
            features,
        },
        segments,
        skips,
    ))
}
