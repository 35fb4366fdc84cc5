//! The run-artifacts layer: what a run directory holds and how a later stage loads it. Every
//! stage reads earlier runs through here and writes its own files with these helpers; no
//! stage imports another.
//!
//! A run directory holds `config.toml` (the resolved configuration), `checkpoint/model.bpk`
//! (weights), `Mean.npy`/`Std.npy` (the feature statistics it normalised with), a link file
//! naming the run it builds on ([`VAE_LINK`], [`MLD_LINK`]), and for a control run
//! [`CONDITION_STATS`]; evaluation writes [`EvaluationReport`]s beside them.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use burn::prelude::*;
use data::{ConditionStats, FeatureStats, PositionStats, Protocol};
use model::generator_loss::ConditionNorm;
use model::{
    AlignmentScores, Backend, ConditionGuidance, ConditionSource, ControlledDenoiser, Denoiser,
    DenoiserConfig, DiffusionConfig, FeatureNorm, LatentMap, LatentNorm, LatentStats, Mapper,
    MotionVae, PositionNorm, Sampler,
};
use motion::Pose;
use serde::{Deserialize, Serialize};

use crate::shared::columns::Stat;
use crate::shared::config::ExperimentConfig;
use crate::shared::texts::{TextSource, TextTable};

/// The resolved configuration of a run.
pub const CONFIG: &str = "config.toml";
/// File in a run naming the `train-vae` run it builds on.
pub const VAE_LINK: &str = "vae_run.txt";
/// File in a run naming the `train-mld` run it builds on.
pub const MLD_LINK: &str = "mld_run.txt";
/// File in a `train-align` run naming the `train-control` run whose generator it feeds.
pub const CONTROL_LINK: &str = "control_run.txt";
/// File in a `train-lift` run naming the `train-control` run its lifted conditions feed.
pub const LIFT_LINK: &str = "lifted_control_run.txt";
/// File in a `train-retrieval` run naming the `train-tmr` run it started from.
pub const TMR_LINK: &str = "tmr_run.txt";
/// File in a `train-retrieval` run naming the `train-align` run whose 2D encoders it started
/// from and whose control run gives the evaluation cases.
pub const ALIGN_LINK: &str = "align_run.txt";
/// File in a `train-control` run holding the condition statistics it normalised with.
pub const CONDITION_STATS: &str = "condition_stats.json";

/// File in a `train-mld` run holding the latent statistics of `diffusion.latent_norm`.
pub const LATENT_STATS: &str = "latent_stats.json";

/// The checkpointed weights of `run`.
pub fn model_file(run: &Path) -> PathBuf {
    run.join("checkpoint").join("model.bpk")
}

/// Writes `bytes` to `path` atomically (temporary file, then rename).
pub fn write_file(path: &Path, bytes: &[u8]) -> Result<()> {
    motion::io::write_atomic(path, bytes)
        .with_context(|| format!("{}: cannot write", path.display()))
}

/// Writes `value` as pretty JSON to `path` atomically.
pub fn write_json(path: &Path, value: &impl Serialize) -> Result<()> {
    write_file(path, &serde_json::to_vec_pretty(value)?)
}

/// The configuration `run` recorded; `kind` names the stage that writes such runs, for the
/// message when it is not one.
pub fn read_config(run: &Path, kind: &str) -> Result<ExperimentConfig> {
    ExperimentConfig::read(&run.join(CONFIG))
        .with_context(|| format!("{}: not a {kind} run", run.display()))
}

/// Records in `run/<link>` the run `target` builds on (its canonical path).
pub fn write_link(run: &Path, link: &str, target: &Path) -> Result<()> {
    let target = std::fs::canonicalize(target)
        .with_context(|| format!("{}: no such run", target.display()))?;
    write_file(
        &run.join(link),
        format!("{}\n", target.display()).as_bytes(),
    )
}

/// The run directory recorded in `run/<link>` ([`VAE_LINK`], [`MLD_LINK`]).
pub fn linked_run(run: &Path, link: &str) -> Result<PathBuf> {
    let file = run.join(link);
    let text = std::fs::read_to_string(&file)
        .with_context(|| format!("{}: cannot read (wrong kind of run?)", file.display()))?;
    Ok(PathBuf::from(text.trim()))
}

