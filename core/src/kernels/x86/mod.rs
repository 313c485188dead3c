//! x86-64 kernels: CPU feature detection, the int8 twins of [`super::int8`] for AVX2 and
//! AVX-512 VNNI ([`int8`]) and AMX-INT8 ([`amx`]), and the float convs for AVX-512 F with F16C
//! ([`float`]). Everything here returns the bits of the scalar
//! references.
//!
//! Detection reads `cpuid` and, when the OS enables `xsave`, `xgetbv(0)` (XCR0), so a tier is only
//! offered when both the CPU has the instructions and the OS saves the registers they use. AMX also
//! needs the process's permission for the tile data state, requested once from Linux with
//! `arch_prctl(ARCH_REQ_XCOMP_PERM, XFEATURE_XTILEDATA)` (a raw syscall: the core has no libc); on
//! other operating systems, or when the request fails, AMX is not offered. The result is computed
//! once and cached in an atomic (no locks; a race computes it twice, the same).
#![allow(unsafe_code)]

pub mod amx;
pub mod float;
pub mod int8;
/// Throughput probes for the benchmarks (feature `probes`; not part of the inference core).
#[cfg(feature = "probes")]
pub mod peak;

use core::arch::x86_64::{CpuidResult, __cpuid, __cpuid_count};
use core::sync::atomic::{AtomicU8, Ordering};

/// What this CPU and OS can run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CpuFeatures {
    /// AVX2 with the OS saving the ymm state.
    pub avx2: bool,
    /// AVX-512 F, BW, VL, VBMI and VNNI with the OS saving the zmm and mask state.
    pub avx512vnni: bool,
    /// AMX-TILE and AMX-INT8 with the OS saving the tile state, the process permitted to use it,
    /// and everything `avx512vnni` needs.
    pub amx: bool,
    /// AVX-512 F, BW and VL with the OS saving the zmm and mask state, and F16C (`vcvtph2ps`): the
    /// AVX-512 float kernels of [`float`].
    pub avx512_f16c: bool,
    /// AVX2 with the OS saving the ymm state, and F16C: the AVX2 float kernels of [`float`].
    pub avx2_f16c: bool,
}

const KNOWN: u8 = 0x80;
const AVX2: u8 = 1;
const VNNI: u8 = 2;
const AMX: u8 = 4;
const F16C: u8 = 8;
const F16C_AVX2: u8 = 16;
static CACHE: AtomicU8 = AtomicU8::new(0);

/// XCR0, the state components the OS saves.
///
/// # Safety
/// The OS has enabled `xgetbv` (cpuid leaf 1 reports OSXSAVE).
#[target_feature(enable = "xsave")]
unsafe fn xcr0() -> u64 {
    // SAFETY: the caller guarantees OSXSAVE, so `xgetbv` with ECX = 0 is a valid instruction here.
    unsafe { core::arch::x86_64::_xgetbv(0) }
}

fn detect() -> u8 {
    let CpuidResult { eax: max_leaf, .. } = __cpuid(0);
    if max_leaf < 7 {
        return 0;
    }
    let l1 = __cpuid(1);
    let l7 = __cpuid_count(7, 0);
    let osxsave = l1.ecx & (1 << 27) != 0;
    let avx = l1.ecx & (1 << 28) != 0;
    if !osxsave || !avx {
        return 0;
    }
    // SAFETY: cpuid leaf 1 reports OSXSAVE (checked just above), so the OS has enabled `xgetbv`
    // and the `xsave` feature that `xcr0` is compiled with is present.
    let xcr0 = unsafe { xcr0() };
    let ymm_os = xcr0 & 0b110 == 0b110; // SSE and AVX state
    let zmm_os = xcr0 & 0b1110_0110 == 0b1110_0110; // plus opmask, ZMM_Hi256, Hi16_ZMM
    let bit = |r: u32, b: u32| r & (1 << b) != 0;
    let avx2 = ymm_os && bit(l7.ebx, 5);
    let avx512 = zmm_os
        && bit(l7.ebx, 16) // avx512f
        && bit(l7.ebx, 30) // avx512bw
        && bit(l7.ebx, 31) // avx512vl
        && bit(l7.ecx, 1) // avx512vbmi
        && bit(l7.ecx, 11); // avx512vnni
    let vnni = avx2 && avx512;
    let f16c = zmm_os
        && bit(l1.ecx, 29) // f16c
        && bit(l7.ebx, 16) // avx512f
        && bit(l7.ebx, 30) // avx512bw
        && bit(l7.ebx, 31); // avx512vl
    let f16c_avx2 = avx2 && bit(l1.ecx, 29);
    let amx_cpu = bit(l7.edx, 24) // amx-tile
        && bit(l7.edx, 25) // amx-int8
        && xcr0 & (0b11 << 17) == 0b11 << 17; // XTILECFG, XTILEDATA
    let amx = vnni && amx_cpu && request_tile_permission();
    (if avx2 { AVX2 } else { 0 }) | (if vnni { VNNI } else { 0 }) | (if amx { AMX } else { 0 }) | (if f16c { F16C } else { 0 })
        | (if f16c_avx2 { F16C_AVX2 } else { 0 })
}

/// Asks Linux for the process's permission to use the AMX tile data state:
/// `arch_prctl(ARCH_REQ_XCOMP_PERM, XFEATURE_XTILEDATA)`; `true` when it returned 0. Granting it
/// again is harmless (it returns 0 again), so a detection race is fine.
#[cfg(target_os = "linux")]
fn request_tile_permission() -> bool {
    const SYS_ARCH_PRCTL: u64 = 158;
    const ARCH_REQ_XCOMP_PERM: u64 = 0x1023;
    const XFEATURE_XTILEDATA: u64 = 18;
    let ret: u64;
    // SAFETY: `arch_prctl` with ARCH_REQ_XCOMP_PERM reads only its two integer arguments and
    // changes only the process's permitted xsave features; it touches no memory of ours. The
    // `syscall` instruction overwrites rcx and r11 (declared) and returns in rax.
    unsafe {
        core::arch::asm!(
            "syscall",
            inlateout("rax") SYS_ARCH_PRCTL => ret,
            in("rdi") ARCH_REQ_XCOMP_PERM,
            in("rsi") XFEATURE_XTILEDATA,
            lateout("rcx") _,
            lateout("r11") _,
            options(nostack),
        );
    }
    ret == 0
}

/// AMX is offered only where the permission request above exists.
#[cfg(not(target_os = "linux"))]
fn request_tile_permission() -> bool {
    false
}

/// The CPU's features (detected on the first call, then cached).
pub fn cpu() -> CpuFeatures {
    let mut v = CACHE.load(Ordering::Relaxed);
    if v & KNOWN == 0 {
        v = detect() | KNOWN;
        CACHE.store(v, Ordering::Relaxed);
    }
    CpuFeatures { avx2: v & AVX2 != 0, avx512vnni: v & VNNI != 0, amx: v & AMX != 0, avx512_f16c: v & F16C != 0, avx2_f16c: v & F16C_AVX2 != 0 }
}
