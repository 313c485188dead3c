//! Owned, 64-byte aligned buffers for hosted targets (`std` feature): an arena for a
//! [`crate::Pipeline`] and an aligned copy of a blob read from a file.

use std::vec::Vec;

use dsn_core::{as_bytes, as_bytes_mut, blocks_for, Block64, Model};

use crate::error::RuntimeError;
use crate::pipeline::{Config, Pipeline};

/// Zeroed, 64-byte aligned bytes on the heap.
#[derive(Clone, Debug)]
pub struct AlignedBuf {
    blocks: Vec<Block64>,
    len: usize,
}

impl AlignedBuf {
    /// `len` zero bytes at a 64-byte aligned address.
    pub fn zeroed(len: usize) -> Self {
        AlignedBuf {
            blocks: std::vec![Block64::default(); blocks_for(len)],
            len,
        }
    }

    /// An aligned copy of `bytes` (for example a blob read with `std::fs::read`, which gives no
    /// alignment guarantee).
    pub fn copy_of(bytes: &[u8]) -> Self {
        let mut b = AlignedBuf::zeroed(bytes.len());
        b.bytes_mut().copy_from_slice(bytes);
        b
    }

    /// An arena of [`Pipeline::arena_len`] bytes for `model` and `config`.
    pub fn arena_for(model: &Model<'_>, config: &Config) -> Result<Self, RuntimeError> {
        Ok(AlignedBuf::zeroed(Pipeline::arena_len(model, config)?))
    }

    /// The bytes.
    pub fn bytes(&self) -> &[u8] {
        &as_bytes(&self.blocks)[..self.len]
    }

    /// The bytes, mutable.
    pub fn bytes_mut(&mut self) -> &mut [u8] {
        &mut as_bytes_mut(&mut self.blocks)[..self.len]
    }

    /// Length in bytes.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the buffer is empty.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}
