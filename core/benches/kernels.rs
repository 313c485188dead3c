//! int8 conv kernel throughput per tier on representative layer shapes, next to the measured peak
//! of the instruction each tier is built on (a register-only loop of `vpdpbusd` for AVX-512 VNNI,
//! `vpmaddwd` + `vpaddd` for AVX2, `tdpbssd` on 16 x 64-byte tiles for AMX, `sdot` for NEON).
//! Median of repeated runs after a warm-up, one thread.
//!
//!     cargo bench -p dsn-core --bench kernels [-- REPS]

use std::time::Instant;

use dsn_blob::Rng;
use dsn_core::kernels::conv::ConvGeometry;
use dsn_core::kernels::int8::{Multiplier, QSource, CONV_PARAMS};
use dsn_core::{Activation, Int8Kernels, Tier};

#[path = "../tests/support/calls.rs"]
mod calls;

struct Shape {
    name: &'static str,
    hw: (usize, usize),
    cin: usize,
    cout: usize,
    k: usize,
    s: usize,
    transposed: bool,
}

const SHAPES: [Shape; 6] = [
    Shape { name: "48x64x128->128 3x3", hw: (48, 64), cin: 128, cout: 128, k: 3, s: 1, transposed: false },
    Shape { name: "24x32x256->256 3x3", hw: (24, 32), cin: 256, cout: 256, k: 3, s: 1, transposed: false },
    Shape { name: "96x128x32->32 3x3", hw: (96, 128), cin: 32, cout: 32, k: 3, s: 1, transposed: false },
    Shape { name: "192x256x3->16 7x7 s2", hw: (192, 256), cin: 3, cout: 16, k: 7, s: 2, transposed: false },
    Shape { name: "96x128x16->32 5x5 s2", hw: (96, 128), cin: 16, cout: 32, k: 5, s: 2, transposed: false },
    Shape { name: "24x32x128->64 3x3 T2", hw: (24, 32), cin: 128, cout: 64, k: 3, s: 2, transposed: true },
];

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[cfg(not(any(target_arch = "x86_64", target_arch = "aarch64")))]
fn peak_gmacs(_tier: Tier) -> Option<f64> {
    None
}

#[cfg(any(target_arch = "x86_64", target_arch = "aarch64"))]
fn peak_gmacs(tier: Tier) -> Option<f64> {
    #[cfg(target_arch = "x86_64")]
    use dsn_core::kernels::x86::peak::peak_macs;
    #[cfg(target_arch = "aarch64")]
    use dsn_core::kernels::aarch64::peak::peak_macs;
    let iters = 2_000_000u64;
    peak_macs(tier, iters / 10)?;
    let runs: Vec<f64> = (0..7)
        .map(|_| {
            let t = Instant::now();
            let macs = peak_macs(tier, iters).unwrap_or(0);
            macs as f64 / t.elapsed().as_secs_f64() / 1e9
        })
        .collect();
    Some(median(runs))
}

fn main() {
    let reps: usize = std::env::args().skip(1).find_map(|a| a.parse().ok()).unwrap_or(7);
    let tiers: Vec<Tier> = Tier::ALL.into_iter().filter(|t| t.available()).collect();
    println!("int8 conv kernels, GMAC/s (median of {reps}); tiers on this CPU: {:?}", tiers.iter().map(|t| t.name()).collect::<Vec<_>>());
    println!();
    print!("{:<24} {:>8}", "layer", "MMAC");
    for t in &tiers {
        print!(" {:>11}", t.name());
    }
    println!();
    let mut rng = Rng::xorshift(0x1234_5678_9abc_def0);
    let mut next = move || rng.next_u64();
    for sh in &SHAPES {
        let (h, w) = sh.hw;
        let out_hw = if sh.transposed { (h * sh.s, w * sh.s) } else { ((h + 2 * (sh.k / 2) - sh.k) / sh.s + 1, (w + 2 * (sh.k / 2) - sh.k) / sh.s + 1) };
        let x: Vec<i8> = (0..h * w * sh.cin).map(|_| next() as i8).collect();
        let wt: Vec<i8> = (0..sh.k * sh.k * sh.cin * sh.cout).map(|_| ((next() % 255) as i32 - 127) as i8).collect();
        let m = Multiplier::from_real(40.0 / (74.0 * 73.0 * ((sh.k * sh.k * sh.cin) as f64).sqrt())).unwrap();
        let params: Vec<i32> = (0..sh.cout).flat_map(|_| [(next() % 1000) as i32, m.m, m.shift, m.m, m.shift]).collect();
        assert_eq!(params.len(), sh.cout * CONV_PARAMS);
        let g = ConvGeometry { in_hw: sh.hw, out_hw, kernel: sh.k, stride: sh.s, pad: if sh.transposed { 1 } else { sh.k / 2 }, cout: sh.cout, act: Activation::Relu };
        let src = QSource { data: &x, channels: sh.cin, zero_point: -3 };
        // MACs as Model::layer_macs counts them (transposed: input pixels x K x K x Cin x Cout).
        let px = if sh.transposed { h * w } else { out_hw.0 * out_hw.1 };
        let macs = (px * sh.k * sh.k * sh.cin * sh.cout) as f64;
        print!("{:<24} {:>8.1}", sh.name, macs / 1e6);
        let mut reference: Option<Vec<i8>> = None;
        for &t in &tiers {
            let kern = Int8Kernels::for_tier(t).unwrap();
            let mut out = vec![0i8; out_hw.0 * out_hw.1 * sh.cout];
            let reps = if t == Tier::Scalar { reps.min(3) } else { reps };
            calls::conv2d(&kern, src, &g, sh.transposed, &wt, &params, 5, &mut out).unwrap();
            let times: Vec<f64> = (0..reps)
                .map(|_| {
                    let t0 = Instant::now();
                    calls::conv2d(&kern, src, &g, sh.transposed, &wt, &params, 5, &mut out).unwrap();
                    t0.elapsed().as_secs_f64()
                })
                .collect();
            match &reference {
                None => reference = Some(out.clone()),
                Some(r) => assert!(std::env::var("NOCHECK").is_ok() || r == &out, "tier {t} differs from scalar on {}", sh.name),
            }
            print!(" {:>11.2}", macs / median(times) / 1e9);
        }
        println!();
    }
    println!();
    println!("peak of the tier's multiply-add instruction (register-only loop), GMAC/s:");
    for &t in &tiers {
        match peak_gmacs(t) {
            Some(p) => println!("  {:<11} {p:>8.1}", t.name()),
            None => println!("  {:<11} {:>8}", t.name(), "-"),
        }
    }
}
