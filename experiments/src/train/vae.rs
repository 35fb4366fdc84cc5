//! `train-vae`: the motion VAE on crops of the training split, validated on fixed crops of the
//! validation split, and scored on the test split against a mean-pose baseline.

use anyhow::Result;
use burn::prelude::*;
use model::{FeatureNorm, LatentDistribution, MotionVae, VaeLossConfig};
use motion::Pose;
use render::FilmstripRow;
use serde::Serialize;

use crate::shared::artifacts::{save_stats, write_json};
use crate::shared::config::StageKind;
use crate::shared::motions::{MotionBatch, MotionSampler};
use crate::train::objective::{Objective, StepLoss};
use crate::train::{objective::Shard, parallel::normal_tensor};
use crate::{
    shared::poses::poses,
    train::stage::{Stage, StageArgs},
};

/// The VAE objective over a sampler of training crops.
pub struct VaeObjective {
    /// Training crops.
    pub train: MotionSampler,
    /// Fixed validation batches.
    pub val: Vec<MotionBatch>,
    /// Feature statistics on the device.
    pub norm: FeatureNorm,
    /// Loss weights.
    pub loss: VaeLossConfig,
    /// Samples per step.
    pub batch_size: usize,
    /// Run seed (the posterior draws).
    pub seed: u64,
}

/// Reconstruction of `batch` from the latent mean (no sampling): `(features, joints, target
/// joints)`.
pub fn reconstruct_mean(
    vae: &MotionVae,
    batch: &MotionBatch,
    norm: &FeatureNorm,
) -> (Tensor<3>, Tensor<4>, Tensor<4>) {
    let dist = vae.encode(batch.motion.clone(), batch.frame_mask.clone());
    let rec = vae.decode(dist.mean, batch.frame_mask.clone());
    let joints = norm.joints(rec.clone());
    (rec, joints, norm.joints(batch.motion.clone()))
}

impl VaeObjective {
    /// The loss of reconstruction `rec` of `batch` from the posterior `dist`.
    fn step_loss(
        &self,
        rec: Tensor<3>,
        batch: MotionBatch,
        dist: &LatentDistribution,
        norm: &FeatureNorm,
    ) -> StepLoss {
        let l = self
            .loss
            .loss(rec, batch.motion, &batch.frame_mask, dist, norm);
        StepLoss {
            total: l.total,
            terms: vec![
                ("features", l.features),
                ("joints", l.joints),
                ("kl", l.kl),
                ("velocity", l.velocity),
                ("foot_contact", l.foot_contact),
            ],
        }
    }
}

impl Objective for VaeObjective {
    type Model = MotionVae;

    fn term_names(&self) -> Vec<&'static str> {
        vec!["features", "joints", "kl", "velocity", "foot_contact"]
    }

    fn validation_names(&self) -> Vec<&'static str> {
        vec![
            "loss",
            "features",
            "joints",
            "kl",
            "velocity",
            "foot_contact",
            "mpjpe_m",
            "speed_ratio",
        ]
    }

    const SPLITS: bool = true;

    /// The posterior draws are per sample ([`normal_tensor`]), so a sample's draw does not
    /// depend on the shard it falls in; the loss's frame means are the shard's own, the batch's
    /// where every crop has one length.
    fn shard_loss(&self, model: &MotionVae, step: usize, shard: &Shard) -> Result<StepLoss> {
        let crops = self.train.train_crops(step, self.batch_size);
        let rows = shard.rows.clone();
        let device = shard.device.clone().autodiff();
        let batch = self.train.batch(&crops[rows.clone()], &device);
        let dist = model.encode(batch.motion.clone(), batch.frame_mask.clone());
        let noise = normal_tensor(self.seed, step, 1, rows, dist.mean.dims(), &device);
        let rec = model.decode(dist.sample(noise), batch.frame_mask.clone());
        let norm = self.norm.to_device(&device);
        Ok(shard.weighted(self.step_loss(rec, batch, &dist, &norm)))
    }

    fn validate(&self, model: &MotionVae, _done: usize) -> Result<Vec<f64>> {
        let mut sums = [0.0f64; 6];
        for batch in &self.val {
            let dist = model.encode(batch.motion.clone(), batch.frame_mask.clone());
            let rec = model.decode(dist.mean.clone(), batch.frame_mask.clone());
            let l = self.loss.loss(
                rec,
                batch.motion.clone(),
                &batch.frame_mask,
                &dist,
                &self.norm,
            );
            for (s, t) in sums.iter_mut().zip([
                l.total,
                l.features,
                l.joints,
                l.kl,
                l.velocity,
                l.foot_contact,
            ]) {
                *s += t.into_scalar::<f32>() as f64;
            }
        }
        let n = self.val.len().max(1) as f64;
        let (rec, target) = reconstructed_clips(model, &self.val, &self.norm)?;
        let mut out: Vec<f64> = sums.iter().map(|s| s / n).collect();
        out.push(eval::mpjpe(&flatten(&target), &flatten(&rec))?.mean);
        out.push(speed_ratio(&rec, &target));
        Ok(out)
    }

    fn samples_per_step(&self) -> usize {
        self.batch_size
    }
}

