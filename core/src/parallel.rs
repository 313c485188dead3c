//! Work splitting without threads: the core cuts a layer into parts and hands them to a caller's
//! [`Parallel`], which may run them on its own threads. The core never starts a thread.
//!
//! The convolutions of both precisions (conv, transposed conv, the ConvLSTM gate conv and its
//! elementwise update, the disparity head) and the int8 concat are split into bands of output rows;
//! each band is a task that writes only its own rows, so the outputs are the same bits for any
//! number of parts and any order of execution.

/// Most parts one layer is split into.
pub const MAX_PARTS: usize = 16;

/// Fewest output pixels one part of an int8 layer gets: a layer with fewer pixels per part runs in
/// fewer parts. Every part reads (and on AMX repacks) all of the layer's weights, so a band of few
/// pixels costs more in weight traffic and hand-over than it saves. Measured on the edge and paper
/// presets at 2 threads (docs/benchmarks.md).
pub const MIN_BAND_PIXELS: usize = 256;

/// [`MIN_BAND_PIXELS`] for a layer whose weights are packed in the blob (docs/kernels.md section
/// 8): no part repacks them, so the small, deep layers (a 6 x 8 or 12 x 16 output) split too. One
/// AMX tile row of pixels.
pub const MIN_BAND_PIXELS_PACKED: usize = 16;

/// [`MIN_BAND_PIXELS`] for a float layer. A float conv spends several times the int8 work per
/// weight byte, so smaller bands still pay; the deep 6 x 8 and 12 x 16 layers split too.
pub const MIN_BAND_PIXELS_FLOAT: usize = 32;

/// Runs the parts of a layer. Implementations decide where (the calling thread, worker threads);
/// they must run every task exactly once and return only when all have finished.
pub trait Parallel: Sync {
    /// How many parts to split a layer into (1 to [`MAX_PARTS`]; other values are clamped).
    fn parts(&self) -> usize;
    /// Runs every task once, in any order, possibly at the same time; returns when all are done.
    fn run(&self, tasks: &mut [&mut (dyn FnMut() + Send)]);
}

/// Runs every part on the calling thread, one after the other.
#[derive(Clone, Copy, Debug, Default)]
pub struct Sequential;

impl Parallel for Sequential {
    fn parts(&self) -> usize {
        1
    }
    fn run(&self, tasks: &mut [&mut (dyn FnMut() + Send)]) {
        for t in tasks {
            t();
        }
    }
}

/// One band's work for [`for_bands`]: `(y0, the band's parts of the buffers, its scratch slot)`.
pub(crate) type BandFn<'f, T, const N: usize, R> = dyn Fn(usize, [&mut [T]; N], &mut [u8]) -> R + Sync + 'f;

/// Splits `rows` rows of `width` pixels (row `k` of buffer `i` is `row_lens[i]` elements of
/// `bufs[i]`) into at most `par.parts()` bands of at least `min_pixels` pixels each (one band
/// when the layer has fewer), and into no more bands than `scratch` holds slots of `slot` bytes,
/// and calls `f(y0, bands, slot)` for each band `y0 .. y0 + n` through `par`, `bands` the band's
/// parts of `bufs` and `slot` its own `slot` bytes of `scratch` (all of `scratch` when it holds
/// less than one slot: the kernel then refuses it). The results are folded with `merge`, starting
/// from `init`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn for_bands<'b, T: Send, const N: usize, R: Send + Copy>(
    par: &dyn Parallel,
    rows: usize,
    width: usize,
    min_pixels: usize,
    row_lens: [usize; N],
    bufs: [&'b mut [T]; N],
    scratch: &'b mut [u8],
    slot: usize,
    f: &BandFn<'_, T, N, R>,
    init: R,
    merge: impl Fn(R, R) -> R,
) -> R {
    let by_size = (rows.saturating_mul(width) / min_pixels.max(1)).max(1);
    let slots = scratch.len().checked_div(slot).unwrap_or(MAX_PARTS).max(1);
    let parts = par.parts().clamp(1, MAX_PARTS).min(rows.max(1)).min(by_size).min(slots);
    if parts <= 1 {
        let n = slot.min(scratch.len());
        return f(0, bufs, &mut scratch[..n]);
    }
    let per = rows.div_ceil(parts);
    let mut rest: [&'b mut [T]; N] = bufs;
    let mut rest_scratch: &'b mut [u8] = scratch;
    let mut results = [init; MAX_PARTS];
    let mut results_it = results.iter_mut();
    let mut y = 0usize;
    let mut made = 0usize;
    let mut tasks: [_; MAX_PARTS] = core::array::from_fn(|_| {
        let n = per.min(rows - y.min(rows));
        let y0 = y;
        y += n;
        let band: [&'b mut [T]; N] = core::array::from_fn(|k| {
            let whole = core::mem::take(&mut rest[k]);
            let cut = n.saturating_mul(row_lens[k]).min(whole.len());
            let (head, tail) = whole.split_at_mut(cut);
            rest[k] = tail;
            head
        });
        // Only the first `parts` tasks run; each of them gets a slot of its own.
        let own: &'b mut [u8] = if made < parts {
            let whole = core::mem::take(&mut rest_scratch);
            let (head, tail) = whole.split_at_mut(slot.min(whole.len()));
            rest_scratch = tail;
            head
        } else {
            &mut []
        };
        made += 1;
        let mut slot = results_it.next();
        let mut job = Some((band, own));
        move || {
            if let (Some(s), Some((b, own))) = (slot.take(), job.take()) {
                if n > 0 {
                    *s = f(y0, b, own);
                }
            }
        }
    });
    let mut refs = tasks.each_mut().map(|t| t as &mut (dyn FnMut() + Send));
    par.run(&mut refs[..parts]);
    results[..parts].iter().fold(init, |a, &b| merge(a, b))
}
