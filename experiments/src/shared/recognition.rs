//! A nearest-neighbour action recogniser for generated motions: each motion is described by
//! its root-relative joint positions and its root path from frame 0, resampled to a fixed
//! number of frames, and takes the action word of the closest reference motion.

use std::collections::BTreeMap;

use motion::skeleton::{JOINTS, Pose};
use serde::Serialize;

/// Frames every motion is resampled to.
pub const DESCRIPTOR_FRAMES: usize = 40;

/// A motion with its (true or intended) action word.
#[derive(Debug, Clone)]
pub struct Labelled {
    /// Action word.
    pub word: String,
    /// Joints, `[T][22][3]`.
    pub joints: Vec<Pose>,
}

/// Descriptor: per resampled frame, the 21 non-root joints relative to the root and the root
/// relative to frame 0's root.
pub fn descriptor(joints: &[Pose]) -> Vec<f32> {
    let t = joints.len().max(1);
    let origin = joints.first().map_or([0.0; 3], |p| p[0]);
    let mut out = Vec::with_capacity(DESCRIPTOR_FRAMES * JOINTS * 3);
    for i in 0..DESCRIPTOR_FRAMES {
        let x = i as f32 * (t - 1) as f32 / (DESCRIPTOR_FRAMES - 1) as f32;
        let (a, frac) = (x.floor() as usize, x - x.floor());
        let b = (a + 1).min(t - 1);
        let lerp = |j: usize, c: usize| joints[a][j][c] * (1.0 - frac) + joints[b][j][c] * frac;
        for (c, o) in origin.iter().enumerate() {
            out.push(lerp(0, c) - o);
        }
        for j in 1..JOINTS {
            for c in 0..3 {
                out.push(lerp(j, c) - lerp(0, c));
            }
        }
    }
    out
}

/// Recognition scores.
#[derive(Debug, Clone, Serialize)]
pub struct RecognitionReport {
    /// Motions classified.
    pub samples: usize,
    /// Distinct action words among the references.
    pub classes: usize,
    /// Fraction classified as their intended word.
    pub accuracy: f64,
    /// Accuracy of a uniform random guess (1 / classes).
    pub chance: f64,
    /// `word → (correct, total)`.
    pub per_word: BTreeMap<String, (usize, usize)>,
    /// `word → (recognised word → count)`: where each word's motions went.
    pub confusions: BTreeMap<String, BTreeMap<String, usize>>,
}

/// Classifies each of `queries` by its nearest neighbour in `references`.
pub fn recognise(queries: &[Labelled], references: &[Labelled]) -> RecognitionReport {
    recognise_excluding(queries, references, |_, _| false)
}

/// [`recognise`], where query `q` may not take reference `r` when `excluded(q, r)` (a real
/// window scored against the other clips, not against itself).
pub fn recognise_excluding(
    queries: &[Labelled],
    references: &[Labelled],
    excluded: impl Fn(usize, usize) -> bool,
) -> RecognitionReport {
    let refs: Vec<(String, Vec<f32>)> = references
        .iter()
        .map(|r| (r.word.clone(), descriptor(&r.joints)))
        .collect();
    let classes = refs
        .iter()
        .map(|r| r.0.as_str())
        .collect::<std::collections::BTreeSet<_>>()
        .len();
    let mut per_word: BTreeMap<String, (usize, usize)> = BTreeMap::new();
    let mut confusions: BTreeMap<String, BTreeMap<String, usize>> = BTreeMap::new();
    let mut correct = 0;
    for (qi, q) in queries.iter().enumerate() {
        let d = descriptor(&q.joints);
        let best = refs
            .iter()
            .enumerate()
            .filter(|(ri, _)| !excluded(qi, *ri))
            .map(|(_, (w, r))| {
                let dist: f32 = r.iter().zip(&d).map(|(a, b)| (a - b) * (a - b)).sum();
                (dist, w)
            })
            .min_by(|a, b| a.0.total_cmp(&b.0));
        let hit = best.is_some_and(|(_, w)| *w == q.word);
        if let Some((_, w)) = best {
            *confusions
                .entry(q.word.clone())
                .or_default()
                .entry(w.clone())
                .or_default() += 1;
        }
        let e = per_word.entry(q.word.clone()).or_default();
        e.1 += 1;
        if hit {
            e.0 += 1;
            correct += 1;
        }
    }
    RecognitionReport {
        samples: queries.len(),
        classes,
        accuracy: correct as f64 / queries.len().max(1) as f64,
        chance: 1.0 / classes.max(1) as f64,
        per_word,
        confusions,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn clip(dx: f32, frames: usize) -> Vec<Pose> {
        (0..frames)
            .map(|f| std::array::from_fn(|j| [dx * f as f32 + j as f32 * 0.01, 0.9, 0.0]))
            .collect()
    }

    /// A `word` motion travelling `dx` per frame.
    fn labelled(word: &str, dx: f32, frames: usize) -> Labelled {
        Labelled {
            word: word.into(),
            joints: clip(dx, frames),
        }
    }

    #[test]
    fn nearest_neighbour_takes_the_closest_label() {
        let refs = vec![labelled("walk", 0.05, 40), labelled("stand", 0.0, 60)];
        let queries = vec![
            labelled("walk", 0.045, 40),
            labelled("stand", 0.004, 40),
            labelled("stand", 0.06, 40),
        ];
        let r = recognise(&queries, &refs);
        assert_eq!(r.classes, 2);
        assert!((r.accuracy - 2.0 / 3.0).abs() < 1e-9, "{r:?}");
        assert_eq!(r.per_word["stand"], (1, 2));
        // the fast "stand" went to "walk"
        assert_eq!(r.confusions["stand"]["walk"], 1);
        assert_eq!(r.confusions["stand"]["stand"], 1);
        assert_eq!(
            descriptor(&clip(0.0, 7)).len(),
            DESCRIPTOR_FRAMES * JOINTS * 3
        );
    }

    #[test]
    fn an_excluded_reference_is_never_the_answer() {
        let refs = vec![labelled("walk", 0.05, 40), labelled("stand", 0.0, 40)];
        // itself, then the other one once it may not match itself
        assert_eq!(recognise(&refs, &refs).accuracy, 1.0);
        let r = recognise_excluding(&refs, &refs, |q, r| q == r);
        assert_eq!(r.accuracy, 0.0);
        assert_eq!(r.confusions["walk"]["stand"], 1);
    }
}
