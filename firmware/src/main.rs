//! dsn on a microcontroller: the micro int8 blob in flash, its arena in a `static` of exactly the
//! size the quantizer planned (data/micro-int8.rs, written by `dsn-quantize convert --rust-consts`),
//! a few baked-in frames run as one video with the ConvLSTM state carried, and after every step
//! the CRC-32 of every output and state tensor printed over semihosting. The host prints the same
//! lines from the same blob and frames (core/examples/firmware_digests.rs); firmware/run.sh runs
//! both and compares them.
//!
//! Board: mps2-an386 (Cortex-M4F) under qemu-system-arm; see README.md beside this file for why,
//! the memory budget and the measured figures.
#![no_std]
#![no_main]
#![deny(missing_docs)]
#![deny(unsafe_code)]

mod cycles;
mod fault;
mod report;
mod stack;

use core::fmt::Write;

use cortex_m_rt::entry;
use cortex_m_semihosting::{debug, hio};
use dsn_core::kernels::tier::MAX_SCRATCH_BYTES;
use dsn_core::{blocks_for, Block64, Executor, Model, Sequential, Tier};

/// The sizes the quantizer wrote for the committed blob.
mod sizes {
    include!("../data/micro-int8.rs");
}

/// The blob, 64-byte aligned in flash (build.rs picks the file).
static BLOB: &[u8] = dsn_core::include_blob!(concat!(env!("OUT_DIR"), "/model.dsn"));
/// RGB8 frames at the model's input size, back to back (firmware/make-data.sh).
static FRAMES: [u8; FRAMES_BYTES] = *include_bytes!("../data/frames.rgb");
const FRAMES_BYTES: usize = include_bytes!("../data/frames.rgb").len();

/// The arena: the planned tensors plus the kernel scratch of this target's tiers (64 KiB on a
/// Cortex-M: the portable tier's), in 64-byte blocks.
const ARENA_BLOCKS: usize = blocks_for(sizes::TENSOR_ARENA_BYTES + MAX_SCRATCH_BYTES);
static mut ARENA: [Block64; ARENA_BLOCKS] = [Block64([0; 64]); ARENA_BLOCKS];

/// Instructions of the count check (`asm::delay`).
const CALIBRATION: u32 = 10_000_000;

/// The most stack a step may use on this image (memory.x gives the stack 16 KiB).
const STACK_BOUND: usize = 12 * 1024;

#[entry]
fn main() -> ! {
    let Ok(mut out) = hio::hstdout() else { finish(false) };
    let ok = run(&mut out).unwrap_or_else(|e| {
        let _ = writeln!(out, "error: {e}");
        false
    });
    finish(ok)
}

fn finish(ok: bool) -> ! {
    debug::exit(if ok { debug::EXIT_SUCCESS } else { debug::EXIT_FAILURE });
    loop {
        cortex_m::asm::bkpt();
    }
}

/// Why a run stopped early.
enum Stop {
    Print,
    Exec(dsn_core::ExecError),
}

impl core::fmt::Display for Stop {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Stop::Print => f.write_str("semihosting output failed"),
            Stop::Exec(e) => write!(f, "{e}"),
        }
    }
}

impl From<core::fmt::Error> for Stop {
    fn from(_: core::fmt::Error) -> Stop {
        Stop::Print
    }
}

impl From<dsn_core::ExecError> for Stop {
    fn from(e: dsn_core::ExecError) -> Stop {
        Stop::Exec(e)
    }
}

