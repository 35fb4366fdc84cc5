//! `s2a diagnose`: where an MLD run's motion goes, stage by stage, on windows of a split.
//!
//! The stages, each scored like a row of `evaluate` ([`crate::columns`]) and by the
//! nearest-neighbour recogniser against the real windows:
//! - the real windows (`frames` long, every `stride` frames of each segment);
//! - the VAE's reconstructions from the posterior mean and from a posterior draw;
//! - the denoiser's one-step `x̂₀` from the windows' latents noised to each of `timesteps`,
//!   with the text alone (w = 1) and guided at the run's scale;
//! - DDIM samples with the real windows' words (one per window by default) at each guidance
//!   scale (the run's steps), and at each number of steps (the run's scale);
//! - the windows' mean pose held still (root at the origin), the FID a generator must beat.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use burn::prelude::*;
use burn::tensor::Distribution;
use model::losses::FPS;
use model::sampling::{Guidance, GuidedEps, NoisePredictor};
use motion::{FEATURE_DIM, FeatureRow};
use serde::Serialize;

use crate::artifacts::{MldRun, read_config, write_json};
use crate::columns::{Columns, MotionSet, columns};
use crate::evaluate::{Collected, host_motions};
use crate::evaluator::{EMBED_BATCH, Evaluator, person_tokens};
use crate::generation::text_to_motion;
use crate::motions::{Crop, MotionBatch, MotionSampler};
use crate::recognition::{Labelled, recognise};
use crate::texts::action_words;

/// `s2a diagnose` arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct DiagnoseArgs {
    /// A `train-mld` run.
    #[arg(long)]
    pub run: PathBuf,
    /// Split whose windows are the real motion (`val` for tuning; `test` for reports).
    #[arg(long, default_value = "val")]
    pub split: String,
    /// A `train-evaluator` run (or the official folder) for FID, R-precision and Diversity.
    #[arg(long)]
    pub evaluator: Option<PathBuf>,
    /// GloVe folder for the official evaluator.
    #[arg(long)]
    pub glove: Option<PathBuf>,
    /// Guidance scales sampled at the run's DDIM steps.
    #[arg(long, value_delimiter = ',', default_values_t = [1.0, 2.0, 3.0, 5.0, 7.5])]
    pub guidance: Vec<f64>,
    /// DDIM step counts sampled at the run's guidance scale.
    #[arg(long, value_delimiter = ',', default_values_t = [10, 25, 50, 100])]
    pub steps: Vec<usize>,
    /// Timesteps of the one-step `x̂₀` stage.
    #[arg(long, value_delimiter = ',', default_values_t = [100, 300, 500, 700, 900])]
    pub timesteps: Vec<usize>,
    /// Samples per real window in each sampling stage, each with that window's action word
    /// (so that the samples' words follow the real windows' and FID compares like with like).
    #[arg(long, default_value_t = 1)]
    pub per_window: usize,
    /// Frames per window and per sample (20 fps).
    #[arg(long, default_value_t = 40)]
    pub frames: usize,
    /// Frames between window starts.
    #[arg(long, default_value_t = 20)]
    pub stride: usize,
    /// Seed of every draw (noise, shuffles, pairs).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

/// One stage's scores.
#[derive(Debug, Clone, Serialize)]
pub struct StageScores {
    /// What the stage is, e.g. `"sample w=7.5 steps=50"`.
    pub stage: String,
    /// Motions scored.
    pub motions: usize,
    /// The columns of `evaluate` (joint speed, skating, and with an evaluator FID, matching,
    /// R-precision, Diversity) plus `root_speed` and `recognition`.
    pub columns: Columns,
    /// Root-relative joint speed per action word (m/s).
    pub joint_speed_per_word: BTreeMap<String, f64>,
    /// Ground-plane root speed per action word (m/s).
    pub root_speed_per_word: BTreeMap<String, f64>,
    /// Nearest-neighbour recognition per word: `(correct, total)`.
    pub recognition_per_word: BTreeMap<String, (usize, usize)>,
}

/// `RUN/diagnose_<split>.json`.
#[derive(Debug, Clone, Serialize)]
pub struct DiagnoseReport {
    /// The run diagnosed.
    pub run: PathBuf,
    /// The split of the real windows.
    pub split: String,
    /// The evaluator of the realism columns, if any.
    pub evaluator: Option<PathBuf>,
    /// The run's own sampler: guidance scale and DDIM steps.
    pub run_guidance: f64,
    /// The run's DDIM steps.
    pub run_steps: usize,
    /// RMS of the windows' posterior means: `diffusion.latent_scale` ≈ its inverse gives the
    /// diffusion unit-scale latents.
    pub latent_rms: f64,
    /// Every stage, in the order of the module docs.
    pub stages: Vec<StageScores>,
}

