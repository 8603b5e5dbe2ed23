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
        self.estimator = Estimator(self.model)
        self.name = self.kind = name
        m, N = self.model, self.model.N
        u = ca.SX.sym("u", N)
        p = ca.SX.sym("p", m.nx + 3)  # x0, ag0, dF, v_prev
        J = m.objective(p[:m.nx], p[m.nx], p[m.nx + 1], u, p[m.nx + 2])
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

    def reset(self) -> None:
        m = self.model
        self._z = self.estimator.initial_state()
        self._plan = np.full(m.N, self.settings.passive_voltage_v)
        self._lam = np.zeros(m.N)
        self._plan_valid = False
        self._v_prev = 0.0
        self.log: dict[str, list] = {"status": [], "iterations": [], "solve_s": [], "cost": [], "return_status": []}

    def solve(self, z_filt: np.ndarray, v_prev: float, u0: np.ndarray, lam0: np.ndarray | None = None):
        """One OCP solve from the filtered estimate ``z_filt`` with ``v_prev`` the voltage before,
        warm-started from the voltages ``u0`` (and bound multipliers ``lam0``); returns
        ``(u, lam, stats, seconds, cost)``."""
        m = self.model
        p = np.concatenate([z_filt[:m.nx], [z_filt[m.nx], z_filt[m.nx + 1], v_prev]])
        t0 = time.perf_counter()
        with interruptible():
            sol = self.solver(x0=u0, p=p, lbx=0.0, ubx=m.v_max, lam_x0=lam0 if lam0 is not None else 0.0)
        elapsed = time.perf_counter() - t0
        return np.asarray(sol["x"]).ravel(), np.asarray(sol["lam_x"]).ravel(), self.solver.stats(), elapsed, \
            float(sol["f"])

    def step(self, measurements) -> float:
        meas = np.asarray(measurements, dtype=float).ravel()
        z_filt = np.asarray(self._update(self._z, meas, self._v_prev)).ravel()
        warm = np.clip(self.S @ self._plan, 0.0, self.model.v_max)
        status, iters, elapsed, cost, ret = STATUS_PASSIVE, 0, 0.0, float("nan"), "estimate not finite"
        if np.all(np.isfinite(z_filt)):
            u, lam, stats, elapsed, cost = self.solve(z_filt, self._v_prev, warm, self._lam)
            iters, ret = int(stats.get("iter_count", 0)), str(stats.get("return_status", ""))
            ok = bool(stats.get("success")) and elapsed <= self.settings.ipopt_budget_s and np.all(np.isfinite(u))
            if ok:
                status, self._plan, self._lam, self._plan_valid = STATUS_OK, np.clip(u, 0, self.model.v_max), lam, True
            elif self._plan_valid:
                status, self._plan = STATUS_SHIFTED, warm
        else:
            z_filt = self.estimator.initial_state()
        if status == STATUS_PASSIVE:
            self._plan = np.full(self.model.N, self.settings.passive_voltage_v)
            self._plan_valid = False
        v = float(self._plan[0])
        self._z = np.asarray(self._predict(z_filt, v, self._v_prev)).ravel()
        self._v_prev = v
        for key, val in (("status", status), ("iterations", iters), ("solve_s", elapsed), ("cost", cost),
                         ("return_status", ret)):
            self.log[key].append(val)
        return v