/// Records the feature statistics a run normalises with (`Mean.npy`, `Std.npy`), so that
/// sampling does not need the dataset.
pub fn save_stats(run: &Path, stats: &FeatureStats) -> Result<()> {
    for (name, v) in [("Mean.npy", &stats.mean), ("Std.npy", &stats.std)] {
        let path = run.join(name);
        motion::io::write_npy(&path, &[v.len()], v)
            .with_context(|| format!("{}: cannot write", path.display()))?;
    }
    Ok(())
}

/// The statistics [`save_stats`] wrote into `run`.
pub fn read_stats(run: &Path) -> Result<FeatureStats> {
    Ok(FeatureStats::read(
        &run.join("Mean.npy"),
        &run.join("Std.npy"),
    )?)
}

/// How the `train-mld` run `run` (configured with `diffusion`) maps VAE latents of shape
/// `[k, d]` onto `z₀`: with the statistics it recorded in [`LATENT_STATS`] where its
/// `latent_norm` needs them.
pub fn mld_latents(
    run: &Path,
    diffusion: &DiffusionConfig,
    shape: [usize; 2],
) -> Result<LatentMap> {
    let stats = match diffusion.latent_norm {
        LatentNorm::None => None,
        LatentNorm::PerElement => {
            let path = run.join(LATENT_STATS);
            let bytes = std::fs::read(&path).with_context(|| {
                format!("{}: cannot read (diffusion.latent_norm = \"per_element\" needs the statistics train-mld writes)", path.display())
            })?;
            let stats: LatentStats = serde_json::from_slice(&bytes).with_context(|| {
                format!(
                    "{}: not a latent-statistics file (shape, mean, std)",
                    path.display()
                )
            })?;
            Some(stats)
        }
    };
    diffusion
        .latents(stats, shape)
        .with_context(|| format!("{}: latent statistics", run.join(LATENT_STATS).display()))
}

/// Row-major `22 × 3` values of a pose.
pub fn flat(p: &Pose) -> Vec<f32> {
    p.iter().flatten().copied().collect()
}

/// The condition statistics of the data crate on the device (the condition losses').
pub fn condition_norm(stats: &data::ConditionStats, device: &Device) -> ConditionNorm {
    let (t, k) = (&stats.trajectory, &stats.keypose);
    ConditionNorm {
        trajectory: PositionNorm::new(&flat(&t.mean), &flat(&t.std), device),
        keypose: PositionNorm::new(&flat(&k.mean), &flat(&k.std), device),
    }
}

/// [`CONDITION_STATS`]: means and stds, row-major `22 × 3` each.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct ConditionStatsFile {
    trajectory_mean: Vec<f32>,
    trajectory_std: Vec<f32>,
    keypose_mean: Vec<f32>,
    keypose_std: Vec<f32>,
}

/// Records the condition statistics a control run normalises with.
pub fn save_condition_stats(run: &Path, s: &ConditionStats) -> Result<()> {
    let file = ConditionStatsFile {
        trajectory_mean: flat(&s.trajectory.mean),
        trajectory_std: flat(&s.trajectory.std),
        keypose_mean: flat(&s.keypose.mean),
        keypose_std: flat(&s.keypose.std),
    };
    write_json(&run.join(CONDITION_STATS), &file)
}

/// The condition statistics a `train-control` run recorded (so that evaluation normalises
/// exactly as training did, without reloading the training split).
pub fn read_condition_stats(run: &Path) -> Result<ConditionStats> {
    let path = run.join(CONDITION_STATS);
    let bytes = std::fs::read(&path)
        .with_context(|| format!("{}: cannot read (not a train-control run?)", path.display()))?;
    let f: ConditionStatsFile = serde_json::from_slice(&bytes)
        .with_context(|| format!("{}: not a condition-statistics file", path.display()))?;
    let pose = |field: &str, v: &[f32]| -> Result<Pose> {
        if v.len() != 66 {
            bail!(
                "{}: {field} has {} values, expected 66 (22 joints × 3)",
                path.display(),
                v.len()
            );
        }
        Ok(std::array::from_fn(|j| {
            [v[3 * j], v[3 * j + 1], v[3 * j + 2]]
        }))
    };
    let stats = |m: (&str, &[f32]), s: (&str, &[f32])| -> Result<PositionStats> {
        Ok(PositionStats {
            mean: pose(m.0, m.1)?,
            std: pose(s.0, s.1)?,
        })
    };
    Ok(ConditionStats {
        trajectory: stats(
            ("trajectory_mean", &f.trajectory_mean),
            ("trajectory_std", &f.trajectory_std),
        )?,
        keypose: stats(
            ("keypose_mean", &f.keypose_mean),
            ("keypose_std", &f.keypose_std),
        )?,
    })
}