/// The reconstructions' root-relative joint speed over the crops' own, each summed over the
/// crops (1: the reconstructions move as much as the data).
fn speed_ratio(rec: &[Vec<Pose>], target: &[Vec<Pose>]) -> f64 {
    let total = |clips: &[Vec<Pose>]| -> f64 {
        clips
            .iter()
            .map(|c| eval::root_relative_speed(c, f64::from(motion::FPS)))
            .sum()
    };
    total(rec) / f64::max(total(target), f64::MIN_POSITIVE)
}

/// Test-split scores of a VAE (`test_metrics.json`).
#[derive(Debug, Clone, Serialize)]
pub struct VaeReport {
    /// Test crops scored.
    pub crops: usize,
    /// Root-aligned MPJPE of the reconstruction from the latent mean, metres.
    pub mpjpe_m: f64,
    /// Root-aligned MPJPE of the training split's mean root-relative pose, metres.
    pub mean_pose_mpjpe_m: f64,
    /// MPJPE of the reconstruction in global positions (the root path included), metres: the
    /// floor of any trajectory error a generator decoding through this VAE can reach.
    pub global_mpjpe_m: f64,
}

/// Frames of joints `[F][22][3]`.
type Frames = Vec<Vec<[f32; 3]>>;

/// Joints of one clip per crop.
type Clips = Vec<Vec<Pose>>;

/// Joints `[F][22][3]` of the real frames of `joints` `[B, T, 22, 3]`, item after item.
fn frames(joints: &Tensor<4>, lengths: &[usize]) -> Result<Frames> {
    let mut out = Vec::new();
    for (b, &n) in lengths.iter().enumerate() {
        out.extend(poses(joints, b, n)?.iter().map(|p| p.to_vec()));
    }
    Ok(out)
}

/// The reconstructions of the crops of `batches` from the latent mean, and the crops, as
/// joints of their real frames: `(reconstructions, targets)`, one clip per crop.
fn reconstructed_clips(
    vae: &MotionVae,
    batches: &[MotionBatch],
    norm: &FeatureNorm,
) -> Result<(Clips, Clips)> {
    let (mut rec, mut target) = (Vec::new(), Vec::new());
    for b in batches {
        let (_, joints, truth) = reconstruct_mean(vae, b, norm);
        for (i, &n) in b.lengths.iter().enumerate() {
            rec.push(poses(&joints, i, n)?);
            target.push(poses(&truth, i, n)?);
        }
    }
    Ok((rec, target))
}

/// Every frame of `clips`, clip after clip, as `[F][22][3]` (what `eval::mpjpe` reads).
fn flatten(clips: &[Vec<Pose>]) -> Frames {
    clips.iter().flatten().map(|p| p.to_vec()).collect()
}

/// The training frames' mean root-relative pose `[22][3]`.
fn mean_pose(batches: &[MotionBatch], norm: &FeatureNorm) -> Result<Vec<[f32; 3]>> {
    let mut sum = vec![[0.0f64; 3]; 22];
    let mut count = 0.0;
    for b in batches {
        for f in frames(&norm.joints(b.motion.clone()), &b.lengths)? {
            for (s, p) in sum.iter_mut().zip(&f) {
                for c in 0..3 {
                    s[c] += (p[c] - f[0][c]) as f64;
                }
            }
            count += 1.0;
        }
    }
    Ok(sum
        .iter()
        .map(|s| std::array::from_fn(|c| (s[c] / f64::max(count, 1.0)) as f32))
        .collect())
}

