//! `s2a blending`: Table A4 (the supplementary's comparison of motion-blending methods) on
//! the embedded data.
//!
//! The cases are held-out two-action composites of `synth` (walk then jump, walk then turn),
//! generated with their own seed, so that none was seen in training; `synth` knows the frame
//! `s` the second action starts on. The window `[s − 20, s + 20)` of each keeps its first
//! and last 10 frames and loses the middle `gap` (20) frames, which each method fills:
//! - **SQUAD**: spherical quadrangle interpolation of every joint's local rotation through
//!   the frames beside the gap, the root linearly (`motion::interpolate`);
//! - **Linear**: the features blended linearly across the gap (what `s2a animate` starts from);
//! - **DoubleTake-style**: a second take of the linear window: its VAE latent noised afresh to
//!   the middle DDIM step and denoised with the combined words ("walks and then jumps"), with
//!   no inversion and no `G_m` (our reading of DoubleTake's transition refinement in a latent
//!   model);
//! - **Ours**: `s2a animate`'s blending (inversion, CFG and L-BFGS on `G_m`).
//!
//! The two diffusion rows paste their transition with the same seam correction. Each filled
//! window is scored against the ground-truth windows: FID of the T2M evaluator's motion
//! embeddings of the whole windows, AUJ and PJ of the jerk over the filled frames, the
//! transition region (`eval::jerk`; AUJ's reference is the ground truth's mean jerk there; a
//! PJ near the ground truth's is better), with 95 % bootstrap intervals over the cases.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use burn::prelude::*;
use data_prep::synth::actions::{ACTIONS, Action};
use data_prep::synth::generate;
use eval::jerk::{jerk_curve, transition_jerk};
use indicatif::{ProgressBar, ProgressStyle};
use model::GuidanceOrder;
use motion::interpolate::{RotationInterpolation, fill_gap};
use motion::{FEET_THRESHOLD, FeatureRow, Pose, Skeleton, process_file, recover_from_ric};
use rand::{Rng, SeedableRng};
use serde::Serialize;

use crate::shared::artifacts::AlignRun;
use crate::shared::blend::{Window, blend, junction_window, pasted, second_take};
use crate::shared::evaluator::Evaluator;

/// `s2a blending` arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct BlendingArgs {
    /// A `train-align` run (its control run's MLD blends).
    #[arg(long)]
    pub align: PathBuf,
    /// The T2M evaluator: a `train-evaluator` run, or the official folder with `--glove`.
    #[arg(long)]
    pub evaluator: PathBuf,
    /// GloVe folder of the official evaluator.
    #[arg(long)]
    pub glove: Option<PathBuf>,
    /// Composites per kind (walk then jump, walk then turn).
    #[arg(long, default_value_t = 60)]
    pub cases: usize,
    /// `synth` seed of the held-out composites (the embedded data of `scripts/main.sh` uses 0).
    #[arg(long, default_value_t = 2024)]
    pub seed: u64,
    /// Frames filled (the paper masks 20).
    #[arg(long, default_value_t = 20)]
    pub gap: usize,
    /// Frames of each window on each side of the second action's start.
    #[arg(long, default_value_t = 20)]
    pub half: usize,
    /// `τ₃` of our blending.
    #[arg(long, default_value_t = 1.0)]
    pub blend_strength: f64,
    /// Bootstrap resamples of the intervals.
    #[arg(long, default_value_t = 200)]
    pub bootstrap: usize,
    /// Output folder: `table_a4.md`, `table_a4.json`.
    #[arg(long)]
    pub out: PathBuf,
}

/// One held-out case.
struct Case {
    /// Its window's features, unnormalised, `[2 · half]` rows.
    features: Vec<FeatureRow>,
    /// The combined words.
    text: String,
}

/// A value with its 95 % bootstrap interval.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Interval {
    /// On all cases.
    pub value: f64,
    /// 2.5th percentile of the resamples.
    pub lo: f64,
    /// 97.5th percentile.
    pub hi: f64,
}

/// One row of Table A4.
#[derive(Debug, Clone, Serialize)]
pub struct BlendingRow {
    /// Method.
    pub method: String,
    /// FID against the ground-truth windows.
    pub fid: Interval,
    /// Area under the jerk curve against the ground truth's mean jerk.
    pub auj: Interval,
    /// Peak jerk.
    pub pj: Interval,
    /// The mean jerk curve over the filled frames, m/frame³.
    pub curve: Vec<f64>,
}

/// The composites and their combined words.
const KINDS: [(Action, &str); 2] = [
    (Action::WalkThenJump, "walks and then jumps"),
    (Action::WalkThenTurn, "walks and then turns"),
];

