"""Parametric twins of controllers: the controller's numbers as an input of its step function.

A :class:`~studio.controllers.base.CasadiController` bakes its numbers (an LPV design's tables,
a passive voltage) into its step function, so every new design is a new closed loop to generate
and compile. Its parametric twin has the step function ``(xc, meas, p) -> (xc_next, v)`` of its
*family* (all LPV controllers with the same state and table size, all passive voltages) and
carries the numbers ``p`` beside it: the compiled simulator then compiles one closed loop per
family and takes ``p`` as data (:mod:`studio.simulation.batch`, tuning, studies). The twin means
the same sample as the original, to rounding (``tests/test_batch.py`` checks it).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from studio.controllers.base import CasadiController, voltages
from studio.controllers.clipped_optimal import STEP_MATRICES, ClippedOptimal, step_expressions
from studio.controllers.lpv import (DISP, N_INPUTS, RHO, LPVController, _mirror_pattern, _packed,
                                   measured_output, table_shapes, unpacked)
from studio.controllers.passive import Passive


class ParametricController(CasadiController):
    """A controller whose step function ``(xc, meas, p) -> (xc_next, v)`` takes its numbers
    ``parameters`` as an input; ``family`` names the step function shared by its family."""

    def __init__(self, name: str, step_function: ca.Function, x0, parameters, kind: str | None = None,
                 family: tuple = (), damper: bool = True, inputs=None, measurements=None):
        self.parameters = np.asarray(parameters, dtype=float).reshape(-1)
        if step_function.n_in() != 3 or step_function.size1_in(2) != self.parameters.size:
            raise ValueError(f"controller {name}: a parametric step function takes (xc, meas, p[{self.parameters.size}])")
        self.family = family
        self.damper = damper
        super().__init__(name, step_function, x0, kind=kind, inputs=inputs, measurements=measurements)

    def step(self, measurements) -> float | np.ndarray:
        x_next, v = self.step_function(self._x, self.select(np.asarray(measurements, dtype=float).ravel()),
                                       self.parameters)
        self._x = np.asarray(x_next).reshape(-1)
        return voltages(v)


_FAMILIES: dict[tuple, ca.Function] = {}


#: the LPV tables of a family are padded to a multiple of this many grid points (the
#: error-bounded grid's size varies from design to design; one compiled loop per bucket)
GRID_BUCKET = 16


def lpv_family_step(n_states: int, n_grid: int, n_inputs: int = N_INPUTS) -> ca.Function:
    """The step function of every LPV runtime with ``n_states`` states, at most ``n_grid``
    table points and ``n_inputs`` inputs (the same sample as
    :func:`studio.controllers.lpv.step_function`, mirrored or not), ``p = [grid (n_grid), packed
    tables (n_grid x m, row-major), signs (m), mirrored, r_lo, r_hi, v_max, zero-velocity
    threshold, drift gain, velocity gain]``: ``signs`` are the factors (+-1) of the mirror
    pattern, ``r_lo``/``r_hi`` the ends of the real grid (the table is padded beyond ``r_hi``)."""
    key = ("lpv", n_states, n_grid, n_inputs)
    if key not in _FAMILIES:
        n = n_states
        m = n * n + 3 * n + 1
        xc = ca.SX.sym("xc", n)
        meas = ca.SX.sym("meas", n_inputs)
        p = ca.SX.sym("p", n_grid + n_grid * m + m + 7)
        grid, table = p[:n_grid], p[n_grid:n_grid + n_grid * m]
        signs = p[n_grid + n_grid * m:n_grid + n_grid * m + m]
        mirrored, r_lo, r_hi, v_max, threshold, kd, kv = (p[n_grid + n_grid * m + m + i] for i in range(7))
        lut = ca.interpolant("lpv_tables_p", "linear", [n_grid], m, {"lookup_mode": ["binary"]})
        rho = meas[RHO]
        # mirrored tables hold |rho| only; the entries of a negative sign flip with rho < 0
        r = ca.if_else(mirrored > 0, ca.fabs(rho), rho)
        flat = lut(ca.fmin(ca.fmax(r, r_lo), r_hi), grid, table)
        flip = (rho < 0) * (mirrored > 0)
        # the factor 1 + flip (s - 1) is 1 or s exactly, and x * (-1) is -x: the original's
        # numbers in four operations an entry
        flat = ca.vertcat(*[flat[i] * (1 + flip * (signs[i] - 1)) for i in range(m)])
        Ad, Bd, Cd, Dd, L = unpacked(flat, table_shapes(n))
        y = measured_output(meas, kd if n_inputs > DISP else 0.0, kv)
        u = ca.mtimes(Cd, xc) + Dd * y
        v = ca.if_else(ca.fabs(rho) < threshold, 0.0, ca.fmin(ca.fmax(u, 0.0), v_max))
        x_next = ca.mtimes(Ad, xc) + Bd * y + L * (v - u)
        _FAMILIES[key] = ca.Function(f"lpv_p{n}_{n_grid}_{n_inputs}_step", [xc, meas, p], [x_next, v],
                                     ["xc", "meas", "p"], ["xc_next", "v"])
    return _FAMILIES[key]


def passive_family_step(n_dampers: int = 1) -> ca.Function:
    """``(xc[0], [], p[n_dampers]) -> (xc, p)``: the constant voltages ``p`` (V); it reads no
    measurement."""
    key = ("passive", n_dampers)
    if key not in _FAMILIES:
        xc = ca.SX.sym("xc", 0)
        meas = ca.SX.sym("meas", 0)
        p = ca.SX.sym("p", n_dampers)
        _FAMILIES[key] = ca.Function(f"passive_p{n_dampers}_step", [xc, meas, p], [xc, p], ["xc", "meas", "p"],
                                     ["xc_next", "v"])
    return _FAMILIES[key]


def lpv_parameters(runtime, n_grid: int | None = None) -> np.ndarray:
    """The ``p`` of :func:`lpv_family_step` for an :class:`~studio.controllers.lpv.LPVRuntime`,
    its table padded to ``n_grid`` points (default: the next multiple of :data:`GRID_BUCKET`)."""
    g = np.asarray(runtime.rho_grid, dtype=float)
    table = _packed(runtime)
    n_grid = n_grid or padded_size(g.size)
    pad = n_grid - g.size
    grid = np.concatenate([g, g[-1] + np.arange(1, pad + 1)])   # beyond the clip at r_hi: never read
    table = np.vstack([table, np.repeat(table[-1:], pad, axis=0)])
    mirrored = runtime.mirror is not None
    signs = _mirror_pattern(runtime) if mirrored else np.ones(table.shape[1])
    return np.concatenate([grid, table.ravel(), signs, [1.0 if mirrored else 0.0, g[0], g[-1], runtime.v_max,
                                                         runtime.zero_velocity_threshold, *runtime.measurement]])


def padded_size(n: int) -> int:
    return int(GRID_BUCKET * np.ceil(max(n, 2) / GRID_BUCKET))


def parametric(controller):
    """The parametric twin of an LPV, passive or clipped-optimal controller (same name, kind,
    inputs and damper); any other controller is returned as it is."""
    if isinstance(controller, ParametricController):
        return controller
    if isinstance(controller, LPVController):
        rt = controller.runtime
        g = padded_size(rt.rho_grid.size)
        return ParametricController(controller.name, lpv_family_step(rt.n_states, g, rt.n_inputs),
                                    np.zeros(rt.n_states), lpv_parameters(rt, g), kind=controller.kind,
                                    family=("lpv", rt.n_states, g, rt.n_inputs), inputs=controller.inputs,
                                    measurements=controller.measurements)
    if isinstance(controller, Passive):
        v = np.asarray(controller.voltages_v, dtype=float)
        return ParametricController(controller.name, passive_family_step(v.size), [], v, kind=controller.kind,
                                    family=("passive", v.size), damper=controller.damper, inputs=controller.inputs,
                                    measurements=controller.measurements)
    if isinstance(controller, ClippedOptimal):
        f, key = clipped_optimal_family_step(controller.design)
        return ParametricController(controller.name, f, controller.x0, clipped_optimal_parameters(controller.design),
                                    kind=controller.kind, family=key, inputs=controller.inputs,
                                    measurements=controller.measurements)
    return controller


def clipped_optimal_family_step(design):
    """The step function of every clipped-optimal design with the same sizes, inputs, damper
    models, velocity source, force estimate and voltage law as ``design``, and its family key;
    ``p`` holds the matrices :data:`~studio.controllers.clipped_optimal.STEP_MATRICES`
    (column-major) and the dampers' ``v_max`` (the same sample as
    :func:`studio.controllers.clipped_optimal.step_expressions`)."""
    key = ("clipped_optimal", design.n_estimator, design.n_structure, design.inputs, design.estimator_inputs,
           design.velocity_inputs, design.force_inputs, design.displacement_inputs, design.velocity_source,
           design.force_estimate, design.voltage_law, design.damper_models, repr(design.damper_params),
           design.damper_between, tuple(np.asarray(design.damper_selector, dtype=float).ravel()), float(design.dt))
    if key not in _FAMILIES:
        shapes = [(name, np.shape(np.atleast_2d(getattr(design, name)))) for name in STEP_MATRICES]
        p = ca.SX.sym("p", sum(r * c for _, (r, c) in shapes) + design.n_dampers)
        numbers, k = {}, 0
        for name, (r, c) in shapes:
            numbers[name] = ca.reshape(p[k:k + r * c], r, c)
            k += r * c
        numbers["v_max"] = [p[k + j] for j in range(design.n_dampers)]
        ex = step_expressions(design, numbers)
        _FAMILIES[key] = ca.Function(f"clipped_optimal_p{len(_FAMILIES)}_step", [ex["xc"], ex["meas"], p],
                                     [ex["xc_next"], ex["v"]], ["xc", "meas", "p"], ["xc_next", "v"])
    return _FAMILIES[key], key


def clipped_optimal_parameters(design) -> np.ndarray:
    """The ``p`` of :func:`clipped_optimal_family_step` for a design."""
    parts = [np.atleast_2d(np.asarray(getattr(design, n), dtype=float)).reshape(-1, order="F") for n in STEP_MATRICES]
    return np.concatenate(parts + [np.asarray(design.v_max, dtype=float)])
