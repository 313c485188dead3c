//! The micro model (every layer kind at 8 x 8 pixels, seeded weights; [`dsn_blob::micro`]) and its
//! calibrated int8 blob.

pub use dsn_blob::micro::{micro_blob, micro_blob_f16, micro_graph};

/// The micro graph as int8 blob bytes, calibrated over `sequences` of 8 x 8 RGB8 frames.
pub fn micro_blob_int8(sequences: &[crate::int8::Sequence]) -> anyhow::Result<Vec<u8>> {
    crate::int8::write_int8_blob(&micro_graph(), sequences)
}
