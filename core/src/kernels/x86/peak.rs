//! Register-only throughput probes of the multiply-add instruction each x86 tier's int8 kernels are
//! built on, so benchmarks can print a kernel's rate next to the machine's peak for that
//! instruction: `vpdpbusd` on zmm (AVX-512 VNNI, 64 int8 MACs each) and `vpmaddwd` + `vpaddd` on
//! ymm (AVX2, 16 MACs per pair), and `tdpbssd` on 16 x 64-byte tiles (AMX-INT8, 16 * 16 * 64 =
//! 16384 MACs each). Many independent accumulators hide the latency; nothing touches memory inside
//! the loop.
#![allow(unsafe_code)]

use core::hint::black_box;

use crate::kernels::tier::Tier;

/// Independent `tdpbssd` accumulator tiles in the AMX probe (tmm0..5; tmm6, tmm7 the operands).
const AMX_CHAINS: u64 = 6;
/// Independent `vpdpbusd` chains in the VNNI probe.
const VNNI_CHAINS: u64 = 16;
/// `vpmaddwd` + `vpaddd` pairs per iteration in the AVX2 probe.
const AVX2_PAIRS: u64 = 12;

/// # Safety
/// The CPU runs AVX-512 F and VNNI; `iters >= 1`.
#[target_feature(enable = "avx512f,avx512vnni")]
unsafe fn vnni_loop(iters: u64) {
    // SAFETY: register-only arithmetic on zmm0..zmm17 (declared clobbered) and a counter; the
    // caller guarantees the instructions exist and iters >= 1 (so the count-down ends).
    unsafe {
        core::arch::asm!(
            "vpxord zmm16, zmm16, zmm16",
            "vpternlogd zmm17, zmm17, zmm17, 0xff",
            "2:",
            "vpdpbusd zmm0, zmm16, zmm17",
            "vpdpbusd zmm1, zmm16, zmm17",
            "vpdpbusd zmm2, zmm16, zmm17",
            "vpdpbusd zmm3, zmm16, zmm17",
            "vpdpbusd zmm4, zmm16, zmm17",
            "vpdpbusd zmm5, zmm16, zmm17",
            "vpdpbusd zmm6, zmm16, zmm17",
            "vpdpbusd zmm7, zmm16, zmm17",
            "vpdpbusd zmm8, zmm16, zmm17",
            "vpdpbusd zmm9, zmm16, zmm17",
            "vpdpbusd zmm10, zmm16, zmm17",
            "vpdpbusd zmm11, zmm16, zmm17",
            "vpdpbusd zmm12, zmm16, zmm17",
            "vpdpbusd zmm13, zmm16, zmm17",
            "vpdpbusd zmm14, zmm16, zmm17",
            "vpdpbusd zmm15, zmm16, zmm17",
            "dec {n}",
            "jnz 2b",
            n = inout(reg) iters => _,
            out("zmm0") _, out("zmm1") _, out("zmm2") _, out("zmm3") _, out("zmm4") _, out("zmm5") _,
            out("zmm6") _, out("zmm7") _, out("zmm8") _, out("zmm9") _, out("zmm10") _, out("zmm11") _,
            out("zmm12") _, out("zmm13") _, out("zmm14") _, out("zmm15") _, out("zmm16") _, out("zmm17") _,
            options(nomem, nostack),
        );
    }
}

/// # Safety
/// The CPU runs AMX-INT8 and the process has the tile data permission; `iters >= 1`.
unsafe fn amx_loop(iters: u64) {
    #[repr(C, align(64))]
    struct Cfg([u8; 64]);
    let mut cfg = Cfg([0; 64]);
    cfg.0[0] = 1; // palette 1: every tile 16 rows of 64 bytes
    for t in 0..8 {
        cfg.0[16 + 2 * t] = 64;
        cfg.0[48 + t] = 16;
    }
    // SAFETY: `cfg` is a valid palette-1 configuration; then register-only tile arithmetic on
    // tmm0..7 (the compiler never allocates tile registers) and a counter, and the tile state is
    // released. The caller guarantees AMX with permission and iters >= 1.
    unsafe {
        core::arch::asm!(
            "ldtilecfg [{cfg}]",
            "tilezero tmm0",
            "tilezero tmm1",
            "tilezero tmm2",
            "tilezero tmm3",
            "tilezero tmm4",
            "tilezero tmm5",
            "tilezero tmm6",
            "tilezero tmm7",
            "2:",
            "tdpbssd tmm0, tmm6, tmm7",
            "tdpbssd tmm1, tmm6, tmm7",
            "tdpbssd tmm2, tmm6, tmm7",
            "tdpbssd tmm3, tmm6, tmm7",
            "tdpbssd tmm4, tmm6, tmm7",
            "tdpbssd tmm5, tmm6, tmm7",
            "dec {n}",
            "jnz 2b",
            "tilerelease",
            cfg = in(reg) cfg.0.as_ptr(),
            n = inout(reg) iters => _,
            options(nostack, readonly),
        );
    }
}