/// Weights of `module` from `file`, with the file named in the error.
pub(crate) fn load_weights<M: Module>(module: M, file: &Path, what: &str) -> Result<M> {
    if !file.exists() {
        bail!("{}: no {what} checkpoint", file.display());
    }
    // burn's `RecordError` can display as nothing; its debug form names the mismatch
    module
        .try_load_file(file)
        .map_err(|e| anyhow::anyhow!("{}: cannot load the {what}: {e:?}", file.display()))
}

/// The denoiser of `config` reading `text_dim`-wide embeddings, with the weights of the
/// `train-mld` run `run`, on `device` (training mode; call `.valid()` to freeze).
pub fn load_denoiser(
    config: &DenoiserConfig,
    text_dim: usize,
    run: &Path,
    device: &Device,
) -> Result<Denoiser> {
    load_weights(config.init(text_dim, device), &model_file(run), "denoiser")
}

/// A trained motion VAE: a `train-vae` run.
pub struct VaeRun {
    /// Its recorded configuration.
    pub config: ExperimentConfig,
    /// The VAE (evaluation mode).
    pub vae: MotionVae,
}

impl VaeRun {
    /// Loads the VAE of the `train-vae` run `run` on `device`.
    pub fn load(run: &Path, device: &Device) -> Result<Self> {
        let config = read_config(run, "train-vae")?;
        let vae = load_weights(config.vae.init(device), &model_file(run), "VAE")?.valid();
        Ok(Self { config, vae })
    }
}

/// A trained text-to-motion generator: the frozen VAE and MLD denoiser of a `train-mld` run,
/// with its sampler settings, text table and feature statistics.
pub struct MldRun {
    /// The denoiser (evaluation mode).
    pub denoiser: Denoiser,
    /// The VAE (evaluation mode).
    pub vae: MotionVae,
    /// Sampler settings (steps, η, guidance; commands may override them).
    pub diffusion: DiffusionConfig,
    /// How the VAE's latents map onto the diffusion's `z₀`.
    pub latents: LatentMap,
    /// Action-word embeddings (and the empty prompt).
    pub texts: TextTable,
    /// Feature statistics of the training data.
    pub norm: FeatureNorm,
    /// Device.
    pub device: Device,
}

impl MldRun {
    /// Loads the `train-mld` run `run` on the default device; `words` are embedded (and
    /// cached in the run).
    pub fn load(run: &Path, words: &[String]) -> Result<Self> {
        Self::load_with(run, words, None)
    }

    /// [`Self::load`] with the embeddings read from `embeddings` where given
    /// ([`crate::shared::texts::EmbeddingFile`]) instead of the run's text encoder.
    pub fn load_with(run: &Path, words: &[String], embeddings: Option<&Path>) -> Result<Self> {
        let config = read_config(run, "train-mld")?;
        Self::load_from(
            run,
            words,
            &TextSource::open(&config.data.text_model, embeddings)?,
        )
    }

    /// [`Self::load`] with `words` embedded by `source`.
    pub fn load_from(run: &Path, words: &[String], source: &TextSource) -> Result<Self> {
        let config = read_config(run, "train-mld")?;
        let device = Backend::from_env()?.device();
        let VaeRun {
            config: vae_config,
            vae,
        } = VaeRun::load(&linked_run(run, VAE_LINK)?, &device)?;
        let latents = mld_latents(run, &config.diffusion, vae_config.vae.latent_shape())?;
        let texts = source.table(run, words)?;
        let denoiser = load_denoiser(&config.denoiser, texts.dim, run, &device)
            .with_context(|| match source {
                TextSource::File(f) => format!(
                    "{}: {}-dim text embeddings: the run's denoiser reads the width of the \
                     text encoder it was trained with",
                    f.path.display(),
                    f.dim
                ),
                TextSource::Encoder(_) => format!("{}: the denoiser", run.display()),
            })?
            .valid();
        let stats = read_stats(run)?;
        Ok(Self {
            denoiser,
            vae,
            diffusion: config.diffusion,
            latents,
            texts,
            norm: FeatureNorm::new(&stats.mean, &stats.std, &device),
            device,
        })
    }
}