/// The held-out composites of `seed`: `per_kind` of each, with `half` frames on both sides
/// of the second action's start inside their clips.
fn cases(seed: u64, per_kind: usize, half: usize) -> Result<Vec<Case>> {
    let skeleton = Skeleton::default();
    let mut out = Vec::new();
    for (kind, text) in KINDS {
        let slot = ACTIONS
            .iter()
            .position(|&a| a == kind)
            .context("composites are synth actions")?;
        let mut found = 0;
        for m in 0..per_kind * 4 {
            if found == per_kind {
                break;
            }
            let clip = generate(seed, slot + ACTIONS.len() * m);
            let Some(s) = clip.second_action else {
                continue;
            };
            let features = process_file(&clip.joints, &skeleton, FEET_THRESHOLD)?;
            if s < half || s + half > features.len() {
                continue;
            }
            out.push(Case {
                features: features[s - half..s + half].to_vec(),
                text: text.into(),
            });
            found += 1;
        }
        if found < per_kind {
            bail!(
                "only {found} of {per_kind} {kind:?} composites of seed {seed} hold a {}-frame window",
                2 * half
            );
        }
    }
    Ok(out)
}

/// Rows `[T, 263]` of a `[1, T, 263]` tensor.
fn feature_rows(t: Tensor<3>) -> Result<Vec<FeatureRow>> {
    let v = t
        .into_data()
        .try_to_vec::<f32>()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    Ok(v.chunks(motion::FEATURE_DIM)
        .map(|r| std::array::from_fn(|c| r[c]))
        .collect())
}

/// The 95 % bootstrap interval of `stat` over `n` cases.
fn bootstrap(
    n: usize,
    resamples: usize,
    seed: u64,
    stat: impl Fn(&[usize]) -> Result<f64>,
) -> Result<Interval> {
    let all: Vec<usize> = (0..n).collect();
    let value = stat(&all)?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut draws: Vec<f64> = (0..resamples)
        .map(|_| {
            let idx: Vec<usize> = (0..n).map(|_| rng.random_range(0..n)).collect();
            stat(&idx)
        })
        .collect::<Result<_>>()?;
    draws.sort_by(f64::total_cmp);
    let at = |q: f64| {
        draws
            .get(((draws.len() as f64 - 1.0) * q).round() as usize)
            .copied()
            .unwrap_or(value)
    };
    Ok(Interval {
        value,
        lo: at(0.025),
        hi: at(0.975),
    })
}

impl BlendingArgs {
    /// Runs `s2a blending`.
    pub fn run(&self) -> Result<()> {
        if self.half < 4 || self.gap < 4 || self.gap / 2 + 2 > self.half {
            bail!(
                "--gap {} with --half {}: expected --half ≥ 4 and a gap of 4..=2·(half − 2) frames",
                self.gap,
                self.half
            );
        }
        let texts: Vec<String> = KINDS.iter().map(|(_, t)| t.to_string()).collect();
        let run = AlignRun::load(&self.align, &texts)?;
        let device = run.control.mld.device.clone();
        let max = run.control.mld.vae.max_frames();
        if 2 * self.half > max {
            bail!(
                "--half {}: a {}-frame window is longer than the VAE's {max} positions",
                self.half,
                2 * self.half
            );
        }
        let cases = cases(self.seed, self.cases, self.half)?;
        let evaluator = Evaluator::load(&self.evaluator, self.glove.as_deref(), &device)?;
        let methods = [
            "Ground truth",
            "SQUAD",
            "Linear",
            "DoubleTake-style",
            "Ours",
        ];
        let mut motions: Vec<Vec<Vec<Pose>>> = vec![Vec::new(); methods.len()];
        let bar = ProgressBar::new(cases.len() as u64).with_style(
            ProgressStyle::with_template("blending {bar:30} {pos}/{len} cases {per_sec} eta {eta}")
                .expect("valid template"),
        );
        for (i, case) in cases.iter().enumerate() {
            for (k, joints) in self.fill(&run, case, i as u64)?.into_iter().enumerate() {
                motions[k].push(joints);
            }
            bar.inc(1);
        }
        bar.finish_and_clear();
        let rows = self.score(&methods, &motions, &evaluator)?;
        self.write(&rows, cases.len())
    }

