//! Every int8 kernel tier this host runs returns the scalar reference's bits, on random shapes and
//! values (seeded) chosen to hit every tail: channels not multiples of 2, 4, 16 or 64, width 1,
//! stride 2, kernels 1, 3, 5, 7, transposed convs with every padding and crop, two-source ConvLSTM
//! gate convs, zero points -128 and 127, weights +-127 and -128, strips of wide rows, and layers past
//! the fast engines' limits (which must fall back to the reference).
//!
//! A tier the CPU should have is not skipped: `/proc/cpuinfo`'s flags (when the file exists) and
//! `DSN_EXPECT_TIERS` (a comma-separated list of tier names) name tiers that must be available, and
//! the test fails if one is not. The tiers that ran are printed (`-- --nocapture`).

use dsn_blob::Rng;
use dsn_core::kernels::conv::ConvGeometry;
use dsn_core::kernels::int8::{Multiplier, QSource, CONV_PARAMS, LSTM_PARAMS};
use dsn_core::kernels::packed::{pack_into, PackShape};
use dsn_core::{Activation, Int8Kernels, Tier};

mod support;
use support::calls;

/// The int8 cases' draws on the shared generator (xorshift64, `Rng::xorshift`).
trait Draw {
    /// int8 activations: uniform, or (one case in four) mostly the extremes.
    fn acts(&mut self, n: usize) -> Vec<i8>;
    /// Weights in [-127, 127]; one case in four mostly +-127; `allow_min` adds some -128.
    fn weights(&mut self, n: usize, allow_min: bool) -> Vec<i8>;
    /// A zero point: -128 or 127 one time in four each, else uniform.
    fn zero_point(&mut self) -> i32;
    /// A multiplier near `target` (times a factor in [0.25, 4]).
    fn mult(&mut self, target: f64) -> Multiplier;
}

impl Draw for Rng {
    fn acts(&mut self, n: usize) -> Vec<i8> {
        let extreme = self.below(4) == 0;
        (0..n).map(|_| if extreme && self.below(2) == 0 { self.pick(&[-128i8, 127]) } else { self.next_u64() as i8 }).collect()
    }
    fn weights(&mut self, n: usize, allow_min: bool) -> Vec<i8> {
        let extreme = self.below(4) == 0;
        (0..n)
            .map(|_| {
                if allow_min && self.below(8) == 0 {
                    -128
                } else if extreme && self.below(2) == 0 {
                    self.pick(&[-127i8, 127])
                } else {
                    self.range(-127, 127) as i8
                }
            })
            .collect()
    }
    fn zero_point(&mut self) -> i32 {
        match self.below(4) {
            0 => -128,
            1 => 127,
            _ => self.range(-128, 127) as i32,
        }
    }
    fn mult(&mut self, target: f64) -> Multiplier {
        let f = 2f64.powf(self.range(-200, 200) as f64 / 100.0);
        Multiplier::from_real(target * f).unwrap_or(Multiplier { m: 1 << 30, shift: 0 })
    }
}

/// The tiers this host must run: from `/proc/cpuinfo` and `DSN_EXPECT_TIERS`.
fn expected_tiers() -> Vec<Tier> {
    let flags = support::cpuinfo_flags();
    let has = |f: &str| flags.iter().any(|x| x == f);
    let mut out = vec![Tier::Scalar];
    if has("avx2") {
        out.push(Tier::Avx2);
    }
    if ["avx512f", "avx512bw", "avx512vl", "avx512vbmi", "avx512_vnni"].iter().all(|f| has(f)) {
        out.push(Tier::Avx512Vnni);
        // AMX also needs Linux's permission for the tile data state (requested by the detection).
        if cfg!(target_os = "linux") && has("amx_tile") && has("amx_int8") {
            out.push(Tier::Amx);
        }
    }
    if let Ok(list) = std::env::var("DSN_EXPECT_TIERS") {
        for name in list.split(',').filter(|s| !s.trim().is_empty()) {
            out.push(Tier::from_name(name).unwrap_or_else(|| panic!("DSN_EXPECT_TIERS: unknown tier {name:?}")));
        }
    }
    out
}

