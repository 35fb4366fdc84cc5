//! The evaluation's pictures: generated motions beside each other for the same cases, over
//! the 3D trajectory condition ([`trajectory_sheet`]) or, for 2D input, projected under the
//! sketch they came from ([`sketch_sheet`]).

use anyhow::Result;
use burn::prelude::*;
use motion::skeleton::JOINTS;

use crate::shared::columns::CaseTruth;
use crate::shared::poses::poses;

/// Named generated joints `[B, N, 22, 3]`, one per column.
pub type NamedMotions = [(String, Tensor<4>)];

/// The controlled (joint, frame) entries of `case`, in frame order.
fn controlled(case: &CaseTruth) -> Vec<(usize, usize)> {
    case.trajectory_mask
        .iter()
        .enumerate()
        .flat_map(|(f, on)| (0..on.len()).filter(|&k| on[k]).map(move |k| (k, f)))
        .collect()
}

/// One row per case: the trajectory condition (the ground truth on its mask) over each of
/// `motions`, then over the ground truth.
pub fn trajectory_sheet(
    motions: &NamedMotions,
    words: &[String],
    cases: &[CaseTruth],
    path: &std::path::Path,
) -> Result<()> {
    let mut rows = Vec::new();
    for (i, (word, case)) in words.iter().zip(cases).enumerate() {
        let len = case.joints.len();
        let condition: Vec<(usize, usize, [f32; 3])> = controlled(case)
            .into_iter()
            .map(|(k, f)| (k, f, case.joints[f][k]))
            .collect();
        let mut panels = motions
            .iter()
            .map(|(name, m)| Ok((format!("{word}: {name}"), poses(m, i, len)?)))
            .collect::<Result<Vec<_>>>()?;
        panels.push((format!("{word}: ground truth"), case.joints.clone()));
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

/// One row per case: its sketch (the 2D keypose placed at the projected pelvis of its frame
/// and the trajectory strokes, as the 2D conditions drew them through the case's camera) over
/// the projection of each of `motions` through the same camera.
pub fn sketch_sheet(
    motions: &NamedMotions,
    words: &[String],
    cases: &[CaseTruth],
    path: &std::path::Path,
) -> Result<()> {
    let mut rows = Vec::new();
    for (i, (word, case)) in words.iter().zip(cases).enumerate() {
        let len = case.joints.len();
        let view: Vec<[[f32; 2]; JOINTS]> = case.joints.iter().map(|p| case.sketch(p)).collect();
        let kf = case.keypose_frame;
        let mut strokes: Vec<(usize, Vec<[f32; 2]>)> = Vec::new();
        for (j, f) in controlled(case) {
            match strokes.iter_mut().find(|(k, _)| *k == j) {
                Some((_, points)) => points.push(view[f][j]),
                None => strokes.push((j, vec![view[f][j]])),
            }
        }
        let row = motions
            .iter()
            .map(|(name, m)| {
                let motion = poses(m, i, len)?.iter().map(|p| case.sketch(p)).collect();
                Ok(render::Panel2d {
                    title: format!("{word}: {name}"),
                    keypose: view[kf],
                    keypose_at: view[kf][0],
                    trajectories: strokes.clone(),
                    motion,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        rows.push(row);
    }
    render::sheet_2d(&rows, path)
}
