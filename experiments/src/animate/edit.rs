//! The editing loop (the paper's Fig. 11): a clip of a finished animation is regenerated
//! from its own generated 3D trajectory, moved at a few points, through the 3D path.
//!
//! `s2a animate --edit DIR --clip K --move JOINT:FRAME:DX,DY,DZ ...` reads the storyboard
//! and features `DIR` holds, takes clip `K`'s generated paths (in its canonical frame) of the
//! joints its sketch had strokes for and of every moved joint, adds each move to its joint's
//! path with a Gaussian falloff (σ = [`FALLOFF_FRAMES`] frames, the full offset at the moved
//! frame), and writes them as the frame's `trajectories_3d`, with the clip's generated keypose
//! as its `keypose_3d`. Animating the edited storyboard regenerates clip `K` from these, and
//! every other clip exactly as before (same seeds, deterministic sampling), and re-blends.

use std::path::Path;

use anyhow::{Context, Result, bail};
use data::storyboard::{Span, Storyboard, Trajectory3d, joint_index};
use motion::skeleton::{JOINT_NAMES, JOINTS, Pose};

/// Width of a move's falloff, frames.
pub const FALLOFF_FRAMES: f32 = 8.0;

/// One move: a joint's generated position at a clip frame displaced by `offset` metres.
#[derive(Debug, Clone, PartialEq)]
pub struct Move {
    /// The joint.
    pub joint: usize,
    /// The clip frame.
    pub frame: usize,
    /// The displacement, metres.
    pub offset: [f32; 3],
}

impl std::str::FromStr for Move {
    type Err = String;

    /// `JOINT:FRAME:DX,DY,DZ`, e.g. `pelvis:20:0.3,0,0.5`.
    fn from_str(s: &str) -> Result<Self, String> {
        let expected = "expected JOINT:FRAME:DX,DY,DZ (e.g. pelvis:20:0.3,0,0.5)";
        let parts: Vec<&str> = s.split(':').collect();
        let [joint, frame, offset] = parts.as_slice() else {
            return Err(format!("{s:?}: {expected}"));
        };
        let joint = joint_index(joint).ok_or_else(|| {
            format!(
                "{s:?}: unknown joint {joint:?}; expected one of {}",
                JOINT_NAMES.join(", ")
            )
        })?;
        let frame = frame
            .parse()
            .map_err(|_| format!("{s:?}: frame {frame:?} is not a frame number; {expected}"))?;
        let values: Vec<f32> = offset
            .split(',')
            .map(|v| v.trim().parse::<f32>())
            .collect::<Result<_, _>>()
            .map_err(|_| format!("{s:?}: offset {offset:?}: {expected}"))?;
        match values.as_slice() {
            &[x, y, z] if [x, y, z].iter().all(|v| v.is_finite()) => Ok(Self {
                joint,
                frame,
                offset: [x, y, z],
            }),
            _ => Err(format!(
                "{s:?}: offset {offset:?}: three finite numbers; {expected}"
            )),
        }
    }
}

/// `path` `[N]` of `joint` with every move of that joint added, each with its Gaussian falloff.
pub fn moved_path(path: &[[f32; 3]], joint: usize, moves: &[Move]) -> Vec<[f32; 3]> {
    path.iter()
        .enumerate()
        .map(|(f, p)| {
            let mut q = *p;
            for m in moves.iter().filter(|m| m.joint == joint) {
                let d = (f as f32 - m.frame as f32) / FALLOFF_FRAMES;
                let w = (-0.5 * d * d).exp();
                for (v, d) in q.iter_mut().zip(m.offset) {
                    *v += w * d;
                }
            }
            q
        })
        .collect()
}

