"""The runtime LPV controller: scheduled on the measured damper velocity, at 500 Hz.

From a synthesised design (:class:`studio.synthesis.LPVDesign`, continuous-time controller
matrices ``A_K(rho), B_K(rho), C_K(rho), D_K(rho)`` from ``y = -(absolute 2nd-floor
acceleration)`` in m/s^2 to the voltage in V) to a discrete controller:

* **Scheduling.** ``rho`` is the measured base velocity (filtered differentiation of the laser
  base displacement, :mod:`studio.models.sensors`), clipped to the design range.
* **Discretisation.** Each grid point's controller is discretised with the bilinear (Tustin)
  transform at the sampling period, which maps stable to stable and keeps the frequency
  response within ``(omega T)^2 / 12`` below the Nyquist frequency (1.3 % at the third mode,
  9 Hz, at 500 Hz).
* **Interpolation.** The discrete matrices are tabulated on a grid dense near ``rho = 0``
  (:func:`scheduling_grid`) and interpolated linearly (one CasADi linear interpolant: a table
  look-up in the compiled simulator and in the generated C). With ``X`` constant and ``N = I`` the
  controller's state coordinates do not depend on ``rho``, so interpolating the matrices is
  meaningful; :func:`interpolation_error` measures the error on a 10x denser grid.
* **Anti-windup.** Observer-based back-calculation (Astrom and Rundqwist 1989): the state update
  is ``x+ = Ad x + Bd y + L (v_applied - u)`` with ``u`` the unsaturated command and ``v_applied``
  the command after the ``[0, v_max]`` saturation and the zero-velocity rule. ``L`` is the
  steady Kalman-type gain of the pair ``(Ad, Cd)`` (discrete Riccati equation with identity
  weights scaled by ``aw_weight``), so that ``Ad - L Cd`` is stable at every grid point: while the
  damper cannot deliver the command, the controller state tracks what was applied instead of
  winding up.
* **Zero-velocity rule.** The paper sets the control effort to zero when the velocity is about
  zero: ``v = 0`` while ``|rho| < zero_velocity_threshold`` (default 2 mm/s, about twice the
  RMS velocity-estimate noise at the problem's laser noise level).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np
import scipy.linalg

from studio.controllers.base import CasadiController
from studio.errors import StudioInputError
from studio.models.sensors import MEASUREMENT_NAMES, N_MEAS

ZERO_VELOCITY_THRESHOLD = 2.0e-3  # m/s
#: Runtime table: 41 points a side, dense near rho = 0 (spacing 0.19 mm/s there, 15 mm/s at the ends)
RUNTIME_GRID_POINTS = 41
ACC2 = MEASUREMENT_NAMES.index("floor2_acc_m_s2")
RHO = MEASUREMENT_NAMES.index("base_vel_m_s")
BASE_DISP = MEASUREMENT_NAMES.index("base_disp_m")


def tustin(A, B, C, D, dt):
    """Bilinear discretisation of ``(A, B, C, D)`` with period ``dt`` (s)."""
    n = A.shape[0]
    I = np.eye(n)
    Minv = np.linalg.inv(I - dt / 2 * A)
    Ad = Minv @ (I + dt / 2 * A)
    Bd = Minv @ B * dt
    Cd = C @ Minv
    Dd = D + C @ Minv @ B * dt / 2
    return Ad, Bd, Cd, Dd


def antiwindup_gain(Ad, Cd, weight: float = 1.0) -> np.ndarray:
    """``L`` with ``Ad - L Cd`` stable: steady Kalman gain of ``(Ad, Cd)`` with ``Q = I``, ``R = weight``."""
    n = Ad.shape[0]
    P = scipy.linalg.solve_discrete_are(Ad.T, Cd.T, np.eye(n), weight * np.eye(Cd.shape[0]))
    return Ad @ P @ Cd.T @ np.linalg.inv(Cd @ P @ Cd.T + weight * np.eye(Cd.shape[0]))


@dataclass(frozen=True)
class LPVRuntime:
    """Discrete controller tables on a uniform rho grid (what the 500 Hz loop needs)."""

    rho_grid: np.ndarray   # (G,) m/s, increasing
    Ad: np.ndarray         # (G, n, n)
    Bd: np.ndarray         # (G, n, 1)
    Cd: np.ndarray         # (G, 1, n)
    Dd: np.ndarray         # (G, 1, 1)
    L: np.ndarray          # (G, n, 1) anti-windup gains (zeros: no anti-windup)
    dt: float
    v_max: float
    zero_velocity_threshold: float = ZERO_VELOCITY_THRESHOLD
    #: (drift_gain, velocity_gain): the controller's input is ``y = -(a2 + kd x_b + kv v_b)``
    measurement: tuple = (0.0, 0.0)

    @property
    def n_states(self) -> int:
        return self.Ad.shape[1]

    def to_dict(self) -> dict:
        return {k: (getattr(self, k).tolist() if isinstance(getattr(self, k), np.ndarray) else getattr(self, k))
                for k in ("rho_grid", "Ad", "Bd", "Cd", "Dd", "L", "dt", "v_max", "zero_velocity_threshold")} \
            | {"measurement": list(self.measurement)}

    @classmethod
    def from_dict(cls, d: dict) -> "LPVRuntime":
        arr = {k: np.asarray(d[k], dtype=float) for k in ("rho_grid", "Ad", "Bd", "Cd", "Dd", "L")}
        return cls(**arr, dt=float(d["dt"]), v_max=float(d["v_max"]),
                   zero_velocity_threshold=float(d["zero_velocity_threshold"]),
                   measurement=tuple(float(x) for x in d.get("measurement", (0.0, 0.0))))


def runtime_from_design(design, dt: float, v_max: float, grid_points: int | None = None, antiwindup: bool = True,
                        aw_weight: float = 1.0, zero_velocity_threshold: float = ZERO_VELOCITY_THRESHOLD) -> LPVRuntime:
    """Discretise a synthesised design on :func:`scheduling_grid` over its scheduling range."""
    rho_max = float(np.max(np.abs(design.grid)))
    rho = scheduling_grid(rho_max, grid_points or RUNTIME_GRID_POINTS)
    mats = [tustin(*(np.atleast_2d(np.asarray(m, float)) for m in design.controller_matrices(r)), dt) for r in rho]
    Ad, Bd, Cd, Dd = (np.stack([m[i] for m in mats]) for i in range(4))
    if antiwindup:
        L = np.stack([antiwindup_gain(Ad[i], Cd[i], aw_weight) for i in range(rho.size)])
    else:
        L = np.zeros_like(Bd)
    return LPVRuntime(rho, Ad, Bd, Cd, Dd, L, dt, v_max, zero_velocity_threshold,
                      tuple(getattr(design, "measurement", (0.0, 0.0))))


#: Half-width (m/s) of the grid interval that straddles rho = 0: the input matrix has the Coulomb
#: term ``f_b sign(rho)``, so the controller jumps there and the table holds both one-sided limits.
ZERO_SPLIT = 1.0e-9


def scheduling_grid(rho_max: float, points: int, power: float = 2.0) -> np.ndarray:
    """A grid over ``[-rho_max, rho_max]`` dense near zero, ``points`` per side:
    ``rho_max s^power`` for ``s`` uniform in ``(0, 1]``, mirrored, plus ``+-ZERO_SPLIT``. The
    controller changes fastest near ``rho = 0`` (the Coulomb secant ``f_a / (|rho| + eps)``) and
    jumps at zero (``f_b sign(rho)``), whose one-sided limits the points ``+-ZERO_SPLIT`` hold."""
    s = np.linspace(0.0, 1.0, points)[1:]
    pos = np.concatenate([[ZERO_SPLIT], rho_max * s ** power])
    return np.concatenate([-pos[::-1], pos])


def _packed(runtime: LPVRuntime) -> np.ndarray:
    """Per grid point one vector ``[vec Ad, vec Bd, vec Cd, vec Dd, vec L]`` (column-major)."""
    return np.stack([np.concatenate([t[i].ravel(order="F") for t in (runtime.Ad, runtime.Bd, runtime.Cd,
                                                                        runtime.Dd, runtime.L)])
                     for i in range(len(runtime.rho_grid))])


def interpolated(runtime: LPVRuntime, rho):
    """``(Ad, Bd, Cd, Dd, L)`` at ``rho`` (symbolic or numeric), linear between grid points.

    One CasADi linear interpolant over the packed tables: a table look-up (O(1) in the grid
    size) both in the compiled simulator and in the generated C.
    """
    n = runtime.n_states
    table = _packed(runtime)
    lut = ca.interpolant("lpv_tables", "linear", [runtime.rho_grid.tolist()], table.T.ravel(order="F").tolist())
    r = ca.fmin(ca.fmax(rho, float(runtime.rho_grid[0])), float(runtime.rho_grid[-1]))
    flat = lut(r)
    sizes = [(n, n), (n, 1), (1, n), (1, 1), (n, 1)]
    out, k = [], 0
    for rows, cols in sizes:
        out.append(ca.reshape(flat[k:k + rows * cols], rows, cols))
        k += rows * cols
    return out


def step_function(runtime: LPVRuntime, name: str = "lpv_step") -> ca.Function:
    """``(xc, meas) -> (xc_next, v)``: schedule, output, saturation, zero-velocity rule, anti-windup."""
    n = runtime.n_states
    xc = ca.SX.sym("xc", n)
    meas = ca.SX.sym("meas", N_MEAS)
    rho = meas[RHO]
    kd, kv = runtime.measurement
    # the design's measured output: minus the absolute 2nd-floor acceleration (plus, if the design
    # reads them, the base drift and velocity)
    y = -meas[ACC2] - kd * meas[BASE_DISP] - kv * meas[RHO]
    Ad, Bd, Cd, Dd, L = interpolated(runtime, rho)
    u = ca.mtimes(Cd, xc) + Dd * y
    v = ca.if_else(ca.fabs(rho) < runtime.zero_velocity_threshold, 0.0, ca.fmin(ca.fmax(u, 0.0), runtime.v_max))
    x_next = ca.mtimes(Ad, xc) + Bd * y + L * (v - u)
    return ca.Function(name, [xc, meas], [x_next, v], ["xc", "meas"], ["xc_next", "v"])


class LPVController(CasadiController):
    """The gain-scheduled LPV controller as a compiled-simulator controller."""

    def __init__(self, runtime: LPVRuntime, name: str = "lpv"):
        self.runtime = runtime
        super().__init__(name, step_function(runtime, f"{name}_step"), np.zeros(runtime.n_states))



def interpolation_error(design, runtime: LPVRuntime, factor: int = 10) -> dict:
    """Largest relative error of the interpolated discrete matrices against the exact
    discretisation, on a grid ``factor`` times denser than the runtime's."""
    g = runtime.rho_grid
    # every interval but the one straddling the jump at rho = 0 (it holds both one-sided limits)
    rho = np.concatenate([np.linspace(a, b, factor, endpoint=False) for a, b in zip(g[:-1], g[1:])
                          if not (a < 0 < b)] + [g[-1:]])
    worst, where = 0.0, float(rho[0])
    for r in rho:
        exact = tustin(*(np.atleast_2d(np.asarray(m, float)) for m in design.controller_matrices(r)), runtime.dt)
        approx = [np.asarray(m) for m in interpolated(runtime, float(r))[:4]]
        num = max(np.linalg.norm(a - e, 2) for a, e in zip(approx, exact))
        den = max(np.linalg.norm(e, 2) for e in exact)
        if num / den > worst:
            worst, where = num / den, float(r)
    return {"max_relative_error": worst, "at_rho": where, "check_points": int(rho.size)}


