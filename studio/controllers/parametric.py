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

from studio.controllers.base import CasadiController
from studio.controllers.clipped_optimal import ClippedOptimal
from studio.controllers.lpv import ACC2, BASE_DISP, RHO, LPVController, _mirror_pattern, _packed
from studio.controllers.passive import Passive
from studio.models.sensors import N_MEAS


class ParametricController(CasadiController):
    """A controller whose step function ``(xc, meas, p) -> (xc_next, v)`` takes its numbers
    ``parameters`` as an input; ``family`` names the step function shared by its family."""

    def __init__(self, name: str, step_function: ca.Function, x0, parameters, kind: str | None = None,
                 family: tuple = (), damper: bool = True):
        self.parameters = np.asarray(parameters, dtype=float).reshape(-1)
        if step_function.n_in() != 3 or step_function.size1_in(2) != self.parameters.size:
            raise ValueError(f"controller {name}: a parametric step function takes (xc, meas, p[{self.parameters.size}])")
        self.family = family
        self.damper = damper
        super().__init__(name, step_function, x0, kind=kind)

    def step(self, measurements) -> float:
        x_next, v = self.step_function(self._x, np.asarray(measurements, dtype=float), self.parameters)
        self._x = np.asarray(x_next).reshape(-1)
        return float(v)


_FAMILIES: dict[tuple, ca.Function] = {}


#: the LPV tables of a family are padded to a multiple of this many grid points (the
#: error-bounded grid's size varies from design to design; one compiled loop per bucket)
GRID_BUCKET = 16


def lpv_family_step(n_states: int, n_grid: int) -> ca.Function:
    """The step function of every LPV runtime with ``n_states`` states and at most ``n_grid``
    table points (the same sample as :func:`studio.controllers.lpv.step_function`, mirrored or
    not), ``p = [grid (n_grid), packed tables (n_grid x m, row-major), signs (m), mirrored,
    r_lo, r_hi, v_max, zero-velocity threshold, drift gain, velocity gain]``: ``signs`` are the
    factors (+-1) of the mirror pattern, ``r_lo``/``r_hi`` the ends of the real grid (the table
    is padded beyond ``r_hi``)."""
    key = ("lpv", n_states, n_grid)
    if key not in _FAMILIES:
        n = n_states
        m = n * n + 3 * n + 1
        xc = ca.SX.sym("xc", n)
        meas = ca.SX.sym("meas", N_MEAS)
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
        flat = ca.vertcat(*[ca.if_else(flip * (signs[i] < 0), -flat[i], flat[i]) for i in range(m)])
        parts, k = [], 0
        for rows, cols in ((n, n), (n, 1), (1, n), (1, 1), (n, 1)):
            parts.append(ca.reshape(flat[k:k + rows * cols], rows, cols))
            k += rows * cols
        Ad, Bd, Cd, Dd, L = parts
        y = -meas[ACC2] - kd * meas[BASE_DISP] - kv * meas[RHO]
        u = ca.mtimes(Cd, xc) + Dd * y
        v = ca.if_else(ca.fabs(rho) < threshold, 0.0, ca.fmin(ca.fmax(u, 0.0), v_max))
        x_next = ca.mtimes(Ad, xc) + Bd * y + L * (v - u)
        _FAMILIES[key] = ca.Function(f"lpv_p{n}_{n_grid}_step", [xc, meas, p], [x_next, v], ["xc", "meas", "p"],
                                     ["xc_next", "v"])
    return _FAMILIES[key]


