//! `synth`: a procedural mini-HumanML3D. Writes `joints/*.npy` (raw positions, `(T, 22, 3)`,
//! 20 fps, y up, metres), `texts/*.txt` (HumanML3D caption lines), `train/val/test/train_val/all.txt`,
//! an `index.csv` manifest and `keyposes.csv` (the ground-truth key frame of every caption), deterministically from a seed, so that `prepare` and every
//! later stage treat it as they would the real dataset.
//!
//! Motions are built from joint-angle curves and foot targets on the HumanML3D target skeleton
//! (scaled per clip): see [`actions`] for the library, [`rig`] for the body and [`feet`] for
//! footsteps.

pub mod actions;
pub mod captions;
pub mod feet;
pub mod rig;

use std::path::PathBuf;

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use motion::io::{write_atomic, write_joints};
use motion::skeleton::Pose;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;

use actions::{ACTIONS, Action, FPS, Start};
use data::captions::parse_caption_line;
use data::keypose::{KEYPOSE_FILE, KeyposeRow, KeyposeTable};
use data::layout::{JOINTS_DIR, Layout, TEXTS_DIR};
use rig::{Body, build_pose};

/// Shortest and longest clip, in frames (2 s and 8 s).
pub const FRAME_RANGE: (usize, usize) = (40, 160);

/// Settings of one `synth` run.
#[derive(Debug, Clone)]
pub struct SynthOptions {
    /// Output dataset root.
    pub out: PathBuf,
    /// Number of clips.
    pub clips: usize,
    /// Seed of every random choice.
    pub seed: u64,
    /// Show a progress bar.
    pub progress: bool,
}

/// One generated clip.
#[derive(Debug, Clone)]
pub struct Clip {
    /// What it shows.
    pub action: Action,
    /// 0 left, 1 right, for one-sided actions.
    pub side: Option<usize>,
    /// Uniform body size relative to the target skeleton.
    pub body_size: f32,
    /// Joint positions, `[T][22][3]`.
    pub joints: Vec<Pose>,
    /// Whether the left and right foot are planted, per frame.
    pub planted: Vec<[bool; 2]>,
    /// The parameters drawn, in draw order.
    pub params: Vec<(&'static str, f32)>,
    /// Ground-truth key frame and the action's window `[start, end)`, in frames; both lie within
    /// the first `T − 1` frames, the ones `prepare` turns into features.
    pub key: (usize, (usize, usize)),
    /// For a composite (walk then jump, walk then turn), the frame its second action starts on.
    pub second_action: Option<usize>,
}

/// Generates clip `index` of the set seeded by `seed`: action `ACTIONS[index % 19]`, all random
/// choices from the generator's stream `index`, so clips do not depend on thread scheduling.
pub fn generate(seed: u64, index: usize) -> Clip {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(index as u64);
    let action = ACTIONS[index % ACTIONS.len()];
    let body_size = rng.random_range(0.94..1.06);
    let start = Start {
        xz: [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)],
        heading: rng.random_range(-std::f32::consts::PI..std::f32::consts::PI),
    };
    let side = action.sided().then(|| rng.random_range(0..2usize));
    let body = Body::new(body_size);
    let second_action = action.second_action_frame(&body, &mut rng.clone(), start);
    let mut segment = action.generate(&body, &mut rng, start, side.unwrap_or(1));
    segment.frames.truncate(FRAME_RANGE.1);
    let last = *segment.frames.last().expect("every action makes frames");
    segment
        .frames
        .resize(segment.frames.len().max(FRAME_RANGE.0), last);
    let joints = segment
        .frames
        .iter()
        .map(|spec| build_pose(&body, spec))
        .collect();
    let planted = segment
        .frames
        .iter()
        .map(|s| [s.feet[0].planted, s.feet[1].planted])
        .collect();
    let key = segment.key.frames(segment.frames.len() - 1);
    Clip {
        action,
        side,
        body_size,
        joints,
        planted,
        params: segment.params,
        key,
        second_action: second_action.filter(|&f| f + 1 < segment.frames.len()),
    }
}

/// Split of clip `index`: within each action, ranks cycle through 20 slots, 16 train (80 %),
/// 1 val (5 %) and 3 test (15 %); val and test slots come early (ranks 1, 3, 7), so every
/// action is in every split once the set holds 8 clips per action.
pub fn split_of(index: usize) -> &'static str {
    match (index / ACTIONS.len()) % 20 {
        1 | 7 | 13 => "test",
        3 => "val",
        _ => "train",
    }
}

/// One row of `index.csv`.
#[derive(Debug, Clone, Serialize)]
struct IndexRow {
    id: String,
    action: &'static str,
    word: &'static str,
    caption: String,
    frames: usize,
    seconds: f32,
    split: &'static str,
    side: &'static str,
    body_size: f32,
    start_x: f32,
    start_z: f32,
    key_frame: usize,
    params: String,
}

