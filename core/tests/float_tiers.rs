//! Every float kernel tier this host runs returns the scalar reference's bits (`to_bits` equality),
//! f32 and f16, on random shapes chosen to hit every tail: Cin and Cout 1..70 (not multiples of 16),
//! kernels 1, 3, 5, 7, stride 1 and 2, every padding, transposed convs with crops, two sources (the
//! ConvLSTM gate conv), every activation, and values that include -0.0, +-0.0 biases (a skipped tap
//! must not turn -0.0 into +0.0), subnormals, infinities and values near the f16 limits. Then the
//! committed tiny f32 and f16 networks run 5 frames on the scalar tier and on every other tier, on
//! the calling thread and (a tier with float kernels of its own) split into bands on 3 worker threads, and the outputs and the state must
//! be the same bytes. Every conv case also runs in bands of random height (`y0` and a part of the
//! output), as the executor's split does.
//!
//! A tier with float kernels the CPU should have is not skipped: when `/proc/cpuinfo` lists AVX-512
//! F, BW, VL, VNNI and F16C, the AVX-512 tiers must carry the fast float kernels; when it lists AVX2
//! and F16C, the AVX2 tier must carry its own.

use dsn_blob::Rng;
use dsn_core::kernels::conv::{ConvGeometry, Source};
use dsn_core::kernels::f16;
use dsn_core::kernels::lstm;
use dsn_core::kernels::tier::{Conv2dF, ConvTranspose2dF};
use dsn_core::kernels::FloatElem;
use dsn_core::pool::WorkerPool;
use dsn_core::{Activation, FloatKernels, Parallel, Sequential, Tier};

mod support;

/// The float cases' draws on the shared generator (xorshift64, `Rng::xorshift`).
trait Draw {
    /// A uniform value in [-1, 1).
    fn signed(&mut self) -> f32;
    /// Values of a kind: 0 plain in [-2, 2], 1 mostly +-0.0, 2 near the f16 limits (large,
    /// subnormal, infinities), 3 a mix.
    fn value(&mut self, kind: usize) -> f32;
    /// `n` values of `kind` ([`Draw::value`]) in `T`.
    fn vec<T: FloatElem>(&mut self, n: usize, kind: usize) -> Vec<T>;
    /// A fused activation; none one time in three.
    fn act(&mut self) -> Activation;
}

impl Draw for Rng {
    fn signed(&mut self) -> f32 {
        self.unit() * 2.0 - 1.0
    }
    fn value(&mut self, kind: usize) -> f32 {
        let special = [-0.0f32, 0.0, 65504.0, -65504.0, 6.0e-8, -6.0e-8, 6.1e-5, -1.0e-5, 1.0, -1.0, 60000.0, f32::INFINITY, f32::NEG_INFINITY];
        match kind {
            0 => 2.0 * self.signed(),
            1 => {
                if self.below(5) == 0 {
                    self.signed()
                } else {
                    self.pick(&[-0.0f32, 0.0, -0.0])
                }
            }
            2 => {
                if self.below(3) == 0 {
                    self.pick(&special[..special.len() - 2])
                } else {
                    self.signed() * self.pick(&[1.0f32, 300.0, 1.0e-4, 65000.0])
                }
            }
            _ => {
                if self.below(6) == 0 {
                    self.pick(&special)
                } else {
                    self.signed() * 3.0
                }
            }
        }
    }
    fn vec<T: FloatElem>(&mut self, n: usize, kind: usize) -> Vec<T> {
        (0..n).map(|_| T::narrow(self.value(kind))).collect()
    }
    fn act(&mut self) -> Activation {
        match self.below(6) {
            0 => Activation::Relu,
            1 => Activation::LeakyRelu(self.pick(&[0.1f32, 0.2, -0.5])),
            2 => Activation::Sigmoid,
            3 => Activation::Tanh,
            _ => Activation::None,
        }
    }
}

