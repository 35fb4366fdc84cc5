//! The animation's files, written into a temporary folder beside the output and renamed
//! into place only when all are written: `animation.features.npy` (T, 263),
//! `animation.joints.npy` (T, 22, 3), `animation.bvh`, `animation.gif`, `animation_sheet.png`,
//! `animation.json`, the storyboard it came from, and for an edit `edit.png` (the clip before
//! and after).
//!
//! The joints are those of the BVH: the generated motion (`recover_from_ric` of the
//! features) fitted onto its own rest skeleton (`motion::bvh`), so that every export shows
//! the same motion; `animation.json` records how far the fit moved the joints.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use burn::prelude::*;
use data::storyboard::Storyboard;
use motion::bvh::BvhMotion;
use motion::skeleton::{JOINTS, Pose};
use motion::{FEATURE_DIM, FPS};
use render::{FilmstripRow, GifFrame};
use serde::Serialize;

use super::{AnimateArgs, Assembled, Clip, Timing};
use crate::shared::artifacts::AlignRun;
use crate::shared::poses::poses;

/// Everything the export reads.
pub struct Export<'a> {
    /// The command's arguments.
    pub args: &'a AnimateArgs,
    /// The storyboard.
    pub board: &'a Storyboard,
    /// The runs.
    pub run: &'a AlignRun,
    /// Where the align run was loaded from (what the record names).
    pub align: &'a Path,
    /// The clips.
    pub clips: &'a [Clip],
    /// The joined animation.
    pub assembled: &'a Assembled,
    /// Warnings given.
    pub warnings: Vec<String>,
    /// The editing loop: the edited clip and its joints before the edit, in its canonical
    /// frame.
    pub before: Option<super::EditedClip>,
}

/// Peak jerk around a junction, three ways: the maximum over its frames of the largest
/// joint's third difference (L1 over x, y, z; metres per frame³, `eval::jerk`).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct JunctionJerk {
    /// Clips concatenated.
    pub cut: f64,
    /// Linear transition.
    pub linear: f64,
    /// Inversion-based blending.
    pub blended: f64,
}

/// One clip in `animation.json`.
#[derive(Debug, Clone, Serialize)]
pub struct ClipRecord {
    /// Storyboard frame.
    pub index: usize,
    /// Its action.
    pub action: String,
    /// Its frames in the animation, `[first, end)`.
    pub frames: [usize; 2],
    /// The keypose's frame in the animation.
    pub keypose_frame: usize,
    /// Noise seed.
    pub seed: u64,
    /// `"2d"` (sketch through the mapper) or `"3d"` (the editing loop's overrides).
    pub source: String,
    /// Camera: pitch and yaw in degrees, scale.
    pub camera: [f32; 3],
}

/// One junction in `animation.json`.
#[derive(Debug, Clone, Serialize)]
pub struct JunctionRecord {
    /// The transition's frames, `[first, end)`.
    pub frames: [usize; 2],
    /// The combined text.
    pub text: String,
    /// `G_m` of the inverted latent decoded, and after guided denoising (m²).
    pub g_m: [f64; 2],
    /// Mean distance of the blended window's joints from the clips outside the transition, m.
    pub outside_change_m: f64,
    /// Peak jerk around the transition (its frames ± 5).
    pub peak_jerk: JunctionJerk,
    /// Mean joint distance between the blended and the linear transition, m.
    pub from_linear_m: f64,
}

/// `animation.json`.
#[derive(Debug, Clone, Serialize)]
pub struct AnimationRecord {
    /// The storyboard file.
    pub storyboard_file: PathBuf,
    /// The editing loop's clip, where this output is an edit.
    pub edited_clip: Option<usize>,
    /// The align run.
    pub align_run: PathBuf,
    /// Frames per second.
    pub fps: f32,
    /// Frames.
    pub frames: usize,
    /// The clips.
    pub clips: Vec<ClipRecord>,
    /// The junctions.
    pub junctions: Vec<JunctionRecord>,
    /// Transition frames `l`.
    pub transition: usize,
    /// `τ₃`.
    pub blend_strength: f64,
    /// Whether generation followed the 2D trajectories by inference guidance.
    pub inference_guidance: bool,
    /// Mean and maximum distance the BVH fit moved a joint, m.
    pub bvh_fit_m: [f64; 2],
    /// Seconds per clip and per junction.
    pub timing: Timing,
    /// Warnings.
    pub warnings: Vec<String>,
    /// The storyboard.
    pub storyboard: Storyboard,
    /// Where it was written.
    #[serde(skip)]
    pub out: PathBuf,
}

