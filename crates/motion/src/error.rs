//! Errors of the motion crate. Every variant that comes from a file names it.

use std::path::PathBuf;

/// What can go wrong reading, writing or processing motion data.
#[derive(Debug, thiserror::Error)]
pub enum MotionError {
    /// The file could not be opened, read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The file is not a readable `.npy` array (bad magic, header or truncated data).
    #[error("{path}: not a valid .npy file: {message}")]
    Npy {
        /// The file.
        path: PathBuf,
        /// What was wrong.
        message: String,
    },
    /// The array's element type is not the one expected.
    #[error("{path}: dtype {found}, expected {expected}")]
    Dtype {
        /// The file.
        path: PathBuf,
        /// The dtype in the header (NumPy notation, e.g. `<i8`).
        found: String,
        /// What the reader accepts.
        expected: &'static str,
    },
    /// The array's shape is not the one expected.
    #[error("{path}: shape {found:?}, expected {expected}")]
    Shape {
        /// The file.
        path: PathBuf,
        /// The shape in the header.
        found: Vec<usize>,
        /// The accepted shape, e.g. `(T, 22, 3)`.
        expected: &'static str,
    },
    /// The clip has too few frames for the operation.
    #[error("clip has {frames} frames, at least {min} are needed")]
    TooShort {
        /// Frames present.
        frames: usize,
        /// Frames needed.
        min: usize,
    },
    /// Input or output contains NaN or infinity.
    #[error("{what} is not finite at frame {frame}")]
    NonFinite {
        /// Which quantity.
        what: &'static str,
        /// First offending frame.
        frame: usize,
    },
}

/// Result alias of the motion crate.
pub type Result<T, E = MotionError> = std::result::Result<T, E>;
