//! Dataset normalisation statistics as `cal_mean_variance.ipynb` computes them.

use crate::features::{FEATURE_DIM, FEATURE_GROUPS, FeatureRow};

/// Per-dimension mean and standard deviation of features, `[263]` each.
#[derive(Debug, Clone, PartialEq)]
pub struct FeatureStats {
    /// Mean over all frames of all clips.
    pub mean: Vec<f32>,
    /// Population standard deviation (ddof 0), then replaced by its mean over each of the
    /// seven [`FEATURE_GROUPS`] (no feature bias: HumanML3D's own script divides by 1).
    pub std: Vec<f32>,
}

/// Streaming accumulator of per-dimension sums, in `f64`.
#[derive(Debug, Clone)]
pub struct StatsAccumulator {
    count: u64,
    sum: Vec<f64>,
    sum_sq: Vec<f64>,
}

impl Default for StatsAccumulator {
    fn default() -> Self {
        Self {
            count: 0,
            sum: vec![0.0; FEATURE_DIM],
            sum_sq: vec![0.0; FEATURE_DIM],
        }
    }
}

impl StatsAccumulator {
    /// Adds every row of one clip.
    pub fn add_clip(&mut self, rows: &[FeatureRow]) {
        for row in rows {
            for (d, &v) in row.iter().enumerate() {
                let v = v as f64;
                self.sum[d] += v;
                self.sum_sq[d] += v * v;
            }
        }
        self.count += rows.len() as u64;
    }

    /// Merges another accumulator (for parallel reduction).
    pub fn merge(mut self, other: Self) -> Self {
        self.count += other.count;
        self.sum
            .iter_mut()
            .zip(&other.sum)
            .for_each(|(a, b)| *a += b);
        self.sum_sq
            .iter_mut()
            .zip(&other.sum_sq)
            .for_each(|(a, b)| *a += b);
        self
    }

    /// Number of rows added.
    pub fn rows(&self) -> u64 {
        self.count
    }

    /// The statistics, or `None` when no row was added.
    pub fn finish(&self) -> Option<FeatureStats> {
        if self.count == 0 {
            return None;
        }
        let n = self.count as f64;
        let mean: Vec<f64> = self.sum.iter().map(|s| s / n).collect();
        let std: Vec<f64> = self
            .sum_sq
            .iter()
            .zip(&mean)
            .map(|(sq, m)| (sq / n - m * m).max(0.0).sqrt())
            .collect();
        let mut grouped = std.clone();
        for group in FEATURE_GROUPS {
            let avg = std[group.clone()].iter().sum::<f64>() / group.len() as f64;
            grouped[group].iter_mut().for_each(|s| *s = avg);
        }
        Some(FeatureStats {
            mean: mean.into_iter().map(|v| v as f32).collect(),
            std: grouped.into_iter().map(|v| v as f32).collect(),
        })
    }
}
