//! Bands of output rows, run through a `Parallel` on several threads, give the whole layer's bits:
//! every tier's row kernels (conv, transposed conv, ConvLSTM gates, disparity head) split into 1 to
//! 7 bands and run on the core's worker pool (`dsn_core::pool::WorkerPool`) equal the scalar
//! whole-layer reference.

use dsn_blob::Rng;
use dsn_core::kernels::conv::ConvGeometry;
use dsn_core::kernels::int8::{Multiplier, QSource, CONV_PARAMS, LSTM_PARAMS};
use dsn_core::{Activation, Int8Kernels, Parallel, Sequential, Tier};
use dsn_core::pool::WorkerPool as Pool;

mod support;
use support::calls;

/// Runs `f(y0, band)` for `parts` bands of `rows` rows of `row_len` elements of `out` on `par`.
fn bands<T: Send>(par: &dyn Parallel, rows: usize, row_len: usize, parts: usize, out: &mut [T], f: &(dyn Fn(usize, &mut [T]) + Sync)) {
    let per = rows.div_ceil(parts.max(1)).max(1);
    let mut tasks: Vec<Box<dyn FnMut() + Send + '_>> = Vec::new();
    for (i, band) in out.chunks_mut(per * row_len).enumerate() {
        tasks.push(Box::new(move || f(i * per, band)));
    }
    let mut refs: Vec<&mut (dyn FnMut() + Send)> = tasks.iter_mut().map(|t| &mut **t as &mut (dyn FnMut() + Send)).collect();
    par.run(&mut refs);
}

fn tiers() -> Vec<Int8Kernels> {
    Tier::ALL.into_iter().filter(|t| t.available()).map(|t| Int8Kernels::for_tier(t).unwrap()).collect()
}

#[test]
fn conv_bands_on_threads_equal_the_whole_layer() {
    let pools: Vec<Pool> = (1..=4).map(Pool::new).collect();
    let mut s = Rng::xorshift(0xA5A5_1234);
    for case in 0..80 {
        let transposed = s.next_u64().is_multiple_of(3);
        let (h, w) = (1 + (s.next_u64() % 11) as usize, 1 + (s.next_u64() % 13) as usize);
        let cin = 1 + (s.next_u64() % 40) as usize;
        let cout = 1 + (s.next_u64() % 70) as usize;
        let (k, st, p, out_hw) = if transposed {
            (3, 2, 1, (2 * h, 2 * w))
        } else {
            let k = [1, 3, 5][(s.next_u64() % 3) as usize];
            let st = 1 + (s.next_u64() % 2) as usize;
            let p = k / 2;
            (k, st, p, ((h + 2 * p - k) / st + 1, (w + 2 * p - k) / st + 1))
        };
        let x: Vec<i8> = (0..h * w * cin).map(|_| s.next_u64() as i8).collect();
        let wt: Vec<i8> = (0..k * k * cin * cout).map(|_| ((s.next_u64() % 255) as i32 - 127) as i8).collect();
        let m = Multiplier::from_real(40.0 / (74.0 * 73.0 * ((k * k * cin) as f64).sqrt())).unwrap();
        let params: Vec<i32> = (0..cout).flat_map(|_| [(s.next_u64() % 2001) as i32 - 1000, m.m, m.shift, m.m, m.shift - 3]).collect();
        assert_eq!(params.len(), cout * CONV_PARAMS);
        let g = ConvGeometry { in_hw: (h, w), out_hw, kernel: k, stride: st, pad: p, cout, act: Activation::LeakyRelu(0.1) };
        let src = QSource { data: &x, channels: cin, zero_point: (s.next_u64() % 256) as i32 - 128 };
        let n = out_hw.0 * out_hw.1 * cout;
        let mut want = vec![0i8; n];
        calls::conv2d(&Int8Kernels::SCALAR, src, &g, transposed, &wt, &params, 7, &mut want).unwrap();
        for t in tiers() {
            for parts in [1, 2, 3, 7] {
                let par: &dyn Parallel = if parts == 1 { &Sequential } else { &pools[(parts - 1).min(3)] };
                let mut got = vec![0i8; n];
                bands(par, out_hw.0, out_hw.1 * cout, parts, &mut got, &|y0, band| calls::conv2d_rows(&t, src, &g, transposed, &wt, None, &params, 7, y0, band).unwrap());
                assert!(got == want, "case {case}: tier {} in {parts} bands differs", t.tier());
            }
        }
    }
}