impl MldRun {
    /// The sampler of the current `diffusion` settings (overrides included); an error names
    /// the setting out of range.
    pub fn sampler(&self) -> Result<Sampler> {
        Ok(self.diffusion.sampler()?)
    }
}

/// A trained 3D-conditioned generator: a `train-control` run on its frozen MLD.
pub struct ControlRun {
    /// Its recorded configuration.
    pub config: ExperimentConfig,
    /// The MLD run it builds on.
    pub mld: MldRun,
    /// The generator (evaluation mode).
    pub model: ControlledDenoiser,
    /// The condition statistics it normalised with.
    pub stats: ConditionStats,
    /// Embeddings of `words` (cached in the control run).
    pub texts: TextTable,
}

/// Fails unless `run` was written by `train-control` (it names an MLD run and holds condition
/// statistics); `flag` names the option that pointed at it.
pub fn check_control_run(run: &Path, flag: &str) -> Result<()> {
    let kind = if run.join(CONTROL_LINK).exists() {
        "a train-align run"
    } else if run.join(LIFT_LINK).exists() {
        "a train-lift run"
    } else if run.join(MLD_LINK).exists() && run.join(CONDITION_STATS).exists() {
        return Ok(());
    } else if run.join(VAE_LINK).exists() {
        "a train-mld run"
    } else if run.join(CONFIG).exists() {
        "a run of another stage (train-vae or train-evaluator)"
    } else {
        "not a run directory"
    };
    bail!(
        "{}: {flag} expects a train-control run, but this is {kind} (no {MLD_LINK} and \
         {CONDITION_STATS})",
        run.display()
    )
}

impl ControlRun {
    /// Loads the `train-control` run `run` and its MLD; `words` are embedded.
    pub fn load(run: &Path, words: &[String]) -> Result<Self> {
        Self::load_with(run, words, None)
    }

    /// [`Self::load`] with the embeddings read from `embeddings` where given.
    pub fn load_with(run: &Path, words: &[String], embeddings: Option<&Path>) -> Result<Self> {
        check_control_run(run, "the run")?;
        let config = read_config(run, "train-control")?;
        Self::load_from(
            run,
            words,
            &TextSource::open(&config.data.text_model, embeddings)?,
        )
    }

    /// [`Self::load`] with `words` embedded by `texts` (the MLD's empty prompt too).
    pub fn load_from(run: &Path, words: &[String], texts: &TextSource) -> Result<Self> {
        check_control_run(run, "the run")?;
        let config = read_config(run, "train-control")?;
        let mld = MldRun::load_from(&linked_run(run, MLD_LINK)?, &[], texts)?;
        let stats = read_condition_stats(run)?;
        let texts = texts.table(run, words)?;
        let generator = config.control.init(mld.denoiser.clone(), &mld.device);
        let model = load_weights(generator, &model_file(run), "generator")?.valid();
        Ok(Self {
            config,
            mld,
            model,
            stats,
            texts,
        })
    }
}

/// A trained mapper: the 2D encoders of a `train-align` run and the frozen control run they
/// feed.
pub struct AlignRun {
    /// Its recorded configuration.
    pub config: ExperimentConfig,
    /// The control run (its generator unchanged by the mapper's training).
    pub control: ControlRun,
    /// The 2D encoders (evaluation mode, on the control run's device).
    pub mapper: Mapper,
}

impl AlignRun {
    /// Whether `run` is a `train-align` run.
    pub fn is_align_run(run: &Path) -> bool {
        run.join(CONTROL_LINK).exists()
    }

    /// Loads the `train-align` run `run` and its control run; `words` are embedded.
    pub fn load(run: &Path, words: &[String]) -> Result<Self> {
        Self::load_with(run, words, None)
    }

