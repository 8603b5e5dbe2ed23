"""The coupled plant: shear building plus MR dampers as one CasADi ODE.

State ``x = [q, q', s_1, s_2, ...]`` (``q`` relative to the table, ``s_j`` the internal states of
damper ``j``), inputs ``v`` (coil voltages, V, one per damper) and ``ag`` (table acceleration,
m/s^2). Outputs, in the order of :func:`output_names`: absolute accelerations of the levels
(m/s^2; the paper's 3-DOF testbed: base, floor 1, floor 2), drifts (base drift relative to the
table, then interstory drifts; m), then per damper its force (N) and velocity (m/s).

Stiction (Karnopp)
------------------
The Coulomb term ``fc(v) sign(xd)`` is discontinuous at zero velocity; adaptive integrators
stall on it and a fixed-step integrator chatters. The *exact* plant treats it with Karnopp's
stick-slip model: inside a velocity band ``|xd| < stiction_band`` the friction force is the force
that would hold the damper at rest (and bring its residual velocity to zero with time constant
``stick_tau``), clipped to ``+-fc(v)``; outside the band it is ``fc(v) sign(xd)``. The clipped
holding force meets ``fc sign(xd)`` continuously at the band edge whenever the damper slides, so
the right-hand side is continuous except at genuine stick/slip transitions, and the fixed-step
RK4 stays accurate (see ``docs/simulator.md`` for the measured error against a 10x finer step).
The *smoothed* plant (``smooth=True``) replaces ``sign`` by ``tanh(xd / delta)`` instead, for
optimisation (NMPC).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from studio.models.dampers import SMOOTH_DELTA, BinghamType, make_damper
from studio.models.structure import ShearBuilding, level_names, story_names

#: Karnopp band (m/s) and the time constant (s) with which a sticking damper's residual velocity
#: is driven to zero. 1 mm/s is below the sensor's velocity resolution at 500 Hz.
STICTION_BAND = 1.0e-3
STICK_TAU = 2.0e-3
#: eps of the quasi-LPV ``sign(rho)/rho -> 1/(|rho| + eps)`` (m/s): caps the Coulomb secant
#: damping at ``f_a / eps`` = 35 N s/m, the same order as ``c_0``.
LPV_EPS = 1.0e-2


def default_damper_names(n_dampers: int) -> tuple[str, ...]:
    """``("damper",)`` for one damper, ``("damper1", "damper2", ...)`` for several."""
    return ("damper",) if n_dampers == 1 else tuple(f"damper{j + 1}" for j in range(n_dampers))


def output_names(n_dof: int, kind: str = "base-isolated", damper_names=("damper",)) -> list[str]:
    """The plant's outputs: absolute accelerations of the levels, drifts of the stories (each
    level relative to the one below), then each damper's force and velocity."""
    acc = [f"acc_{x}" for x in level_names(n_dof, kind)]
    drift = [f"drift_{x}" for x in story_names(n_dof, kind)]
    return acc + drift + [f"{d}_{q}" for d in damper_names for q in ("force", "velocity")]


@dataclass(frozen=True)
class QuasiLPV:
    """Quasi-LPV model of the structure with damper (paper eq. 6), as CasADi functions of rho.

    ``xi' = A(rho) xi + B1 w + B2(rho) v``, ``y = C2 xi + D21 w`` with ``y`` the measured
    output, ``w`` the ground acceleration (m/s^2), ``v`` the voltage (V).
    ``A_fun(rho) -> A``, ``B2_fun(rho) -> B2``; ``B1``, ``C2``, ``D21`` constant.
    """

    A_fun: ca.Function
    B2_fun: ca.Function
    B1: np.ndarray
    C2: np.ndarray
    D21: np.ndarray
    D22: np.ndarray
    eps: float
    state_names: list[str]

    def A(self, rho: float) -> np.ndarray:
        return np.asarray(self.A_fun(rho))

    def B2(self, rho: float) -> np.ndarray:
        return np.asarray(self.B2_fun(rho))