/// The fast tiers to compare (every available one but the reference), after checking that every
/// expected tier is available.
fn tiers() -> Vec<Int8Kernels> {
    for t in expected_tiers() {
        assert!(t.available(), "tier {t} is expected on this host (cpuinfo / DSN_EXPECT_TIERS) but not detected");
    }
    let ran: Vec<Tier> = Tier::ALL.into_iter().filter(|t| t.available()).collect();
    println!("tiers available and compared with scalar: {:?}", ran.iter().map(|t| t.name()).collect::<Vec<_>>());
    ran.into_iter().filter(|&t| t != Tier::Scalar).map(|t| Int8Kernels::for_tier(t).unwrap()).collect()
}

fn conv_params(rng: &mut Rng, cout: usize, target: f64) -> Vec<i32> {
    let mut p = Vec::with_capacity(cout * CONV_PARAMS);
    for _ in 0..cout {
        let pos = rng.mult(target);
        let neg = rng.mult(target * 0.1);
        p.extend_from_slice(&[rng.range(-200_000, 200_000) as i32, pos.m, pos.shift, neg.m, neg.shift]);
    }
    p
}

struct ConvCase {
    h: usize,
    w: usize,
    cin: usize,
    cout: usize,
    k: usize,
    s: usize,
    p: usize,
    transposed: bool,
    out_hw: (usize, usize),
}

fn random_conv(rng: &mut Rng) -> ConvCase {
    let transposed = rng.below(4) == 0;
    let h = rng.range(1, 12) as usize;
    let w = rng.pick(&[1usize, 1, 2, 3, 5, 7, 8, 9, 13, 17, 24]);
    let cin = rng.pick(&[1usize, 2, 3, 4, 5, 7, 8, 15, 16, 17, 31, 33, 63, 64, 65, 70]);
    let cout = rng.pick(&[1usize, 2, 3, 5, 8, 15, 16, 17, 24, 31, 32, 33, 47, 48, 63, 64, 65, 80, 127, 130]);
    if transposed {
        let (k, s) = (3, 2);
        let p = rng.below(3);
        let max = |n: usize| ((n - 1) * s + k + (s - 1) - 2 * p).max(1);
        let out_hw = (rng.range(1, max(h) as i64) as usize, rng.range(1, max(w) as i64) as usize);
        ConvCase { h, w, cin, cout, k, s, p, transposed, out_hw }
    } else {
        let k = rng.pick(&[1usize, 3, 3, 5, 7]);
        let s = rng.pick(&[1usize, 2]);
        let p = k / 2;
        let out = |n: usize| (n + 2 * p - k) / s + 1;
        let (h, w) = (h.max(k.saturating_sub(2 * p)), w.max(k.saturating_sub(2 * p)));
        ConvCase { h, w, cin, cout, k, s, p, transposed, out_hw: (out(h), out(w)) }
    }
}