/// Writes `opts.clips` clips under `opts.out`; returns their ids.
pub fn synth(opts: &SynthOptions) -> Result<Vec<String>> {
    let layout = Layout::new(&opts.out);
    for dir in [JOINTS_DIR, TEXTS_DIR] {
        let d = layout.dir(dir);
        std::fs::create_dir_all(&d).with_context(|| format!("{}: cannot create", d.display()))?;
    }
    let bar = if opts.progress {
        ProgressBar::new(opts.clips as u64)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(ProgressStyle::with_template(
        "synth {bar:40} {pos}/{len} clips  {per_sec}  ETA {eta}",
    )?);
    let rows: Vec<(IndexRow, Vec<KeyposeRow>)> = (0..opts.clips)
        .into_par_iter()
        .map(|i| -> Result<(IndexRow, Vec<KeyposeRow>)> {
            let id = format!("{i:06}");
            let clip = generate(opts.seed, i);
            write_joints(&layout.file(JOINTS_DIR, &id, "npy"), &clip.joints)?;
            let lines = captions::caption_lines(clip.action, clip.side.unwrap_or(1));
            let text: String = lines.iter().map(|l| format!("{l}\n")).collect();
            let text_path = layout.file(TEXTS_DIR, &id, "txt");
            write_atomic(&text_path, text.as_bytes())?;
            let (key_frame, window) = clip.key;
            let keyposes = lines
                .iter()
                .enumerate()
                .map(|(k, l)| -> Result<KeyposeRow> {
                    let line = parse_caption_line(l, &text_path, k + 1)?;
                    Ok(KeyposeRow {
                        id: id.clone(),
                        caption_index: k,
                        action_word: line.action_word().unwrap_or_default(),
                        frames: key_frame.to_string(),
                        window_start: window.0,
                        window_end: window.1,
                    })
                })
                .collect::<Result<_>>()?;
            bar.inc(1);
            let row = IndexRow {
                id,
                action: clip.action.name(),
                word: clip.action.word(),
                caption: lines[0].split('#').next().unwrap_or_default().to_string(),
                frames: clip.joints.len(),
                seconds: clip.joints.len() as f32 / FPS,
                split: split_of(i),
                side: match clip.side {
                    Some(0) => "left",
                    Some(_) => "right",
                    None => "",
                },
                body_size: clip.body_size,
                start_x: clip.joints[0][0][0],
                start_z: clip.joints[0][0][2],
                key_frame,
                params: clip
                    .params
                    .iter()
                    .map(|(k, v)| format!("{k}={v:.4}"))
                    .collect::<Vec<_>>()
                    .join(";"),
            };
            Ok((row, keyposes))
        })
        .collect::<Result<_>>()?;
    bar.finish_and_clear();
    let (rows, keyposes): (Vec<IndexRow>, Vec<Vec<KeyposeRow>>) = rows.into_iter().unzip();
    KeyposeTable::write(&layout.path(KEYPOSE_FILE), &keyposes.concat())?;
    write_splits(&layout, &rows)?;
    let mut w = csv::Writer::from_writer(Vec::new());
    rows.iter().try_for_each(|r| w.serialize(r))?;
    write_atomic(
        &layout.path("index.csv"),
        &w.into_inner()
            .map_err(|e| anyhow::anyhow!("index.csv: {e}"))?,
    )?;
    Ok(rows.into_iter().map(|r| r.id).collect())
}

/// Draws the first clip of each action of the set (`seed`, `clips`) as a PNG filmstrip.
pub fn preview(seed: u64, clips: usize, path: &std::path::Path) -> Result<()> {
    let rows: Vec<render::FilmstripRow> = (0..clips.min(ACTIONS.len()))
        .map(|i| {
            let clip = generate(seed, i);
            let side = match clip.side {
                Some(0) => " (left)",
                Some(_) => " (right)",
                None => "",
            };
            render::FilmstripRow {
                label: format!("{}{side}", clip.action.name().replace('_', " ")),
                joints: clip.joints,
            }
        })
        .collect();
    render::filmstrip(&rows, 8, path)
}

fn write_splits(layout: &Layout, rows: &[IndexRow]) -> Result<()> {
    let list = |keep: &dyn Fn(&str) -> bool| -> String {
        rows.iter()
            .filter(|r| keep(r.split))
            .map(|r| format!("{}\n", r.id))
            .collect()
    };
    let files: [(&str, String); 5] = [
        ("train.txt", list(&|s| s == "train")),
        ("val.txt", list(&|s| s == "val")),
        ("test.txt", list(&|s| s == "test")),
        ("train_val.txt", list(&|s| s != "test")),
        ("all.txt", list(&|_| true)),
    ];
    for (name, text) in files {
        write_atomic(&layout.path(name), text.as_bytes())?;
    }
    Ok(())
}