    /// [`Self::load`] with the embeddings read from `embeddings` where given.
    pub fn load_with(run: &Path, words: &[String], embeddings: Option<&Path>) -> Result<Self> {
        let control = read_config(&linked_run(run, CONTROL_LINK)?, "train-control")?;
        let texts = TextSource::open(&control.data.text_model, embeddings)?;
        Self::load_from(run, words, &texts)
    }

    /// [`Self::load`] with `words` embedded by `texts`.
    pub fn load_from(run: &Path, words: &[String], texts: &TextSource) -> Result<Self> {
        let config = read_config(run, "train-align")?;
        let control = ControlRun::load_from(&linked_run(run, CONTROL_LINK)?, words, texts)?;
        let fresh = config
            .mapper
            .init(&config.control, None, &control.mld.device);
        let mapper = load_weights(fresh, &model_file(run), "mapper")?.valid();
        Ok(Self {
            config,
            control,
            mapper,
        })
    }
}

/// A trained lifter of the Lift-and-Control baseline and the frozen control run it feeds.
pub struct LiftRun {
    /// Its recorded configuration.
    pub config: ExperimentConfig,
    /// The 3D-conditioned control run.
    pub control: ControlRun,
    /// The lifter (evaluation mode, on the control run's device).
    pub lifter: model::Lifter,
    /// The condition statistics it lifts into (the control run's).
    pub norm: ConditionNorm,
}

impl LiftRun {
    /// Whether `run` is a `train-lift` run.
    pub fn is_lift_run(run: &Path) -> bool {
        run.join(LIFT_LINK).exists()
    }

    /// Loads the `train-lift` run `run` and its control run; `words` are embedded (read from
    /// `embeddings` where given, as [`ControlRun::load_with`]).
    pub fn load_with(run: &Path, words: &[String], embeddings: Option<&Path>) -> Result<Self> {
        let config = read_config(run, "train-lift")?;
        let control = ControlRun::load_with(&linked_run(run, LIFT_LINK)?, words, embeddings)?;
        let device = control.mld.device.clone();
        let lifter = load_weights(config.lifter.init(&device), &model_file(run), "lifter")?.valid();
        let norm = condition_norm(&read_condition_stats(run)?, &device);
        Ok(Self {
            config,
            control,
            lifter,
            norm,
        })
    }
}

/// The row name of the Motion Retrieval baseline.
pub const RETRIEVAL_ROW: &str = "Motion Retrieval";

/// The row name of the Lift-and-Control baseline.
pub const LIFT_ROW: &str = "Lift-and-Control";

/// How well a lifter lifts the evaluated cases (mean ± 95 % CI over the cases).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LiftingErrors {
    /// Cases scored.
    pub cases: usize,
    /// MPJPE of the lifted root-relative 3D keypose, metres.
    pub keypose_mpjpe_m: Stat,
    /// Mean distance of the lifted 3D trajectory points from the truth, per case, metres.
    pub trajectory_error_m: Stat,
}

impl LiftingErrors {
    /// The errors of per-case values.
    pub fn of(keypose: &[f64], trajectory: &[f64]) -> Result<Self> {
        Ok(Self {
            cases: keypose.len(),
            keypose_mpjpe_m: Stat::of(keypose)?,
            trajectory_error_m: Stat::of(trajectory)?,
        })
    }
}

/// Condition errors of one evaluated generator (means over the replications).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct ConditionErrors {
    /// Samples scored.
    pub samples: usize,
    /// Keypose MPJPE-3D, root-relative, over keypose frames, metres.
    pub keypose_mpjpe_3d_m: f64,
    /// Trajectory Avg.Err-3D, over each sequence's controlled joint-frames, then over
    /// sequences, metres.
    pub trajectory_error_3d_m: f64,
}

impl ConditionErrors {
    /// The errors in a row of [`EvaluationReport::columns`] of `samples` cases.
    pub fn of(row: &BTreeMap<String, Stat>, samples: usize) -> Self {
        let mean = |k: &str| row.get(k).map_or(f64::NAN, |s| s.mean);
        Self {
            samples,
            keypose_mpjpe_3d_m: mean("mpjpe_3d"),
            trajectory_error_3d_m: mean("avg_err_3d"),
        }
    }
}

