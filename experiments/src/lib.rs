//! Experiment drivers of sketch2anim-rs: training stages, sampling, evaluation, benchmarks.
//!
//! Shared layers (no stage imports another stage):
//! - [`config`]: the run configuration (`configs/*.toml`), with shared shapes the stacks inherit;
//! - [`artifacts`]: run-directory layout and loading of VAE, MLD and control runs, reports;
//! - [`generation`]: text-to-motion and 3D- or 2D-conditioned generation through the one sampler;
//! - [`motions`]: deterministic batches of motion crops;
//! - [`texts`]: action-word embeddings through the text cache;
//! - [`train`]: the shared training loop (AdamW, schedule, clipping, checkpoints, resume);
//! - [`parallel`]: data-parallel steps over several devices (`--devices`);
//! - [`stage`]: run setup shared by the training stages;
//! - [`recognition`]: the nearest-neighbour action recogniser for generated motions;
//! - [`evaluator`]: the T2M evaluator (ours or the official one) and its embeddings;
//! - [`columns`]: the columns of the paper's tables for a set of motions, and replications;
//! - [`overlays`]: the evaluation's pictures (3D trajectory overlays, 2D sketch sheets);
//! - [`lifting`]: the Lift-and-Control baseline's lifted batches and lifting errors;
//! - [`comparison`]: Table 1, generation from 2D input by the competitors and the full method;
//! - [`arrays`]: validated `.npy` inputs.
//!
//! Stages (one `s2a` command each): [`train_vae`], [`train_mld`], [`train_control`], [`train_align`],
//! [`train_lift`], [`train_evaluator`], [`sample`], [`diagnose`], [`metrics`], [`evaluate`], [`tables`],
//! [`animate`] (storyboards to animation), [`blending`] (Table A4); and [`bench`], the benchmarks behind `s2a bench`.

pub mod animate;
pub mod arrays;
pub mod artifacts;
pub mod bench;
pub mod blending;
pub mod columns;
pub mod comparison;
pub mod config;
pub mod diagnose;
pub mod evaluate;
pub mod evaluator;
pub mod evaluator_checks;
mod faults;
pub mod generation;
pub mod lifting;
pub mod metrics;
pub mod motions;
pub mod overlays;
pub mod parallel;
pub mod recognition;
pub mod retrieval;
pub mod sample;
pub mod select_keyposes;
pub mod stage;
pub mod tables;
pub mod texts;
pub mod token_texts;
pub mod train;
pub mod train_align;
pub mod train_control;
pub mod train_evaluator;
pub mod train_lift;
pub mod train_mld;
pub mod train_retrieval;
pub mod train_tmr;
pub mod train_vae;
