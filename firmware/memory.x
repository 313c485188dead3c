/* mps2-an386 (Cortex-M4F) as qemu-system-arm models it: ZBT SSRAM1 (4 MiB at 0x0, code) and
 * SSRAM2/3 (4 MiB at 0x20000000, data). The regions below are the budget of a Cortex-M4 part with
 * 1 MiB of flash and 384 KiB of SRAM (an STM32F469 has 2 MiB and 384 KiB), so an image that links
 * here fits such a chip:
 *   FLASH  code, the blob and the test frames;
 *   STACK  16 KiB at the bottom of SRAM: an overflow runs off the start of SRAM into unmapped
 *          memory and faults, instead of overwriting the arena;
 *   RAM    .data and .bss (the arena: the blob's tensors and the portable tier's 64 KiB scratch).
 */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 1024K
  STACK : ORIGIN = 0x20000000, LENGTH = 16K
  RAM   : ORIGIN = 0x20004000, LENGTH = 368K
}

_stack_start = ORIGIN(STACK) + LENGTH(STACK);
/* The lowest stack address (cortex-m-rt checks it lies below _stack_start): the floor of the
 * stack painting (src/stack.rs). */
_stack_end = ORIGIN(STACK);