/// Rows of an [`EvaluationReport`]: each row's columns, mean and 95 % CI over replications.
pub type RowTable = BTreeMap<String, BTreeMap<String, Stat>>;

/// Row of an [`EvaluationReport`]: the frozen MLD without control.
pub const MLD_ROW: &str = "MLD without control";
/// Row of an [`EvaluationReport`]: the ground truth through the frozen VAE (the floor).
pub const VAE_ROW: &str = "VAE reconstruction";
/// Row of an [`EvaluationReport`]: a second draw of real test motions.
pub const REAL_ROW: &str = "Real motion";

/// The columns of the paper's Tables 1 and 2, in their order, with their headings.
pub const TABLE_COLUMNS: [(&str, &str); 15] = [
    ("fid", "FID ↓"),
    ("foot_skating", "Foot skating ↓"),
    ("mpjpe_2d", "MPJPE-2D ↓"),
    ("mpjpe_3d", "MPJPE-3D ↓"),
    ("avg_err_2d", "Avg.Err-2D ↓"),
    ("avg_err_3d", "Avg.Err-3D ↓"),
    ("traj_fail_50cm", "Traj.Err (50 cm) ↓"),
    ("kps_fail_50cm", "Loc.Err (50 cm) ↓"),
    ("matching_score", "MM-Dist ↓"),
    ("r_precision_top1", "R@1 ↑"),
    ("r_precision_top2", "R@2 ↑"),
    ("r_precision_top3", "R@3 ↑"),
    ("diversity", "Diversity →"),
    ("traj_fail_20cm", "Traj.Err (20 cm) ↓"),
    ("joint_speed", "Joint speed (m/s)"),
];

/// A Markdown table of named rows of [`Stat`]s, in [`TABLE_COLUMNS`] order: the columns of
/// `only` (all of them when empty), or else those some row has.
pub fn stat_table<'a>(
    rows: impl Iterator<Item = (String, &'a BTreeMap<String, Stat>)>,
    only: &[&str],
) -> String {
    let rows: Vec<_> = rows.collect();
    let present: Vec<_> = TABLE_COLUMNS
        .iter()
        .filter(|(k, _)| match only {
            [] => rows.iter().any(|(_, row)| row.contains_key(*k)),
            _ => only.contains(k),
        })
        .collect();
    let heads: Vec<&str> = present.iter().map(|(_, h)| *h).collect();
    let mut out = format!(
        "| row | {} |\n|---|{}\n",
        heads.join(" | "),
        "---|".repeat(present.len())
    );
    for (name, row) in rows {
        let cells: Vec<String> = present
            .iter()
            .map(|(k, _)| {
                row.get(*k)
                    .map_or("–".into(), |s| format!("{:.4} ± {:.4}", s.mean, s.ci95))
            })
            .collect();
        out.push_str(&format!("| {name} | {} |\n", cells.join(" | ")));
    }
    out
}

/// The row name of a generator trained on 2D conditions directly.
pub const DIRECT_ROW: &str = "Direct 2D-to-Motion";

/// How well a mapper's 2D tokens stand in for the 3D ones, per condition.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TokenAlignment {
    /// Trajectory tokens.
    pub trajectory: AlignmentScores,
    /// Keypose tokens (absent without a keypose encoder).
    pub keypose: Option<AlignmentScores>,
}

/// A mapper's alignment on the evaluated cases, before (a fresh initialisation) and after
/// `train-align`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AlignmentReport {
    /// A fresh mapper seeded as the run's.
    pub before: TokenAlignment,
    /// The trained mapper.
    pub after: TokenAlignment,
}

impl AlignmentReport {
    /// A Markdown table: one row per condition and state.
    pub fn markdown(&self) -> String {
        let mut out = String::from(
            "| tokens | state | paired cosine | unpaired cosine | top-1 in 32 |\n|---|---|---|---|---|\n",
        );
        for (state, t) in [("before", &self.before), ("after", &self.after)] {
            let rows = [("trajectory", Some(t.trajectory)), ("keypose", t.keypose)];
            for (name, s) in rows {
                if let Some(s) = s {
                    out.push_str(&format!(
                        "| {name} | {state} | {:.3} | {:.3} | {:.3} |\n",
                        s.paired_cosine, s.unpaired_cosine, s.top1
                    ));
                }
            }
        }
        out
    }
}

