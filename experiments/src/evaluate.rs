//! 3D-conditioned generation and its condition errors: guided DDIM with the controlled
//! denoiser (the text and the conditions guided, by default both at the MLD's scale), then the
//! keypose MPJPE-3D (root-relative, on the keypose frame) and the trajectory Avg.Err-3D (on the
//! controlled joints and frames), in metres, against the ground truth of the window.

use burn::prelude::*;
use burn::tensor::Distribution;
use data::ConditionBatch;
use model::diffusion::guide;
use model::{Conditions, ControlledDenoiser, Ddim, DiffusionConfig, FeatureNorm, MotionVae};
use serde::Serialize;

use crate::texts::TextTable;
use crate::train_control::conditions;

/// How classifier-free guidance treats the controlled generator's conditions `c`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ControlGuidance {
    /// Text and conditions guided by their own scales:
    /// `ε = ε(∅) + w (ε(a) − ε(∅)) + w_c (ε(a, c) − ε(a))`, with the frozen denoiser for
    /// `ε(∅)` and `ε(a)`. `w_c = w` is the official sampler, `ε(∅) + w (ε(a, c) − ε(∅))` (two
    /// passes instead of three), and the paper's Eq. (cfg) on a text-guided base prediction.
    Separate {
        /// `w_c`.
        conditions: f64,
    },
    /// The control in both halves: `ε = ε(∅, c) + w (ε(a, c) − ε(∅, c))`, so that `w` scales
    /// the text alone and the conditions act at scale 1.
    Both,
}

/// What drives the denoising.
pub enum Driver<'a> {
    /// The controlled generator, guided as named.
    Controlled(&'a ControlledDenoiser, ControlGuidance),
    /// Its frozen denoiser alone with text guidance (the "MLD without control" row).
    Uncontrolled(&'a ControlledDenoiser),
}

impl Driver<'_> {
    /// The generator behind the driver.
    pub fn model(&self) -> &ControlledDenoiser {
        match self {
            Driver::Controlled(m, _) | Driver::Uncontrolled(m) => m,
        }
    }
}

/// Guided DDIM from the noise `z` `[B, k, d]` with `text` and `empty` `[B, D]` under the
/// conditions `c` → the clean latent `[B, k, d]`.
pub fn denoise(
    driver: &Driver,
    ddim: &Ddim,
    guidance: f64,
    mut z: Tensor<3>,
    text: Tensor<2>,
    empty: Tensor<2>,
    c: &Conditions,
) -> Tensor<3> {
    let b = z.dims()[0];
    let device = z.device();
    // under the in-place text update the embeddings carry the keypose term to the next step
    let (mut text, mut empty) = (text, empty);
    // the conditions, encoded once for the controlled generator (the MLD row reads none)
    let tokens = match driver {
        Driver::Controlled(m, _) => Some(m.encode(c)),
        Driver::Uncontrolled(_) => None,
    };
    for (i, &t) in ddim.timesteps.iter().enumerate() {
        let ts = Tensor::<1>::full([b], t as f32, &device);
        let eps = match driver {
            Driver::Uncontrolled(m) => {
                let eps_u = m.base.forward(z.clone(), ts.clone(), empty.clone(), None);
                let eps_c = m.base.forward(z.clone(), ts, text.clone(), None);
                guide(eps_u, eps_c, guidance)
            }
            Driver::Controlled(m, ControlGuidance::Both) => {
                let (eps_u, next) =
                    m.step(z.clone(), ts.clone(), empty.clone(), c, tokens.as_ref());
                empty = next;
                let (eps_c, next) = m.step(z.clone(), ts, text.clone(), c, tokens.as_ref());
                text = next;
                guide(eps_u, eps_c, guidance)
            }
            Driver::Controlled(m, ControlGuidance::Separate { conditions }) => {
                let eps_u = m.base.forward(z.clone(), ts.clone(), empty.clone(), None);
                let eps_a = (*conditions != guidance)
                    .then(|| m.base.forward(z.clone(), ts.clone(), text.clone(), None));
                let (eps_c, next) = m.step(z.clone(), ts, text.clone(), c, tokens.as_ref());
                text = next;
                match eps_a {
                    None => guide(eps_u, eps_c, guidance),
                    Some(eps_a) => {
                        guide(eps_u, eps_a.clone(), guidance)
                            + (eps_c - eps_a).mul_scalar(*conditions)
                    }
                }
            }
        };
        z = ddim.step(z, eps, i, None).prev;
    }
    z
}

