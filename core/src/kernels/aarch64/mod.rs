//! aarch64 kernels: detection of the dot-product extension and the int8 twins of
//! [`super::int8`] on NEON with `sdot` ([`int8`]). Everything here returns the bits of the scalar
//! references.
//!
//! Detection: when the crate is compiled with the `dotprod` target feature the extension is known
//! statically. Otherwise, on Linux, the ID register `ID_AA64ISAR0_EL1` is read with `mrs`: Linux
//! (4.11 and later, `HWCAP_CPUID`) traps that read from EL0 and emulates it with the sanitised
//! system-wide value, and qemu-user does the same. Field DP (bits 47:44) at 1 or more means SDOT and
//! UDOT. On other operating systems the tier is not offered. The result is computed once and cached
//! in an atomic (no locks; a race computes it twice, the same).
#![allow(unsafe_code)]

pub mod float;
pub mod int8;
/// Throughput probes for the benchmarks (feature `probes`; not part of the inference core).
#[cfg(feature = "probes")]
pub mod peak;

use core::sync::atomic::{AtomicU8, Ordering};

const KNOWN: u8 = 0x80;
const DOTPROD: u8 = 1;
static CACHE: AtomicU8 = AtomicU8::new(0);

/// What this CPU can run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CpuFeatures {
    /// The dot-product extension (FEAT_DotProd: `sdot`, `udot`).
    pub dotprod: bool,
}

#[cfg(target_os = "linux")]
fn id_aa64isar0() -> u64 {
    let v: u64;
    // SAFETY: on Linux an EL0 read of ID_AA64ISAR0_EL1 is trapped and emulated by the kernel (and
    // by qemu-user); the instruction only writes the output register and touches no memory.
    unsafe { core::arch::asm!("mrs {v}, ID_AA64ISAR0_EL1", v = out(reg) v, options(nomem, nostack, preserves_flags)) };
    v
}

fn detect() -> u8 {
    if cfg!(target_feature = "dotprod") {
        return DOTPROD;
    }
    #[cfg(target_os = "linux")]
    {
        if (id_aa64isar0() >> 44) & 0xF >= 1 {
            DOTPROD
        } else {
            0
        }
    }
    #[cfg(not(target_os = "linux"))]
    {
        0
    }
}

/// The CPU's features (detected on the first call, then cached).
pub fn cpu() -> CpuFeatures {
    let mut v = CACHE.load(Ordering::Relaxed);
    if v & KNOWN == 0 {
        v = detect() | KNOWN;
        CACHE.store(v, Ordering::Relaxed);
    }
    CpuFeatures { dotprod: v & DOTPROD != 0 }
}