fn run_conv_case(rng: &mut Rng, c: &ConvCase, tiers: &[Int8Kernels], label: &str) {
    let x = rng.acts(c.h * c.w * c.cin);
    let allow_min = rng.below(10) == 0;
    let wt = rng.weights(c.k * c.k * c.cin * c.cout, allow_min);
    let target = 40.0 / (74.0 * 73.0 * ((c.k * c.k * c.cin) as f64).sqrt());
    let params = conv_params(rng, c.cout, target);
    let zp_x = rng.zero_point();
    let zp_y = rng.zero_point();
    let act = rng.pick(&[Activation::None, Activation::Relu, Activation::LeakyRelu(0.1)]);
    let g = ConvGeometry { in_hw: (c.h, c.w), out_hw: c.out_hw, kernel: c.k, stride: c.s, pad: c.p, cout: c.cout, act };
    let src = QSource { data: &x, channels: c.cin, zero_point: zp_x };
    let n = c.out_hw.0 * c.out_hw.1 * c.cout;
    let mut want = vec![0i8; n];
    calls::conv2d(&Int8Kernels::SCALAR, src, &g, c.transposed, &wt, &params, zp_y, &mut want).unwrap();
    // The packed weights, and the packed entry run in two bands of rows (the first `r` rows, then
    // the rest); a packed tensor of the wrong length must be ignored.
    let shape = PackShape::new(c.k, c.cout, &[c.cin]).unwrap();
    let mut packed = vec![0i8; shape.bytes().unwrap()];
    pack_into(&shape, &wt, &mut packed).unwrap();
    let bad_len = rng.below(8) == 0;
    if bad_len {
        packed.pop();
    }
    let r = rng.below(c.out_hw.0 + 1);
    let row = c.out_hw.1 * c.cout;
    for t in std::iter::once(&Int8Kernels::SCALAR).chain(tiers) {
        let mut got = vec![0x55u8 as i8; n];
        let (a, b) = got.split_at_mut(r * row);
        calls::conv2d_rows(t, src, &g, c.transposed, &wt, Some(&packed), &params, zp_y, 0, a).unwrap();
        calls::conv2d_rows(t, src, &g, c.transposed, &wt, Some(&packed), &params, zp_y, r, b).unwrap();
        if got != want {
            let i = got.iter().zip(&want).position(|(a, b)| a != b).unwrap();
            panic!("{label}: tier {} with packed weights (bands 0..{r}, {r}.., bad length {bad_len}) differs from scalar at element {i}; {}x{}x{} -> {:?}x{} k{} s{} p{} transposed {}", t.tier(), c.h, c.w, c.cin, c.out_hw, c.cout, c.k, c.s, c.p, c.transposed);
        }
    }
    for t in tiers {
        let mut got = vec![0x55u8 as i8; n];
        calls::conv2d(t, src, &g, c.transposed, &wt, &params, zp_y, &mut got).unwrap();
        if got != want {
            let i = got.iter().zip(&want).position(|(a, b)| a != b).unwrap();
            panic!(
                "{label}: tier {} differs from scalar at element {i} (pixel {}, channel {}): {} vs {}; {}x{}x{} -> {:?}x{} k{} s{} p{} transposed {} zp {zp_x}/{zp_y} {act:?}",
                t.tier(),
                i / c.cout,
                i % c.cout,
                got[i],
                want[i],
                c.h,
                c.w,
                c.cin,
                c.out_hw,
                c.cout,
                c.k,
                c.s,
                c.p,
                c.transposed
            );
        }
    }
}

#[test]
fn conv_tiers_match_scalar() {
    let tiers = tiers();
    let mut rng = Rng::xorshift(0x9E37_79B9_7F4A_7C15);
    for case in 0..600 {
        let c = random_conv(&mut rng);
        run_conv_case(&mut rng, &c, &tiers, &format!("case {case}"));
    }
}

#[test]
fn conv_tiers_match_scalar_on_wide_rows_and_past_limits() {
    let tiers = tiers();
    let mut rng = Rng::xorshift(12345);
    let cases = [
        // Rows wider than one stack buffer: several strips per output row.
        ConvCase { h: 3, w: 300, cin: 64, cout: 20, k: 3, s: 1, p: 1, transposed: false, out_hw: (3, 300) },
        ConvCase { h: 4, w: 260, cin: 67, cout: 70, k: 3, s: 2, p: 1, transposed: false, out_hw: (2, 130) },
        ConvCase { h: 3, w: 200, cin: 130, cout: 16, k: 3, s: 2, p: 1, transposed: true, out_hw: (6, 400) },
        ConvCase { h: 2, w: 190, cin: 30, cout: 9, k: 7, s: 2, p: 3, transposed: false, out_hw: (1, 95) },
        // The input window of one output pixel does not fit the buffer: the reference runs.
        ConvCase { h: 3, w: 3, cin: 1200, cout: 5, k: 7, s: 1, p: 3, transposed: false, out_hw: (3, 3) },
        // 128 * 128 * K * K * Cin reaches 2^31: the reference runs.
        ConvCase { h: 2, w: 2, cin: 2700, cout: 3, k: 7, s: 1, p: 3, transposed: false, out_hw: (2, 2) },
        // AMX tails: input channels not a multiple of 64 (nor of 4), output channels not a multiple
        // of 16, widths not a multiple of 16 pixels; output channels in several passes of the
        // repacked-weight cache; weights too large for it (the VNNI kernel runs).
        ConvCase { h: 5, w: 33, cin: 100, cout: 50, k: 3, s: 1, p: 1, transposed: false, out_hw: (5, 33) },
        ConvCase { h: 4, w: 19, cin: 201, cout: 300, k: 3, s: 1, p: 1, transposed: false, out_hw: (4, 19) },
        ConvCase { h: 3, w: 21, cin: 70, cout: 130, k: 5, s: 2, p: 2, transposed: false, out_hw: (2, 11) },
        ConvCase { h: 4, w: 9, cin: 66, cout: 35, k: 3, s: 2, p: 1, transposed: true, out_hw: (8, 17) },
        ConvCase { h: 3, w: 5, cin: 300, cout: 20, k: 7, s: 1, p: 3, transposed: false, out_hw: (3, 5) },
        // Representative layers.
        ConvCase { h: 12, w: 16, cin: 128, cout: 128, k: 3, s: 1, p: 1, transposed: false, out_hw: (12, 16) },
        ConvCase { h: 6, w: 8, cin: 256, cout: 128, k: 3, s: 2, p: 1, transposed: true, out_hw: (12, 16) },
        ConvCase { h: 24, w: 32, cin: 3, cout: 16, k: 7, s: 2, p: 3, transposed: false, out_hw: (12, 16) },
    ];
    for (i, c) in cases.iter().enumerate() {
        run_conv_case(&mut rng, c, &tiers, &format!("fixed case {i}"));
    }
}

