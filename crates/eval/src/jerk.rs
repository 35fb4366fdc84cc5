//! Transition smoothness as FlowMDM (Barquero et al., CVPR 2024) measures it, and the
//! Sketch2Anim blending table (Table A4) reports it.
//!
//! Definitions (positions in metres, differences per frame, no time scaling):
//! - the jerk of joint `j` at frame `t` is the third forward difference
//!   `p[t+3] − 3 p[t+2] + 3 p[t+1] − p[t]`, measured by its L1 norm over x, y, z;
//! - the jerk curve of a clip is, per frame `t` in `0..T−3`, the maximum of that norm over
//!   the joints;
//! - over a set of windows of equal length around transitions, the mean curve is the
//!   frame-wise mean of their jerk curves; **PJ** (peak jerk) is its maximum and **AUJ** (area
//!   under the jerk curve) is `Σ_t |mean_t − reference|`, the reference being the mean jerk of
//!   real motion (FlowMDM's HumanML3D value: [`HUMANML3D_JERK`]).

use motion::skeleton::Pose;

use crate::error::{MetricError, Result, same_len};

/// FlowMDM's mean jerk of HumanML3D's ground truth, the reference of AUJ.
pub const HUMANML3D_JERK: f64 = 0.033031363;

/// The jerk curve of `joints` `[T][22][3]`: `T − 3` values (empty below 4 frames).
pub fn jerk_curve(joints: &[Pose]) -> Vec<f64> {
    joints
        .windows(4)
        .map(|w| {
            (0..w[0].len())
                .map(|j| {
                    (0..3)
                        .map(|c| {
                            let p = |k: usize| w[k][j][c] as f64;
                            (p(3) - 3.0 * p(2) + 3.0 * p(1) - p(0)).abs()
                        })
                        .sum::<f64>()
                })
                .fold(0.0, f64::max)
        })
        .collect()
}

/// Peak jerk and area under the jerk curve of a set of transition windows.
#[derive(Debug, Clone, PartialEq)]
pub struct TransitionJerk {
    /// The maximum of the mean jerk curve.
    pub pj: f64,
    /// `Σ_t |mean_t − reference|`.
    pub auj: f64,
    /// The mean jerk curve.
    pub curve: Vec<f64>,
}

/// PJ and AUJ of `windows` (clips of equal length, at least 4 frames, each centred on a
/// transition) against the real-motion `reference` jerk.
pub fn transition_jerk(windows: &[&[Pose]], reference: f64) -> Result<TransitionJerk> {
    let first = windows.first().ok_or(MetricError::Empty {
        what: "jerk windows",
    })?;
    if first.len() < 4 {
        return Err(MetricError::Empty {
            what: "jerk frames (fewer than 4)",
        });
    }
    let mut curve = vec![0.0; first.len() - 3];
    for w in windows {
        same_len("jerk window frames", w.len(), first.len())?;
        for (m, j) in curve.iter_mut().zip(jerk_curve(w)) {
            *m += j / windows.len() as f64;
        }
    }
    Ok(TransitionJerk {
        pj: curve.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        auj: curve.iter().map(|m| (m - reference).abs()).sum(),
        curve,
    })
}
