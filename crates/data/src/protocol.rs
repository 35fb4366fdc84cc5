//! The evaluation protocols of the paper (following OmniControl): **Average** evaluates each
//! trajectory joint on its own and averages; **Cross** gives each test sample one of the 63
//! non-empty subsets of the six trajectory joints, drawn from a fixed seed.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::conditions::TRAJECTORY_JOINTS;

/// An evaluation protocol (`--protocol average|cross`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
#[value(rename_all = "snake_case")]
pub enum Protocol {
    /// Every test sample once per trajectory joint, that joint alone.
    Average,
    /// Every test sample once, with a random non-empty joint subset.
    Cross,
}

impl Protocol {
    /// Its name in file names and on the command line (`average`, `cross`).
    pub fn name(self) -> &'static str {
        match self {
            Protocol::Average => "average",
            Protocol::Cross => "cross",
        }
    }
}

/// One evaluation case: a test sample and the trajectory joints it is controlled with.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EvalCase {
    /// Index of the sample (segment) in the test set.
    pub sample: usize,
    /// Controlled joints, ascending.
    pub joints: Vec<usize>,
}

/// The 63 non-empty subsets of `TRAJECTORY_JOINTS`, subset `m − 1` holding joint `i` when bit
/// `i` of `m` is set.
pub fn cross_subsets() -> Vec<Vec<usize>> {
    (1u32..64)
        .map(|m| {
            TRAJECTORY_JOINTS
                .iter()
                .enumerate()
                .filter(|(i, _)| m >> i & 1 == 1)
                .map(|(_, &j)| j)
                .collect()
        })
        .collect()
}

impl Protocol {
    /// The cases of `samples` test samples; Cross draws from `seed`, so the same seed gives the
    /// same cases.
    pub fn cases(self, samples: usize, seed: u64) -> Vec<EvalCase> {
        match self {
            Protocol::Average => (0..samples)
                .flat_map(|sample| {
                    TRAJECTORY_JOINTS.iter().map(move |&j| EvalCase {
                        sample,
                        joints: vec![j],
                    })
                })
                .collect(),
            Protocol::Cross => {
                let subsets = cross_subsets();
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                (0..samples)
                    .map(|sample| EvalCase {
                        sample,
                        joints: subsets[rng.random_range(0..subsets.len())].clone(),
                    })
                    .collect()
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashSet;

    #[test]
    fn the_63_subsets() {
        let s = cross_subsets();
        assert_eq!(s.len(), 63);
        let distinct: HashSet<Vec<usize>> = s.iter().cloned().collect();
        assert_eq!(distinct.len(), 63);
        assert!(
            s.iter()
                .all(|x| !x.is_empty() && x.windows(2).all(|w| w[0] < w[1]))
        );
        assert_eq!(s[0], vec![0]);
        assert_eq!(s[62], TRAJECTORY_JOINTS.to_vec());
        let sizes: Vec<usize> = (1..=6)
            .map(|k| s.iter().filter(|x| x.len() == k).count())
            .collect();
        assert_eq!(sizes, [6, 15, 20, 15, 6, 1]);
    }

    #[test]
    fn protocols_are_fixed_by_the_seed() {
        let avg = Protocol::Average.cases(10, 0);
        assert_eq!(avg.len(), 60);
        assert!(avg.iter().all(|c| c.joints.len() == 1));
        let a = Protocol::Cross.cases(500, 7);
        assert_eq!(a, Protocol::Cross.cases(500, 7));
        assert_ne!(a, Protocol::Cross.cases(500, 8));
        let used: HashSet<&Vec<usize>> = a.iter().map(|c| &c.joints).collect();
        assert!(
            used.len() > 55,
            "500 draws cover most of the 63 subsets ({})",
            used.len()
        );
    }
}
