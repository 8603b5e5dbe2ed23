/* @name@_bench.c: timing harness for @name@_step (not part of the controller).
 *
 * Usage: @name@_bench FILE REPEATS. FILE holds the raw measurements as little-endian doubles,
 * @n_inputs@ per sample (sample-major). All samples are loaded first; the record is then run
 * REPEATS times from @name@_init, timing every call with clock_gettime(CLOCK_MONOTONIC).
 * Prints one JSON object: per-call median, 99th and 99.9th percentile and max (ns, all calls);
 * wcet_ns, the slowest sample of the per-sample fastest repeat (the code's worst case on this
 * record without the host's preemptions); the timer overhead (ns, median of an empty timed
 * region); the mean per call of the fastest untimed pass (ns); and a checksum of the voltages
 * (so the calls cannot be optimised away).
 */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "@name@.h"

static long long now_ns(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (long long)ts.tv_sec * 1000000000LL + (long long)ts.tv_nsec;
}

static int cmp_ll(const void* a, const void* b) {
  long long x = *(const long long*)a, y = *(const long long*)b;
  return (x > y) - (x < y);
}

int main(int argc, char** argv) {
  static @name@_state st;
  @name@_outputs out;
  FILE* f;
  double* raw;
  long long* dt;
  long n, k, r, reps, total, idx = 0;
  long long t0, t1, overhead, untimed, wcet;
  double checksum = 0.0;
  if (!@NAME@_PRECISION_MATCHES()) {
    fprintf(stderr, "%s: built with %u-byte reals, the library with %u-byte reals\n", argv[0],
            (unsigned int)sizeof(@name@_real), @name@_real_bytes);
    return 3;
  }
  if (argc != 3) {
    fprintf(stderr, "usage: %s FILE REPEATS\n", argv[0]);
    return 2;
  }
  reps = atol(argv[2]);
  f = fopen(argv[1], "rb");
  if (f == NULL || reps < 1) {
    fprintf(stderr, "cannot open %s or bad REPEATS\n", argv[1]);
    return 2;
  }
  fseek(f, 0, SEEK_END);
  n = ftell(f) / (long)(sizeof(double) * @n_inputs@);
  fseek(f, 0, SEEK_SET);
  raw = (double*)malloc(sizeof(double) * @n_inputs@ * (size_t)(n > 0 ? n : 1));
  if (raw == NULL || n < 1 || fread(raw, sizeof(double) * @n_inputs@, (size_t)n, f) != (size_t)n) {
    fprintf(stderr, "cannot read %s\n", argv[1]);
    return 2;
  }
  fclose(f);
  total = n * reps;
  dt = (long long*)malloc(sizeof(long long) * (size_t)total);
  if (dt == NULL) return 2;
  for (k = 0; k < 1001; ++k) { /* timer overhead */
    t0 = now_ns();
    t1 = now_ns();
    dt[k % total] = t1 - t0;
  }
  qsort(dt, (size_t)(total < 1001 ? total : 1001), sizeof(long long), cmp_ll);
  overhead = dt[(total < 1001 ? total : 1001) / 2];
  for (r = 0; r < reps; ++r) {
    @name@_init(&st);
    for (k = 0; k < n; ++k) {
      @name@_measurements m;
@assign_fields@
      t0 = now_ns();
      @name@_step(&st, &m, &out);
      t1 = now_ns();
      dt[idx++] = t1 - t0;
      checksum += (double)out.voltage_v;
    }
  }
  /* per sample, the fastest of the repeats; the slowest sample of those is the code's own worst
     case on this record, without the preemptions a shared, non-real-time host adds */
  wcet = 0;
  for (k = 0; k < n; ++k) {
    long long best = dt[k];
    for (r = 1; r < reps; ++r) {
      if (dt[r * n + k] < best) best = dt[r * n + k];
    }
    if (best > wcet) wcet = best;
  }
  untimed = -1;
  for (r = 0; r < reps; ++r) { /* the fastest untimed pass */
    @name@_init(&st);
    t0 = now_ns();
    for (k = 0; k < n; ++k) {
      @name@_measurements m;
@assign_fields@
      @name@_step(&st, &m, &out);
      checksum += (double)out.voltage_v;
    }
    t1 = now_ns() - t0;
    if (untimed < 0 || t1 < untimed) untimed = t1;
  }
  qsort(dt, (size_t)total, sizeof(long long), cmp_ll);
  printf("{\"samples\": %ld, \"repeats\": %ld, \"median_ns\": %lld, \"p99_ns\": %lld, \"p999_ns\": %lld, "
         "\"max_ns\": %lld, \"wcet_ns\": %lld, \"timer_overhead_ns\": %lld, \"untimed_mean_ns\": %.1f, "
         "\"checksum\": %.17g}\n",
         n, reps, dt[total / 2], dt[(long)(0.99 * (double)(total - 1))], dt[(long)(0.999 * (double)(total - 1))],
         dt[total - 1], wcet, overhead, (double)untimed / (double)n, checksum);
  free(raw);
  free(dt);
  return 0;
}