/// Windows and samples per batch.
const BATCH: usize = 64;

/// Motions of one stage, labelled by action word, ready to score.
struct StageMotions {
    name: String,
    words: Vec<String>,
    motions: Collected,
}

/// What every stage is scored against.
struct Reals {
    /// The real windows, embedded.
    set: MotionSet,
    /// Their words.
    words: Vec<String>,
    /// Embeddings of "a person [word]" by word (empty without an evaluator).
    texts: BTreeMap<String, Vec<f32>>,
}

/// The crops of `frames`-frame windows every `stride` frames of every segment of `sampler`.
fn windows(sampler: &MotionSampler, frames: usize, stride: usize) -> Vec<Crop> {
    let mut out = Vec::new();
    for (segment, seg) in sampler.data.segments.iter().enumerate() {
        let mut offset = 0;
        while offset + frames <= seg.frames() {
            out.push(Crop {
                segment,
                offset,
                frames,
                caption: 0,
            });
            offset += stride.max(1);
        }
    }
    out
}

/// A still clip of the windows' mean pose: every frame the mean of their root height,
/// root-relative positions and rotations, with zero velocities and both feet in contact.
fn still_mean_pose(windows: &Collected) -> Collected {
    let rows: Vec<&FeatureRow> = windows.features.iter().flatten().collect();
    let n = rows.len().max(1) as f32;
    let mut mean = [0.0f32; FEATURE_DIM];
    for r in &rows {
        for (m, v) in mean.iter_mut().zip(r.iter()) {
            *m += v / n;
        }
    }
    // root yaw velocity and ground velocity (0..3), local joint velocities (193..259): still;
    // foot contacts (259..263): on the ground
    mean[0..3].fill(0.0);
    mean[193..259].fill(0.0);
    mean[259..].fill(1.0);
    let frames = windows.features.first().map_or(0, Vec::len);
    let clip = vec![mean; frames];
    let joints = motion::recover::recover_from_ric(&clip);
    Collected {
        joints: vec![joints; windows.joints.len()],
        features: vec![clip; windows.features.len()],
    }
}

impl DiagnoseArgs {
    /// Runs `s2a diagnose`.
    pub fn run(&self) -> Result<()> {
        if self.per_window == 0 || self.frames < 4 {
            bail!("--per-window must be ≥ 1 and --frames ≥ 4");
        }
        let config = read_config(&self.run, "train-mld")?;
        let mut reader = config.reader.clone();
        reader.progress = true;
        let data = data::MotionDataset::load(&config.data.root, &self.split, &reader)
            .with_context(|| format!("loading split {:?}", self.split))?;
        let data = std::sync::Arc::new(data);
        let words = action_words(&[&data]);
        let mut run = MldRun::load(&self.run, &words)?;
        let max = run.vae.positions.dims()[0] - 2 * run.vae.latent_tokens;
        if self.frames > max {
            bail!("--frames {} exceeds the VAE's {max} positions", self.frames);
        }
        for &t in &self.timesteps {
            if t >= run.diffusion.train_steps {
                bail!(
                    "--timesteps {t}: expected < {} (the schedule's length)",
                    run.diffusion.train_steps
                );
            }
        }
        let sampler = MotionSampler::new(data, &config.data, config.seed);
        let crops = windows(&sampler, self.frames, self.stride);
        if crops.is_empty() {
            bail!(
                "split {:?} has no window of {} frames",
                self.split,
                self.frames
            );
        }
        let evaluator = match &self.evaluator {
            Some(dir) => Some(Evaluator::load(dir, self.glove.as_deref(), &run.device)?),
            None => None,
        };
        let batches: Vec<MotionBatch> = crops
            .chunks(BATCH)
            .map(|c| sampler.batch(c, &run.device))
            .collect();
        let mut stages = self.reconstruction_stages(&run, &batches)?;
        let reals = self.reals(&stages[0], evaluator.as_ref())?;
        stages.push(StageMotions {
            name: "mean pose, still".into(),
            words: stages[0].words.clone(),
            motions: still_mean_pose(&stages[0].motions),
        });
        let sample_words: Vec<String> = stages[0]
            .words
            .iter()
            .flat_map(|w| std::iter::repeat_n(w.clone(), self.per_window))
            .collect();
        stages.extend(self.sampling_stages(&mut run, &sample_words)?);
        let bar = indicatif::ProgressBar::new(stages.len() as u64);
        let mut scored = Vec::new();
        for s in stages {
            scored.push(self.score(s, &reals, evaluator.as_ref())?);
            bar.inc(1);
        }
        bar.finish_and_clear();
        let report = DiagnoseReport {
            run: self.run.clone(),
            split: self.split.clone(),
            evaluator: self.evaluator.clone(),
            run_guidance: run.diffusion.guidance,
            run_steps: run.diffusion.sample_steps,
            latent_rms: latent_rms(&run, &batches)?,
            stages: scored,
        };
        let out = report_path(&self.run, &self.split);
        write_json(&out, &report)?;
        self.plot(&report)?;
        print!("{}", report.markdown());
        println!("diagnose → {}", out.display());
        Ok(())
    }