#[test]
fn lstm_tiers_match_scalar() {
    let tiers = tiers();
    let mut rng = Rng::xorshift(0xD1B5_4A32_D192_ED03);
    for case in 0..202 {
        let (mut h, mut w) = (rng.range(1, 9) as usize, rng.pick(&[1usize, 2, 3, 6, 8, 11]));
        let mut cx = rng.pick(&[1usize, 3, 4, 5, 8, 16, 17, 33, 64]);
        let mut ch = rng.pick(&[1usize, 2, 3, 4, 5, 8, 9, 16, 17, 32]);
        let mut k = rng.pick(&[1usize, 3, 3, 5]);
        if case >= 200 {
            // Wide gates: the packed weights run in several passes of output channels.
            (h, w, cx, ch, k) = if case == 200 { (3, 5, 96, 130, 3) } else { (2, 3, 64, 200, 3) };
        }
        let x = rng.acts(h * w * cx);
        let h0 = rng.acts(h * w * ch);
        let c0: Vec<i16> = (0..h * w * ch).map(|_| rng.next_u64() as i16 >> rng.below(8)).collect();
        let wt = rng.weights(k * k * (cx + ch) * 4 * ch, false);
        let (zp_x, zp_h) = (rng.zero_point(), rng.zero_point());
        let tx = 8000.0 / (74.0 * 73.0 * ((k * k * cx) as f64).sqrt());
        let th = 8000.0 / (74.0 * 73.0 * ((k * k * ch) as f64).sqrt());
        let mut params = Vec::new();
        for _ in 0..4 * ch {
            let (mx, mh) = (rng.mult(tx), rng.mult(th));
            params.extend_from_slice(&[rng.range(-100_000, 100_000) as i32, mx.m, mx.shift, rng.range(-100_000, 100_000) as i32, mh.m, mh.shift]);
        }
        let kexp = rng.range(9, 14) as i32;
        let mo = Multiplier::from_real(2f64.powi(-30) / (1.0 / 100.0)).unwrap();
        params.extend_from_slice(&[mo.m, mo.shift, kexp, 0, 0, 0]);
        assert_eq!(params.len(), (4 * ch + 1) * LSTM_PARAMS);
        let src = QSource { data: &x, channels: cx, zero_point: zp_x };
        let run = |kern: &Int8Kernels| {
            let (mut hh, mut cc, mut gg) = (h0.clone(), c0.clone(), vec![0x5555i16; 4 * h * w * ch]);
            let stats = calls::conv_lstm(kern, src, &mut hh, zp_h, &mut cc, ch, (h, w), k, &wt, &params, &mut gg).unwrap();
            (hh, cc, gg, stats)
        };
        let want = run(&Int8Kernels::SCALAR);
        for t in &tiers {
            let got = run(t);
            assert!(got == want, "case {case}: tier {} differs from scalar: {h}x{w} x {cx} + h {ch}, k {k}, zp {zp_x}/{zp_h}", t.tier());
        }
        // The gate conv with packed weights, in two bands of rows, on every tier.
        let shape = PackShape::new(k, 4 * ch, &[cx, ch]).unwrap();
        let mut packed = vec![0i8; shape.bytes().unwrap()];
        pack_into(&shape, &wt, &mut packed).unwrap();
        let hsrc = QSource { data: &h0, channels: ch, zero_point: zp_h };
        let mut want_g = vec![0i16; 4 * h * w * ch];
        calls::gate_rows(&Int8Kernels::SCALAR, src, hsrc, (h, w), k, &wt, None, &params, 0, &mut want_g).unwrap();
        let r = rng.below(h + 1);
        for t in std::iter::once(&Int8Kernels::SCALAR).chain(&tiers) {
            let mut got = vec![0x5555i16; 4 * h * w * ch];
            let (a, b) = got.split_at_mut(r * w * 4 * ch);
            calls::gate_rows(t, src, hsrc, (h, w), k, &wt, Some(&packed), &params, 0, a).unwrap();
            calls::gate_rows(t, src, hsrc, (h, w), k, &wt, Some(&packed), &params, r, b).unwrap();
            assert!(got == want_g, "case {case}: tier {} with packed weights differs from scalar: {h}x{w} x {cx} + h {ch}, k {k}, bands at {r}", t.tier());
        }
    }
}