/// Scores `vae` on `test` batches; the baseline's mean pose comes from `train` batches. Every
/// MPJPE is `eval::mpjpe` over all real frames.
pub fn evaluate(
    vae: &MotionVae,
    test: &[MotionBatch],
    train: &[MotionBatch],
    norm: &FeatureNorm,
) -> Result<VaeReport> {
    let (rec, target) = reconstructed_clips(vae, test, norm)?;
    let (rec, target) = (flatten(&rec), flatten(&target));
    let mean = mean_pose(train, norm)?;
    let baseline = vec![mean; target.len()];
    Ok(VaeReport {
        crops: test.iter().map(|b| b.lengths.len()).sum(),
        mpjpe_m: eval::mpjpe(&target, &rec)?.mean,
        mean_pose_mpjpe_m: eval::mpjpe(&target, &baseline)?.mean,
        // the mean distance over every joint of every frame: Avg.Err with nothing masked out
        global_mpjpe_m: eval::trajectory_errors(&rec, &target, &vec![vec![true; 22]; rec.len()])?
            .avg_err,
    })
}

/// `s2a train-vae`.
pub fn run(args: &StageArgs) -> Result<()> {
    let stage = Stage::open(args, StageKind::Vae)?;
    let c = &stage.config;
    let train = stage.split(&c.data.train_split)?;
    let val = stage.split(&c.data.val_split)?;
    let norm = FeatureNorm::new(&train.stats.mean, &train.stats.std, &stage.device);
    let sampler = MotionSampler::new(train.clone(), &c.data, c.seed);
    let val_sampler = MotionSampler::new(val, &c.data, c.seed);
    let bs = c.train_vae.batch_size;
    save_stats(&stage.run.path, &train.stats)?;
    let objective = VaeObjective {
        train: sampler.clone(),
        val: val_sampler.fixed_batches(c.train_vae.val_batches * bs, bs, &stage.device),
        norm: norm.clone(),
        loss: c.vae_loss.clone(),
        batch_size: bs,
        seed: c.seed,
    };
    let trainer = stage.trainer(&c.train_vae, args);
    let intro = format!(
        "{} training segments, {} steps of {bs}",
        sampler.len(),
        c.train_vae.steps
    );
    let Some(trained) = stage.train(
        &trainer,
        &objective,
        c.vae.init(&stage.autodiff),
        "vae",
        &intro,
    )?
    else {
        return Ok(());
    };
    let vae = trained.valid();
    let test = stage.split(&c.data.test_split)?;
    let test_sampler = MotionSampler::new(test, &c.data, c.seed);
    let test_batches = test_sampler.fixed_batches(test_sampler.len(), bs, &stage.device);
    let train_batches = sampler.fixed_batches(sampler.len().min(1024), bs, &stage.device);
    let report = evaluate(&vae, &test_batches, &train_batches, &norm)?;
    write_json(&stage.run.path.join("test_metrics.json"), &report)?;
    println!(
        "train-vae: test MPJPE {:.4} m over {} crops (mean-pose baseline {:.4} m)",
        report.mpjpe_m, report.crops, report.mean_pose_mpjpe_m
    );
    let first = &test_batches[0];
    let (_, joints, target) = reconstruct_mean(&vae, first, &norm);
    let mut rows = Vec::new();
    for b in 0..first.lengths.len().min(3) {
        let n = first.lengths[b];
        let word = &first.action_words[b];
        rows.push(FilmstripRow {
            label: format!("{word}: data"),
            joints: poses(&target, b, n)?,
        });
        rows.push(FilmstripRow {
            label: format!("{word}: VAE"),
            joints: poses(&joints, b, n)?,
        });
    }
    let png = stage.run.path.join("reconstruction.png");
    render::filmstrip(&rows, 8, &png)?;
    println!(
        "train-vae: wrote {} and {}",
        stage.run.path.join("test_metrics.json").display(),
        png.display()
    );
    Ok(())
}
