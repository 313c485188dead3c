//! The packed int8 weight layout: a layer's `[K, K, Cin, Cout]` weights re-laid once, by the
//! quantizer, into 1 KiB tiles that the fast kernels load as they are (docs/kernels.md section 8,
//! docs/blob-format.md "Packed weights").
//!
//! For each source `s` of the layer (x; for a ConvLSTM then h) with `C_s` channels starting at
//! weight row `off_s` (0 for x, `Cx` for h), in that order:
//!
//! ```text
//! for b in 0 .. ceil(Cout / 16):            block of 16 output channels
//!   for q in 0 .. K * K:                    tap, q = ky * K + kx
//!     for kb in 0 .. ceil(C_s / 64):        block of 64 input channels
//!       1024 bytes, row r in 0 .. 16, byte 4 c + j of the row (c in 0 .. 16, j in 0 .. 4):
//!         w[ky, kx, off_s + 64 kb + 4 r + j, 16 b + c]   (0 past C_s or past Cout)
//! ```
//!
//! One tile is exactly an AMX-INT8 B operand (16 rows of 16 output channels x 4 input channels),
//! and each of its 64-byte rows is one AVX-512 VNNI or NEON `sdot` weight operand (16 output
//! channels, 4 input channels each). The plain tensor stays in the blob: the reference, the numpy
//! simulator and every other engine read it, so the packed copy changes no result, only speed.

use super::{ensure, ShapeError};

/// Bytes of one tile: 16 rows of 64.
pub const TILE_BYTES: usize = 1024;
/// Output channels of one tile.
pub const TILE_COUT: usize = 16;
/// Input channels of one tile.
pub const TILE_CIN: usize = 64;
/// The fewest channels every source of a layer must have for the quantizer to pack it: below
/// that a tile is mostly zero rows and the kernels' own re-layout (which merges the taps of a
/// kernel row) is better.
pub const PACK_MIN_CIN: usize = 64;

/// Most packed tiles of one pass of the fast kernels over a layer's output channels (512 KiB, so a
/// pass's weights stay in L2 while it runs over every output row of the band).
pub const PASS_TILES: usize = 512;

/// The geometry of one layer's packed weights.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PackShape {
    /// Kernel size K.
    pub kernel: usize,
    /// Output channels.
    pub cout: usize,
    /// Channels per source (1 or 2 sources; unused entries 0).
    pub channels: [usize; 2],
    /// Number of sources: 1 (conv, transposed conv) or 2 (ConvLSTM gate conv: x, h).
    pub sources: usize,
}

impl PackShape {
    /// The shape of a layer with `kernel`, `cout` and the channels of its 1 or 2 sources; `None`
    /// for any other source count, a zero size or a tile count beyond `u32`.
    pub fn new(kernel: usize, cout: usize, channels: &[usize]) -> Option<PackShape> {
        if kernel == 0 || cout == 0 || channels.is_empty() || channels.len() > 2 || channels.contains(&0) {
            return None;
        }
        let mut c = [0; 2];
        c[..channels.len()].copy_from_slice(channels);
        let s = PackShape { kernel, cout, channels: c, sources: channels.len() };
        s.tiles().filter(|&t| u32::try_from(t).is_ok()).map(|_| s)
    }

    /// Blocks of 64 input channels of source `s`.
    pub fn cin_blocks(&self, s: usize) -> usize {
        self.channels[s].div_ceil(TILE_CIN)
    }

    /// Blocks of 16 output channels.
    pub fn cout_blocks(&self) -> usize {
        self.cout.div_ceil(TILE_COUT)
    }

    /// Tiles of source `s`.
    fn source_tiles(&self, s: usize) -> Option<usize> {
        self.cout_blocks().checked_mul(self.kernel.checked_mul(self.kernel)?)?.checked_mul(self.cin_blocks(s))
    }

    /// Tiles of the whole layer (`None` on overflow).
    pub fn tiles(&self) -> Option<usize> {
        (0..self.sources).try_fold(0usize, |a, s| a.checked_add(self.source_tiles(s)?))
    }

    /// Bytes of the packed tensor.
    pub fn bytes(&self) -> Option<usize> {
        self.tiles()?.checked_mul(TILE_BYTES)
    }

    /// Output channels of one pass whose tiles total at most [`PASS_TILES`]: a multiple of 64 when
    /// at least 4 blocks of 16 fit, else of 16 (at least one block).
    pub fn pass_channels(&self) -> usize {
        let per_block: usize = (0..self.sources).map(|s| self.kernel * self.kernel * self.cin_blocks(s)).sum();
        let n = (PASS_TILES / per_block.max(1)).clamp(1, self.cout_blocks());
        TILE_COUT * if n >= 4 { n - n % 4 } else { n }
    }

