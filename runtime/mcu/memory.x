/* QEMU's MPS2-AN386 (Cortex-M4F): 4 MiB of flash-like ROM at 0, 4 MiB of RAM.
   The top MiB of the ROM is the policy partition (runtime::link::Partition),
   which the firmware image reads at runtime::link::MPS2_PARTITION_ADDR and
   `tfdqn sitl run --firmware qemu` loads there; code stays below it. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 3M
  RAM   : ORIGIN = 0x20000000, LENGTH = 4M
}
