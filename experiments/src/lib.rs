//! Experiment drivers of sketch2anim-rs: training stages, sampling, benchmarks.
//!
//! - [`config`]: the run configuration (`configs/*.toml`);
//! - [`motions`]: deterministic batches of motion crops;
//! - [`texts`]: action-word embeddings through the text cache;
//! - [`train`]: the shared training loop (AdamW, schedule, clipping, checkpoints, resume);
//! - [`stage`]: run setup shared by the stages;
//! - [`train_vae`], [`train_mld`], [`train_control`]: the training stages;
//! - [`sample`]: text-to-motion generation and `s2a sample`;
//! - [`evaluate`]: 3D-conditioned generation and its keypose and trajectory errors;
//! - [`tables`]: Markdown tables from evaluation reports;
//! - [`recognition`]: the nearest-neighbour action recogniser for generated motions;
//! - [`bench`], [`bench_mld`], [`bench_control`]: the benchmarks behind `s2a bench`.

pub mod bench;
pub mod bench_control;
pub mod bench_mld;
pub mod config;
pub mod evaluate;
pub mod motions;
pub mod recognition;
pub mod sample;
pub mod stage;
pub mod tables;
pub mod texts;
pub mod train;
pub mod train_control;
pub mod train_mld;
pub mod train_vae;
