//! The error type of every fallible operation in this crate.

use std::path::PathBuf;

/// Everything that can go wrong when configuring, rendering, writing or reading a sequence.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A setting is out of its allowed range; the message names the setting, its range and value.
    #[error("invalid setting: {0}")]
    InvalidConfig(String),
    /// A caller buffer has the wrong length.
    #[error("buffer `{what}` has {got} elements, expected {expected}")]
    BufferSize {
        /// Which buffer (`rgb` or `depth_mm`).
        what: &'static str,
        /// The length required by the configured size.
        expected: usize,
        /// The length given.
        got: usize,
    },
    /// The output folder exists and is not empty (pass `force` to replace it).
    #[error("output folder {0} exists and is not empty (use --force to replace it)")]
    OutputExists(PathBuf),
    /// A file-system operation failed.
    #[error("{op} {path}: {source}")]
    Io {
        /// What was being done (`create`, `write`, `read`, `rename`, ...).
        op: &'static str,
        /// The path it was done to.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// A PNG could not be encoded or decoded.
    #[error("PNG {path}: {msg}")]
    Png {
        /// The file.
        path: PathBuf,
        /// What the PNG library or the format check said.
        msg: String,
    },
    /// A sequence file is malformed or inconsistent with the others.
    #[error("malformed sequence file {path}: {msg}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong, with the line number where there is one.
        msg: String,
    },
}

impl SimError {
    pub(crate) fn io(op: &'static str, path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        SimError::Io {
            op,
            path: path.into(),
            source,
        }
    }
}
