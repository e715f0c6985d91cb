/* QEMU mps2-an386 (ARM AN386 FPGA image: Cortex-M4 with FPU), as QEMU 7.2 maps it
   (`info mtree` of `qemu-system-arm -M mps2-an386`): ZBT SSRAM1, 4 MiB at 0x00000000, holds
   the code (the vector table at 0, where VTOR points at reset); ZBT SSRAM2&3, 4 MiB at
   0x20000000, holds .data, .bss and the stack (at its top). A measurement board only: the
   flight board is the STM32F405 (128 KiB SRAM + 64 KiB CCM). */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x20000000, LENGTH = 4M
}
