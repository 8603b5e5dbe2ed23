"""MR damper models, written once as CasADi expressions.

Sign convention: ``xd`` is the damper velocity (m/s; here the base velocity relative to the
table), ``x`` its displacement (m), ``v`` the coil voltage (V), and the force ``F`` (N) is the
force the damper exerts *against* the motion, so that ``F * xd >= 0`` for a dissipative device.
The structure receives ``Gamma * F`` with ``Gamma = [-1, 0, 0]``.

Three models:

* :class:`ModifiedBingham` -- the paper's eq. (1),
  ``F = (f_a + f_b v) sign(xd) + (c_0 + c_0v v) xd exp(-(xd / v_0)^2)``.
* :class:`Bingham` -- the standard Bingham model ``F = (f_a + f_b v) sign(xd) + (c_0 + c_0v v) xd``.
* :class:`BoucWen` -- Spencer, Dyke, Sain and Carlson (1997), "Phenomenological model for
  magnetorheological dampers", with internal states (evolutionary variable z, internal
  displacement y, filtered voltage u), optionally rescaled to another device (``force_scale``,
  ``voltage_scale``).

The Bingham-type models are written as a Coulomb level ``fc(v)`` times a sign plus a viscous
coefficient ``cv(xd, v)`` times the velocity. From that one split come the exact force (for
simulation, with Karnopp stiction in :mod:`studio.models.plant`), the smoothed force
(``sign -> tanh(xd / delta)``, for gradient-based optimisation), and the quasi-LPV terms used
in synthesis (``sign(rho) / rho -> 1 / (|rho| + eps)``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from studio.errors import StudioInputError

#: Default smoothing velocity of ``sign(xd) -> tanh(xd / delta)`` (m/s). At 1 mm/s the smoothed
#: Coulomb force is within 0.1 % of the exact one above |xd| = 3.8 mm/s, while the slope
#: ``f_a / delta`` stays small enough for IPOPT to converge from poor starting points.
SMOOTH_DELTA = 1.0e-3

#: The parameters of each model, SI units (N, N/V, N s/m, N s/(m V), m/s). The Bingham-type
#: models have no defaults: their values are a device's, given by the problem file or identified.
PARAMETERS = {
    "modified-bingham": ("f_a", "f_b", "c_0", "c_0v", "v_0"),
    "bingham": ("f_a", "f_b", "c_0", "c_0v"),
}

#: Spencer et al. (1997) identified parameters, the 14 of the published model converted to SI
#: (N, m, s, V): the defaults of :class:`BoucWen` (with ``force_scale = voltage_scale = 1``). The
#: published device produced about 1.5 kN at 2.25 V; a problem's ``[truth_damper]`` table
#: rescales it to its own device.
SPENCER_1997_SI = {
    "c0a": 2100.0,   # N s/m      (21.0 N s/cm)
    "c0b": 350.0,    # N s/(m V)  (3.50 N s/(cm V))
    "k0": 4690.0,    # N/m        (46.9 N/cm)
    "c1a": 28300.0,  # N s/m      (283 N s/cm)
    "c1b": 295.0,    # N s/(m V)  (2.95 N s/(cm V))
    "k1": 500.0,     # N/m        (5.00 N/cm)
    "x0": 0.143,     # m          (14.3 cm), accumulator preload k1 x0 (see BoucWen)
    "alpha_a": 14000.0,  # N/m    (140 N/cm)
    "alpha_b": 69500.0,  # N/(m V) (695 N/(cm V))
    "gamma": 3.63e6,  # 1/m^2     (363 cm^-2)
    "beta": 3.63e6,   # 1/m^2     (363 cm^-2)
    "A": 301.0,
    "n": 2.0,
    "eta": 190.0,     # 1/s, voltage (current driver) filter
}
BOUC_WEN_DEFAULTS = {**SPENCER_1997_SI, "force_scale": 1.0, "voltage_scale": 1.0}
PARAMETERS["bouc-wen"] = tuple(BOUC_WEN_DEFAULTS)


#: Units a problem file may state its damper parameters in (``units = "N-cm"``): the force unit
#: in N and the number of length units in a metre. Times are in s, voltages in V in every unit
#: system. "N-cm" is the unit system of Spencer et al. (1997) and Dyke et al. (1996).
UNIT_SYSTEMS = {"SI": (1.0, 1.0), "N-m": (1.0, 1.0), "N-cm": (1.0, 100.0), "N-mm": (1.0, 1000.0),
                "kN-m": (1000.0, 1.0), "kN-cm": (1000.0, 100.0), "kN-mm": (1000.0, 1000.0)}

#: The dimension of every parameter as (exponent of force, exponent of length); ``"-n"`` is the
#: length exponent ``-n`` of the Bouc-Wen ``gamma`` and ``beta`` (``z`` is a length, so
#: ``gamma |xd| z |z|^(n-1)`` is a velocity when ``gamma`` is in 1/length^n).
DIMENSIONS = {
    "modified-bingham": {"f_a": (1, 0), "f_b": (1, 0), "c_0": (1, -1), "c_0v": (1, -1), "v_0": (0, 1)},
    "bingham": {"f_a": (1, 0), "f_b": (1, 0), "c_0": (1, -1), "c_0v": (1, -1)},
    "bouc-wen": {"c0a": (1, -1), "c0b": (1, -1), "k0": (1, -1), "c1a": (1, -1), "c1b": (1, -1), "k1": (1, -1),
                 "x0": (0, 1), "alpha_a": (1, -1), "alpha_b": (1, -1), "gamma": (0, "-n"), "beta": (0, "-n"),
                 "A": (0, 0), "n": (0, 0), "eta": (0, 0), "force_scale": (0, 0), "voltage_scale": (0, 0)},
}


def unit_system(units: str, where: str = "damper") -> tuple[float, float]:
    """``(force unit in N, length units per metre)`` of a name of :data:`UNIT_SYSTEMS` (any case)."""
    for name, factors in UNIT_SYSTEMS.items():
        if name.lower() == str(units).lower():
            return factors
    raise StudioInputError(f"{where}: field 'units' is {units!r}; known: {', '.join(UNIT_SYSTEMS)} "
                           "(force-length; times in s, voltages in V)")


def to_si(model: str, params: dict[str, float], units: str = "SI", where: str = "damper") -> dict[str, float]:
    """The parameters of ``model`` given in ``units`` (:data:`UNIT_SYSTEMS`), converted to SI."""
    force, per_metre = unit_system(units, where)
    dims = DIMENSIONS[model] if model in DIMENSIONS else {}
    n = float(params.get("n", BOUC_WEN_DEFAULTS["n"])) if model == "bouc-wen" else 0.0
    out = {}
    for key, value in params.items():
        fe, le = dims.get(key, (0, 0))
        le = -n if le == "-n" else le
        v = float(value) * force ** fe
        out[key] = v / per_metre ** le if le > 0 else v * per_metre ** (-le)
    return out


def default_params(model: str) -> dict[str, float]:
    """Default parameters of a damper model by name: Spencer's published values for
    ``bouc-wen``; none for the Bingham-type models (an empty dict)."""
    if model not in PARAMETERS:
        raise StudioInputError(f"unknown damper model {model!r}; known: {', '.join(PARAMETERS)}")
    return dict(BOUC_WEN_DEFAULTS) if model == "bouc-wen" else {}


def parameter_names(model: str) -> tuple[str, ...]:
    """The parameters of a damper model by name, in the order of its parameter vector."""
    if model not in PARAMETERS:
        raise StudioInputError(f"unknown damper model {model!r}; known: {', '.join(PARAMETERS)}")
    return PARAMETERS[model]


def _exact_sign(x):
    return ca.sign(x)


@dataclass(frozen=True)
class DamperModel:
    """Common interface of all damper models.

    Subclasses define :meth:`force_expr` and, for internal states, :meth:`state_rate_expr`.
    ``n_states`` internal states ``s``; their initial value is :meth:`initial_state`.
    """

    params: dict[str, float] = field(default_factory=dict)
    name: str = "damper"
    n_states: int = 0
    has_coulomb: bool = False
    #: fewer RK4 substeps per 2 ms sample make the internal dynamics unstable (see BoucWen)
    min_substeps: int = 1

    def __post_init__(self):
        names = parameter_names(self.name)
        unknown = set(self.params) - set(names)
        if unknown:
            raise StudioInputError(f"damper {self.name!r}: unknown parameter(s) {sorted(unknown)}; known: "
                                   f"{', '.join(names)}")
        given = {k: float(v) for k, v in self.params.items()}
        missing = [k for k in names if k not in given and k not in default_params(self.name)]
        if missing:
            raise StudioInputError(f"damper {self.name!r}: missing parameter(s) {', '.join(missing)}")
        merged = {k: given.get(k, default_params(self.name).get(k)) for k in names}
        for k, v in merged.items():
            if not np.isfinite(v) or v < 0:
                raise StudioInputError(f"damper {self.name!r}: parameter {k!r} must be finite and >= 0, got {v}")
        object.__setattr__(self, "params", merged)

    def initial_state(self) -> np.ndarray:
        return np.zeros(self.n_states)

    # -- symbolic interface -------------------------------------------------------------
    def force_expr(self, xd, x, v, s, smooth: bool = False, delta: float = SMOOTH_DELTA, p=None):
        raise NotImplementedError

    def state_rate_expr(self, xd, x, v, s, p=None):
        return ca.SX(0, 1)

    def param_symbols(self) -> tuple[ca.SX, list[str]]:
        """One SX symbol per parameter, for identification (the same expressions, parameters free)."""
        names = list(self.params)
        return ca.SX.sym("p", len(names)), names

    def _p(self, p):
        """Parameters as a dict of numbers or of the entries of a symbolic vector ``p``."""
        if p is None:
            return self.params
        names = list(self.params)
        return {k: p[i] for i, k in enumerate(names)}

    def force_function(self, smooth: bool = False, delta: float = SMOOTH_DELTA) -> ca.Function:
        """``F(xd [m/s], x [m], v [V], s) -> force [N]``; exact sign or ``tanh(xd/delta)``."""
        xd, x, v = ca.SX.sym("xd"), ca.SX.sym("x"), ca.SX.sym("v")
        s = ca.SX.sym("s", self.n_states)
        return ca.Function(
            f"{self.name.replace('-', '_')}_force", [xd, x, v, s], [self.force_expr(xd, x, v, s, smooth, delta)],
            ["xd", "x", "v", "s"], ["F"],
        )

    def dynamics_function(self) -> ca.Function:
        """``ds/dt = f(xd, x, v, s)`` of the internal states (empty for static models)."""
        xd, x, v = ca.SX.sym("xd"), ca.SX.sym("x"), ca.SX.sym("v")
        s = ca.SX.sym("s", self.n_states)
        return ca.Function(
            f"{self.name.replace('-', '_')}_dynamics", [xd, x, v, s], [self.state_rate_expr(xd, x, v, s)],
            ["xd", "x", "v", "s"], ["sdot"],
        )

    def force(self, xd, v, x=0.0, s=None) -> np.ndarray:
        """Numeric force (N) for arrays of velocity (m/s) and voltage (V); static models only need xd, v."""
        xd, v, x = np.broadcast_arrays(np.asarray(xd, float), np.asarray(v, float), np.asarray(x, float))
        f = self.force_function()
        s = np.zeros((self.n_states, xd.size)) if s is None else np.asarray(s, float).reshape(self.n_states, -1)
        out = f.map(xd.size)(xd.reshape(1, -1), x.reshape(1, -1), v.reshape(1, -1), s)
        return np.asarray(out).reshape(xd.shape)


@dataclass(frozen=True)
class BinghamType(DamperModel):
    """Coulomb level ``fc(v)`` times a sign plus a viscous coefficient ``cv(xd, v)`` times ``xd``."""

    has_coulomb: bool = True

    def coulomb_level(self, v, p=None):
        q = self._p(p)
        return q["f_a"] + q["f_b"] * v

    def viscous_coefficient(self, xd, v, p=None):
        raise NotImplementedError

    def force_expr(self, xd, x, v, s, smooth: bool = False, delta: float = SMOOTH_DELTA, p=None):
        sgn = ca.tanh(xd / delta) if smooth else _exact_sign(xd)
        return self.coulomb_level(v, p) * sgn + self.viscous_coefficient(xd, v, p) * xd

    def viscous_force_expr(self, xd, v, p=None):
        return self.viscous_coefficient(xd, v, p) * xd

    def quasi_lpv_terms(self, rho, eps: float):
        """Quasi-LPV split of the force at damper velocity ``rho``: ``F = k(rho) xd + b(rho) v``.

        ``k(rho) = fc(0) / (|rho| + eps) + cv(rho, 0)`` (N s/m): the ``sign(rho)/rho`` of the
        Coulomb term replaced by ``1/(|rho| + eps)``; ``b(rho) = dF/dv`` (N/V), exact because
        the force is affine in the voltage.
        """
        v = ca.SX.sym("v")
        k = self.coulomb_level(0.0) / (ca.fabs(rho) + eps) + self.viscous_coefficient(rho, 0.0)
        b = ca.jacobian(self.coulomb_level(v) * ca.sign(rho) + self.viscous_coefficient(rho, v) * rho, v)
        b = ca.substitute(b, v, 0.0)
        return k, b


@dataclass(frozen=True)
class ModifiedBingham(BinghamType):
    """The paper's eq. (1): Coulomb friction plus a viscous term that fades with velocity."""

    name: str = "modified-bingham"

    def viscous_coefficient(self, xd, v, p=None):
        q = self._p(p)
        return (q["c_0"] + q["c_0v"] * v) * ca.exp(-((xd / q["v_0"]) ** 2))


