//! `prepare`: a HumanML3D-style root with raw `joints/*.npy` → `new_joint_vecs/` (263-dim
//! features), `new_joints/` (their `recover_from_ric`), `Mean.npy`/`Std.npy`, optional mirrored
//! `M` clips, and a per-clip report. Parallel, resumable, atomic; a bad clip is reported and
//! skipped, never fatal.

use std::collections::BTreeSet;
use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use indicatif::{ProgressBar, ProgressStyle};
use motion::io::{
    read_features, read_joints, write_atomic, write_features, write_joints, write_npy,
};
use motion::mirror::mirror_joints;
use motion::stats::{FeatureStats, StatsAccumulator};
use motion::{FEET_THRESHOLD, MotionError, Skeleton, process_file, recover_from_ric};
use rayon::prelude::*;

use data::captions::mirror_caption_line;
use data::keypose::{KEYPOSE_FILE, KeyposeRow, KeyposeTable};
use data::layout::{
    JOINTS_DIR, Layout, MEAN_FILE, MIRROR_PREFIX, NEW_JOINT_VECS_DIR, NEW_JOINTS_DIR, REPORT_FILE,
    SPLIT_FILES, STD_FILE, TEXTS_DIR, npy_ids,
};

/// Settings of one `prepare` run.
#[derive(Debug, Clone)]
pub struct PrepareOptions {
    /// Dataset root (processed in place).
    pub root: PathBuf,
    /// Also write left/right mirrored copies (`M<id>`), their captions and split entries.
    pub mirror: bool,
    /// Foot-contact threshold on squared per-frame displacement (HumanML3D: 0.002 m²).
    pub feet_threshold: f32,
    /// Clips with fewer raw frames are skipped (2 is the least `process_file` accepts).
    pub min_frames: usize,
    /// Reprocess clips whose outputs already exist.
    pub force: bool,
    /// Target skeleton offsets, `(22, 3)` `.npy`; `None` uses the built-in HumanML3D target.
    pub target_offsets: Option<PathBuf>,
    /// Worker threads; `None` uses all cores.
    pub threads: Option<usize>,
    /// Show a progress bar on stderr.
    pub progress: bool,
}

impl PrepareOptions {
    /// HumanML3D's defaults for `root`: no mirroring, threshold 0.002, all cores.
    pub fn new(root: impl Into<PathBuf>) -> Self {
        Self {
            root: root.into(),
            mirror: false,
            feet_threshold: FEET_THRESHOLD,
            min_frames: 2,
            force: false,
            target_offsets: None,
            threads: None,
            progress: true,
        }
    }
}

/// What happened to one clip.
#[derive(Debug, Clone, PartialEq)]
pub enum ClipStatus {
    /// Processed in this run; rows written.
    Processed { frames: usize, rows: usize },
    /// Outputs were already there (resumed run).
    AlreadyDone,
    /// Could not be processed; the reason.
    Skipped(String),
}

/// The outcome of one clip.
#[derive(Debug, Clone, PartialEq)]
pub struct ClipReport {
    /// Output clip id (`M`-prefixed for mirrors).
    pub id: String,
    /// The outcome.
    pub status: ClipStatus,
}

/// Summary of a `prepare` run.
#[derive(Debug, Clone)]
pub struct PrepareSummary {
    /// Every clip, in id order.
    pub clips: Vec<ClipReport>,
    /// Ids named in split files without a `joints/` file.
    pub missing_in_splits: Vec<(String, String)>,
    /// Frames that entered Mean/Std.
    pub stats_rows: u64,
    /// The statistics written to `Mean.npy`/`Std.npy`.
    pub stats: FeatureStats,
}

impl PrepareSummary {
    /// Number of clips processed in this run.
    pub fn processed(&self) -> usize {
        self.clips
            .iter()
            .filter(|c| matches!(c.status, ClipStatus::Processed { .. }))
            .count()
    }

    /// Number of clips found already done.
    pub fn already_done(&self) -> usize {
        self.clips
            .iter()
            .filter(|c| c.status == ClipStatus::AlreadyDone)
            .count()
    }

