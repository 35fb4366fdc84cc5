//! Command-line arguments of the data-preparation commands, shared by the standalone binaries
//! (`prepare`, `synth`) and the `s2a` front door.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;

use crate::inspect::{InspectOptions, config_or_default, inspect};
use crate::prepare::{PrepareOptions, prepare};
use crate::synth::{SynthOptions, synth};

/// `prepare ROOT`: HumanML3D joints → features, in place.
#[derive(Debug, Clone, Args)]
pub struct PrepareArgs {
    /// Dataset root holding `joints/*.npy` (T, 22, 3), `texts/` and split files.
    pub root: PathBuf,
    /// Also write left/right mirrored clips (`M<id>`), captions and split entries.
    #[arg(long)]
    pub mirror: bool,
    /// Foot-contact threshold on the squared per-frame displacement (m²).
    #[arg(long, default_value_t = motion::FEET_THRESHOLD)]
    pub feet_threshold: f32,
    /// Skip clips with fewer raw frames.
    #[arg(long, default_value_t = 2)]
    pub min_frames: usize,
    /// Reprocess clips whose outputs already exist.
    #[arg(long)]
    pub force: bool,
    /// Target skeleton offsets as a (22, 3) .npy (default: HumanML3D's target skeleton).
    #[arg(long)]
    pub target_offsets: Option<PathBuf>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

impl PrepareArgs {
    /// Runs `prepare` and prints its summary; errors when no clip could be processed.
    pub fn run(&self) -> Result<()> {
        let opts = PrepareOptions {
            root: self.root.clone(),
            mirror: self.mirror,
            feet_threshold: self.feet_threshold,
            min_frames: self.min_frames,
            force: self.force,
            target_offsets: self.target_offsets.clone(),
            threads: self.threads,
            progress: true,
        };
        let started = std::time::Instant::now();
        let summary = prepare(&opts)?;
        let skipped = summary.skipped();
        println!(
            "prepare {}: {} processed, {} already done, {} skipped; Mean/Std over {} frames ({:.1} s)",
            self.root.display(),
            summary.processed(),
            summary.already_done(),
            skipped.len(),
            summary.stats_rows,
            started.elapsed().as_secs_f64()
        );
        for (id, reason) in &skipped {
            println!("  skipped {id}: {reason}");
        }
        for (split, id) in &summary.missing_in_splits {
            println!("  {split} lists {id}, which has no joints file");
        }
        Ok(())
    }
}

/// `synth --out DIR --clips N --seed S`: a procedural dataset in the HumanML3D layout.
#[derive(Debug, Clone, Args)]
pub struct SynthArgs {
    /// Output dataset root.
    #[arg(long)]
    pub out: PathBuf,
    /// Number of clips.
    #[arg(long, default_value_t = 200)]
    pub clips: usize,
    /// Random seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Also draw a PNG filmstrip of the first clip of each action.
    #[arg(long)]
    pub preview: Option<PathBuf>,
}

impl SynthArgs {
    /// Writes the dataset and prints where.
    pub fn run(&self) -> Result<()> {
        let started = std::time::Instant::now();
        let ids = synth(&SynthOptions {
            out: self.out.clone(),
            clips: self.clips,
            seed: self.seed,
            progress: true,
        })?;
        println!(
            "synth: {} clips in {} (seed {}, {:.1} s)",
            ids.len(),
            self.out.display(),
            self.seed,
            started.elapsed().as_secs_f64()
        );
        if let Some(path) = &self.preview {
            crate::synth::preview(self.seed, self.clips, path)?;
            println!("synth: preview filmstrip in {}", path.display());
        }
        Ok(())
    }
}

/// `dataset ROOT`: load a split as training does; write its manifest, skips and a picture of
/// the 2D conditions before and after augmentation.
#[derive(Debug, Clone, Args)]
pub struct DatasetArgs {
    /// Prepared dataset root (`new_joint_vecs/`, `texts/`, `Mean.npy`, `Std.npy`, split files).
    pub root: PathBuf,
    /// Split to load (`<root>/<split>.txt`).
    #[arg(long, default_value = "train")]
    pub split: String,
    /// Output folder (default: the root).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Samples drawn in the picture.
    #[arg(long, default_value_t = 6)]
    pub samples: usize,
    /// Seed of the drawn conditions.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// TOML with `[reader]` and `[conditions]` sections (default: the paper's settings).
    #[arg(long)]
    pub config: Option<PathBuf>,
}

impl DatasetArgs {
    /// Runs `dataset` and prints its summary.
    pub fn run(&self) -> Result<()> {
        let summary = inspect(&InspectOptions {
            root: self.root.clone(),
            split: self.split.clone(),
            out: self.out.clone().unwrap_or_else(|| self.root.clone()),
            samples: self.samples,
            seed: self.seed,
            config: config_or_default(self.config.as_deref())?,
        })?;
        println!(
            "dataset {} [{}]: {} segments from {} motions, {} keypose-table rows, {} skipped",
            self.root.display(),
            self.split,
            summary.segments,
            summary.motions,
            summary.keyposes,
            summary.skips.values().sum::<usize>()
        );
        for (reason, n) in &summary.skips {
            println!("  {n:>6} × {reason}");
        }
        for path in &summary.written {
            println!("  wrote {}", path.display());
        }
        Ok(())
    }
}

/// `embed --out FILE.npy TEXT...`: embeddings of the default (or `--model`) text encoder; or
/// `embed --dataset ROOT`: fill a dataset's embedding cache.
#[derive(Debug, Clone, Args)]
pub struct EmbedArgs {
    /// Output `.npy`, `(n, D)` float32, rows in input order.
    #[arg(long, required_unless_present = "dataset")]
    pub out: Option<PathBuf>,
    /// Texts to embed.
    pub texts: Vec<String>,
    /// Also read texts from this file, one per line.
    #[arg(long)]
    pub from: Option<PathBuf>,
    /// Model folder (BERT sentence-transformer, CLIP text or sentence-T5; default:
    /// models/all-MiniLM-L6-v2 from scripts/fetch_models.sh).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Fill the embedding cache of this prepared dataset instead.
    #[arg(long, conflicts_with_all = ["out", "texts", "from"])]
    pub dataset: Option<PathBuf>,
    /// Split whose texts the cache gets (with --dataset).
    #[arg(long, default_value = "all")]
    pub split: String,
    /// Cache the full captions too, not only "a person [action word]" (with --dataset).
    #[arg(long)]
    pub captions: bool,
}

impl EmbedArgs {
    /// Runs `embed` and prints what it wrote.
    pub fn run(&self) -> Result<()> {
        let started = std::time::Instant::now();
        let encoder = crate::embed::encoder(self.model.as_deref())?;
        if let Some(root) = &self.dataset {
            let r =
                crate::embed::embed_dataset(encoder.as_ref(), root, &self.split, self.captions)?;
            println!(
                "embed {} [{}]: {} distinct texts, {} encoded now, {}-dim, cache {} ({:.1} s)",
                root.display(),
                self.split,
                r.texts,
                r.encoded,
                r.dim,
                r.cache.display(),
                started.elapsed().as_secs_f64()
            );
            return Ok(());
        }
        let mut texts = self.texts.clone();
        if let Some(f) = &self.from {
            let body = std::fs::read_to_string(f)
                .with_context(|| format!("{}: cannot read", f.display()))?;
            texts.extend(body.lines().map(str::to_string));
        }
        let Some(out) = self.out.as_ref() else {
            anyhow::bail!("embed: give --out FILE.npy (or --dataset ROOT)");
        };
        crate::embed::embed_texts(encoder.as_ref(), &texts, out)?;
        println!(
            "embed: {} texts → {} ({}-dim, {}, {:.2} s)",
            texts.len(),
            out.display(),
            encoder.dim(),
            encoder.name(),
            started.elapsed().as_secs_f64()
        );
        Ok(())
    }
}
