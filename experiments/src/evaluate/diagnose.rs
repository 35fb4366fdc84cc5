//! `s2a diagnose`: where an MLD run's motion goes, stage by stage, on windows of a split.
//!
//! The stages, each scored like a row of `evaluate` ([`crate::shared::columns`]) and by the
//! nearest-neighbour recogniser against the real windows:
//! - the real windows (`frames` long, every `stride` frames of each segment), each recognised
//!   against the windows of the other clips: the recogniser's ceiling;
//! - the VAE's reconstructions from the posterior mean and from a posterior draw;
//! - the denoiser's one-step `x̂₀` from the windows' latents noised to each of `timesteps`,
//!   with the text alone (w = 1) and guided at the run's scale;
//! - DDIM samples with the real windows' words (one per window by default) at each guidance
//!   scale (the run's steps), and at each number of steps (the run's scale);
//! - the windows' mean pose held still (root at the origin), the FID a generator must beat.

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context, Result, bail};
use burn::prelude::*;
use burn::tensor::Distribution;
use model::sampling::{Guidance, GuidedEps, NoisePredictor};
use motion::features::{FOOT_CONTACT, LOCAL_VEL, ROOT_LIN_VEL, ROOT_ROT_VEL};
use motion::{FEATURE_DIM, FeatureRow};
use serde::{Serialize, Serializer};

use crate::evaluate::collect::{Collected, host_motions};
use crate::shared::artifacts::{MldRun, read_config, write_json};
use crate::shared::columns::{Columns, MotionSet, columns};
use crate::shared::config::ExperimentConfig;
use crate::shared::evaluator::{EMBED_BATCH, Evaluator, person_tokens};
use crate::shared::generation::text_to_motion;
use crate::shared::motions::{Crop, MotionBatch, MotionSampler};
use crate::shared::recognition::{Labelled, recognise_excluding};
use crate::shared::texts::action_words;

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

/// A stage of the diagnosis (see the module docs); it prints, and serialises, as its name,
/// e.g. `"sample w=7.5 steps=50"`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Stage {
    /// The real windows.
    Real,
    /// The VAE's reconstructions from the posterior mean.
    VaeMean,
    /// The VAE's reconstructions from a posterior draw.
    VaeDraw,
    /// The one-step `x̂₀` from latents noised to timestep `t`, guided by `w`.
    OneStep {
        /// Timestep.
        t: usize,
        /// Guidance scale.
        w: f64,
    },
    /// The windows' mean pose held still.
    StillPose,
    /// DDIM samples.
    Sample {
        /// Guidance scale.
        w: f64,
        /// DDIM steps.
        steps: usize,
    },
}

impl fmt::Display for Stage {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Stage::Real => write!(f, "real windows"),
            Stage::VaeMean => write!(f, "VAE, posterior mean"),
            Stage::VaeDraw => write!(f, "VAE, posterior draw"),
            Stage::OneStep { t, w } => write!(f, "x0 at t={t}, w={w}"),
            Stage::StillPose => write!(f, "mean pose, still"),
            Stage::Sample { w, steps } => write!(f, "sample w={w} steps={steps}"),
        }
    }
}

impl Serialize for Stage {
    fn serialize<S: Serializer>(&self, serializer: S) -> std::result::Result<S::Ok, S::Error> {
        serializer.collect_str(self)
    }
}

/// One stage's scores.
#[derive(Debug, Clone, Serialize)]
pub struct StageScores {
    /// The stage.
    pub stage: Stage,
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
    /// Per word, the words its motions were recognised as, with counts.
    pub recognised_as: BTreeMap<String, BTreeMap<String, usize>>,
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
    /// The timesteps where its sampling stages apply `w` (`diffusion.guidance_interval`;
    /// every step when absent).
    pub run_guidance_interval: Option<[usize; 2]>,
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
    stage: Stage,
    words: Vec<String>,
    motions: Collected,
}