/// Joints `[B, N, 22, 3]` generated for `batch` (its words, conditions and lengths) from noise
/// seeded by `seed`.
pub fn generate(
    driver: &Driver,
    vae: &MotionVae,
    texts: &TextTable,
    norm: &FeatureNorm,
    diffusion: &DiffusionConfig,
    batch: &ConditionBatch,
    seed: u64,
    device: &Device,
) -> anyhow::Result<Tensor<4>> {
    let model = driver.model();
    let b = batch.lengths.len();
    let [k, d] = [model.base.latent_tokens, model.base.positions.dims()[1]];
    device.seed(seed);
    let z = Tensor::<3>::random([b, k, d], Distribution::Normal(0.0, 1.0), device);
    let text = texts.batch(&batch.action_words, &vec![false; b], device)?;
    let empty = texts.empty(device).expand([b, texts.dim]);
    let c = conditions(batch, device);
    let z = denoise(
        driver,
        &diffusion.ddim(),
        diffusion.guidance,
        z,
        text,
        empty,
        &c,
    );
    Ok(norm.joints(vae.decode(z, batch.frame_mask.clone())))
}

/// Draws one row per sample of `batch`: the trajectory condition (the ground truth on its
/// mask) over the controlled motion, over the MLD without control (`motions` in that order)
/// and over the ground truth.
fn overlay(
    variant: &str,
    motions: &[Tensor<4>],
    batch: &ConditionBatch,
    path: &std::path::Path,
) -> anyhow::Result<()> {
    let [_, n, j] = batch.trajectory_mask.dims();
    let mask: Vec<f32> = batch
        .trajectory_mask
        .clone()
        .into_data()
        .try_to_vec::<f32>()
        .map_err(|e| anyhow::anyhow!("trajectory mask: {e:?}"))?;
    let mut rows = Vec::new();
    for (i, word) in batch.action_words.iter().enumerate() {
        let len = batch.lengths[i].min(n);
        let truth = crate::stage::poses(&batch.joints, i, len)?;
        let condition: Vec<(usize, usize, [f32; 3])> = (0..len)
            .flat_map(|f| (0..j).map(move |k| (f, k)))
            .filter(|&(f, k)| mask[(i * n + f) * j + k] > 0.5)
            .map(|(f, k)| (k, f, truth[f][k]))
            .collect();
        let panels = [
            (
                format!("{word}: {variant}"),
                crate::stage::poses(&motions[0], i, len)?,
            ),
            (
                format!("{word}: MLD without control"),
                crate::stage::poses(&motions[1], i, len)?,
            ),
            (format!("{word}: ground truth"), truth),
        ];
        rows.push(
            panels
                .into_iter()
                .map(|(title, motion)| render::OverlayPanel {
                    title,
                    motion,
                    condition: condition.clone(),
                })
                .collect::<Vec<_>>(),
        );
    }
    render::trajectory_overlay(&rows, 5, path)
}

/// Condition errors of one evaluation.
#[derive(Debug, Clone, Default, Serialize)]
pub struct ConditionErrors {
    /// Samples scored.
    pub samples: usize,
    /// Keypose MPJPE-3D, root-relative, metres.
    pub keypose_mpjpe_3d_m: f64,
    /// Trajectory Avg.Err-3D, metres.
    pub trajectory_error_3d_m: f64,
}

/// Sums of the two errors over `joints` `[B, N, 22, 3]` against `batch`: `(keypose error sum,
/// keypose joint count, trajectory error sum, trajectory entry count)`.
pub fn error_sums(joints: &Tensor<4>, batch: &ConditionBatch) -> (f64, f64, f64, f64) {
    let gt = batch.joints.clone();
    let rel = |j: Tensor<4>| j.clone() - j.slice(s![.., .., 0..1, ..]);
    let dist =
        |a: Tensor<4>, b: Tensor<4>| (a - b).powi_scalar(2).sum_dim(3).sqrt().squeeze_dim::<3>(3);
    let key = dist(rel(joints.clone()), rel(gt.clone())) * batch.keypose_mask.clone();
    let traj = dist(joints.clone(), gt) * batch.trajectory_mask.clone();
    let v = |t: Tensor<3>| t.sum().into_scalar::<f32>() as f64;
    (
        v(key),
        v(batch.keypose_mask.clone()),
        v(traj),
        v(batch.trajectory_mask.clone()),
    )
}

/// Running sums behind [`ConditionErrors`].
#[derive(Debug, Clone, Default)]
pub struct ErrorSums {
    samples: usize,
    sums: [f64; 4],
}

impl ErrorSums {
    /// Adds the errors of `joints` for `batch`.
    pub fn add(&mut self, joints: &Tensor<4>, batch: &ConditionBatch) {
        let (a, b, c, d) = error_sums(joints, batch);
        for (s, v) in self.sums.iter_mut().zip([a, b, c, d]) {
            *s += v;
        }
        self.samples += batch.lengths.len();
    }