/// The whole run; `Ok(false)` when it printed why it cannot go on (a rejected blob, a stack over
/// its bound).
fn run(out: &mut impl Write) -> Result<bool, Stop> {
    writeln!(out, "dsn firmware: mps2-an386 (Cortex-M4F), blob {} bytes in flash", BLOB.len())?;
    let model = match Model::parse(BLOB) {
        Ok(m) => m,
        Err(e) => {
            writeln!(out, "blob rejected: {e}")?;
            return Ok(false);
        }
    };
    // The arena below is sized from the consts of the blob the image was built with: a blob with
    // other sizes (or other bytes) is not the one it was built for.
    let planned = (BLOB.len(), dsn_core::crc32::crc32(BLOB), model.persistent_len(), model.scratch_len(), model.tensor_arena_len());
    if planned != (sizes::BLOB_BYTES, sizes::BLOB_CRC32, sizes::PERSISTENT_BYTES, sizes::SCRATCH_BYTES, sizes::TENSOR_ARENA_BYTES) {
        writeln!(out, "blob rejected: it is not the blob this image was built for (its sizes and CRC differ from data/micro-int8.rs)")?;
        return Ok(false);
    }
    let meta = *model.meta();
    writeln!(
        out,
        "model: {} layers, {} parameters, {} MAC/step, input {}x{}, arena {} bytes (state {} + activations {})",
        model.layer_count(),
        model.params(),
        model.macs(),
        meta.input_width,
        meta.input_height,
        model.arena_len(),
        model.persistent_len(),
        model.scratch_len()
    )?;
    if cfg!(feature = "fault-check") {
        writeln!(out, "fault check: executing an undefined instruction")?;
        cortex_m::asm::udf();
    }
    let frames = FRAMES.len() / report::frame_bytes(&model);
    let arena = arena();
    let mut exec = Executor::new(&model, dsn_core::as_bytes_mut(arena))?;
    let Some(p) = cortex_m::Peripherals::take() else { return Err(Stop::Exec(dsn_core::ExecError::Internal("peripherals taken"))) };
    let ticks = cycles::Ticks::start(p.SYST);
    // The count's yardstick: `asm::delay(n)` (cortex-m 0.7) runs n + 1 iterations of a two-instruction
    // loop (`subs`, `bne`), 2n + 2 instructions.
    let t0 = ticks.now();
    cortex_m::asm::delay(CALIBRATION);
    let n = (ticks.now() - t0) * cycles::INSTRUCTIONS_PER_TICK;
    let want = 2 * (CALIBRATION as u64 + 1);
    writeln!(out, "count check: asm::delay({CALIBRATION}) counted {n} instructions, executes {want}")?;
    if n.abs_diff(want) > want / 100 {
        writeln!(out, "error: the instruction count is off by more than 1 % (is QEMU run with -icount shift=0?)")?;
        return Ok(false);
    }
    // Both tiers of this target, the fast one first: the same frames from a reset state, the same
    // digests (run.sh compares each run with the host).
    let mut worst = 0;
    for tier in [Tier::Portable, Tier::Scalar] {
        exec.set_tier(tier).map_err(|_| Stop::Exec(dsn_core::ExecError::Internal("tier unavailable")))?;
        exec.reset_state();
        writeln!(out, "run {}: {frames} frames, state carried", tier.name())?;
        stack::paint();
        let (mut lo, mut hi, mut sum) = (u64::MAX, 0u64, 0u64);
        // Tick count at the end of each layer of the last step.
        let mut ends = [0u64; MAX_LAYERS];
        let mut last_t0 = 0;
        for i in 0..frames {
            report::load_frame(&mut exec, &FRAMES, i)?;
            let t0 = ticks.now();
            exec.run_observed(&Sequential, &mut |l| {
                if let Some(e) = ends.get_mut(l) {
                    *e = ticks.now();
                }
            })?;
            let n = (ticks.now() - t0) * cycles::INSTRUCTIONS_PER_TICK;
            last_t0 = t0;
            report::write_digests(out, &exec, i)?;
            writeln!(out, "step {i}: {n} instructions")?;
            (lo, hi, sum) = (lo.min(n), hi.max(n), sum + n);
        }
        let used = stack::high_water();
        worst = worst.max(used);
        per_layer(out, &model, last_t0, &ends)?;
        writeln!(out, "{}: {frames} steps, instructions per step min {lo} max {hi} mean {}", tier.name(), sum / frames.max(1) as u64)?;
        writeln!(out, "{}: stack high-water mark {used} bytes of {} (bound {STACK_BOUND})", tier.name(), stack::size())?;
    }
    if worst > STACK_BOUND {
        writeln!(out, "error: the stack went past its bound")?;
        return Ok(false);
    }
    writeln!(out, "done")?;
    Ok(true)
}

/// Layers whose per-layer count is printed (the micro network has 38).
const MAX_LAYERS: usize = 64;

/// Prints the instructions of each layer of the last step (from the tick counts at each layer's
/// end) with its MACs and the ratio of the two.
fn per_layer(out: &mut impl Write, model: &Model<'_>, t0: u64, ends: &[u64; MAX_LAYERS]) -> Result<(), Stop> {
    let n = model.layer_count().min(MAX_LAYERS);
    writeln!(out, "per layer (last step): instructions, MACs, instructions per MAC")?;
    let mut start = t0;
    for (i, &end) in ends.iter().enumerate().take(n) {
        let ins = end.saturating_sub(start) * cycles::INSTRUCTIONS_PER_TICK;
        let macs = model.layer_macs(i);
        let per = if macs > 0 { ins as f32 / macs as f32 } else { 0.0 };
        writeln!(out, "  {:>2} {:<24} {:>10} {:>9} {:>6.1}", i, model.layer_name(i), ins, macs, per)?;
        start = end;
    }
    Ok(())
}

/// The arena, borrowed once.
#[allow(unsafe_code)]
fn arena() -> &'static mut [Block64] {
    // SAFETY: called once, from `run`, which `main` calls once and which never returns control to
    // a second caller; no interrupt handler touches ARENA, so this is its only reference.
    unsafe { &mut *core::ptr::addr_of_mut!(ARENA) }
}
