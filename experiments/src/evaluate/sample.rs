//! `s2a sample`: text-to-motion generation with a trained MLD run, written as features and
//! joints `.npy` plus a skeleton filmstrip.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use burn::prelude::*;
use render::FilmstripRow;

use crate::shared::artifacts::MldRun;
use crate::shared::generation::text_to_motion;
use crate::shared::poses::poses;

/// `s2a sample` arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct SampleArgs {
    /// A `train-mld` run directory.
    #[arg(long)]
    pub run: PathBuf,
    /// Action words, e.g. `kick jump` (each gives `--count` motions of "a person [word]").
    #[arg(required = true)]
    pub words: Vec<String>,
    /// Frames per motion (20 fps).
    #[arg(long, default_value_t = 40)]
    pub frames: usize,
    /// Motions per word.
    #[arg(long, default_value_t = 1)]
    pub count: usize,
    /// Seed of the initial noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Guidance scale, overriding the run's `diffusion.guidance`.
    #[arg(long)]
    pub guidance: Option<f64>,
    /// DDIM steps, overriding the run's `diffusion.sample_steps`.
    #[arg(long)]
    pub steps: Option<usize>,
    /// DDIM η, overriding the run's `diffusion.eta` (0: deterministic; > 0 draws step noise
    /// from the seeded generator).
    #[arg(long)]
    pub eta: Option<f64>,
    /// Precomputed text embeddings `(N, D)` (.npy) with `FILE.txt` beside it naming their texts,
    /// one per line ("a person [word]" of each action word, and an empty line for the empty
    /// prompt): read instead of running the run's text encoder.
    #[arg(long, value_name = "FILE.npy")]
    pub text_embeddings: Option<PathBuf>,
}

impl SampleArgs {
    /// Runs `s2a sample`.
    pub fn run(&self) -> Result<()> {
        if self.count == 0 {
            bail!("--count must be at least 1");
        }
        let mut g = MldRun::load_with(&self.run, &self.words, self.text_embeddings.as_deref())?;
        let max = g.vae.max_frames();
        if self.frames == 0 || self.frames > max {
            bail!(
                "--frames {} must be in 1..={max} (the VAE's positions)",
                self.frames
            );
        }
        if let Some(w) = self.guidance {
            g.diffusion.guidance = w;
        }
        if let Some(s) = self.steps {
            g.diffusion.sample_steps = s;
        }
        if let Some(eta) = self.eta {
            g.diffusion.eta = eta;
        }
        g.diffusion.validate()?;
        std::fs::create_dir_all(&self.out)
            .with_context(|| format!("{}: cannot create", self.out.display()))?;
        let words: Vec<String> = self
            .words
            .iter()
            .flat_map(|w| std::iter::repeat_n(w.clone(), self.count))
            .collect();
        let (features, joints) = text_to_motion(&g, &words, self.frames, self.seed)?;
        let features = g.norm.denormalize(features);
        let mut rows = Vec::new();
        for (b, w) in words.iter().enumerate() {
            let i = b % self.count;
            let stem = format!("{w}_{i:02}");
            let f: Vec<f32> = features
                .clone()
                .slice(s![b..b + 1, .., ..])
                .into_data()
                .try_to_vec::<f32>()
                .map_err(|e| anyhow::anyhow!("{e:?}"))?;
            let p = poses(&joints, b, self.frames)?;
            let flat: Vec<f32> = p.iter().flatten().flatten().copied().collect();
            let fpath = self.out.join(format!("{stem}.features.npy"));
            motion::io::write_npy(&fpath, &[self.frames, motion::FEATURE_DIM], &f)?;
            let jpath = self.out.join(format!("{stem}.joints.npy"));
            motion::io::write_npy(&jpath, &[self.frames, 22, 3], &flat)?;
            rows.push(FilmstripRow {
                label: format!("{} #{i}", data::captions::simplified_text(w)),
                joints: p,
            });
        }
        let png = self.out.join("filmstrip.png");
        render::filmstrip(&rows, 8, &png)?;
        println!(
            "sample: {} motions of {} frames (guidance {}, {} DDIM steps) → {}",
            words.len(),
            self.frames,
            g.diffusion.guidance,
            g.diffusion.sample_steps,
            self.out.display()
        );
        Ok(())
    }
}
