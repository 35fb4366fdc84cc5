//! The model crate's error type.

use crate::device::UnknownBackend;

/// What can go wrong when configuring or running the networks.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// A config value out of range; the message names the field and what was expected.
    #[error("{0}")]
    Config(String),
    /// Condition guidance asked of a network that reads no conditions.
    #[error("{0} guidance needs the controlled generator and its conditions")]
    GuidanceWithoutConditions(&'static str),
    /// A DDIM step range outside the sampler's timesteps.
    #[error("DDIM steps {start}..{end} are outside the sampler's {len} timesteps")]
    StepRange {
        /// First step index.
        start: usize,
        /// One past the last step index.
        end: usize,
        /// Timesteps of the sampler.
        len: usize,
    },
    /// DDIM inversion asked of the LCM sampler.
    #[error("DDIM inversion needs diffusion.sampler = \"ddim\"; the LCM sampler does not invert")]
    LcmInversion,
    /// Weights that could not be read; the message names the file and the tensors.
    #[error("{0}")]
    Weights(String),
    /// The backend named is not in this build.
    #[error(transparent)]
    Backend(#[from] UnknownBackend),
}

/// `Result` with [`ModelError`].
pub type Result<T> = std::result::Result<T, ModelError>;
