//! `s2a evaluate`: 3D-conditioned generation with a control run and its condition errors:
//! guided DDIM with the controlled generator (the text and the conditions guided, by default
//! both at the MLD's scale) and with its frozen MLD alone, then the keypose MPJPE-3D
//! (root-relative, on the keypose frame) and the trajectory Avg.Err-3D (on the controlled
//! joints and frames), in metres, against the ground truth of the window.

use anyhow::Result;
use burn::data::dataloader::batcher::Batcher;
use burn::prelude::*;
use data::{ConditionBatch, Protocol};
use model::ConditionGuidance;

use crate::artifacts::{ConditionErrors, ControlRun, EvaluationReport, write_json};
use crate::generation::{Row, conditioned_motion};
use crate::stage::poses;
use crate::texts::action_words;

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
        let truth = poses(&batch.joints, i, len)?;
        let condition: Vec<(usize, usize, [f32; 3])> = (0..len)
            .flat_map(|f| (0..j).map(move |k| (f, k)))
            .filter(|&(f, k)| mask[(i * n + f) * j + k] > 0.5)
            .map(|(f, k)| (k, f, truth[f][k]))
            .collect();
        let panels = [
            (format!("{word}: {variant}"), poses(&motions[0], i, len)?),
            (
                format!("{word}: MLD without control"),
                poses(&motions[1], i, len)?,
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

/// Running sums behind [`ConditionErrors`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ErrorSums {
    /// Samples added.
    pub samples: usize,
    /// Σ keypose joint errors (root-relative), metres.
    pub keypose_error: f64,
    /// Keypose joints counted.
    pub keypose_joints: f64,
    /// Σ trajectory errors over controlled joint-frames, metres.
    pub trajectory_error: f64,
    /// Controlled joint-frames counted.
    pub trajectory_entries: f64,
}

impl ErrorSums {
    /// The sums of `joints` `[B, N, 22, 3]` against `batch` (its ground truth and masks).
    pub fn of(joints: &Tensor<4>, batch: &ConditionBatch) -> Self {
        let gt = batch.joints.clone();
        let rel = |j: Tensor<4>| j.clone() - j.slice(s![.., .., 0..1, ..]);
        let dist = |a: Tensor<4>, b: Tensor<4>| {
            (a - b).powi_scalar(2).sum_dim(3).sqrt().squeeze_dim::<3>(3)
        };
        let key = dist(rel(joints.clone()), rel(gt.clone())) * batch.keypose_mask.clone();
        let traj = dist(joints.clone(), gt) * batch.trajectory_mask.clone();
        let v = |t: Tensor<3>| t.sum().into_scalar::<f32>() as f64;
        Self {
            samples: batch.lengths.len(),
            keypose_error: v(key),
            keypose_joints: v(batch.keypose_mask.clone()),
            trajectory_error: v(traj),
            trajectory_entries: v(batch.trajectory_mask.clone()),
        }
    }

    /// Adds the errors of `joints` for `batch`.
    pub fn add(&mut self, joints: &Tensor<4>, batch: &ConditionBatch) {
        let o = Self::of(joints, batch);
        self.keypose_error += o.keypose_error;
        self.keypose_joints += o.keypose_joints;
        self.trajectory_error += o.trajectory_error;
        self.trajectory_entries += o.trajectory_entries;
        self.samples += o.samples;
    }

    /// The mean errors so far.
    pub fn errors(&self) -> ConditionErrors {
        ConditionErrors {
            samples: self.samples,
            keypose_mpjpe_3d_m: self.keypose_error / self.keypose_joints.max(1.0),
            trajectory_error_3d_m: self.trajectory_error / self.trajectory_entries.max(1.0),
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
    #[arg(long, value_enum, default_value_t = Protocol::Average)]
    pub protocol: Protocol,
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
    /// DDIM η, overriding the MLD run's `diffusion.eta` (0: deterministic; > 0 draws step
    /// noise from the seeded generator); the report's name gets an `_eta<η>` suffix.
    #[arg(long)]
    pub eta: Option<f64>,
    /// Test cases drawn in the overlay picture (`RUN/overlay_<protocol>_<split>….png`: the
    /// trajectory condition over the controlled motion, the MLD without control and the
    /// ground truth); 0 draws none.
    #[arg(long, default_value_t = 4)]
    pub pictures: usize,
}

/// An evaluation: the control run (with the flags' sampler settings), its cases and batcher.
struct Evaluation {
    run: ControlRun,
    cases: data::ConditionDataset,
    batcher: data::ConditionBatcher,
}

impl Evaluation {
    /// The padded batch of the cases `idx`.
    fn batch(&self, idx: &[usize]) -> Result<ConditionBatch> {
        let items = idx
            .iter()
            .map(|&i| self.cases.item(i))
            .collect::<data::Result<Vec<_>>>()?;
        Ok(self.batcher.batch(items, &self.run.mld.device))
    }

    /// Error sums of `rows` and of the VAE floor over the first `n` cases, in batches of
    /// `size` whose noise is seeded by the run seed plus the batch index.
    fn score(&self, rows: &[Row; 2], n: usize, size: usize) -> Result<([ErrorSums; 2], ErrorSums)> {
        let mld = &self.run.mld;
        let mut sums = [ErrorSums::default(), ErrorSums::default()];
        let mut floor = ErrorSums::default();
        let idx: Vec<usize> = (0..n).collect();
        for (k, chunk) in idx.chunks(size).enumerate() {
            let batch = self.batch(chunk)?;
            let seed = self.run.config.seed.wrapping_add(k as u64);
            let mask = batch.frame_mask.clone();
            let z = mld.vae.encode(batch.motion.clone(), mask.clone()).mean;
            floor.add(&mld.norm.joints(mld.vae.decode(z, mask)), &batch);
            for (row, acc) in rows.iter().zip(sums.iter_mut()) {
                acc.add(&conditioned_motion(&self.run, *row, &batch, seed)?, &batch);
            }
        }
        Ok((sums, floor))
    }

    /// Draws `pictures` of the first `n` cases (spread over the samples, each one joint
    /// further along) generated by `rows` into `path`; returns how many.
    fn picture(
        &self,
        rows: &[Row; 2],
        n: usize,
        pictures: usize,
        variant: &str,
        path: &std::path::Path,
    ) -> Result<usize> {
        let k = pictures.min(n);
        if k == 0 {
            return Ok(0);
        }
        let picked: Vec<usize> = (0..k).map(|i| (i * n / k + i) % n).collect();
        let batch = self.batch(&picked)?;
        let seed = self.run.config.seed;
        let motions = rows
            .iter()
            .map(|row| conditioned_motion(&self.run, *row, &batch, seed))
            .collect::<Result<Vec<_>>>()?;
        overlay(variant, &motions, &batch, path)?;
        Ok(k)
    }
}

impl EvaluateArgs {
    /// The guidance of the controlled generator the flags ask for, with text scale `w` and
    /// the run's condition scale `configured` (`[control] condition_guidance`).
    pub fn wiring(&self, w: f64, configured: Option<f64>) -> ConditionGuidance {
        if self.control_in_uncond {
            ConditionGuidance::Both
        } else {
            ConditionGuidance::Separate {
                conditions: self.condition_guidance.or(configured).unwrap_or(w),
            }
        }
    }

    /// The report's file-name suffix for the flags that change the sampler.
    fn suffix(&self) -> String {
        let mut suffix = self.guidance.map(|w| format!("_w{w}")).unwrap_or_default();
        if let Some(w) = self.condition_guidance {
            suffix.push_str(&format!("_c{w}"));
        }
        if self.control_in_uncond {
            suffix.push_str("_both");
        }
        if let Some(eta) = self.eta {
            suffix.push_str(&format!("_eta{eta}"));
        }
        suffix
    }

    /// The control run with the flags' sampler settings and its evaluation cases.
    fn open(&self) -> Result<Evaluation> {
        use std::sync::Arc;
        let config = crate::artifacts::read_config(&self.run, "train-control")?;
        let mut reader = config.reader.clone();
        reader.progress = true;
        let root = &config.data.root;
        let test = Arc::new(data::MotionDataset::load(root, &self.split, &reader)?);
        let words = action_words(&[&test]);
        let mut run = ControlRun::load(&self.run, &words)?;
        if let Some(w) = self.guidance {
            run.mld.diffusion.guidance = w;
        }
        if let Some(eta) = self.eta {
            run.mld.diffusion.eta = eta;
        }
        run.mld.diffusion.validate()?;
        let keyposes = Arc::new(data::KeyposeTable::of_root(root)?);
        let cases = data::ConditionDataset::eval(
            test,
            keyposes,
            config.conditions.clone(),
            self.protocol,
            config.seed,
        )?;
        let batcher = data::ConditionBatcher::new(run.stats.clone());
        Ok(Evaluation {
            run,
            cases,
            batcher,
        })
    }

    /// Runs `s2a evaluate`.
    pub fn run(&self) -> Result<()> {
        let eval = self.open()?;
        let config = &eval.run.config;
        let available = eval.cases.cases().len();
        let n = match self.max_cases {
            0 => available,
            m => m.min(available),
        };
        let w = eval.run.mld.diffusion.guidance;
        let wiring = self.wiring(w, config.control.condition_guidance);
        let rows = [Row::Controlled(wiring), Row::Mld];
        let (sums, floor) = eval.score(&rows, n, self.batch_size.max(1))?;
        let report = EvaluationReport {
            protocol: self.protocol,
            split: self.split.clone(),
            variant: format!("{:?}", config.control.variant),
            text_guidance: w,
            guidance: wiring,
            controlled: sums[0].errors(),
            mld_without_control: sums[1].errors(),
            vae_reconstruction: floor.errors(),
        };
        let suffix = self.suffix();
        let name = format!("{}_{}{suffix}", self.protocol.name(), self.split);
        let out = self.run.join(format!("eval_{name}.json"));
        write_json(&out, &report)?;
        if self.pictures > 0 {
            let picture = self.run.join(format!("overlay_{name}.png"));
            let drawn = eval.picture(&rows, n, self.pictures, &report.variant, &picture)?;
            println!("overlay of {drawn} cases → {}", picture.display());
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
