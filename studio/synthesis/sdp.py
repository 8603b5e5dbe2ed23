"""A small LMI assembler that hands its problem straight to Clarabel (default) or SCS.

The synthesis LMIs are sums of congruence terms ``L X R + (L X R)^T`` in a few symmetric matrix
variables and scalar gains. Their coefficient matrices are built here with vectorised numpy
(one ``einsum`` per term) and stacked into the conic form ``A x + s = b, s in K`` that both
solvers take. For the gridded LPV problem this assembly takes a few milliseconds, where a
general modelling layer (cvxpy) spends about a second canonicalising the same 80-odd LMIs;
``benchmarks/synthesis.py`` compares both.

Every LMI ``F(x) <= -margin * I`` is stored as the PSD slack ``-F(x) - margin * I``. A solve
whose status is not optimal raises :class:`studio.errors.SolverError` (inaccurate answers
included) unless the caller asks for the raw result with ``check=False``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from studio.errors import SolverError

SOLVERS = ("CLARABEL", "SCS")
#: Static regularisation constants Clarabel is tried with, in order (see ``_solve_with``).
CLARABEL_REGULARISATION = (1e-7, 1e-6)
_CLARABEL_STATUS = {"Solved": "optimal", "AlmostSolved": "optimal_inaccurate",
                    "PrimalInfeasible": "infeasible", "DualInfeasible": "dual_infeasible",
                    "AlmostPrimalInfeasible": "infeasible_inaccurate",
                    "AlmostDualInfeasible": "dual_infeasible_inaccurate",
                    "MaxIterations": "max_iterations", "MaxTime": "max_time",
                    "NumericalError": "numerical_error", "InsufficientProgress": "insufficient_progress"}
#: SCS's tolerance relative to the requested one (first-order method: it cannot reach Clarabel's)
SCS_TOL_FACTOR = 10.0


def _rust_panics() -> tuple[type, ...]:
    """The exception type of a Rust panic inside Clarabel (pyo3's ``PanicException``): it derives
    from BaseException, not Exception, and is not importable by name."""
    return tuple(c for c in BaseException.__subclasses__() if c.__name__ == "PanicException")


@dataclass(frozen=True, eq=False)
class SymVar:
    """A symmetric ``n x n`` matrix variable stored as its free upper-triangle entries.

    ``iu, ju`` are the row/column indices of the free entries (all of the upper triangle unless
    a structure mask was given); the other entries are zero.
    """

    name: str
    offset: int
    n: int
    iu: np.ndarray
    ju: np.ndarray

    @property
    def k(self) -> int:
        return int(self.iu.size)

    def value(self, x: np.ndarray) -> np.ndarray:
        M = np.zeros((self.n, self.n))
        M[self.iu, self.ju] = x[self.offset:self.offset + self.k]
        return M + np.triu(M, 1).T


@dataclass(frozen=True, eq=False)
class ScalarVar:
    name: str
    offset: int
    k: int = 1

    def value(self, x: np.ndarray) -> float:
        return float(x[self.offset])


@dataclass
class Affine:
    """Affine symmetric ``m x m`` matrix expression: ``const + sum_v sum_j x[v, j] coef[v][j]``."""

    const: np.ndarray
    coef: dict = field(default_factory=dict)  # var -> (k, m, m)

    @property
    def m(self) -> int:
        return self.const.shape[0]

    def add(self, var, c: np.ndarray) -> Affine:
        if var in self.coef:
            self.coef[var] = self.coef[var] + c
        else:
            self.coef[var] = c
        return self

    def congruence(self, N: np.ndarray) -> Affine:
        """``N^T (.) N``."""
        out = Affine(N.T @ self.const @ N)
        for v, c in self.coef.items():
            out.coef[v] = np.einsum("ia,kij,jb->kab", N, c, N, optimize=True)
        return out

    def evaluate(self, x: np.ndarray) -> np.ndarray:
        F = self.const.copy()
        for v, c in self.coef.items():
            F += np.tensordot(x[v.offset:v.offset + v.k], c, axes=1)
        return F


def sym_term(var: SymVar, L: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Coefficients of ``L X R + (L X R)^T`` over the upper-triangle basis of ``X``: ``(k, m, m)``."""
    iu, ju = var.iu, var.ju
    # L E_ab R for the basis E_ab = e_a e_b^T + e_b e_a^T (a < b) or e_a e_a^T
    S = np.einsum("ik,kj->kij", L[:, iu], R[ju, :], optimize=True)
    off = iu != ju
    S[off] += np.einsum("ik,kj->kij", L[:, ju[off]], R[iu[off], :], optimize=True)
    return S + S.transpose(0, 2, 1)


def sym_plain(var: SymVar, L: np.ndarray) -> np.ndarray:
    """Coefficients of ``L X L^T``."""
    return sym_term(var, L, 0.5 * L.T)


def _svec_index(m: int, order: str):
    """Index pairs and scale of the solver's vectorisation of a symmetric m x m matrix.

    Clarabel: upper triangle by columns; SCS: lower triangle by columns. Off-diagonal entries are
    scaled by sqrt(2) in both, so that the vectorisation is an isometry.
    """
    if order == "CLARABEL":
        j, i = np.triu_indices(m)  # columns of the upper triangle: for each column j, rows i <= j
        pairs = sorted(zip(i.tolist(), j.tolist()), key=lambda p: (p[0], p[1]))
        rows = np.array([p[1] for p in pairs])
        cols = np.array([p[0] for p in pairs])
    else:
        ii, jj = np.tril_indices(m)
        pairs = sorted(zip(ii.tolist(), jj.tolist()), key=lambda p: (p[1], p[0]))
        rows = np.array([p[0] for p in pairs])
        cols = np.array([p[1] for p in pairs])
    scale = np.where(rows == cols, 1.0, np.sqrt(2.0))
    return rows, cols, scale


@dataclass
class SolveResult:
    status: str
    optimal: bool
    x: np.ndarray
    objective: float
    iterations: int
    solve_seconds: float
    setup_seconds: float
    solver: str
    n_variables: int
    n_lmis: int
    cone_rows: int
    tol: float = float("nan")
    fallback_from: str | None = None

    def stats(self) -> dict:
        """Status, solver, its tolerance (``tol``: gap and feasibility), iterations, times, sizes,
        and ``fallback_from``: ``"CLARABEL: <status>"`` when SCS answered for a failed Clarabel solve."""
        return {"status": self.status, "solver": self.solver, "tol": self.tol, "iterations": self.iterations,
                "solve_seconds": self.solve_seconds, "setup_seconds": self.setup_seconds,
                "n_variables": self.n_variables, "n_lmis": self.n_lmis, "cone_rows": self.cone_rows,
                "objective": self.objective,
                "fallback_from": self.fallback_from}


class LMIProblem:
    """Collects variables, LMIs ``F(x) <= -margin I`` and linear inequalities, then solves."""

    def __init__(self):
        self.nvar = 0
        self.variables: list = []
        self.lmis: list[tuple[Affine, float]] = []
        self.linear: list[tuple[np.ndarray, float]] = []  # a^T x <= b

    def symmetric(self, n: int, name: str, mask: np.ndarray | None = None) -> SymVar:
        """A symmetric variable; ``mask`` (n x n bool) marks the entries allowed to be non-zero."""
        iu, ju = np.triu_indices(n)
        if mask is not None:
            keep = np.asarray(mask, dtype=bool)[iu, ju]
            iu, ju = iu[keep], ju[keep]
        v = SymVar(name, self.nvar, n, iu, ju)
        self.nvar += v.k
        self.variables.append(v)
        return v

    def scalar(self, name: str) -> ScalarVar:
        v = ScalarVar(name, self.nvar)
        self.nvar += 1
        self.variables.append(v)
        return v

    def add_lmi(self, F: Affine, margin: float = 0.0) -> None:
        """Require ``F(x) <= -margin * I``."""
        F.coef = {v: c for v, c in F.coef.items() if c.size}  # variables without free entries
        self.lmis.append((F, float(margin)))

    def add_linear_le(self, terms: dict, bound: float) -> None:
        """Require ``sum_v terms[v] * v <= bound`` for scalar variables ``v``."""
        a = np.zeros(self.nvar)
        for v, c in terms.items():
            a[v.offset] += c
        self.linear.append((a, float(bound)))

    def _assemble(self, order: str):
        rows, cols, vals, b = [], [], [], []
        r0 = 0
        for a, bound in self.linear:
            nz = np.nonzero(a)[0]
            rows.append(np.full(nz.size, r0))
            cols.append(nz)
            vals.append(a[nz])
            b.append(np.array([bound]))
            r0 += 1
        n_lin = r0
        sizes = []
        cache = {}
        for F, margin in self.lmis:
            m = F.m
            if m not in cache:
                cache[m] = _svec_index(m, order)
            ri, ci, sc = cache[m]
            dim = ri.size
            # slack s = -F(x) - margin I = b - A x  =>  A = svec(F_i), b = svec(-F0 - margin I)
            b.append(sc * (-F.const[ri, ci] - margin * (ri == ci)))
            for v, c in F.coef.items():
                block = c[:, ri, ci] * sc  # (k, dim)
                nzr, nzc = np.nonzero(block)
                rows.append(r0 + nzc)
                cols.append(v.offset + nzr)
                vals.append(block[nzr, nzc])
            r0 += dim
            sizes.append(m)
        A = sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(r0, self.nvar))
        return A, np.concatenate(b), n_lin, sizes

    def solve(self, objective: dict, solver: str = "CLARABEL", check: bool = True,
              tol: float = 1e-8, max_iter: int = 200, fallback: bool = True,
              regularisation: tuple[float, ...] = CLARABEL_REGULARISATION) -> SolveResult:
        """Minimise ``sum_v objective[v] * v`` (scalar variables) or, for a SymVar key, its
        coefficient times ``trace(v)``; returns the solution or raises :class:`SolverError`.

        ``fallback=True`` retries a failed Clarabel solve with SCS. ``regularisation``: the
        static regularisation constants Clarabel is tried with, in order, after a numerical
        breakdown.
        """
        solver = solver.upper()
        if solver not in SOLVERS:
            raise SolverError(f"unknown SDP solver {solver!r}; known: {', '.join(SOLVERS)}")
        q = np.zeros(self.nvar)
        for v, c in objective.items():
            if isinstance(v, SymVar):
                q[v.offset:v.offset + v.k] += c * (v.iu == v.ju)
            else:
                q[v.offset] += c
        try:
            res = self._solve_with(solver, q, tol, max_iter, regularisation)
        except SolverError as exc:
            if not (fallback and solver == "CLARABEL"):
                raise
            res, first_status = None, f"failed ({exc})"
        else:
            first_status = res.status
        if res is not None and not res.optimal and fallback and solver == "CLARABEL" \
                and "infeasible" not in res.status:
            res = None
        if res is None:
            res = self._solve_with("SCS", q, tol, max_iter, regularisation)
            res.fallback_from = f"CLARABEL: {first_status}"
        if check and not res.optimal:
            first_note = f" ({res.fallback_from} first)" if res.fallback_from else ""
            raise SolverError(f"SDP solver {res.solver} returned status '{res.status}' after "
                              f"{res.iterations} iterations ({res.n_lmis} LMIs, {res.n_variables} variables)"
                              f"{first_note}")
        return res

    def _solve_with(self, solver: str, q: np.ndarray, tol: float, max_iter: int,
                    regularisation: tuple[float, ...] = CLARABEL_REGULARISATION) -> SolveResult:
        t0 = time.perf_counter()
        A, b, n_lin, sizes = self._assemble(solver)
        P = sp.csc_matrix((self.nvar, self.nvar))
        t1 = time.perf_counter()
        if solver == "CLARABEL":
            import clarabel

            cones = ([clarabel.NonnegativeConeT(n_lin)] if n_lin else []) + [clarabel.PSDTriangleConeT(m) for m in sizes]
            iters = 0
            # a numerical breakdown is retried with a stronger static regularisation of the KKT
            # system: the synthesis LMIs are degenerate near their optimum, and 1e-7 (Clarabel's
            # default is 1e-8) turns most such breakdowns into solved problems
            for reg in regularisation:
                settings = clarabel.DefaultSettings()
                settings.verbose = False
                settings.max_iter = max_iter
                settings.tol_gap_abs = tol
                settings.tol_gap_rel = tol
                settings.tol_feas = tol
                settings.static_regularization_constant = reg
                # one thread: the KKT blocks are small, and when the other processors are busy
                # (a shared machine, a Dask study) the factorisation's worker threads cost half
                # again (2.0 s against 3.1 s for the three stages of the 21-point design)
                settings.max_threads = 1
                try:
                    sol = clarabel.DefaultSolver(P, q, A, b, cones, settings).solve()
                except (Exception, *_rust_panics()) as exc:  # a numerical breakdown; never KeyboardInterrupt
                    raise SolverError(f"Clarabel failed: {type(exc).__name__}: {exc}") from None
                status = _CLARABEL_STATUS.get(str(sol.status).split(".")[-1], str(sol.status))
                iters += int(sol.iterations)
                if status not in ("numerical_error", "insufficient_progress"):
                    break
            x = np.asarray(sol.x, dtype=float)
            obj = float(sol.obj_val)
        else:
            import scs

            data = {"A": A, "b": b, "c": q}
            cone = {"l": n_lin, "s": sizes}
            tol = max(tol, 1e-9) * SCS_TOL_FACTOR
            solver_obj = scs.SCS(data, cone, verbose=False, eps_abs=tol, eps_rel=tol,
                                 max_iters=20000, acceleration_lookback=10)
            sol = solver_obj.solve()
            info = sol["info"]
            status = {"solved": "optimal", "solved_inaccurate": "optimal_inaccurate",
                      "infeasible": "infeasible", "unbounded": "dual_infeasible",
                      "infeasible_inaccurate": "infeasible_inaccurate"}.get(info["status"], info["status"])
            x = np.asarray(sol["x"], dtype=float)
            iters = int(info["iter"])
            obj = float(info["pobj"])
        t2 = time.perf_counter()
        return SolveResult(status, status == "optimal", x, obj, iters, t2 - t1, t1 - t0, solver,
                           self.nvar, len(self.lmis), A.shape[0], tol=float(tol))