#[test]
fn disparity_tiers_match_scalar() {
    let tiers = tiers();
    let mut rng = Rng::xorshift(77);
    for case in 0..150 {
        let (h, w) = (rng.range(1, 10) as usize, rng.pick(&[1usize, 2, 5, 16, 17, 40]));
        let cin = rng.pick(&[1usize, 3, 4, 8, 16, 19, 32]);
        let k = rng.pick(&[1usize, 3, 5, 7]);
        let x = rng.acts(h * w * cin);
        let wt = rng.weights(k * k * cin, false);
        let m = rng.mult(20000.0 / (74.0 * 73.0 * ((k * k * cin) as f64).sqrt()));
        let params = [rng.range(-100_000, 100_000) as i32, m.m, m.shift];
        let src = QSource { data: &x, channels: cin, zero_point: rng.zero_point() };
        let mut want = vec![0i16; h * w];
        calls::disparity_head(&Int8Kernels::SCALAR, src, (h, w), k, &wt, &params, &mut want).unwrap();
        for t in &tiers {
            let mut got = vec![0x5555i16; h * w];
            calls::disparity_head(t, src, (h, w), k, &wt, &params, &mut got).unwrap();
            assert_eq!(got, want, "case {case}: tier {} {h}x{w}x{cin} k{k}", t.tier());
        }
    }
}

#[test]
fn tiers_check_shapes_like_scalar() {
    let tiers = tiers();
    let g = ConvGeometry { in_hw: (2, 2), out_hw: (2, 2), kernel: 3, stride: 1, pad: 1, cout: 1, act: Activation::None };
    let x = [0i8; 4];
    let src = |d| QSource { data: d, channels: 1, zero_point: 0 };
    for t in tiers.iter().chain([&Int8Kernels::SCALAR]) {
        let mut out = [0i8; 4];
        assert!(calls::conv2d(t, src(&x[..3]), &g, false, &[0; 9], &[0; 5], 0, &mut out).is_err());
        assert!(calls::conv2d(t, src(&x), &g, false, &[0; 9], &[0; 4], 0, &mut out).is_err());
        assert!(calls::conv2d(t, src(&x), &g, false, &[0; 8], &[0; 5], 0, &mut out).is_err());
        assert!(calls::conv2d(t, src(&x), &g, false, &[0; 9], &[0; 5], 0, &mut out[..3]).is_err());
        let sig = ConvGeometry { act: Activation::Sigmoid, ..g };
        assert!(calls::conv2d(t, src(&x), &sig, false, &[0; 9], &[0; 5], 0, &mut out).is_err());
        let zero_stride = ConvGeometry { stride: 0, ..g };
        assert!(calls::conv2d(t, src(&x), &zero_stride, false, &[0; 9], &[0; 5], 0, &mut out).is_err());
        // A zero point outside int8 is not in the contract, but must give the reference's bits.
        let mut want = [0i8; 4];
        let wild = QSource { data: &x, channels: 1, zero_point: 300 };
        calls::conv2d(&Int8Kernels::SCALAR, wild, &g, false, &[1; 9], &[0, 1 << 30, -10, 0, 0], 0, &mut want).unwrap();
        calls::conv2d(t, wild, &g, false, &[1; 9], &[0, 1 << 30, -10, 0, 0], 0, &mut out).unwrap();
        assert_eq!(out, want);
        let (mut hh, mut cc, mut gg) = ([0i8; 4], [0i16; 4], [0i16; 16]);
        assert!(calls::conv_lstm(t, src(&x), &mut hh, 0, &mut cc, 1, (2, 2), 3, &[0; 18 * 4], &[0; 30], &mut gg).is_err());
        assert!(calls::disparity_head(t, src(&x), (2, 2), 3, &[0; 9], &[0; 2], &mut [0; 4]).is_err());
        assert!(calls::disparity_head(t, src(&x), (2, 2), 3, &[0; 9], &[0; 3], &mut [0; 3]).is_err());
    }
}

