"""One sample of the controller side of the loop: sensors -> controller -> saturation.

The simulator (:mod:`studio.simulation.simulate`), the Python twin of generated C
(:class:`studio.codegen.ReferenceController`) and the C generator compose a
:class:`~studio.controllers.base.CasadiController` with the problem's sensors through
:func:`sensed_step`, so the three mean the same thing by "the controller's step". The
controller's step function reads its ``inputs`` out of the problem's measurements by name
(:func:`bound_step`).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from studio.controllers.base import CasadiController, input_indices
from studio.errors import StudioInputError
from studio.models.sensors import SensorModel


def saturate(v, v_max):
    """The command clipped to ``[0, v_max]`` V (CasADi or float; ``v_max`` one per damper)."""
    v_max = np.asarray(v_max, dtype=float).ravel()
    return ca.fmin(ca.fmax(v, 0.0), float(v_max[0]) if v_max.size == 1 else ca.DM(v_max))


def bound_step(controller: CasadiController, sensors: SensorModel) -> ca.Function:
    """``(xc, meas) -> (xc_next, v)`` on the problem's whole measurement vector: the controller's
    step function with its inputs picked out of ``meas`` by name (the step function itself when
    it reads the whole vector)."""
    sf = controller.step_function
    names = sensors.measurement_names
    if controller.inputs is None:
        if sf.size1_in(1) != len(names):
            raise StudioInputError(f"controller {controller.name!r} reads {sf.size1_in(1)} measurements, the problem's "
                                   f"sensors give {len(names)} ({', '.join(names)}): name its inputs")
        return sf
    idx = input_indices(controller.name, controller.inputs, names)
    Sym = ca.SX if sf.is_a("SXFunction") else ca.MX
    xc, meas = Sym.sym("xc", sf.size1_in(0)), Sym.sym("meas", len(names))
    x_next, v = sf(xc, ca.vertcat(*[meas[i] for i in idx]) if idx else Sym(0, 1))
    return ca.Function(f"{sf.name()}_bound", [xc, meas], [x_next, v], ["xc", "meas"], ["xc_next", "v"])


def sensed_step(controller: CasadiController, sensors: SensorModel, v_max) -> ca.Function:
    """``(s, xc, raw) -> (s_next, xc_next, v_cmd, v, meas)``: the sensor filters and velocity
    estimators on the raw channels, the controller's step on its measurements, and its command
    ``v_cmd`` saturated to ``v`` in ``[0, v_max]`` (V, per damper)."""
    sf = bound_step(controller, sensors)
    s = ca.SX.sym("s", sensors.n_states)
    xc = ca.SX.sym("xc", sf.size1_in(0))
    raw = ca.SX.sym("raw", sensors.n_raw)
    s_next, meas = sensors.step_function()(s, raw)
    xc_next, v_cmd = (sf if sf.is_a("SXFunction") else sf.expand())(xc, meas)
    return ca.Function("sensed_step", [s, xc, raw], [s_next, xc_next, v_cmd, saturate(v_cmd, v_max), meas],
                       ["s", "xc", "raw"], ["s_next", "xc_next", "v_cmd", "v", "meas"])
