"""The observer-based LPV H2 controller at 500 Hz (:mod:`studio.synthesis.h2`).

One step, from the measured absolute top-level acceleration ``a2``, the damper velocity ``rho``
and the damper displacement ``x_b``:

1. ``t``: where the passive secant ``theta = k(min(|rho|, rho_max))`` lies between the design's
   two vertices (0 when the passive force is inverted);
2. the tables at ``t`` (Tustin discretisation of the observer at the design's vertices and
   between them, linear in ``t``; one point when the passive force is inverted);
3. the asked force ``f = Cd xh + Dd y``, ``y = [a2, x_b]``; the total force the design means,
   ``f`` plus, if scheduled, the secant force ``theta rho``;
4. the voltage from the damper model's inverse at ``rho`` (:func:`~studio.controllers.clipped_optimal.inverse_voltage`),
   0 below the zero-velocity threshold;
5. the observer update ``xh+ = Ad xh + Bd y + Ed (f_applied - f)``: the model force at the
   applied voltage (minus the secant force, if scheduled) enters as the applied input, which
   is the anti-windup.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from studio.controllers.base import CasadiController
from studio.controllers.clipped_optimal import inverse_voltage
from studio.controllers.lpv import (TABLE_TOLERANCE, ZERO_VELOCITY_THRESHOLD, packed_tables, relative_error,
                                   required_inputs, table_shapes, unpacked)
from studio.errors import StudioInputError

#: the step's inputs, in order
ACC, RHO, DISP = 0, 1, 2


@dataclass(frozen=True)
class H2Runtime:
    """Discrete observer tables at ``t_grid`` (fractions between the design's vertices)."""

    t_grid: np.ndarray     # (G,)
    Ad: np.ndarray         # (G, n, n)
    Bd: np.ndarray         # (G, n, ny), y = [a2, x_b, extra channels]
    Cd: np.ndarray         # (G, r, n): the asked force, then (r = 2) the force-error estimate
    Dd: np.ndarray         # (G, r, ny)
    Ed: np.ndarray         # (G, n, 1) the applied-force input of the observer
    dt: float
    v_max: float
    zero_velocity_threshold: float = ZERO_VELOCITY_THRESHOLD

    @property
    def n_states(self) -> int:
        return self.Ad.shape[1]

    @property
    def table_entries(self) -> int:
        return int(self.t_grid.size + sum(getattr(self, k).size for k in ("Ad", "Bd", "Cd", "Dd", "Ed")))


def _interpolation_error(design, grid: np.ndarray) -> float:
    """The largest relative error of the tables interpolated halfway between grid points."""
    worst = 0.0
    for a, b in zip(grid[:-1], grid[1:]):
        halfway = [0.5 * (x + y) for x, y in zip(design.discrete_controller(a), design.discrete_controller(b))]
        worst = max(worst, relative_error(halfway, design.discrete_controller(0.5 * (a + b))))
    return worst


def runtime_from_design(design, v_max: float, tolerance: float = TABLE_TOLERANCE) -> H2Runtime:
    """The tables of ``design``: a uniform grid in ``t``, doubled until linear interpolation is
    within ``tolerance`` (relative, at the midpoints); one point when the passive force is inverted."""
    dt = design.dt
    if not design.plant.scheduled:
        grid = np.array([0.0])
    else:
        grid = np.linspace(0.0, 1.0, 3)
        while _interpolation_error(design, grid) > tolerance and grid.size < 257:
            grid = np.linspace(0.0, 1.0, 2 * grid.size - 1)
    corrected = design.settings.voltage_law == "switched" and design.settings.force_estimate == "corrected"
    mats = [design.discrete_controller(float(t), force_error=corrected) for t in grid]
    Ad, Bd, Cd, Dd, Ed = (np.stack([m[i] for m in mats]) for i in range(5))
    return H2Runtime(grid, Ad, Bd, Cd, Dd, Ed, dt, float(v_max))


def _tables_at(runtime: H2Runtime, t):
    tables = (runtime.Ad, runtime.Bd, runtime.Cd, runtime.Dd, runtime.Ed)
    if runtime.t_grid.size == 1:
        return [ca.DM(x[0]) for x in tables]
    packed = packed_tables(tables)
    lut = ca.interpolant("lpv_h2_tables", "linear", [runtime.t_grid.tolist()], packed.T.ravel(order="F").tolist())
    return unpacked(lut(t), table_shapes(runtime.n_states, runtime.Bd.shape[2], runtime.Cd.shape[1]))


def step_function(design, runtime: H2Runtime, name: str = "lpv_h2_step") -> ca.Function:
    """``(xh, [a2, rho, x_b, extra channels]) -> (xh_next, v)``: schedule, asked force, inverse
    (or switch), observer update."""
    from studio.models.dampers import make_damper
    from studio.synthesis.h2 import secant_function

    damper = make_damper(design.damper_model, design.damper_params)
    s = design.settings
    switched = s.voltage_law == "switched"
    n = runtime.n_states
    xc = ca.SX.sym("xc", n + (1 if switched else 0))
    xh = xc[:n]
    ny = runtime.Bd.shape[2]
    meas = ca.SX.sym("meas", 1 + ny)
    rho = meas[RHO]
    y = ca.vertcat(meas[ACC], meas[DISP:])
    lo, hi = design.plant.theta
    if design.plant.scheduled:
        theta = secant_function(damper, s.eps)(ca.fmin(ca.fabs(rho), s.rho_max))
        t = ca.fmin(ca.fmax((theta - lo) / (hi - lo), 0.0), 1.0)
        secant_force = theta * rho
    else:
        t, secant_force = 0.0, 0.0
    Ad, Bd, Cd, Dd, Ed = _tables_at(runtime, t)
    outputs = ca.mtimes(Cd, xh) + ca.mtimes(Dd, y)
    f = outputs[0]
    none = ca.SX.zeros(0, 1)
    f0 = damper.force_expr(rho, 0.0, 0.0, none)
    f1 = damper.force_expr(rho, 0.0, 1.0, none)
    asked = f + secant_force
    if switched:
        # Dyke et al.'s law on the damper force at the voltage now applied (the model's, or with
        # the observer's force-error estimate added): v_max while the asked force is beyond it
        # in the direction the damper pushes, else 0
        now = f0 + (f1 - f0) * xc[n] + (outputs[1] if runtime.Cd.shape[1] > 1 else 0.0)
        v = ca.if_else((asked - now) * now > 0, runtime.v_max, 0.0)
    else:
        v = inverse_voltage(asked, f0, f1, runtime.v_max)
    v = ca.if_else(ca.fabs(rho) < runtime.zero_velocity_threshold, 0.0, v)
    applied = f0 + (f1 - f0) * v - secant_force
    xh_next = ca.mtimes(Ad, xh) + ca.mtimes(Bd, y) + Ed * (applied - f)
    xc_next = ca.vertcat(xh_next, v) if switched else xh_next
    return ca.Function(name, [xc, meas], [xc_next, v], ["xc", "meas"], ["xc_next", "v"])


class LPVH2Controller(CasadiController):
    """The observer-based LPV H2 controller as a compiled-simulator controller; it reads the top
    level's absolute acceleration, the damper's velocity and its displacement."""

    def __init__(self, design, problem, name: str = "lpv_h2"):
        design.require_verified()
        self.design = design
        self.runtime = runtime_from_design(design, problem.damper.v_max)
        self.design_verified = True
        from studio.synthesis.h2 import measured_channels

        inputs = required_inputs(problem, name, displacement=True) + measured_channels(problem, design.settings)[2:]
        step = step_function(design, self.runtime, f"{name}_step")
        super().__init__(name, step, np.zeros(step.size1_in(0)),
                         inputs=inputs, measurements=problem.sensors.measurement_names)


_DESIGNS: dict = {}


def default_design(problem):
    """The problem's ``[design.lpv_h2]`` design (cached per problem in memory)."""
    from studio.synthesis.h2 import design_lpv_h2

    key = problem.fingerprint()
    if key not in _DESIGNS:
        _DESIGNS[key] = design_lpv_h2(problem)
    return _DESIGNS[key]


def controller_for(problem, design=None, name: str = "lpv_h2") -> LPVH2Controller:
    """The controller of ``design`` (default: the problem's); a design must be verified."""
    design = design if design is not None else default_design(problem)
    if design.dt != problem.sensors.dt:
        raise StudioInputError(f"the LPV H2 design was made for dt = {design.dt:g} s; the problem samples at "
                               f"{problem.sensors.dt:g} s")
    return LPVH2Controller(design, problem, name)


def from_spec(problem, arg: str | None) -> LPVH2Controller:
    """``lpv_h2[:FILE]``: the problem's design, or the design saved in ``FILE``."""
    from studio.synthesis.h2 import LPVH2Design

    return controller_for(problem, LPVH2Design.load(Path(arg)) if arg else None)
