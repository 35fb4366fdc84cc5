//! Errors of the data crate. Every variant that comes from a file names it.

use std::path::PathBuf;

/// What can go wrong reading a dataset or building its samples.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A motion or statistics file is unusable.
    #[error(transparent)]
    Motion(#[from] motion::MotionError),
    /// A caption line is malformed.
    #[error("{file}:{line}: {message}")]
    Caption {
        /// The caption file.
        file: PathBuf,
        /// Line number, from 1.
        line: usize,
        /// What was wrong and what was expected.
        message: String,
    },
    /// A CSV table is malformed.
    #[error("{file}: {message}")]
    Table {
        /// The CSV file.
        file: PathBuf,
        /// What was wrong, with the row where known.
        message: String,
    },
    /// A value is outside what the dataset or configuration allows.
    #[error("{what}: {message}")]
    Invalid {
        /// The file, field or setting.
        what: String,
        /// What was wrong and what was expected.
        message: String,
    },
}

/// Result alias of the data crate.
pub type Result<T, E = DataError> = std::result::Result<T, E>;

/// Wraps an I/O error with its path.
pub(crate) fn io_error(path: &std::path::Path) -> impl FnOnce(std::io::Error) -> DataError + '_ {
    move |source| DataError::Io {
        path: path.to_path_buf(),
        source,
    }
}