/// The report `s2a evaluate` writes (`RUN/eval_<protocol>_<split>….json`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EvaluationReport {
    /// The protocol.
    pub protocol: Protocol,
    /// Split.
    pub split: String,
    /// The generator variant (its Rust name).
    pub variant: String,
    /// Text guidance scale `w`.
    pub text_guidance: f64,
    /// How guidance treats the conditions of the controlled row.
    pub guidance: ConditionGuidance,
    /// The controlled generator.
    pub controlled: ConditionErrors,
    /// The frozen MLD without control, same noise.
    pub mld_without_control: ConditionErrors,
    /// The ground-truth window through the frozen VAE (posterior mean): the floor no
    /// generator decoding through it can beat.
    pub vae_reconstruction: ConditionErrors,
    /// Replications behind every mean and CI.
    #[serde(default)]
    pub replications: usize,
    /// How the intervals over the replications were formed (left out when official).
    #[serde(default, skip_serializing_if = "eval::IntervalMethod::is_official")]
    pub interval: eval::IntervalMethod,
    /// What the controlled row generated from.
    #[serde(default)]
    pub conditions: ConditionSource,
    /// For a mapper: its alignment before and after training.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub alignment: Option<AlignmentReport>,
    /// For Lift-and-Control: the lifter's errors on the evaluated cases.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lifting: Option<LiftingErrors>,
    /// The inference guidance of the controlled row (2D input), absent when off.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inference_guidance: Option<model::InferenceGuidanceConfig>,
    /// The evaluator of the embedding columns, if one was given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub evaluator: Option<PathBuf>,
    /// Every column per row (the variant, "MLD without control", "VAE reconstruction",
    /// "Real motion"): mean and 95 % CI over the replications.
    #[serde(default)]
    pub columns: RowTable,
    /// Per action word, the MLD without control and the real motions of that word's cases
    /// in every column but the matching ones (one text per word: nothing to rank).
    #[serde(default)]
    pub per_word: BTreeMap<String, RowTable>,
}

impl EvaluationReport {
    /// The rows and columns as Markdown tables (`mean ± ci95`; "–" where a row has no
    /// value): the report's rows, then the per-word rows.
    pub fn markdown(&self) -> String {
        let mut out = format!(
            "n = {} replications (generation noise, shuffles and pairs reseeded; one trained run), {}.\n\n",
            self.replications,
            self.interval.describe()
        );
        out.push_str(&stat_table(
            self.columns.iter().map(|(k, v)| (k.clone(), v)),
            &[],
        ));
        if let Some(a) = &self.alignment {
            out.push_str("\nAlignment of the 2D tokens with the 3D ones:\n\n");
            out.push_str(&a.markdown());
        }
        if let Some(l) = &self.lifting {
            out.push_str(&format!(
                "\nLifting ({} cases): keypose MPJPE {:.4} ± {:.4} m, trajectory error {:.4} ± \
                 {:.4} m\n",
                l.cases,
                l.keypose_mpjpe_m.mean,
                l.keypose_mpjpe_m.ci95,
                l.trajectory_error_m.mean,
                l.trajectory_error_m.ci95
            ));
        }
        if !self.per_word.is_empty() {
            out.push_str("\nPer action word:\n\n");
            let rows = self
                .per_word
                .iter()
                .flat_map(|(w, rows)| rows.iter().map(move |(r, v)| (format!("{w}: {r}"), v)));
            out.push_str(&stat_table(rows, &[]));
        }
        out
    }

    /// Reads a report `s2a evaluate` wrote.
    pub fn read(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path)
            .with_context(|| format!("{}: run s2a evaluate first", path.display()))?;
        serde_json::from_slice(&bytes)
            .with_context(|| format!("{}: not an evaluation report", path.display()))
    }
}

/// File in a `train-tmr` run recording the text encoder whose token states it reads.
pub const TMR_TEXT: &str = "tmr_text.json";

/// What a TMR run's text encoder was: its name and token-state width.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TmrText {
    /// [`text::TextEncoder::name`] of the encoder.
    pub encoder: String,
    /// Width `H` of its token states.
    pub token_dim: usize,
}

