/* Orni rig firmware, STM32F405RG/VG: 1 MiB flash at 0x08000000, 128 KiB SRAM1+2 at 0x20000000
   (RM0090 §2.3 memory map; the 64 KiB CCM RAM at 0x10000000 is not used).
   Budget the project reports against: 64 KiB flash, 16 KiB RAM (scripts/build_mcu.sh). */
ENTRY(Reset_Handler)

MEMORY
{
  FLASH (rx)  : ORIGIN = 0x08000000, LENGTH = 1024K
  SRAM  (rwx) : ORIGIN = 0x20000000, LENGTH = 128K
}

/* Reserved for the main stack; counted in the RAM budget. */
_stack_size = 4K;

SECTIONS
{
  .isr_vector ORIGIN(FLASH) :
  {
    KEEP(*(.isr_vector))
  } > FLASH

  /* The board record (startup.cpp): 32 bytes "ORNI-BOARD:<name>" right after the 98-entry
     vector table, at 0x08000188 (offset 392 of the .bin), read by scripts/flash_mcu.sh. */
  .orni_board :
  {
    KEEP(*(.orni_board))
  } > FLASH

  .text :
  {
    . = ALIGN(4);
    *(.text .text.*)
    *(.glue_7 .glue_7t .vfp11_veneer .v4_bx)
    KEEP(*(.init)) KEEP(*(.fini))
    . = ALIGN(4);
  } > FLASH

  .rodata :
  {
    . = ALIGN(4);
    *(.rodata .rodata.*)
    . = ALIGN(4);
  } > FLASH

  .ARM.extab : { *(.ARM.extab* .gnu.linkonce.armextab.*) } > FLASH
  .ARM.exidx :
  {
    __exidx_start = .;
    *(.ARM.exidx* .gnu.linkonce.armexidx.*)
    __exidx_end = .;
  } > FLASH

  .init_array :
  {
    . = ALIGN(4);
    __init_array_start = .;
    KEEP(*(SORT(.init_array.*)))
    KEEP(*(.init_array))
    __init_array_end = .;
  } > FLASH

  .data :
  {
    . = ALIGN(4);
    _sdata = .;
    *(.data .data.*)
    . = ALIGN(4);
    _edata = .;
  } > SRAM AT> FLASH
  _sidata = LOADADDR(.data);

  .bss (NOLOAD) :
  {
    . = ALIGN(4);
    _sbss = .;
    *(.bss .bss.*)
    *(COMMON)
    . = ALIGN(4);
    _ebss = .;
  } > SRAM

  /* The stack sits right above .bss, so that the RAM in use is one contiguous block that
     the budget check can measure; an overflow runs into .bss rather than off the end of RAM. */
  .stack (NOLOAD) :
  {
    . = ALIGN(8);
    _sstack = .;
    . = . + _stack_size;
    . = ALIGN(8);
    _estack = .;
  } > SRAM

  /DISCARD/ : { *(.note.GNU-stack) *(.gnu_debuglink) *(.comment) }
}