@dataclass(frozen=True)
class Bingham(BinghamType):
    """The standard Bingham model: Coulomb plus viscous, each linear in the voltage."""

    name: str = "bingham"

    def viscous_coefficient(self, xd, v, p=None):
        q = self._p(p)
        return q["c_0"] + q["c_0v"] * v + 0 * xd


@dataclass(frozen=True)
class BoucWen(DamperModel):
    """Spencer's modified Bouc-Wen model, states ``s = [z (m), y (m), u (V, Spencer scale)]``.

    The published model has 14 parameters (``c0a, c0b, k0, c1a, c1b, k1, x0, alpha_a, alpha_b,
    gamma, beta, A, n, eta``), ``F = c1 ydot + k1 (x - x0)``,
    ``ydot = (alpha z + c0 xd + k0 (x - y)) / (c0 + c1)``,
    ``zdot = -gamma |xd - ydot| z |z|^(n-1) - beta (xd - ydot) |z|^n + A (xd - ydot)``,
    ``udot = -eta (u - voltage_scale v)`` (first-order voltage dynamics, the current driver), with
    ``alpha, c0, c1`` affine in ``u``. The accumulator preload ``-k1 x0`` (:meth:`preload_force`)
    is a constant force: the structure is simulated about its static equilibrium with it, so the
    force this model gives (the plant's and a zeroed load cell's) is ``c1 ydot + k1 x``, as Dyke
    et al. (1996) report their forces. The hysteretic variable's fastest rate, about
    ``2 gamma |xd| |z|`` (1/s), makes 4 RK4 substeps per 2 ms unstable above about 0.1 m/s;
    ``min_substeps = 32`` keeps ``h * rate < 1`` up to 0.3 m/s.
    """

    name: str = "bouc-wen"
    n_states: int = 3
    min_substeps: int = 32

    def _coefficients(self, u, p=None):
        q = self._p(p)
        fs = q["force_scale"]
        alpha = fs * (q["alpha_a"] + q["alpha_b"] * u)
        c0 = fs * (q["c0a"] + q["c0b"] * u)
        c1 = fs * (q["c1a"] + q["c1b"] * u)
        return q, alpha, c0, c1, fs * q["k0"], fs * q["k1"]

    def _ydot(self, xd, x, s, p=None):
        z, y, u = s[0], s[1], s[2]
        q, alpha, c0, c1, k0, k1 = self._coefficients(u, p)
        return (alpha * z + c0 * xd + k0 * (x - y)) / (c0 + c1)

    def force_expr(self, xd, x, v, s, smooth: bool = False, delta: float = SMOOTH_DELTA, p=None):
        q, alpha, c0, c1, k0, k1 = self._coefficients(s[2], p)
        return c1 * self._ydot(xd, x, s, p) + k1 * x

    def preload_force(self) -> float:
        """The constant force of the accumulator, ``-force_scale k1 x0`` (N), left out of
        :meth:`force_expr` (it only shifts the static equilibrium)."""
        q = self.params
        return -q["force_scale"] * q["k1"] * q["x0"]

    def state_rate_expr(self, xd, x, v, s, p=None):
        z, u = s[0], s[2]
        q = self._p(p)
        ydot = self._ydot(xd, x, s, p)
        rel = xd - ydot
        az = ca.fabs(z)
        zdot = -q["gamma"] * ca.fabs(rel) * z * az ** (q["n"] - 1) - q["beta"] * rel * az ** q["n"] + q["A"] * rel
        udot = -q["eta"] * (u - q["voltage_scale"] * v)
        return ca.vertcat(zdot, ydot, udot)


