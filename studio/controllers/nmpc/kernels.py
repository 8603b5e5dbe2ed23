"""Loop C for the three heavy pieces of the RTI step, equal to their CasADi definitions.

CasADi generates straight-line C: the trajectory (``RTIFunctions.trajectory``), the condensing
(``RTIFunctions.condense_all``) and the QP (``BoxQP.solve_from_zero``) become hundreds of kB of
code, most of the QP's and the condensing's operations on structural zeros (sensitivities of
later inputs, zeros of the residual Jacobians, the masked rows of the reduced Newton systems).
The C below computes the same numbers with loops that skip them, in the same order of
floating-point operations as the CasADi expressions, so that the results equal CasADi's
evaluation of the same Functions bit for bit (``tests/test_codegen_nmpc.py``); where CasADi
rewrites an expression (it evaluates ``t * (1 / l)`` as ``t / l``) the C does what CasADi does:

* ``trajectory``: the interval Function (simulation and linearisation, CasADi's C) called once
  per interval in a loop, its outputs written straight into the stacked arrays;
* ``condense``: per interval, ``G_next = A G`` on the columns of the earlier inputs (two rows of
  ``A`` held at a time), ``B`` for this one; the rows of ``J = Rx G_next (+ Ru)`` over the
  structural nonzeros of ``Rx``, a row skipped where it is zero at that node; then each entry of
  ``H`` and ``g`` one sum over the kept rows (two columns at a time), in the twin's order;
* ``box_qp``: the iterations of :class:`~studio.controllers.nmpc.qp.BoxQP` from ``d = 0``, ended
  by the first point that meets the tolerance (the twin returns it unchanged from then on); the
  masked Cholesky factorisation and solves run over the free variables only (the active rows are
  exact zeros and unit diagonals in the masked matrix), a new mask refactorises only the rows
  from its first change (the leading ones are the same numbers), and products with ``H`` skip
  the zero entries of the vector.

Each returns the C source of one function with CasADi's calling convention
``int @fn@(const real** arg, real** res, int* iw, real* w, int mem)`` and its work sizes;
``@real@``, ``@MATH@``, ``@LIT@`` and ``@HUGE@`` are the program's real type, math-function,
constant and infinity macros, ``@helper:NAME@`` a CasADi Function the kernel calls (filled in by
:mod:`studio.codegen`, which controllers do not import).
"""

from __future__ import annotations

from studio.controllers.nmpc.qp import ACTIVE_EPS, STEP_LENGTHS


def _sum(terms: list[str]) -> str:
    """``((t0 + t1) + t2) ...``: C evaluates ``+`` left to right, CasADi's sums are in this order."""
    return " + ".join(terms)


