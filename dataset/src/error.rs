//! The one error type of the crate.

use std::io;
use std::path::{Path, PathBuf};

/// Why a sequence, a file of it or an encoder's input could not be used.
///
/// Every variant that comes from the disk names the file (or folder) at fault, and the 1-based line
/// where one line of a text file is at fault; the Display is a full sentence that says what is wrong
/// and what would fix it. Paths are shown as given (joined to the sequence folder).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DatasetError {
    /// A file or folder could not be opened, read or listed.
    #[error("could not {action} {}: {source}; check that it exists and is readable", path.display())]
    Io {
        /// What was being done (`read`, `list`, ...).
        action: &'static str,
        /// The file or folder.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: io::Error,
    },
    /// One line of a text file is at fault.
    #[error("{}:{line}: {msg}", path.display())]
    Line {
        /// The text file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong with the line and how to fix it.
        msg: String,
    },
    /// A file is at fault as a whole: an image that does not decode or has the wrong size or bit
    /// depth, a list with no entries, a missing file of a numbered series.
    #[error("{}: {msg}", path.display())]
    File {
        /// The file.
        path: PathBuf,
        /// What is wrong with it and how to fix it.
        msg: String,
    },
    /// A folder holds none of the known layouts.
    #[error(
        "{}: no known sequence layout here (looked for recording.txt for a recording, settings.txt + \
         depth_scale.txt + groundtruth.txt for dsn-sim, rgb.txt + depth.txt for TUM RGB-D, \
         frame-000000.pose.txt for 7-Scenes); point at a sequence folder or name the layout in the options",
        dir.display()
    )]
    UnknownLayout {
        /// The folder.
        dir: PathBuf,
    },
    /// A folder neither is a sequence nor has sequences as immediate subfolders.
    #[error(
        "{}: neither this folder nor any of its immediate subfolders is a sequence (see the crate's \
         README for the layouts read); point at a sequence folder or at a folder of them",
        dir.display()
    )]
    NoSequence {
        /// The folder.
        dir: PathBuf,
    },
    /// A frame index beyond the sequence.
    #[error(
        "{}: there is no frame {index}; the sequence has {count} frames, numbered from 0",
        dir.display()
    )]
    NoSuchFrame {
        /// The sequence folder.
        dir: PathBuf,
        /// The index asked for.
        index: usize,
        /// Number of frames.
        count: usize,
    },
    /// A TUM sequence needs intrinsics that neither the folder, the options nor its name provide.
    #[error(
        "{}: no intrinsics for this sequence: add an intrinsics.txt (`width height fx fy cx cy`, pixels) \
         to the folder or pass them in the options (the published TUM RGB-D values are used only for \
         folders named after freiburg1, freiburg2 or freiburg3)",
        dir.display()
    )]
    NeedIntrinsics {
        /// The sequence folder.
        dir: PathBuf,
    },
    /// An option is out of its range.
    #[error("invalid option: {msg}")]
    InvalidOption {
        /// Which option, its range and its value.
        msg: String,
    },
    /// An encoder was given a buffer or setting that does not fit (no file is involved).
    #[error("cannot encode {what} in memory: {msg}")]
    Encode {
        /// What was being encoded (`rgb PNG`, `depth PNG`).
        what: &'static str,
        /// What is wrong and how to fix it.
        msg: String,
    },
}

impl DatasetError {
    /// The file or folder at fault, if the error comes from the disk.
    pub fn path(&self) -> Option<&Path> {
        match self {
            DatasetError::Io { path, .. }
            | DatasetError::Line { path, .. }
            | DatasetError::File { path, .. } => Some(path),
            DatasetError::UnknownLayout { dir }
            | DatasetError::NoSequence { dir }
            | DatasetError::NoSuchFrame { dir, .. }
            | DatasetError::NeedIntrinsics { dir } => Some(dir),
            DatasetError::InvalidOption { .. } | DatasetError::Encode { .. } => None,
        }
    }

    /// The 1-based line at fault, if one line of a text file is.
    pub fn line(&self) -> Option<usize> {
        match self {
            DatasetError::Line { line, .. } => Some(*line),
            _ => None,
        }
    }
}

pub(crate) fn io_err(action: &'static str, path: &Path, source: io::Error) -> DatasetError {
    DatasetError::Io {
        action,
        path: path.to_path_buf(),
        source,
    }
}

pub(crate) fn line_err(path: &Path, line: usize, msg: impl Into<String>) -> DatasetError {
    DatasetError::Line {
        path: path.to_path_buf(),
        line,
        msg: msg.into(),
    }
}

pub(crate) fn file_err(path: &Path, msg: impl Into<String>) -> DatasetError {
    DatasetError::File {
        path: path.to_path_buf(),
        msg: msg.into(),
    }
}
