//! Why a metric cannot be computed.

/// A metric's inputs are unusable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MetricError {
    /// Nothing to average: an empty mask or set (`what` names it).
    #[error("{what}: nothing to score (empty)")]
    Empty {
        /// The input that is empty.
        what: &'static str,
    },
    /// Two inputs that must pair up do not.
    #[error("{what}: {left} against {right} entries")]
    Mismatch {
        /// The inputs.
        what: &'static str,
        /// Entries of the first.
        left: usize,
        /// Entries of the second.
        right: usize,
    },
    /// An index points outside its set.
    #[error("{what}: index {index} outside 0..{len}")]
    Index {
        /// The index set.
        what: &'static str,
        /// The index.
        index: usize,
        /// The set's size.
        len: usize,
    },
    /// More distinct draws asked of a set than it holds (sampling without replacement).
    #[error("{what}: {wanted} distinct draws asked of only {available} entries")]
    TooFew {
        /// The draw.
        what: &'static str,
        /// Draws asked for.
        wanted: usize,
        /// Entries to draw from.
        available: usize,
    },
}

/// `Result` with [`MetricError`].
pub type Result<T> = std::result::Result<T, MetricError>;

/// [`MetricError::Mismatch`] unless `left == right`.
pub(crate) fn same_len(what: &'static str, left: usize, right: usize) -> Result<()> {
    if left == right {
        Ok(())
    } else {
        Err(MetricError::Mismatch { what, left, right })
    }
}