    /// The skipped clips with their reasons.
    pub fn skipped(&self) -> Vec<(&str, &str)> {
        self.clips
            .iter()
            .filter_map(|c| match &c.status {
                ClipStatus::Skipped(r) => Some((c.id.as_str(), r.as_str())),
                _ => None,
            })
            .collect()
    }
}

/// One unit of work: an output clip made from a source file, possibly mirrored.
#[derive(Debug, Clone)]
struct Job {
    source: String,
    id: String,
    mirrored: bool,
}

/// Runs `prepare` on `opts.root`. Fails only on problems with the root itself (no `joints/`
/// folder, no clips, unwritable outputs, no clip usable for statistics); per-clip problems are
/// reported in the summary and in `prepare_report.csv`.
pub fn prepare(opts: &PrepareOptions) -> Result<PrepareSummary> {
    let layout = Layout::new(&opts.root);
    let joints_dir = layout.dir(JOINTS_DIR);
    if !joints_dir.is_dir() {
        bail!(
            "{}: missing folder; prepare expects raw joint positions as {JOINTS_DIR}/<id>.npy, shape (T, 22, 3)",
            joints_dir.display()
        );
    }
    let sources =
        npy_ids(&joints_dir).with_context(|| format!("{}: cannot list", joints_dir.display()))?;
    if sources.is_empty() {
        bail!("{}: no .npy clips found", joints_dir.display());
    }
    let target = match &opts.target_offsets {
        Some(path) => load_offsets(path)?,
        None => Skeleton::default(),
    };
    for dir in [NEW_JOINTS_DIR, NEW_JOINT_VECS_DIR] {
        let d = layout.dir(dir);
        std::fs::create_dir_all(&d).with_context(|| format!("{}: cannot create", d.display()))?;
    }

    let jobs = plan_jobs(&sources, opts.mirror);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.threads.unwrap_or(0))
        .build()?;
    let bar = progress_bar(jobs.len() as u64, opts.progress);
    let clips: Vec<ClipReport> = pool.install(|| {
        jobs.par_iter()
            .map(|job| {
                let status = run_job(&layout, job, &target, opts);
                bar.inc(1);
                ClipReport {
                    id: job.id.clone(),
                    status,
                }
            })
            .collect()
    });
    bar.finish_and_clear();

    if opts.mirror {
        mirror_texts(&layout, &jobs, &clips)?;
        mirror_keyposes(&layout, &jobs, &clips)?;
    }
    let missing_in_splits = update_splits(&layout, &jobs, &clips, &sources, opts.mirror)?;

    let usable: Vec<&str> = clips
        .iter()
        .filter(|c| !matches!(c.status, ClipStatus::Skipped(_)))
        .map(|c| c.id.as_str())
        .collect();
    let accumulator = pool.install(|| {
        usable
            .par_iter()
            .filter_map(|id| read_features(&layout.file(NEW_JOINT_VECS_DIR, id, "npy")).ok())
            .filter(|rows| rows.iter().all(|r| r.iter().all(|v| v.is_finite())))
            .fold(StatsAccumulator::default, |mut acc, rows| {
                acc.add_clip(&rows);
                acc
            })
            .reduce(StatsAccumulator::default, StatsAccumulator::merge)
    });
    let Some(stats) = accumulator.finish() else {
        write_report(&layout, &clips)?;
        bail!(
            "{}: no clip could be processed, so Mean/Std cannot be computed",
            opts.root.display()
        );
    };
    write_npy(&layout.path(MEAN_FILE), &[stats.mean.len()], &stats.mean)?;
    write_npy(&layout.path(STD_FILE), &[stats.std.len()], &stats.std)?;
    write_report(&layout, &clips)?;
    Ok(PrepareSummary {
        clips,
        missing_in_splits,
        stats_rows: accumulator.rows(),
        stats,
    })
}

