//! The decide path alone, for the flash and RAM a flight controller needs
//! for it: the golden blob (the default network) in flash, `Blob::load` and
//! three `Agent::step` ticks (`nostd-check`'s decide path), no printing.
//! Exits through semihosting: success when a move was chosen.
#![no_std]
#![no_main]

use core::hint::black_box;

use cortex_m_rt::entry;
use cortex_m_semihosting::debug;

#[entry]
fn main() -> ! {
    let action = tfdqn_nostd_check::decide(
        black_box(50.0),
        black_box(50.0),
        black_box(30.0),
        black_box(4.0),
        black_box(-3.0),
    );
    debug::exit(if action < 6 {
        debug::EXIT_SUCCESS
    } else {
        debug::EXIT_FAILURE
    });
    tfdqn_mcu::halt()
}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
    debug::exit(debug::EXIT_FAILURE);
    tfdqn_mcu::halt()
}
