//! Stack painting: before the steps, every word of the stack below the current stack pointer is
//! filled with a pattern; afterwards the lowest word that no longer holds it is the deepest the
//! stack went. memory.x puts the stack at the bottom of SRAM, between `_stack_end` and
//! `_stack_start`.
#![allow(unsafe_code)]

const PAINT: u32 = 0xA5C3_5A3C;

extern "C" {
    static _stack_end: u32;
    static _stack_start: u32;
}

fn limits() -> (usize, usize) {
    (core::ptr::addr_of!(_stack_end) as usize, core::ptr::addr_of!(_stack_start) as usize)
}

/// Bytes of the stack region (memory.x).
pub fn size() -> usize {
    let (lo, hi) = limits();
    hi - lo
}

/// Paints the unused stack, from its floor up to 64 bytes below the current stack pointer.
#[inline(never)]
pub fn paint() {
    let (lo, _) = limits();
    let sp = cortex_m::register::msp::read() as usize - 64;
    let mut p = lo;
    while p + 4 <= sp {
        // SAFETY: [lo, sp) is the part of the stack region (memory.x) below the live frames: no
        // Rust object lives there, no interrupt is enabled yet that could push a frame into it, and
        // `p` is word aligned (lo is the 0x20000000 region start).
        unsafe { core::ptr::write_volatile(p as *mut u32, PAINT) };
        p += 4;
    }
}

/// The stack's high-water mark since [`paint`], bytes below `_stack_start`.
pub fn high_water() -> usize {
    let (lo, hi) = limits();
    let mut p = lo;
    // SAFETY: reads of words inside the stack region, which is always mapped RAM; a word being
    // written by a live frame at the same time cannot happen on this one core while we read.
    while p < hi && unsafe { core::ptr::read_volatile(p as *const u32) } == PAINT {
        p += 4;
    }
    hi - p
}