def trajectory_kernel(N: int, nx: int, nr: int, factors, i_ag: int, i_dF: int | None, linearise) -> dict:
    """The simulation and linearisation over the horizon (``RTIFunctions.trajectory``): the
    interval Function ``linearise`` called ``N`` times in a loop, its outputs written straight into
    the stacked arrays. ``factors``: the ground-acceleration factors at the nodes ``0..N``;
    ``i_ag``, ``i_dF``: the estimate's ground-acceleration and force-error entries (``i_dF``
    ``None``: the force error is left out of the prediction)."""
    fac = ", ".join(f"@LIT@({float(f)!r})" for f in factors)
    sz_arg, sz_res = linearise.sz_arg(), linearise.sz_res()
    own = 2 * nx + 3
    src = f"""
/* Trajectory (RTIFunctions.trajectory): N = {N} intervals of {nx} states, each the interval Function
 * (x, u, ag0, ag1, dF) -> (x_next, A, B, r, Rx, Ru, cost) called on the previous x_next.
 * arg: z_filt (the estimate: x = its first {nx} entries, ground acceleration at {i_ag}), u_bar ({N});
 * res: A_all, B_all, r_all, Rx_all, Ru_all (stacked interval by interval), cost (the sum), x_N. */
static const @real@ traj_ground_factor[{N + 1}] = {{{fac}}};

int @fn@(const @real@** arg, @real@** res, int* iw, @real@* w, int mem) {{
  const @real@* z = arg[0];
  const @real@* u = arg[1];
  const @real@* a2[{sz_arg}];
  @real@* r2[{sz_res}];
  @real@* x = w;
  @real@* x_next = w + {nx};
  @real@* ag = w + {2 * nx};   /* ag0, ag1 of the interval, its cost */
  @real@ cost = @LIT@(0.0), ag_hat;
  int j, i;
  (void)mem;
  if (z == 0 || u == 0) return 1;
  for (i = 0; i < {nx}; ++i) x[i] = z[i];
  ag_hat = z[{i_ag}];
  for (j = 0; j < {N}; ++j) {{
    @real@* t;
    ag[0] = traj_ground_factor[j] * ag_hat;
    ag[1] = traj_ground_factor[j + 1] * ag_hat;
    a2[0] = x;
    a2[1] = u + j;
    a2[2] = ag;
    a2[3] = ag + 1;
    a2[4] = {"0" if i_dF is None else f"z + {i_dF}"};
    r2[0] = x_next;
    r2[1] = res[0] ? res[0] + j * {nx * nx} : 0;
    r2[2] = res[1] ? res[1] + j * {nx} : 0;
    r2[3] = res[2] ? res[2] + j * {nr} : 0;
    r2[4] = res[3] ? res[3] + j * {nr * nx} : 0;
    r2[5] = res[4] ? res[4] + j * {nr} : 0;
    r2[6] = ag + 2;
    if (@helper:linearise@(a2, r2, iw, w + {own}, 0)) return 1;
    cost = j == 0 ? ag[2] : cost + ag[2];
    t = x;
    x = x_next;
    x_next = t;
  }}
  if (res[5]) res[5][0] = cost;
  if (res[6]) for (i = 0; i < {nx}; ++i) res[6][i] = x[i];
  return 0;
}}
"""
    return {"source": src, "sz_iw": int(linearise.sz_iw()), "sz_w": own + int(linearise.sz_w()),
            "helpers": {"linearise": linearise}}


