"""The real-time NMPC: one warm-started Gauss-Newton SQP iteration per sample (RTI).

One 500 Hz step, as one CasADi SX Function ``(xc, meas[5]) -> (xc_next, v)``:

1. estimator measurement update (:mod:`~studio.controllers.nmpc.estimator`);
2. warm start: the previous plan shifted by one sample, clipped to ``[0, v_max]``;
3. linearisation along the simulated warm-start trajectory (single shooting from the estimate,
   RK4 over each interval, its Jacobians by the chain rule through the stages), and condensing
   to the ``N`` voltages: the state sensitivities
   ``G_j = dx_j/du`` by the recursion ``G_{j+1} = A_j G_j + B_j e_j'``, the residual Jacobians
   ``J_j = R_x G_j + R_u e_j'`` and the Gauss-Newton Hessian ``sum J_j' J_j`` and gradient
   ``sum J_j' r_j`` (summed residual by residual), plus the exact quadratic rate penalty;
4. the condensed box-constrained QP in scaled voltages (units of ``v_max``) solved by at most
   ``NMPCSettings.qp_iterations`` active-set / projected-Newton iterations, which stop once the
   projected-gradient norm is at most ``NMPCSettings.qp_tolerance``
   (:mod:`~studio.controllers.nmpc.qp`);
5. checks: every number finite (estimate, QP data, QP solution);
6. the first voltage of the plan, clamped to ``[0, v_max]``; the estimator's prediction with it.

Status (kept in ``xc`` and returned by :meth:`NMPCRTI.replay`): 0 solved; 3 the QP reached its
iteration cap above the tolerance: its last iterate is applied and kept as the plan (it is
feasible and its QP cost is no higher than the warm start's: every iteration can only lower
it; the next samples carry on from it, the real-time iteration's way of spreading the work over
time); 2 a non-finite number appeared: the passive voltage is applied, the plan reset to it (and
a non-finite estimate reset to rest). Status 1 (the shifted previous plan applied) is the IPOPT
controller's fallback. The iteration count is bounded, so is the step's run time; there is no
time budget to overrun.

Controller state ``xc = [z_pred (nz), plan (N, V), v_prev (V), status]``.

Structure of the CasADi graph: the step is an SX Function holding one call to a never-inlined MX
Function (``nmpc_rti_core``), itself a chain of calls: SX glue (estimator update and warm
start; QP set-up; checks, status and prediction), 20 calls of the never-inlined interval
Function (propagation and linearisation), the condensing (20 calls of its step) and
``qp_iterations`` calls of the QP iteration. The compiled simulator and :mod:`studio.codegen`
inline SX steps; this keeps the MX inside intact, so the C passes the 20 x 20 Hessian between
the calls by pointer instead of copying it element by element (an SX step made the C 1.7 times
larger, 914 against 551 kB, the build 7 times slower and the step 40 % slower).
:attr:`NMPCRTI.codegen_pieces` hands :mod:`studio.codegen` the same chain with loop C for the
trajectory (the interval Function called in a loop), the condensing and the QP
(:mod:`~studio.controllers.nmpc.kernels`).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from studio.controllers.base import CasadiController
from studio.controllers.nmpc import kernels
from studio.controllers.nmpc.estimator import Estimator
from studio.controllers.nmpc.model import N_RESIDUALS, PredictionModel
from studio.controllers.nmpc.qp import BoxQP
from studio.settings import NMPCSettings
from studio.errors import StudioInputError

STATUS_OK, STATUS_SHIFTED, STATUS_PASSIVE, STATUS_UNCONVERGED = 0, 1, 2, 3


def _sym_outer(J):
    """``J' J`` with each pair computed once (SX), as a dense symmetric matrix."""
    n = J.shape[1]
    cols = [J[:, i] for i in range(n)]
    vals = {}
    for i in range(n):
        for j in range(i, n):
            vals[i, j] = ca.dot(cols[i], cols[j])
    return ca.reshape(ca.vertcat(*[vals[min(i, j), max(i, j)] for j in range(n) for i in range(n)]), n, n)


