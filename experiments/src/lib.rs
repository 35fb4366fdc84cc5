//! Experiment drivers of sketch2anim-rs. For now: the benchmarks behind `s2a bench`.

pub mod bench;