    /// Real windows, VAE reconstructions (mean, draw) and one-step `x̂₀` at each timestep
    /// (text alone, then guided at the run's scale).
    fn reconstruction_stages(
        &self,
        run: &MldRun,
        batches: &[MotionBatch],
    ) -> Result<Vec<StageMotions>> {
        let mut names = vec!["real windows".to_string(), "VAE, posterior mean".into()];
        names.push("VAE, posterior draw".into());
        for &t in &self.timesteps {
            names.push(format!("x0 at t={t}, w=1"));
            names.push(format!("x0 at t={t}, w={}", run.diffusion.guidance));
        }
        let mut out: Vec<StageMotions> = names
            .into_iter()
            .map(|name| StageMotions {
                name,
                words: Vec::new(),
                motions: Collected::default(),
            })
            .collect();
        run.device.seed(self.seed);
        let schedule = run.diffusion.schedule();
        let latents = run.diffusion.latents();
        for batch in batches {
            let mask = batch.frame_mask.clone();
            let dist = run.vae.encode(batch.motion.clone(), mask.clone());
            let mut decoded = vec![batch.motion.clone()];
            decoded.push(run.vae.decode(dist.mean.clone(), mask.clone()));
            decoded.push(run.vae.decode(dist.rsample(), mask.clone()));
            let b = batch.lengths.len();
            let text = run
                .texts
                .batch(&batch.action_words, &vec![false; b], &run.device)?;
            let empty = run.texts.empty(&run.device).expand([b, run.texts.dim]);
            for &t in &self.timesteps {
                let noise = Tensor::random(
                    dist.mean.dims(),
                    Distribution::Normal(0.0, 1.0),
                    &run.device,
                );
                let ts = vec![t; b];
                // from the posterior means, whatever the run trained on
                let z0 = dist.mean.clone().mul_scalar(latents.scale);
                let z_t = schedule.add_noise(z0, noise, &ts);
                for w in [1.0, run.diffusion.guidance] {
                    let guidance = Guidance::Text {
                        denoiser: &run.denoiser,
                        w,
                    };
                    let eps =
                        GuidedEps::new(guidance, text.clone(), empty.clone()).eps(z_t.clone(), t);
                    let x0 = schedule.predicted_origin(z_t.clone(), eps, &ts);
                    decoded.push(run.vae.decode(latents.to_vae(x0), mask.clone()));
                }
            }
            for (stage, features) in out.iter_mut().zip(decoded) {
                stage
                    .motions
                    .extend(host_motions(&run.norm, features, &batch.lengths)?);
                stage.words.extend(batch.action_words.iter().cloned());
            }
        }
        Ok(out)
    }

    /// DDIM samples, one per entry of `words`, at each guidance scale and step count.
    fn sampling_stages(&self, run: &mut MldRun, words: &[String]) -> Result<Vec<StageMotions>> {
        let (w0, s0) = (run.diffusion.guidance, run.diffusion.sample_steps);
        let mut settings: Vec<(f64, usize)> = self.guidance.iter().map(|&w| (w, s0)).collect();
        settings.extend(self.steps.iter().filter(|&&s| s != s0).map(|&s| (w0, s)));
        let mut out = Vec::new();
        for (w, steps) in settings {
            run.diffusion.guidance = w;
            run.diffusion.sample_steps = steps;
            run.diffusion.validate()?;
            let mut stage = StageMotions {
                name: format!("sample w={w} steps={steps}"),
                words: words.to_vec(),
                motions: Collected::default(),
            };
            for (i, batch) in words.chunks(BATCH).enumerate() {
                let seed = self.seed.wrapping_add(i as u64);
                let (features, _) = text_to_motion(run, batch, self.frames, seed)?;
                let lengths = vec![self.frames; batch.len()];
                stage
                    .motions
                    .extend(host_motions(&run.norm, features, &lengths)?);
            }
            out.push(stage);
        }
        run.diffusion.guidance = w0;
        run.diffusion.sample_steps = s0;
        Ok(out)
    }