    /// The case's window five ways, joints `[2 · half]`: ground truth, SQUAD, linear,
    /// DoubleTake-style, ours.
    fn fill(&self, run: &AlignRun, case: &Case, index: u64) -> Result<Vec<Vec<Pose>>> {
        let control = &run.control;
        let norm = &control.mld.norm;
        let device = &control.mld.device;
        let flat: Vec<f32> = case.features.iter().flatten().copied().collect();
        let raw = Tensor::<3>::from_data(
            TensorData::new(flat, [1, 2 * self.half, motion::FEATURE_DIM]),
            device,
        );
        let x = ((raw - norm.mean.clone()) / norm.std.clone()).squeeze_dim::<2>(0);
        let (first, second) = (
            x.clone().slice(s![0..self.half, ..]),
            x.slice(s![self.half.., ..]),
        );
        let window = junction_window(&first, &second, self.half, self.gap)?;
        let gt = recover_from_ric(&case.features);
        let transition = window.transition.clone();
        let squad = fill_gap(
            &gt,
            transition.clone(),
            &Skeleton::default(),
            RotationInterpolation::Squad,
        );
        let text = control
            .texts
            .batch(std::slice::from_ref(&case.text), &[false], device)?;
        let mut guidance = run.config.guidance.clone();
        guidance.order = GuidanceOrder::Second;
        guidance.strength = self.blend_strength;
        guidance.timesteps = None;
        let ours = blend(control, &window, text.clone(), &guidance)?.features;
        let steps = control.mld.diffusion.sample_steps;
        let retake = second_take(
            control,
            &window,
            text,
            steps / 2,
            self.seed.wrapping_add(index),
        )?;
        let original = window.features.clone().squeeze_dim::<2>(0);
        let pasted = |decoded: Tensor<3>| -> Result<Vec<Pose>> {
            let whole = pasted(&decoded.squeeze_dim::<2>(0), &original, transition.clone());
            joints_of(
                &Window {
                    features: whole.unsqueeze::<3>(),
                    transition: transition.clone(),
                },
                norm,
            )
        };
        Ok(vec![
            gt,
            squad,
            joints_of(&window, norm)?,
            pasted(retake)?,
            pasted(ours)?,
        ])
    }

    /// Table A4's columns for every method.
    fn score(
        &self,
        methods: &[&str],
        motions: &[Vec<Vec<Pose>>],
        evaluator: &Evaluator,
    ) -> Result<Vec<BlendingRow>> {
        let skeleton = Skeleton::default();
        let features: Vec<Vec<Vec<FeatureRow>>> = motions
            .iter()
            .map(|m| {
                m.iter()
                    .map(|j| process_file(j, &skeleton, FEET_THRESHOLD))
                    .collect::<motion::Result<_>>()
            })
            .collect::<motion::Result<_>>()?;
        let embeddings: Vec<Vec<Vec<f32>>> = features
            .iter()
            .map(|f| evaluator.embed_motions(&f.iter().map(Vec::as_slice).collect::<Vec<_>>(), 64))
            .collect::<Result<_>>()?;
        // the jerk is read on the filled frames, the paper's transition region
        let lo = self.half - self.gap / 2;
        let around = lo..lo + self.gap;
        let gt_curves: Vec<f64> = motions[0]
            .iter()
            .flat_map(|j| jerk_curve(&j[around.clone()]))
            .collect();
        let reference = gt_curves.iter().sum::<f64>() / gt_curves.len().max(1) as f64;
        let n = motions[0].len();
        methods
            .iter()
            .enumerate()
            .map(|(k, name)| {
                let pick = |idx: &[usize], of: &[Vec<f32>]| {
                    idx.iter().map(|&i| of[i].clone()).collect::<Vec<_>>()
                };
                let fid = bootstrap(n, self.bootstrap, self.seed, |idx| {
                    Ok(eval::fid::fid(
                        &pick(idx, &embeddings[0]),
                        &pick(idx, &embeddings[k]),
                    )?)
                })?;
                let jerk = |idx: &[usize]| -> Result<eval::jerk::TransitionJerk> {
                    let windows: Vec<&[Pose]> = idx
                        .iter()
                        .map(|&i| &motions[k][i][around.clone()])
                        .collect();
                    Ok(transition_jerk(&windows, reference)?)
                };
                let auj = bootstrap(n, self.bootstrap, self.seed + 1, |idx| Ok(jerk(idx)?.auj))?;
                let pj = bootstrap(n, self.bootstrap, self.seed + 2, |idx| Ok(jerk(idx)?.pj))?;
                let all: Vec<usize> = (0..n).collect();
                let curve = jerk(&all)?.curve;
                Ok(BlendingRow {
                    method: name.to_string(),
                    fid,
                    auj,
                    pj,
                    curve,
                })
            })
            .collect()
    }