/// The float tables of every available tier but the reference; fails when the CPU has AVX-512 and
/// F16C but an AVX-512 tier lacks the fast float kernels, or AVX2 and F16C but the AVX2 tier lacks
/// its own.
fn tiers() -> Vec<FloatKernels> {
    let flags = support::cpuinfo_flags();
    let has = |f: &str| flags.iter().any(|x| x == f);
    let fast_expected = ["avx512f", "avx512bw", "avx512vl", "avx512vbmi", "avx512_vnni", "f16c"].iter().all(|f| has(f));
    if fast_expected {
        assert!(Tier::Avx512Vnni.available(), "avx512vnni expected (cpuinfo)");
    }
    let avx2_expected = ["avx2", "f16c"].iter().all(|f| has(f));
    if avx2_expected {
        assert!(Tier::Avx2.available(), "avx2 expected (cpuinfo)");
    }
    let out: Vec<FloatKernels> = Tier::ALL.into_iter().filter(|t| t.available() && *t != Tier::Scalar).map(|t| FloatKernels::for_tier(t).unwrap()).collect();
    for k in &out {
        if fast_expected && matches!(k.tier(), Tier::Avx512Vnni | Tier::Amx) {
            assert!(!k.is_reference(), "tier {} should carry the AVX-512 float kernels", k.tier());
        }
        if avx2_expected && k.tier() == Tier::Avx2 {
            assert!(!k.is_reference(), "tier avx2 should carry the AVX2 float kernels");
        }
        if k.tier() == Tier::NeonDot {
            assert!(!k.is_reference(), "tier neondot should carry the NEON float kernels");
        }
    }
    assert!(FloatKernels::for_tier(Tier::Scalar).unwrap().is_reference());
    println!("float tiers compared with scalar: {:?}", out.iter().map(|k| (k.tier().name(), !k.is_reference())).collect::<Vec<_>>());
    out
}

trait Pick: FloatElem {
    fn conv(k: &FloatKernels) -> Conv2dF<Self>;
    fn convt(k: &FloatKernels) -> ConvTranspose2dF<Self>;
    fn bits(v: Self) -> u32;
}
impl Pick for f32 {
    fn conv(k: &FloatKernels) -> Conv2dF<f32> {
        k.conv2d_f32
    }
    fn convt(k: &FloatKernels) -> ConvTranspose2dF<f32> {
        k.conv_transpose2d_f32
    }
    fn bits(v: f32) -> u32 {
        v.to_bits()
    }
}
impl Pick for f16 {
    fn conv(k: &FloatKernels) -> Conv2dF<f16> {
        k.conv2d_f16
    }
    fn convt(k: &FloatKernels) -> ConvTranspose2dF<f16> {
        k.conv_transpose2d_f16
    }
    fn bits(v: f16) -> u32 {
        v.to_bits() as u32
    }
}

fn same<T: Pick>(a: &[T], b: &[T]) -> Option<usize> {
    a.iter().zip(b).position(|(x, y)| T::bits(*x) != T::bits(*y))
}

/// One random case on every tier; returns a label when it ran.
fn case<T: Pick>(rng: &mut Rng, tiers: &[FloatKernels], n: usize) {
    let transposed = rng.below(4) == 0;
    let two = !transposed && rng.below(3) == 0;
    let h = 1 + rng.below(9);
    let w = rng.pick(&[1usize, 2, 3, 5, 6, 7, 8, 11, 13, 17]);
    let c0 = 1 + rng.below(if two { 40 } else { 70 });
    let c1 = if two { 1 + rng.below(35) } else { 0 };
    let cin = c0 + c1;
    let cout = if rng.below(3) == 0 { rng.pick(&[1usize, 15, 16, 17, 31, 32, 33, 48, 63, 64, 65, 70]) } else { 1 + rng.below(70) };
    let (k, s, p, out_hw) = if transposed {
        let k = rng.pick(&[1usize, 2, 3, 4, 5]);
        let s = rng.pick(&[1usize, 2, 2]);
        let p = rng.below(k);
        let full = |n: usize| ((n - 1) * s + k).saturating_sub(2 * p).max(1) + s - 1;
        (k, s, p, (1 + rng.below(full(h)), 1 + rng.below(full(w))))
    } else {
        let k = rng.pick(&[1usize, 3, 3, 5, 7]);
        let s = rng.pick(&[1usize, 2]);
        let p = rng.pick(&[k / 2, k / 2, 0, k.saturating_sub(1)]);
        let out = |n: usize| (n + 2 * p).saturating_sub(k) / s + 1;
        (k, s, p, (out(h), out(w)))
    };
    let kinds = [rng.below(4), rng.below(4), rng.below(4)];
    let act = rng.act();
    let g = ConvGeometry { in_hw: (h, w), out_hw, kernel: k, stride: s, pad: p, cout, act };
    let xa: Vec<T> = rng.vec(h * w * c0, kinds[0]);
    let xb: Vec<T> = rng.vec(h * w * c1, kinds[0]);
    let wt: Vec<T> = rng.vec(k * k * cin * cout, kinds[1]);
    let bias: Vec<f32> = (0..cout).map(|_| if kinds[2] == 1 { rng.pick(&[-0.0f32, 0.0, -0.0]) } else { T::narrow(rng.value(kinds[2])).widen() }).collect();
    let len = out_hw.0 * out_hw.1 * cout;
    let row = out_hw.1 * cout;
    // Each tier runs `band` rows at a time, as the executor's bands do.
    let band = 1 + rng.below(out_hw.0);
    let run = |kern: &FloatKernels, band: usize| -> Vec<T> {
        let mut out = vec![T::narrow(12345.0); len];
        for (b, part) in out.chunks_mut(band * row).enumerate() {
            let y0 = b * band;
            if transposed {
                T::convt(kern)(Source { data: &xa, channels: c0 }, &g, &wt, &bias, y0, part).unwrap();
            } else if two {
                T::conv(kern)(&[Source { data: &xa, channels: c0 }, Source { data: &xb, channels: c1 }], &g, &wt, &bias, y0, part).unwrap();
            } else {
                T::conv(kern)(&[Source { data: &xa, channels: c0 }], &g, &wt, &bias, y0, part).unwrap();
            }
        }
        out
    };
    let want = run(&FloatKernels::SCALAR, out_hw.0);
    // The band height is drawn from 1 to Ho, so some cases run each tier whole.
    for kern in tiers.iter().chain([&FloatKernels::SCALAR]) {
        let got = run(kern, band);
        if let Some(i) = same(&got, &want) {
            panic!(
                "case {n} ({}): tier {} in bands of {band} rows differs at {i}: {} vs {} (h{h} w{w} cin {c0}+{c1} cout {cout} k{k} s{s} p{p} out {out_hw:?} transposed {transposed} act {act:?} kinds {kinds:?})",
                core::any::type_name::<T>(),
                kern.tier(),
                got[i].widen(),
                want[i].widen()
            );
        }
    }
}