    /// The mean errors so far.
    pub fn errors(&self) -> ConditionErrors {
        ConditionErrors {
            samples: self.samples,
            keypose_mpjpe_3d_m: self.sums[0] / self.sums[1].max(1.0),
            trajectory_error_3d_m: self.sums[2] / self.sums[3].max(1.0),
        }
    }
}

/// `s2a evaluate` arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct EvaluateArgs {
    /// A `train-control` run.
    #[arg(long)]
    pub run: std::path::PathBuf,
    /// `average` (each trajectory joint alone) or `cross` (joint subsets).
    #[arg(long, default_value = "average")]
    pub protocol: String,
    /// Split to score.
    #[arg(long, default_value = "test")]
    pub split: String,
    /// Score at most this many cases (0: all).
    #[arg(long, default_value_t = 0)]
    pub max_cases: usize,
    /// Samples per batch.
    #[arg(long, default_value_t = 32)]
    pub batch_size: usize,
    /// Guidance scale, overriding the MLD run's `diffusion.guidance` (the report's name gets
    /// a `_w<W>` suffix).
    #[arg(long)]
    pub guidance: Option<f64>,
    /// Guidance scale of the conditions `w_c`, apart from the text's (`--guidance`, else the
    /// MLD run's): `ε(∅) + w (ε(a) − ε(∅)) + w_c (ε(a, c) − ε(a))`. Without it, the run's
    /// `[control] condition_guidance`, else `w_c = w` (the official sampler). The report's
    /// name gets a `_c<W_C>` suffix.
    #[arg(long)]
    pub condition_guidance: Option<f64>,
    /// Keep the control in the unconditional half of guidance too, so that `w` scales the
    /// text alone and the conditions act at scale 1; the report's name gets a `_both` suffix.
    #[arg(long, conflicts_with = "condition_guidance")]
    pub control_in_uncond: bool,
    /// Test cases drawn in the overlay picture (`RUN/overlay_<protocol>_<split>….png`: the
    /// trajectory condition over the controlled motion, the MLD without control and the
    /// ground truth); 0 draws none.
    #[arg(long, default_value_t = 4)]
    pub pictures: usize,
}

/// The report `s2a evaluate` writes (`RUN/eval_<protocol>_<split>.json`).
#[derive(Debug, Clone, Serialize)]
pub struct EvaluationReport {
    /// Protocol name.
    pub protocol: String,
    /// Split.
    pub split: String,
    /// The generator variant.
    pub variant: String,
    /// Text guidance scale `w`.
    pub text_guidance: f64,
    /// How guidance treats the conditions of the controlled row.
    pub guidance: ControlGuidance,
    /// The controlled generator.
    pub controlled: ConditionErrors,
    /// The frozen MLD without control, same noise.
    pub mld_without_control: ConditionErrors,
    /// The ground-truth window through the frozen VAE (posterior mean): the floor no
    /// generator decoding through it can beat.
    pub vae_reconstruction: ConditionErrors,
}

impl EvaluateArgs {
    /// The guidance of the controlled generator the flags ask for, with text scale `w` and
    /// the run's condition scale `configured` (`[control] condition_guidance`).
    pub fn wiring(&self, w: f64, configured: Option<f64>) -> ControlGuidance {
        if self.control_in_uncond {
            ControlGuidance::Both
        } else {
            ControlGuidance::Separate {
                conditions: self.condition_guidance.or(configured).unwrap_or(w),
            }
        }
    }

