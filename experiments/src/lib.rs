//! Experiment drivers of sketch2anim-rs: the stages behind the `s2a` commands, grouped by what
//! they are. Arrows point one way: a stage imports [`shared`], the trainer and the libraries,
//! never another stage.
//!
//! - [`shared`]: config, artifacts (run layout and every load), generation through the one
//!   sampler, columns, motions, texts, the evaluators, blending;
//! - [`train`]: the trainer (objective, shards, schedule, checkpoints, run lock) and one module
//!   per training stage;
//! - [`evaluate`]: `evaluate`, `diagnose`, `sample`, `metrics`, `select-keyposes`;
//! - [`tables`]: the paper's rows and Tables 1, 2, A1–A4;
//! - [`official`]: the official release's weights as runs (`import-official`) and one network
//!   of any run on arrays (`forward`);
//! - [`animate`]: storyboards to animation (sketch → conditions, clips, blend, export, edit);
//! - [`bench`]: the benchmarks behind `s2a bench`.

pub mod animate;
pub mod bench;
pub mod evaluate;
pub mod official;
pub mod shared;
pub mod tables;
pub mod train;