/// Accumulators outside i32 and invalid multipliers (both outside the quantizer's guarantees) take
/// the reference's output step inside the fast tiers; the bits must still be the reference's.
#[test]
fn output_steps_outside_the_fast_path() {
    let tiers = tiers();
    let mut rng = Rng::xorshift(4242);
    for case in 0..120 {
        let c = random_conv(&mut rng);
        let x = rng.acts(c.h * c.w * c.cin);
        let wt = rng.weights(c.k * c.k * c.cin * c.cout, false);
        let mut params = conv_params(&mut rng, c.cout, 1e-6);
        for row in params.chunks_exact_mut(CONV_PARAMS) {
            match rng.below(4) {
                0 => row[0] = i32::MAX - rng.range(0, 1000) as i32,
                1 => row[0] = i32::MIN + rng.range(0, 1000) as i32,
                2 if rng.below(4) == 0 => row[1] = rng.range(1, 1 << 29) as i32, // an invalid M
                _ => {}
            }
        }
        let act = rng.pick(&[Activation::None, Activation::Relu, Activation::LeakyRelu(0.1)]);
        let g = ConvGeometry { in_hw: (c.h, c.w), out_hw: c.out_hw, kernel: c.k, stride: c.s, pad: c.p, cout: c.cout, act };
        let src = QSource { data: &x, channels: c.cin, zero_point: rng.zero_point() };
        let zp_y = rng.zero_point();
        let n = c.out_hw.0 * c.out_hw.1 * c.cout;
        let mut want = vec![0i8; n];
        calls::conv2d(&Int8Kernels::SCALAR, src, &g, c.transposed, &wt, &params, zp_y, &mut want).unwrap();
        for t in &tiers {
            let mut got = vec![0i8; n];
            calls::conv2d(t, src, &g, c.transposed, &wt, &params, zp_y, &mut got).unwrap();
            assert!(got == want, "case {case}: tier {} differs from scalar", t.tier());
        }
    }
    // ConvLSTM gates with biases at the ends of i32.
    for case in 0..60 {
        let (h, w, cx, ch, k) = (rng.range(1, 5) as usize, rng.range(1, 7) as usize, rng.range(1, 20) as usize, rng.range(1, 12) as usize, rng.pick(&[1usize, 3]));
        let x = rng.acts(h * w * cx);
        let h0 = rng.acts(h * w * ch);
        let c0: Vec<i16> = (0..h * w * ch).map(|_| rng.next_u64() as i16).collect();
        let wt = rng.weights(k * k * (cx + ch) * 4 * ch, false);
        let mut params = Vec::new();
        for _ in 0..4 * ch {
            let (mx, mh) = (rng.mult(1e-4), rng.mult(1e-4));
            let big = |r: &mut Rng| if r.below(2) == 0 { i32::MAX - r.range(0, 100) as i32 } else { i32::MIN + r.range(0, 100) as i32 };
            // The x part's or the h part's bias at an end of i32 (each fails the fast output step alone).
            let (bx, bh) = if rng.below(2) == 0 { (big(&mut rng), rng.range(-1000, 1000) as i32) } else { (rng.range(-1000, 1000) as i32, big(&mut rng)) };
            params.extend_from_slice(&[bx, mx.m, mx.shift, bh, mh.m, mh.shift]);
        }
        let mo = Multiplier::from_real(2f64.powi(-30) * 100.0).unwrap();
        params.extend_from_slice(&[mo.m, mo.shift, 12, 0, 0, 0]);
        let src = QSource { data: &x, channels: cx, zero_point: rng.zero_point() };
        let zp_h = rng.zero_point();
        let run = |kern: &Int8Kernels| {
            let (mut hh, mut cc, mut gg) = (h0.clone(), c0.clone(), vec![0i16; 4 * h * w * ch]);
            let stats = calls::conv_lstm(kern, src, &mut hh, zp_h, &mut cc, ch, (h, w), k, &wt, &params, &mut gg).unwrap();
            (hh, cc, gg, stats)
        };
        let want = run(&Int8Kernels::SCALAR);
        for t in &tiers {
            assert!(run(t) == want, "lstm case {case}: tier {} differs from scalar", t.tier());
        }
    }
}