def condense_kernel(N: int, nx: int, nr: int, rx_pattern, ru_pattern=()) -> dict:
    """The condensing loop for ``N`` intervals, ``nx`` states and ``nr`` residuals per node;
    ``rx_pattern``, ``ru_pattern``: the structural nonzeros ``(row, column)`` of the residual
    Jacobians ``dr/dx`` and ``dr/du`` (the others are exact zeros, skipped)."""
    rx = sorted((int(r), int(c)) for r, c in rx_pattern)
    ru = sorted({int(r) for r, _ in ru_pattern})
    rx_cols = [[c for r, c in rx if r == k] for k in range(nr)]
    rx_loads = "\n".join(f"    const @real@ rx{r}_{c} = Rx[{c * nr + r}];" for r, c in rx)
    ru_loads = "\n".join(f"    const @real@ ru{r} = Ru[{r}];" for r in ru)
    live = []
    for k in range(nr):
        tests = [f"rx{k}_{c} != @LIT@(0.0)" for c in rx_cols[k]] + ([f"ru{k} != @LIT@(0.0)"] if k in ru else [])
        live.append(f"    Jr[{k}] = 0;" if not tests else
                    f"    Jr[{k}] = ({' || '.join(tests)}) ? J + {N} * nk++ : 0;\n"
                    f"    if (Jr[{k}]) rk[nk - 1] = res_j[{k}];")
    # G_next = A G, two rows of A at a time held in registers, over the columns of G
    passes = []
    for r0 in range(0, nx, 2):
        rows = [r for r in (r0, r0 + 1) if r < nx]
        coef = "\n".join(f"      const @real@ a{r}_{k} = A[{k * nx + r}];" for r in rows for k in range(nx))
        body = "\n".join(["        const @real@ " + ", ".join(f"g{k} = Go[{k}]" for k in range(nx)) + ";"]
                         + [f"        Gn[{r}] = {_sum([f'a{r}_{k} * g{k}' for k in range(nx)])};" for r in rows])
        passes.append(f"""    {{
{coef}
      for (c = 0; c < j; ++c) {{
        const @real@* Go = G_old + c * {nx};
        @real@* Gn = G_new + c * {nx};
{body}
      }}
    }}""")

    def j_entries(col: str, with_ru: bool) -> str:
        out = []
        for k in range(nr):
            terms = [f"rx{k}_{c} * Gn[{c}]" for c in rx_cols[k]]
            if with_ru and k in ru:
                terms.append(f"ru{k}")
            if terms:
                out.append(f"      if (Jr[{k}]) Jr[{k}][{col}] = {_sum(terms)};")
        return "\n".join(out)

    b_col = "\n".join(f"      Gn[{r}] = B[{r}];" for r in range(nx))
    src = f"""
/* Condensing (RTIFunctions.condense_all): N = {N} intervals, {nx} states, {nr} residuals per node.
 * arg: A_all ({nx}x{nx} per interval), B_all, r_all, Rx_all ({nr}x{nx}), Ru_all; res: H ({N}x{N}), g, G_N ({nx}x{N});
 * all column-major. The sensitivities G of inputs 0..j-1 go from one buffer to the other node by
 * node (the last node writes G_N); the rows of J = dr/du of every node are kept, except those of
 * a residual whose Jacobian row is zero at that node (they add exact zeros), and each entry of H
 * and g is one sum over the kept rows, in the order of the CasADi twin (node by node, residual by
 * residual). */
int @fn@(const @real@** arg, @real@** res, int* iw, @real@* w, int mem) {{
  @real@* H = res[0];
  @real@* g = res[1];
  @real@* J = w;                      /* the kept rows of J, {N} entries each (columns 0..j of node j) */
  @real@* rk = w + {N * nr * N};      /* the residual of each kept row */
  @real@* G_old;
  @real@* G_new;
  int* first = iw;                    /* the first kept row of each node */
  int i, j, c, q, nk = 0;
  (void)mem;
  if (H == 0 || g == 0 || res[2] == 0) return 1;
  /* node j writes buffer (j + N - 1) % 2: node N-1 writes res[2] */
  G_old = {"res[2]" if N % 2 == 0 else "w + " + str(N * nr * N + N * nr)};
  G_new = {"w + " + str(N * nr * N + N * nr) if N % 2 == 0 else "res[2]"};
  for (j = 0; j < {N}; ++j) {{
    const @real@* A = arg[0] + j * {nx * nx};
    const @real@* B = arg[1] + j * {nx};
    const @real@* res_j = arg[2] + j * {nr};
    const @real@* Rx = arg[3] + j * {nr * nx};
    const @real@* Ru = arg[4] + j * {nr};
    @real@* Jr[{nr}];
{rx_loads}
{ru_loads}
    (void)Rx;
    (void)Ru;
    first[j] = nk;
{chr(10).join(live)}
    /* G_next = A G + B e_j' (columns 0..j-1, then j), J = Rx G_next + Ru e_j' */
{chr(10).join(passes)}
    for (c = 0; c < j; ++c) {{
      const @real@* Gn = G_new + c * {nx};
{j_entries("c", False)}
    }}
    {{
      @real@* Gn = G_new + j * {nx};
{b_col}
{j_entries("j", True)}
    }}
    {{
      @real@* t = G_old;
      G_old = G_new;
      G_new = t;
    }}
  }}
  first[{N}] = nk;
  /* H[i, c] (i <= c) and g[c]: sums over the kept rows of the nodes c..N-1, two columns c, c + 1
   * at a time (the rows of node c count for column c only, and come first) */
  for (c = 0; c + 2 <= {N}; c += 2) {{
    const int q0 = first[c], q1 = first[c + 1];
    @real@ s = @LIT@(0.0), t = @LIT@(0.0);
    for (q = q0; q < q1; ++q) s += J[q * {N} + c] * rk[q];
    for (; q < nk; ++q) {{
      s += J[q * {N} + c] * rk[q];
      t += J[q * {N} + c + 1] * rk[q];
    }}
    g[c] = s;
    g[c + 1] = t;
    i = 0;
@HPAIRS@
    {{
      const @real@* Jq = J + q1 * {N} + c + 1;
      t = @LIT@(0.0);
      for (q = q1; q < nk; ++q, Jq += {N}) t += *Jq * *Jq;
      H[(c + 1) * {N} + c + 1] = t;
    }}
  }}
  for (; c < {N}; ++c) {{ /* an odd N: the last column alone */
    const int q0 = first[c];
    @real@ s = @LIT@(0.0);
    for (q = q0; q < nk; ++q) s += J[q * {N} + c] * rk[q];
    g[c] = s;
    for (i = 0; i <= c; ++i) {{
      s = @LIT@(0.0);
      for (q = q0; q < nk; ++q) s += J[q * {N} + i] * J[q * {N} + c];
      H[c * {N} + i] = s;
    }}
  }}
  /* the lower triangle: the same sums (CasADi's H is symmetric by construction) */
  for (c = 0; c < {N}; ++c) {{
    for (i = c + 1; i < {N}; ++i) H[c * {N} + i] = H[i * {N} + c];
  }}
  return 0;
}}
"""
    hpairs = []
    for width in (4, 2, 1):
        init = ", ".join([f"s{k} = @LIT@(0.0)" for k in range(width)] + [f"t{k} = @LIT@(0.0)" for k in range(width)])
        own = "\n".join(f"          s{k} += Jq[{k}] * jc;" for k in range(width))
        both = "\n".join(f"          s{k} += Jq[{k}] * jc;\n          t{k} += Jq[{k}] * jd;" for k in range(width))
        st = "\n".join(f"      H[c * {N} + i + {k}] = s{k};\n      H[(c + 1) * {N} + i + {k}] = t{k};" for k in range(width))
        head = f"for (; i + {width} <= c + 1; i += {width})" if width == 4 else f"if (i + {width} <= c + 1)"
        tail = "" if width == 4 else f"\n      i += {width};"
        hpairs.append(f"""    {head} {{
      @real@ {init};
      const @real@* Jq = J + q0 * {N} + i;
      for (q = q0; q < q1; ++q, Jq += {N}) {{
        const @real@ jc = Jq[c - i];
{own.replace("          ", "        ")}
      }}
      for (; q < nk; ++q, Jq += {N}) {{
        const @real@ jc = Jq[c - i], jd = Jq[c + 1 - i];
{both.replace("          ", "        ")}
      }}
{st}{tail}
    }}""")
    src = src.replace("@HPAIRS@", "\n".join(hpairs))
    return {"source": src, "sz_iw": N + 1, "sz_w": N * nr * N + N * nr + nx * N}


