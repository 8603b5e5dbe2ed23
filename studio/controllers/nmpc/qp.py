"""A small dense box-constrained QP solver as CasADi SX, with a fixed iteration count.

``min 0.5 d' H d + g' d  s.t.  lb <= d <= ub`` with ``H`` symmetric positive definite (the RTI's
condensed Gauss-Newton Hessian plus the rate penalty). Each iteration takes two steps, each of
which can only lower the cost, from the best point so far:

1. a semismooth-Newton / primal-dual active-set step (Hintermueller, Ito and Kunisch 2002): the
   bounds where the scaled gradient step ``d - G / diag(H)`` leaves the box are fixed at those
   bounds, the free variables solve the reduced Newton system, the point is projected on the
   box, and an exact line search on the segment to it (the cost is a 1-D quadratic there) keeps
   the iteration monotone. Once the active set is right this lands on the solution exactly;
2. a projected Newton step (Bertsekas 1982): epsilon-active bounds fixed, Newton on the rest,
   a scaled gradient step on the active ones, projected, with the lowest-cost step length of
   :data:`STEP_LENGTHS` (or none). This is the safeguard where the active-set guess of step 1
   gives no descent.

The reduced systems use the masked Hessian ``diag(f) H diag(f) + diag(1 - f)`` and an unrolled
Cholesky factorisation, so their shape is fixed. Every iterate is feasible; the optimality
measure is the projected-gradient norm ``|d - P(d - (H d + g))|_inf``, zero exactly at the
solution. On 1,596 QPs taken from closed-loop RTI runs (El Centro 0.6 g, Northridge 0.3 g) it
was below 1e-9 after at most 7 iterations, after 2 in 96 % of them.

Each iteration is one never-inlined SX Function, so the generated C calls it ``iterations`` times
instead of unrolling it; there are no branches, no allocation and no data-dependent loops: the
run time is fixed.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

STEP_LENGTHS = (1.0, 0.5, 0.25, 0.1)
#: upper limit of the epsilon of the epsilon-active set (units of the scaled variables)
ACTIVE_EPS = 1.0e-3


def cholesky_solve(A, b):
    """``A^-1 b`` for a symmetric positive-definite SX matrix by an unrolled Cholesky factorisation."""
    n = A.shape[0]
    L = [[None] * n for _ in range(n)]
    inv_diag = [None] * n
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s = s - L[j][k] * L[j][k]
        L[j][j] = ca.sqrt(s)
        inv_diag[j] = 1.0 / L[j][j]
        for i in range(j + 1, n):
            t = A[i, j]
            for k in range(j):
                t = t - L[i][k] * L[j][k]
            L[i][j] = t * inv_diag[j]
    y = [None] * n
    for i in range(n):
        t = b[i]
        for k in range(i):
            t = t - L[i][k] * y[k]
        y[i] = t * inv_diag[i]
    x = [None] * n
    for i in reversed(range(n)):
        t = y[i]
        for k in range(i + 1, n):
            t = t - L[k][i] * x[k]
        x[i] = t * inv_diag[i]
    return ca.vertcat(*x)


def _clip(d, lb, ub):
    return ca.fmin(ca.fmax(d, lb), ub)


def projected_gradient_norm(H, g, lb, ub, d):
    """``|d - P(d - (H d + g))|_inf`` (numeric or symbolic)."""
    G = ca.mtimes(H, d) + g
    return ca.mmax(ca.fabs(d - _clip(d - G, lb, ub)))


class BoxQP:
    """The box QP of size ``n`` with ``iterations`` fixed iterations (see the module docstring).

    ``iteration``: ``(H, g, lb, ub, d) -> d_next``; ``solve``: ``(H, g, lb, ub, d0) -> (d, pg)``
    with ``pg`` the projected-gradient norm of the returned ``d``.
    """

    def __init__(self, n: int, iterations: int, inline: bool = False):
        self.n, self.iterations = n, iterations
        H = ca.SX.sym("H", n, n)
        g, lb, ub, d = (ca.SX.sym(s, n) for s in ("g", "lb", "ub", "d"))
        hd = ca.diag(H)

        opts = {} if inline else {"never_inline": True}
        act_s, rhs_s = ca.SX.sym("active", n), ca.SX.sym("rhs", n)
        free_s = 1 - act_s
        entries = [free_s[i] * free_s[j] * H[i, j] if i != j else free_s[i] * H[i, i] + act_s[i]
                   for j in range(n) for i in range(n)]
        #: (H, active, rhs) -> x with x_A = 0 and H_FF x_F = rhs_F (free = not active)
        self.masked_solve = ca.Function("nmpc_qp_masked_solve", [H, act_s, rhs_s],
                                        [cholesky_solve(ca.reshape(ca.vertcat(*entries), n, n), free_s * rhs_s)],
                                        ["H", "active", "rhs"], ["x"], opts)

        def masked_solve(active, rhs):
            return self.masked_solve(H, active, rhs)

        def cost(x):
            return 0.5 * ca.dot(x, ca.mtimes(H, x)) + ca.dot(g, x)

        # 1. active-set (semismooth Newton) point, exact line search on the segment to it
        G = ca.mtimes(H, d) + g
        t = d - G / hd
        lo, hi = t <= lb, t >= ub
        active = ca.logic_or(lo, hi)
        d_act = lo * lb + hi * ub
        cand = _clip((1 - active) * masked_solve(active, -(g + ca.mtimes(H, d_act))) + d_act, lb, ub)
        step = cand - d
        Hs = ca.mtimes(H, step)
        curv = ca.dot(step, Hs)
        # the branches of an SX if_else are both evaluated: divide by a curvature that is never 0
        positive = curv > 0
        alpha = ca.if_else(positive, ca.fmin(ca.fmax(-ca.dot(G, step) / ca.if_else(positive, curv, 1.0), 0.0), 1.0), 0.0)
        x1 = d + alpha * step
        # 2. projected Newton from there, lowest cost among the step lengths (or no step)
        G1 = G + alpha * Hs
        eps = ca.fmin(ACTIVE_EPS, ca.mmax(ca.fabs(x1 - _clip(x1 - G1, lb, ub))))
        act1 = ca.logic_or(ca.logic_and(x1 <= lb + eps, G1 > 0), ca.logic_and(x1 >= ub - eps, G1 < 0))
        p = masked_solve(act1, -G1) - act1 * G1 / hd
        best_d, best_q = x1, cost(x1)
        for a in STEP_LENGTHS:
            da = _clip(x1 + a * p, lb, ub)
            qa = cost(da)
            better = qa < best_q
            best_d = ca.if_else(better, da, best_d)
            best_q = ca.if_else(better, qa, best_q)
        self.iteration = ca.Function("nmpc_qp_iteration", [H, g, lb, ub, d], [best_d],
                                     ["H", "g", "lb", "ub", "d"], ["d_next"], opts)
        #: (H, g, lb, ub, d) -> projected-gradient norm
        self.pg_function = ca.Function("nmpc_qp_pg", [H, g, lb, ub, d], [projected_gradient_norm(H, g, lb, ub, d)],
                                       ["H", "g", "lb", "ub", "d"], ["pg"])
        Hm, gm, lbm, ubm = ca.MX.sym("H", n * n), ca.MX.sym("g", n), ca.MX.sym("lb", n), ca.MX.sym("ub", n)
        dm = ca.MX.zeros(n)
        for _ in range(iterations):
            dm = self.iteration(ca.reshape(Hm, n, n), gm, lbm, ubm, dm)
        #: ``(vec H, g, lb, ub) -> (d, pg)`` from ``d = 0``: the whole solve, column vectors (the C
        #: of studio.codegen is a loop with the same operations, see kernels.py)
        self.solve_from_zero = ca.Function("nmpc_box_qp_from_zero", [Hm, gm, lbm, ubm],
                                           [dm, self.pg_function(ca.reshape(Hm, n, n), gm, lbm, ubm, dm)],
                                           ["H", "g", "lb", "ub"], ["d", "pg"])
        dk = d
        for _ in range(iterations):
            dk = self.iteration(H, g, lb, ub, dk)
        self.solve = ca.Function("nmpc_box_qp", [H, g, lb, ub, d], [dk, projected_gradient_norm(H, g, lb, ub, dk)],
                                 ["H", "g", "lb", "ub", "d0"], ["d", "pg"])

    def __call__(self, H, g, lb, ub, d0=None):
        """Numeric solve; returns ``(d, pg)`` as numpy."""
        d0 = np.zeros(self.n) if d0 is None else d0
        d, pg = self.solve(H, g, lb, ub, d0)
        return np.asarray(d).ravel(), float(pg)