#[test]
fn concat_tiers_match_scalar() {
    let tiers = tiers();
    let mut rng = Rng::xorshift(31337);
    for case in 0..300 {
        let pixels = rng.range(0, 40) as usize;
        let (ca, cb) = (rng.range(0, 20) as usize, rng.range(0, 20) as usize);
        let a = rng.acts(pixels * ca);
        let b = rng.acts(pixels * cb);
        let (ma, mb) = (rng.mult(0.7), rng.mult(1.3));
        let mut params = [ma.m, ma.shift, mb.m, mb.shift];
        match rng.below(4) {
            0 => params[..2].copy_from_slice(&[1 << 30, 1]), // exactly 1: a copy
            1 => params[2] = 5,                                // invalid: the reference maps it to 0
            _ => {}
        }
        let (sa, sb) = (QSource { data: &a, channels: ca, zero_point: rng.zero_point() }, QSource { data: &b, channels: cb, zero_point: rng.zero_point() });
        let zp = rng.zero_point();
        let mut want = vec![0i8; pixels * (ca + cb)];
        (Int8Kernels::SCALAR.concat)(sa, sb, pixels, &params, zp, &mut want).unwrap();
        for t in &tiers {
            let mut got = vec![0x55u8 as i8; want.len()];
            (t.concat)(sa, sb, pixels, &params, zp, &mut got).unwrap();
            assert!(got == want, "case {case}: tier {} concat differs", t.tier());
            assert!((t.concat)(sa, sb, pixels + 1, &params, zp, &mut got).is_err() || pixels * (ca + cb) == 0 && ca + cb == 0);
        }
    }
}

/// Geometries the network does not use but the kernels' contract allows: transposed convs with
/// kernels 1, 2, 4, 5, 7 and strides 2 and 3 (parity classes that list no tap at all), convs with
/// even kernels, stride 3 and padding other than K / 2.
#[test]
fn conv_tiers_match_scalar_on_other_geometries() {
    let tiers = tiers();
    let mut rng = Rng::xorshift(0x5EED_F0DD);
    let geoms = [(1usize, 2usize, 0usize, true), (2, 2, 0, true), (4, 2, 1, true), (5, 2, 2, true), (3, 3, 1, true), (5, 3, 0, true), (7, 2, 3, true), (2, 1, 0, false), (4, 3, 1, false), (7, 3, 2, false), (5, 2, 0, false)];
    for case in 0..120 {
        let (k, s, p, transposed) = rng.pick(&geoms);
        let h = rng.range(1, 9) as usize;
        let w = rng.pick(&[1usize, 2, 3, 5, 8, 13, 20]);
        let cin = rng.pick(&[1usize, 3, 4, 5, 16, 17, 33]);
        let cout = rng.pick(&[1usize, 3, 16, 17, 31, 40]);
        let c = if transposed {
            let max = |n: usize| ((n - 1) * s + k + (s - 1)).saturating_sub(2 * p).max(1);
            let out_hw = (rng.range(1, max(h) as i64) as usize, rng.range(1, max(w) as i64) as usize);
            ConvCase { h, w, cin, cout, k, s, p, transposed, out_hw }
        } else {
            let (h, w) = (h.max(k), w.max(k));
            let out = |n: usize| (n + 2 * p - k) / s + 1;
            ConvCase { h, w, cin, cout, k, s, p, transposed, out_hw: (out(h), out(w)) }
        };
        run_conv_case(&mut rng, &c, &tiers, &format!("geometry case {case} (k{k} s{s} p{p} transposed {transposed})"));
    }
}