    /// The real windows as the reference of every stage.
    fn reals(&self, windows: &StageMotions, evaluator: Option<&Evaluator>) -> Result<Reals> {
        let set = Collected {
            joints: windows.motions.joints.clone(),
            features: windows.motions.features.clone(),
        }
        .embed(evaluator)?;
        let mut texts = BTreeMap::new();
        if let Some(e) = evaluator {
            let distinct: std::collections::BTreeSet<&String> = windows.words.iter().collect();
            let tokens: Vec<_> = distinct.iter().map(|w| person_tokens(w)).collect();
            for (w, v) in distinct
                .into_iter()
                .zip(e.embed_texts(&tokens, EMBED_BATCH)?)
            {
                texts.insert(w.clone(), v);
            }
        }
        Ok(Reals {
            set,
            words: windows.words.clone(),
            texts,
        })
    }

    /// Every column of one stage.
    fn score(
        &self,
        stage: StageMotions,
        reals: &Reals,
        evaluator: Option<&Evaluator>,
    ) -> Result<StageScores> {
        let labelled = |joints: &[Vec<motion::Pose>], words: &[String]| -> Vec<Labelled> {
            joints
                .iter()
                .zip(words)
                .map(|(j, w)| Labelled {
                    word: w.clone(),
                    joints: j.clone(),
                })
                .collect()
        };
        let queries = labelled(&stage.motions.joints, &stage.words);
        let recognition = recognise(&queries, &labelled(&reals.set.joints, &reals.words));
        let set = stage.motions.embed(evaluator)?;
        let texts: Vec<Vec<f32>> = match evaluator {
            Some(_) => stage.words.iter().map(|w| reals.texts[w].clone()).collect(),
            None => Vec::new(),
        };
        let mut cols = columns(&set, None, &reals.set.embeddings, &texts, self.seed)?;
        let root: Vec<f64> = set
            .joints
            .iter()
            .map(|j| eval::root_speed(j, FPS))
            .collect();
        cols.insert("root_speed".into(), mean(&root));
        cols.insert("recognition".into(), recognition.accuracy);
        let joint: Vec<f64> = set
            .joints
            .iter()
            .map(|j| eval::root_relative_speed(j, FPS))
            .collect();
        Ok(StageScores {
            stage: stage.name,
            motions: set.joints.len(),
            columns: cols,
            joint_speed_per_word: per_word(&joint, &stage.words),
            root_speed_per_word: per_word(&root, &stage.words),
            recognition_per_word: recognition.per_word,
        })
    }

    /// `diagnose_<split>_guidance.png`, joint speed against the guidance scale, and
    /// `diagnose_<split>_x0.png`, against the timestep of `x̂₀`; the real and reconstructed
    /// speeds as flat lines.
    fn plot(&self, report: &DiagnoseReport) -> Result<()> {
        let speed = |s: &StageScores| s.columns["joint_speed"];
        let flat = |name: &str, x: &[f64]| -> Vec<render::Series> {
            report
                .stages
                .iter()
                .filter(|s| s.stage == name)
                .map(|s| render::Series {
                    name: name.to_string(),
                    points: x.iter().map(|&x| (x, speed(s))).collect(),
                })
                .collect()
        };
        let pick =
            |prefix: &str, suffix: &str, parse: &dyn Fn(&str) -> Option<f64>| render::Series {
                name: format!("{prefix}…{suffix}"),
                points: report
                    .stages
                    .iter()
                    .filter(|s| s.stage.starts_with(prefix) && s.stage.ends_with(suffix))
                    .filter_map(|s| Some((parse(&s.stage)?, speed(s))))
                    .collect(),
            };
        let between = |s: &str, a: &str, b: &str| -> Option<f64> {
            let rest = &s[s.find(a)? + a.len()..];
            rest[..rest.find(b).unwrap_or(rest.len())].parse().ok()
        };
        let ws = &self.guidance;
        let mut g = vec![pick(
            "sample w=",
            &format!(" steps={}", report.run_steps),
            &|s| between(s, "w=", " "),
        )];
        g.extend(flat("real windows", ws));
        g.extend(flat("VAE, posterior mean", ws));
        let dir = &self.run;
        let split = &self.split;
        render::curves(
            &g,
            "root-relative joint speed of samples (m/s)",
            "guidance scale w",
            &dir.join(format!("diagnose_{split}_guidance.png")),
        )?;
        let ts: Vec<f64> = self.timesteps.iter().map(|&t| t as f64).collect();
        let mut x = vec![
            pick("x0 at t=", ", w=1", &|s| between(s, "t=", ",")),
            pick("x0 at t=", &format!(", w={}", report.run_guidance), &|s| {
                between(s, "t=", ",")
            }),
        ];
        x.extend(flat("real windows", &ts));
        x.extend(flat("VAE, posterior mean", &ts));
        render::curves(
            &x,
            "root-relative joint speed of one-step x0 (m/s)",
            "timestep t",
            &dir.join(format!("diagnose_{split}_x0.png")),
        )
    }
}

