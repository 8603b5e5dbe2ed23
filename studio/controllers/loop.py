"""One sample of the controller side of the loop: sensors -> controller -> saturation.

The simulator (:mod:`studio.simulation.simulate`), the Python twin of generated C
(:class:`studio.codegen.ReferenceController`) and the C generator compose a
:class:`~studio.controllers.base.CasadiController` with the problem's sensors through
:func:`sensed_step`, so the three mean the same thing by "the controller's step".
"""

from __future__ import annotations

import math

import casadi as ca

from studio.controllers.base import CasadiController
from studio.models.sensors import N_RAW, SensorModel


#: the voltage applied when a controller's command is NaN or infinite (V): the damper's passive,
#: least-force state, as generated C applies on a fault
SAFE_VOLTAGE = 0.0


def finite(v):
    """1 where ``v`` is finite, 0 where it is NaN or +-inf (CasADi expression)."""
    return ca.fabs(v) < ca.inf


def saturate(v, v_max: float):
    """The command clipped to ``[0, v_max]`` V; a NaN or infinite command gives
    :data:`SAFE_VOLTAGE` (CasADi expression)."""
    return ca.if_else(finite(v), ca.fmin(ca.fmax(v, 0.0), v_max), SAFE_VOLTAGE)


def applied_voltage(v_cmd: float, v_max: float) -> tuple[float, bool]:
    """``(voltage, fault)`` of a command from a Python controller: clipped to ``[0, v_max]`` V,
    or :data:`SAFE_VOLTAGE` with ``fault=True`` if it is not a finite number."""
    v = float(v_cmd)
    if not math.isfinite(v):
        return SAFE_VOLTAGE, True
    return min(max(v, 0.0), v_max), False


def sensed_step(controller: CasadiController, sensors: SensorModel, v_max: float) -> ca.Function:
    """``(s, xc, raw[4]) -> (s_next, xc_next, v_cmd, v, meas)``: the sensor filters and velocity
    estimator on the raw channels, the controller's step on the five measurements, and its
    command ``v_cmd`` saturated to ``v`` in ``[0, v_max]`` (V; :data:`SAFE_VOLTAGE` if ``v_cmd``
    is not finite)."""
    sf = controller.step_function
    s = ca.SX.sym("s", sensors.n_states)
    xc = ca.SX.sym("xc", sf.size1_in(0))
    raw = ca.SX.sym("raw", N_RAW)
    s_next, meas = sensors.step_function()(s, raw)
    xc_next, v_cmd = (sf if sf.is_a("SXFunction") else sf.expand())(xc, meas)
    return ca.Function("sensed_step", [s, xc, raw], [s_next, xc_next, v_cmd, saturate(v_cmd, v_max), meas],
                       ["s", "xc", "raw"], ["s_next", "xc_next", "v_cmd", "v", "meas"])