impl AnimationRecord {
    /// One line for the terminal.
    pub fn summary(&self) -> String {
        let list = |v: &[f64]| {
            v.iter()
                .map(|s| format!("{s:.2}"))
                .collect::<Vec<_>>()
                .join(" / ")
        };
        let jerk = |f: fn(&JunctionJerk) -> f64| {
            list(
                &self
                    .junctions
                    .iter()
                    .map(|j| f(&j.peak_jerk))
                    .collect::<Vec<_>>(),
            )
        };
        format!(
            "animate: {} clips, {} frames ({:.1} s) → {}\n  seconds per clip {} ; per junction {}\n  peak jerk at the junctions (m/frame³): cut {} ; linear {} ; blended {}",
            self.clips.len(),
            self.frames,
            self.frames as f32 / self.fps,
            self.out.display(),
            list(&self.timing.clips_s),
            list(&self.timing.junctions_s),
            jerk(|j| j.cut),
            jerk(|j| j.linear),
            jerk(|j| j.blended),
        )
    }
}

/// Rows of a `[T, C]` tensor.
fn rows(t: &Tensor<2>) -> Result<Vec<f32>> {
    t.clone()
        .into_data()
        .try_to_vec::<f32>()
        .map_err(|e| anyhow::anyhow!("reading the animation: {e:?}"))
}

/// Global joints of normalised features `[T, 263]`.
pub fn joints_of(run: &AlignRun, features: &Tensor<2>) -> Result<Vec<Pose>> {
    let t = features.dims()[0];
    poses(
        &run.control
            .mld
            .norm
            .joints(features.clone().unsqueeze::<3>()),
        0,
        t,
    )
}

/// Peak of the jerk curve of `joints[range]` (0 where too short).
fn peak_jerk(joints: &[Pose], range: std::ops::Range<usize>) -> f64 {
    let lo = range.start.saturating_sub(5);
    let hi = (range.end + 5).min(joints.len());
    eval::jerk::jerk_curve(&joints[lo..hi])
        .into_iter()
        .fold(0.0, f64::max)
}

/// Per-joint distances between two poses, m.
fn distance(a: &Pose, b: &Pose) -> [f64; JOINTS] {
    std::array::from_fn(|j| f64::from(motion::quat::norm(motion::quat::sub(a[j], b[j]))))
}

/// Mean per-joint distance of two motions of equal length, m.
fn mean_distance(a: &[Pose], b: &[Pose]) -> f64 {
    let d: Vec<f64> = a.iter().zip(b).flat_map(|(p, q)| distance(p, q)).collect();
    d.iter().sum::<f64>() / d.len().max(1) as f64
}

