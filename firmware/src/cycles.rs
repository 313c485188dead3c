//! Instructions as QEMU counts them. Under `-icount shift=0` (.cargo/config.toml) every executed
//! instruction advances QEMU's virtual clock by exactly 1 ns, and the SysTick, clocked by the
//! board's 25 MHz system clock, counts that virtual time: one tick per 40 instructions. The
//! counter is 24 bits wide, so its wraps are counted in the SysTick exception.

use core::sync::atomic::{AtomicU32, Ordering};

use cortex_m::peripheral::syst::SystClkSource;
use cortex_m::peripheral::SYST;
use cortex_m_rt::exception;

/// The SysTick's reload value: the counter runs RELOAD .. 0, RELOAD + 1 ticks per wrap.
const RELOAD: u32 = 0x00FF_FFFF;
/// Instructions per SysTick tick under `-icount shift=0`: 1 ns per instruction, 25 MHz clock.
pub const INSTRUCTIONS_PER_TICK: u64 = 40;

static WRAPS: AtomicU32 = AtomicU32::new(0);

#[exception]
fn SysTick() {
    WRAPS.fetch_add(1, Ordering::Relaxed);
}

/// The free-running SysTick, started once (holding the peripheral keeps anyone else from
/// reprogramming it).
pub struct Ticks {
    _syst: SYST,
}

impl Ticks {
    /// Starts the SysTick on the processor clock with its wrap exception enabled.
    pub fn start(mut syst: SYST) -> Ticks {
        syst.set_clock_source(SystClkSource::Core);
        syst.set_reload(RELOAD);
        syst.clear_current();
        syst.enable_interrupt();
        syst.enable_counter();
        // The cleared counter reads 0 until its first tick loads RELOAD (not a wrap): wait for it,
        // so that `now` starts from 0.
        while SYST::get_current() == 0 {}
        Ticks { _syst: syst }
    }

    /// Ticks since [`Ticks::start`].
    pub fn now(&self) -> u64 {
        // A wrap between the two reads shows as a smaller current value with the same wrap count:
        // read the wraps again and retry.
        loop {
            let w0 = WRAPS.load(Ordering::Relaxed);
            let cur = SYST::get_current();
            let w1 = WRAPS.load(Ordering::Relaxed);
            if w0 == w1 {
                return w0 as u64 * (RELOAD as u64 + 1) + (RELOAD - cur) as u64;
            }
        }
    }
}
