//! What the images share: measuring the stack on the target, and stopping.
#![no_std]

/// Where every image ends, after semihosting's exit. Under QEMU the exit
/// stops the machine; on a board without a debugger it returns, and the
/// core then sleeps until reset instead of spinning.
pub fn halt() -> ! {
    loop {
        cortex_m::asm::wfi();
    }
}

/// Peak stack by painting: fill the free stack with a pattern, run, and
/// find the deepest word no longer holding it.
pub mod stack {
    /// Left unpainted just below the stack pointer, for the painting code's own frame.
    const GUARD_BYTES: usize = 256;
    const PATTERN: u32 = 0xA5A5_A5A5;

    extern "C" {
        /// The initial stack pointer: the top of RAM (cortex-m-rt's `link.x`).
        static _stack_start: u32;
    }

    /// A painted region below the stack pointer of [`paint`]'s caller.
    #[derive(Clone, Copy, Debug)]
    pub struct Painted {
        sp: usize,
        bottom: usize,
    }

    /// Fills `bytes` of free stack below the caller's frame with the pattern.
    #[inline(never)]
    pub fn paint(bytes: usize) -> Painted {
        let sp = cortex_m::register::msp::read() as usize - GUARD_BYTES;
        let bottom = sp - bytes;
        let mut addr = bottom;
        while addr < sp {
            // SAFETY: [bottom, sp) is below the live stack, inside the 4 MiB
            // RAM (the stack starts at its top), and nothing else lives
            // there; an interrupt that pushes a frame into it meanwhile is
            // only painted over.
            unsafe { core::ptr::write_volatile(addr as *mut u32, PATTERN) };
            addr += 4;
        }
        Painted { sp, bottom }
    }

    impl Painted {
        /// The lowest address written since [`paint`] (the bottom of the
        /// region if the pattern is gone everywhere: paint more).
        #[inline(never)]
        fn lowest_used(&self) -> usize {
            let mut addr = self.bottom;
            while addr < self.sp {
                // SAFETY: the same painted region, read back.
                if unsafe { core::ptr::read_volatile(addr as *const u32) } != PATTERN {
                    break;
                }
                addr += 4;
            }
            addr
        }

        /// Bytes used below the painting caller's frame since [`paint`].
        pub fn used_below(&self) -> usize {
            self.sp - self.lowest_used()
        }

        /// The whole stack's peak since boot, from its top: every frame
        /// above the painting caller included.
        pub fn peak(&self) -> usize {
            // Only the linker symbol's address is taken, never its value.
            let top = core::ptr::addr_of!(_stack_start) as usize;
            top - self.lowest_used()
        }
    }
}