/// A trained `train-tmr` run: its config, the frozen TMR and its text encoder.
pub struct TmrRun {
    /// Its recorded configuration.
    pub config: ExperimentConfig,
    /// TMR in evaluation mode, on the default device.
    pub tmr: model::Tmr,
    /// The text encoder it was trained on (loaded from the config's `data.text_model`).
    pub encoder: Box<dyn text::TextEncoder>,
    /// The device of `tmr`.
    pub device: Device,
}

impl TmrRun {
    /// Loads the `train-tmr` run `run`; its text encoder must be the one it recorded.
    pub fn load(run: &Path) -> Result<Self> {
        let config = read_config(run, "train-tmr")?;
        let record = run.join(TMR_TEXT);
        let text: TmrText = serde_json::from_slice(
            &std::fs::read(&record)
                .with_context(|| format!("{}: not a train-tmr run", record.display()))?,
        )
        .with_context(|| {
            format!(
                "{}: expected {{\"encoder\", \"token_dim\"}}",
                record.display()
            )
        })?;
        let dir = &config.data.text_model;
        let encoder = text::load_encoder(dir)
            .with_context(|| format!("loading the text encoder from {}", dir.display()))?;
        if encoder.name() != text.encoder {
            bail!(
                "{}: TMR was trained on the token states of {}, and data.text_model {} is {}",
                record.display(),
                text.encoder,
                dir.display(),
                encoder.name()
            );
        }
        let device = Backend::from_env()?.device();
        let tmr = config.tmr.init(text.token_dim, &device);
        let tmr = load_weights(tmr, &model_file(run), "TMR")?.valid();
        Ok(Self {
            config,
            tmr,
            encoder,
            device,
        })
    }
}

/// A trained Motion Retrieval baseline: TMR with the sketch query, the TMR run's text
/// encoder, and the `train-align` run it started from (its control run gives the cases and
/// the MLD row).
pub struct RetrievalRun {
    /// Its recorded configuration.
    pub config: ExperimentConfig,
    /// The text encoder of its TMR run.
    pub encoder: Box<dyn text::TextEncoder>,
    /// The align run and its control run.
    pub align: AlignRun,
    /// The trained baseline (evaluation mode, on the control run's device).
    pub model: model::SketchTmr,
}

impl RetrievalRun {
    /// Whether `run` is a `train-retrieval` run.
    pub fn is_retrieval_run(run: &Path) -> bool {
        run.join(ALIGN_LINK).exists() && run.join(TMR_LINK).exists()
    }

    /// Loads the `train-retrieval` run `run` and the runs it links; `words` are embedded by
    /// the generator (read from `embeddings` where given, as [`AlignRun::load_with`]).
    pub fn load_with(run: &Path, words: &[String], embeddings: Option<&Path>) -> Result<Self> {
        let config = read_config(run, "train-retrieval")?;
        let TmrRun { tmr, encoder, .. } = TmrRun::load(&linked_run(run, TMR_LINK)?)?;
        let align = AlignRun::load_with(&linked_run(run, ALIGN_LINK)?, words, embeddings)?;
        let device = align.control.mld.device.clone();
        let fresh = model::SketchTmr::new(tmr.to_device(&device), align.mapper.clone(), &device);
        let model = load_weights(fresh, &model_file(run), "Motion Retrieval")?.valid();
        Ok(Self {
            config,
            encoder,
            align,
            model,
        })
    }
}

#[cfg(test)]
mod tests {
    use burn::nn::{Linear, LinearConfig};

    use super::*;

    #[test]
    fn weights_of_another_shape_are_refused_naming_the_file_and_the_tensor() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("model.bpk");
        let device = Device::flex();
        let saved: Linear = LinearConfig::new(3, 2).init(&device);
        saved.clone().save_file(&file).unwrap();
        let wider: Linear = LinearConfig::new(3, 4).init(&device);
        let err = format!("{:#}", load_weights(wider, &file, "layer").unwrap_err());
        assert!(err.contains("model.bpk: cannot load the layer: "), "{err}");
        assert!(err.contains("weight"), "{err}");
        let missing = format!(
            "{:#}",
            load_weights(saved, &dir.path().join("none.bpk"), "layer").unwrap_err()
        );
        assert!(
            missing.contains("none.bpk: no layer checkpoint"),
            "{missing}"
        );
    }
}
