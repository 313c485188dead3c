//! The stack a whole network step uses, per kernel tier, measured by stack painting: the step runs
//! on a thread whose stack is memory this test owns, filled with a pattern first; afterwards the
//! bytes at the low end that still hold the pattern were never touched, and the rest is the
//! high-water mark. The kernels keep their working memory in the arena (each tier's
//! `Int8Kernels::scratch_bytes`), so a step must fit the stack of a small microcontroller:
//! [`STEP_STACK_BOUND`] on the scalar tier, [`SIMD_STEP_STACK_BOUND`] on the others.
//!
//! The figure includes what the thread itself keeps at the top of its stack (the C library's
//! thread descriptor and the thread-local storage); an empty closure's mark, printed as the
//! baseline, is that part.
#![allow(unsafe_code)] // the thread with a caller-owned stack is made through libc (FFI)

use std::ffi::c_void;

use dsn_core::{as_bytes, as_bytes_mut, blocks_for, Block64, Executor, FloatKernels, Model, Tier};

mod support;
use support::load;

/// The most stack bytes one step may use on the scalar tier (what a Cortex-M runs), thread overhead
/// included: well inside the 16 to 32 KiB stack of a small firmware. Measured on x86-64 in the test
/// profile: 8,960 bytes, of which 4,592 are the thread's own (docs/kernels.md).
const STEP_STACK_BOUND: usize = 12 * 1024;

/// The bound for the SIMD tiers (wider registers spill wider): 14,147 bytes measured for `avx2`.
const SIMD_STEP_STACK_BOUND: usize = 24 * 1024;

/// Bytes of the painted stack (page aligned): far more than a step needs, so an overrun of the
/// bound is measured rather than faulting.
const STACK_BYTES: usize = 1 << 20;

const PAINT: u8 = 0xA5;

/// Runs `f` on a new thread whose stack is `STACK_BYTES` of painted memory and returns the bytes of
/// that stack it touched (counted from the top).
fn high_water(f: &mut (dyn FnMut() + Send)) -> usize {
    let layout = std::alloc::Layout::from_size_align(STACK_BYTES, 4096).unwrap();
    // SAFETY: the layout has a nonzero size.
    let stack = unsafe { std::alloc::alloc(layout) };
    assert!(!stack.is_null());
    // SAFETY: `stack` is `STACK_BYTES` bytes this function owns.
    unsafe { std::ptr::write_bytes(stack, PAINT, STACK_BYTES) };

    extern "C" fn trampoline(arg: *mut c_void) -> *mut c_void {
        // SAFETY: `arg` is the `&mut &mut dyn FnMut` passed to `pthread_create` below, which stays
        // alive until `pthread_join` returns.
        let f = unsafe { &mut *(arg as *mut &mut (dyn FnMut() + Send)) };
        let ok = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)).is_ok();
        ok as usize as *mut c_void
    }

    let mut obj: &mut (dyn FnMut() + Send) = f;
    let arg = &mut obj as *mut &mut (dyn FnMut() + Send) as *mut c_void;
    let mut ret: *mut c_void = std::ptr::null_mut();
    // SAFETY: plain pthread calls with valid pointers; the attribute object is initialised before
    // use and destroyed after; the stack is ours, page aligned and larger than PTHREAD_STACK_MIN;
    // the thread is joined before `f`, `obj` and the stack go away.
    unsafe {
        let mut attr: libc::pthread_attr_t = std::mem::zeroed();
        assert_eq!(libc::pthread_attr_init(&mut attr), 0);
        assert_eq!(libc::pthread_attr_setstack(&mut attr, stack.cast(), STACK_BYTES), 0);
        let mut tid: libc::pthread_t = std::mem::zeroed();
        assert_eq!(libc::pthread_create(&mut tid, &attr, trampoline, arg), 0);
        assert_eq!(libc::pthread_join(tid, &mut ret), 0);
        libc::pthread_attr_destroy(&mut attr);
    }
    assert!(!ret.is_null(), "the step panicked on the painted stack");
    // SAFETY: the thread has ended; the bytes are ours and initialised (painted or written).
    let bytes = unsafe { std::slice::from_raw_parts(stack, STACK_BYTES) };
    let untouched = bytes.iter().take_while(|&&b| b == PAINT).count();
    // SAFETY: allocated above with this layout.
    unsafe { std::alloc::dealloc(stack, layout) };
    STACK_BYTES - untouched
}

/// Stack high-water mark of one step of `blob` on `tier` (the first step after a reset, and a
/// second with the state carried; the larger).
fn step_mark(blob: &str, tier: Tier) -> usize {
    let (blocks, len) = load(blob);
    let model = Model::parse(&as_bytes(&blocks)[..len]).unwrap();
    let mut arena = vec![Block64::default(); blocks_for(model.arena_len())];
    let mut exec = Executor::new(&model, as_bytes_mut(&mut arena)).unwrap();
    exec.set_tier(tier).unwrap();
    let w = model.meta().input_width as usize;
    let row: Vec<u8> = (0..3 * w).map(|i| (i * 37 % 251) as u8).collect();
    for y in 0..model.meta().input_height as usize {
        exec.write_input_row(y, &row).unwrap();
    }
    let mut failed = false;
    let mut step = || failed |= exec.run().is_err();
    let mark = high_water(&mut step).max(high_water(&mut step));
    assert!(!failed, "{blob} on {tier}: the step failed");
    mark
}

#[test]
fn a_step_fits_a_small_stack_on_every_tier() {
    let baseline = high_water(&mut || {});
    println!("empty closure: {baseline} bytes (thread descriptor and thread-local storage)");
    let mut worst = 0;
    for tier in Tier::ALL.into_iter().filter(|t| t.available()) {
        let mut blobs = vec!["tiny-int8.dsn", "edge-int8.dsn"];
        // The float steps where the tier has float kernels of its own, and on the scalar tier.
        if tier == Tier::Scalar || FloatKernels::for_tier(tier).is_ok_and(|k| !k.is_reference()) {
            blobs.extend(["tiny.dsn", "tiny-f16.dsn"]);
        }
        for blob in blobs {
            let mark = step_mark(blob, tier);
            println!("{:<11} {blob:<14} stack high-water mark {mark} bytes", tier.name());
            worst = worst.max(mark);
            let bound = if tier == Tier::Scalar { STEP_STACK_BOUND } else { SIMD_STEP_STACK_BOUND };
            assert!(mark <= bound, "{blob} on {tier}: a step used {mark} bytes of stack, over the bound of {bound}");
        }
    }
    assert!(worst > baseline, "the step's mark must exceed the empty thread's");
}
