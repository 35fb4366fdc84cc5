//! `s2a metrics`: every metric of `crates/eval` on `.npy` files, one JSON object on stdout,
//! so that any implementation can be cross-checked against ours; and `metrics embed`, which
//! writes T2M evaluator embeddings of any method's motions or texts.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use motion::{FEATURE_DIM, FeatureRow, Pose};
use serde_json::{Value, json};

use crate::shared::arrays::{Array, Axis, read_floats, read_lengths, read_mask, read_pairs};
use crate::shared::evaluator::Evaluator;

/// Where index pairs come from.
#[derive(Debug, Clone, clap::Args)]
#[group(required = true, multiple = false)]
pub struct PairSource {
    /// Index pairs `(n, 2)`, int32 or int64.
    #[arg(long)]
    pub pairs: Option<PathBuf>,
    /// Draw this many pairs without replacement (with `--seed`).
    #[arg(long)]
    pub times: Option<usize>,
}

/// `s2a metrics` subcommands.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum Metric {
    /// Fréchet distance of two embedding sets `(N, D)` → `{"fid"}`.
    Fid {
        /// Real embeddings.
        #[arg(long)]
        real: PathBuf,
        /// Generated embeddings.
        #[arg(long)]
        generated: PathBuf,
    },
    /// Mean distance of pairs of rows of `(N, D)` → `{"diversity"}`.
    Diversity {
        /// Embeddings.
        #[arg(long)]
        features: PathBuf,
        #[command(flatten)]
        source: PairSource,
        /// Seed of drawn pairs.
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// Mean distance of pairs of repeats of `(texts, repeats, D)` → `{"multimodality"}`.
    Multimodality {
        /// Activations.
        #[arg(long)]
        activations: PathBuf,
        #[command(flatten)]
        source: PairSource,
        /// Seed of drawn pairs.
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// Matching score and R-precision of paired rows, groups taken in order →
    /// `{"matching_score", "r_precision": [top1, top2, top3]}`.
    Matching {
        /// Text embeddings `(N, D)`.
        #[arg(long)]
        text: PathBuf,
        /// Motion embeddings `(N, D)`.
        #[arg(long)]
        motion: PathBuf,
        /// Rows per group (the remainder is dropped).
        #[arg(long, default_value_t = eval::retrieval::GROUP)]
        group: usize,
    },
    /// Foot-skating ratio of joints `(T, 22, 3)` → `{"skating_ratio"}`.
    Skating {
        /// Global joint positions, metres.
        #[arg(long)]
        joints: PathBuf,
        /// Frames per second.
        #[arg(long, default_value_t = 20.0)]
        fps: f32,
    },
    /// Avg.Err and failure rates of joints against a hint on a mask →
    /// `{"avg_err", "traj_fail_20cm", "traj_fail_50cm", "kps_fail_20cm", "kps_fail_50cm"}`.
    Control {
        /// Joints `(T, 22, 3)`.
        #[arg(long)]
        joints: PathBuf,
        /// Hint `(T, 22, 3)`.
        #[arg(long)]
        hint: PathBuf,
        /// Mask `(T, 22)` or `(T, 22, 1)`, bool or numeric.
        #[arg(long)]
        mask: PathBuf,
    },
    /// Root-aligned MPJPE of `(F, J, C)` frames, C = 2 or 3 → `{"mpjpe", "per_frame"}`.
    Mpjpe {
        /// Ground truth.
        #[arg(long)]
        gt: PathBuf,
        /// Prediction.
        #[arg(long)]
        pred: PathBuf,
    },
    /// Peak jerk and area under the jerk curve of joints `(T, 22, 3)`, frames `from..to` →
    /// `{"auj", "pj"}` (jerk per frame at 20 fps: a clip at `fps` is scaled by (fps/20)³).
    Jerk {
        /// Joints.
        #[arg(long)]
        joints: PathBuf,
        /// Frames per second.
        #[arg(long, default_value_t = 20.0)]
        fps: f64,
        /// First frame.
        #[arg(long)]
        from: Option<usize>,
        /// One past the last frame.
        #[arg(long)]
        to: Option<usize>,
    },
    /// T2M evaluator embeddings `(N, 512)` of motions or captions, in input order.
    Embed(EmbedArgs),
}

/// `s2a metrics embed` arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct EmbedArgs {
    /// A `train-evaluator` run or the official folder.
    #[arg(long)]
    pub evaluator: PathBuf,
    /// GloVe folder (`our_vab_*`), required by the official evaluator.
    #[arg(long)]
    pub glove: Option<PathBuf>,
    /// De-normalised features `(N, T, 263)`.
    #[arg(long, requires = "lengths", conflicts_with = "texts")]
    pub features: Option<PathBuf>,
    /// Valid frames per motion `(N,)`, int32 or int64.
    #[arg(long)]
    pub lengths: Option<PathBuf>,
    /// Captions, one per line, in HumanML3D's token form (`a/DET man/NOUN kick/VERB`).
    #[arg(long, required_unless_present = "features")]
    pub texts: Option<PathBuf>,
    /// Output `.npy`.
    #[arg(long)]
    pub out: PathBuf,
    /// Rows per evaluator batch.
    #[arg(long, default_value_t = crate::shared::evaluator::EMBED_BATCH)]
    pub batch: usize,
}