class CoupledPlant:
    """Structure plus dampers, with all later stages built from these expressions.

    Parameters
    ----------
    structure : ShearBuilding
    damper : DamperModel, None, or one DamperModel or None per column of the structure's
        ``Gamma``; ``None`` removes a damper (all of them: the paper's "without damper" case)
    smooth : bool
        Replace ``sign`` by ``tanh(xd/delta)`` instead of Karnopp stiction.
    with_energy : bool
        Append two quadrature states: input energy ``E_in = -int q'^T M Lambda ag dt`` and
        dissipated energy ``E_d = int (q'^T C q' + sum_j F_j xd_j) dt`` (J), for energy-balance checks.
    damper_names : names of the dampers in the outputs (default :func:`default_damper_names`)

    The voltage input ``v`` has one entry per damper (present or not).
    """

    def __init__(self, structure: ShearBuilding, damper, smooth: bool = False,
                 delta: float = SMOOTH_DELTA, with_energy: bool = False,
                 stiction_band: float = STICTION_BAND, stick_tau: float = STICK_TAU, damper_names=None):
        self.structure = structure
        nd = structure.n_dampers
        dampers = list(damper) if isinstance(damper, (list, tuple)) else [damper] * nd if damper is None else [damper]
        if len(dampers) != nd:
            raise ValueError(f"the structure has {nd} damper locations, {len(dampers)} damper models given")
        self.dampers = dampers
        self.damper = dampers[0]
        self.n_v = nd
        self.damper_names = tuple(damper_names) if damper_names is not None else default_damper_names(nd)
        self.smooth = smooth
        self.delta = delta
        self.with_energy = with_energy
        self.stiction_band = stiction_band
        self.stick_tau = stick_tau
        n = structure.n_dof
        self.n_dof = n
        self.damper_states = [d.n_states if d is not None else 0 for d in dampers]
        self.n_damper = sum(self.damper_states)
        self.nx = 2 * n + self.n_damper + (2 if with_energy else 0)
        self.output_names = output_names(n, structure.kind, self.damper_names)
        self._build()

    @classmethod
    def from_problem(cls, problem, damper: bool = True, **kwargs) -> "CoupledPlant":
        structure = ShearBuilding.from_spec(problem.structure)
        models = [make_damper(d.model, d.params) if damper else None for d in problem.dampers]
        return cls(structure, models, damper_names=[d.name for d in problem.dampers], **kwargs)

    # -- symbolic construction ----------------------------------------------------------
    def parameter_vector(self) -> np.ndarray:
        """Numeric values of :attr:`theta`: the plant's numbers, in the order the symbolic
        functions (``ode_p``, ``outputs_p``, ``rk4_step(..., parametric=True)``) take them.

        ``theta = [vec(M^-1 K), vec(M^-1 C), vec(M^-1 Gamma), Lambda, M Lambda, vec(C), damper
        params (damper by damper)]`` (column-major ``vec``). Passing them as an input rather than
        baking them in lets one compiled simulator serve every mass, stiffness or
        damper-parameter sample of a study.
        """
        st = self.structure
        Minv = np.linalg.inv(st.M)
        parts = [(Minv @ st.K).ravel(order="F"), (Minv @ st.C).ravel(order="F"), (Minv @ st.Gamma).ravel(order="F"),
                 st.Lambda, st.M @ st.Lambda, st.C.ravel(order="F")]
        for d in self.dampers:
            if d is not None:
                parts.append(np.array(list(d.params.values()), dtype=float))
        return np.concatenate(parts)

    def _build(self):
        st, n, nd = self.structure, self.n_dof, self.n_v
        x = ca.SX.sym("x", self.nx)
        v = ca.SX.sym("v", nd)
        ag = ca.SX.sym("ag")
        n_params = [len(d.params) if d is not None else 0 for d in self.dampers]
        theta = ca.SX.sym("theta", 2 * n * n + n * nd + 2 * n + n * n + sum(n_params))
        self.theta = theta
        sizes = [n * n, n * n, n * nd, n, n, n * n] + n_params
        cuts = np.cumsum([0] + sizes)
        MinvK, MinvC = (ca.reshape(theta[cuts[i]:cuts[i + 1]], n, n) for i in (0, 1))
        BF = ca.reshape(theta[cuts[2]:cuts[3]], n, nd)
        Lam, MLam = (theta[cuts[i]:cuts[i + 1]] for i in (3, 4))
        C = ca.reshape(theta[cuts[5]:cuts[6]], n, n)
        p_dampers = [theta[cuts[6 + j]:cuts[7 + j]] if n_params[j] else None for j in range(nd)]
        q, qd = x[:n], x[n:2 * n]
        offsets = np.cumsum([2 * n] + self.damper_states)
        s_dampers = [x[offsets[j]:offsets[j + 1]] for j in range(nd)]
        E = st.damper_selector
        e = [ca.DM(E[j:j + 1, :]) for j in range(nd)]
        b_F = [BF[:, j] for j in range(nd)] if nd > 1 else [theta[cuts[2]:cuts[3]]]
        d = [ca.mtimes(e[j], q) for j in range(nd)]
        dd = [ca.mtimes(e[j], qd) for j in range(nd)]
        # M^-1 (-C q' - K q - M Lambda ag): the acceleration without the dampers
        qdd_free = -ca.mtimes(MinvC, qd) - ca.mtimes(MinvK, q) - Lam * ag
        F = self._damper_forces(d, dd, v, s_dampers, e, b_F, qdd_free, p_dampers)
        qdd = qdd_free
        for j in range(nd):
            qdd = qdd + b_F[j] * F[j]
        rates = [qd, qdd]
        for j, dm in enumerate(self.dampers):
            if dm is not None and dm.n_states:
                rates.append(dm.state_rate_expr(dd[j], d[j], v[j], s_dampers[j], p=p_dampers[j]))
        if self.with_energy:
            p_in = -ca.dot(qd, MLam * ag)
            p_d = ca.dot(qd, ca.mtimes(C, qd))
            for j in range(nd):
                p_d = p_d + F[j] * dd[j]
            rates += [p_in, p_d]
        xdot = ca.vertcat(*rates)
        acc_abs = qdd + Lam * ag
        drifts = ca.vertcat(q[0], q[1:] - q[:-1]) if n > 1 else q[0]
        y = ca.vertcat(acc_abs, drifts, *[z for j in range(nd) for z in (F[j], dd[j])])
        self.ode_p = ca.Function("plant_ode_p", [x, v, ag, theta], [xdot], ["x", "v", "ag", "theta"], ["xdot"])
        self.outputs_p = ca.Function("plant_outputs_p", [x, v, ag, theta], [y], ["x", "v", "ag", "theta"], ["y"])
        theta0 = ca.DM(self.parameter_vector())
        self.ode = ca.Function("plant_ode", [x, v, ag], [ca.substitute(xdot, theta, theta0)], ["x", "v", "ag"], ["xdot"])
        self.outputs = ca.Function("plant_outputs", [x, v, ag], [ca.substitute(y, theta, theta0)], ["x", "v", "ag"], ["y"])

    def _damper_forces(self, d, dd, v, s, e, b_F, qdd_free, p):
        """Every damper's force. Dampers with internal states (and smoothed ones) first: their
        force is a function of the state. Then the Karnopp dampers: each holds its own damper at
        rest against the acceleration it would have without its own force, with the other
        dampers' forces as computed (or, for other Karnopp dampers, their sliding force): exact
        for one damper; for several the holding force is clipped to the Coulomb level either way."""
        nd = len(self.dampers)
        F = [None] * nd
        karnopp = [j for j, dm in enumerate(self.dampers) if isinstance(dm, BinghamType) and not self.smooth]
        for j, dm in enumerate(self.dampers):
            if dm is None:
                F[j] = ca.SX(0)
            elif j not in karnopp:
                F[j] = dm.force_expr(dd[j], d[j], v[j], s[j], smooth=self.smooth, delta=self.delta, p=p[j])
        sliding = {j: self.dampers[j].force_expr(dd[j], d[j], v[j], s[j], smooth=False, p=p[j]) for j in karnopp}
        for j in karnopp:
            acc = qdd_free
            for k in range(nd):
                if k != j:
                    acc = acc + b_F[k] * (F[k] if F[k] is not None else sliding[k])
            F[j] = self._karnopp_force(self.dampers[j], dd[j], v[j], ca.mtimes(e[j], acc),
                                       -ca.mtimes(e[j], b_F[j]), p[j])
        return F

    def _karnopp_force(self, dm, dd, v, d_free, mobility, p):
        # the total damper force that holds d'' = -d'/tau (d_free: d'' without this damper;
        # mobility: d'' per unit damper force, 1/kg), friction part clipped to +-fc
        f_hold = (d_free + dd / self.stick_tau) / mobility
        fc = dm.coulomb_level(v, p)
        visc = dm.viscous_force_expr(dd, v, p)
        friction_stick = ca.fmin(ca.fmax(f_hold - visc, -fc), fc)
        friction = ca.if_else(ca.fabs(dd) < self.stiction_band, friction_stick, fc * ca.sign(dd))
        return friction + visc

    def initial_state(self) -> np.ndarray:
        x0 = np.zeros(self.nx)
        k = 2 * self.n_dof
        for dm, ns in zip(self.dampers, self.damper_states):
            if ns:
                x0[k:k + ns] = dm.initial_state()
            k += ns
        return x0

    def substeps_for(self, requested: int) -> int:
        """Substeps per sample actually used: a damper may need more than requested."""
        return max([int(requested)] + [dm.min_substeps for dm in self.dampers if dm is not None])

    def rk4_step(self, dt: float, substeps: int, parametric: bool = False) -> ca.Function:
        """One sample of length ``dt`` (s) with ``substeps`` classical RK4 steps; ``v`` held
        (zero-order hold), ``ag`` linear between its sample values ``ag0`` and ``ag1``. With
        ``parametric=True`` the Function takes :meth:`parameter_vector` as a last input."""
        x = ca.SX.sym("x", self.nx)
        v, ag0, ag1 = ca.SX.sym("v", self.n_v), ca.SX.sym("ag0"), ca.SX.sym("ag1")
        theta = ca.SX.sym("theta", self.theta.numel())
        h = dt / substeps
        xk = x
        for i in range(substeps):
            a_at = lambda tau: ag0 + (ag1 - ag0) * (i * h + tau) / dt  # noqa: E731
            f = lambda xx, a: self.ode_p(xx, v, a, theta)  # noqa: E731
            k1 = f(xk, a_at(0.0))
            k2 = f(xk + h / 2 * k1, a_at(h / 2))
            k3 = f(xk + h / 2 * k2, a_at(h / 2))
            k4 = f(xk + h * k3, a_at(h))
            xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if parametric:
            return ca.Function("plant_step_p", [x, v, ag0, ag1, theta], [xk], ["x", "v", "ag0", "ag1", "theta"], ["x_next"])
        xk = ca.substitute(xk, theta, ca.DM(self.parameter_vector()))
        return ca.Function("plant_step", [x, v, ag0, ag1], [xk], ["x", "v", "ag0", "ag1"], ["x_next"])

    # -- energies (with_energy=True) ----------------------------------------------------
    def energies(self, X: np.ndarray) -> dict[str, np.ndarray]:
        """Kinetic, potential, input and dissipated energy (J) along a state trajectory (nx x N)."""
        if not self.with_energy:
            raise ValueError("build the plant with with_energy=True")
        n, st = self.n_dof, self.structure
        q, qd = X[:n], X[n:2 * n]
        kinetic = 0.5 * np.einsum("it,ij,jt->t", qd, st.M, qd)
        potential = 0.5 * np.einsum("it,ij,jt->t", q, st.K, q)
        return {"kinetic": kinetic, "potential": potential, "input": X[-2], "dissipated": X[-1]}

    # -- linear and quasi-LPV models ----------------------------------------------------
    def quasi_lpv(self, eps: float = LPV_EPS) -> QuasiLPV:
        """The paper's quasi-LPV model (eq. 6), derived from the damper's own expressions.

        Scheduling parameter ``rho`` = damper velocity (m/s). Measured output
        ``y = -(x_2'' + x_g'')`` (m/s^2), the negated top-floor absolute acceleration.
        """
        if self.n_v != 1:
            raise ValueError(f"quasi-LPV models are for one damper; this plant has {self.n_v} (one scheduling "
                             "velocity and one voltage per damper would make a multi-parameter LPV design)")
        if not isinstance(self.damper, BinghamType):
            raise ValueError("quasi-LPV models need a Bingham-type damper (modified-bingham or bingham)")
        st, n = self.structure, self.n_dof
        A0, B_F, B_w = st.state_space()
        e = np.concatenate([np.zeros(n), st.damper_selector.ravel()]).reshape(1, -1)
        rho = ca.SX.sym("rho")
        k, b = self.damper.quasi_lpv_terms(rho, eps)
        A = ca.DM(A0) + ca.mtimes(ca.DM(B_F), k * ca.DM(e))
        B2 = ca.DM(B_F) * b
        # y = -(top absolute acceleration): A(rho) bottom row includes the damper through F = k xd + b v
        Ay = -A[2 * n - 1, :]
        By = -B2[2 * n - 1, :]
        A_fun = ca.Function("A_rho", [rho], [A])
        B2_fun = ca.Function("B2_rho", [rho], [B2])
        Cy_fun = ca.Function("C2_rho", [rho], [Ay])
        Dyu_fun = ca.Function("D22_rho", [rho], [By])
        # The top floor is not the damper's DOF in the paper's plant, so C2, D22 do not depend on rho
        C2 = np.asarray(Cy_fun(0.3))
        if not np.allclose(C2, np.asarray(Cy_fun(-0.1))) or np.any(np.asarray(Dyu_fun(0.2)) != 0):
            raise ValueError("the measured floor is coupled directly to the damper: C2/D22 depend on rho")
        D21 = -(B_w[2 * n - 1] + st.Lambda[-1]).reshape(1, 1)
        names = [f"q{i}" for i in range(n)] + [f"qd{i}" for i in range(n)]
        return QuasiLPV(A_fun, B2_fun, B_w.copy(), C2, D21, np.zeros((1, 1)), eps, names)
