//! Intervals over replications or training seeds, and the verdict they give an ordering.
//!
//! - [`IntervalMethod::Official`]: `1.96 · σ / √n` with σ of ddof 0, the T2M and MotionLCM
//!   formula, for comparing with papers ([`crate::replicated`] is this one);
//! - [`IntervalMethod::StudentT`]: `t₀.₉₇₅,ₙ₋₁ · s / √n` with `s` of ddof 1, the exact 95 %
//!   interval of a mean of `n` normal draws, which at `n = 2` is about 9× the official one;
//! - [`Verdict`]: whether "A is better than B" holds, ties or fails, from their intervals.

use serde::{Deserialize, Serialize};
use statrs::distribution::{ContinuousCDF, StudentsT};

use crate::error::MetricError;

/// How a 95 % interval of a mean over `n` values is formed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
#[value(rename_all = "snake_case")]
pub enum IntervalMethod {
    /// `1.96 · σ / √n`, σ with ddof 0 (the official evaluation code).
    #[default]
    Official,
    /// `t₀.₉₇₅,ₙ₋₁ · s / √n`, `s` with ddof 1 (needs `n ≥ 2`).
    StudentT,
}

impl IntervalMethod {
    /// Whether this is the official form (the default, left out of reports).
    pub fn is_official(&self) -> bool {
        *self == IntervalMethod::Official
    }

    /// How a table header names it.
    pub fn describe(self) -> &'static str {
        match self {
            IntervalMethod::Official => "95 % CI 1.96·σ/√n (σ of ddof 0, the official formula)",
            IntervalMethod::StudentT => "95 % Student-t interval t(0.975, n−1)·s/√n",
        }
    }
}

/// A metric over replications.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Replicated {
    /// Mean over the replications.
    pub mean: f64,
    /// Half-width of the 95 % confidence interval (under [`IntervalMethod::Official`],
    /// `1.96 · std / √R`, std with ddof 0).
    pub ci95: f64,
}

/// The mean and 95 % CI of `values` (one per replication), by the official formula.
pub fn replicated(values: &[f64]) -> Result<Replicated, MetricError> {
    replicated_with(values, IntervalMethod::Official)
}

/// Student's t quantile `t_p` with `df` degrees of freedom (`df ≥ 1`, `0 < p < 1`).
fn student_t_quantile(p: f64, df: usize) -> f64 {
    StudentsT::new(0.0, 1.0, df as f64)
        .expect("df ≥ 1 is a valid Student-t")
        .inverse_cdf(p)
}

/// The mean of `values` and the half-width of its 95 % interval under `method`. No value, or
/// fewer than two under [`IntervalMethod::StudentT`], is an error.
pub fn replicated_with(values: &[f64], method: IntervalMethod) -> Result<Replicated, MetricError> {
    let n = values.len();
    if n == 0 {
        return Err(MetricError::Empty {
            what: "replications",
        });
    }
    if method == IntervalMethod::StudentT && n < 2 {
        return Err(MetricError::TooFew {
            what: "interval over replications",
            wanted: 2,
            available: n,
        });
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    let squares = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>();
    let ci95 = match method {
        IntervalMethod::Official => 1.96 * (squares / n as f64).sqrt() / (n as f64).sqrt(),
        IntervalMethod::StudentT => {
            let s = (squares / (n - 1) as f64).sqrt();
            student_t_quantile(0.975, n - 1) * s / (n as f64).sqrt()
        }
    };
    Ok(Replicated { mean, ci95 })
}

/// What two intervals say of "the first is better (lower) than the second".
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// The intervals are apart, the first lower.
    Holds,
    /// The intervals overlap.
    Tie,
    /// The intervals are apart the wrong way.
    Fails,
}

impl Verdict {
    /// The verdict on `better < worse` (lower is better) from their intervals.
    pub fn of(better: Replicated, worse: Replicated) -> Self {
        if better.mean + better.ci95 < worse.mean - worse.ci95 {
            Verdict::Holds
        } else if worse.mean + worse.ci95 < better.mean - better.ci95 {
            Verdict::Fails
        } else {
            Verdict::Tie
        }
    }

    /// "holds", "tie" or "fails".
    pub fn name(self) -> &'static str {
        match self {
            Verdict::Holds => "holds",
            Verdict::Tie => "tie",
            Verdict::Fails => "fails",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn t_quantiles_are_the_tables() {
        // the textbook t(0.975) for df 1, 2, 4, 9 and 29
        for (df, want) in [
            (1, 12.7062),
            (2, 4.3027),
            (4, 2.7764),
            (9, 2.2622),
            (29, 2.0452),
        ] {
            let t = student_t_quantile(0.975, df);
            assert!((t - want).abs() < 1e-4, "df {df}: {t}");
        }
    }

    #[test]
    fn the_t_interval_widens_small_samples_and_the_official_form_is_kept() {
        let official = replicated_with(&[0.0, 2.0], IntervalMethod::Official).unwrap();
        assert!((official.ci95 - 1.96 / 2f64.sqrt()).abs() < 1e-12);
        // s = √2, t = 12.706: 12.706 · √2 / √2
        let t = replicated_with(&[0.0, 2.0], IntervalMethod::StudentT).unwrap();
        assert!((t.ci95 - 12.7062).abs() < 1e-3, "{t:?}");
        assert!(t.ci95 / official.ci95 > 9.0);
        assert_eq!(official.mean, 1.0);
        assert_eq!(
            replicated_with(&[0.5, 0.5, 0.5], IntervalMethod::StudentT)
                .unwrap()
                .ci95,
            0.0
        );
        assert!(replicated_with(&[1.0], IntervalMethod::StudentT).is_err());
        assert!(replicated_with(&[], IntervalMethod::Official).is_err());
        let same = crate::replicated(&[1.0, 2.0, 4.0]).unwrap();
        assert_eq!(
            same,
            replicated_with(&[1.0, 2.0, 4.0], IntervalMethod::Official).unwrap()
        );
    }

    #[test]
    fn verdicts_need_apart_intervals() {
        let r = |mean, ci95| Replicated { mean, ci95 };
        assert_eq!(
            Verdict::of(r(0.064, 0.009), r(0.081, 0.004)),
            Verdict::Holds
        );
        // the README's A3 pair at n = 2 under the t interval: no longer apart
        assert_eq!(Verdict::of(r(0.064, 0.037), r(0.081, 0.009)), Verdict::Tie);
        assert_eq!(Verdict::of(r(0.2, 0.01), r(0.1, 0.01)), Verdict::Fails);
        assert_eq!(Verdict::Tie.name(), "tie");
    }
}
