//! Training: the shared trainer and what it is made of, then one module per training stage.
//!
//! The trainer: [`trainer`] (the loop), [`objective`] (what a stage trains, its loss and the
//! shard of a batch), [`parallel`] (data-parallel shards), [`rng`] (seeded draws),
//! [`schedule`] (learning rate), [`clip`] (gradient clipping), [`checkpoint`], [`run_dir`],
//! [`run_lock`], [`table`] (metrics CSVs) and [`stage`] (run setup shared by the stages).
//!
//! The stages, one `s2a` command each: [`vae`], [`mld`], [`control`], [`align`], [`lift`],
//! [`evaluator`] (with [`evaluator_checks`]), [`tmr`] and [`retrieval`].

pub mod checkpoint;
pub mod clip;
pub mod objective;
pub mod parallel;
pub mod rng;
pub mod run_dir;
pub mod run_lock;
pub mod schedule;
pub mod stage;
pub mod table;
pub mod trainer;

pub mod align;
pub mod control;
pub mod evaluator;
pub mod evaluator_checks;
pub mod lift;
pub mod mld;
pub mod retrieval;
pub mod tmr;
pub mod vae;