def _unrolled_dot(n: int, x: str, y: str) -> str:
    """``x[0]*y[0] + x[1]*y[1] + ...`` over ``n`` entries, left to right."""
    return _sum([f"{x}[{k}] * {y}[{k}]" for k in range(n)])


def box_qp_kernel(n: int, iterations: int, tolerance: float) -> dict:
    """The box-QP iterations for ``n`` variables, at most ``iterations`` of them, from ``d = 0``,
    stopping once the projected-gradient norm is at most ``tolerance``."""
    steps = ", ".join(f"@LIT@({a!r})" for a in STEP_LENGTHS)
    axpy_first = "\n".join(f"      z[{i}] = Hk[{i}] * xk;" for i in range(n))
    axpy_rest = "\n".join(f"      z[{i}] += Hk[{i}] * xk;" for i in range(n))
    # qp_sub_dot: case m subtracts entry 0 (m before the end), then falls through to the rest
    cases = []
    for m in range(n - 1, 0, -1):
        cases.append(f"    case {m}:\n      t = t - xe[-{m}] * ye[-{m}];\n      QP_FALLTHROUGH; /* fall through */")
    subdot_cases = "\n".join(cases)
    cases2 = []
    for m in range(n - 1, 0, -1):
        cases2.append(f"    case {m}:\n      a = a - x0e[-{m}] * ye[-{m}];\n      b = b - x1e[-{m}] * ye[-{m}];\n"
                      "      QP_FALLTHROUGH; /* fall through */")
    subdot2_cases = "\n".join(cases2)
    src = f"""
/* Box QP (BoxQP.solve_from_zero): n = {n}, at most {iterations} iterations from d = 0, stopping once the
 * projected-gradient norm is at most {tolerance!r}; then that norm (+inf if H, g, lb or ub is not finite).
 * arg: H ({n}x{n}, column-major, symmetric bit for bit as the condensing builds it: the kernel reads
 * its columns where CasADi reads its rows), g, lb, ub; res: d, pg. */
#define QP_N {n}
#if defined(__GNUC__)
#define QP_INLINE static inline __attribute__((always_inline))
#else
#define QP_INLINE static inline
#endif
#if defined(__has_attribute)
#if __has_attribute(fallthrough)
#define QP_FALLTHROUGH __attribute__((fallthrough))
#endif
#endif
#ifndef QP_FALLTHROUGH
#define QP_FALLTHROUGH do {{ }} while (0)
#endif
static const @real@ qp_step_lengths[{len(STEP_LENGTHS)}] = {{{steps}}};

/* fmax and fmin (a NaN argument gives the other one); single precision compares, since a
 * Cortex-M4F has no instruction for them and newlib's fmaxf is a call */
static @real@ qp_fmax(@real@ x, @real@ y) {{
  if (sizeof(@real@) < sizeof(double)) return (x > y || isnan(y)) ? x : y;
  return @MATH@(fmax)(x, y);
}}

static @real@ qp_fmin(@real@ x, @real@ y) {{
  if (sizeof(@real@) < sizeof(double)) return (x < y || isnan(y)) ? x : y;
  return @MATH@(fmin)(x, y);
}}

static @real@ qp_clip(@real@ x, @real@ lo, @real@ hi) {{
  return qp_fmin(qp_fmax(x, lo), hi);
}}

/* |d - P(d - G)|_inf */
static @real@ qp_pg_norm(const @real@* d, const @real@* G, const @real@* lb, const @real@* ub) {{
  @real@ pg = @LIT@(0.0);
  int i;
  for (i = 0; i < QP_N; ++i) pg = qp_fmax(pg, @MATH@(fabs)(d[i] - qp_clip(d[i] - G[i], lb[i], ub[i])));
  return pg;
}}

/* z = H x, the sum over k in increasing order as CasADi's mtimes, over the nonzero entries of x
 * only (the zero products CasADi adds change nothing): column by column for a few nonzeros,
 * else as dot products with the columns of the symmetric H */
static void qp_mv(const @real@* H, const @real@* x, @real@* z) {{
  int i, k, nnz = 0;
  for (k = 0; k < QP_N; ++k) nnz += x[k] != @LIT@(0.0);
  if (nnz == QP_N) {{
    for (i = 0; i < QP_N; ++i) {{
      const @real@* Hi = H + i * QP_N;
      z[i] = {_unrolled_dot(n, "Hi", "x")};
    }}
    return;
  }}
  for (k = 0; k < QP_N; ++k) {{
    if (x[k] != @LIT@(0.0)) {{
      const @real@* Hk = H + k * QP_N;
      const @real@ xk = x[k];
      if (nnz > 0) {{
{axpy_first}
        nnz = -1;
      }} else {{
{axpy_rest}
      }}
    }}
  }}
  if (nnz == 0) for (i = 0; i < QP_N; ++i) z[i] = @LIT@(0.0);
}}

static @real@ qp_dot(const @real@* x, const @real@* y) {{
  return {_unrolled_dot(n, "x", "y")};
}}

/* t - x[0]*y[0] - x[1]*y[1] - ... - x[m-1]*y[m-1], left to right (m < QP_N): a jump into an
 * unrolled sequence (the entries counted back from x + m), so that a short sum costs no loop */
QP_INLINE @real@ qp_sub_dot(@real@ t, const @real@* x, const @real@* y, int m) {{
  const @real@* xe = x + m;
  const @real@* ye = y + m;
  switch (m) {{
@SUBDOT_CASES@
    default:
      break;
  }}
  return t;
}}

/* the same for two sums at once that share y: t0 - x0[0]*y[0] - ..., t1 - x1[0]*y[0] - ... */
QP_INLINE void qp_sub_dot2(@real@* t0, @real@* t1, const @real@* x0, const @real@* x1, const @real@* y, int m) {{
  const @real@* x0e = x0 + m;
  const @real@* x1e = x1 + m;
  const @real@* ye = y + m;
  @real@ a = *t0, b = *t1;
  switch (m) {{
@SUBDOT2_CASES@
    default:
      break;
  }}
  *t0 = a;
  *t1 = b;
}}

/* The Cholesky factor of H over the free variables (act[i] == 0): row a of L (Lr, rows
 * contiguous) and column a (Lc, its transpose) belong to the a-th free index. It stays in the
 * work memory with the free indices it was computed for; the entries of its leading rows depend
 * only on the leading free indices, so a new mask refactorises only the rows from the first free
 * index that differs: the same numbers as a factorisation from scratch, in the same order. As in
 * CasADi's evaluation of the twin (which turns t * (1 / l) into t / l), the entries are divided by
 * the diagonal. */
typedef struct {{
  @real@* Lr;
  @real@* Lc;
  int* free_idx;
  int* new_idx;
  int nf;
  int valid;
}} qp_factor;

static void qp_factorise(const @real@* H, const @real@* act, qp_factor* f) {{
  int nf = 0, first = 0, a, b, i;
  int* idx = f->free_idx;
  for (i = 0; i < QP_N; ++i) {{
    if (act[i] == @LIT@(0.0)) f->new_idx[nf++] = i;
  }}
  if (f->valid) {{
    while (first < nf && first < f->nf && idx[first] == f->new_idx[first]) ++first;
    if (first == nf && nf == f->nf) return;
  }}
  for (i = first; i < nf; ++i) idx[i] = f->new_idx[i];
  f->nf = nf;
  f->valid = 1;
  for (a = first; a < nf; ++a) {{
    @real@* La = f->Lr + a * QP_N;
    const @real@* Ha = H + idx[a] * QP_N;
    const @real@* Lb = f->Lr;
    @real@* Lca = f->Lc + a;
    /* two entries of row a at a time: L(a, b) and L(a, b+1), the latter's last term after the former */
    for (b = 0; b + 1 < a; b += 2, Lb += 2 * QP_N, Lca += 2 * QP_N) {{
      @real@ t0 = Ha[idx[b]], t1 = Ha[idx[b + 1]];
      qp_sub_dot2(&t0, &t1, Lb, Lb + QP_N, La, b);
      La[b] = t0 / Lb[b];
      Lca[0] = La[b];
      t1 = t1 - La[b] * Lb[QP_N + b];
      La[b + 1] = t1 / Lb[QP_N + b + 1];
      Lca[QP_N] = La[b + 1];
    }}
    if (b < a) {{
      La[b] = qp_sub_dot(Ha[idx[b]], La, Lb, b) / Lb[b];
      Lca[0] = La[b];
    }}
    La[a] = @MATH@(sqrt)(qp_sub_dot(Ha[idx[a]], La, La, a));
  }}
}}

/* x with x_A = 0 and H_FF x_F = rhs_F: the masked solve of BoxQP over the free variables; y and
 * xc hold the intermediate and the solution over the free variables */
static void qp_masked_solve(const @real@* H, const @real@* act, const @real@* rhs, @real@* x, @real@* y,
                            @real@* xc, qp_factor* f) {{
  int a, i, nf;
  const int* idx;
  qp_factorise(H, act, f);
  nf = f->nf;
  idx = f->free_idx;
  for (i = 0; i < QP_N; ++i) x[i] = @LIT@(0.0);
  for (a = 0; a + 1 < nf; a += 2) {{ /* two rows at a time, the second's last term after the first */
    const @real@* La = f->Lr + a * QP_N;
    @real@ t0 = rhs[idx[a]], t1 = rhs[idx[a + 1]];
    qp_sub_dot2(&t0, &t1, La, La + QP_N, y, a);
    y[a] = t0 / La[a];
    t1 = t1 - La[QP_N + a] * y[a];
    y[a + 1] = t1 / La[QP_N + a + 1];
  }}
  if (a < nf) y[a] = qp_sub_dot(rhs[idx[a]], f->Lr + a * QP_N, y, a) / f->Lr[a * QP_N + a];
  for (a = nf - 1; a >= 0; --a) {{
    xc[a] = qp_sub_dot(y[a], f->Lc + a * QP_N + a + 1, xc + a + 1, nf - 1 - a) / f->Lr[a * QP_N + a];
    x[idx[a]] = xc[a];
  }}
}}

/* sum + |x_0| + |x_1| + ...: not finite if an entry is NaN or inf (or the sum overflows) */
static @real@ qp_magnitudes(const @real@* x, int n, @real@ sum) {{
  int i;
  for (i = 0; i < n; ++i) sum += @MATH@(fabs)(x[i]);
  return sum;
}}

int @fn@(const @real@** arg, @real@** res, int* iw, @real@* w, int mem) {{
  const @real@* H = arg[0];
  const @real@* g = arg[1];
  const @real@* lb = arg[2];
  const @real@* ub = arg[3];
  @real@* d = w;
  @real@* G = d + QP_N;
  @real@* act = G + QP_N;
  @real@* d_act = act + QP_N;
  @real@* rhs = d_act + QP_N;
  @real@* xs = rhs + QP_N;
  @real@* step = xs + QP_N;
  @real@* Hs = step + QP_N;
  @real@* x1 = Hs + QP_N;
  @real@* G1 = x1 + QP_N;
  @real@* p = G1 + QP_N;
  @real@* Hp = p + QP_N;
  @real@* da = Hp + QP_N;
  @real@* cc = da + QP_N;
  @real@* Hs_a = cc + QP_N;
  @real@* best_d = Hs_a + QP_N;
  @real@* best_Hs = best_d + QP_N;
  @real@* tmp = best_Hs + QP_N;
  @real@* y = tmp + QP_N;
  @real@* xc = y + QP_N;
  @real@* Lr = xc + QP_N;
  @real@* Lc = Lr + QP_N * QP_N;
  qp_factor fac;
  @real@ pg = @LIT@(0.0), sum = @LIT@(0.0);
  int it, i, m, stopped = 0;
  (void)mem;
  fac.Lr = Lr;
  fac.Lc = Lc;
  fac.free_idx = iw;
  fac.new_idx = iw + QP_N;
  fac.nf = 0;
  fac.valid = 0;
  for (i = 0; i < QP_N; ++i) {{
    d[i] = @LIT@(0.0);
    G[i] = g[i];
  }}
  for (it = 0; it < {iterations}; ++it) {{
    @real@ curv, alpha, eps;
    int best, moved;
    /* 0. a point that meets the tolerance ends the solve */
    pg = qp_pg_norm(d, G, lb, ub);
    if (pg <= @LIT@({tolerance!r})) {{
      stopped = 1;
      break;
    }}
    /* 1. active-set point and exact line search on the segment to it */
    for (i = 0; i < QP_N; ++i) {{
      @real@ t = d[i] - G[i] / H[i * QP_N + i];
      int lo = t <= lb[i], hi = t >= ub[i];
      act[i] = (lo || hi) ? @LIT@(1.0) : @LIT@(0.0);
      d_act[i] = (lo ? lb[i] : @LIT@(0.0)) + (hi ? ub[i] : @LIT@(0.0));
    }}
    qp_mv(H, d_act, tmp);
    for (i = 0; i < QP_N; ++i) rhs[i] = -(g[i] + tmp[i]);
    qp_masked_solve(H, act, rhs, xs, y, xc, &fac);
    for (i = 0; i < QP_N; ++i) step[i] = qp_clip((@LIT@(1.0) - act[i]) * xs[i] + d_act[i], lb[i], ub[i]) - d[i];
    qp_mv(H, step, Hs);
    curv = qp_dot(step, Hs);
    alpha = curv > @LIT@(0.0) ? qp_fmin(qp_fmax(-qp_dot(G, step) / curv, @LIT@(0.0)), @LIT@(1.0)) : @LIT@(0.0);
    for (i = 0; i < QP_N; ++i) {{
      x1[i] = d[i] + alpha * step[i];
      G1[i] = G[i] + alpha * Hs[i];
    }}
    eps = qp_fmin(@LIT@({ACTIVE_EPS!r}), qp_pg_norm(x1, G1, lb, ub));
    /* 2. projected Newton from there: the first of the step lengths that lowers the cost, or no step */
    for (i = 0; i < QP_N; ++i) {{
      int a1 = (x1[i] <= lb[i] + eps && G1[i] > @LIT@(0.0)) || (x1[i] >= ub[i] - eps && G1[i] < @LIT@(0.0));
      act[i] = a1 ? @LIT@(1.0) : @LIT@(0.0);
      rhs[i] = -G1[i];
    }}
    qp_masked_solve(H, act, rhs, p, y, xc, &fac);
    for (i = 0; i < QP_N; ++i) {{
      if (act[i] != @LIT@(0.0)) p[i] = p[i] - G1[i] / H[i * QP_N + i];
    }}
    qp_mv(H, p, Hp);
    best = -1;
    for (m = 0; m < {len(STEP_LENGTHS)}; ++m) {{
      const @real@ a = qp_step_lengths[m];
      @real@ qa;
      /* the step s = P(x1 + a p) - x1 as a p + c, c nonzero where a bound cuts it */
      for (i = 0; i < QP_N; ++i) {{
        @real@ ap = a * p[i], z = x1[i] + ap;
        if (z < lb[i]) {{
          da[i] = lb[i];
          cc[i] = (lb[i] - x1[i]) - ap;
        }} else if (z > ub[i]) {{
          da[i] = ub[i];
          cc[i] = (ub[i] - x1[i]) - ap;
        }} else {{
          da[i] = z;
          cc[i] = @LIT@(0.0);
        }}
      }}
      qp_mv(H, cc, tmp);
      qa = @LIT@(0.0);
      for (i = 0; i < QP_N; ++i) {{
        @real@ si = a * p[i] + cc[i];
        Hs_a[i] = a * Hp[i] + tmp[i];
        if (i == 0) {{
          qa = si * (G1[i] + @LIT@(0.5) * Hs_a[i]);
        }} else {{
          qa += si * (G1[i] + @LIT@(0.5) * Hs_a[i]);
        }}
      }}
      if (qa < @LIT@(0.0)) {{ /* the first step length that lowers the cost */
        @real@* sw = best_d;
        best_d = da;
        da = sw;
        sw = best_Hs;
        best_Hs = Hs_a;
        Hs_a = sw;
        best = m;
        break;
      }}
    }}
    moved = 0;
    for (i = 0; i < QP_N; ++i) {{
      @real@ dn = best >= 0 ? best_d[i] : x1[i];
      @real@ Gn = best >= 0 ? G1[i] + best_Hs[i] : G1[i];
      if (dn != d[i] || Gn != G[i]) moved = 1;
      d[i] = dn;
      G[i] = Gn;
    }}
    if (!moved) break; /* a fixed point: every further iteration returns d and G again */
  }}
  if (!stopped) pg = qp_pg_norm(d, G, lb, ub);
  sum = qp_magnitudes(H, QP_N * QP_N, sum);
  sum = qp_magnitudes(g, QP_N, sum);
  sum = qp_magnitudes(lb, QP_N, sum);
  sum = qp_magnitudes(ub, QP_N, sum);
  if (!(sum < @HUGE@)) pg = @HUGE@;
  if (res[0]) for (i = 0; i < QP_N; ++i) res[0][i] = d[i];
  if (res[1]) res[1][0] = pg;
  return 0;
}}
#undef QP_N
#undef QP_INLINE
#undef QP_FALLTHROUGH
"""
    src = src.replace("@SUBDOT_CASES@", subdot_cases).replace("@SUBDOT2_CASES@", subdot2_cases)
    return {"source": src, "sz_iw": 2 * n, "sz_w": 21 * n + 2 * n * n}