def passive_family_step() -> ca.Function:
    """``(xc[0], meas, p[1]) -> (xc, p)``: the constant voltage ``p`` (V)."""
    key = ("passive",)
    if key not in _FAMILIES:
        xc = ca.SX.sym("xc", 0)
        meas = ca.SX.sym("meas", N_MEAS)
        p = ca.SX.sym("p", 1)
        _FAMILIES[key] = ca.Function("passive_p_step", [xc, meas, p], [xc, p], ["xc", "meas", "p"], ["xc_next", "v"])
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
    """The parametric twin of an LPV, passive or clipped-optimal controller (same name, kind and damper); any
    other controller is returned as it is."""
    if isinstance(controller, ParametricController):
        return controller
    if isinstance(controller, LPVController):
        rt = controller.runtime
        g = padded_size(rt.rho_grid.size)
        return ParametricController(controller.name, lpv_family_step(rt.n_states, g), np.zeros(rt.n_states),
                                    lpv_parameters(rt, g), kind=controller.kind, family=("lpv", rt.n_states, g))
    if isinstance(controller, Passive):
        return ParametricController(controller.name, passive_family_step(), [], [controller.voltage_v],
                                    kind=controller.kind, family=("passive",), damper=controller.damper)
    if isinstance(controller, ClippedOptimal):
        f, key = clipped_optimal_family_step(controller.design)
        return ParametricController(controller.name, f, controller.x0, clipped_optimal_parameters(controller.design),
                                    kind=controller.kind, family=key)
    return controller


def clipped_optimal_family_step(design) -> ca.Function:
    """The step function of every clipped-optimal design with the same sizes, damper model,
    velocity source and force estimate as ``design``; ``p = [vec H, vec M, vec K, vec A,
    B_interval, B_measured, D_measured, v_max]`` (column-major, the same sample as
    :func:`studio.controllers.clipped_optimal.step_expressions`)."""
    from studio.models.sensors import N_RAW

    damper = design.damper()
    nz, ns = design.n_estimator, design.n_structure
    key = ("clipped_optimal", nz, ns, design.velocity_source, design.force_estimate, type(damper).__name__,
           tuple(sorted(damper.params.items())))
    if key not in _FAMILIES:
        i_vel, i_df = ns // 2, design.force_error_index
        sizes = [("H", N_RAW, nz), ("M", nz, N_RAW), ("K", 1, ns), ("A", nz, nz), ("B_interval", nz, 1),
                 ("B_measured", nz, 1), ("D_measured", N_RAW, 1)]
        p = ca.SX.sym("p", sum(r * c for _, r, c in sizes) + 1)
        mats, k = {}, 0
        for name, r, c in sizes:
            mats[name] = ca.reshape(p[k:k + r * c], r, c)
            k += r * c
        v_max = p[k]
        xc = ca.SX.sym("xc", nz + 1)
        meas = ca.SX.sym("meas", N_MEAS)
        z_pred, v_prev = xc[:nz], xc[nz]

        def force(xd, v):
            return damper.force_expr(xd, 0.0, v, ca.SX(0, 1), smooth=False)

        measured = design.velocity_source == "measured"
        f_model = force(meas[N_MEAS - 1] if measured else z_pred[i_vel], v_prev)
        e = meas[:N_RAW] - ca.mtimes(mats["H"], z_pred) - mats["D_measured"] * f_model
        z_filt = z_pred + ca.mtimes(mats["M"], e)
        f = f_model + z_filt[i_df] if design.force_estimate == "corrected" else f_model
        f_c = -ca.mtimes(mats["K"], z_filt[:ns])
        v = ca.if_else((f_c - f) * f > 0, v_max, 0.0)
        f_int = force(meas[N_MEAS - 1] if measured else z_filt[i_vel], v)
        z_next = ca.mtimes(mats["A"], z_filt) + mats["B_interval"] * f_int + mats["B_measured"] * f_model
        _FAMILIES[key] = ca.Function(f"clipped_optimal_p{len(_FAMILIES)}_step", [xc, meas, p],
                                     [ca.vertcat(z_next, v), v], ["xc", "meas", "p"], ["xc_next", "v"])
    return _FAMILIES[key], key


def clipped_optimal_parameters(design) -> np.ndarray:
    """The ``p`` of :func:`clipped_optimal_family_step` for a design."""
    parts = [np.asarray(getattr(design, n), dtype=float).reshape(-1, order="F")
             for n in ("H", "M", "K", "A", "B_interval", "B_measured", "D_measured")]
    return np.concatenate(parts + [[float(design.v_max)]])