MODELS = {"modified-bingham": ModifiedBingham, "bingham": Bingham, "bouc-wen": BoucWen}

#: The displacement cycle on which :func:`force_capacity` measures a damper with internal
#: states: a sinusoid of the damper's stroke at this frequency (Hz), two periods, the second
#: one measured.
CAPACITY_CYCLE_HZ = 1.0


def force_capacity(damper: DamperModel, v_max: float, stroke_m: float, v_range_m_s: float = 2.0) -> float:
    """The damper's force scale (N): the largest force it gives at ``v_max``.

    A static (Bingham-type) model: the largest ``|F(xd, v_max)|`` for velocities up to
    ``v_range_m_s``. A model with internal states (Bouc-Wen): the peak force over the second
    period of a displacement ``stroke_m sin(2 pi f t)`` at ``f =`` :data:`CAPACITY_CYCLE_HZ`, the
    voltage held at ``v_max`` (its filtered voltage starting there), by RK4 at 20 us.
    """
    if damper.n_states == 0:
        xd = np.linspace(0.0, v_range_m_s, 2001)[1:]
        return float(np.max(np.abs(damper.force(xd, np.full_like(xd, v_max)))))
    w = 2.0 * np.pi * CAPACITY_CYCLE_HZ
    h = 2.0e-5
    steps = int(round(2.0 / CAPACITY_CYCLE_HZ / h))
    s_s, t_s = ca.SX.sym("s", damper.n_states), ca.SX.sym("t")

    def rate(t, s):
        return damper.state_rate_expr(stroke_m * w * ca.cos(w * t), stroke_m * ca.sin(w * t), v_max, s)
    k1 = rate(t_s, s_s)
    k2 = rate(t_s + h / 2, s_s + h / 2 * k1)
    k3 = rate(t_s + h / 2, s_s + h / 2 * k2)
    k4 = rate(t_s + h, s_s + h * k3)
    s_next = s_s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    force = damper.force_expr(stroke_m * w * ca.cos(w * t_s), stroke_m * ca.sin(w * t_s), v_max, s_s)
    step = ca.Function("capacity_step", [ca.vertcat(t_s, s_s)], [ca.vertcat(t_s + h, s_next), force])
    s0 = damper.initial_state()
    if isinstance(damper, BoucWen):
        s0[2] = damper.params["voltage_scale"] * v_max
    _, forces = step.mapaccum(steps)(np.concatenate([[0.0], s0]))
    forces = np.asarray(forces).ravel()
    return float(np.max(np.abs(forces[steps // 2:])))


def make_damper(model: str, params: dict[str, float] | None = None) -> DamperModel:
    """A damper model by name with (some) parameters overridden."""
    if model not in MODELS:
        raise StudioInputError(f"unknown damper model {model!r}; known: {', '.join(MODELS)}")
    return MODELS[model](params=dict(params or {}))
