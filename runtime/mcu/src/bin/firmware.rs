//! The tracking firmware on the Cortex-M4F: the runtime's MAVLink link
//! ([`Firmware`]) flying a policy over the board's UART, processor in the
//! loop. `tfdqn sitl run --firmware qemu` runs it in QEMU's MPS2-AN386 with
//! UART0 bridged to the simulated vehicle.
//!
//! At boot it reads the policy partition at [`MPS2_PARTITION_ADDR`] (the blob,
//! the firmware's settings and perhaps a road map and a camera on board,
//! [`Partition`]) and loads the blob, the map and the detector in place;
//! the camera's frame buffer, the detector's scratch and the association's
//! belief are statics ([`camera_memory`]).
//! Then it loops: let time pass ([`Firmware::poll`]), and cut the received
//! bytes into frames ([`SerialFramer`]), each handed to
//! [`Firmware::on_datagram`]; what the firmware answers goes out on the
//! UART. Time is a millisecond count kept by the SysTick interrupt.
//!
//! It reports over semihosting, one line each:
//! - `pil: error: ...` when the partition, the blob or the map is refused (the
//!   loader's error, as on the host), then exits with a failure;
//! - `pil: wrong vehicle: ...` when the vehicle is not the one the blob was
//!   trained for (the firmware never arms it);
//! - `pil: stack <bytes>`: the peak stack of the whole flight (painting);
//! - `pil-report <hex>` at the end: the [`FirmwareReport`] (postcard, in
//!   hex), the serial line's counters included, which the host decodes into
//!   the same report the host firmware gives. It exits with success when the
//!   vehicle powered off.
#![no_std]
#![no_main]

use core::mem::MaybeUninit;
use core::ptr::addr_of_mut;
use core::sync::atomic::{AtomicU32, Ordering};

use cortex_m::peripheral::syst::SystClkSource;
use cortex_m_rt::{entry, exception};
use cortex_m_semihosting::{debug, hprint, hprintln};
use runtime::belief::{Belief, BeliefConfig};
use runtime::detector::Detector;
use runtime::link::firmware::OnboardCamera;
use runtime::link::{
    Firmware, Outbox, Partition, SerialFramer, MPS2_PARTITION_ADDR, MPS2_PARTITION_LEN,
};
use runtime::{Agent, Blob};

/// The MPS2 boards' system clock, which clocks the core and so SysTick.
const CORE_HZ: u32 = 25_000_000;
/// Bytes taken from the UART before the firmware is polled again, so a
/// flood of input cannot starve its timers.
const RX_BURST: usize = 512;

/// Stack painted at boot, well past the flight's deepest path (the
/// `Firmware` and its agent live in `main`'s frame, above the paint; the
/// deepest path is the set-up, whose fence client, 12 KiB of a real city's
/// buildings and one polygon's vertices, is built before it moves there).
const PAINT_BYTES: usize = 64 * 1024;

/// Milliseconds since boot, counted by the SysTick interrupt.
static MILLIS: AtomicU32 = AtomicU32::new(0);

#[exception]
fn SysTick() {
    MILLIS.fetch_add(1, Ordering::Relaxed);
}

/// The board's UART0, an Arm CMSDK APB UART, polled. QEMU hands it a new
/// byte only once the last one was read, so polling loses nothing there; a
/// real board at a real baud rate would take bytes in an interrupt into a
/// ring buffer instead.
mod uart {
    const BASE: usize = 0x4000_4000;
    const DATA: usize = BASE;
    const STATE: usize = BASE + 0x04;
    const CTRL: usize = BASE + 0x08;
    const BAUDDIV: usize = BASE + 0x10;
    const STATE_TX_FULL: u32 = 1 << 0;
    const STATE_RX_FULL: u32 = 1 << 1;
    const CTRL_TX_EN: u32 = 1 << 0;
    const CTRL_RX_EN: u32 = 1 << 1;

    fn read(reg: usize) -> u32 {
        // SAFETY: `reg` is one of the UART's registers above: a valid,
        // aligned device address on this board, read as a word.
        unsafe { core::ptr::read_volatile(reg as *const u32) }
    }

    fn write(reg: usize, value: u32) {
        // SAFETY: as in `read`; writes to these registers have no effect
        // beyond the UART.
        unsafe { core::ptr::write_volatile(reg as *mut u32, value) }
    }

    /// Enables both directions. QEMU ignores the rate; 16 is the smallest
    /// divider the UART accepts (1.56 Mbaud at 25 MHz).
    pub fn init() {
        write(BAUDDIV, 16);
        write(CTRL, CTRL_TX_EN | CTRL_RX_EN);
    }

    /// A received byte, if one is waiting.
    pub fn try_read() -> Option<u8> {
        (read(STATE) & STATE_RX_FULL != 0).then(|| read(DATA) as u8)
    }

    /// Sends `bytes`, waiting for room before each.
    pub fn write_all(bytes: &[u8]) {
        for &b in bytes {
            while read(STATE) & STATE_TX_FULL != 0 {}
            write(DATA, u32::from(b));
        }
    }
}

/// A 64-bit millisecond clock from the interrupt's 32-bit count (which wraps
/// after 49 days: the firmware's clock must never go back).
struct Clock {
    last: u32,
    ms: u64,
}

