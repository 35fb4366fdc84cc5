//! Dataset preparation for sketch2anim-rs.
//!
//! - [`prepare`]: HumanML3D joints → features, `new_joints`, Mean/Std, mirrors (the `prepare` binary);
//! - [`synth`]: a procedural mini-HumanML3D in the HumanML3D layout (the `synth` binary);
//! - [`inspect`]: a loaded split's manifest, skips and condition picture (the `dataset` command);
//! - [`embed`]: text embeddings and a dataset's embedding cache (the `embed` command);
//! - [`cli`]: shared arguments. Folder names and caption handling live in the `data` crate.

pub mod cli;
pub mod embed;
pub mod inspect;
pub mod prepare;
pub mod synth;

pub use prepare::{ClipReport, ClipStatus, PrepareOptions, PrepareSummary, prepare};
pub use synth::{SynthOptions, synth};
