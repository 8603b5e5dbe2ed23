"""The reference NMPC: the full nonlinear problem solved by IPOPT at every sample.

Single shooting over the ``N`` voltages (the same prediction model, cost and bounds as the RTI,
exact Hessian), warm-started from the previous solution shifted by one sample. It runs in the
simulator's Python loop: an offline quality reference, not a real-time controller.

Failure handling: if IPOPT does not report success, or exceeds its per-sample CPU budget
(``NMPCSettings.ipopt_budget_s``, also passed to IPOPT as ``max_cpu_time``), the controller
applies the previous plan shifted by one sample (status 1) or, without a valid plan, the passive
voltage (status 2). ``log`` keeps the status, iteration count and solve time of every sample.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from studio.controllers.base import MEASUREMENTS
from studio.controllers.nmpc.estimator import Estimator
from studio.controllers.nmpc.model import PredictionModel
from studio.interrupts import interruptible
from studio.settings import NMPCSettings

STATUS_OK, STATUS_SHIFTED, STATUS_PASSIVE = 0, 1, 2


class NMPCIpopt:
    """IPOPT at every sample (a Python controller).

    Parameters
    ----------
    problem : :class:`studio.problem.Problem`
    settings : :class:`NMPCSettings`
    name : controller name
    """

    reads = MEASUREMENTS
    damper = True

    def __init__(self, problem, settings: NMPCSettings | None = None, name: str = "nmpc_ipopt"):
        self.settings = settings if settings is not None else problem.design.nmpc
        self.model = PredictionModel(problem, self.settings)
        #: the fallback voltage of every damper (V, :meth:`NMPCSettings.passive_voltage`)
        self.passive_voltage_v = self.settings.passive_voltage(min(self.model.v_maxes))
        self.estimator = Estimator(self.model)
        self.name = self.kind = name
        m, nd = self.model, self.model.nd
        #: the estimator's channels: the measurement names :meth:`step` reads out of the problem's
        self.inputs = self.estimator.inputs
        self.measurements = problem.sensors.measurement_names
        self._index = [list(self.measurements).index(x) for x in self.inputs]
        u = ca.SX.sym("u", m.n_u)
        p = ca.SX.sym("p", m.nx + 1 + 2 * nd)  # x0, ag0, dF, v_prev
        dF, v_prev = p[m.nx + 1:m.nx + 1 + nd], p[m.nx + 1 + nd:]
        J = m.objective(p[:m.nx], p[m.nx], dF[0] if nd == 1 else dF, u, v_prev[0] if nd == 1 else v_prev)
        opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "show_eval_warnings": False,
                "ipopt.max_iter": self.settings.ipopt_max_iter, "ipopt.max_cpu_time": self.settings.ipopt_budget_s,
                "ipopt.tol": 1e-8, "ipopt.mu_strategy": "adaptive",
                "ipopt.warm_start_init_point": "yes", "ipopt.warm_start_bound_push": 1e-9,
                "ipopt.warm_start_mult_bound_push": 1e-9}
        self.solver = ca.nlpsol("nmpc_ipopt", "ipopt", {"x": u, "p": p, "f": J}, opts)
        self.S = m.warm_start_matrix()
        self._update = self.estimator.update
        self._predict = self.estimator.predict
        self.reset()

    @property
    def n_outputs(self) -> int:
        return self.model.nd

    @property
    def _ub(self) -> np.ndarray:
        return np.tile(self.model.v_maxes, self.model.N)

    def reset(self) -> None:
        m = self.model
        self._z = self.estimator.initial_state()
        self._plan = np.full(m.n_u, self.passive_voltage_v)
        self._lam = np.zeros(m.n_u)
        self._plan_valid = False
        self._v_prev = 0.0 if m.nd == 1 else np.zeros(m.nd)
        self.log: dict[str, list] = {"status": [], "iterations": [], "solve_s": [], "cost": [], "return_status": []}

    def solve(self, z_filt: np.ndarray, v_prev: float, u0: np.ndarray, lam0: np.ndarray | None = None):
        """One OCP solve from the filtered estimate ``z_filt`` with ``v_prev`` the voltage before,
        warm-started from the voltages ``u0`` (and bound multipliers ``lam0``); returns
        ``(u, lam, stats, seconds, cost)``."""
        m = self.model
        p = np.concatenate([z_filt[:m.nx], [z_filt[m.nx]], z_filt[m.nx + 1:m.nx + 1 + m.nd], np.ravel(v_prev)])
        t0 = time.perf_counter()
        ubx = m.v_max if m.nd == 1 else self._ub
        with interruptible():
            sol = self.solver(x0=u0, p=p, lbx=0.0, ubx=ubx, lam_x0=lam0 if lam0 is not None else 0.0)
        elapsed = time.perf_counter() - t0
        return np.asarray(sol["x"]).ravel(), np.asarray(sol["lam_x"]).ravel(), self.solver.stats(), elapsed, \
            float(sol["f"])

    def step(self, measurements) -> float | np.ndarray:
        meas = np.asarray(measurements, dtype=float).ravel()
        if meas.size == len(self.measurements) and meas.size != len(self.inputs):
            meas = meas[self._index]
        z_filt = np.asarray(self._update(self._z, meas, self._v_prev)).ravel()
        vmax = self.model.v_max if self.model.nd == 1 else self._ub
        warm = np.clip(self.S @ self._plan, 0.0, vmax)
        status, iters, elapsed, cost, ret = STATUS_PASSIVE, 0, 0.0, float("nan"), "estimate not finite"
        if np.all(np.isfinite(z_filt)):
            u, lam, stats, elapsed, cost = self.solve(z_filt, self._v_prev, warm, self._lam)
            iters, ret = int(stats.get("iter_count", 0)), str(stats.get("return_status", ""))
            ok = bool(stats.get("success")) and elapsed <= self.settings.ipopt_budget_s and np.all(np.isfinite(u))
            if ok:
                status, self._plan, self._lam, self._plan_valid = STATUS_OK, np.clip(u, 0, vmax), lam, True
            elif self._plan_valid:
                status, self._plan = STATUS_SHIFTED, warm
        else:
            z_filt = self.estimator.initial_state()
        if status == STATUS_PASSIVE:
            self._plan = np.full(self.model.n_u, self.passive_voltage_v)
            self._plan_valid = False
        v = float(self._plan[0]) if self.model.nd == 1 else self._plan[:self.model.nd].copy()
        self._z = np.asarray(self._predict(z_filt, v, self._v_prev)).ravel()
        self._v_prev = v
        for key, val in (("status", status), ("iterations", iters), ("solve_s", elapsed), ("cost", cost),
                         ("return_status", ret)):
            self.log[key].append(val)
        return v
