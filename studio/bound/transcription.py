"""Direct multiple shooting of the clairvoyant semi-active control problem.

The ground motion is known in advance; the decision variables are the plant state at every
sample ``x_0 .. x_N`` (scaled), the voltage held over each sample ``v_0 .. v_{N-1}`` (V, in
``[0, v_max]``) and, for the peak objective, the epigraph level ``t`` (m/s^2). Each shooting
interval is one sample of the studio's simulator: ``x_{k+1} = F(x_k, v_k, ag_k, ag_{k+1})`` with
``F`` the plant's own RK4 step (:meth:`~studio.models.plant.CoupledPlant.rk4_step`; voltage held,
table acceleration linear over the sample), and the top-floor absolute acceleration of sample
``k`` is the plant's output at ``(x_k, v_k, ag_k)``, exactly as the simulator reports it. Only the
Coulomb ``sign`` differs: the solver's plant smooths it to ``tanh(xd / delta)`` (the exact plant's
Karnopp stiction is not differentiable); the exact replay of the optimal voltage
(:mod:`studio.bound.solve`) measures what smoothing costs.

Objectives: ``peak`` minimises ``t`` subject to ``-t <= a_k <= t`` (epigraph of the peak
absolute top-floor acceleration); ``rms`` minimises ``mean(a_k^2)``. The base drift (the first
state, the base displacement relative to the table) is bounded by ``+-D`` at every sample as a
simple bound on the state variables.

Derivatives
-----------
Every interval contributes the same small blocks: the defect's and the acceleration's Jacobian
with respect to ``(x_k, v_k)`` (the defect is ``-I`` in ``x_{k+1}``) and the Hessian of the
interval's share of the Lagrangian in ``(x_k, v_k)``. Three per-interval kernels (value,
Jacobian, Hessian) are built once from the plant's expressions, compiled to native code and
cached on disk (:func:`studio.jit.compiled`, keyed by their hash), mapped over the record, and
their blocks scattered into the NLP's sparse Jacobian and upper-triangular Hessian, which are
handed to IPOPT as ``jac_g`` and ``hess_lag``. Letting CasADi differentiate the mapped graph
instead gives the same numbers but compiles (or interprets) the derivative kernels anew in every
process: measured here, 5-14 s of setup per solve against under a second with the cache.
The record's samples enter as parameters, so one NLP serves every record of the same length.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from studio import jit
from studio.errors import StudioInputError
from studio.models.dampers import SMOOTH_DELTA
from studio.models.plant import CoupledPlant

OBJECTIVES = ("peak", "rms")


@dataclass(frozen=True)
class TranscriptionSettings:
    """How the optimal control problem is discretised.

    Parameters
    ----------
    objective : ``"peak"`` (epigraph of the peak top-floor absolute acceleration) or ``"rms"``
    substeps : RK4 substeps per sample in the solver's plant (the exact replay uses the problem's)
    delta : smoothing velocity of ``sign(xd) -> tanh(xd / delta)`` (m/s)
    """

    objective: str = "peak"
    substeps: int = 2
    delta: float = SMOOTH_DELTA

    def __post_init__(self):
        if self.objective not in OBJECTIVES:
            raise StudioInputError(f"bound objective {self.objective!r}: must be one of {', '.join(OBJECTIVES)}")
        if isinstance(self.substeps, bool) or not isinstance(self.substeps, int) or self.substeps < 1:
            raise StudioInputError(f"bound substeps = {self.substeps!r}: must be an integer >= 1")
        if not np.isfinite(self.delta) or self.delta <= 0:
            raise StudioInputError(f"bound smoothing delta = {self.delta!r} m/s: must be a positive number")


@dataclass(frozen=True)
class IntervalKernels:
    """One shooting interval's value and derivatives, with ``u = (z_k, v_k)`` and ``z = x / scale``.

    ``value(z, z_next, v, ag, ag_next, scale) -> (defect, acc)``;
    ``jacobian(z, v, ag, ag_next, scale) -> (d defect / du, d acc / du)`` (dense);
    ``hessian(z, v, ag, ag_next, scale, mu_defect, mu_acc, c) -> d2 L / du2`` (dense) of
    ``L = mu_defect . defect + mu_acc acc + c acc^2``. ``symbolic_value`` is ``value`` as an SX
    Function, for the NLP's own graph: CasADi builds derivative functions of that graph when the
    solver is set up (even when IPOPT is given its own), and a compiled kernel has none.
    """

    value: ca.Function
    jacobian: ca.Function
    hessian: ca.Function
    symbolic_value: ca.Function


_KERNELS: dict[tuple, IntervalKernels] = {}


def _plant_key(plant: CoupledPlant) -> tuple:
    d = plant.damper
    return (type(d).__name__ if d is not None else None, plant.smooth, plant.delta, plant.nx, plant.n_dof,
            tuple(plant.structure.damper_selector.ravel()), tuple(np.round(plant.parameter_vector(), 15)))


def interval_kernels(plant: CoupledPlant, dt: float, substeps: int, compiled: bool = True) -> IntervalKernels:
    """The kernels of one interval of ``plant`` (memoised per process; compiled ones cached on disk)."""
    key = (_plant_key(plant), float(dt), int(substeps), bool(compiled))
    if key in _KERNELS:
        return _KERNELS[key]
    nx = plant.nx
    z, z1, S = ca.SX.sym("z", nx), ca.SX.sym("z_next", nx), ca.SX.sym("scale", nx)
    v, a0, a1 = ca.SX.sym("v"), ca.SX.sym("ag"), ca.SX.sym("ag_next")
    mu_d, mu_a, c = ca.SX.sym("mu_defect", nx), ca.SX.sym("mu_acc"), ca.SX.sym("c")
    x = z * S
    x_next = plant.rk4_step(dt, substeps)(x, v, a0, a1)
    f_next = x_next / S  # the defect without its "- z_next", which is linear
    acc = plant.outputs(x, v, a0)[plant.n_dof - 1]
    u = ca.vertcat(z, v)
    lagrangian = ca.dot(mu_d, f_next) + mu_a * acc + c * acc ** 2
    kernels = IntervalKernels(
        ca.Function("bound_value", [z, z1, v, a0, a1, S], [f_next - z1, acc]),
        ca.Function("bound_jacobian", [z, v, a0, a1, S],
                    [ca.densify(ca.jacobian(f_next, u)), ca.densify(ca.jacobian(acc, u))]),
        ca.Function("bound_hessian", [z, v, a0, a1, S, mu_d, mu_a, c], [ca.densify(ca.hessian(lagrangian, u)[0])]),
        None,
    )
    kernels = IntervalKernels(*(jit.compiled(f) if compiled else f
                                for f in (kernels.value, kernels.jacobian, kernels.hessian)), kernels.value)
    _KERNELS[key] = kernels
    return kernels


def _scatter(n_row: int, n_col: int, rows: np.ndarray, cols: np.ndarray, values: ca.MX) -> ca.MX:
    """The sparse matrix with ``values[i]`` at ``(rows[i], cols[i])`` (no duplicates)."""
    order = np.lexsort((rows, cols))  # compressed-column order: by column, then row
    sp = ca.Sparsity.triplet(n_row, n_col, rows[order].tolist(), cols[order].tolist())
    if sp.nnz() != rows.size:
        raise RuntimeError("scatter: duplicate entries in the sparsity pattern")
    return ca.MX(sp, values[order.tolist()])


class MultipleShooting:
    """The NLP of the bound for one record length.

    Parameters
    ----------
    plant : the smoothed plant (``CoupledPlant(..., smooth=True)``)
    dt : sample interval (s)
    n_intervals : number of samples ``N`` of the record
    settings : :class:`TranscriptionSettings`
    state_scale : typical magnitude of each state (m, m/s, ...); the NLP works in ``x / scale``

    compiled : native kernels (default; the virtual machine where ``False``)

    Attributes
    ----------
    nlp : dict with ``x`` (decision vector), ``p`` (the ``N + 1`` table accelerations, m/s^2),
        ``f`` and ``g``, ready for :func:`casadi.nlpsol`
    derivatives : the ``grad_f``, ``jac_g`` and ``hess_lag`` options for :func:`casadi.nlpsol`
    """

    def __init__(self, plant: CoupledPlant, dt: float, n_intervals: int, settings: TranscriptionSettings,
                 state_scale: np.ndarray, compiled: bool = True):
        if n_intervals < 2:
            raise StudioInputError(f"the record has {n_intervals} samples; the bound needs at least 2")
        self.plant, self.dt, self.N, self.settings = plant, float(dt), int(n_intervals), settings
        self.nx = plant.nx
        self.scale = np.asarray(state_scale, dtype=float).reshape(-1)
        if self.scale.size != self.nx or np.any(~np.isfinite(self.scale)) or np.any(self.scale <= 0):
            raise ValueError(f"state_scale must hold {self.nx} positive numbers")
        self.substeps = plant.substeps_for(settings.substeps)
        self.peak = settings.objective == "peak"
        self.top = plant.n_dof - 1  # output index of the top floor's absolute acceleration
        self.kernels = interval_kernels(plant, self.dt, self.substeps, compiled)
        self.nlp, self.derivatives = self._build()

    @property
    def n_z(self) -> int:
        """Number of (scaled) state variables, ``nx (N + 1)``."""
        return self.nx * (self.N + 1)

    def _block_columns(self) -> np.ndarray:
        """(N, nx + 1): the decision-vector index of ``u_k = (z_k, v_k)``'s entries."""
        k = np.arange(self.N)[:, None]
        cols = k * self.nx + np.arange(self.nx + 1)[None, :]
        cols[:, self.nx] = self.n_z + np.arange(self.N)
        return cols

    def _build(self) -> tuple[dict, dict]:
        N, nx, n_z = self.N, self.nx, self.n_z
        nu = nx + 1
        w = ca.MX.sym("w", self.n_w)
        ag = ca.MX.sym("ag", N + 1)
        Z = ca.reshape(w[:n_z], nx, N + 1)
        V = ca.reshape(w[n_z:n_z + N], 1, N)
        a0, a1 = ca.reshape(ag[:N], 1, N), ca.reshape(ag[1:], 1, N)
        S = ca.DM(self.scale)
        defect, acc = self.kernels.value.map(N)(Z[:, :N], Z[:, 1:], V, a0, a1, S)
        sym_defect, sym_acc = self.kernels.symbolic_value.map(N)(Z[:, :N], Z[:, 1:], V, a0, a1, S)
        Jd, Ja = self.kernels.jacobian.map(N)(Z[:, :N], V, a0, a1, S)  # (nx, nu N), (1, nu N)
        cols = self._block_columns()
        k = np.arange(N)

        # constraint Jacobian: defect rows k nx + i; (peak) acc - t rows nx N + k, acc + t rows nx N + N + k
        rows_d = (k[:, None, None] * nx + np.arange(nx)[None, None, :]) + 0 * cols[:, :, None]
        cols_d = np.broadcast_to(cols[:, :, None], (N, nu, nx))
        r = [rows_d.ravel(), (k[:, None] * nx + np.arange(nx)).ravel()]
        c = [cols_d.ravel(), ((k[:, None] + 1) * nx + np.arange(nx)).ravel()]
        vals = [ca.vec(Jd), ca.DM.ones(nx * N) * -1.0]
        if self.peak:
            t_col = np.full(N, self.n_w - 1)
            for offset, sign in ((nx * N, -1.0), (nx * N + N, 1.0)):
                r += [np.repeat(offset + k, nu), offset + k]
                c += [cols.ravel(), t_col]
                vals += [ca.vec(Ja), ca.DM.ones(N) * sign]
            g = ca.vertcat(ca.vec(defect), ca.vec(acc) - w[-1], ca.vec(acc) + w[-1])
            f = w[-1]
            grad = ca.DM.zeros(self.n_w)
            grad[-1] = 1.0
        else:
            g = ca.vec(defect)
            f = ca.sumsqr(acc) / N
            grad = ca.densify(_scatter(self.n_w, 1, cols.ravel(), np.zeros(N * nu, dtype=int),
                                       ca.vec(ca.repmat(2.0 / N * acc, nu, 1)) * ca.vec(Ja)))
        n_g = g.numel()
        J = _scatter(n_g, self.n_w, np.concatenate(r), np.concatenate(c), ca.vertcat(*vals))

        # Hessian of the Lagrangian: one (nu x nu) block per interval, upper triangle in w's order
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", n_g)
        mu_d = ca.reshape(lam_g[:nx * N], nx, N)
        if self.peak:
            mu_a = ca.reshape(lam_g[nx * N:nx * N + N] + lam_g[nx * N + N:], 1, N)
            weight = ca.DM.zeros(1, N)
        else:
            mu_a = ca.DM.zeros(1, N)
            weight = ca.repmat(lam_f / N, 1, N)
        H = self.kernels.hessian.map(N)(Z[:, :N], V, a0, a1, S, mu_d, mu_a, weight)  # (nu, nu N)
        ia, ib = np.triu_indices(nu)
        value_index = (k[:, None] * nu + ib[None, :]) * nu + ia[None, :]
        hess = _scatter(self.n_w, self.n_w, cols[:, ia].ravel(), cols[:, ib].ravel(), ca.vec(H)[value_index.ravel().tolist()])

        derivatives = {
            "grad_f": ca.Function("bound_grad_f", [w, ag], [f, grad]),
            "jac_g": ca.Function("bound_jac_g", [w, ag], [g, J]),
            "hess_lag": ca.Function("bound_hess_lag", [w, ag, lam_f, lam_g], [hess]),
        }
        if self.peak:
            sym_f, sym_g = w[-1], ca.vertcat(ca.vec(sym_defect), ca.vec(sym_acc) - w[-1], ca.vec(sym_acc) + w[-1])
        else:
            sym_f, sym_g = ca.sumsqr(sym_acc) / N, ca.vec(sym_defect)
        return {"x": w, "p": ag, "f": sym_f, "g": sym_g}, derivatives

    # -- layout of the decision vector --------------------------------------------------
    @property
    def n_w(self) -> int:
        return self.nx * (self.N + 1) + self.N + (1 if self.peak else 0)

    def pack(self, X: np.ndarray, V: np.ndarray, t: float | None = None) -> np.ndarray:
        """Decision vector from states ``X`` (nx x N+1, SI), voltages ``V`` (N, V) and the level ``t``."""
        parts = [(np.asarray(X, float) / self.scale[:, None]).ravel(order="F"), np.asarray(V, float).ravel()]
        if self.peak:
            parts.append([float(t) if t is not None else 0.0])
        return np.concatenate(parts)

    def unpack(self, w) -> tuple[np.ndarray, np.ndarray, float | None]:
        """States (nx x N+1, SI), voltages (N, V) and the epigraph level (m/s^2, or None)."""
        w = np.asarray(w, dtype=float).ravel()
        n_z = self.n_z
        X = w[:n_z].reshape(self.nx, self.N + 1, order="F") * self.scale[:, None]
        V = w[n_z:n_z + self.N]
        return X, V, (float(w[-1]) if self.peak else None)

    def bounds(self, x0: np.ndarray, drift_limit_m: float, v_max: float) -> dict[str, np.ndarray]:
        """``lbx, ubx, lbg, ubg`` for the initial state ``x0``, base drift ``|x_b| <= drift_limit_m``
        at the samples ``0 .. N-1`` (those the simulator reports) and ``0 <= v <= v_max``."""
        N, nx = self.N, self.nx
        lz, uz = np.full((nx, N + 1), -np.inf), np.full((nx, N + 1), np.inf)
        lz[0, :N], uz[0, :N] = -drift_limit_m / self.scale[0], drift_limit_m / self.scale[0]
        z0 = np.asarray(x0, float) / self.scale
        lz[:, 0], uz[:, 0] = z0, z0
        lbx = [lz.ravel(order="F"), np.zeros(N)]
        ubx = [uz.ravel(order="F"), np.full(N, float(v_max))]
        lbg, ubg = [np.zeros(nx * N)], [np.zeros(nx * N)]
        if self.peak:
            lbx.append([0.0])
            ubx.append([np.inf])
            lbg += [np.full(N, -np.inf), np.zeros(N)]
            ubg += [np.zeros(N), np.full(N, np.inf)]
        return {"lbx": np.concatenate(lbx), "ubx": np.concatenate(ubx), "lbg": np.concatenate(lbg),
                "ubg": np.concatenate(ubg)}

    def rollout(self, x0: np.ndarray, V: np.ndarray, ag: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The solver's own plant under voltages ``V``: states (nx x N+1) and top-floor
        absolute accelerations (N, m/s^2); a consistent initial guess for the NLP."""
        step = self.plant.rk4_step(self.dt, self.substeps)
        ag = np.asarray(ag, float).reshape(1, -1)
        V = np.asarray(V, float).reshape(1, -1)
        Xs = np.asarray(step.mapaccum(self.N)(x0, V, ag[:, :self.N], ag[:, 1:]))
        X = np.hstack([np.asarray(x0, float).reshape(-1, 1), Xs])
        out = self.plant.outputs.map(self.N)(X[:, :self.N], V, ag[:, :self.N])
        return X, np.asarray(out)[self.top]