/// `s2a metrics` arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct MetricsArgs {
    /// The metric.
    #[command(subcommand)]
    pub metric: Metric,
}

/// Rows of an `(N, D)` array of `path`; `like` also fixes N and D to another file's.
fn matrix(path: &Path, like: Option<(&Path, usize, Option<usize>)>) -> Result<Vec<Vec<f32>>> {
    let a = read_floats(path)?;
    match like {
        None => a.expect(path, &[Axis::Any("N"), Axis::Any("D")])?,
        Some((other, d, rows)) => {
            let n = rows.map_or(Axis::Any("N"), Axis::Is);
            a.expect(path, &[n, Axis::Is(d)])
                .with_context(|| format!("rows must match {}", other.display()))?
        }
    }
    Ok(a.data.chunks(a.shape[1]).map(<[f32]>::to_vec).collect())
}

/// Rows of an `(N, D)` array.
type Rows = Vec<Vec<f32>>;

/// Rows of `first`, and of `second` with the same width (and the same count if `paired`).
fn matrices(first: &Path, second: &Path, paired: bool) -> Result<(Rows, Rows)> {
    let a = matrix(first, None)?;
    let rows = paired.then_some(a.len());
    let b = matrix(second, Some((first, a[0].len(), rows)))?;
    Ok((a, b))
}

/// Frames `[T][J][C]` of an `(T, J, C)` array of `path`.
fn frames<const C: usize>(a: &Array<f32>) -> Vec<Vec<[f32; C]>> {
    a.data
        .chunks(a.shape[1] * C)
        .map(|f| f.chunks(C).map(|p| std::array::from_fn(|c| p[c])).collect())
        .collect()
}

/// Joints `(T, 22, 3)` of `path` as poses.
fn poses(path: &Path) -> Result<Vec<Pose>> {
    let a = read_floats(path)?;
    a.expect(path, &[Axis::Any("T"), Axis::Is(22), Axis::Is(3)])?;
    Ok(frames::<3>(&a)
        .into_iter()
        .map(|f| std::array::from_fn(|j| f[j]))
        .collect())
}

/// The pairs of `source` over `n` items.
fn pairs(source: &PairSource, n: usize, seed: u64) -> Result<Vec<(usize, usize)>> {
    match (&source.pairs, source.times) {
        (Some(p), _) => read_pairs(p, n),
        (None, Some(times)) => Ok(eval::draw_pairs(n, times, seed)?),
        (None, None) => bail!("--pairs FILE or --times N expected"),
    }
}

impl MetricsArgs {
    /// Runs `s2a metrics`, printing its JSON object.
    pub fn run(&self) -> Result<()> {
        let value = self.compute()?;
        println!("{}", serde_json::to_string(&value)?);
        Ok(())
    }

