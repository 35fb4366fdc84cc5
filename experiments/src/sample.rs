//! Text-to-motion generation with the trained MLD: guided DDIM in latent space, VAE decoding,
//! and `s2a sample`, which writes features and joints as `.npy` plus a skeleton filmstrip.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use burn::prelude::*;
use burn::tensor::Distribution;
use model::diffusion::sample_latents;
use model::{Backend, Denoiser, DiffusionConfig, FeatureNorm, MotionVae};
use render::FilmstripRow;

use crate::config::ExperimentConfig;
use crate::recognition::Labelled;
use crate::stage::{poses, read_stats};
use crate::texts::TextTable;
use crate::train_mld::load_vae;

/// A trained text-to-motion generator.
pub struct Generator {
    /// The denoiser (evaluation mode).
    pub denoiser: Denoiser,
    /// The VAE (evaluation mode).
    pub vae: MotionVae,
    /// Sampler settings (steps, η, guidance).
    pub diffusion: DiffusionConfig,
    /// Action-word embeddings (and the empty prompt).
    pub texts: TextTable,
    /// Feature statistics of the training data.
    pub norm: FeatureNorm,
    /// Device.
    pub device: Device,
}

impl Generator {
    /// Loads the generator of a `train-mld` run; `words` are embedded (and cached in the run).
    pub fn load(run: &Path, words: &[String]) -> Result<Self> {
        let config = ExperimentConfig::read(&run.join("config.toml"))
            .with_context(|| format!("{}: not a train-mld run", run.display()))?;
        let device = Backend::from_env()?.device();
        let vae_run = crate::stage::linked_run(run, crate::stage::VAE_LINK)?;
        let (_, vae) = load_vae(&vae_run, &device)?;
        let file = run.join("checkpoint").join("model.bpk");
        if !file.exists() {
            bail!("{}: no denoiser checkpoint", file.display());
        }
        let texts = TextTable::load(&config.data.text_model, run, words)?;
        let mut dc = config.denoiser.clone();
        dc.text_dim = texts.dim;
        let denoiser = dc
            .init(&device)
            .try_load_file(&file)
            .with_context(|| format!("{}: cannot load the denoiser", file.display()))?
            .valid();
        let stats = read_stats(run)?;
        Ok(Self {
            denoiser,
            vae,
            diffusion: config.diffusion,
            texts,
            norm: FeatureNorm::new(&stats.mean, &stats.std, &device),
            device,
        })
    }

    /// Motions for `words` (one each) of `frames` frames from noise seeded by `seed`:
    /// normalised features `[B, T, 263]` and joints `[B, T, 22, 3]`.
    pub fn generate(
        &self,
        words: &[String],
        frames: usize,
        seed: u64,
    ) -> Result<(Tensor<3>, Tensor<4>)> {
        let b = words.len();
        let [k, d] = [
            self.denoiser.latent_tokens,
            self.vae.distribution_tokens.dims()[1],
        ];
        self.device.seed(seed);
        let z_t = Tensor::random([b, k, d], Distribution::Normal(0.0, 1.0), &self.device);
        let none = vec![false; b];
        let text = self.texts.batch(words, &none, &self.device)?;
        let ddim = self.diffusion.ddim();
        let eta = self.diffusion.eta;
        let device = self.device.clone();
        let z0 = sample_latents(
            &self.denoiser,
            &ddim,
            z_t,
            text,
            self.texts.empty(&self.device),
            self.diffusion.guidance,
            |_| {
                (eta > 0.0)
                    .then(|| Tensor::random([b, k, d], Distribution::Normal(0.0, 1.0), &device))
            },
        );
        let mask = Tensor::<2>::ones([b, frames], &self.device);
        let features = self.vae.decode(z0, mask);
        let joints = self.norm.joints(features.clone());
        Ok((features, joints))
    }
}

/// `per_word` motions of every word in `words`, labelled with it (batched by word).
pub fn generate_labelled(
    g: &Generator,
    words: &[String],
    per_word: usize,
    frames: usize,
    seed: u64,
) -> Result<Vec<Labelled>> {
    let mut out = Vec::new();
    for (i, w) in words.iter().enumerate() {
        let batch = vec![w.clone(); per_word];
        let (_, joints) = g.generate(&batch, frames, seed.wrapping_add(i as u64))?;
        for b in 0..per_word {
            out.push(Labelled {
                word: w.clone(),
                joints: poses(&joints, b, frames)?,
            });
        }
    }
    Ok(out)
}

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
}

impl SampleArgs {
    /// Runs `s2a sample`.
    pub fn run(&self) -> Result<()> {
        if self.count == 0 {
            bail!("--count must be at least 1");
        }
        let mut g = Generator::load(&self.run, &self.words)?;
        let max = g.vae.positions.dims()[0] - 2 * g.vae.latent_tokens;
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
        g.diffusion.validate().map_err(anyhow::Error::msg)?;
        std::fs::create_dir_all(&self.out)
            .with_context(|| format!("{}: cannot create", self.out.display()))?;
        let words: Vec<String> = self
            .words
            .iter()
            .flat_map(|w| std::iter::repeat_n(w.clone(), self.count))
            .collect();
        let (features, joints) = g.generate(&words, self.frames, self.seed)?;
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
