/* The reset path of the CMSIS-NN side-by-side image (bench.sh): the
   vector table, the FPU switched on, .bss cleared, then main; and the
   semihosting calls it prints and exits through, as the Rust check image
   does with cortex-m-semihosting. */
#include <stdint.h>

extern uint32_t __stack_top, __bss_start, __bss_end;
int main(void);

/* SYS_WRITE0 and SYS_EXIT (ARM semihosting). */
static int semihost(int op, const void *arg) {
    register int r0 __asm__("r0") = op;
    register const void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

void put(const char *s) { semihost(0x04, s); }

void put_u32(const char *key, uint32_t v) {
    char buf[16];
    int i = 15;
    buf[i] = 0;
    do {
        buf[--i] = (char)('0' + v % 10);
        v /= 10;
    } while (v && i > 0);
    put(key);
    put("=");
    put(&buf[i]);
    put("\n");
}

__attribute__((noreturn)) void finish(int ok) {
    /* ADP_Stopped_ApplicationExit: QEMU exits 0; RunTimeErrorUnknown: 1. */
    semihost(0x18, (const void *)(uintptr_t)(ok ? 0x20026 : 0x20023));
    for (;;) {
    }
}

__attribute__((noreturn)) void Reset_Handler(void) {
    /* CP10 and CP11 full access: the FPU, for the hard-float ABI. */
    *(volatile uint32_t *)0xE000ED88 |= 0xFu << 20;
    __asm__ volatile("dsb\n isb" ::: "memory");
    for (uint32_t *p = &__bss_start; p < &__bss_end;) {
        *p++ = 0;
    }
    finish(main() == 0);
}

static void Fault_Handler(void) {
    put("error=fault\n");
    finish(0);
}

__attribute__((section(".vectors"), used)) void (*const VECTORS[16])(void) = {
    (void (*)(void))(&__stack_top),
    (void (*)(void))Reset_Handler,
    Fault_Handler, Fault_Handler, Fault_Handler, Fault_Handler, Fault_Handler,
    0, 0, 0, 0,
    Fault_Handler, Fault_Handler, 0, Fault_Handler, Fault_Handler,
};