/// Reads target offsets `(22, 3)`.
fn load_offsets(path: &std::path::Path) -> Result<Skeleton> {
    let array = motion::io::read_npy_f32(path)?;
    if array.shape != [motion::JOINTS, 3] {
        bail!(
            "{}: shape {:?}, expected target offsets of shape (22, 3)",
            path.display(),
            array.shape
        );
    }
    Ok(Skeleton::new(std::array::from_fn(|j| {
        [
            array.data[3 * j],
            array.data[3 * j + 1],
            array.data[3 * j + 2],
        ]
    })))
}

/// Originals, plus a mirrored `M<id>` for each original that has no `M` file of its own.
fn plan_jobs(sources: &[String], mirror: bool) -> Vec<Job> {
    let present: BTreeSet<&str> = sources.iter().map(String::as_str).collect();
    let mut jobs: Vec<Job> = sources
        .iter()
        .map(|s| Job {
            source: s.clone(),
            id: s.clone(),
            mirrored: false,
        })
        .collect();
    if mirror {
        for s in sources.iter().filter(|s| !s.starts_with(MIRROR_PREFIX)) {
            let id = format!("{MIRROR_PREFIX}{s}");
            if !present.contains(id.as_str()) {
                jobs.push(Job {
                    source: s.clone(),
                    id,
                    mirrored: true,
                });
            }
        }
    }
    jobs.sort_by(|a, b| a.id.cmp(&b.id));
    jobs
}