/// Writes every file of `e` and returns its record.
pub fn write(e: &Export) -> Result<AnimationRecord> {
    let out = &e.args.out;
    let parent = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent)
        .with_context(|| format!("{}: cannot create", parent.display()))?;
    let name = out
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let partial = parent.join(format!(".{name}.partial-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&partial);
    std::fs::create_dir_all(&partial)
        .with_context(|| format!("{}: cannot create", partial.display()))?;
    let written = write_files(e, &partial);
    let record = match written {
        Ok(r) => r,
        Err(err) => {
            let _ = std::fs::remove_dir_all(&partial);
            return Err(err);
        }
    };
    let old = parent.join(format!(".{name}.old-{}", std::process::id()));
    if out.exists() {
        std::fs::rename(out, &old).with_context(|| format!("{}: cannot replace", out.display()))?;
    }
    std::fs::rename(&partial, out).with_context(|| format!("{}: cannot write", out.display()))?;
    let _ = std::fs::remove_dir_all(&old);
    Ok(AnimationRecord {
        out: out.clone(),
        ..record
    })
}

fn write_files(e: &Export, dir: &Path) -> Result<AnimationRecord> {
    let a = e.assembled;
    let run = e.run;
    let t = a.blended.dims()[0];
    let norm = &run.control.mld.norm;
    let features = norm
        .denormalize(a.blended.clone().unsqueeze::<3>())
        .squeeze_dim::<2>(0);
    motion::io::write_npy(
        &dir.join("animation.features.npy"),
        &[t, FEATURE_DIM],
        &rows(&features)?,
    )?;
    let generated = joints_of(run, &a.blended)?;
    let fit = BvhMotion::fit(&generated).context("fitting the animation onto its skeleton")?;
    let joints = fit.joints();
    let flat: Vec<f32> = joints.iter().flatten().flatten().copied().collect();
    motion::io::write_npy(&dir.join("animation.joints.npy"), &[t, JOINTS, 3], &flat)?;
    motion::io::write_atomic(&dir.join("animation.bvh"), fit.text(FPS).as_bytes())?;
    let moved = joints
        .iter()
        .zip(&generated)
        .flat_map(|(a, b)| distance(a, b));
    let bvh_fit_m = [
        mean_distance(&joints, &generated),
        moved.fold(0.0, f64::max),
    ];
    let ends: Vec<usize> = a.starts.iter().skip(1).copied().chain([t]).collect();
    write_gif(e, dir, &ends, (&generated, &joints))?;
    let sheet: Vec<FilmstripRow> = e
        .clips
        .iter()
        .enumerate()
        .map(|(k, c)| FilmstripRow {
            label: format!("{k}: {}", c.conditions.item.action_word),
            joints: joints[a.starts[k]..ends[k]].to_vec(),
        })
        .collect();
    render::filmstrip(&sheet, 8, &dir.join("animation_sheet.png"))?;
    if let Some((k, before)) = &e.before {
        write_edit_picture(e, dir, *k, before, &ends)?;
    }
    let (cut, linear) = (joints_of(run, &a.cut)?, joints_of(run, &a.linear)?);
    let junctions = a
        .junctions
        .iter()
        .map(|j| JunctionRecord {
            frames: [j.frames.start, j.frames.end],
            text: j.text.clone(),
            g_m: j.blended.objective,
            outside_change_m: j.blended.outside_change_m,
            peak_jerk: JunctionJerk {
                cut: peak_jerk(&cut, j.frames.clone()),
                linear: peak_jerk(&linear, j.frames.clone()),
                blended: peak_jerk(&generated, j.frames.clone()),
            },
            from_linear_m: mean_distance(&generated[j.frames.clone()], &linear[j.frames.clone()]),
        })
        .collect();
    let clips = e
        .clips
        .iter()
        .enumerate()
        .map(|(k, c)| {
            let cam = c.conditions.camera;
            ClipRecord {
                index: k,
                action: c.conditions.item.action_word.clone(),
                frames: [a.starts[k], ends[k]],
                keypose_frame: a.starts[k] + c.conditions.item.conditions.keypose_frame,
                seed: c.seed,
                source: match c.conditions.source {
                    model::ConditionSource::TwoD => "2d".into(),
                    model::ConditionSource::ThreeD => "3d".into(),
                },
                camera: [cam.pitch.to_degrees(), cam.yaw.to_degrees(), cam.scale],
            }
        })
        .collect();
    let record = AnimationRecord {
        storyboard_file: e.args.source(),
        edited_clip: e.before.as_ref().map(|(k, _)| *k),
        align_run: e.align.to_path_buf(),
        fps: FPS,
        frames: t,
        clips,
        junctions,
        transition: e.args.transition,
        blend_strength: e.args.blend_strength,
        inference_guidance: !e.args.no_inference_guidance,
        bvh_fit_m,
        timing: Timing::of(e.clips, &a.junctions),
        warnings: e.warnings.clone(),
        storyboard: e.board.clone(),
        out: dir.to_path_buf(),
    };
    let json = serde_json::to_string_pretty(&record)?;
    motion::io::write_atomic(&dir.join("animation.json"), json.as_bytes())?;
    let board = serde_json::to_string_pretty(e.board)?;
    motion::io::write_atomic(&dir.join("storyboard.json"), board.as_bytes())?;
    Ok(record)
}

/// `edit.png`: clip `k` before and after the edit, in its canonical frame, with the edited
/// 3D trajectories drawn over both.
fn write_edit_picture(
    e: &Export,
    dir: &Path,
    k: usize,
    before: &[Pose],
    ends: &[usize],
) -> Result<()> {
    let a = e.assembled;
    let after = joints_of(
        e.run,
        &a.blended.clone().slice(s![a.starts[k]..ends[k], ..]),
    )?;
    let frame = &e.board.frames[k];
    let condition: Vec<(usize, usize, [f32; 3])> = frame
        .trajectories_3d
        .iter()
        .filter_map(|t| {
            Some((
                data::storyboard::joint_index(&t.joint)?,
                t.span.range(frame.frames)?.0,
                &t.points,
            ))
        })
        .flat_map(|(j, first, points)| {
            points
                .iter()
                .enumerate()
                .map(move |(i, &p)| (j, first + i, p))
        })
        .collect();
    let panel = |title: String, motion: Vec<Pose>| render::OverlayPanel {
        title,
        motion,
        condition: condition.clone(),
    };
    let row = vec![
        panel(format!("clip {k} before"), before.to_vec()),
        panel(format!("clip {k} edited"), after),
    ];
    render::trajectory_overlay(&[row], 6, &dir.join("edit.png"))
}

/// The GIF's longer side, pixels.
const GIF_SIDE: f32 = 480.0;

/// `poses` (global) turned about `y` and shifted in `x`, `z` so that `reference` (global)
/// lands on `canonical` (the same pose in a clip's canonical frame): its pelvis on the
/// pelvis, its hip-and-shoulder axis along the axis.
fn into_frame(poses: &[Pose], reference: &Pose, canonical: &Pose) -> Vec<Pose> {
    let heading = |p: &Pose| {
        let across = [
            p[1][0] - p[2][0] + p[16][0] - p[17][0],
            p[1][2] - p[2][2] + p[16][2] - p[17][2],
        ];
        across[1].atan2(across[0])
    };
    let (s, c) = (heading(canonical) - heading(reference)).sin_cos();
    let turn = |p: [f32; 3]| [c * p[0] - s * p[2], p[1], s * p[0] + c * p[2]];
    let r = turn(reference[0]);
    let shift = [canonical[0][0] - r[0], canonical[0][2] - r[2]];
    poses
        .iter()
        .map(|pose| {
            pose.map(|p| {
                let q = turn(p);
                [q[0] + shift[0], q[1], q[2] + shift[1]]
            })
        })
        .collect()
}

/// The animated GIF: each frame on the canvas of its clip's storyboard frame, the figure
/// (the exported joints) in that clip's canonical frame seen through its camera.
/// `(generated, fitted)`: the animation's global joints before and after the BVH fit.
fn write_gif(
    e: &Export,
    dir: &Path,
    ends: &[usize],
    (generated, fitted): (&[Pose], &[Pose]),
) -> Result<()> {
    let a = e.assembled;
    let first = &e.board.frames[0].canvas;
    let fit = GIF_SIDE / first.width.max(first.height);
    let size = (
        (first.width * fit).round() as u32,
        (first.height * fit).round() as u32,
    );
    let mut sketches = Vec::new();
    let mut figures = Vec::new();
    let labels: Vec<String> = e
        .clips
        .iter()
        .enumerate()
        .map(|(k, c)| {
            format!(
                "{}/{}: {}",
                k + 1,
                e.clips.len(),
                c.conditions.item.action_word
            )
        })
        .collect();
    for (k, clip) in e.clips.iter().enumerate() {
        let canvas = &e.board.frames[k].canvas;
        let s = (size.0 as f32 / canvas.width).min(size.1 as f32 / canvas.height);
        let c = &clip.conditions;
        let scale = |p: [f32; 2]| [p[0] * s, p[1] * s];
        let mut sketch = c.sketch.clone();
        sketch.keypose = sketch.keypose.map(|p| p.map(scale));
        sketch.strokes = sketch
            .strokes
            .iter()
            .map(|st| st.iter().map(|&p| scale(p)).collect())
            .collect();
        let slice = a.blended.clone().slice(s![a.starts[k]..ends[k], ..]);
        let canonical = joints_of(e.run, &slice)?;
        let span = a.starts[k]..ends[k];
        let moved = into_frame(&fitted[span.clone()], &generated[span.start], &canonical[0]);
        let rotation = c.camera.rotation();
        for pose in moved {
            figures.push((
                k,
                pose.map(|p| scale(c.map.to_canvas(c.camera.project_with(&rotation, p)))),
            ));
        }
        sketches.push(sketch);
    }
    let frames: Vec<GifFrame> = figures
        .iter()
        .map(|(k, pose)| GifFrame {
            pose: *pose,
            sketch: &sketches[*k],
            label: &labels[*k],
        })
        .collect();
    render::animated_gif(&frames, size, FPS, &dir.join("animation.gif"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pose_moved_into_its_clip_frame_lands_on_its_canonical_copy() {
        let canonical: Pose = std::array::from_fn(|j| {
            [
                0.1 * (j % 5) as f32 - 0.2,
                0.05 * j as f32,
                0.03 * (j % 3) as f32,
            ]
        });
        // the same pose turned by 70° about y and moved to (2, ·, −1)
        let (s, c) = 70f32.to_radians().sin_cos();
        let global: Pose =
            canonical.map(|p| [c * p[0] + s * p[2] + 2.0, p[1], -s * p[0] + c * p[2] - 1.0]);
        let back = into_frame(&[global], &global, &canonical);
        for j in 0..JOINTS {
            for k in 0..3 {
                assert!(
                    (back[0][j][k] - canonical[j][k]).abs() < 1e-5,
                    "joint {j}: {:?} vs {:?}",
                    back[0][j],
                    canonical[j]
                );
            }
        }
    }
}
