"""The NMPC prediction model and cost, from the same CasADi plant as the simulator.

The optimiser's plant is :class:`studio.models.plant.CoupledPlant` with the smoothed damper
(``sign -> tanh(xd / delta)``), state ``x = [q, q']`` (relative to the table), plus an additive
damper-force error ``dF`` (N) that the estimator tracks: ``x' = f(x, v, ag) + B_F dF``. It is
discretised with classical RK4 over the prediction interval ``h`` (voltage held, ground
acceleration linear between the nodes).

Residuals at a node (the cost is ``0.5 |r|^2`` summed over the nodes ``t_1 .. t_N``)::

    r = [a2 / acc_scale,
         sqrt(2 drift_weight) d_k / drift_scale                      (each damper k),
         sqrt(2 stroke_weight) max(0, |d_k| - stroke_k) / stroke_k]   (each damper k)

``a2`` the absolute top-floor acceleration (m/s^2), ``d_k`` damper k's displacement (m; the
paper's one damper: the base drift). The same residuals give IPOPT's exact objective and the RTI's
Gauss-Newton Hessian. With several dampers the decision vector holds, interval by interval, one
voltage per damper (``u[j * n_d + k]``).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from studio.settings import NMPCSettings
from studio.errors import StudioInputError
from studio.models.dampers import BinghamType, make_damper
from studio.models.plant import CoupledPlant
from studio.models.structure import ShearBuilding

N_RESIDUALS = 3  # of one damper: 1 + 2 n_d in general (PredictionModel.n_residuals)


def check_dampers(problem) -> list[BinghamType]:
    """The problem's damper models, each static and Bingham-type as the NMPC's prediction needs;
    a clear error otherwise."""
    dampers = [make_damper(d.model, d.params) for d in problem.dampers]
    for d, dm in zip(problem.dampers, dampers):
        if not isinstance(dm, BinghamType):
            raise StudioInputError(
                f"{problem.source or 'problem'}: damper {d.name!r} is {d.model!r}; the NMPC prediction model "
                "needs static Bingham-type dampers (modified-bingham or bingham): its 8 ms intervals cannot "
                "integrate a Bouc-Wen model's stiff hysteresis. Fit a Bingham model to it (studio identify) "
                "and design the NMPC on that")
    return dampers


class PredictionModel:
    """Discretised smooth plant, residuals and ground prediction of one NMPC design.

    Parameters
    ----------
    problem : :class:`studio.problem.Problem` (structure, Bingham-type dampers, sampling)
    settings : :class:`NMPCSettings`
    """

    def __init__(self, problem, settings: NMPCSettings):
        settings.validate(float(min(problem.v_max)))
        dampers = check_dampers(problem)
        self.problem = problem
        self.settings = settings
        self.structure = ShearBuilding.from_spec(problem.structure)
        self.dampers = dampers
        self.damper = dampers[0]
        self.nd = len(dampers)
        self.plant = CoupledPlant(self.structure, dampers, smooth=True, delta=settings.smooth_delta_m_s,
                                  damper_names=[d.name for d in problem.dampers])
        self.n_dof = self.structure.n_dof
        self.nx = 2 * self.n_dof
        self.dt = problem.sensors.dt
        self.h = settings.interval_samples * self.dt
        self.N = settings.horizon
        self.v_maxes = np.array([d.v_max for d in problem.dampers], dtype=float)
        self.strokes = np.array([d.stroke_m for d in problem.dampers], dtype=float)
        self.v_max = float(self.v_maxes[0])
        self.stroke = float(self.strokes[0])
        self.between = [d.between for d in problem.dampers]
        _, B_F, _ = self.structure.state_space()
        self.B_F_matrix = B_F
        self.B_F = B_F.ravel() if self.nd == 1 else B_F
        names = self.plant.output_names
        self.i_acc2 = self.n_dof - 1
        self.i_acc_base = 0
        self.i_drift = names.index(f"drift_{self.structure_stories[0]}")
        self._build()

    @property
    def structure_stories(self) -> tuple[str, ...]:
        return self.problem.structure.stories

    @property
    def n_residuals(self) -> int:
        return 1 + 2 * self.nd

    @property
    def n_u(self) -> int:
        """Decision variables: one voltage per damper and interval."""
        return self.N * self.nd

    def _force_term(self, B, dF):
        return ca.DM(B) * dF if self.nd == 1 else ca.mtimes(ca.DM(B), dF)

    def damper_displacements(self, x, y) -> list:
        """Each damper's displacement from the state ``x`` or (adjacent levels) the drifts in ``y``."""
        n, E = self.n_dof, self.structure.damper_selector + 0.0
        out = []
        for k, b in enumerate(self.between):
            if b is not None:
                out.append(y[n + b[1] - 1])
            else:
                out.append(ca.mtimes(ca.DM(E[k:k + 1]), x[:n]))
        return out

    # -- symbolic pieces ----------------------------------------------------------------
    def _build(self):
        nx, s, nd = self.nx, self.settings, self.nd
        x = ca.SX.sym("x", nx)
        v, ag, dF = ca.SX.sym("v", nd), ca.SX.sym("ag"), ca.SX.sym("dF", nd)
        xdot = self.plant.ode(x, v, ag) + self._force_term(self.B_F, dF)
        self.ode = ca.Function("nmpc_ode", [x, v, ag, dF], [xdot], ["x", "v", "ag", "dF"], ["xdot"])
        y = self.plant.outputs(x, v, ag)
        # absolute accelerations see the force error like the damper force
        B_acc = self.B_F[self.n_dof:] if nd == 1 else self.B_F_matrix[self.n_dof:]
        acc = ca.vertcat(*[y[i] for i in range(self.n_dof)]) + self._force_term(B_acc, dF)
        self.accelerations = ca.Function("nmpc_acc", [x, v, ag, dF], [acc], ["x", "v", "ag", "dF"], ["acc"])
        a2 = acc[self.n_dof - 1]
        res = [a2 / s.acc_scale_m_s2]
        disps = self.damper_displacements(x, y)
        res += [np.sqrt(2 * s.drift_weight) * d / s.drift_scale_m for d in disps]
        res += [np.sqrt(2 * s.stroke_weight) * ca.fmax(0.0, ca.fabs(d) - st) / st for d, st in zip(disps, self.strokes)]
        r = ca.vertcat(*res)
        self.residual = ca.Function("nmpc_residual", [x, v, ag, dF], [r], ["x", "v", "ag", "dF"], ["r"])
        # terminal cost 0.5 w E(x)/E_s = 0.5 |L' x|^2 scaled, E = 0.5 (q' K q + q'' M q'')
        P = np.zeros((nx, nx))
        P[:self.n_dof, :self.n_dof] = self.structure.K
        P[self.n_dof:, self.n_dof:] = self.structure.M
        L = np.linalg.cholesky(P)
        self.terminal_matrix = np.sqrt(s.terminal_weight / (2 * s.energy_scale_j)) * L.T
        self.step = self.rk4(self.h, s.rk4_substeps, "nmpc_interval")
        #: the same step with its Jacobians (the RTI's linearisation)
        self.step_linearised = self.rk4_linearised(self.h, s.rk4_substeps, "nmpc_interval_lin")

    def rk4(self, length: float, substeps: int, name: str) -> ca.Function:
        """``(x, v, ag0, ag1, dF) -> x_next`` over ``length`` seconds, ``ag`` linear in time."""
        x = ca.SX.sym("x", self.nx)
        v, ag0, ag1, dF = ca.SX.sym("v", self.nd), ca.SX.sym("ag0"), ca.SX.sym("ag1"), ca.SX.sym("dF", self.nd)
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

    def rk4_linearised(self, length: float, substeps: int, name: str) -> ca.Function:
        """``(x, v, ag0, ag1, dF) -> (x_next, A, B)``: :meth:`rk4` with its Jacobians
        ``A = dx_next/dx`` and ``B = dx_next/dv`` by the chain rule through the stages, each
        stage's ODE Jacobian applied as a (sparse) matrix product: about 20 % fewer operations
        than CasADi's forward mode on the RK4 expression, the same numbers to rounding."""
        nx, nd = self.nx, self.nd
        xs, vs, ags, dFs = ca.SX.sym("x", nx), ca.SX.sym("v", nd), ca.SX.sym("ag"), ca.SX.sym("dF", nd)
        f = self.ode(xs, vs, ags, dFs)
        ode_lin = ca.Function("nmpc_ode_lin", [xs, vs, ags, dFs], [f, ca.jacobian(f, xs), ca.jacobian(f, vs)])
        x = ca.SX.sym("x", nx)
        v, ag0, ag1, dF = ca.SX.sym("v", nd), ca.SX.sym("ag0"), ca.SX.sym("ag1"), ca.SX.sym("dF", nd)
        hh = length / substeps
        eye = ca.DM.eye(nx)
        xk, A, B = x, eye, ca.DM.zeros(nx, nd)
        for i in range(substeps):
            def a(tau, i=i):
                return ag0 + (ag1 - ag0) * (i * hh + tau) / length
            ks, Ks, Bs = [], [], []
            for c, tau in ((0.0, 0.0), (hh / 2, hh / 2), (hh / 2, hh / 2), (hh, hh)):
                # stage k = f(xk + c k_prev): dk/dx = J (I + c dk_prev/dx), dk/dv = J c dk_prev/dv + f_v
                xi = xk if not ks else xk + c * ks[-1]
                k, J, Jv = ode_lin(xi, v, a(tau), dF)
                K = J if not ks else ca.mtimes(J, eye + c * Ks[-1])
                Bk = Jv if not ks else ca.mtimes(J, c * Bs[-1]) + Jv
                ks.append(k)
                Ks.append(K)
                Bs.append(Bk)
            A_sub = eye + hh / 6 * (Ks[0] + 2 * Ks[1] + 2 * Ks[2] + Ks[3])
            B_sub = hh / 6 * (Bs[0] + 2 * Bs[1] + 2 * Bs[2] + Bs[3])
            xk = xk + hh / 6 * (ks[0] + 2 * ks[1] + 2 * ks[2] + ks[3])
            A, B = (A_sub, B_sub) if i == 0 else (ca.mtimes(A_sub, A), ca.mtimes(A_sub, B) + B_sub)
        return ca.Function(name, [x, v, ag0, ag1, dF], [xk, A, B], ["x", "v", "ag0", "ag1", "dF"],
                           ["x_next", "A", "B"])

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
        (``dt``) on the grid of intervals ``h``, by linear interpolation; the last value held
        (each damper's voltages alike)."""
        N, phi = self.N, 1.0 / self.settings.interval_samples
        S = np.zeros((N, N))
        for j in range(N):
            S[j, j] += 1.0 - phi
            S[j, min(j + 1, N - 1)] += phi
        return S if self.nd == 1 else np.kron(S, np.eye(self.nd))

    def rate_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """``(R, e0)``: the rate penalty ``0.5 w sum_k sum_j ((u_jk - u_{j-1}k) / v_max,k)^2`` with
        ``u_{-1} = v_prev`` is ``0.5 u' R u - e0 v_prev + const`` (``e0``: a vector for one damper,
        N n_d x n_d for several)."""
        N = self.N
        D = np.eye(N) - np.eye(N, k=-1)
        if self.nd == 1:
            w = self.settings.rate_weight / self.v_max**2
            e0 = np.zeros(N)
            e0[0] = w
            return w * D.T @ D, e0
        w = np.diag(self.settings.rate_weight / self.v_maxes**2)
        e0 = np.zeros((N * self.nd, self.nd))
        e0[:self.nd] = w
        return np.kron(D.T @ D, w), e0

    def rate_constant(self, v_prev):
        """The constant ``0.5 w sum_k (v_prev,k / v_max,k)^2`` of the rate penalty."""
        if self.nd == 1:
            return 0.5 * self.settings.rate_weight * (v_prev / self.v_max) ** 2
        return 0.5 * self.settings.rate_weight * ca.sumsqr(v_prev / ca.DM(self.v_maxes))

    def voltages_at(self, u, j):
        """The voltages of interval ``j`` in a decision vector ``u``."""
        return u[j] if self.nd == 1 else u[j * self.nd:(j + 1) * self.nd]

    # -- the whole objective (single shooting), for IPOPT and for checks ------------------
    def trajectory(self, x0, ag0, dF, u):
        """States ``x_1..x_N`` (nx x N) and stacked residuals (n_residuals x N) for voltages
        ``u`` (N n_d), symbolic or numeric."""
        fac = self.ground_factors()
        dFp = dF if self.settings.hold_force_error else (0.0 if self.nd == 1 else np.zeros(self.nd))
        xs, rs = [], []
        xk = x0
        for j in range(self.N):
            uj = self.voltages_at(u, j)
            xk = self.step(xk, uj, fac[j] * ag0, fac[j + 1] * ag0, dFp)
            xs.append(xk)
            rs.append(self.residual(xk, uj, fac[j + 1] * ag0, dFp))
        return ca.horzcat(*xs), ca.horzcat(*rs)

    def objective(self, x0, ag0, dF, u, v_prev):
        """The NMPC cost (see :class:`NMPCSettings`) of a voltage sequence ``u``."""
        X, Rr = self.trajectory(x0, ag0, dF, u)
        R, e0 = self.rate_matrices()
        uu = ca.vec(u) if isinstance(u, (ca.SX, ca.MX)) else ca.DM(np.asarray(u, float))
        lin = v_prev * ca.dot(ca.DM(e0), uu) if self.nd == 1 else ca.dot(ca.mtimes(ca.DM(e0), v_prev), uu)
        rate = 0.5 * ca.mtimes([uu.T, ca.DM(R), uu]) - lin + self.rate_constant(v_prev)
        rT = ca.mtimes(ca.DM(self.terminal_matrix), X[:, -1])
        return 0.5 * ca.sumsqr(Rr) + rate + 0.5 * ca.sumsqr(rT)
