//! Control accuracy on plain arrays (f64 accumulation): the keypose MPJPE, root-aligned, in 3D
//! or 2D over keypose frames, and the trajectory Avg.Err over controlled joint-frames with the
//! OmniControl failure rates at 20 and 50 cm (humanml3d spec §5).

use crate::error::{MetricError, Result, same_len};
use crate::retrieval::distance;

/// MPJPE of a set of frames.
#[derive(Debug, Clone, PartialEq)]
pub struct Mpjpe {
    /// Mean over frames of the per-frame value.
    pub mean: f64,
    /// Per frame: the mean over joints of the distance after subtracting joint 0 of each pose.
    pub per_frame: Vec<f64>,
}

/// Root-aligned MPJPE (`calculate_mpjpe`) of `pred` against `gt`, frames `[F][J][C]` with
/// `C` = 3 (metres) or 2 (projected); `F` and `J` must agree and be non-zero.
pub fn mpjpe<const C: usize>(gt: &[Vec<[f32; C]>], pred: &[Vec<[f32; C]>]) -> Result<Mpjpe> {
    same_len("mpjpe frames", gt.len(), pred.len())?;
    if gt.is_empty() {
        return Err(MetricError::Empty {
            what: "mpjpe frames",
        });
    }
    let per_frame = gt
        .iter()
        .zip(pred)
        .map(|(g, p)| {
            same_len("mpjpe joints", g.len(), p.len())?;
            if g.is_empty() {
                return Err(MetricError::Empty {
                    what: "mpjpe joints",
                });
            }
            let rel = |x: &[f32; C], root: &[f32; C]| -> [f32; C] {
                std::array::from_fn(|c| x[c] - root[c])
            };
            let sum: f64 = g
                .iter()
                .zip(p)
                .map(|(a, b)| distance(&rel(a, &g[0]), &rel(b, &p[0])))
                .sum();
            Ok(sum / g.len() as f64)
        })
        .collect::<Result<Vec<f64>>>()?;
    let mean = per_frame.iter().sum::<f64>() / per_frame.len() as f64;
    Ok(Mpjpe { mean, per_frame })
}

/// Trajectory errors of one sequence (OmniControl's `calculate_trajectory_error`, strict).
#[derive(Debug, Clone, PartialEq)]
pub struct TrajectoryErrors {
    /// Avg.Err: the mean distance over controlled joint-frames (metres, or projected units).
    pub avg_err: f64,
    /// 1 when any controlled entry is farther than 20 cm, else 0.
    pub traj_fail_20cm: f64,
    /// 1 when any controlled entry is farther than 50 cm, else 0 ("Traj. err").
    pub traj_fail_50cm: f64,
    /// Share of controlled entries farther than 20 cm.
    pub kps_fail_20cm: f64,
    /// Share of controlled entries farther than 50 cm ("Loc. err").
    pub kps_fail_50cm: f64,
}

/// The errors of `joints` against `hint` (both `[T][J][C]`) on the entries where `mask` is
/// true (`[T][J]`); an empty mask is an error, not a zero.
pub fn trajectory_errors<const C: usize>(
    joints: &[Vec<[f32; C]>],
    hint: &[Vec<[f32; C]>],
    mask: &[Vec<bool>],
) -> Result<TrajectoryErrors> {
    same_len("control frames (joints, hint)", joints.len(), hint.len())?;
    same_len("control frames (joints, mask)", joints.len(), mask.len())?;
    let mut errors = Vec::new();
    for ((j, h), m) in joints.iter().zip(hint).zip(mask) {
        same_len("control joints (joints, hint)", j.len(), h.len())?;
        same_len("control joints (joints, mask)", j.len(), m.len())?;
        errors.extend(
            j.iter()
                .zip(h)
                .zip(m)
                .filter(|(_, on)| **on)
                .map(|((a, b), _)| distance(a, b)),
        );
    }
    if errors.is_empty() {
        return Err(MetricError::Empty {
            what: "control mask",
        });
    }
    let n = errors.len() as f64;
    let share = |thr: f64| errors.iter().filter(|&&e| e > thr).count() as f64 / n;
    let any = |thr: f64| f64::from(u8::from(errors.iter().any(|&e| e > thr)));
    Ok(TrajectoryErrors {
        avg_err: errors.iter().sum::<f64>() / n,
        traj_fail_20cm: any(0.2),
        traj_fail_50cm: any(0.5),
        kps_fail_20cm: share(0.2),
        kps_fail_50cm: share(0.5),
    })
}
