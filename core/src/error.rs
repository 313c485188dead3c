//! Typed errors: every way blob bytes can be wrong, and every way a run can be refused.

use core::fmt;

/// Why a blob was rejected by [`crate::Model::parse`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BlobError {
    /// Fewer bytes than the named part needs.
    Truncated {
        /// The part that did not fit.
        what: &'static str,
    },
    /// The first eight bytes are not `DSNBLOB\0`.
    BadMagic,
    /// A format version this build cannot read.
    UnsupportedVersion(u32),
    /// The header's total length disagrees with the number of bytes given.
    LengthMismatch {
        /// Length the header states.
        header: u32,
        /// Bytes given.
        actual: usize,
    },
    /// The CRC32 of the bytes after the header disagrees with the header.
    BadChecksum {
        /// CRC stated in the header.
        expected: u32,
        /// CRC of the bytes.
        actual: u32,
    },
    /// The blob does not start at a 64-byte aligned address.
    Misaligned,
    /// A section lies outside the blob, overlaps another, or is not 64-byte aligned.
    BadSection {
        /// Which section.
        what: &'static str,
    },
    /// The model metadata is inconsistent.
    BadMeta {
        /// What is wrong.
        why: &'static str,
    },
    /// A tensor record is inconsistent.
    BadTensor {
        /// Its index in the tensor table.
        index: usize,
        /// What is wrong.
        why: &'static str,
    },
    /// A layer record is inconsistent.
    BadLayer {
        /// Its index in the layer table.
        index: usize,
        /// What is wrong.
        why: &'static str,
    },
    /// Two tensors that are alive at the same time share bytes of the arena.
    Aliasing {
        /// One tensor.
        a: usize,
        /// The other.
        b: usize,
    },
}

impl fmt::Display for BlobError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BlobError::Truncated { what } => write!(f, "blob truncated: not enough bytes for the {what}"),
            BlobError::BadMagic => write!(f, "not a dsn blob (bad magic)"),
            BlobError::UnsupportedVersion(v) => write!(f, "unsupported blob version {v}"),
            BlobError::LengthMismatch { header, actual } => {
                write!(f, "blob length {actual} disagrees with the header's {header}")
            }
            BlobError::BadChecksum { expected, actual } => {
                write!(f, "blob checksum mismatch: header {expected:#010x}, bytes {actual:#010x}")
            }
            BlobError::Misaligned => write!(f, "blob bytes must start at a 64-byte aligned address"),
            BlobError::BadSection { what } => write!(f, "bad {what} section bounds"),
            BlobError::BadMeta { why } => write!(f, "bad model metadata: {why}"),
            BlobError::BadTensor { index, why } => write!(f, "bad tensor {index}: {why}"),
            BlobError::BadLayer { index, why } => write!(f, "bad layer {index}: {why}"),
            BlobError::Aliasing { a, b } => write!(f, "tensors {a} and {b} share arena bytes while both alive"),
        }
    }
}

/// Why an [`crate::Executor`] call was refused. The arena and state are unchanged when one is returned,
/// except for [`ExecError::Unsupported`] raised mid-run (the state is then reset by the caller's policy).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ExecError {
    /// The arena is shorter than [`crate::Model::arena_len`].
    ArenaTooSmall {
        /// Bytes needed.
        needed: usize,
        /// Bytes given.
        given: usize,
    },
    /// The arena does not start at a 64-byte aligned address.
    ArenaMisaligned,
    /// A snapshot buffer of the wrong length.
    SnapshotSize {
        /// Bytes needed: [`crate::Executor::state_len`].
        needed: usize,
        /// Bytes given.
        given: usize,
    },
    /// A row index or row length that does not match the input tensor.
    BadInput {
        /// What is wrong.
        why: &'static str,
    },
    /// A layer of a precision (or an op) this build does not run yet.
    Unsupported {
        /// The layer index.
        layer: usize,
        /// What is missing.
        why: &'static str,
    },
    /// A tensor index that is not in the model.
    NoSuchTensor(usize),
    /// Internal consistency failure: the blob passed validation but a slice did not fit. Never expected.
    Internal(&'static str),
}

impl fmt::Display for ExecError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ExecError::ArenaTooSmall { needed, given } => {
                write!(f, "arena of {given} bytes is smaller than the {needed} the model needs")
            }
            ExecError::ArenaMisaligned => write!(f, "arena must start at a 64-byte aligned address"),
            ExecError::SnapshotSize { needed, given } => {
                write!(f, "state snapshot buffer of {given} bytes, {needed} needed")
            }
            ExecError::BadInput { why } => write!(f, "bad input: {why}"),
            ExecError::Unsupported { layer, why } => write!(f, "layer {layer}: {why}"),
            ExecError::NoSuchTensor(i) => write!(f, "no tensor {i}"),
            ExecError::Internal(why) => write!(f, "internal error: {why}"),
        }
    }
}