#[test]
fn float_convs_match_scalar_f32() {
    let tiers = tiers();
    let mut rng = Rng::xorshift(0x1234_5678_9abc_def1);
    for n in 0..600 {
        case::<f32>(&mut rng, &tiers, n);
    }
}

#[test]
fn float_convs_match_scalar_f16() {
    let tiers = tiers();
    let mut rng = Rng::xorshift(0x0fed_cba9_8765_4321);
    for n in 0..600 {
        case::<f16>(&mut rng, &tiers, n);
    }
}

/// A skipped tap must not be added as +0.0: bias -0.0, every product -0.0 or skipped, so the
/// reference keeps -0.0 at the borders.
#[test]
fn negative_zero_survives_skipped_taps() {
    let tiers = tiers();
    let (h, w, cin, cout) = (4, 9, 3, 20);
    let g = ConvGeometry { in_hw: (h, w), out_hw: (h, w), kernel: 3, stride: 1, pad: 1, cout, act: Activation::None };
    let x = vec![f16::from_f32(-0.0); h * w * cin];
    let wt = vec![f16::from_f32(0.0); 9 * cin * cout];
    let bias = vec![-0.0f32; cout];
    let mut want = vec![f16::ZERO; h * w * cout];
    (FloatKernels::SCALAR.conv2d_f16)(&[Source { data: &x, channels: cin }], &g, &wt, &bias, 0, &mut want).unwrap();
    assert!(want.iter().all(|v| v.to_bits() == 0x8000), "the reference keeps -0.0");
    for k in &tiers {
        let mut got = vec![f16::ZERO; h * w * cout];
        (k.conv2d_f16)(&[Source { data: &x, channels: cin }], &g, &wt, &bias, 0, &mut got).unwrap();
        assert_eq!(same(&got, &want), None, "tier {}", k.tier());
    }
}