/// What every stage is scored against.
struct Reals {
    /// The real windows, embedded.
    set: MotionSet,
    /// Their words.
    words: Vec<String>,
    /// The segment each window was cut from.
    segments: Vec<usize>,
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
    for still in [ROOT_ROT_VEL, ROOT_LIN_VEL, LOCAL_VEL] {
        mean[still].fill(0.0);
    }
    mean[FOOT_CONTACT].fill(1.0);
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
        let (config, data, mut run) = self.open()?;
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
        let (real, mut stages, latent_rms) = self.reconstruction_stages(&run, &batches)?;
        stages.push(StageMotions {
            stage: Stage::StillPose,
            words: real.words.clone(),
            motions: still_mean_pose(&real.motions),
        });
        let sample_words: Vec<String> = real
            .words
            .iter()
            .flat_map(|w| std::iter::repeat_n(w.clone(), self.per_window))
            .collect();
        stages.extend(self.sampling_stages(&mut run, &sample_words)?);
        let segments = crops.iter().map(|c| c.segment).collect();
        let reals = self.reals(real, segments, evaluator.as_ref())?;
        let bar = indicatif::ProgressBar::new(stages.len() as u64 + 1);
        let mut scored = vec![self.score(Stage::Real, reals.set.clone(), &reals.words, &reals)?];
        for s in stages {
            let set = s.motions.embed(evaluator.as_ref())?;
            scored.push(self.score(s.stage, set, &s.words, &reals)?);
            bar.inc(1);
        }
        bar.finish_and_clear();
        let report = DiagnoseReport {
            run: self.run.clone(),
            split: self.split.clone(),
            evaluator: self.evaluator.clone(),
            run_guidance: run.diffusion.guidance,
            run_steps: run.diffusion.sample_steps,
            run_guidance_interval: run.diffusion.guidance_interval,
            latent_rms,
            stages: scored,
        };
        let out = report_path(&self.run, &self.split);
        write_json(&out, &report)?;
        self.plot(&report)?;
        print!("{}", report.markdown());
        println!("diagnose → {}", out.display());
        Ok(())
    }

    /// The run's config, the split's data and the MLD run, with `--frames` and `--timesteps`
    /// checked against the run.
    fn open(&self) -> Result<(ExperimentConfig, Arc<data::MotionDataset>, MldRun)> {
        let config = read_config(&self.run, "train-mld")?;
        let mut reader = config.reader.clone();
        reader.progress = true;
        let data = data::MotionDataset::load(&config.data.root, &self.split, &reader)
            .with_context(|| format!("loading split {:?}", self.split))?;
        let data = Arc::new(data);
        let words = action_words(&[&data]);
        let run = MldRun::load(&self.run, &words)?;
        let max = run.vae.max_frames();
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
        Ok((config, data, run))
    }

    /// The real windows; then VAE reconstructions (mean, draw) and one-step `x̂₀` at each
    /// timestep (text alone, then guided at the run's scale); and the RMS of the windows'
    /// posterior means.
    fn reconstruction_stages(
        &self,
        run: &MldRun,
        batches: &[MotionBatch],
    ) -> Result<(StageMotions, Vec<StageMotions>, f64)> {
        let mut kinds = vec![Stage::Real, Stage::VaeMean, Stage::VaeDraw];
        for &t in &self.timesteps {
            kinds.push(Stage::OneStep { t, w: 1.0 });
            kinds.push(Stage::OneStep {
                t,
                w: run.diffusion.guidance,
            });
        }
        let mut out: Vec<StageMotions> = kinds
            .into_iter()
            .map(|stage| StageMotions {
                stage,
                words: Vec::new(),
                motions: Collected::default(),
            })
            .collect();
        let (mut squares, mut count) = (0.0f64, 0usize);
        run.device.seed(self.seed);
        let schedule = run.diffusion.schedule();
        let latents = &run.latents;
        for batch in batches {
            let mask = batch.frame_mask.clone();
            let dist = run.vae.encode(batch.motion.clone(), mask.clone());
            count += dist.mean.dims().iter().product::<usize>();
            squares += f64::from(dist.mean.clone().powi_scalar(2).sum().into_scalar::<f32>());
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
                let z0 = latents.of_mean(dist.clone());
                let z_t = schedule.add_noise(z0, noise, &ts);
                for w in [1.0, run.diffusion.guidance] {
                    let guidance = Guidance::Text {
                        denoiser: &run.denoiser,
                        w: w.into(),
                    };
                    let eps = GuidedEps::new(guidance, &schedule, text.clone(), empty.clone())
                        .eps(z_t.clone(), t);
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
        let real = out.remove(0);
        Ok((real, out, (squares / count.max(1) as f64).sqrt()))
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
                stage: Stage::Sample { w, steps },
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

    /// The real windows, cut from `segments`, embedded, as the reference of every stage.
    fn reals(
        &self,
        windows: StageMotions,
        segments: Vec<usize>,
        evaluator: Option<&Evaluator>,
    ) -> Result<Reals> {
        let set = windows.motions.embed(evaluator)?;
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
            words: windows.words,
            segments,
            texts,
        })
    }

    /// Every column of `stage`'s motions `set` (embedded where the reals are), labelled by
    /// `words`.
    fn score(
        &self,
        stage: Stage,
        set: MotionSet,
        words: &[String],
        reals: &Reals,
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
        let queries = labelled(&set.joints, words);
        // a real window against the windows of the other clips, not against itself
        let same_clip = |q: usize, r: usize| {
            stage == Stage::Real && reals.segments.get(q) == reals.segments.get(r)
        };
        let references = labelled(&reals.set.joints, &reals.words);
        let recognition = recognise_excluding(&queries, &references, same_clip);
        // "a person [word]" for each motion, where there is an evaluator
        let texts: Vec<Vec<f32>> = if reals.texts.is_empty() {
            Vec::new()
        } else {
            words.iter().map(|w| reals.texts[w].clone()).collect()
        };
        let mut cols = columns(&set, None, &reals.set.embeddings, &texts, self.seed)?;
        let root: Vec<f64> = set
            .joints
            .iter()
            .map(|j| eval::root_speed(j, f64::from(motion::FPS)))
            .collect();
        cols.insert("root_speed".into(), mean(&root));
        cols.insert("recognition".into(), recognition.accuracy);
        let joint: Vec<f64> = set
            .joints
            .iter()
            .map(|j| eval::root_relative_speed(j, f64::from(motion::FPS)))
            .collect();
        Ok(StageScores {
            stage,
            motions: set.joints.len(),
            columns: cols,
            joint_speed_per_word: per_word(&joint, words),
            root_speed_per_word: per_word(&root, words),
            recognition_per_word: recognition.per_word,
            recognised_as: recognition.confusions,
        })
    }

    /// `diagnose_<split>_guidance.png`, joint speed against the guidance scale, and
    /// `diagnose_<split>_x0.png`, against the timestep of `x̂₀`; the real and reconstructed
    /// speeds as flat lines.
    fn plot(&self, report: &DiagnoseReport) -> Result<()> {
        let speed = |s: &StageScores| s.columns["joint_speed"];
        // the stages `x` picks (by its x value), as one curve
        let curve = |name: String, x: &dyn Fn(Stage) -> Option<f64>| render::Series {
            name,
            points: report
                .stages
                .iter()
                .filter_map(|s| Some((x(s.stage)?, speed(s))))
                .collect(),
        };
        // a stage's speed as a flat line over `xs`
        let flat = |stage: Stage, xs: &[f64]| -> Vec<render::Series> {
            report
                .stage(stage)
                .map(|s| render::Series {
                    name: stage.to_string(),
                    points: xs.iter().map(|&x| (x, speed(s))).collect(),
                })
                .into_iter()
                .collect()
        };
        let run_steps = report.run_steps;
        let mut g = vec![curve(
            format!("samples, {run_steps} DDIM steps"),
            &|k| match k {
                Stage::Sample { w, steps } if steps == run_steps => Some(w),
                _ => None,
            },
        )];
        for stage in [Stage::Real, Stage::VaeMean] {
            g.extend(flat(stage, &self.guidance));
        }
        let split = &self.split;
        render::curves(
            &g,
            "root-relative joint speed of samples (m/s)",
            "guidance scale w",
            &self.run.join(format!("diagnose_{split}_guidance.png")),
        )?;
        let ts: Vec<f64> = self.timesteps.iter().map(|&t| t as f64).collect();
        let mut x: Vec<render::Series> = [1.0, report.run_guidance]
            .into_iter()
            .map(|guidance| {
                curve(format!("x0, w={guidance}"), &|k| match k {
                    Stage::OneStep { t, w } if w == guidance => Some(t as f64),
                    _ => None,
                })
            })
            .collect();
        for stage in [Stage::Real, Stage::VaeMean] {
            x.extend(flat(stage, &ts));
        }
        render::curves(
            &x,
            "root-relative joint speed of one-step x0 (m/s)",
            "timestep t",
            &self.run.join(format!("diagnose_{split}_x0.png")),
        )
    }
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
    /// windows, then per word the share of the real joint speed each stage keeps.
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
        let interval = self
            .run_guidance_interval
            .map(|[lo, hi]| format!("; samples guided on timesteps {lo}–{hi} only"))
            .unwrap_or_default();
        let mut s = format!(
            "Diagnosis of {} on {} windows of the {} split (posterior means' RMS {:.3}{interval})\n\n| stage | motions |",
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
        let own = Stage::Sample {
            w: self.run_guidance,
            steps: self.run_steps,
        };
        if let (Some(real), Some(run)) = (self.stage(Stage::Real), self.stage(own)) {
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
        s.push_str(&self.stages_per_word(own));
        s
    }

    /// Per word, the share of the real joint speed that each stage keeps, with its
    /// recognition: the VAE's reconstructions, the one-step x̂₀ at the run's guidance at the
    /// smallest and the largest timestep, and the run's samples (`own`). Empty without the
    /// real windows.
    fn stages_per_word(&self, own: Stage) -> String {
        let Some(real) = self.stage(Stage::Real) else {
            return String::new();
        };
        let one_step: Vec<usize> = self
            .stages
            .iter()
            .filter_map(|st| match st.stage {
                Stage::OneStep { t, w } if w == self.run_guidance => Some(t),
                _ => None,
            })
            .collect();
        let w = self.run_guidance;
        let mut wanted = vec![Stage::VaeMean];
        if let (Some(&lo), Some(&hi)) = (one_step.iter().min(), one_step.iter().max()) {
            wanted.push(Stage::OneStep { t: lo, w });
            wanted.push(Stage::OneStep { t: hi, w });
        }
        wanted.push(own);
        let stages: Vec<&StageScores> = wanted.iter().filter_map(|&st| self.stage(st)).collect();
        let mut s = String::from(
            "\nPer word, the share of the real joint speed each stage keeps (recognised / windows)\n\n| word |",
        );
        for st in &stages {
            s.push_str(&format!(" {} |", st.stage));
        }
        s.push_str(&format!("\n|---|{}\n", "---|".repeat(stages.len())));
        for (word, r) in &real.joint_speed_per_word {
            s.push_str(&format!("| {word} |"));
            for st in &stages {
                let v = st
                    .joint_speed_per_word
                    .get(word)
                    .copied()
                    .unwrap_or(f64::NAN);
                let (c, n) = st
                    .recognition_per_word
                    .get(word)
                    .copied()
                    .unwrap_or_default();
                s.push_str(&format!(" {:.2} ({c}/{n}) |", v / r));
            }
            s.push('\n');
        }
        s
    }

    /// The scores of `stage`.
    pub fn stage(&self, stage: Stage) -> Option<&StageScores> {
        self.stages.iter().find(|s| s.stage == stage)
    }
}

/// Where `s2a diagnose` writes the report of `run` on `split`.
fn report_path(run: &Path, split: &str) -> PathBuf {
    run.join(format!("diagnose_{split}.json"))
}
