"""One sample of the controller side of the loop: sensors -> controller -> saturation.

The one definition of what "the controller's step" means on a problem. The simulator
(:mod:`studio.simulation.simulate`) and the Python twin of generated C
(:class:`studio.codegen.ReferenceController`) evaluate :func:`sensed_step`; the C generator
emits :func:`loop_stages` (the same stages, the controller's step split into the Functions it
offers for code generation, ``codegen_pieces``) and saturates to :func:`voltage_range`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca

from studio.controllers.base import CasadiController
from studio.models.sensors import N_RAW, SensorModel


@dataclass(frozen=True)
class Stage:
    """One Function of the sample: its inputs from named buffers, its outputs into named buffers
    (``None``: discarded); ``kernel`` a hand-written loop C for the same Function, if any."""

    function: ca.Function
    inputs: tuple
    outputs: tuple
    label: str
    kernel: dict | None = None


def voltage_range(v_max: float) -> tuple[float, float]:
    """The command's range (V): the coil cannot take a negative voltage."""
    return 0.0, float(v_max)


#: the voltage applied when a controller's command is NaN or infinite (V): the damper's passive,
#: least-force state, as generated C applies on a fault
SAFE_VOLTAGE = 0.0


def finite(v):
    """1 where ``v`` is finite, 0 where it is NaN or +-inf (CasADi expression)."""
    return ca.fabs(v) < ca.inf


def saturate(v, v_max: float):
    """The command clipped to :func:`voltage_range`; a NaN or infinite command gives
    :data:`SAFE_VOLTAGE` (CasADi expression)."""
    lo, hi = voltage_range(v_max)
    return ca.if_else(finite(v), ca.fmin(ca.fmax(v, lo), hi), SAFE_VOLTAGE)


def applied_voltage(v_cmd: float, v_max: float) -> tuple[float, bool]:
    """``(voltage, fault)`` of a command from a Python controller: clipped to
    :func:`voltage_range`, or :data:`SAFE_VOLTAGE` with ``fault=True`` if it is not a finite number."""
    v = float(v_cmd)
    if not math.isfinite(v):
        return SAFE_VOLTAGE, True
    lo, hi = voltage_range(v_max)
    return min(max(v, lo), hi), False


def sensor_stage(sensors: SensorModel) -> Stage:
    """State ``sensors``, input ``raw`` -> ``sensors_next``, the measurements ``meas``."""
    return Stage(sensors.step_function(), ("sensors", "raw"), ("sensors_next", "meas"), "sensors")


def controller_stages(controller: CasadiController, split: bool = True) -> tuple[Stage, ...]:
    """State ``controller``, input ``meas`` -> ``controller_next``, the command ``v``: the
    controller's ``step_function``, or with ``split`` its ``codegen_pieces`` (the same math as
    a chain of Functions, some with loop C kernels) where it has them."""
    pieces = getattr(controller, "codegen_pieces", None) if split else None
    if pieces:
        return tuple(Stage(f, tuple(ins), tuple(outs), label, kernel) for f, ins, outs, label, kernel in pieces)
    inputs = ("controller", "meas") + (("p",) if controller.step_function.n_in() == 3 else ())
    return (Stage(controller.step_function, inputs, ("controller_next", "v"), "controller"),)


def loop_stages(controller: CasadiController, sensors: SensorModel, split: bool = True) -> tuple[Stage, ...]:
    """The sample as stages: the sensors, then the controller (saturation follows)."""
    return (sensor_stage(sensors),) + controller_stages(controller, split)


def sensed_step(controller: CasadiController, sensors: SensorModel, v_max: float) -> ca.Function:
    """``(s, xc, raw[4]) -> (s_next, xc_next, v_cmd, v, meas)``: :func:`loop_stages` (unsplit)
    evaluated in order, and the command ``v_cmd`` saturated to ``v`` (V; :data:`SAFE_VOLTAGE` if
    ``v_cmd`` is not finite).

    A parametric step function ``(xc, meas, p) -> (xc_next, v)`` (its numbers an input, so one
    compiled loop serves a whole family of controllers, see :mod:`studio.controllers.parametric`)
    gives ``(s, xc, raw, p) -> ...``."""
    sf = controller.step_function
    buffers = {"sensors": ca.SX.sym("s", sensors.n_states), "controller": ca.SX.sym("xc", sf.size1_in(0)),
               "raw": ca.SX.sym("raw", N_RAW)}
    parametric = sf.n_in() == 3
    if parametric:
        buffers["p"] = ca.SX.sym("p", sf.size1_in(2))
    for stage in loop_stages(controller, sensors, split=False):
        f = stage.function if stage.function.is_a("SXFunction") else stage.function.expand()
        for name, value in zip(stage.outputs, f(*[buffers[i] for i in stage.inputs])):
            if name is not None:
                buffers[name] = value
    b = buffers
    extra = [b["p"]] if parametric else []
    return ca.Function("sensed_step", [b["sensors"], b["controller"], b["raw"], *extra],
                       [b["sensors_next"], b["controller_next"], b["v"], saturate(b["v"], v_max), b["meas"]],
                       ["s", "xc", "raw", *(["p"] if parametric else [])], ["s_next", "xc_next", "v_cmd", "v", "meas"])
