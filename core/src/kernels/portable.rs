//! The portable tier's micro-kernel: the shared int8 driver ([`super::int8_tiles`]) with plain
//! integer loops instead of SIMD, safe code, for every target (it is the fast tier of a
//! microcontroller, which has no other). The driver gives it an input window already padded, so
//! its inner loop has no bounds tests of its own: per output pixel and block of four output
//! channels, four i32 accumulators run over every tap and input channel, each input value loaded
//! once and multiplied by four consecutive weights of its row. Integer sums do not depend on their
//! order, so the results are the reference's bits (docs/kernels.md section 2).

use super::int8::{self, QSource};
use super::int8_tiles::{validate, Band, Engine, LayerShape, Micro, Sums, Tile, CO_BLOCK, MAX_NP};
use super::{ensure, ShapeError};

/// The portable micro-kernel (available on every target).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Portable;

impl Micro for Portable {
    type E = i8;
    const GROUP: usize = 1;
    const OFFSET: i64 = 0;
    #[inline]
    fn enc(x: i8) -> i8 {
        x
    }
    fn shape(_remaining: usize) -> (usize, usize) {
        (CO_BLOCK, MAX_NP)
    }
    fn tile(self, t: &Tile<'_, i8>, out: &mut Sums) -> Result<(), ShapeError> {
        validate(t, 1, CO_BLOCK, MAX_NP)?;
        let (cin, cout) = (t.cin, t.cout);
        for (p, row) in out.iter_mut().enumerate().take(t.np) {
            let px = t.pix0 + p * t.pstep;
            let mut c = 0;
            while c < t.nco {
                let co = t.co0 + c;
                if c + 4 <= t.nco {
                    let mut acc = [0i32; 4];
                    for &(wr, bo) in t.taps {
                        let xs = &t.buf[bo + px..bo + px + cin];
                        let ws = &t.w[wr * cout..(wr + cin) * cout];
                        for (&x, w) in xs.iter().zip(ws.chunks_exact(cout)) {
                            let (x, w) = (x as i32, &w[co..co + 4]);
                            acc[0] += x * w[0] as i32;
                            acc[1] += x * w[1] as i32;
                            acc[2] += x * w[2] as i32;
                            acc[3] += x * w[3] as i32;
                        }
                    }
                    row[c..c + 4].copy_from_slice(&acc);
                    c += 4;
                } else {
                    let mut acc = 0i32;
                    for &(wr, bo) in t.taps {
                        let xs = &t.buf[bo + px..bo + px + cin];
                        let ws = &t.w[wr * cout..(wr + cin) * cout];
                        for (&x, w) in xs.iter().zip(ws.chunks_exact(cout)) {
                            acc += x as i32 * w[co] as i32;
                        }
                    }
                    row[c] = acc;
                    c += 1;
                }
            }
        }
        Ok(())
    }
}

impl Engine for Portable {
    fn new() -> Option<Portable> {
        Some(Portable)
    }
    /// One pass over the plain weights.
    fn run(self, _layer: &LayerShape<'_>, _weights: &[i8], _packed: Option<&[i8]>, scratch: &mut [u8], band: &mut impl Band) -> Result<bool, ShapeError> {
        band.pass(self, scratch)
    }
}

/// [`int8::concat_i8`] through two 256-entry tables: an int8 input has only 256 values, so each
/// input's requantization `sat8(zp_out + requant(x - zp_x, M_x))` is tabulated once per call with
/// the reference's own functions and then looked up per byte. Same contract, same bits.
pub(crate) fn concat_i8_table(a: QSource<'_>, b: QSource<'_>, pixels: usize, params: &[i32], zp_out: i32, out: &mut [i8]) -> Result<(), ShapeError> {
    let (ca, cb) = (a.channels, b.channels);
    ensure(a.data.len() == pixels * ca && b.data.len() == pixels * cb && out.len() == pixels * (ca + cb) && params.len() == 4)?;
    let table = |src: &QSource<'_>, m: i32, shift: i32| -> [i8; 256] {
        let mul = int8::Multiplier::from_pair(m, shift);
        core::array::from_fn(|i| int8::sat8(zp_out as i64 + int8::requant((i as i64 - 128) - src.zero_point as i64, mul)))
    };
    if ca == 0 || cb == 0 {
        return int8::concat_i8(a, b, pixels, params, zp_out, out);
    }
    let (ta, tb) = (table(&a, params[0], params[1]), table(&b, params[2], params[3]));
    for ((row, xa), xb) in out.chunks_exact_mut(ca + cb).zip(a.data.chunks_exact(ca)).zip(b.data.chunks_exact(cb)) {
        let (ra, rb) = row.split_at_mut(ca);
        for (o, &x) in ra.iter_mut().zip(xa) {
            *o = ta[(x as i32 + 128) as usize];
        }
        for (o, &x) in rb.iter_mut().zip(xb) {
            *o = tb[(x as i32 + 128) as usize];
        }
    }
    Ok(())
}
