//! A freestanding program around the runtime's decide path: `#![no_std]`,
//! `#![no_main]`, `panic = "abort"`. On the host the C library's start files
//! call our C `main` and provide the memory functions; nothing of Rust's std
//! is linked. It exits with the chosen action index.
#![no_std]
#![no_main]

use core::hint::black_box;

// `-nodefaultlibs` is Rust's default for a no_std program; name libc
// explicitly for `abort` and the memory functions core calls.
#[link(name = "c")]
extern "C" {
    fn abort() -> !;
}

/// The host's precompiled `core` carries unwind tables that name this
/// symbol even under `panic = "abort"`; nothing ever calls it.
#[unsafe(no_mangle)]
extern "C" fn rust_eh_personality() {}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
    // SAFETY: the C library's `abort` takes no arguments and never returns.
    unsafe { abort() }
}

#[link(name = "c")]
extern "C" {
    fn write(fd: i32, buf: *const u8, count: usize) -> isize;
}

/// Writes `belief=<digest in hex>` and a line end to standard output.
fn print_belief_digest(digest: u32) {
    let mut line = *b"belief=00000000\n";
    for (i, byte) in line[7..15].iter_mut().enumerate() {
        let nibble = (digest >> (28 - 4 * i)) & 0xF;
        *byte = b"0123456789abcdef"[nibble as usize];
    }
    // SAFETY: `line` is valid for its length; fd 1 is standard output.
    unsafe {
        write(1, line.as_ptr(), line.len());
    }
}

#[unsafe(no_mangle)]
extern "C" fn main(argc: i32, argv: *const *const u8) -> i32 {
    // `belief`: print the belief's digest (`mcu/check.sh` compares it
    // with the Cortex-M4F's). Any other argument: do nothing, the baseline
    // `check.sh` subtracts when it measures the decide path's stack.
    if argc > 1 {
        // SAFETY: the C start files pass argc valid, NUL-terminated
        // strings; the second byte is read only after a non-NUL first.
        let arg = unsafe { *argv.add(1) };
        let belief = unsafe { *arg == b'b' && *arg.add(1) == b'e' };
        if belief {
            print_belief_digest(tfdqn_nostd_check::belief_digest());
        }
        return 0;
    }
    // black_box keeps the inputs opaque, so the whole path is compiled and linked.
    let action = tfdqn_nostd_check::decide(
        black_box(50.0),
        black_box(50.0),
        black_box(30.0),
        black_box(4.0),
        black_box(-3.0),
    );
    i32::from(action)
}