    /// `table_a4.md` and `table_a4.json`.
    fn write(&self, rows: &[BlendingRow], cases: usize) -> Result<()> {
        std::fs::create_dir_all(&self.out)
            .with_context(|| format!("{}: cannot create", self.out.display()))?;
        let cell = |v: &Interval| format!("{:.4} [{:.4}, {:.4}]", v.value, v.lo, v.hi);
        let gt_pj = rows.first().map(|r| r.pj.value).unwrap_or(f64::NAN);
        let mut md = format!(
            "## Table A4: motion blending on held-out composites of the embedded data\n\n{cases} composites (walk then jump, walk then turn; synth seed {}), the middle {} of {} frames around the second action's start filled. FID on the whole windows, AUJ and PJ over the filled frames (a PJ near the ground truth's is better); 95 % bootstrap intervals over the cases ({} resamples).\n\n| method | FID ↓ | AUJ ↓ | PJ (GT = {gt_pj:.4}) |\n|---|---|---|---|\n",
            self.seed,
            self.gap,
            2 * self.half,
            self.bootstrap
        );
        for r in rows {
            md.push_str(&format!(
                "| {} | {} | {} | {} |\n",
                r.method,
                cell(&r.fid),
                cell(&r.auj),
                cell(&r.pj)
            ));
        }
        md.push_str(&orderings(rows));
        motion::io::write_atomic(&self.out.join("table_a4.md"), md.as_bytes())?;
        let json = serde_json::to_string_pretty(&rows)?;
        motion::io::write_atomic(&self.out.join("table_a4.json"), json.as_bytes())?;
        print!("{md}");
        Ok(())
    }
}

/// The paper's Table A4 ordering, ours lowest in FID and AUJ against each other blend: holds
/// where the bootstrap intervals are apart, fails where apart the wrong way, else tie. The
/// intervals come from the same cases, so apart is a conservative reading of a paired
/// difference.
fn orderings(rows: &[BlendingRow]) -> String {
    let Some(ours) = rows.iter().find(|r| r.method == "Ours") else {
        return String::new();
    };
    let mut out = String::from("\nOrderings of the paper (ours lowest):\n\n");
    let others = rows
        .iter()
        .filter(|r| !["Ours", "Ground truth"].contains(&r.method.as_str()));
    for other in others {
        for (label, a, b) in [
            ("FID", &ours.fid, &other.fid),
            ("AUJ", &ours.auj, &other.auj),
        ] {
            let verdict = match (a.hi < b.lo, b.hi < a.lo) {
                (true, _) => eval::Verdict::Holds,
                (_, true) => eval::Verdict::Fails,
                _ => eval::Verdict::Tie,
            };
            out.push_str(&format!(
                "- {label}: Ours < {}: **{}** ({:.4} [{:.4}, {:.4}] against {:.4} [{:.4}, {:.4}])\n",
                other.method,
                verdict.name(),
                a.value,
                a.lo,
                a.hi,
                b.value,
                b.lo,
                b.hi
            ));
        }
    }
    out
}

/// Global joints of a window's normalised features.
fn joints_of(window: &Window, norm: &model::FeatureNorm) -> Result<Vec<Pose>> {
    let raw = feature_rows(norm.denormalize(window.features.clone()))?;
    Ok(recover_from_ric(&raw))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_orderings_read_the_bootstrap_intervals() {
        let at = |value: f64, half: f64| Interval {
            value,
            lo: value - half,
            hi: value + half,
        };
        let row = |method: &str, fid: Interval, auj: Interval| BlendingRow {
            method: method.into(),
            fid,
            auj,
            pj: at(0.0, 0.0),
            curve: Vec::new(),
        };
        let rows = [
            row("Ground truth", at(0.0, 0.0), at(0.2, 0.01)),
            row("SQUAD", at(10.0, 3.0), at(0.42, 0.001)),
            row("Ours", at(2.0, 1.0), at(0.35, 0.01)),
            row("DoubleTake-style", at(3.7, 1.5), at(0.20, 0.06)),
        ];
        let o = orderings(&rows);
        assert!(o.contains("- FID: Ours < SQUAD: **holds**"), "{o}");
        assert!(o.contains("- AUJ: Ours < SQUAD: **holds**"), "{o}");
        assert!(o.contains("- FID: Ours < DoubleTake-style: **tie**"), "{o}");
        assert!(
            o.contains("- AUJ: Ours < DoubleTake-style: **fails**"),
            "{o}"
        );
        assert!(!o.contains("Ground truth"), "{o}");
    }
}