/// Wrong lengths are errors on every tier, as on the reference.
#[test]
fn shapes_are_checked_like_scalar() {
    let tiers = tiers();
    let g = ConvGeometry { in_hw: (2, 2), out_hw: (2, 2), kernel: 3, stride: 1, pad: 1, cout: 17, act: Activation::None };
    let x = [0f32; 4];
    let wt = vec![0f32; 9 * 17];
    let b = [0f32; 17];
    for k in tiers.iter().chain([&FloatKernels::SCALAR]) {
        let mut out = vec![0f32; 4 * 17];
        let src = [Source { data: &x[..], channels: 1 }];
        assert!((k.conv2d_f32)(&[Source { data: &x[..3], channels: 1 }], &g, &wt, &b, 0, &mut out).is_err());
        assert!((k.conv2d_f32)(&src, &g, &wt[1..], &b, 0, &mut out).is_err());
        assert!((k.conv2d_f32)(&src, &g, &wt, &b[1..], 0, &mut out).is_err());
        assert!((k.conv2d_f32)(&src, &g, &wt, &b, 0, &mut out[1..]).is_err());
        assert!((k.conv_transpose2d_f32)(src[0], &g, &wt, &b, 0, &mut out[1..]).is_err());
        assert!((k.conv2d_f32)(&src, &g, &wt, &b, 0, &mut out).is_ok());
        // Bands: whole rows inside the output only.
        assert!((k.conv2d_f32)(&src, &g, &wt, &b, 1, &mut out[..2 * 17]).is_ok());
        assert!((k.conv_transpose2d_f32)(src[0], &g, &wt, &b, 1, &mut out[..2 * 17]).is_ok());
        assert!((k.conv2d_f32)(&src, &g, &wt, &b, 1, &mut out).is_err());
        assert!((k.conv2d_f32)(&src, &g, &wt, &b, 2, &mut out[..2 * 17 + 1]).is_err());
        assert!((k.conv_transpose2d_f32)(src[0], &g, &wt, &b, usize::MAX, &mut out[..17]).is_err());
        assert!((k.conv2d_f32)(&src, &g, &wt, &b, usize::MAX, &mut out[..17]).is_err());
        let g0 = ConvGeometry { stride: 0, ..g };
        assert!((k.conv2d_f32)(&src, &g0, &wt, &b, 0, &mut out).is_err());
        assert!((k.conv_transpose2d_f32)(src[0], &g0, &wt, &b, 0, &mut out).is_err());
    }
}

/// The ConvLSTM step with a tier's gate conv equals the reference step.
#[test]
fn conv_lstm_with_tier_gate_conv_matches() {
    let tiers = tiers();
    let mut rng = Rng::xorshift(77);
    for (hw, cx, ch, k) in [((5, 7), 3, 17, 3), ((4, 4), 20, 8, 3), ((3, 6), 1, 16, 1), ((6, 3), 9, 5, 5)] {
        let p = hw.0 * hw.1;
        let x: Vec<f16> = rng.vec(p * cx, 0);
        let h0: Vec<f16> = rng.vec(p * ch, 0);
        let c0: Vec<f16> = rng.vec(p * ch, 0);
        let wt: Vec<f16> = rng.vec(k * k * (cx + ch) * 4 * ch, 0);
        let bias: Vec<f32> = (0..4 * ch).map(|_| rng.signed()).collect();
        let step = |conv: Conv2dF<f16>| {
            let (mut h, mut c, mut gates) = (h0.clone(), c0.clone(), vec![f16::ZERO; 4 * p * ch]);
            lstm::conv_lstm_with(conv, &x, cx, &mut h, &mut c, ch, hw, k, &wt, &bias, &mut gates).unwrap();
            (h, c, gates)
        };
        let want = step(FloatKernels::SCALAR.conv2d_f16);
        for kern in &tiers {
            let got = step(kern.conv2d_f16);
            assert!(same(&got.0, &want.0).is_none() && same(&got.1, &want.1).is_none() && same(&got.2, &want.2).is_none(), "tier {}", kern.tier());
        }
    }
}

/// Each tier with float kernels of its own on the calling thread and split into bands on 3
/// workers, the other tiers on the calling thread (they run the references, whose bands the conv
/// cases above check at every band height).
#[test]
fn tiny_f32_and_f16_networks_match_scalar_on_every_tier_and_part_count() {
    let _ = tiers();
    let pool = WorkerPool::new(3);
    for blob in ["tiny.dsn", "tiny-f16.dsn"] {
        let want = support::run_frames(blob, 5, Tier::Scalar);
        for t in Tier::ALL.into_iter().filter(|t| t.available() && *t != Tier::Scalar) {
            let own = FloatKernels::for_tier(t).is_ok_and(|k| !k.is_reference());
            let pars: [&dyn Parallel; 2] = [&Sequential, &pool];
            for par in pars {
                if !own && par.parts() > 1 {
                    continue;
                }
                let got = support::run_frames_with(blob, 5, t, par);
                for (f, (a, b)) in got.iter().zip(&want).enumerate() {
                    assert!(a == b, "{blob}: tier {t} in {} parts differs from scalar at frame {f}", par.parts());
                }
            }
        }
    }
}
