//! Text–motion matching on embeddings (the T2M protocol, humanml3d spec §4): the matching
//! score (MM-Dist) and R-precision top-1/2/3 over consecutive groups, Diversity and
//! MultiModality from explicit index pairs (drawn by [`draw_pairs`]), and the mean with its
//! 95 % CI over replications.
//! Distances are computed directly (`|t − m|`), so identical vectors give 0, never NaN.

use rand::SeedableRng;
use rand::seq::index;
use rand_chacha::ChaCha8Rng;

use crate::error::{MetricError, Result, same_len};

/// `|a − b|` with f64 accumulation (also the control metrics' point distance).
pub(crate) fn distance(a: &[f32], b: &[f32]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (*x as f64 - *y as f64).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// Rows per group of the T2M protocol's matching score and R-precision.
pub const GROUP: usize = 32;

/// Matching score and R-precision of a set of pairs.
#[derive(Debug, Clone, PartialEq)]
pub struct Matching {
    /// Mean distance between each text and its own motion (MM-Dist).
    pub matching_score: f64,
    /// Share of pairs whose motion ranks within the `k` nearest of its text's group, k = 1, 2, 3.
    pub r_precision: [f64; 3],
    /// Pairs scored: the whole groups (the remainder is dropped, as the protocol does).
    pub pairs: usize,
}

/// [`Matching`] of `text[i]` with `motion[i]` (rows of equal width), in consecutive groups of
/// `group` in the given order; the MotionLCM variant shuffles the rows once before calling.
/// Ties rank in index order, as a stable argsort does.
pub fn matching(text: &[Vec<f32>], motion: &[Vec<f32>], group: usize) -> Result<Matching> {
    same_len("matching rows (text, motion)", text.len(), motion.len())?;
    let groups = text.len() / group.max(1);
    if group == 0 || groups == 0 {
        return Err(MetricError::Empty {
            what: "matching groups",
        });
    }
    let (mut score, mut hits) = (0.0f64, [0usize; 3]);
    for g in 0..groups {
        let rows = g * group..(g + 1) * group;
        for i in rows.clone() {
            let d: Vec<f64> = rows
                .clone()
                .map(|j| distance(&text[i], &motion[j]))
                .collect();
            let own = d[i - rows.start];
            score += own;
            // rank of its own motion: the entries strictly closer, and equal ones before it
            let rank = d
                .iter()
                .enumerate()
                .filter(|&(j, &x)| x < own || (x == own && j < i - rows.start))
                .count();
            for (k, h) in hits.iter_mut().enumerate() {
                *h += usize::from(rank <= k);
            }
        }
    }
    let pairs = groups * group;
    Ok(Matching {
        matching_score: score / pairs as f64,
        r_precision: hits.map(|h| h as f64 / pairs as f64),
        pairs,
    })
}

/// The mean distance over index pairs `(i, j)` of rows of `features`.
fn mean_pair_distance(
    what: &'static str,
    rows: &[&[f32]],
    pairs: &[(usize, usize)],
) -> Result<f64> {
    if pairs.is_empty() {
        return Err(MetricError::Empty { what });
    }
    let mut sum = 0.0;
    for &(i, j) in pairs {
        for index in [i, j] {
            if index >= rows.len() {
                return Err(MetricError::Index {
                    what,
                    index,
                    len: rows.len(),
                });
            }
        }
        sum += distance(rows[i], rows[j]);
    }
    Ok(sum / pairs.len() as f64)
}

/// The index pairs of [`diversity`] and [`multimodality`]: `times` pairs `(idx1[i], idx2[i])`
/// where `idx1` and `idx2` `[times]` are each `times` distinct indices of `0..n` in random
/// order, drawn independently (the protocol's `np.random.choice(n, times, replace=False)`
/// twice), from a `ChaCha8Rng` seeded with `seed`: the same seed gives the same pairs.
/// A pair may repeat an index (`idx1[i] == idx2[i]`), as in the protocol.
/// Diversity draws 300 pairs of the `N` embeddings (T2M also asserts `N > 300`), MultiModality
/// 10 pairs of the 30 repeats.
/// Asking for more than `n` is [`MetricError::TooFew`].
pub fn draw_pairs(n: usize, times: usize, seed: u64) -> Result<Vec<(usize, usize)>> {
    if times > n {
        return Err(MetricError::TooFew {
            what: "index pairs",
            wanted: times,
            available: n,
        });
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let first = index::sample(&mut rng, n, times);
    let second = index::sample(&mut rng, n, times);
    Ok(first.into_iter().zip(second).collect())
}

/// Diversity: the mean `|a_i − a_j|` over `pairs` of rows of `features` (the protocol draws
/// 300 pairs without replacement).
pub fn diversity(features: &[Vec<f32>], pairs: &[(usize, usize)]) -> Result<f64> {
    let rows: Vec<&[f32]> = features.iter().map(Vec::as_slice).collect();
    mean_pair_distance("diversity pairs", &rows, pairs)
}

/// MultiModality: for activations `[texts][repeats][D]` (generations of each text), the mean
/// `|a[t][f] − a[t][s]|` over every text and every pair `(f, s)` of repeat indices, the same
/// pairs for every text (the protocol: 100 texts, 30 repeats, 10 pairs).
pub fn multimodality(activations: &[Vec<Vec<f32>>], pairs: &[(usize, usize)]) -> Result<f64> {
    if activations.is_empty() {
        return Err(MetricError::Empty {
            what: "multimodality texts",
        });
    }
    let mut sum = 0.0;
    for repeats in activations {
        let rows: Vec<&[f32]> = repeats.iter().map(Vec::as_slice).collect();
        sum += mean_pair_distance("multimodality pairs", &rows, pairs)?;
    }
    Ok(sum / activations.len() as f64)
}
