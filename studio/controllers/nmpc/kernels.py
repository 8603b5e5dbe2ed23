"""Loop C for the two heavy pieces of the RTI step, equal to their CasADi definitions.

CasADi generates straight-line C: the condensing (``RTIFunctions.condense_all``) and the QP
(``BoxQP.solve_from_zero``) become about 200 kB of code and ~130,000 operations per step, most
of them on structural zeros: the sensitivities of later inputs and the masked (active) rows of
the reduced Newton systems. The C below computes the same numbers with loops that skip them, in
the same order of floating-point operations as the CasADi expressions (so the results equal
CasADi's evaluation of the same Functions, which ``tests/test_nmpc_codegen.py`` checks):

* ``condense``: per interval, ``G_next[:, c] = A G[:, c]`` for the earlier inputs ``c < j``, ``B``
  for ``c = j``, nothing later; ``J = Rx G_next (+ Ru)``; ``H += J' J`` and ``g += J' r`` on the
  leading ``(j+1) x (j+1)`` block (everything else adds exact zeros in the CasADi version);
* ``box_qp``: the iterations of :class:`~studio.controllers.nmpc.qp.BoxQP` from ``d = 0``; the
  masked Cholesky factorisation and solves run over the free variables only (the active rows are
  exact zeros and unit diagonals in the masked matrix), and the iterations stop early once an
  iteration returns its input unchanged (bit for bit): the remaining ones would return it again.

Each returns the C source of one function with CasADi's calling convention
``int @fn@(const real** arg, real** res, int* iw, real* w, int mem)`` and its work sizes;
``@real@``, ``@MATH@`` and ``@LIT@`` are the program's real type, math-function and constant
macros (filled in by :mod:`studio.codegen`, which controllers do not import).
"""

from __future__ import annotations

from studio.controllers.nmpc.qp import ACTIVE_EPS, STEP_LENGTHS


def _sum(terms: list[str]) -> str:
    """``((t0 + t1) + t2) ...``: C evaluates ``+`` left to right, CasADi's sums are in this order."""
    return " + ".join(terms)


def condense_kernel(N: int, nx: int, nr: int) -> dict:
    """The condensing loop for ``N`` intervals, ``nx`` states and ``nr`` residuals per node."""
    col_rows = "\n".join(f"        col[{r}] = {_sum([f'A[{k * nx + r}] * Gc[{k}]' for k in range(nx)])};"
                         for r in range(nx))
    j_rows = "\n".join(f"        Jc[{r}] = {_sum([f'Rx[{k * nr + r}] * Gc[{k}]' for k in range(nx)])};"
                       for r in range(nr))
    j_rows_last = "\n".join(f"      Jc[{r}] = {_sum([f'Rx[{k * nr + r}] * Gc[{k}]' for k in range(nx)])} + Ru[{r}];"
                            for r in range(nr))
    dot_ic = _sum([f"Ji[{r}] * Jc[{r}]" for r in range(nr)])
    dot_cr = _sum([f"Jc[{r}] * res_j[{r}]" for r in range(nr)])
    src = f"""
/* Condensing (RTIFunctions.condense_all): N = {N} intervals, {nx} states, {nr} residuals per node.
 * arg: A_all ({nx}x{nx} per interval), B_all, r_all, Rx_all ({nr}x{nx}), Ru_all; res: H ({N}x{N}), g, G_N ({nx}x{N});
 * all column-major. The sensitivity matrix G of inputs 0..j-1 is updated in place, column by column. */
int @fn@(const @real@** arg, @real@** res, int* iw, @real@* w, int mem) {{
  @real@* H = res[0];
  @real@* g = res[1];
  @real@* G = res[2];
  @real@* col = w;            /* {nx}: one new column of G */
  @real@* J = w + {nx};        /* {nr}x{N}: residual sensitivities of this node */
  int i, j, c, r;
  (void)iw;
  (void)mem;
  if (H == 0 || g == 0 || G == 0) return 1;
  for (i = 0; i < {N * N}; ++i) H[i] = @LIT@(0.0);
  for (i = 0; i < {N}; ++i) g[i] = @LIT@(0.0);
  for (i = 0; i < {nx * N}; ++i) G[i] = @LIT@(0.0);
  for (j = 0; j < {N}; ++j) {{
    const @real@* A = arg[0] + j * {nx * nx};
    const @real@* B = arg[1] + j * {nx};
    const @real@* res_j = arg[2] + j * {nr};
    const @real@* Rx = arg[3] + j * {nr * nx};
    const @real@* Ru = arg[4] + j * {nr};
    /* G_next = A G + B e_j' */
    for (c = 0; c < j; ++c) {{
      @real@* Gc = G + c * {nx};
{col_rows}
      for (r = 0; r < {nx}; ++r) Gc[r] = col[r];
    }}
    for (r = 0; r < {nx}; ++r) G[j * {nx} + r] = B[r];
    /* J = Rx G_next + Ru e_j' */
    for (c = 0; c < j; ++c) {{
      const @real@* Gc = G + c * {nx};
      @real@* Jc = J + c * {nr};
{j_rows}
    }}
    {{
      const @real@* Gc = G + j * {nx};
      @real@* Jc = J + j * {nr};
{j_rows_last}
    }}
    /* H += J' J, g += J' r on the leading block */
    for (c = 0; c <= j; ++c) {{
      const @real@* Jc = J + c * {nr};
      for (i = 0; i <= c; ++i) {{
        const @real@* Ji = J + i * {nr};
        H[c * {N} + i] += {dot_ic};
      }}
      g[c] += {dot_cr};
    }}
  }}
  /* the lower triangle: the same sums (CasADi's H is symmetric by construction) */
  for (c = 0; c < {N}; ++c) {{
    for (i = c + 1; i < {N}; ++i) H[c * {N} + i] = H[i * {N} + c];
  }}
  return 0;
}}
"""
    return {"source": src, "sz_iw": 0, "sz_w": nx + nr * N}


