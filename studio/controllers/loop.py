"""One sample of the controller side of the loop: sensors -> controller -> saturation.

The simulator (:mod:`studio.simulation.simulate`), the Python twin of generated C
(:class:`studio.codegen.ReferenceController`) and the C generator compose a
:class:`~studio.controllers.base.CasadiController` with the problem's sensors through
:func:`sensed_step`, so the three mean the same thing by "the controller's step".
"""

from __future__ import annotations

import casadi as ca

from studio.controllers.base import CasadiController
from studio.models.sensors import N_RAW, SensorModel


def saturate(v, v_max: float):
    """The command clipped to ``[0, v_max]`` V (CasADi or float)."""
    return ca.fmin(ca.fmax(v, 0.0), v_max)


def sensed_step(controller: CasadiController, sensors: SensorModel, v_max: float) -> ca.Function:
    """``(s, xc, raw[4]) -> (s_next, xc_next, v_cmd, v, meas)``: the sensor filters and velocity
    estimator on the raw channels, the controller's step on the five measurements, and its
    command ``v_cmd`` saturated to ``v`` in ``[0, v_max]`` (V).

    A parametric step function ``(xc, meas, p) -> (xc_next, v)`` (its numbers an input, so one
    compiled loop serves a whole family of controllers, see :mod:`studio.controllers.parametric`)
    gives ``(s, xc, raw, p) -> ...``."""
    sf = controller.step_function
    s = ca.SX.sym("s", sensors.n_states)
    xc = ca.SX.sym("xc", sf.size1_in(0))
    raw = ca.SX.sym("raw", N_RAW)
    s_next, meas = sensors.step_function()(s, raw)
    step = sf if sf.is_a("SXFunction") else sf.expand()
    if sf.n_in() == 3:
        p = ca.SX.sym("p", sf.size1_in(2))
        xc_next, v_cmd = step(xc, meas, p)
        return ca.Function("sensed_step", [s, xc, raw, p], [s_next, xc_next, v_cmd, saturate(v_cmd, v_max), meas],
                           ["s", "xc", "raw", "p"], ["s_next", "xc_next", "v_cmd", "v", "meas"])
    xc_next, v_cmd = step(xc, meas)
    return ca.Function("sensed_step", [s, xc, raw], [s_next, xc_next, v_cmd, saturate(v_cmd, v_max), meas],
                       ["s", "xc", "raw"], ["s_next", "xc_next", "v_cmd", "v", "meas"])
