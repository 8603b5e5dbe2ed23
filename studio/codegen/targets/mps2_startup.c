/* Start-up code for the ARM MPS2 boards as emulated by qemu-system-arm (mps2-an386: Cortex-M4,
 * mps2-an500: Cortex-M7), for the replay harness <name>_target.c: the vector table, the FPU
 * switched on, then newlib's rdimon start-up (semihosting: stdio and the command line through
 * the debugger interface, here qemu's). Not part of any controller. */
#include <stdint.h>

extern void _start(void);
extern uint32_t __stack_top;
void Reset_Handler(void);

static void Default_Handler(void) {
  for (;;) {
  }
}

__attribute__((section(".vectors"), used)) static void (*const vectors[16])(void) = {
    (void (*)(void))(&__stack_top), Reset_Handler, Default_Handler, Default_Handler, Default_Handler,
    Default_Handler, Default_Handler, 0, 0, 0, 0, Default_Handler, Default_Handler, 0, Default_Handler,
    Default_Handler};

void Reset_Handler(void) {
  volatile uint32_t* cpacr = (volatile uint32_t*)0xE000ED88u;
  *cpacr |= (0xFu << 20); /* CP10 and CP11: full access to the FPU */
  __asm volatile("dsb\n isb");
  _start();
  for (;;) {
  }
}