/// RMS of the posterior means of `batches` under the run's VAE.
fn latent_rms(run: &MldRun, batches: &[MotionBatch]) -> Result<f64> {
    let (mut sum, mut count) = (0.0f64, 0usize);
    for b in batches {
        let mean = run.vae.encode(b.motion.clone(), b.frame_mask.clone()).mean;
        count += mean.dims().iter().product::<usize>();
        sum += f64::from(mean.powi_scalar(2).sum().into_scalar::<f32>());
    }
    Ok((sum / count.max(1) as f64).sqrt())
}

/// The mean of `v` (0 when empty).
fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// The mean of `values` per word of `words` (same order).
fn per_word(values: &[f64], words: &[String]) -> BTreeMap<String, f64> {
    let mut acc: BTreeMap<String, (f64, usize)> = BTreeMap::new();
    for (v, w) in values.iter().zip(words) {
        let e = acc.entry(w.clone()).or_default();
        e.0 += v;
        e.1 += 1;
    }
    acc.into_iter()
        .map(|(w, (s, n))| (w, s / n as f64))
        .collect()
}

impl DiagnoseReport {
    /// The stages as a Markdown table, then the run's sampler per word against the real
    /// windows.
    pub fn markdown(&self) -> String {
        let cols = [
            ("joint_speed", "joint speed m/s"),
            ("root_speed", "root speed m/s"),
            ("foot_skating", "skating"),
            ("fid", "FID"),
            ("r_precision_top3", "R@3"),
            ("diversity", "Diversity"),
            ("recognition", "NN recognition"),
        ];
        let mut s = format!(
            "Diagnosis of {} on {} windows of the {} split (posterior means' RMS {:.3})\n\n| stage | motions |",
            self.run.display(),
            self.stages.first().map_or(0, |s| s.motions),
            self.split,
            self.latent_rms
        );
        for (_, h) in cols {
            s.push_str(&format!(" {h} |"));
        }
        s.push_str(&format!("\n|---|---|{}\n", "---|".repeat(cols.len())));
        for st in &self.stages {
            s.push_str(&format!("| {} | {} |", st.stage, st.motions));
            for (k, _) in cols {
                match st.columns.get(k) {
                    Some(v) => s.push_str(&format!(" {v:.4} |")),
                    None => s.push_str(" – |"),
                }
            }
            s.push('\n');
        }
        let own = format!("sample w={} steps={}", self.run_guidance, self.run_steps);
        if let (Some(real), Some(run)) = (self.stage("real windows"), self.stage(&own)) {
            s.push_str(&format!(
                "\nPer word, {own} against the real windows\n\n| word | joint speed | real | ratio | root speed | real | recognised |\n|---|---|---|---|---|---|---|\n"
            ));
            for (w, v) in &run.joint_speed_per_word {
                let r = real
                    .joint_speed_per_word
                    .get(w)
                    .copied()
                    .unwrap_or(f64::NAN);
                let (rs, rr) = (
                    run.root_speed_per_word[w],
                    real.root_speed_per_word.get(w).copied().unwrap_or(f64::NAN),
                );
                let (c, n) = run.recognition_per_word.get(w).copied().unwrap_or_default();
                s.push_str(&format!(
                    "| {w} | {v:.3} | {r:.3} | {:.2} | {rs:.3} | {rr:.3} | {c}/{n} |\n",
                    v / r
                ));
            }
        }
        s
    }

    /// The stage named `name`.
    pub fn stage(&self, name: &str) -> Option<&StageScores> {
        self.stages.iter().find(|s| s.stage == name)
    }
}

/// Where `s2a diagnose` writes the report of `run` on `split`.
pub fn report_path(run: &Path, split: &str) -> PathBuf {
    run.join(format!("diagnose_{split}.json"))
}