#[test]
fn lstm_and_disparity_bands_on_threads_equal_the_whole_layer() {
    let pool = Pool::new(3);
    let mut s = Rng::xorshift(99);
    for case in 0..40 {
        let (h, w) = (1 + (s.next_u64() % 9) as usize, 1 + (s.next_u64() % 9) as usize);
        let (cx, ch, k) = (1 + (s.next_u64() % 20) as usize, 1 + (s.next_u64() % 12) as usize, [1, 3][(s.next_u64() % 2) as usize]);
        let x: Vec<i8> = (0..h * w * cx).map(|_| s.next_u64() as i8).collect();
        let h0: Vec<i8> = (0..h * w * ch).map(|_| s.next_u64() as i8).collect();
        let wt: Vec<i8> = (0..k * k * (cx + ch) * 4 * ch).map(|_| ((s.next_u64() % 255) as i32 - 127) as i8).collect();
        let mx = Multiplier::from_real(8000.0 / (74.0 * 73.0 * ((k * k * cx) as f64).sqrt())).unwrap();
        let mh = Multiplier::from_real(8000.0 / (74.0 * 73.0 * ((k * k * ch) as f64).sqrt())).unwrap();
        let mut params: Vec<i32> = (0..4 * ch).flat_map(|_| [(s.next_u64() % 20001) as i32 - 10000, mx.m, mx.shift, 0, mh.m, mh.shift]).collect();
        let mo = Multiplier::from_real(2f64.powi(-30) * 100.0).unwrap();
        params.extend_from_slice(&[mo.m, mo.shift, 11, 0, 0, 0]);
        assert_eq!(params.len(), (4 * ch + 1) * LSTM_PARAMS);
        let xs = QSource { data: &x, channels: cx, zero_point: -128 };
        let hs = QSource { data: &h0, channels: ch, zero_point: 127 };
        let mut want = vec![0i16; 4 * h * w * ch];
        calls::gate_rows(&Int8Kernels::SCALAR, xs, hs, (h, w), k, &wt, None, &params, 0, &mut want).unwrap();
        let dw: Vec<i8> = wt[..k * k * cx].to_vec();
        let dm = Multiplier::from_real(20000.0 / (74.0 * 73.0 * ((k * k * cx) as f64).sqrt())).unwrap();
        let dp = [123, dm.m, dm.shift];
        let mut want_d = vec![0i16; h * w];
        calls::disparity_head(&Int8Kernels::SCALAR, xs, (h, w), k, &dw, &dp, &mut want_d).unwrap();
        for t in tiers() {
            for parts in [1, 2, 3, 5] {
                let mut got = vec![0i16; 4 * h * w * ch];
                bands(&pool, h, w * 4 * ch, parts, &mut got, &|y0, band| calls::gate_rows(&t, xs, hs, (h, w), k, &wt, None, &params, y0, band).unwrap());
                assert!(got == want, "case {case}: tier {} gates in {parts} bands differ", t.tier());
                let mut got_d = vec![0i16; h * w];
                bands(&pool, h, w, parts, &mut got_d, &|y0, band| calls::disparity_rows(&t, xs, (h, w), k, &dw, &dp, y0, band).unwrap());
                assert!(got_d == want_d, "case {case}: tier {} disparity in {parts} bands differs", t.tier());
            }
        }
    }
}

#[test]
fn bands_outside_the_layer_are_errors() {
    let g = ConvGeometry { in_hw: (4, 4), out_hw: (4, 4), kernel: 3, stride: 1, pad: 1, cout: 2, act: Activation::None };
    let x = [0i8; 16];
    let src = QSource { data: &x, channels: 1, zero_point: 0 };
    for t in tiers() {
        let mut out = [0i8; 16];
        // Rows are Wo * Cout = 8 elements; the layer has 4.
        for (y0, len) in [(3, 16), (1, 7), (4, 8), (usize::MAX, 8)] {
            assert!(calls::conv2d_rows(&t, src, &g, false, &[0; 18], None, &[0; 10], 0, y0, &mut out[..len]).is_err(), "{y0} {len}");
        }
        for (y0, len) in [(2, 16), (3, 8), (0, 16), (4, 0)] {
            assert!(calls::conv2d_rows(&t, src, &g, false, &[0; 18], None, &[0; 10], 0, y0, &mut out[..len]).is_ok(), "{y0} {len}");
        }
    }
}
