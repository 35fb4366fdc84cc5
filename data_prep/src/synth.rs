//! `synth`: writes a procedural dataset in the HumanML3D layout (`joints/`, `texts/`, split
//! files, `index.csv`), deterministic from a seed. It currently holds the walking family
//! (forward, backward, in a circle) built on [`crate::gait`].

use std::path::PathBuf;

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use motion::io::{write_atomic, write_joints};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;

use crate::gait::{FPS, GaitParams, walk};
use crate::layout::{JOINTS_DIR, Layout, TEXTS_DIR};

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

/// The kinds of walk this generator makes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Walk {
    Forward,
    Backward,
    Circle,
}

const WALKS: [Walk; 3] = [Walk::Forward, Walk::Backward, Walk::Circle];

/// One caption: the sentence and its `word/POS` tokens (lemmas for verbs and nouns).
struct Caption {
    text: &'static str,
    tokens: &'static str,
}

fn captions(kind: Walk) -> [Caption; 3] {
    match kind {
        Walk::Forward => [
            Caption { text: "a person walks forward.", tokens: "a/DET person/NOUN walk/VERB forward/ADV" },
            Caption {
                text: "someone walks straight ahead at a steady pace.",
                tokens: "someone/PRON walk/VERB straight/ADV ahead/ADV at/ADP a/DET steady/ADJ pace/NOUN",
            },
            Caption {
                text: "the person takes several steps forward.",
                tokens: "the/DET person/NOUN take/VERB several/ADJ step/NOUN forward/ADV",
            },
        ],
        Walk::Backward => [
            Caption { text: "a person walks backwards.", tokens: "a/DET person/NOUN walk/VERB backwards/ADV" },
            Caption {
                text: "someone walks backward slowly.",
                tokens: "someone/PRON walk/VERB backward/ADV slowly/ADV",
            },
            Caption {
                text: "the person steps back several times.",
                tokens: "the/DET person/NOUN step/VERB back/ADV several/ADJ time/NOUN",
            },
        ],
        Walk::Circle => [
            Caption { text: "a person walks in a circle.", tokens: "a/DET person/NOUN walk/VERB in/ADP a/DET circle/NOUN" },
            Caption {
                text: "someone walks around in a circular path.",
                tokens: "someone/PRON walk/VERB around/ADV in/ADP a/DET circular/ADJ path/NOUN",
            },
            Caption {
                text: "the person walks along a curve.",
                tokens: "the/DET person/NOUN walk/VERB along/ADP a/DET curve/NOUN",
            },
        ],
    }
}

fn action_name(kind: Walk) -> &'static str {
    match kind {
        Walk::Forward => "walk forward",
        Walk::Backward => "walk backward",
        Walk::Circle => "walk in a circle",
    }
}

/// One row of `index.csv`.
#[derive(Debug, Clone, Serialize)]
struct IndexRow {
    id: String,
    action: &'static str,
    caption: &'static str,
    frames: usize,
    split: &'static str,
    cycle_hz: f32,
    hip_amplitude: f32,
    knee_amplitude: f32,
    arm_amplitude: f32,
    direction: f32,
    heading: f32,
    turn_rate: f32,
    body_scale: f32,
    phase: f32,
}

/// Draws the parameters of clip `index` from its own stream of the seeded generator, so the
/// result does not depend on thread scheduling.
fn draw(seed: u64, index: usize) -> (Walk, GaitParams) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(index as u64);
    let kind = WALKS[index % WALKS.len()];
    let seconds = rng.random_range(2.0f32..8.0);
    let params = GaitParams {
        frames: (seconds * FPS).round() as usize,
        cycle_hz: rng.random_range(0.75..1.05),
        hip_amplitude: rng.random_range(0.32..0.48),
        knee_amplitude: rng.random_range(0.7..1.05),
        arm_amplitude: rng.random_range(0.2..0.45),
        direction: if kind == Walk::Backward { -1.0 } else { 1.0 },
        heading: rng.random_range(-std::f32::consts::PI..std::f32::consts::PI),
        turn_rate: match kind {
            Walk::Circle => rng.random_range(0.5f32..1.0) * if rng.random_bool(0.5) { 1.0 } else { -1.0 },
            _ => 0.0,
        },
        body_scale: rng.random_range(0.92..1.08),
        phase: rng.random_range(0.0..std::f32::consts::TAU),
    };
    (kind, params)
}

/// Split of clip `index`: within each kind, ranks cycle through 20 slots, 16 train (80 %),
/// 1 val (5 %) and 3 test (15 %), so every kind is in every split once it has 18 clips.
fn split_of(index: usize) -> &'static str {
    match (index / WALKS.len()) % 20 {
        0..=15 => "train",
        16 => "val",
        _ => "test",
    }
}

/// Writes `clips` clips under `out`; returns the ids.
pub fn synth(opts: &SynthOptions) -> Result<Vec<String>> {
    let layout = Layout::new(&opts.out);
    for dir in [JOINTS_DIR, TEXTS_DIR] {
        let d = layout.dir(dir);
        std::fs::create_dir_all(&d).with_context(|| format!("{}: cannot create", d.display()))?;
    }
    let bar = if opts.progress { ProgressBar::new(opts.clips as u64) } else { ProgressBar::hidden() };
    bar.set_style(ProgressStyle::with_template("synth {bar:40} {pos}/{len} clips  {per_sec}  ETA {eta}")?);
    let rows: Vec<IndexRow> = (0..opts.clips)
        .into_par_iter()
        .map(|i| -> Result<IndexRow> {
            let id = format!("{i:06}");
            let (kind, p) = draw(opts.seed, i);
            write_joints(&layout.file(JOINTS_DIR, &id, "npy"), &walk(&p))?;
            let caps = captions(kind);
            let text: String = caps.iter().map(|c| format!("{}#{}#0.0#0.0\n", c.text, c.tokens)).collect();
            write_atomic(&layout.file(TEXTS_DIR, &id, "txt"), text.as_bytes())?;
            bar.inc(1);
            Ok(IndexRow {
                id,
                action: action_name(kind),
                caption: caps[0].text,
                frames: p.frames,
                split: split_of(i),
                cycle_hz: p.cycle_hz,
                hip_amplitude: p.hip_amplitude,
                knee_amplitude: p.knee_amplitude,
                arm_amplitude: p.arm_amplitude,
                direction: p.direction,
                heading: p.heading,
                turn_rate: p.turn_rate,
                body_scale: p.body_scale,
                phase: p.phase,
            })
        })
        .collect::<Result<_>>()?;
    bar.finish_and_clear();
    write_splits(&layout, &rows)?;
    let mut w = csv::Writer::from_writer(Vec::new());
    rows.iter().try_for_each(|r| w.serialize(r))?;
    write_atomic(&layout.path("index.csv"), &w.into_inner().map_err(|e| anyhow::anyhow!("index.csv: {e}"))?)?;
    Ok(rows.into_iter().map(|r| r.id).collect())
}

fn write_splits(layout: &Layout, rows: &[IndexRow]) -> Result<()> {
    let list = |keep: &dyn Fn(&str) -> bool| -> String {
        rows.iter().filter(|r| keep(r.split)).map(|r| format!("{}\n", r.id)).collect()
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
