//! The crate's error type.

use std::path::PathBuf;

/// Everything that can go wrong while reading, evaluating or writing an evaluation.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// A file could not be read or written.
    // The OS error is shown in the message, not chained as a source, so a `{:#}` report of the
    // chain does not print it twice.
    #[error("{}: {err}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What the operating system said.
        err: std::io::Error,
    },
    /// A CSV file has a malformed line. Fix that line (the message says which column and why).
    #[error("{}: line {line}: {message}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line number in the file.
        line: usize,
        /// What is wrong with the line.
        message: String,
    },
    /// A frame range is not of the form `a-b` with integers `a <= b`.
    #[error("invalid frame range {0:?}: expected `a-b` with non-negative integers a <= b")]
    FrameRange(String),
    /// The overlap threshold is outside `(0, 1]`.
    #[error("invalid overlap threshold {0}: it must be in (0, 1]")]
    Threshold(f64),
    /// Drawing or encoding a plot failed.
    #[error("plot {}: {message}", path.display())]
    Plot {
        /// The file being drawn.
        path: PathBuf,
        /// What failed.
        message: String,
    },
}

impl EvalError {
    pub(crate) fn io(path: impl Into<PathBuf>, err: std::io::Error) -> Self {
        EvalError::Io {
            path: path.into(),
            err,
        }
    }
}
