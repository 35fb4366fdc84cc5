//! Normalisation statistics: the 263-dim feature Mean/Std of a prepared dataset, and the
//! per-joint position statistics that condition inputs (keyposes, trajectories, 2D views) are
//! normalised with.

use std::path::Path;

use motion::io::read_npy_f32;
use motion::quat::Vec3;
use motion::{FEATURE_DIM, FeatureRow, JOINTS, Pose};

use crate::error::{DataError, Result};

/// Standard deviations below this are replaced by 1 (constant channels, e.g. a root-relative
/// pelvis), so normalising never divides by zero.
pub const MIN_STD: f32 = 1e-6;

/// Feature statistics `Mean.npy`/`Std.npy`, each `(263,)`.
#[derive(Debug, Clone, PartialEq)]
pub struct FeatureStats {
    /// Per-channel mean.
    pub mean: Vec<f32>,
    /// Per-channel standard deviation (all > 0).
    pub std: Vec<f32>,
}

fn read_vector(path: &Path, len: usize, expected: &'static str) -> Result<Vec<f32>> {
    let a = read_npy_f32(path)?;
    let n: usize = a.shape.iter().product();
    if n != len || a.shape.len() > 2 {
        return Err(motion::MotionError::Shape {
            path: path.to_path_buf(),
            found: a.shape,
            expected,
        }
        .into());
    }
    if let Some(i) = a.data.iter().position(|v| !v.is_finite()) {
        return Err(DataError::Invalid {
            what: path.display().to_string(),
            message: format!("entry {i} is not finite"),
        });
    }
    Ok(a.data)
}

impl FeatureStats {
    /// Reads `mean` and `std` files of shape `(263,)`; a non-positive std is an error naming
    /// the file and the channel.
    pub fn read(mean: &Path, std: &Path) -> Result<Self> {
        let m = read_vector(mean, FEATURE_DIM, "(263,)")?;
        let s = read_vector(std, FEATURE_DIM, "(263,)")?;
        if let Some(i) = s.iter().position(|&v| v <= 0.0) {
            return Err(DataError::Invalid {
                what: std.display().to_string(),
                message: format!("channel {i} has std {}, expected > 0", s[i]),
            });
        }
        Ok(Self { mean: m, std: s })
    }

    /// `(x − mean) / std`, per channel.
    pub fn normalize(&self, row: &FeatureRow) -> FeatureRow {
        std::array::from_fn(|c| (row[c] - self.mean[c]) / self.std[c])
    }

    /// `x·std + mean`, per channel.
    pub fn denormalize(&self, row: &FeatureRow) -> FeatureRow {
        std::array::from_fn(|c| row[c] * self.std[c] + self.mean[c])
    }
}

/// Per-joint position statistics, 22 × 3 (x, y, z); 2D views use the x and y entries.
#[derive(Debug, Clone, PartialEq)]
pub struct PositionStats {
    /// Mean position of each joint.
    pub mean: Pose,
    /// Standard deviation of each joint coordinate (all ≥ [`MIN_STD`]).
    pub std: Pose,
}

impl PositionStats {
    /// Mean and (population) standard deviation over `poses`, in f64. `None` when empty.
    pub fn compute<'a>(poses: impl IntoIterator<Item = &'a Pose>) -> Option<Self> {
        let mut n = 0f64;
        let mut sum = [[0f64; 3]; JOINTS];
        let mut sq = [[0f64; 3]; JOINTS];
        for p in poses {
            n += 1.0;
            for j in 0..JOINTS {
                for c in 0..3 {
                    let v = p[j][c] as f64;
                    sum[j][c] += v;
                    sq[j][c] += v * v;
                }
            }
        }
        (n > 0.0).then(|| {
            let mean: Pose =
                std::array::from_fn(|j| std::array::from_fn(|c| (sum[j][c] / n) as f32));
            let std: Pose = std::array::from_fn(|j| {
                std::array::from_fn(|c| {
                    let m = sum[j][c] / n;
                    let s = (sq[j][c] / n - m * m).max(0.0).sqrt() as f32;
                    if s < MIN_STD { 1.0 } else { s }
                })
            });
            Self { mean, std }
        })
    }

    /// Reads `(66,)` or `(22, 3)` mean and std files, such as the official `Mean_raw.npy`.
    pub fn read(mean: &Path, std: &Path) -> Result<Self> {
        let to_pose = |v: Vec<f32>| -> Pose {
            std::array::from_fn(|j| std::array::from_fn(|c| v[3 * j + c]))
        };
        let m = to_pose(read_vector(mean, 3 * JOINTS, "(66,) or (22, 3)")?);
        let mut s = to_pose(read_vector(std, 3 * JOINTS, "(66,) or (22, 3)")?);
        s.iter_mut().flatten().for_each(|v| {
            if *v < MIN_STD {
                *v = 1.0
            }
        });
        Ok(Self { mean: m, std: s })
    }

    /// Normalises a 3D position of `joint`.
    pub fn normalize_3d(&self, joint: usize, p: Vec3) -> Vec3 {
        std::array::from_fn(|c| (p[c] - self.mean[joint][c]) / self.std[joint][c])
    }

    /// Normalises a picture-plane position of `joint` with the x and y statistics.
    pub fn normalize_2d(&self, joint: usize, p: [f32; 2]) -> [f32; 2] {
        std::array::from_fn(|c| (p[c] - self.mean[joint][c]) / self.std[joint][c])
    }
}

/// The statistics condition inputs are normalised with: trajectories (positions in the
/// window's canonical frame) and keyposes (root-relative positions).
#[derive(Debug, Clone, PartialEq)]
pub struct ConditionStats {
    /// For `T_3D` and, through x and y, `T_2D`.
    pub trajectory: PositionStats,
    /// For `K_3D` and, through x and y, `K_2D`.
    pub keypose: PositionStats,
}
