//! The crate's error type.

use std::path::PathBuf;

/// What can go wrong opening, writing or generating a route.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file-system operation failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A malformed line in a CSV file.
    #[error("{}:{line}: {msg}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// The 1-based line number.
        line: usize,
        /// What is wrong.
        msg: String,
    },
    /// The dataset is inconsistent (not tied to one line).
    #[error("{}: {msg}", path.display())]
    Invalid {
        /// The file or directory.
        path: PathBuf,
        /// What is wrong.
        msg: String,
    },
    /// A malformed lap spec.
    #[error("lap spec {spec:?}: {msg}")]
    LapSpec {
        /// The spec as given.
        spec: String,
        /// What is wrong.
        msg: String,
    },
    /// An image could not be read or written.
    #[error("{}: {source}", path.display())]
    Image {
        /// The image file.
        path: PathBuf,
        /// The cause.
        source: image::ImageError,
    },
    /// A bad generator configuration.
    #[error("synthetic route config: {0}")]
    Config(String),
}

/// Result with [`Error`].
pub type Result<T> = std::result::Result<T, Error>;

impl From<placed_eval::EvalError> for Error {
    /// A CSV error of the shared reader, as this crate reports it (`FILE:LINE: what`).
    fn from(e: placed_eval::EvalError) -> Error {
        match e {
            placed_eval::EvalError::Parse {
                path,
                line,
                message,
            } => Error::Parse {
                path,
                line,
                msg: message,
            },
            placed_eval::EvalError::Io { path, err } => Error::Io { path, source: err },
            other => Error::Invalid {
                path: PathBuf::new(),
                msg: other.to_string(),
            },
        }
    }
}

pub(crate) fn io(path: &std::path::Path) -> impl FnOnce(std::io::Error) -> Error + '_ {
    move |source| Error::Io {
        path: path.to_path_buf(),
        source,
    }
}