/// # Safety
/// The CPU runs AVX2; `iters >= 1`.
#[target_feature(enable = "avx2")]
unsafe fn avx2_loop(iters: u64) {
    // SAFETY: register-only arithmetic on ymm0..ymm15 (declared clobbered) and a counter; the caller
    // guarantees AVX2 and iters >= 1.
    unsafe {
        core::arch::asm!(
            "vpxor ymm14, ymm14, ymm14",
            "vpcmpeqd ymm15, ymm15, ymm15",
            "2:",
            "vpmaddwd ymm6, ymm14, ymm15",
            "vpaddd ymm0, ymm0, ymm6",
            "vpmaddwd ymm7, ymm14, ymm15",
            "vpaddd ymm1, ymm1, ymm7",
            "vpmaddwd ymm8, ymm14, ymm15",
            "vpaddd ymm2, ymm2, ymm8",
            "vpmaddwd ymm9, ymm14, ymm15",
            "vpaddd ymm3, ymm3, ymm9",
            "vpmaddwd ymm10, ymm14, ymm15",
            "vpaddd ymm4, ymm4, ymm10",
            "vpmaddwd ymm11, ymm14, ymm15",
            "vpaddd ymm5, ymm5, ymm11",
            "vpmaddwd ymm6, ymm14, ymm15",
            "vpaddd ymm0, ymm0, ymm6",
            "vpmaddwd ymm7, ymm14, ymm15",
            "vpaddd ymm1, ymm1, ymm7",
            "vpmaddwd ymm8, ymm14, ymm15",
            "vpaddd ymm2, ymm2, ymm8",
            "vpmaddwd ymm9, ymm14, ymm15",
            "vpaddd ymm3, ymm3, ymm9",
            "vpmaddwd ymm10, ymm14, ymm15",
            "vpaddd ymm4, ymm4, ymm10",
            "vpmaddwd ymm11, ymm14, ymm15",
            "vpaddd ymm5, ymm5, ymm11",
            "dec {n}",
            "jnz 2b",
            n = inout(reg) iters => _,
            out("ymm0") _, out("ymm1") _, out("ymm2") _, out("ymm3") _, out("ymm4") _, out("ymm5") _,
            out("ymm6") _, out("ymm7") _, out("ymm8") _, out("ymm9") _, out("ymm10") _, out("ymm11") _,
            out("ymm14") _, out("ymm15") _,
            options(nomem, nostack),
        );
    }
}

/// Runs the probe of `tier` for `iters` loop iterations and returns the int8 multiply-accumulates it
/// performed (to be divided by the elapsed time), or `None` for a tier without a probe (scalar) or
/// one this CPU does not run.
pub fn peak_macs(tier: Tier, iters: u64) -> Option<u64> {
    let iters = black_box(iters.max(1));
    if !tier.available() {
        return None;
    }
    match tier {
        Tier::Avx512Vnni => {
            // SAFETY: `tier.available()` confirmed AVX-512 F and VNNI with the OS saving zmm state.
            unsafe { vnni_loop(iters) };
            Some(iters * VNNI_CHAINS * 64)
        }
        Tier::Amx => {
            // SAFETY: `tier.available()` confirmed AMX-TILE and AMX-INT8 with the OS saving the
            // tile state and the process's permission granted.
            unsafe { amx_loop(iters) };
            Some(iters * AMX_CHAINS * 16 * 16 * 64)
        }
        Tier::Avx2 => {
            // SAFETY: `tier.available()` confirmed AVX2 with the OS saving ymm state.
            unsafe { avx2_loop(iters) };
            Some(iters * AVX2_PAIRS * 16)
        }
        _ => None,
    }
}
