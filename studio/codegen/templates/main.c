/* @name@_main.c: example host program for hardware-in-the-loop style tests of @name@.
 *
 * Reads raw measurements as CSV on stdin, one sample per line:
 *     @csv_columns@
 * (a first line that does not start with a number is taken as a header and skipped; "nan" and
 * "inf" are accepted) and writes, per sample, "voltage_v,fault" on stdout. Exit status 2 on a
 * malformed line, 3 when the library was built in another precision than this program. This
 * file is not part of the controller: it is the only one using stdio.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "@name@.h"

#define N_COLUMNS @n_inputs@

static int parse_line(char* line, double* values) {
  char* p = line;
  char* end;
  int i;
  for (i = 0; i < N_COLUMNS; ++i) {
    values[i] = strtod(p, &end);
    if (end == p) return 0;
    p = end;
    while (*p == ' ' || *p == '\t') ++p;
    if (i < N_COLUMNS - 1) {
      if (*p != ',') return 0;
      ++p;
    }
  }
  while (*p == ' ' || *p == '\t' || *p == '\r' || *p == '\n') ++p;
  return *p == '\0';
}

int main(void) {
  static @name@_state st;
  @name@_measurements m;
  @name@_outputs out;
  char line[1024];
  double values[N_COLUMNS];
  long lineno = 0;
  if (!@NAME@_PRECISION_MATCHES()) {
    fprintf(stderr, "@name@_main: built with %u-byte reals, the library with %u-byte reals: rebuild both with the "
            "same @NAME@_REAL\n", (unsigned int)sizeof(@name@_real), @name@_real_bytes);
    return 3;
  }
  @name@_init(&st);
  printf("voltage_v,fault\n");
  while (fgets(line, sizeof line, stdin) != NULL) {
    ++lineno;
    if (strchr(line, '\n') == NULL && !feof(stdin)) {
      fprintf(stderr, "line %ld: longer than %d characters\n", lineno, (int)sizeof line - 1);
      return 2;
    }
    if (lineno == 1 && !parse_line(line, values)) continue; /* header */
    if (line[0] == '\n' || line[0] == '\r' || line[0] == '\0') continue;
    if (!parse_line(line, values)) {
      fprintf(stderr, "line %ld: expected %d comma-separated numbers (@csv_columns@)\n", lineno, N_COLUMNS);
      return 2;
    }
@assign_fields@
    @name@_step(&st, &m, &out);
    printf("%.17g,%u\n", (double)out.voltage_v, out.fault);
  }
  return 0;
}
