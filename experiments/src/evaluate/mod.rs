//! Scoring and looking at trained runs: [`evaluation`] (`s2a evaluate`, every column of the
//! paper's tables), [`diagnose`], [`sample`], [`metrics`] (on `.npy` files, read by `shared::arrays`),
//! [`select_keyposes`], and what they share: [`collect`] (motions gathered for scoring) and
//! [`overlays`] (the evaluation's pictures).

pub mod collect;
pub mod diagnose;
pub mod evaluation;
pub mod metrics;
pub mod overlays;
pub mod sample;
pub mod select_keyposes;
