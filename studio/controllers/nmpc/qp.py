"""A small dense box-constrained QP solver as CasADi SX, with a bounded iteration count.

``min 0.5 d' H d + g' d  s.t.  lb <= d <= ub`` with ``H`` symmetric positive definite (the RTI's
condensed Gauss-Newton Hessian plus the rate penalty), from ``d = 0`` (the warm start). Each
iteration first checks the optimality measure, the projected-gradient norm
``|d - P(d - G)|_inf`` with ``G = H d + g`` (zero exactly at the solution): at or below the
tolerance the point is returned as it is, and the solve ends. Otherwise it takes two steps, each
of which can only lower the cost:

1. a semismooth-Newton / primal-dual active-set step (Hintermueller, Ito and Kunisch 2002): the
   bounds where the scaled gradient step ``d - G / diag(H)`` leaves the box are fixed at those
   bounds, the free variables solve the reduced Newton system, the point is projected on the
   box, and an exact line search on the segment to it (the cost is a 1-D quadratic there) keeps
   the iteration monotone. Once the active set is right this lands on the solution exactly;
2. a projected Newton step (Bertsekas 1982): epsilon-active bounds fixed, Newton on the rest,
   a scaled gradient step on the active ones, projected, with the first step length of
   :data:`STEP_LENGTHS` that lowers the cost (or none). This is the safeguard where the
   active-set guess of step 1 gives no descent.

The gradient ``G`` is carried from one iteration to the next (``G + H s`` for a step ``s``; the
cost change of a projected step ``s = a p + c``, ``c`` nonzero only where a bound cuts it, is
``s' (G + H s / 2)`` with ``H s = a H p + H c``): one product with ``H`` per step. The reduced
systems use the masked Hessian ``diag(f) H diag(f) + diag(1 - f)`` and an unrolled Cholesky
factorisation, so their shape is fixed. Every iterate is feasible. On the 15,944 QPs of the
four closed-loop cases of the paper (El Centro 0.2 / 0.6 g, Northridge 0.3 / 0.7 g, sensor
noise; the default controller's closed loops) the tolerance 1e-6 was met at the warm start or
after one iteration in 83 %, after three in 99.0 %, after eight in all.

Each iteration is one never-inlined SX Function (no branches, no allocation: both branches of
every ``if_else`` are evaluated), so the compiled simulator calls it ``iterations`` times; the
generated C (``kernels.py``) computes the same numbers and stops at the first point that meets
the tolerance, so its worst-case run time is that of ``iterations`` iterations.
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


def _pg_norm(d, G, lb, ub):
    """``|d - P(d - G)|_inf`` for the gradient ``G`` at ``d``."""
    return ca.mmax(ca.fabs(d - _clip(d - G, lb, ub)))


def _finite_data(*arrays):
    """1 if every entry is finite: the sum of their magnitudes, left to right (the kernel's
    order), is below inf (NaN and inf propagate into it)."""
    s = 0
    for a in arrays:
        v = ca.vec(a)
        for i in range(v.numel()):
            s = s + ca.fabs(v[i])
    return s < np.inf


def projected_gradient_norm(H, g, lb, ub, d):
    """``|d - P(d - (H d + g))|_inf`` (numeric or symbolic)."""
    return _pg_norm(d, ca.mtimes(H, d) + g, lb, ub)


class BoxQP:
    """The box QP of size ``n`` with at most ``iterations`` iterations (see the module docstring).

    ``tolerance``: an iteration whose point already has a projected-gradient norm at most this
    returns it unchanged (the solve stops there; 0: only at the exact solution).

    ``iteration``: ``(H, g, lb, ub, d, G) -> (d_next, G_next)`` with ``G = H d + g`` carried
    along; ``solve``: ``(H, g, lb, ub, d0) -> (d, pg)`` with ``pg`` the projected-gradient norm
    of the returned ``d``.
    """

    def __init__(self, n: int, iterations: int, inline: bool = False, tolerance: float = 0.0):
        self.n, self.iterations, self.tolerance = n, iterations, float(tolerance)
        H = ca.SX.sym("H", n, n)
        g, lb, ub, d, G = (ca.SX.sym(s, n) for s in ("g", "lb", "ub", "d", "G"))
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

        # 0. done: the point already meets the tolerance (then it is returned as it is)
        done = _pg_norm(d, G, lb, ub) <= self.tolerance
        # 1. active-set (semismooth Newton) point, exact line search on the segment to it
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
        G1 = G + alpha * Hs
        # 2. projected Newton from there, the first of the step lengths that lowers the cost (or no step). The
        # cost change of the step s = P(x1 + a p) - x1 is s' (G1 + H s / 2), and H s = a H p + H c
        # with c = s - a p nonzero only where the bounds cut the step: one product with H for
        # all step lengths, and the gradient at the new point is G1 + H s
        eps = ca.fmin(ACTIVE_EPS, _pg_norm(x1, G1, lb, ub))
        act1 = ca.logic_or(ca.logic_and(x1 <= lb + eps, G1 > 0), ca.logic_and(x1 >= ub - eps, G1 < 0))
        p = masked_solve(act1, -G1) - act1 * G1 / hd
        Hp = ca.mtimes(H, p)
        best_d, best_Hs = x1, ca.DM.zeros(n)
        for a in reversed(STEP_LENGTHS):  # the first (longest) step that lowers the cost wins
            ap = a * p
            z = x1 + ap
            below, above = z < lb, z > ub
            da = ca.if_else(below, lb, ca.if_else(above, ub, z))
            c = ca.if_else(below, (lb - x1) - ap, ca.if_else(above, (ub - x1) - ap, 0.0))
            s = ap + c
            Hs_a = a * Hp + ca.mtimes(H, c)
            lower = ca.dot(s, G1 + 0.5 * Hs_a) < 0
            best_d = ca.if_else(lower, da, best_d)
            best_Hs = ca.if_else(lower, Hs_a, best_Hs)
        d_next = ca.if_else(done, d, best_d)
        G_next = ca.if_else(done, G, G1 + best_Hs)
        self.iteration = ca.Function("nmpc_qp_iteration", [H, g, lb, ub, d, G], [d_next, G_next],
                                     ["H", "g", "lb", "ub", "d", "G"], ["d_next", "G_next"], opts)
        #: (H, g, lb, ub) -> 1 if every entry is finite
        hv = ca.SX.sym("H", n * n)
        self.finite_data = ca.Function("nmpc_qp_finite", [hv, g, lb, ub], [_finite_data(hv, g, lb, ub)],
                                       ["H", "g", "lb", "ub"], ["ok"])
        #: (H, g, lb, ub, d) -> projected-gradient norm
        self.pg_function = ca.Function("nmpc_qp_pg", [H, g, lb, ub, d], [projected_gradient_norm(H, g, lb, ub, d)],
                                       ["H", "g", "lb", "ub", "d"], ["pg"])
        Hm, gm, lbm, ubm = ca.MX.sym("H", n * n), ca.MX.sym("g", n), ca.MX.sym("lb", n), ca.MX.sym("ub", n)
        dm, Gm = ca.MX.zeros(n), gm
        for _ in range(iterations):
            dm, Gm = self.iteration(ca.reshape(Hm, n, n), gm, lbm, ubm, dm, Gm)
        #: ``(vec H, g, lb, ub) -> (d, pg)`` from ``d = 0``: the whole solve, column vectors (the C
        #: of studio.codegen is a loop with the same operations, see kernels.py); ``pg`` from the
        #: gradient carried along
        ok = self.finite_data(Hm, gm, lbm, ubm)
        self.solve_from_zero = ca.Function("nmpc_box_qp_from_zero", [Hm, gm, lbm, ubm],
                                           [dm, ca.if_else(ok, _pg_norm(dm, Gm, lbm, ubm), np.inf)],
                                           ["H", "g", "lb", "ub"], ["d", "pg"])
        dk, Gk = d, ca.mtimes(H, d) + g
        for _ in range(iterations):
            dk, Gk = self.iteration(H, g, lb, ub, dk, Gk)
        self.solve = ca.Function("nmpc_box_qp", [H, g, lb, ub, d],
                                 [dk, ca.if_else(self.finite_data(ca.vec(H), g, lb, ub), _pg_norm(dk, Gk, lb, ub), np.inf)],
                                 ["H", "g", "lb", "ub", "d0"], ["d", "pg"])

    def __call__(self, H, g, lb, ub, d0=None):
        """Numeric solve; returns ``(d, pg)`` as numpy."""
        d0 = np.zeros(self.n) if d0 is None else d0
        d, pg = self.solve(H, g, lb, ub, d0)
        return np.asarray(d).ravel(), float(pg)
