//! Memory the caller provides: 64-byte aligned storage for blobs and arenas, and the disjoint
//! borrowing of tensor ranges inside one arena.

use crate::error::ExecError;

/// 64 bytes aligned to 64: the unit of aligned storage. A firmware declares
/// `static mut ARENA: [Block64; N]` (N from the model's `arena_len` / 64, rounded up); a host can use
/// a `Vec<Block64>`. [`as_bytes_mut`] and [`as_bytes`] view such storage as bytes.
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C, align(64))]
pub struct Block64(pub [u8; 64]);

impl Default for Block64 {
    fn default() -> Self {
        Block64([0; 64])
    }
}

/// Number of [`Block64`] needed to hold `bytes` bytes.
pub const fn blocks_for(bytes: usize) -> usize {
    bytes.div_ceil(64)
}

/// Views aligned blocks as bytes (64-byte aligned).
pub fn as_bytes_mut(blocks: &mut [Block64]) -> &mut [u8] {
    bytemuck::cast_slice_mut(blocks)
}

/// Views aligned blocks as bytes (64-byte aligned).
pub fn as_bytes(blocks: &[Block64]) -> &[u8] {
    bytemuck::cast_slice(blocks)
}

/// Bytes at a 64-byte aligned address, for blobs compiled into firmware; see [`crate::include_blob`].
#[repr(C, align(64))]
pub struct AlignedBytes<T: ?Sized>(pub T);

/// `include_bytes!` at a 64-byte aligned address: `let blob: &'static [u8] = include_blob!("m.dsn");`
#[macro_export]
macro_rules! include_blob {
    ($path:expr) => {{
        static ALIGNED: &$crate::AlignedBytes<[u8]> = &$crate::AlignedBytes(*include_bytes!($path));
        &ALIGNED.0
    }};
}

/// Splits `buf` into `N` mutable slices at the byte ranges `(start, len)`, which must be pairwise
/// disjoint and inside `buf`. Order of the result follows the order of `ranges`.
pub(crate) fn split_many<const N: usize>(buf: &mut [u8], ranges: [(usize, usize); N]) -> Result<[&mut [u8]; N], ExecError> {
    let mut order = [0usize; N];
    for (i, o) in order.iter_mut().enumerate() {
        *o = i;
    }
    order.sort_unstable_by_key(|&i| ranges[i].0);
    let mut out: [&mut [u8]; N] = core::array::from_fn(|_| Default::default());
    let mut rest = buf;
    let mut consumed = 0usize;
    for &i in &order {
        let (start, len) = ranges[i];
        let skip = start.checked_sub(consumed).ok_or(ExecError::Internal("overlapping tensor ranges"))?;
        let end = skip.checked_add(len).filter(|&e| e <= rest.len()).ok_or(ExecError::Internal("tensor range outside the arena"))?;
        let (head, tail) = core::mem::take(&mut rest).split_at_mut(end);
        out[i] = &mut head[skip..];
        rest = tail;
        consumed = start + len;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn split_many_disjoint_and_errors() {
        let mut buf = [0u8; 16];
        let [a, b, c] = split_many(&mut buf, [(8, 4), (0, 2), (12, 4)]).unwrap();
        a.fill(1);
        b.fill(2);
        c.fill(3);
        assert_eq!(buf, [2, 2, 0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 3, 3, 3, 3]);
        assert!(split_many(&mut buf, [(0, 4), (3, 2)]).is_err());
        assert!(split_many(&mut buf, [(14, 4)]).is_err());
        assert!(split_many(&mut buf, [(usize::MAX, 4)]).is_err());
    }

    #[test]
    fn blocks_are_aligned() {
        let mut blocks = [Block64::default(); 3];
        let bytes = as_bytes_mut(&mut blocks);
        assert_eq!(bytes.len(), 192);
        assert_eq!(bytes.as_ptr() as usize % 64, 0);
        assert_eq!(blocks_for(129), 3);
    }
}
