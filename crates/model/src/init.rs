//! Weight initialisation shared by every network of the crate.

use burn::nn::Initializer;

/// Weight initialisation of every matrix in the stacks (the official code re-initialises
/// parameters with more than one dimension this way).
pub(crate) fn xavier() -> Initializer {
    Initializer::XavierUniform { gain: 1.0 }
}