class RTIFunctions:
    """The pieces of one RTI step for a :class:`PredictionModel` (see the module docstring)."""

    def __init__(self, model: PredictionModel, estimator: Estimator, inline: bool = False):
        self.model, self.estimator = model, estimator
        s = model.settings
        nd = model.nd
        N, nx, nr, nu = model.N, model.nx, model.n_residuals, model.n_u
        opts = {} if inline else {"never_inline": True}

        # one interval: propagate and linearise (residual and its Jacobians at the node it ends at)
        x, u, ag0, ag1, dF = (ca.SX.sym(n, k) for n, k in (("x", nx), ("u", nd), ("ag0", 1), ("ag1", 1), ("dF", nd)))
        x_next, A, B = model.step_linearised(x, u, ag0, ag1, dF)
        xn = ca.SX.sym("xn", nx)
        r_sym = model.residual(xn, u, ag1, dF)
        res_jac = ca.Function("res_jac", [xn, u, ag1, dF], [r_sym, ca.jacobian(r_sym, xn), ca.jacobian(r_sym, u)])
        r, Rx, Ru = res_jac(x_next, u, ag1, dF)
        #: structural nonzeros ``(row, column)`` of the residual Jacobians (the rest are exact zeros)
        self.rx_pattern = tuple(zip(*res_jac.sparsity_out(1).get_triplet()))
        self.ru_pattern = tuple(zip(*res_jac.sparsity_out(2).get_triplet()))
        lin_out = [x_next, ca.densify(A), ca.densify(B), ca.densify(r), ca.densify(Rx), ca.densify(Ru),
                   0.5 * ca.sumsqr(r)]
        lin_names = (["x", "u", "ag0", "ag1", "dF"], ["x_next", "A", "B", "r", "Rx", "Ru", "cost"])
        self.linearise = ca.Function("nmpc_rti_linearise", [x, u, ag0, ag1, dF], lin_out, *lin_names, opts)
        #: the same, inlined where it is called (what the C of the trajectory loop calls)
        self.linearise_body = ca.Function("nmpc_rti_linearise", [x, u, ag0, ag1, dF], lin_out, *lin_names)
        # one condensing step: sensitivities G_j = dx_j/du and the Gauss-Newton sums, residual
        # by residual (H + J_0' J_0 + J_1' J_1 + ..., the rows of J = dr_j/du); the C of
        # studio.codegen computes the same numbers in loops that skip the structural zeros
        # (columns of inputs that come later, zeros of the residual Jacobians, residuals whose
        # Jacobian row is zero at a node), in the same order of operations
        As, Bs, rs = ca.SX.sym("A", nx, nx), ca.SX.sym("B", nx, nd), ca.SX.sym("r", nr)
        Rxs, Rus = ca.SX.sym("Rx", nr, nx), ca.SX.sym("Ru", nr, nd)
        Gam = ca.SX.sym("G", nx, nu)
        e = ca.SX.sym("e", nu, nd)
        Hacc, gacc = ca.SX.sym("H", nu, nu), ca.SX.sym("g", nu)
        Gam_next = ca.mtimes(As, Gam) + ca.mtimes(Bs, e.T)
        J = ca.mtimes(Rxs, Gam_next) + ca.mtimes(Rus, e.T)
        H_next, g_next = Hacc, gacc
        for k in range(nr):
            H_next = H_next + _sym_outer(J[k, :])
            g_next = g_next + J[k, :].T * rs[k]
        self.condense_step = ca.Function(
            "nmpc_rti_condense_step", [As, Bs, rs, Rxs, Rus, Gam, e, Hacc, gacc],
            [Gam_next, H_next, g_next],
            ["A", "B", "r", "Rx", "Ru", "G", "e", "H", "g"], ["G_next", "H_next", "g_next"], opts)
        # all N steps, on the stacked linearisation (vectors, column-major per interval)
        nb, nru = nx * nd, nr * nd
        A_all, B_all, r_all = ca.MX.sym("A_all", nx * nx * N), ca.MX.sym("B_all", nb * N), ca.MX.sym("r_all", nr * N)
        Rx_all, Ru_all = ca.MX.sym("Rx_all", nr * nx * N), ca.MX.sym("Ru_all", nru * N)
        Gk, Hk, gk = ca.MX.zeros(nx, nu), ca.MX.zeros(nu, nu), ca.MX.zeros(nu, 1)
        for j in range(N):
            Gk, Hk, gk = self.condense_step(
                ca.reshape(A_all[j * nx * nx:(j + 1) * nx * nx], nx, nx),
                ca.reshape(B_all[j * nb:(j + 1) * nb], nx, nd),
                r_all[j * nr:(j + 1) * nr], ca.reshape(Rx_all[j * nr * nx:(j + 1) * nr * nx], nr, nx),
                ca.reshape(Ru_all[j * nru:(j + 1) * nru], nr, nd), Gk, self.unit(j), Hk, gk)
        #: ``(A_all, B_all, r_all, Rx_all, Ru_all) -> (H, g, G_N)``, all column vectors
        self.condense_all = ca.Function("nmpc_rti_condense", [A_all, B_all, r_all, Rx_all, Ru_all],
                                    [ca.vec(Hk), gk, ca.vec(Gk)],
                                    ["A_all", "B_all", "r_all", "Rx_all", "Ru_all"], ["H", "g", "G_N"])
        self.qp = BoxQP(nu, s.qp_iterations, inline=inline, tolerance=s.qp_tolerance)
        self.nr = nr

    def unit(self, j: int) -> np.ndarray:
        """The columns of the identity that pick interval ``j``'s voltages from the decision vector."""
        m = self.model
        eye = np.eye(m.n_u)
        return eye[:, j] if m.nd == 1 else eye[:, j * m.nd:(j + 1) * m.nd]

    def trajectory(self, x0, ag0, dF, u_bar):
        """Simulate and linearise along ``u_bar`` (numeric, SX or MX; with MX every interval is a
        call): ``(x_N, A_all, B_all, r_all, Rx_all, Ru_all, cost)``, the stacks as column vectors."""
        m = self.model
        fac = m.ground_factors()
        dFp = dF if m.settings.hold_force_error else (0.0 if m.nd == 1 else np.zeros(m.nd))
        xk, pieces, cost = x0, [[] for _ in range(5)], 0.0
        for j in range(m.N):
            xk, A, B, r, Rx, Ru, c = self.linearise(xk, m.voltages_at(u_bar, j), fac[j] * ag0, fac[j + 1] * ag0, dFp)
            for store, value in zip(pieces, (A, B, r, Rx, Ru)):
                store.append(ca.vec(value))
            cost = cost + c
        return (xk, *[ca.vertcat(*store) for store in pieces], cost)

    def condense(self, x0, ag0, dF, u_bar, v_prev):
        """Condensed Gauss-Newton QP data in volts: ``(H, g, cost)`` at ``u_bar``: the QP in
        ``d = u - u_bar`` is ``min 0.5 d' H d + g' d``, ``cost`` the NMPC cost at ``u_bar``."""
        nu, nx = self.model.n_u, self.model.nx
        xN, A, B, r, Rx, Ru, cost = self.trajectory(x0, ag0, dF, u_bar)
        H, g, Gam = self.condense_all(A, B, r, Rx, Ru)
        return self.add_quadratic_terms(ca.reshape(H, nu, nu), g, cost, ca.reshape(Gam, nx, nu), xN, u_bar, v_prev)

    def add_quadratic_terms(self, H, g, cost, Gam, xN, u_bar, v_prev):
        """Add the terms that are exactly quadratic: the terminal energy and the rate penalty."""
        m = self.model
        if m.settings.terminal_weight > 0:
            LT = ca.DM(m.terminal_matrix)
            JT, rT = ca.mtimes(LT, Gam), ca.mtimes(LT, xN)
            H, g, cost = H + ca.mtimes(JT.T, JT), g + ca.mtimes(JT.T, rT), cost + 0.5 * ca.sumsqr(rT)
        R, e0 = (ca.DM(a) for a in m.rate_matrices())
        ub = u_bar if isinstance(u_bar, (ca.SX, ca.MX)) else ca.DM(np.asarray(u_bar, float))
        H = H + R
        if m.nd == 1:
            g = g + ca.mtimes(R, ub) - v_prev * e0
            cost = cost + 0.5 * ca.dot(ub, ca.mtimes(R, ub)) - v_prev * ca.dot(e0, ub)
        else:
            lin = ca.mtimes(e0, v_prev)
            g = g + ca.mtimes(R, ub) - lin
            cost = cost + 0.5 * ca.dot(ub, ca.mtimes(R, ub)) - ca.dot(lin, ub)
        return H, g, cost + m.rate_constant(v_prev)


