//! Where the fields of a written blob sit (docs/blob-format.md), for tests and fuzzers that read or
//! damage blob bytes directly, and [`reseal`], which makes damaged bytes pass the checksum again so
//! that the parser's structural checks see the damage.
//!
//! Header fields are little-endian `u32`s at these byte offsets (the 8-byte magic first); the
//! checksum covers every byte after the [`HEADER_LEN`]-byte header.

pub use dsn_core::blob::{HEADER_LEN, META_LEN};
pub use dsn_core::layer::LAYER_RECORD_LEN;
pub use dsn_core::tensor::TENSOR_RECORD_LEN;

/// Header: format version.
pub const VERSION: usize = 8;
/// Header: header length (always [`HEADER_LEN`]).
pub const HEADER_LEN_FIELD: usize = 12;
/// Header: total blob length in bytes.
pub const TOTAL_LEN: usize = 16;
/// Header: CRC-32 of everything after the header.
pub const CRC32: usize = 20;
/// Header: byte offset of the metadata.
pub const META_OFFSET: usize = 24;
/// Header: metadata length (always [`META_LEN`]).
pub const META_LEN_FIELD: usize = 28;
/// Header: byte offset of the tensor table.
pub const TENSORS_OFFSET: usize = 32;
/// Header: tensor records.
pub const TENSOR_COUNT: usize = 36;
/// Header: byte offset of the layer table.
pub const LAYERS_OFFSET: usize = 40;
/// Header: layer records.
pub const LAYER_COUNT: usize = 44;
/// Header: byte offset of the string section.
pub const STRINGS_OFFSET: usize = 48;
/// Header: string section length.
pub const STRINGS_LEN: usize = 52;
/// Header: byte offset of the weight region.
pub const WEIGHTS_OFFSET: usize = 56;
/// Header: weight region length.
pub const WEIGHTS_LEN: usize = 60;
/// Header: persistent (state) arena region length.
pub const PERSISTENT_LEN: usize = 64;
/// Header: scratch arena region length.
pub const SCRATCH_LEN: usize = 68;
/// Header: first reserved (zero) byte; reserved up to [`HEADER_LEN`].
pub const RESERVED: usize = 72;

/// The little-endian `u32` at byte `at` of `b`. Panics when `b` is shorter than `at + 4`.
pub fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

/// Writes `v` little endian at byte `at` of `b`. Panics when `b` is shorter than `at + 4`.
pub fn put_u32(b: &mut [u8], at: usize, v: u32) {
    b[at..at + 4].copy_from_slice(&v.to_le_bytes());
}

/// Writes `v` little endian at byte `at` of `b`. Panics when `b` is shorter than `at + 2`.
pub fn put_u16(b: &mut [u8], at: usize, v: u16) {
    b[at..at + 2].copy_from_slice(&v.to_le_bytes());
}

/// Byte offset of tensor record `i`, from the header's tensor table offset.
pub fn tensor_record(b: &[u8], i: usize) -> usize {
    u32_at(b, TENSORS_OFFSET) as usize + TENSOR_RECORD_LEN * i
}

/// Byte offset of layer record `i`, from the header's layer table offset.
pub fn layer_record(b: &[u8], i: usize) -> usize {
    u32_at(b, LAYERS_OFFSET) as usize + LAYER_RECORD_LEN * i
}

/// Stores the checksum of `b`'s bytes after the header in its header, so that edited bytes fail
/// the parser's structural checks rather than its checksum. Does nothing to bytes shorter than a
/// header.
pub fn reseal(b: &mut [u8]) {
    if b.len() >= HEADER_LEN {
        let crc = dsn_core::crc32::crc32(&b[HEADER_LEN..]);
        put_u32(b, CRC32, crc);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dsn_core::Header;

    #[test]
    fn offsets_are_where_the_core_writes_the_fields() {
        let h = Header {
            version: 1,
            total_len: 2,
            crc32: 3,
            meta_offset: 4,
            tensors_offset: 5,
            tensor_count: 6,
            layers_offset: 7,
            layer_count: 8,
            strings_offset: 9,
            strings_len: 10,
            weights_offset: 11,
            weights_len: 12,
            persistent_len: 13,
            scratch_len: 14,
        };
        let mut b = [0u8; HEADER_LEN];
        h.encode(&mut b);
        let fields = [
            (VERSION, 1),
            (HEADER_LEN_FIELD, HEADER_LEN as u32),
            (TOTAL_LEN, 2),
            (CRC32, 3),
            (META_OFFSET, 4),
            (META_LEN_FIELD, META_LEN as u32),
            (TENSORS_OFFSET, 5),
            (TENSOR_COUNT, 6),
            (LAYERS_OFFSET, 7),
            (LAYER_COUNT, 8),
            (STRINGS_OFFSET, 9),
            (STRINGS_LEN, 10),
            (WEIGHTS_OFFSET, 11),
            (WEIGHTS_LEN, 12),
            (PERSISTENT_LEN, 13),
            (SCRATCH_LEN, 14),
        ];
        for (at, v) in fields {
            assert_eq!(u32_at(&b, at), v, "field at {at}");
        }
        assert!(b[RESERVED..].iter().all(|&x| x == 0));
    }

    #[test]
    fn reseal_restores_a_valid_checksum() {
        let mut b = crate::micro::micro_blob();
        let last = b.len() - 1;
        b[last] ^= 1;
        let parse = |b: &[u8]| dsn_core::Model::parse(crate::AlignedBlob::from_bytes(b).bytes()).map(|_| ());
        assert!(matches!(parse(&b), Err(dsn_core::BlobError::BadChecksum { .. })));
        reseal(&mut b);
        parse(&b).unwrap();
    }
}