def box_qp_kernel(n: int, iterations: int) -> dict:
    """The box-QP iterations for ``n`` variables, ``iterations`` of them, from ``d = 0``."""
    steps = ", ".join(f"@LIT@({a!r})" for a in STEP_LENGTHS)
    mv_sum = _sum([f"Hi[{k * n}] * x[{k}]" for k in range(n)])
    src = f"""
/* Box QP (BoxQP.solve_from_zero): n = {n}, at most {iterations} iterations from d = 0, then the
 * projected-gradient norm. arg: H ({n}x{n}, column-major), g, lb, ub; res: d, pg. */
#define QP_N {n}
static const @real@ qp_step_lengths[{len(STEP_LENGTHS)}] = {{{steps}}};

static @real@ qp_clip(@real@ x, @real@ lo, @real@ hi) {{
  return @MATH@(fmin)(@MATH@(fmax)(x, lo), hi);
}}

/* z = H x (the sum over k in increasing order, as CasADi's mtimes) */
static void qp_mv(const @real@* H, const @real@* x, @real@* z) {{
  int i;
  for (i = 0; i < QP_N; ++i) {{
    const @real@* Hi = H + i;
    z[i] = {mv_sum};
  }}
}}

static @real@ qp_dot(const @real@* x, const @real@* y) {{
  @real@ s = x[0] * y[0];
  int i;
  for (i = 1; i < QP_N; ++i) s += x[i] * y[i];
  return s;
}}

static @real@ qp_cost(const @real@* H, const @real@* g, const @real@* x, @real@* tmp) {{
  qp_mv(H, x, tmp);
  return @LIT@(0.5) * qp_dot(x, tmp) + qp_dot(g, x);
}}

/* The Cholesky factor L of H over the free variables (act[i] == 0), kept in the work memory with
 * its mask: a solve with the same mask as the last factorisation reuses it (the factorisation is
 * a deterministic function of H and the mask, so reusing it gives the same numbers). */
typedef struct {{
  @real@* L;
  @real@* inv_diag;
  @real@* mask;
  int* free_idx;
  int nf;
  int valid;
}} qp_factor;

static void qp_factorise(const @real@* H, const @real@* act, qp_factor* f) {{
  int nf = 0, a, b, c, i, j, same = f->valid;
  @real@* L = f->L;
  for (i = 0; i < QP_N; ++i) {{
    if (act[i] != f->mask[i]) same = 0;
  }}
  if (same) return;
  for (i = 0; i < QP_N; ++i) {{
    f->mask[i] = act[i];
    if (act[i] == @LIT@(0.0)) f->free_idx[nf++] = i;
  }}
  f->nf = nf;
  f->valid = 1;
  for (b = 0; b < nf; ++b) {{
    j = f->free_idx[b];
    {{
      @real@ s = H[j * QP_N + j];
      for (c = 0; c < b; ++c) s = s - L[c * QP_N + b] * L[c * QP_N + b];
      L[b * QP_N + b] = @MATH@(sqrt)(s);
      f->inv_diag[b] = @LIT@(1.0) / L[b * QP_N + b];
    }}
    for (a = b + 1; a < nf; ++a) {{
      @real@ t = H[j * QP_N + f->free_idx[a]];
      for (c = 0; c < b; ++c) t = t - L[c * QP_N + a] * L[c * QP_N + b];
      L[b * QP_N + a] = t * f->inv_diag[b];
    }}
  }}
}}

/* x with x_A = 0 and H_FF x_F = rhs_F: the masked solve of BoxQP over the free variables */
static void qp_masked_solve(const @real@* H, const @real@* act, const @real@* rhs, @real@* x, @real@* y,
                            qp_factor* f) {{
  int a, c, k, i, nf;
  const @real@* L;
  qp_factorise(H, act, f);
  nf = f->nf;
  L = f->L;
  for (i = 0; i < QP_N; ++i) x[i] = @LIT@(0.0);
  for (a = 0; a < nf; ++a) {{
    @real@ t = rhs[f->free_idx[a]];
    for (c = 0; c < a; ++c) t = t - L[c * QP_N + a] * y[c];
    y[a] = t * f->inv_diag[a];
  }}
  for (a = nf - 1; a >= 0; --a) {{
    @real@ t = y[a];
    for (k = a + 1; k < nf; ++k) t = t - L[a * QP_N + k] * x[f->free_idx[k]];
    x[f->free_idx[a]] = t * f->inv_diag[a];
  }}
}}

/* z = H x over the nonzero entries of x only (the zero products CasADi adds change nothing) */
static void qp_mv_sparse(const @real@* H, const @real@* x, @real@* z) {{
  int i, k, first = 1;
  for (i = 0; i < QP_N; ++i) z[i] = @LIT@(0.0);
  for (k = 0; k < QP_N; ++k) {{
    if (x[k] != @LIT@(0.0)) {{
      const @real@* Hk = H + k * QP_N;
      if (first) {{
        for (i = 0; i < QP_N; ++i) z[i] = Hk[i] * x[k];
        first = 0;
      }} else {{
        for (i = 0; i < QP_N; ++i) z[i] += Hk[i] * x[k];
      }}
    }}
  }}
}}

int @fn@(const @real@** arg, @real@** res, int* iw, @real@* w, int mem) {{
  const @real@* H = arg[0];
  const @real@* g = arg[1];
  const @real@* lb = arg[2];
  const @real@* ub = arg[3];
  @real@* d = w;
  @real@* G = d + QP_N;
  @real@* t = G + QP_N;
  @real@* act = t + QP_N;
  @real@* d_act = act + QP_N;
  @real@* rhs = d_act + QP_N;
  @real@* xs = rhs + QP_N;
  @real@* step = xs + QP_N;
  @real@* Hs = step + QP_N;
  @real@* x1 = Hs + QP_N;
  @real@* G1 = x1 + QP_N;
  @real@* p = G1 + QP_N;
  @real@* best = p + QP_N;
  @real@* da = best + QP_N;
  @real@* tmp = da + QP_N;
  @real@* inv_diag = tmp + QP_N;
  @real@* y = inv_diag + QP_N;
  @real@* mask = y + QP_N;
  @real@* L = mask + QP_N;
  qp_factor fac;
  int it, i, m, same;
  (void)mem;
  (void)res;
  fac.L = L;
  fac.inv_diag = inv_diag;
  fac.mask = mask;
  fac.free_idx = iw;
  fac.nf = 0;
  fac.valid = 0;
  for (i = 0; i < QP_N; ++i) d[i] = @LIT@(0.0);
  for (it = 0; it < {iterations}; ++it) {{
    @real@ curv, alpha, eps, bq;
    /* 1. active-set point and exact line search on the segment to it */
    qp_mv(H, d, G);
    for (i = 0; i < QP_N; ++i) {{
      @real@ lo, hi;
      G[i] = G[i] + g[i];
      t[i] = d[i] - G[i] / H[i * QP_N + i];
      lo = t[i] <= lb[i] ? @LIT@(1.0) : @LIT@(0.0);
      hi = t[i] >= ub[i] ? @LIT@(1.0) : @LIT@(0.0);
      act[i] = (lo != @LIT@(0.0) || hi != @LIT@(0.0)) ? @LIT@(1.0) : @LIT@(0.0);
      d_act[i] = lo * lb[i] + hi * ub[i];
    }}
    qp_mv_sparse(H, d_act, tmp);
    for (i = 0; i < QP_N; ++i) rhs[i] = -(g[i] + tmp[i]);
    qp_masked_solve(H, act, rhs, xs, y, &fac);
    for (i = 0; i < QP_N; ++i) step[i] = qp_clip((@LIT@(1.0) - act[i]) * xs[i] + d_act[i], lb[i], ub[i]) - d[i];
    qp_mv(H, step, Hs);
    curv = qp_dot(step, Hs);
    alpha = curv > @LIT@(0.0) ? @MATH@(fmin)(@MATH@(fmax)(-qp_dot(G, step) / curv, @LIT@(0.0)), @LIT@(1.0)) : @LIT@(0.0);
    eps = @LIT@(0.0);
    for (i = 0; i < QP_N; ++i) {{
      x1[i] = d[i] + alpha * step[i];
      G1[i] = G[i] + alpha * Hs[i];
      eps = @MATH@(fmax)(eps, @MATH@(fabs)(x1[i] - qp_clip(x1[i] - G1[i], lb[i], ub[i])));
    }}
    eps = @MATH@(fmin)(@LIT@({ACTIVE_EPS!r}), eps);
    /* 2. projected Newton from there: the lowest cost among the step lengths, or no step */
    for (i = 0; i < QP_N; ++i) {{
      int a1 = (x1[i] <= lb[i] + eps && G1[i] > @LIT@(0.0)) || (x1[i] >= ub[i] - eps && G1[i] < @LIT@(0.0));
      act[i] = a1 ? @LIT@(1.0) : @LIT@(0.0);
      rhs[i] = -G1[i];
    }}
    qp_masked_solve(H, act, rhs, p, y, &fac);
    for (i = 0; i < QP_N; ++i) p[i] = p[i] - act[i] * G1[i] / H[i * QP_N + i];
    for (i = 0; i < QP_N; ++i) best[i] = x1[i];
    bq = qp_cost(H, g, x1, tmp);
    for (m = 0; m < {len(STEP_LENGTHS)}; ++m) {{
      @real@ qa;
      for (i = 0; i < QP_N; ++i) da[i] = qp_clip(x1[i] + qp_step_lengths[m] * p[i], lb[i], ub[i]);
      qa = qp_cost(H, g, da, tmp);
      if (qa < bq) {{
        for (i = 0; i < QP_N; ++i) best[i] = da[i];
        bq = qa;
      }}
    }}
    same = 1;
    for (i = 0; i < QP_N; ++i) {{
      if (best[i] != d[i]) same = 0;
      d[i] = best[i];
    }}
    if (same) break; /* a fixed point: every further iteration returns d again */
  }}
  if (res[0]) for (i = 0; i < QP_N; ++i) res[0][i] = d[i];
  if (res[1]) {{
    @real@ pg = @LIT@(0.0);
    qp_mv(H, d, G);
    for (i = 0; i < QP_N; ++i) {{
      G[i] = G[i] + g[i];
      pg = @MATH@(fmax)(pg, @MATH@(fabs)(d[i] - qp_clip(d[i] - G[i], lb[i], ub[i])));
    }}
    res[1][0] = pg;
  }}
  return 0;
}}
#undef QP_N
"""
    return {"source": src, "sz_iw": n, "sz_w": 18 * n + n * n}