    /// The JSON object of the metric.
    pub fn compute(&self) -> Result<Value> {
        Ok(match &self.metric {
            Metric::Fid { real, generated } => {
                let (r, g) = matrices(real, generated, false)?;
                json!({"fid": eval::fid(&r, &g).with_context(|| format!("{} against {}", generated.display(), real.display()))?})
            }
            Metric::Diversity {
                features,
                source,
                seed,
            } => {
                let rows = matrix(features, None)?;
                let p = pairs(source, rows.len(), *seed).with_context(|| {
                    format!("pairs of the {} rows of {}", rows.len(), features.display())
                })?;
                json!({"diversity": eval::diversity(&rows, &p)?})
            }
            Metric::Multimodality {
                activations,
                source,
                seed,
            } => multimodality(activations, source, *seed)?,
            Metric::Matching {
                text,
                motion,
                group,
            } => {
                let (t, m) = matrices(text, motion, true)?;
                let m = eval::matching(&t, &m, *group).with_context(|| {
                    format!(
                        "{} rows of {} in groups of {group}",
                        t.len(),
                        text.display()
                    )
                })?;
                json!({"matching_score": m.matching_score, "r_precision": m.r_precision})
            }
            Metric::Skating { joints, fps } => {
                if !(fps.is_finite() && *fps > 0.0) {
                    bail!("--fps {fps}: a positive frame rate expected");
                }
                json!({"skating_ratio": eval::foot_skating_ratio_at(&poses(joints)?, *fps)})
            }
            Metric::Control { joints, hint, mask } => control(joints, hint, mask)?,
            Metric::Mpjpe { gt, pred } => mpjpe(gt, pred)?,
            Metric::Jerk {
                joints,
                fps,
                from,
                to,
            } => jerk(joints, *fps, *from, *to)?,
            Metric::Embed(args) => {
                let n = args.run()?;
                json!({"embeddings": n, "out": args.out})
            }
        })
    }
}

fn multimodality(path: &Path, source: &PairSource, seed: u64) -> Result<Value> {
    let a = read_floats(path)?;
    a.expect(
        path,
        &[Axis::Any("texts"), Axis::Any("repeats"), Axis::Any("D")],
    )?;
    let (repeats, d) = (a.shape[1], a.shape[2]);
    let sets: Vec<Vec<Vec<f32>>> = a
        .data
        .chunks(repeats * d)
        .map(|t| t.chunks(d).map(<[f32]>::to_vec).collect())
        .collect();
    let p = pairs(source, repeats, seed)
        .with_context(|| format!("pairs of the {repeats} repeats of {}", path.display()))?;
    Ok(json!({"multimodality": eval::multimodality(&sets, &p)?}))
}

fn control(joints: &Path, hint: &Path, mask: &Path) -> Result<Value> {
    let shape = [Axis::Any("T"), Axis::Is(22), Axis::Is(3)];
    let (j, h) = (read_floats(joints)?, read_floats(hint)?);
    j.expect(joints, &shape)?;
    h.expect(hint, &shape)?;
    let t = j.shape[0];
    let m = read_mask(mask)?;
    m.expect_any(
        mask,
        &[
            &[Axis::Is(t), Axis::Is(22)],
            &[Axis::Is(t), Axis::Is(22), Axis::Is(1)],
        ],
    )?;
    if h.shape[0] != t {
        bail!(
            "{}: {} frames, expected the {t} of {}",
            hint.display(),
            h.shape[0],
            joints.display()
        );
    }
    let on: Vec<Vec<bool>> = m.data.chunks(22).map(<[bool]>::to_vec).collect();
    let e =
        eval::trajectory_errors(&frames::<3>(&j), &frames::<3>(&h), &on).with_context(|| {
            format!(
                "{}: a mask with at least one controlled entry expected",
                mask.display()
            )
        })?;
    Ok(json!({
        "avg_err": e.avg_err,
        "traj_fail_20cm": e.traj_fail_20cm,
        "traj_fail_50cm": e.traj_fail_50cm,
        "kps_fail_20cm": e.kps_fail_20cm,
        "kps_fail_50cm": e.kps_fail_50cm,
    }))
}

fn mpjpe(gt: &Path, pred: &Path) -> Result<Value> {
    let (g, p) = (read_floats(gt)?, read_floats(pred)?);
    let shapes: [&[Axis]; 2] = [
        &[Axis::Any("F"), Axis::Any("J"), Axis::Is(3)],
        &[Axis::Any("F"), Axis::Any("J"), Axis::Is(2)],
    ];
    g.expect_any(gt, &shapes)?;
    if p.shape != g.shape {
        bail!(
            "{}: shape {:?}, expected {:?} as {}",
            pred.display(),
            p.shape,
            g.shape,
            gt.display()
        );
    }
    let m = match g.shape[2] {
        3 => eval::mpjpe(&frames::<3>(&g), &frames::<3>(&p))?,
        _ => eval::mpjpe(&frames::<2>(&g), &frames::<2>(&p))?,
    };
    Ok(json!({"mpjpe": m.mean, "per_frame": m.per_frame}))
}

