//! `dataset ROOT`: loads one split the way training does and shows what it holds: a segment
//! manifest, the skipped items with reasons, and a picture of the 2D conditions of a few samples
//! before and after augmentation.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context, Result};
use data::batcher::item_rng;
use data::conditions::{ConditionItem, View2d, build_item};
use data::{DataConfig, KeyposeTable, MotionDataset};
use render::{Panel2d, sheet_2d};

/// Settings of one `dataset` run.
#[derive(Debug, Clone)]
pub struct InspectOptions {
    /// Dataset root.
    pub root: PathBuf,
    /// Split name.
    pub split: String,
    /// Output folder for `manifest_<split>.csv`, `skips_<split>.csv`, `conditions_<split>.png`.
    pub out: PathBuf,
    /// Samples in the picture (one per action word while there are new words).
    pub samples: usize,
    /// Seed of the drawn conditions.
    pub seed: u64,
    /// Reader and condition settings.
    pub config: DataConfig,
}

/// What `dataset` found.
#[derive(Debug, Clone)]
pub struct InspectSummary {
    /// Kept segments.
    pub segments: usize,
    /// Distinct motions.
    pub motions: usize,
    /// Skips counted by reason (numbers in the reason replaced by `#`).
    pub skips: BTreeMap<String, usize>,
    /// Rows of the keypose table (0 without one).
    pub keyposes: usize,
    /// Files written.
    pub written: Vec<PathBuf>,
}

fn reason_class(reason: &str) -> String {
    let mut out = String::new();
    let mut in_number = false;
    for c in reason.chars() {
        if c.is_ascii_digit() || (in_number && c == '.') {
            if !in_number {
                out.push('#');
            }
            in_number = true;
        } else {
            in_number = false;
            out.push(c);
        }
    }
    out
}

/// The panel of a view: the keypose placed at the projected pelvis of its frame, and the
/// controlled joints' trajectories.
fn panel(title: String, item: &ConditionItem, view: &View2d, clean: bool) -> Panel2d {
    let (keypose, trajectory) = if clean {
        (view.keypose_clean, &view.trajectory_clean)
    } else {
        (view.keypose, &view.trajectory)
    };
    let kf = item.conditions.keypose_frame;
    Panel2d {
        title,
        keypose,
        keypose_at: trajectory[kf][0],
        trajectories: item
            .spec
            .trajectory
            .iter()
            .map(|(j, frames)| (*j, frames.iter().map(|&f| trajectory[f][*j]).collect()))
            .collect(),
        motion: Vec::new(),
    }
}

/// Loads the split, writes the manifest, the skips and the picture, and summarises.
pub fn inspect(opts: &InspectOptions) -> Result<InspectSummary> {
    std::fs::create_dir_all(&opts.out)
        .with_context(|| format!("{}: cannot create", opts.out.display()))?;
    let mut reader = opts.config.reader.clone();
    reader.progress = true;
    let data = MotionDataset::load(&opts.root, &opts.split, &reader)?;
    let keyposes = KeyposeTable::of_root(&opts.root)?;
    let manifest = opts.out.join(format!("manifest_{}.csv", opts.split));
    let skips_path = opts.out.join(format!("skips_{}.csv", opts.split));
    data.write_manifest(&manifest)?;
    data.write_skips(&skips_path)?;
    let mut skips = BTreeMap::new();
    for s in &data.skips {
        *skips.entry(reason_class(&s.reason)).or_insert(0) += 1;
    }
    let mut written = vec![manifest, skips_path];

    // one sample per action word first, then the rest in order
    let config = &opts.config.conditions;
    let mut chosen: Vec<usize> = Vec::new();
    let mut words = std::collections::HashSet::new();
    for (i, s) in data.segments.iter().enumerate() {
        if s.frames() >= config.min_frames() && words.insert(s.captions[0].action_word.clone()) {
            chosen.push(i);
        }
    }
    chosen.truncate(opts.samples);
    let data = Arc::new(data);
    let rows = chosen
        .iter()
        .map(|&seg| -> Result<Vec<Panel2d>> {
            let draw = |epoch: u64| {
                let mut rng = item_rng(opts.seed, epoch, seg);
                build_item(config, &data, &keyposes, seg, None, false, &mut rng)
            };
            let (a, b) = (draw(0)?, draw(1)?);
            let cam = |v: &View2d| {
                format!(
                    "p{:.0}° y{:.0}° s{:.2}",
                    v.camera.pitch.to_degrees(),
                    v.camera.yaw.to_degrees(),
                    v.camera.scale
                )
            };
            Ok(vec![
                panel(format!("{}: clean", a.action_word), &a, &a.view, true),
                panel(format!("augmented {}", cam(&a.view)), &a, &a.view, false),
                panel(format!("{}: clean", b.action_word), &b, &b.view, true),
                panel(format!("augmented {}", cam(&b.view)), &b, &b.view, false),
            ])
        })
        .collect::<Result<Vec<_>>>()?;
    if !rows.is_empty() {
        let png = opts.out.join(format!("conditions_{}.png", opts.split));
        sheet_2d(&rows, &png)?;
        written.push(png);
    }
    Ok(InspectSummary {
        segments: data.segments.len(),
        motions: data.motions.len(),
        skips,
        keyposes: keyposes.len(),
        written,
    })
}

/// The data configuration in `path`, or the paper's defaults without one.
pub fn config_or_default(path: Option<&Path>) -> Result<DataConfig> {
    Ok(match path {
        Some(p) => DataConfig::read(p)?,
        None => DataConfig::default(),
    })
}
