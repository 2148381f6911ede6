/* QEMU's MPS2-AN386, as runtime/mcu/memory.x maps it: code and constants
   from 0, RAM at 0x20000000. QEMU loads every section at its address, so
   .data needs no copy from flash. */
MEMORY
{
  FLASH (rx)  : ORIGIN = 0x00000000, LENGTH = 3M
  RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 4M
}
SECTIONS
{
  .vectors : { KEEP(*(.vectors)) } > FLASH
  .text : { *(.text*) *(.rodata*) } > FLASH
  .ARM.exidx : { *(.ARM.exidx*) } > FLASH
  .data : { *(.data*) } > RAM
  .bss (NOLOAD) : {
    . = ALIGN(4);
    __bss_start = .;
    *(.bss*) *(COMMON)
    . = ALIGN(4);
    __bss_end = .;
  } > RAM
  __stack_top = ORIGIN(RAM) + LENGTH(RAM);
}
