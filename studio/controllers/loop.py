"""One sample of the controller side of the loop: sensors -> controller -> saturation.

The one definition of what "the controller's step" means on a problem. The simulator
(:mod:`studio.simulation.simulate`) and the Python twin of generated C
(:class:`studio.codegen.ReferenceController`) evaluate :func:`sensed_step`; the C generator
emits :func:`loop_stages` (the same stages, the controller's step split into the Functions it
offers for code generation, ``codegen_pieces``) and saturates to :func:`voltage_range`.

The stages: the sensors (raw channels -> the problem's measurements), the controller's inputs
picked out of the measurements by name (for a controller that names them, ``inputs``), the
controller's step, one voltage per damper.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from studio.controllers.base import CasadiController, input_indices
from studio.errors import StudioInputError
from studio.models.sensors import SensorModel


@dataclass(frozen=True)
class Stage:
    """One Function of the sample: its inputs from named buffers, its outputs into named buffers
    (``None``: discarded); ``kernel`` a hand-written loop C for the same Function, if any."""

    function: ca.Function
    inputs: tuple
    outputs: tuple
    label: str
    kernel: dict | None = None


def voltage_range(v_max):
    """The command's range (V): the coil cannot take a negative voltage. ``v_max`` one number,
    or one per damper (then the upper end is a tuple)."""
    hi = np.asarray(v_max, dtype=float).ravel()
    return 0.0, float(hi[0]) if hi.size == 1 else tuple(float(x) for x in hi)


#: the voltage applied when a controller's command is NaN or infinite (V): the damper's passive,
#: least-force state, as generated C applies on a fault
SAFE_VOLTAGE = 0.0


def finite(v):
    """1 where ``v`` is finite, 0 where it is NaN or +-inf (CasADi expression)."""
    return ca.fabs(v) < ca.inf


def saturate(v, v_max):
    """The command clipped to :func:`voltage_range` (one range per damper); a NaN or infinite
    command gives :data:`SAFE_VOLTAGE` (CasADi expression)."""
    lo, hi = voltage_range(v_max)
    return ca.if_else(finite(v), ca.fmin(ca.fmax(v, lo), hi if isinstance(hi, float) else ca.DM(hi)), SAFE_VOLTAGE)


def applied_voltage(v_cmd, v_max):
    """``(voltage, fault)`` of a command from a Python controller: clipped to
    :func:`voltage_range`, or :data:`SAFE_VOLTAGE` with ``fault=True`` where it is not a finite
    number. One damper: a float; several: an array (one command per damper)."""
    lo, hi = voltage_range(v_max)
    if isinstance(hi, float):
        v = float(v_cmd)
        if not math.isfinite(v):
            return SAFE_VOLTAGE, True
        return min(max(v, lo), hi), False
    v = np.asarray(v_cmd, dtype=float).ravel()
    bad = ~np.isfinite(v)
    if v.size != len(hi):
        return v, bool(bad.any())
    out = np.clip(np.where(bad, SAFE_VOLTAGE, v), lo, np.asarray(hi))
    out[bad] = SAFE_VOLTAGE
    return out, bool(bad.any())


def sensor_stage(sensors: SensorModel) -> Stage:
    """State ``sensors``, input ``raw`` -> ``sensors_next``, the measurements ``meas``."""
    return Stage(sensors.step_function(), ("sensors", "raw"), ("sensors_next", "meas"), "sensors")


def input_stage(controller: CasadiController, sensors: SensorModel) -> Stage | None:
    """``meas`` -> ``inputs``: the measurements the controller reads, by name (``None`` for a
    controller that reads them all, in order); a problem lacking one is refused, naming it."""
    names = sensors.measurement_names
    sf = controller.step_function
    if controller.inputs is None:
        if sf.size1_in(1) != len(names):
            raise StudioInputError(f"controller {controller.name!r} reads {sf.size1_in(1)} measurements, the problem's "
                                   f"sensors give {len(names)} ({', '.join(names)}): name its inputs")
        return None
    idx = input_indices(controller.name, controller.inputs, names)
    if idx == list(range(len(names))):  # it reads them all, in order: nothing to pick
        return None
    meas = ca.SX.sym("meas", len(names))
    picked = ca.vertcat(*[meas[i] for i in idx]) if idx else ca.SX(0, 1)
    return Stage(ca.Function("controller_inputs", [meas], [picked], ["meas"], ["inputs"]), ("meas",), ("inputs",),
                 "inputs")


def controller_stages(controller: CasadiController, split: bool = True, source: str = "meas") -> tuple[Stage, ...]:
    """State ``controller``, input ``source`` (the measurements it reads) -> ``controller_next``,
    the command ``v``: the controller's ``step_function``, or with ``split`` its
    ``codegen_pieces`` (the same math as a chain of Functions, some with loop C kernels) where
    it has them."""
    pieces = getattr(controller, "codegen_pieces", None) if split else None
    if pieces:
        return tuple(Stage(f, tuple(source if i == "meas" else i for i in ins), tuple(outs), label, kernel)
                     for f, ins, outs, label, kernel in pieces)
    inputs = ("controller", source) + (("p",) if controller.step_function.n_in() == 3 else ())
    return (Stage(controller.step_function, inputs, ("controller_next", "v"), "controller"),)


def loop_stages(controller: CasadiController, sensors: SensorModel, split: bool = True) -> tuple[Stage, ...]:
    """The sample as stages: the sensors, the controller's inputs, the controller (saturation follows)."""
    pick = input_stage(controller, sensors)
    head = (sensor_stage(sensors),) + ((pick,) if pick is not None else ())
    return head + controller_stages(controller, split, "inputs" if pick is not None else "meas")