fn progress_bar(len: u64, visible: bool) -> ProgressBar {
    if !visible {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(len);
    bar.set_style(
        ProgressStyle::with_template("prepare {bar:40} {pos}/{len} clips  {per_sec}  ETA {eta}")
            .expect("valid template"),
    );
    bar
}

/// Processes one clip; every failure becomes a reason string.
fn run_job(layout: &Layout, job: &Job, target: &Skeleton, opts: &PrepareOptions) -> ClipStatus {
    let vec_path = layout.file(NEW_JOINT_VECS_DIR, &job.id, "npy");
    let joints_path = layout.file(NEW_JOINTS_DIR, &job.id, "npy");
    if !opts.force && vec_path.is_file() && joints_path.is_file() {
        return ClipStatus::AlreadyDone;
    }
    let source = layout.file(JOINTS_DIR, &job.source, "npy");
    let result = (|| -> std::result::Result<ClipStatus, String> {
        let raw = read_joints(&source).map_err(|e| e.to_string())?;
        if raw.is_empty() {
            return Err(format!("{}: empty clip (0 frames)", source.display()));
        }
        if raw.len() < opts.min_frames {
            return Err(format!(
                "{}: too short: {} frames, need at least {}",
                source.display(),
                raw.len(),
                opts.min_frames
            ));
        }
        let raw = if job.mirrored {
            mirror_joints(&raw)
        } else {
            raw
        };
        let rows = process_file(&raw, target, opts.feet_threshold).map_err(|e| match e {
            MotionError::NonFinite { what, frame } if what.starts_with("input") => {
                format!(
                    "{}: NaN or infinite value at frame {frame}",
                    source.display()
                )
            }
            other => format!("{}: {other}", source.display()),
        })?;
        let joints = recover_from_ric(&rows);
        write_features(&vec_path, &rows).map_err(|e| e.to_string())?;
        write_joints(&joints_path, &joints).map_err(|e| e.to_string())?;
        Ok(ClipStatus::Processed {
            frames: raw.len(),
            rows: rows.len(),
        })
    })();
    result.unwrap_or_else(ClipStatus::Skipped)
}

/// Writes `texts/M<id>.txt` for every mirrored clip whose original has captions and whose
/// mirror has none yet.
fn mirror_texts(layout: &Layout, jobs: &[Job], clips: &[ClipReport]) -> Result<()> {
    for (job, clip) in jobs.iter().zip(clips) {
        if !job.mirrored || matches!(clip.status, ClipStatus::Skipped(_)) {
            continue;
        }
        let src = layout.file(TEXTS_DIR, &job.source, "txt");
        let dst = layout.file(TEXTS_DIR, &job.id, "txt");
        if !src.is_file() || dst.is_file() {
            continue;
        }
        let text = std::fs::read_to_string(&src)
            .with_context(|| format!("{}: cannot read", src.display()))?;
        let mirrored: String = text
            .lines()
            .map(|l| mirror_caption_line(l) + "\n")
            .collect();
        write_atomic(&dst, mirrored.as_bytes())?;
    }
    Ok(())
}

/// Adds the keypose-table rows of every mirrored clip (same frames: mirroring keeps timing)
/// when the root has a `keyposes.csv` and the mirror has no rows yet.
fn mirror_keyposes(layout: &Layout, jobs: &[Job], clips: &[ClipReport]) -> Result<()> {
    let path = layout.path(KEYPOSE_FILE);
    if !path.is_file() {
        return Ok(());
    }
    let mut rows = KeyposeTable::read_rows(&path)?;
    let present: std::collections::HashSet<String> = rows.iter().map(|r| r.id.clone()).collect();
    let mut added = Vec::new();
    for (job, clip) in jobs.iter().zip(clips) {
        if !job.mirrored
            || matches!(clip.status, ClipStatus::Skipped(_))
            || present.contains(&job.id)
        {
            continue;
        }
        added.extend(
            rows.iter()
                .filter(|r| r.id == job.source)
                .map(|r| KeyposeRow {
                    id: job.id.clone(),
                    ..r.clone()
                }),
        );
    }
    if !added.is_empty() {
        rows.extend(added);
        KeyposeTable::write(&path, &rows)?;
    }
    Ok(())
}

/// Adds produced mirror ids after their originals' entries in each split file, and lists the
/// split ids that have no `joints/` file.
fn update_splits(
    layout: &Layout,
    jobs: &[Job],
    clips: &[ClipReport],
    sources: &[String],
    mirror: bool,
) -> Result<Vec<(String, String)>> {
    let have: BTreeSet<&str> = sources.iter().map(String::as_str).collect();
    let mirrored: BTreeSet<&str> = jobs
        .iter()
        .zip(clips)
        .filter(|(j, c)| j.mirrored && !matches!(c.status, ClipStatus::Skipped(_)))
        .map(|(j, _)| j.source.as_str())
        .collect();
    let mut missing = Vec::new();
    for name in SPLIT_FILES {
        let path = layout.path(name);
        if !path.is_file() {
            continue;
        }
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("{}: cannot read", path.display()))?;
        let ids: Vec<&str> = text
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty())
            .collect();
        let listed: BTreeSet<&str> = ids.iter().copied().collect();
        missing.extend(
            ids.iter()
                .filter(|id| !have.contains(*id))
                .map(|id| (name.to_string(), id.to_string())),
        );
        if !mirror {
            continue;
        }
        let additions: Vec<String> = ids
            .iter()
            .filter(|id| mirrored.contains(*id))
            .map(|id| format!("{MIRROR_PREFIX}{id}"))
            .filter(|m| !listed.contains(m.as_str()))
            .collect();
        if additions.is_empty() {
            continue;
        }
        let mut out = text.clone();
        if !out.is_empty() && !out.ends_with('\n') {
            out.push('\n');
        }
        additions.iter().for_each(|m| {
            out.push_str(m);
            out.push('\n');
        });
        write_atomic(&path, out.as_bytes())?;
    }
    Ok(missing)
}

/// Writes `prepare_report.csv`: `id,status,frames,rows,reason`.
fn write_report(layout: &Layout, clips: &[ClipReport]) -> Result<()> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(["id", "status", "frames", "rows", "reason"])?;
    for clip in clips {
        let (status, frames, rows, reason) = match &clip.status {
            ClipStatus::Processed { frames, rows } => (
                "processed",
                frames.to_string(),
                rows.to_string(),
                String::new(),
            ),
            ClipStatus::AlreadyDone => {
                ("already_done", String::new(), String::new(), String::new())
            }
            ClipStatus::Skipped(r) => ("skipped", String::new(), String::new(), r.clone()),
        };
        w.write_record([clip.id.as_str(), status, &frames, &rows, &reason])?;
    }
    let bytes = w.into_inner().map_err(|e| anyhow::anyhow!("report: {e}"))?;
    write_atomic(&layout.path(REPORT_FILE), &bytes)?;
    Ok(())
}
