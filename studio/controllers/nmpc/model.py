"""The NMPC prediction model and cost, from the same CasADi plant as the simulator.

The optimiser's plant is :class:`studio.models.plant.CoupledPlant` with the smoothed damper
(``sign -> tanh(xd / delta)``), state ``x = [q, q']`` (relative to the table), plus an additive
damper-force error ``dF`` (N) that the estimator tracks: ``x' = f(x, v, ag) + B_F dF``. It is
discretised with classical RK4 over the prediction interval ``h`` (voltage held, ground
acceleration linear between the nodes).

Residuals at a node (the cost is ``0.5 |r|^2`` summed over the nodes ``t_1 .. t_N``)::

    r = [a2 / acc_scale,
         sqrt(2 drift_weight) x_b / drift_scale,
         sqrt(2 stroke_weight) max(0, |x_b| - stroke) / stroke]

``a2`` the absolute top-floor acceleration (m/s^2), ``x_b`` the base drift (m). The same
residuals give IPOPT's exact objective and the RTI's Gauss-Newton Hessian.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from studio.settings import NMPCSettings
from studio.errors import StudioInputError
from studio.models.dampers import BinghamType, make_damper
from studio.models.plant import CoupledPlant
from studio.models.structure import ShearBuilding

N_RESIDUALS = 3


class PredictionModel:
    """Discretised smooth plant, residuals and ground prediction of one NMPC design.

    Parameters
    ----------
    problem : :class:`studio.problem.Problem` (structure, Bingham-type damper, sampling)
    settings : :class:`NMPCSettings`
    """

    def __init__(self, problem, settings: NMPCSettings):
        settings.validate(problem.damper.v_max)
        damper = make_damper(problem.damper.model, problem.damper.params)
        if not isinstance(damper, BinghamType):
            raise StudioInputError(
                f"{problem.source or 'problem'} [damper]: field 'model' is {problem.damper.model!r}; the NMPC "
                "prediction model needs a static Bingham-type damper (modified-bingham or bingham)")
        self.problem = problem
        self.settings = settings
        self.structure = ShearBuilding.from_spec(problem.structure)
        self.damper = damper
        self.plant = CoupledPlant(self.structure, damper, smooth=True, delta=settings.smooth_delta_m_s)
        self.n_dof = self.structure.n_dof
        self.nx = 2 * self.n_dof
        self.dt = problem.sensors.dt
        self.h = settings.interval_samples * self.dt
        self.N = settings.horizon
        self.v_max = float(problem.damper.v_max)
        self.stroke = float(problem.damper.stroke_m)
        _, B_F, _ = self.structure.state_space()
        self.B_F = B_F.ravel()
        names = self.plant.output_names
        self.i_acc2 = names.index(f"acc_floor{self.n_dof - 1}") if self.n_dof > 1 else 0
        self.i_acc_base = names.index("acc_base")
        self.i_drift = names.index("drift_base")
        self._build()

    # -- symbolic pieces ----------------------------------------------------------------
    def _build(self):
        nx, s = self.nx, self.settings
        x = ca.SX.sym("x", nx)
        v, ag, dF = ca.SX.sym("v"), ca.SX.sym("ag"), ca.SX.sym("dF")
        xdot = self.plant.ode(x, v, ag) + ca.DM(self.B_F) * dF
        self.ode = ca.Function("nmpc_ode", [x, v, ag, dF], [xdot], ["x", "v", "ag", "dF"], ["xdot"])
        y = self.plant.outputs(x, v, ag)
        # absolute accelerations see the force error like the damper force
        acc = ca.vertcat(*[y[i] for i in range(self.n_dof)]) + ca.DM(self.B_F[self.n_dof:]) * dF
        self.accelerations = ca.Function("nmpc_acc", [x, v, ag, dF], [acc], ["x", "v", "ag", "dF"], ["acc"])
        a2 = acc[self.n_dof - 1]
        xb = y[self.i_drift]
        r = ca.vertcat(a2 / s.acc_scale_m_s2,
                       np.sqrt(2 * s.drift_weight) * xb / s.drift_scale_m,
                       np.sqrt(2 * s.stroke_weight) * ca.fmax(0.0, ca.fabs(xb) - self.stroke) / self.stroke)
        self.residual = ca.Function("nmpc_residual", [x, v, ag, dF], [r], ["x", "v", "ag", "dF"], ["r"])
        # terminal cost 0.5 w E(x)/E_s = 0.5 |L' x|^2 scaled, E = 0.5 (q' K q + q'' M q'')
        P = np.zeros((nx, nx))
        P[:self.n_dof, :self.n_dof] = self.structure.K
        P[self.n_dof:, self.n_dof:] = self.structure.M
        L = np.linalg.cholesky(P)
        self.terminal_matrix = np.sqrt(s.terminal_weight / (2 * s.energy_scale_j)) * L.T
        self.step = self.rk4(self.h, s.rk4_substeps, "nmpc_interval")

    def rk4(self, length: float, substeps: int, name: str) -> ca.Function:
        """``(x, v, ag0, ag1, dF) -> x_next`` over ``length`` seconds, ``ag`` linear in time."""
        x = ca.SX.sym("x", self.nx)
        v, ag0, ag1, dF = ca.SX.sym("v"), ca.SX.sym("ag0"), ca.SX.sym("ag1"), ca.SX.sym("dF")
        hh = length / substeps
        xk = x
        for i in range(substeps):
            a = lambda tau, i=i: ag0 + (ag1 - ag0) * (i * hh + tau) / length
            k1 = self.ode(xk, v, a(0.0), dF)
            k2 = self.ode(xk + hh / 2 * k1, v, a(hh / 2), dF)
            k3 = self.ode(xk + hh / 2 * k2, v, a(hh / 2), dF)
            k4 = self.ode(xk + hh * k3, v, a(hh), dF)
            xk = xk + hh / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return ca.Function(name, [x, v, ag0, ag1, dF], [xk], ["x", "v", "ag0", "ag1", "dF"], ["x_next"])

    # -- assumptions over the horizon ---------------------------------------------------
    def ground_factors(self) -> np.ndarray:
        """``ag(t_j) = factor_j * ag_hat`` at the nodes ``j = 0..N`` (the stated assumption on
        the unknown future ground acceleration, :attr:`NMPCSettings.ground_prediction`)."""
        t = np.arange(self.N + 1) * self.h
        mode = self.settings.ground_prediction
        if mode == "decay":
            return np.exp(-2 * np.pi * self.settings.ground_band_hz * t)
        if mode == "hold":
            return np.ones_like(t)
        out = np.zeros_like(t)
        out[0] = 1.0
        return out

    def warm_start_matrix(self) -> np.ndarray:
        """``S`` with ``u_warm = S u_plan``: the previous plan shifted by one control sample
        (``dt``) on the grid of intervals ``h``, by linear interpolation; the last value held."""
        N, phi = self.N, 1.0 / self.settings.interval_samples
        S = np.zeros((N, N))
        for j in range(N):
            S[j, j] += 1.0 - phi
            S[j, min(j + 1, N - 1)] += phi
        return S

    def rate_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """``(R, e0)``: the rate penalty ``0.5 w sum ((u_j - u_{j-1}) / v_max)^2`` with
        ``u_{-1} = v_prev`` is ``0.5 u' R u - v_prev e0' u + const``."""
        N = self.N
        D = np.eye(N) - np.eye(N, k=-1)
        w = self.settings.rate_weight / self.v_max**2
        e0 = np.zeros(N)
        e0[0] = w
        return w * D.T @ D, e0

    # -- the whole objective (single shooting), for IPOPT and for checks ------------------
    def trajectory(self, x0, ag0, dF, u):
        """States ``x_1..x_N`` (nx x N) and stacked residuals (3 x N) for voltages ``u`` (N),
        symbolic or numeric."""
        fac = self.ground_factors()
        dFp = dF if self.settings.hold_force_error else 0.0
        xs, rs = [], []
        xk = x0
        for j in range(self.N):
            xk = self.step(xk, u[j], fac[j] * ag0, fac[j + 1] * ag0, dFp)
            xs.append(xk)
            rs.append(self.residual(xk, u[j], fac[j + 1] * ag0, dFp))
        return ca.horzcat(*xs), ca.horzcat(*rs)

    def objective(self, x0, ag0, dF, u, v_prev):
        """The NMPC cost (see :class:`NMPCSettings`) of a voltage sequence ``u``."""
        X, Rr = self.trajectory(x0, ag0, dF, u)
        R, e0 = self.rate_matrices()
        uu = ca.vec(u) if isinstance(u, (ca.SX, ca.MX)) else ca.DM(np.asarray(u, float))
        rate = 0.5 * ca.mtimes([uu.T, ca.DM(R), uu]) - v_prev * ca.dot(ca.DM(e0), uu) \
            + 0.5 * self.settings.rate_weight * (v_prev / self.v_max) ** 2
        rT = ca.mtimes(ca.DM(self.terminal_matrix), X[:, -1])
        return 0.5 * ca.sumsqr(Rr) + rate + 0.5 * ca.sumsqr(rT)