def _evaluate(stages, buffers: dict) -> dict:
    for stage in stages:
        f = stage.function if stage.function.is_a("SXFunction") else stage.function.expand()
        out = f(*[buffers[i] for i in stage.inputs])
        for name, value in zip(stage.outputs, out if isinstance(out, (list, tuple)) else [out]):
            if name is not None:
                buffers[name] = value
    return buffers


def bound_step(controller: CasadiController, sensors: SensorModel) -> ca.Function:
    """``(xc, meas) -> (xc_next, v)`` on the problem's whole measurement vector: the controller's
    step on the inputs it reads, picked out of ``meas`` by name."""
    sf = controller.step_function
    pick = input_stage(controller, sensors)
    if pick is None:
        return sf
    Sym = ca.SX if sf.is_a("SXFunction") else ca.MX
    xc, meas = Sym.sym("xc", sf.size1_in(0)), Sym.sym("meas", sensors.n_meas)
    x_next, v = sf(xc, pick.function(meas))
    return ca.Function(f"{sf.name()}_bound", [xc, meas], [x_next, v], ["xc", "meas"], ["xc_next", "v"])


def sensed_step(controller: CasadiController, sensors: SensorModel, v_max) -> ca.Function:
    """``(s, xc, raw) -> (s_next, xc_next, v_cmd, v, meas)``: :func:`loop_stages` (unsplit)
    evaluated in order, and the command ``v_cmd`` saturated to ``v`` (V, per damper;
    :data:`SAFE_VOLTAGE` where ``v_cmd`` is not finite).

    A parametric step function ``(xc, inputs, p) -> (xc_next, v)`` (its numbers an input, so one
    compiled loop serves a whole family of controllers, see :mod:`studio.controllers.parametric`)
    gives ``(s, xc, raw, p) -> ...``."""
    sf = controller.step_function
    buffers = {"sensors": ca.SX.sym("s", sensors.n_states), "controller": ca.SX.sym("xc", sf.size1_in(0)),
               "raw": ca.SX.sym("raw", sensors.n_raw)}
    parametric = sf.n_in() == 3
    if parametric:
        buffers["p"] = ca.SX.sym("p", sf.size1_in(2))
    b = _evaluate(loop_stages(controller, sensors, split=False), buffers)
    extra = [b["p"]] if parametric else []
    return ca.Function("sensed_step", [b["sensors"], b["controller"], b["raw"], *extra],
                       [b["sensors_next"], b["controller_next"], b["v"], saturate(b["v"], v_max), b["meas"]],
                       ["s", "xc", "raw", *(["p"] if parametric else [])], ["s_next", "xc_next", "v_cmd", "v", "meas"])
