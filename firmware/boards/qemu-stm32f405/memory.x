/* STM32F405RG (QEMU netduinoplus2): 1 MiB flash, 128 KiB contiguous SRAM1+SRAM2.
   The 64 KiB CCM RAM at 0x10000000 is not emulated by QEMU and is not used. */
MEMORY
{
  FLASH : ORIGIN = 0x08000000, LENGTH = 1024K
  RAM   : ORIGIN = 0x20000000, LENGTH = 128K
}
