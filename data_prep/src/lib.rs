//! Dataset preparation for sketch2anim-rs.
//!
//! - [`prepare`]: HumanML3D joints → features, `new_joints`, Mean/Std, mirrors (the `prepare` binary);
//! - [`synth`]: a procedural mini-HumanML3D in the HumanML3D layout (the `synth` binary);
//! - [`layout`]: folder and file names; [`texts`]: caption mirroring; [`cli`]: shared arguments.

pub mod cli;
pub mod layout;
pub mod prepare;
pub mod synth;
pub mod texts;

pub use prepare::{ClipReport, ClipStatus, PrepareOptions, PrepareSummary, prepare};
pub use synth::{SynthOptions, synth};
