//! What the image prints when it cannot go on: a hard fault (where it happened and why, from the
//! exception frame and the System Control Block's fault status registers) and a panic (its
//! message). Both end the QEMU run with a failing exit status.
#![allow(unsafe_code)]

use cortex_m_rt::{exception, ExceptionFrame};
use cortex_m_semihosting::{debug, hprintln};

#[exception]
unsafe fn HardFault(ef: &ExceptionFrame) -> ! {
    // SAFETY: read-only access to the SCB's fault status and address registers, memory-mapped
    // status registers that reading does not change.
    let scb = unsafe { &*cortex_m::peripheral::SCB::PTR };
    hprintln!(
        "HardFault at pc 0x{:08x} (lr 0x{:08x}, xpsr 0x{:08x}): cfsr 0x{:08x} hfsr 0x{:08x} mmfar 0x{:08x} bfar 0x{:08x}",
        ef.pc(),
        ef.lr(),
        ef.xpsr(),
        scb.cfsr.read(),
        scb.hfsr.read(),
        scb.mmfar.read(),
        scb.bfar.read()
    );
    debug::exit(debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::bkpt();
    }
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo<'_>) -> ! {
    hprintln!("panic: {}", info);
    debug::exit(debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::bkpt();
    }
}
