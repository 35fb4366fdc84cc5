//! What `train-evaluator` checks of the evaluator it trained, on the test split
//! (`RUN/test_metrics.json`, `RUN/evaluator_sanity.png`):
//!
//! - real against real: the FID between two draws of test windows (same segments, other
//!   random windows), which should be near 0;
//! - R-precision and matching score of test windows against their own captions and against
//!   "a person [action word]", beside the chance level of groups of 32;
//! - FID against noise: the second draw with uniform noise of standard deviation `σ · Std`
//!   added to every feature, which should rise with σ.
//!
//! Each value is a mean and 95 % CI over the run's `[evaluation] replications` (new draws,
//! shuffles and noise each time).

use std::sync::Arc;

use anyhow::Result;
use data::MotionDataset;
use motion::FeatureRow;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::shared::columns::{Stat, shuffled_matching};
use crate::shared::config::DataSection;
use crate::shared::evaluator::{EMBED_BATCH, Evaluator, person_tokens};
use crate::shared::motions::MotionSampler;

/// Noise levels of the FID curve, in units of each feature's standard deviation.
pub const NOISE: [f64; 7] = [0.0, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0];
/// Windows per test segment in each draw (at most [`MAX_WINDOWS`] in all).
const WINDOWS_PER_SEGMENT: usize = 4;
/// The most windows a draw holds.
const MAX_WINDOWS: usize = 1024;

/// The checks' results.
#[derive(Debug, Clone, Serialize)]
pub struct SanityReport {
    /// Windows per draw.
    pub windows: usize,
    /// Replications behind each mean and CI.
    pub replications: usize,
    /// FID between two draws of real test windows.
    pub real_vs_real_fid: Stat,
    /// R-precision top-1/2/3 against the windows' own captions.
    pub r_precision: [Stat; 3],
    /// Matching score against the own captions.
    pub matching_score: Stat,
    /// R-precision top-1/2/3 against "a person [action word]".
    pub r_precision_simplified: [Stat; 3],
    /// Chance R-precision top-1/2/3 in groups of 32.
    pub chance: [f64; 3],
    /// `(σ, FID)` of the second draw with noise, against the first.
    pub fid_against_noise: Vec<(f64, Stat)>,
    /// Whether the mean FID rises with every step of σ.
    pub monotonic: bool,
}

/// One draw of test windows: features, captions and simplified texts.
struct Draw {
    features: Vec<Vec<FeatureRow>>,
    captions: Vec<Vec<(String, String)>>,
    simplified: Vec<Vec<(String, String)>>,
}

fn draw(test: &Arc<MotionDataset>, data: &DataSection, seed: u64) -> Draw {
    let sampler = MotionSampler::new(test.clone(), data, seed);
    let n = (WINDOWS_PER_SEGMENT * sampler.len()).min(MAX_WINDOWS);
    let mut out = Draw {
        features: Vec::new(),
        captions: Vec::new(),
        simplified: Vec::new(),
    };
    for c in sampler.fixed_crops(n) {
        let seg = &test.segments[c.segment];
        let start = seg.start + c.offset;
        let rows = &test.motions[seg.motion].features[start..start + c.frames];
        let caption = &seg.captions[c.caption];
        out.features.push(rows.to_vec());
        out.captions.push(caption.line.tokens.clone());
        out.simplified.push(person_tokens(&caption.action_word));
    }
    out
}

fn embed(e: &Evaluator, features: &[Vec<FeatureRow>]) -> Result<Vec<Vec<f32>>> {
    let refs: Vec<&[FeatureRow]> = features.iter().map(Vec::as_slice).collect();
    e.embed_motions(&refs, EMBED_BATCH)
}

/// `features` with uniform noise of standard deviation `sigma · std` per channel.
fn noisy(features: &[Vec<FeatureRow>], std: &[f32], sigma: f64, seed: u64) -> Vec<Vec<FeatureRow>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let a = (3.0f64).sqrt() * sigma;
    features
        .iter()
        .map(|m| {
            m.iter()
                .map(|row| {
                    std::array::from_fn(|c| {
                        row[c] + (a * rng.random_range(-1.0..1.0)) as f32 * std[c]
                    })
                })
                .collect()
        })
        .collect()
}

/// The checks of `evaluator` on `test` windows cropped as `data` says, over `replications`
/// seeded from `seed`.
pub fn check(
    evaluator: &Evaluator,
    test: &Arc<MotionDataset>,
    data: &DataSection,
    seed: u64,
    replications: usize,
) -> Result<SanityReport> {
    let (mut fid, mut score) = (Vec::new(), Vec::new());
    let (mut rp, mut rp_simple) = (vec![Vec::new(); 3], vec![Vec::new(); 3]);
    let mut curve = vec![Vec::new(); NOISE.len()];
    let mut windows = 0;
    for r in 0..replications as u64 {
        let (a, b) = (
            draw(test, data, seed ^ (2 * r + 1)),
            draw(test, data, seed ^ (2 * r + 2)),
        );
        windows = a.features.len();
        let (ea, eb) = (
            embed(evaluator, &a.features)?,
            embed(evaluator, &b.features)?,
        );
        fid.push(eval::fid(&ea, &eb)?);
        let own = shuffled_matching(
            &evaluator.embed_texts(&a.captions, EMBED_BATCH)?,
            &ea,
            seed ^ r,
        )?;
        let simple = shuffled_matching(
            &evaluator.embed_texts(&a.simplified, EMBED_BATCH)?,
            &ea,
            seed ^ r,
        )?;
        score.push(own.matching_score);
        for k in 0..3 {
            rp[k].push(own.r_precision[k]);
            rp_simple[k].push(simple.r_precision[k]);
        }
        for (sigma, acc) in NOISE.iter().zip(curve.iter_mut()) {
            let shaken = noisy(&b.features, &test.stats.std, *sigma, seed ^ r ^ 0xA015E);
            acc.push(eval::fid(&ea, &embed(evaluator, &shaken)?)?);
        }
    }
    let three = |v: &[Vec<f64>]| -> Result<[Stat; 3]> {
        Ok([Stat::of(&v[0])?, Stat::of(&v[1])?, Stat::of(&v[2])?])
    };
    let fid_against_noise = NOISE
        .iter()
        .zip(&curve)
        .map(|(s, v)| Ok((*s, Stat::of(v)?)))
        .collect::<Result<Vec<_>>>()?;
    let monotonic = fid_against_noise
        .windows(2)
        .all(|w| w[1].1.mean > w[0].1.mean);
    let g = eval::retrieval::GROUP as f64;
    Ok(SanityReport {
        windows,
        replications,
        real_vs_real_fid: Stat::of(&fid)?,
        r_precision: three(&rp)?,
        matching_score: Stat::of(&score)?,
        r_precision_simplified: three(&rp_simple)?,
        chance: [1.0 / g, 2.0 / g, 3.0 / g],
        fid_against_noise,
        monotonic,
    })
}

/// Draws the FID-against-noise curve into `path`.
pub fn plot(report: &SanityReport, path: &std::path::Path) -> Result<()> {
    let series = [render::Series {
        name: format!(
            "FID of test windows + noise σ·Std vs another draw ({} windows)",
            report.windows
        ),
        points: report
            .fid_against_noise
            .iter()
            .map(|(s, f)| (*s, f.mean))
            .collect(),
    }];
    render::curves(
        &series,
        "T2M evaluator sanity: FID against noise",
        "σ (feature standard deviations)",
        path,
    )
}
