//! The tracking firmware's MAVLink link on the target, for its flash and
//! RAM: the golden blob, `Firmware` (the sans-IO link state machine around
//! the agent), its encoder and its frame parser, driven once each. Exits
//! through semihosting: success when the firmware sent its heartbeat and
//! parsed one back. Flying it over the board's UART is issue 19's next step.
#![no_std]
#![no_main]

use core::hint::black_box;

use cortex_m_rt::entry;
use cortex_m_semihosting::debug;
use runtime::link::{Firmware, FirmwareConfig, Outbox};
use runtime::{Agent, Blob};

static GOLDEN: &[u8] = include_bytes!("../../../tests/data/golden.tfdqn");

#[entry]
fn main() -> ! {
    let ok = match Blob::load(black_box(GOLDEN)) {
        Ok(blob) => {
            let mut fw = Firmware::new(Agent::new(blob), FirmwareConfig::default());
            let mut out = Outbox::new();
            fw.poll(black_box(0), &mut out);
            let sent = out.clone();
            let mut reply = Outbox::new();
            fw.on_datagram(black_box(1), black_box(&sent), &mut reply);
            !sent.is_empty() && fw.counters().rx.ignored > 0
        }
        Err(_) => false,
    };
    debug::exit(if ok {
        debug::EXIT_SUCCESS
    } else {
        debug::EXIT_FAILURE
    });
    loop {}
}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
    debug::exit(debug::EXIT_FAILURE);
    loop {}
}