    /// Index of the tile of source `s`, output block `b`, tap `q` and input block `kb` (the caller
    /// keeps each below its count).
    pub fn tile(&self, s: usize, b: usize, q: usize, kb: usize) -> usize {
        let base: usize = (0..s).map(|i| self.source_tiles(i).unwrap_or(0)).sum();
        base + (b * self.kernel * self.kernel + q) * self.cin_blocks(s) + kb
    }
}

impl PackShape {
    /// The source and tap of plain weight row `wr` (`q * Cin + off_s`, the first row of source `s`
    /// at tap `q`) for a source of `cin` channels; `None` when no source of that many channels
    /// starts there or the tap is past `K * K`.
    pub fn locate(&self, wr: usize, cin: usize) -> Option<(usize, usize)> {
        let total: usize = self.channels[..self.sources].iter().sum();
        let (q, off) = (wr.checked_div(total)?, wr % total);
        let s = if off == 0 && self.channels[0] == cin {
            0
        } else if self.sources == 2 && off == self.channels[0] && self.channels[1] == cin {
            1
        } else {
            return None;
        };
        (q < self.kernel * self.kernel).then_some((s, q))
    }
}

/// Writes `weights` (`[K, K, Cin, Cout]`, `Cin` the sum of the sources' channels) into `out` in the
/// packed layout of `shape`. Fails, having written nothing, when a length disagrees.
pub fn pack_into(shape: &PackShape, weights: &[i8], out: &mut [i8]) -> Result<(), ShapeError> {
    let (k, cout) = (shape.kernel, shape.cout);
    let cin: usize = shape.channels[..shape.sources].iter().sum();
    let need = k.checked_mul(k).and_then(|v| v.checked_mul(cin)).and_then(|v| v.checked_mul(cout));
    ensure(need == Some(weights.len()) && shape.bytes() == Some(out.len()))?;
    let mut off = 0;
    for s in 0..shape.sources {
        let c = shape.channels[s];
        for b in 0..shape.cout_blocks() {
            for q in 0..k * k {
                for kb in 0..shape.cin_blocks(s) {
                    let tile = &mut out[shape.tile(s, b, q, kb) * TILE_BYTES..][..TILE_BYTES];
                    for (i, v) in tile.iter_mut().enumerate() {
                        let (r, co, j) = (i / 64, 16 * b + (i % 64) / 4, i % 4);
                        let ci = 64 * kb + 4 * r + j;
                        *v = if ci < c && co < cout { weights[(q * cin + off + ci) * cout + co] } else { 0 };
                    }
                }
            }
        }
        off += c;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_follows_the_definition() {
        // Two sources (3 and 70 channels), K = 3, 20 output channels.
        let shape = PackShape::new(3, 20, &[3, 70]).unwrap();
        assert_eq!(shape.tiles(), Some(2 * 9 + 2 * 9 * 2));
        let cin = 73;
        let w: [i8; 9 * 73 * 20] = core::array::from_fn(|i| (i % 251) as i8);
        let mut out = [0i8; (18 + 36) * TILE_BYTES];
        pack_into(&shape, &w, &mut out).unwrap();
        let at = |s: usize, b: usize, q: usize, kb: usize, r: usize, c: usize, j: usize| out[shape.tile(s, b, q, kb) * TILE_BYTES + 64 * r + 4 * c + j];
        // Source 1 (h), output block 1, tap 4, input block 1, row 1, column 3, byte 2:
        // input channel 64 + 4 + 2 = 70 of h is past its 70 channels: zero.
        assert_eq!(at(1, 1, 4, 1, 1, 3, 2), 0);
        // Input channel 64 + 4 + 1 = 69 of h (row 3 + 69 = 72), output channel 19.
        assert_eq!(at(1, 1, 4, 1, 1, 3, 1), w[(4 * cin + 72) * 20 + 19]);
        // Output channel 16 + 4 = 20 is past Cout: zero.
        assert_eq!(at(0, 1, 0, 0, 0, 4, 0), 0);
        assert_eq!(at(0, 0, 8, 0, 0, 5, 2), w[(8 * cin + 2) * 20 + 5]);
        // Wrong lengths are errors.
        assert_eq!(pack_into(&shape, &w[1..], &mut out), Err(ShapeError));
        // Row 4 * 73 + 3 is h's first row at tap 4; row 3 at tap 0 is not a source of 3 channels.
        assert_eq!(shape.locate(4 * cin + 3, 70), Some((1, 4)));
        assert_eq!(shape.locate(2 * cin, 3), Some((0, 2)));
        assert_eq!(shape.locate(3, 3), None);
        assert_eq!(shape.locate(9 * cin, 3), None);
        assert!(PackShape::new(3, 20, &[]).is_none() && PackShape::new(3, 20, &[1, 2, 3]).is_none());
        assert!(PackShape::new(3, 0, &[4]).is_none());
    }
}
