/* QEMU mps2-an386 (Cortex-M4F): 4 MiB of code SRAM at 0x0 (the "flash"),
   4 MiB of data SRAM at 0x20000000, of which the firmware uses 8 KiB (its
   whole RAM budget: .data, .bss and the stack). It takes the first MiB; the
   car's two table slots (32 KiB each) sit at 0x00100000 and 0x00108000,
   its identity block at 0x00110000 (robot_fw::flash). */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 1024K
  SLOT  : ORIGIN = 0x00100000, LENGTH = 64K
  ID    : ORIGIN = 0x00110000, LENGTH = 256
  RAM   : ORIGIN = 0x20000000, LENGTH = 8K
}

_slot_start = ORIGIN(SLOT);
_slot_size = LENGTH(SLOT);
_identity_start = ORIGIN(ID);