/// The storyboard of `dir` (a finished `s2a animate` output) with clip `clip` set up for the
/// 3D path: its generated paths moved by `moves`, its generated keypose; and the clip's
/// joints before the edit, in its canonical frame.
pub fn edited_storyboard(
    dir: &Path,
    clip: usize,
    moves: &[Move],
) -> Result<(Storyboard, Vec<Pose>)> {
    let board_file = dir.join("storyboard.json");
    let mut board = Storyboard::read(&board_file)?;
    let record: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("animation.json"))
            .with_context(|| format!("{}: not an s2a animate output", dir.display()))?,
    )
    .with_context(|| format!("{}: cannot parse", dir.join("animation.json").display()))?;
    let clips = record["clips"].as_array().map(Vec::len).unwrap_or(0);
    if clip >= clips || clip >= board.frames.len() {
        bail!("--clip {clip}: {} has {clips} clips", dir.display());
    }
    let range = &record["clips"][clip]["frames"];
    let (Some(start), Some(end)) = (range[0].as_u64(), range[1].as_u64()) else {
        bail!(
            "{}: clips[{clip}].frames: expected [first, end)",
            dir.join("animation.json").display()
        );
    };
    let features = motion::io::read_features(&dir.join("animation.features.npy"))?;
    let (start, end) = (start as usize, end as usize);
    if end > features.len() || start >= end {
        bail!(
            "{}: clip {clip}'s frames {start}..{end} are outside its {} frames",
            dir.display(),
            features.len()
        );
    }
    let joints: Vec<Pose> = motion::recover_from_ric(&features[start..end]);
    let frame = &mut board.frames[clip];
    if let Some(m) = moves.iter().find(|m| m.frame >= joints.len()) {
        bail!(
            "--move {}:{}: clip {clip} has {} frames",
            JOINT_NAMES[m.joint],
            m.frame,
            joints.len()
        );
    }
    let mut edited: Vec<usize> = frame
        .trajectories
        .iter()
        .filter_map(|t| joint_index(&t.joint))
        .collect();
    edited.extend(moves.iter().map(|m| m.joint));
    edited.sort_unstable();
    edited.dedup();
    frame.trajectories_3d = edited
        .iter()
        .map(|&j| Trajectory3d {
            joint: JOINT_NAMES[j].to_string(),
            points: moved_path(&joints.iter().map(|p| p[j]).collect::<Vec<_>>(), j, moves),
            span: Span::Clip,
        })
        .collect();
    let key = match record["clips"][clip]["keypose_frame"].as_u64() {
        Some(k) if (start..end).contains(&(k as usize)) => k as usize - start,
        _ => 0,
    };
    frame.keypose_at = Some(match key {
        0 => data::storyboard::KeyposeAt::Start,
        _ => data::storyboard::KeyposeAt::End,
    });
    let pose = joints[key];
    frame.keypose_3d = Some(
        (0..JOINTS)
            .map(|j| {
                (
                    JOINT_NAMES[j].to_string(),
                    std::array::from_fn(|c| pose[j][c] - pose[0][c]),
                )
            })
            .collect(),
    );
    Ok((board, joints))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moves_parse_and_fall_off_around_their_frame() {
        let m: Move = "pelvis:10:0.5,0,-0.25".parse().unwrap();
        assert_eq!(
            m,
            Move {
                joint: 0,
                frame: 10,
                offset: [0.5, 0.0, -0.25]
            }
        );
        for bad in [
            "pelvis:10",
            "tail:3:0,0,0",
            "pelvis:x:0,0,0",
            "pelvis:3:0,0",
            "pelvis:3:0,NaN,0",
        ] {
            assert!(bad.parse::<Move>().is_err(), "{bad}");
        }
        let path = vec![[0.0f32; 3]; 30];
        let moved = moved_path(&path, 0, std::slice::from_ref(&m));
        assert_eq!(moved[10], [0.5, 0.0, -0.25]);
        // one σ (8 frames) away: e^(−1/2) of the offset; far away: almost nothing
        assert!(
            (moved[18][0] - 0.5 * (-0.5f32).exp()).abs() < 1e-6,
            "{:?}",
            moved[18]
        );
        assert!(moved[29][0] < 0.05 && moved[0][0] > 0.05);
        assert_eq!(moved_path(&path, 15, &[m]), path, "other joints stay");
    }
}