impl Clock {
    fn now_ms(&mut self) -> u64 {
        let m = MILLIS.load(Ordering::Relaxed);
        self.ms += u64::from(m.wrapping_sub(self.last));
        self.last = m;
        self.ms
    }
}

/// Largest camera frame the firmware takes, pixels a side: the camera's
/// 96 by default, with room.
const FRAME_SIDE: usize = 128;
/// The detector's scratch: more than the shipped detector declares (a
/// detector that needs more is refused at boot, naming both).
const DETECTOR_SCRATCH: usize = 48 * 1024;

static mut FRAME: [u8; FRAME_SIDE * FRAME_SIDE] = [0; FRAME_SIDE * FRAME_SIDE];
static mut SCRATCH: [i8; DETECTOR_SCRATCH] = [0; DETECTOR_SCRATCH];
static mut BELIEF: MaybeUninit<Belief> = MaybeUninit::uninit();

/// The camera's memory, in RAM outside the stack: the frame buffer, the
/// detector's scratch and the association's belief (set up by `cfg`).
/// Called once, at boot.
fn camera_memory(
    cfg: BeliefConfig,
) -> (
    &'static mut [u8],
    &'static mut [i8],
    &'static mut Belief,
) {
    // SAFETY: `main` calls this once, before the firmware runs and with
    // no interrupt touching these statics (SysTick counts milliseconds
    // only), so each `&'static mut` is the only reference there ever is.
    unsafe {
        let frame = &mut *addr_of_mut!(FRAME);
        let scratch = &mut *addr_of_mut!(SCRATCH);
        let belief = (*addr_of_mut!(BELIEF)).write(Belief::unplaced(cfg));
        (frame, scratch, belief)
    }
}

fn fail(what: &dyn core::fmt::Display) -> ! {
    hprintln!("pil: error: {}", what);
    debug::exit(debug::EXIT_FAILURE);
    tfdqn_mcu::halt()
}

#[entry]
fn main() -> ! {
    let painted = tfdqn_mcu::stack::paint(PAINT_BYTES);
    let Some(mut core) = cortex_m::Peripherals::take() else {
        fail(&"the core peripherals were already taken")
    };
    core.SYST.set_clock_source(SystClkSource::Core);
    core.SYST.set_reload(CORE_HZ / 1000 - 1);
    core.SYST.clear_current();
    core.SYST.enable_interrupt();
    core.SYST.enable_counter();
    uart::init();

    // SAFETY: the partition is the top MiB of the board's code ROM, which
    // memory.x keeps out of the image; nothing writes it while we run.
    let flash: &'static [u8] = unsafe {
        core::slice::from_raw_parts(MPS2_PARTITION_ADDR as *const u8, MPS2_PARTITION_LEN)
    };
    let partition = match Partition::parse(flash) {
        Ok(p) => p,
        Err(e) => fail(&e),
    };
    let blob = match Blob::load(partition.blob) {
        Ok(b) => b,
        Err(e) => fail(&format_args!("the blob is refused: {e}")),
    };

    let mut fw = Firmware::new(Agent::new(blob), partition.config);
    if let Some(map) = partition.road_map {
        if let Err(e) = fw.set_road_map(map) {
            fail(&format_args!("the road map is refused: {e}"));
        }
    }
    if let Some(camera) = partition.camera {
        let detector = match Detector::load(camera.detector) {
            Ok(d) => d,
            Err(e) => fail(&format_args!("the detector is refused: {e}")),
        };
        let (frame, scratch, belief) = camera_memory(camera.belief);
        let onboard = OnboardCamera {
            detector,
            frame,
            scratch,
            belief,
            clutter: camera.clutter,
        };
        if let Err(e) = fw.set_camera(onboard) {
            fail(&format_args!("the camera is refused: {e}"));
        }
    }
    let mut framer = SerialFramer::new();
    let mut out = Outbox::new();
    let mut clock = Clock { last: 0, ms: 0 };
    while !fw.phase().is_final() {
        out.clear();
        fw.poll(clock.now_ms(), &mut out);
        uart::write_all(&out);
        for _ in 0..RX_BURST {
            let Some(byte) = uart::try_read() else { break };
            framer.push(byte, |frame| {
                out.clear();
                fw.on_datagram(clock.now_ms(), frame, &mut out);
                uart::write_all(&out);
            });
        }
    }

    hprintln!("pil: stack {}", painted.peak());
    if let Some(m) = fw.envelope_mismatch() {
        hprintln!("pil: wrong vehicle: {}", m);
    }
    let mut report = fw.report();
    report.serial = Some(*framer.counters());
    // Every counter at its longest varint (ten bytes) fits.
    let mut buf = [0u8; 1024];
    match postcard::to_slice(&report, &mut buf) {
        Ok(bytes) => {
            hprint!("pil-report ");
            for b in bytes.iter() {
                hprint!("{:02x}", b);
            }
            hprintln!();
        }
        Err(_) => fail(&"the report does not fit its buffer"),
    }
    debug::exit(if fw.finished() {
        debug::EXIT_SUCCESS
    } else {
        debug::EXIT_FAILURE
    });
    tfdqn_mcu::halt()
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo<'_>) -> ! {
    hprintln!("pil: error: panic: {}", info);
    debug::exit(debug::EXIT_FAILURE);
    tfdqn_mcu::halt()
}