# -- design cache and registry ------------------------------------------------------------------
_DESIGNS: dict[str, object] = {}


def load_design(path: str | Path):
    from studio.synthesis import LPVDesign

    return LPVDesign.load(Path(path))  # a missing or malformed file raises StudioInputError


def default_design(problem):
    """The problem's LPV design with the documented default procedure (cached per problem)."""
    from studio.synthesis import design_lpv

    key = problem.fingerprint()
    if key not in _DESIGNS:
        _DESIGNS[key] = design_lpv(problem)
    return _DESIGNS[key]


def controller_for(problem, design=None, antiwindup: bool = True, name: str = "lpv") -> LPVController:
    design = design if design is not None else default_design(problem)
    if not getattr(design.verification, "verified", False):
        raise StudioInputError("the LPV design is not verified: refusing to run it")
    rt = runtime_from_design(design, problem.sensors.dt, problem.damper.v_max, antiwindup=antiwindup)
    return LPVController(rt, name)


def from_spec(problem, arg: str | None) -> LPVController:
    """``lpv[:FILE]``: the problem's default design, or the design saved in ``FILE``."""
    return controller_for(problem, load_design(arg) if arg else None)


def from_spec_no_aw(problem, arg: str | None) -> LPVController:
    """``lpv_no_aw[:FILE]``: the same without anti-windup."""
    return controller_for(problem, load_design(arg) if arg else None, antiwindup=False, name="lpv_no_aw")
