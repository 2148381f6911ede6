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

#[unsafe(no_mangle)]
extern "C" fn main(argc: i32, _argv: *const *const u8) -> i32 {
    // With any argument, do nothing: the baseline `check.sh` subtracts when
    // it measures the decide path's stack with massif.
    if argc > 1 {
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
