//! Register-only throughput probe of the multiply-add instruction the `neondot` tier's int8 kernels
//! are built on, so benchmarks can print a kernel's rate next to the machine's peak for it: `sdot`
//! on 128-bit vectors (16 int8 MACs each). Independent accumulators hide the latency; nothing
//! touches memory inside the loop.
#![allow(unsafe_code)]

use core::hint::black_box;

use crate::kernels::tier::Tier;

/// Independent `sdot` chains in the probe (v0..v15; v16, v17 the operands).
const SDOT_CHAINS: u64 = 16;

/// # Safety
/// The CPU runs the dot-product extension; `iters >= 1`.
#[target_feature(enable = "neon,dotprod")]
unsafe fn sdot_loop(iters: u64) {
    // SAFETY: register-only arithmetic on v0..v17 (declared clobbered) and a counter; the caller
    // guarantees the instruction exists and iters >= 1 (so the count-down ends).
    unsafe {
        core::arch::asm!(
            "movi v16.16b, #1",
            "movi v17.16b, #2",
            "2:",
            "sdot v0.4s, v16.16b, v17.16b",
            "sdot v1.4s, v16.16b, v17.16b",
            "sdot v2.4s, v16.16b, v17.16b",
            "sdot v3.4s, v16.16b, v17.16b",
            "sdot v4.4s, v16.16b, v17.16b",
            "sdot v5.4s, v16.16b, v17.16b",
            "sdot v6.4s, v16.16b, v17.16b",
            "sdot v7.4s, v16.16b, v17.16b",
            "sdot v8.4s, v16.16b, v17.16b",
            "sdot v9.4s, v16.16b, v17.16b",
            "sdot v10.4s, v16.16b, v17.16b",
            "sdot v11.4s, v16.16b, v17.16b",
            "sdot v12.4s, v16.16b, v17.16b",
            "sdot v13.4s, v16.16b, v17.16b",
            "sdot v14.4s, v16.16b, v17.16b",
            "sdot v15.4s, v16.16b, v17.16b",
            "subs {n}, {n}, #1",
            "b.ne 2b",
            n = inout(reg) iters => _,
            out("v0") _, out("v1") _, out("v2") _, out("v3") _, out("v4") _, out("v5") _,
            out("v6") _, out("v7") _, out("v8") _, out("v9") _, out("v10") _, out("v11") _,
            out("v12") _, out("v13") _, out("v14") _, out("v15") _, out("v16") _, out("v17") _,
            options(nomem, nostack),
        );
    }
}

/// Runs `iters` iterations of `tier`'s probe and returns the int8 multiply-adds done; `None` when
/// the tier is not available or has no probe here.
pub fn peak_macs(tier: Tier, iters: u64) -> Option<u64> {
    let iters = black_box(iters.max(1));
    if tier != Tier::NeonDot || !tier.available() {
        return None;
    }
    // SAFETY: `tier.available()` confirmed the dot-product extension.
    unsafe { sdot_loop(iters) };
    Some(iters * SDOT_CHAINS * 16)
}