fn jerk(path: &Path, fps: f64, from: Option<usize>, to: Option<usize>) -> Result<Value> {
    if !(fps.is_finite() && fps > 0.0) {
        bail!("--fps {fps}: a positive frame rate expected");
    }
    let joints = poses(path)?;
    let (a, b) = (from.unwrap_or(0), to.unwrap_or(joints.len()));
    if a >= b || b > joints.len() || b - a < 4 {
        bail!(
            "{}: frames {a}..{b} of {}: a range of at least 4 frames expected",
            path.display(),
            joints.len()
        );
    }
    let scale = (fps / eval::skating::FPS as f64).powi(3);
    let j = eval::transition_jerk(&[&joints[a..b]], eval::HUMANML3D_JERK / scale)?;
    Ok(json!({"auj": j.auj * scale, "pj": j.pj * scale}))
}

impl EmbedArgs {
    /// Writes the embeddings; returns how many.
    pub fn run(&self) -> Result<usize> {
        let device = model::Backend::from_env()?.device();
        let evaluator = Evaluator::load(&self.evaluator, self.glove.as_deref(), &device)?;
        let rows = match (&self.features, &self.lengths, &self.texts) {
            (Some(f), Some(l), _) => embed_features(&evaluator, f, l, self.batch)?,
            (_, _, Some(t)) => embed_texts(&evaluator, t, self.batch)?,
            _ => bail!("--features F --lengths L, or --texts FILE, expected"),
        };
        let d = rows.first().map_or(0, Vec::len);
        let flat: Vec<f32> = rows.iter().flatten().copied().collect();
        motion::io::write_npy(&self.out, &[rows.len(), d], &flat)?;
        Ok(rows.len())
    }
}

fn embed_features(
    evaluator: &Evaluator,
    features: &Path,
    lengths: &Path,
    batch: usize,
) -> Result<Vec<Vec<f32>>> {
    let f = read_floats(features)?;
    f.expect(
        features,
        &[Axis::Any("N"), Axis::Any("T"), Axis::Is(FEATURE_DIM)],
    )?;
    let lens = read_lengths(lengths)?;
    let (n, t) = (f.shape[0], f.shape[1]);
    if lens.len() != n {
        bail!(
            "{}: {} lengths for the {n} motions of {}",
            lengths.display(),
            lens.len(),
            features.display()
        );
    }
    if let Some(&bad) = lens.iter().find(|&&l| l > t || l < model::t2m::UNIT_LENGTH) {
        bail!(
            "{}: length {bad}, expected {}..={t}",
            lengths.display(),
            model::t2m::UNIT_LENGTH
        );
    }
    // every frame of each array, as the official evaluator reads them: the movement encoder's
    // receptive field reaches past a motion's length
    let motions: Vec<Vec<FeatureRow>> = f
        .data
        .chunks(t * FEATURE_DIM)
        .map(|m| {
            m.chunks(FEATURE_DIM)
                .map(|r| std::array::from_fn(|c| r[c]))
                .collect()
        })
        .collect();
    let refs: Vec<&[FeatureRow]> = motions.iter().map(Vec::as_slice).collect();
    evaluator.embed_arrays(&refs, &lens, batch)
}

fn embed_texts(evaluator: &Evaluator, path: &Path, batch: usize) -> Result<Vec<Vec<f32>>> {
    let text =
        std::fs::read_to_string(path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let captions = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, line)| {
            line.split_whitespace()
                .map(|t| match t.split_once('/') {
                    Some((w, p)) if !w.is_empty() && !p.is_empty() => {
                        Ok((w.to_string(), p.to_string()))
                    }
                    _ => bail!(
                        "{}:{}: token {t:?}: word/POS expected",
                        path.display(),
                        i + 1
                    ),
                })
                .collect::<Result<Vec<_>>>()
        })
        .collect::<Result<Vec<_>>>()?;
    if captions.is_empty() {
        bail!("{}: no caption", path.display());
    }
    evaluator.embed_texts(&captions, batch)
}
