//! What every stage stands on: the run configuration, the artifacts layer (run folders and
//! every load), `.npy` inputs, generation through the one sampler, the table columns, batches of motions,
//! texts and the evaluators that score them. Nothing here imports a stage.

pub mod arrays;
pub mod artifacts;
pub mod blend;
pub mod columns;
pub mod config;
pub mod evaluator;
pub(crate) mod faults;
pub mod generation;
pub mod lifting;
pub mod motions;
pub mod noise;
pub mod poses;
pub mod recognition;
pub mod retrieval;
pub mod texts;
pub mod token_texts;