def _all_finite(*exprs):
    """1 if every entry is finite: NaN and inf propagate into the sum of magnitudes, and NaN < inf
    is false (``s - s == 0`` would not do: SX simplifies it to 1)."""
    s = 0
    for e in exprs:
        s = s + ca.sum1(ca.fabs(ca.vec(e)))
    return s < np.inf


class NMPCRTI(CasadiController):
    """Real-time-iteration NMPC as a :class:`CasadiController` (runs inside the compiled simulator).

    Parameters
    ----------
    problem : :class:`studio.problem.Problem`
    settings : :class:`NMPCSettings`
    name : controller name

    Attributes
    ----------
    model, estimator, functions : the prediction model, the estimator and the RTI pieces
    diagnostics_function : ``(xc, meas) -> (xc_next, [v, status, qp_pg, cost, z_filt])``
    """

    def __init__(self, problem, settings: NMPCSettings | None = None, name: str = "nmpc_rti",
                 inline: bool = False):
        self.settings = settings if settings is not None else problem.design.nmpc
        self.model = PredictionModel(problem, self.settings)
        #: the fallback voltage of every damper (V, :meth:`NMPCSettings.passive_voltage`)
        self.passive_voltage_v = self.settings.passive_voltage(min(self.model.v_maxes))
        self.estimator = Estimator(self.model)
        self.functions = RTIFunctions(self.model, self.estimator, inline=inline)
        m, est, fn = self.model, self.estimator, self.functions
        N, nz, nx, nd, nu = m.N, est.nz, m.nx, m.nd, m.n_u
        # voltage scale: one number for one damper, one per decision variable for several
        vm = m.v_max if nd == 1 else ca.DM(np.tile(m.v_maxes, N))
        vm_now = m.v_max if nd == 1 else ca.DM(m.v_maxes)
        self.nz = nz
        nxc = nz + nu + nd + 1
        n_in = len(est.inputs)

        # glue as SX Functions (inlined wherever the step is expanded); the intervals and the QP
        # iterations stay calls
        xc, meas = ca.SX.sym("xc", nxc), ca.SX.sym("meas", n_in)
        z_pred, plan, v_prev = xc[:nz], xc[nz:nz + nu], (xc[nz + nu] if nd == 1 else xc[nz + nu:nz + nu + nd])
        z_filt = est.update(z_pred, meas, v_prev)
        u_bar = ca.fmin(ca.fmax(ca.mtimes(ca.DM(m.warm_start_matrix()), plan), 0.0), vm)
        prepare = ca.Function("nmpc_rti_prepare", [xc, meas], [z_filt, u_bar, v_prev])
        Hs, gs, cs = ca.SX.sym("H", nu, nu), ca.SX.sym("g", nu), ca.SX.sym("c")
        G_N, x_N, ub_s = ca.SX.sym("G", nx, nu), ca.SX.sym("xN", nx), ca.SX.sym("u_bar", nu)
        vp_s = ca.SX.sym("vp", nd)
        H2, g2, c2 = fn.add_quadratic_terms(Hs, gs, cs, G_N, x_N, ub_s, vp_s)
        H_scale = vm**2 if nd == 1 else ca.mtimes(vm, vm.T)
        qp_setup = ca.Function("nmpc_rti_qp_setup", [Hs, gs, cs, G_N, x_N, ub_s, vp_s],
                               [H2 * H_scale, g2 * vm, -ub_s / vm, (vm - ub_s) / vm, c2])
        zf_s, d_s, pg_s = ca.SX.sym("z_filt", nz), ca.SX.sym("d", nu), ca.SX.sym("pg")
        u_new = ca.fmin(ca.fmax(ub_s + vm * d_s, 0.0), vm)
        z_ok = _all_finite(zf_s)
        ok = ca.logic_and(z_ok, _all_finite(d_s, u_new, pg_s))
        converged = pg_s <= self.settings.qp_tolerance
        status = ca.if_else(ok, ca.if_else(converged, STATUS_OK, STATUS_UNCONVERGED), STATUS_PASSIVE)
        plan_next = ca.if_else(ok, u_new, ca.DM.ones(nu) * self.passive_voltage_v)
        v = ca.fmin(ca.fmax(plan_next[0] if nd == 1 else plan_next[:nd], 0.0), vm_now)
        z_next = est.predict(ca.if_else(z_ok, zf_s, ca.DM.zeros(nz)), v, vp_s)
        finish = ca.Function("nmpc_rti_finish", [zf_s, ub_s, d_s, pg_s, vp_s],
                             [ca.vertcat(z_next, plan_next, v, status), v, status])

        # the step as an MX graph of column-vector pieces, which studio.codegen emits one by one:
        # estimator update and warm start, simulation and linearisation over the horizon,
        # condensing, QP set-up, the QP, finish
        zf_m, ub_m = ca.MX.sym("z_filt", nz), ca.MX.sym("u_bar", nu)
        dF_m = zf_m[est.i_dF] if nd == 1 else zf_m[est.i_dF:est.i_dF + nd]
        x_N, A_all, B_all, r_all, Rx_all, Ru_all, cost = fn.trajectory(zf_m[:nx], zf_m[est.i_ag], dF_m, ub_m)
        trajectory = ca.Function("nmpc_rti_trajectory", [zf_m, ub_m], [A_all, B_all, r_all, Rx_all, Ru_all, cost, x_N],
                                 ["z_filt", "u_bar"], ["A_all", "B_all", "r_all", "Rx_all", "Ru_all", "cost", "x_N"])
        xc, meas = ca.MX.sym("xc", nxc), ca.MX.sym("meas", n_in)
        Hv, gv, Gv = ca.SX.sym("H", nu * nu), ca.SX.sym("g", nu), ca.SX.sym("G", nx * nu)
        x_N_s = ca.SX.sym("xN", nx)
        qp_setup_v = ca.Function("nmpc_rti_qp_setup_v", [Hv, gv, cs, Gv, x_N_s, ub_s, vp_s],
                                 [ca.vec(o) if k == 0 else o for k, o in enumerate(
                                     qp_setup(ca.reshape(Hv, nu, nu), gv, cs, ca.reshape(Gv, nx, nu), x_N_s, ub_s,
                                              vp_s))])
        qp_solve = fn.qp.solve_from_zero
        # the loop C kernels are written for one damper (one voltage per interval)
        condense_kernel = (kernels.condense_kernel(m.N, nx, N_RESIDUALS, fn.rx_pattern, fn.ru_pattern) if nd == 1
                           else None)
        trajectory_kernel = (kernels.trajectory_kernel(m.N, nx, N_RESIDUALS, m.ground_factors(), est.i_ag,
                                                       est.i_dF if self.settings.hold_force_error else None,
                                                       fn.linearise_body)
                             if nd == 1 else None)
        self.codegen_pieces = (
            (prepare, ("controller", "meas"), ("z_filt", "u_bar", "v_prev"), "prepare", None),
            (trajectory, ("z_filt", "u_bar"), ("A_all", "B_all", "r_all", "Rx_all", "Ru_all", "cost", "x_N"),
             "trajectory", trajectory_kernel),
            (fn.condense_all, ("A_all", "B_all", "r_all", "Rx_all", "Ru_all"), ("H", "g", "G_N"), "condense",
             condense_kernel),
            (qp_setup_v, ("H", "g", "cost", "G_N", "x_N", "u_bar", "v_prev"), ("Hq", "gq", "lb", "ub", None),
             "qp_setup", None),
            (qp_solve, ("Hq", "gq", "lb", "ub"), ("d", "pg"), "qp",
             kernels.box_qp_kernel(nu, self.settings.qp_iterations, self.settings.qp_tolerance)),
            (finish, ("z_filt", "u_bar", "d", "pg", "v_prev"), ("controller_next", "v", None), "finish", None),
        )
        z_filt, u_bar, v_prev = prepare(xc, meas)
        A_all, B_all, r_all, Rx_all, Ru_all, cost, x_N = trajectory(z_filt, u_bar)
        H, g, G_N = fn.condense_all(A_all, B_all, r_all, Rx_all, Ru_all)
        Hq, gq, lb, ub, cost = qp_setup_v(H, g, cost, G_N, x_N, u_bar, v_prev)
        #: (xc, meas) -> (H, g, lb, ub, u_bar) of the scaled QP in d = (u - u_bar) / v_max
        self.qp_data_function = ca.Function("nmpc_rti_qp_data", [xc, meas], [ca.reshape(Hq, nu, nu), gq, lb, ub,
                                                                             u_bar],
                                            ["xc", "meas"], ["H", "g", "lb", "ub", "u_bar"])
        d, pg = qp_solve(Hq, gq, lb, ub)
        xc_next, v, status = finish(z_filt, u_bar, d, pg, v_prev)
        # The step is an SX Function with one call to the never-inlined MX graph: the compiled
        # simulator inlines SX steps, and this keeps the MX inside as it is (pointers into the
        # work vector, no element-wise copies of the matrices between calls)
        core = ca.Function("nmpc_rti_core", [xc, meas], [xc_next, v], ["xc", "meas"], ["xc_next", "v"],
                           {"never_inline": True})
        xs, ms = ca.SX.sym("xc", nxc), ca.SX.sym("meas", n_in)
        f = ca.Function("nmpc_rti_step", [xs, ms], core(xs, ms), ["xc", "meas"], ["xc_next", "v"])
        self.diagnostics_function = ca.Function(
            "nmpc_rti_diagnostics", [xc, meas], [xc_next, ca.vertcat(v, status, pg, cost, z_filt)],
            ["xc", "meas"], ["xc_next", "diag"])
        x0 = np.concatenate([est.initial_state(), np.full(nu, self.passive_voltage_v), np.zeros(nd), [0.0]])
        super().__init__(name, f, x0, inputs=est.inputs, measurements=problem.sensors.measurement_names)

    @property
    def status(self) -> int:
        """Status of the last :meth:`step` (0 solved, 3 QP at its iteration cap, 2 passive)."""
        return round(self._x[-1])

    def replay(self, measurements: np.ndarray) -> dict[str, np.ndarray]:
        """Run the controller from rest over recorded measurements (the problem's measurement
        rows x N), e.g. those of a simulation with this controller (which it then reproduces):
        per sample the voltage ``voltage`` (V; a row per damper when there are several),
        ``status``, the QP's projected-gradient norm ``qp_pg``, the Gauss-Newton cost at the warm
        start ``cost``, the filtered estimate ``z_filt``, the plan after the step ``plan``
        (N n_d x samples, V) and the voltage before it ``v_prev``."""
        meas = np.asarray(measurements, dtype=float)
        if meas.ndim != 2:
            raise StudioInputError(f"replay: measurements must be (measurements, N), got shape {meas.shape}")
        meas = self.select(meas)
        xs, diag = self.diagnostics_function.mapaccum("replay", meas.shape[1])(self.x0, meas)
        xs, diag = np.asarray(xs), np.asarray(diag)
        nz, nu, nd = self.nz, self.model.n_u, self.model.nd
        v_prev = np.hstack([self.x0[nz + nu:nz + nu + nd, None], xs[nz + nu:nz + nu + nd, :-1]])
        return {"voltage": diag[0] if nd == 1 else diag[:nd], "status": diag[nd].round().astype(int),
                "qp_pg": diag[nd + 1], "cost": diag[nd + 2], "z_filt": diag[nd + 3:], "plan": xs[nz:nz + nu],
                "v_prev": v_prev[0] if nd == 1 else v_prev}
