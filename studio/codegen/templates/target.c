/* @name@_target.c: bare-metal replay harness for Cortex-M (not part of the controller).
 *
 * Runs @name@_step over recorded raw measurements and counts the instructions of every step with
 * SysTick, for qemu-system-arm with instruction counting (-icount) and semihosting (newlib's
 * rdimon: stdio goes to the host). Usage (semihosting command line): PROG IN OUT, IN holding the
 * raw measurements as little-endian doubles, @n_inputs@ per sample. Writes to OUT per sample the
 * voltage (double), the SysTick ticks of the step and the fault bits (two uint32), and prints
 * one JSON line: samples, sizeof(@name@_state), the step's stack high-water mark (bytes), the
 * ticks of an empty measurement and of a calibration block of 1000 instructions.
 * Design hash: sha256:@design_hash@
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

#include "@name@.h"

#define SYST_CSR (*(volatile uint32_t*)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t*)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t*)0xE000E018u)
#define STACK_PAINT_WORDS 32768u /* 128 KB below the caller's frame */
#define PAINT 0xC5AC5AC5u

static @name@_state st;

static uint32_t ticks_since(uint32_t start) {
  return (start - SYST_CVR) & 0xFFFFFFu; /* SysTick counts down, 24 bits */
}

#define NOP10 __asm volatile("nop\n nop\n nop\n nop\n nop\n nop\n nop\n nop\n nop\n nop")
#define NOP100 NOP10; NOP10; NOP10; NOP10; NOP10; NOP10; NOP10; NOP10; NOP10; NOP10

static __attribute__((noinline)) uint32_t calibration(void) {
  uint32_t t0 = SYST_CVR;
  NOP100; NOP100; NOP100; NOP100; NOP100; NOP100; NOP100; NOP100; NOP100; NOP100;
  return ticks_since(t0);
}

static __attribute__((noinline)) uint32_t* stack_pointer(void) {
  uint32_t* sp;
  __asm volatile("mov %0, sp" : "=r"(sp));
  return sp;
}

static __attribute__((noinline)) void paint(uint32_t* top) {
  uint32_t i;
  for (i = 1; i <= STACK_PAINT_WORDS; ++i) top[-(long)i] = PAINT;
}

int main(int argc, char** argv) {
  @name@_outputs out;
  FILE* f;
  double* raw;
  double* volts;
  uint32_t* rec;
  long n, k;
  uint32_t t0, empty, cal, step_ticks, fault;
  uint32_t* top;
  uint32_t* low;
  if (argc != 3) {
    printf("usage: %s IN OUT\n", argc > 0 ? argv[0] : "target");
    return 2;
  }
  f = fopen(argv[1], "rb");
  if (f == NULL) {
    printf("cannot open %s\n", argv[1]);
    return 2;
  }
  fseek(f, 0, SEEK_END);
  n = ftell(f) / (long)(sizeof(double) * @n_inputs@);
  fseek(f, 0, SEEK_SET);
  raw = (double*)malloc(sizeof(double) * @n_inputs@ * (size_t)(n > 0 ? n : 1));
  if (raw == NULL || n < 1 || fread(raw, sizeof(double) * @n_inputs@, (size_t)n, f) != (size_t)n) {
    printf("cannot read %s\n", argv[1]);
    return 2;
  }
  fclose(f);
  volts = (double*)malloc(sizeof(double) * (size_t)n);
  rec = (uint32_t*)malloc(2 * sizeof(uint32_t) * (size_t)n);
  if (volts == NULL || rec == NULL) {
    printf("out of memory for %ld samples\n", n);
    return 2;
  }
  SYST_RVR = 0xFFFFFFu;
  SYST_CVR = 0u;
  SYST_CSR = 5u; /* enabled, processor clock, no interrupt */
  t0 = SYST_CVR;
  empty = ticks_since(t0);
  cal = calibration();
  top = stack_pointer() - 16; /* below paint()'s own frame */
  paint(top);
  @name@_init(&st);
  for (k = 0; k < n; ++k) {
    @name@_measurements m;
@assign_fields@
    t0 = SYST_CVR;
    fault = @name@_step(&st, &m, &out);
    step_ticks = ticks_since(t0);
    volts[k] = (double)out.voltage_v;
    rec[2 * k] = step_ticks;
    rec[2 * k + 1] = fault;
  }
  low = top - STACK_PAINT_WORDS; /* before any I/O: stdio has deeper frames than the step */
  while (low < top && *low == PAINT) ++low;
  f = fopen(argv[2], "wb");
  if (f == NULL) {
    printf("cannot open %s\n", argv[2]);
    return 2;
  }
  for (k = 0; k < n; ++k) {
    fwrite(&volts[k], sizeof(double), 1, f);
    fwrite(&rec[2 * k], sizeof(uint32_t), 2, f);
  }
  fclose(f);
  printf("{\"samples\": %ld, \"state_bytes\": %lu, \"stack_bytes\": %lu, \"empty_ticks\": %lu, "
         "\"calibration_ticks\": %lu, \"calibration_instructions\": 1000, \"design_hash\": \"%s\"}\n",
         n, (unsigned long)sizeof(@name@_state), (unsigned long)((uintptr_t)(top + 16) - (uintptr_t)low),
         (unsigned long)empty, (unsigned long)cal, @name@_design_hash);
  free(raw);
  free(volts);
  free(rec);
  return 0;
}
