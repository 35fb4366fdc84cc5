//! The one timer of the benchmarks and the measurement they print.

use std::time::Instant;

use serde::Serialize;

/// One measurement: a JSON line `{"name", "value", "unit"}`.
#[derive(Debug, Clone, Serialize)]
pub struct Measurement {
    /// Benchmark name.
    pub name: String,
    /// The measured value.
    pub value: f64,
    /// Unit of `value`.
    pub unit: &'static str,
}

/// Wall time of one call, seconds: the median and the fastest of many.
#[derive(Debug, Clone, Copy)]
pub struct Timing {
    /// Median.
    pub median: f64,
    /// Fastest.
    pub min: f64,
}

/// Times `f` after one warm-up call: at least `min_runs` calls, and more until about
/// `budget_s` seconds have passed.
pub fn time_per_call(min_runs: usize, budget_s: f64, mut f: impl FnMut()) -> Timing {
    f();
    let mut samples = Vec::new();
    let start = Instant::now();
    while samples.len() < min_runs.max(1) || start.elapsed().as_secs_f64() < budget_s {
        let t = Instant::now();
        f();
        samples.push(t.elapsed().as_secs_f64());
    }
    samples.sort_by(f64::total_cmp);
    Timing {
        median: samples[samples.len() / 2],
        min: samples[0],
    }
}