    /// Runs `s2a evaluate`.
    pub fn run(&self) -> anyhow::Result<()> {
        use anyhow::{Context, bail};
        use std::sync::Arc;
        let protocol = match self.protocol.as_str() {
            "average" => data::Protocol::Average,
            "cross" => data::Protocol::Cross,
            other => bail!("--protocol {other:?}: expected average or cross"),
        };
        let config = crate::config::ExperimentConfig::read(&self.run.join("config.toml"))
            .with_context(|| format!("{}: not a train-control run", self.run.display()))?;
        let mld_run = crate::stage::linked_run(&self.run, crate::stage::MLD_LINK)?;
        let mut g = crate::sample::Generator::load(&mld_run, &[])?;
        if let Some(w) = self.guidance {
            g.diffusion.guidance = w;
        }
        let device = g.device.clone();
        let mut reader = config.reader.clone();
        reader.progress = true;
        let root = &config.data.root;
        let test = Arc::new(data::MotionDataset::load(root, &self.split, &reader)?);
        let stats = crate::train_control::read_condition_stats(&self.run)?;
        let keyposes = Arc::new(data::KeyposeTable::of_root(root)?);
        let words = crate::train_mld::action_words(&[&test]);
        let texts = TextTable::load(&config.data.text_model, &self.run, &words)?;
        let file = self.run.join("checkpoint").join("model.bpk");
        let model = config
            .control
            .init(g.denoiser.clone(), &device)
            .try_load_file(&file)
            .with_context(|| format!("{}: cannot load the generator", file.display()))?
            .valid();
        let cases = data::ConditionDataset::eval(
            test,
            keyposes,
            config.conditions.clone(),
            protocol,
            config.seed,
        )?;
        let n = match self.max_cases {
            0 => cases.cases().len(),
            m => m.min(cases.cases().len()),
        };
        let batcher = data::ConditionBatcher::new(stats);
        let wiring = self.wiring(g.diffusion.guidance, config.control.condition_guidance);
        let drivers = [
            Driver::Controlled(&model, wiring),
            Driver::Uncontrolled(&model),
        ];
        let mut sums = [ErrorSums::default(), ErrorSums::default()];
        let mut floor = ErrorSums::default();
        let idx: Vec<usize> = (0..n).collect();
        for (k, chunk) in idx.chunks(self.batch_size.max(1)).enumerate() {
            let items = chunk
                .iter()
                .map(|&i| cases.item(i))
                .collect::<data::Result<Vec<_>>>()?;
            let batch = burn::data::dataloader::batcher::Batcher::batch(&batcher, items, &device);
            let seed = config.seed.wrapping_add(k as u64);
            let mask = batch.frame_mask.clone();
            let z = g.vae.encode(batch.motion.clone(), mask.clone()).mean;
            floor.add(&g.norm.joints(g.vae.decode(z, mask)), &batch);
            for (driver, acc) in drivers.iter().zip(sums.iter_mut()) {
                let j = generate(
                    driver,
                    &g.vae,
                    &texts,
                    &g.norm,
                    &g.diffusion,
                    &batch,
                    seed,
                    &device,
                )?;
                acc.add(&j, &batch);
            }
        }
        let report = EvaluationReport {
            protocol: self.protocol.clone(),
            split: self.split.clone(),
            variant: format!("{:?}", config.control.variant),
            text_guidance: g.diffusion.guidance,
            guidance: wiring,
            controlled: sums[0].errors(),
            mld_without_control: sums[1].errors(),
            vae_reconstruction: floor.errors(),
        };
        let mut suffix = self.guidance.map(|w| format!("_w{w}")).unwrap_or_default();
        if let Some(w) = self.condition_guidance {
            suffix.push_str(&format!("_c{w}"));
        }
        if self.control_in_uncond {
            suffix.push_str("_both");
        }
        let out = self.run.join(format!(
            "eval_{}_{}{suffix}.json",
            self.protocol, self.split
        ));
        crate::stage::write_json(&out, &report)?;
        if self.pictures > 0 {
            // spread over the samples, each case one joint further along
            let k = self.pictures.min(n);
            let picked: Vec<usize> = (0..k).map(|i| (i * n / k + i) % n).collect();
            let items = picked
                .iter()
                .map(|&i| cases.item(i))
                .collect::<data::Result<Vec<_>>>()?;
            let batch = burn::data::dataloader::batcher::Batcher::batch(&batcher, items, &device);
            let motions = drivers
                .iter()
                .map(|d| {
                    generate(
                        d,
                        &g.vae,
                        &texts,
                        &g.norm,
                        &g.diffusion,
                        &batch,
                        config.seed,
                        &device,
                    )
                })
                .collect::<anyhow::Result<Vec<_>>>()?;
            let picture = self.run.join(format!(
                "overlay_{}_{}{suffix}.png",
                self.protocol, self.split
            ));
            overlay(&report.variant, &motions, &batch, &picture)?;
            println!("overlay of {} cases → {}", picked.len(), picture.display());
        }
        println!(
            "evaluate ({} cases, {}): keypose MPJPE-3D {:.4} m (MLD without control {:.4}, VAE floor {:.4}), trajectory Avg.Err-3D {:.4} m ({:.4}, {:.4}) → {}",
            report.controlled.samples,
            report.variant,
            report.controlled.keypose_mpjpe_3d_m,
            report.mld_without_control.keypose_mpjpe_3d_m,
            report.vae_reconstruction.keypose_mpjpe_3d_m,
            report.controlled.trajectory_error_3d_m,
            report.mld_without_control.trajectory_error_3d_m,
            report.vae_reconstruction.trajectory_error_3d_m,
            out.display()
        );
        Ok(())
    }
}
