"""Open-loop voltage signals, as used in identification experiments."""

from __future__ import annotations

import casadi as ca
import numpy as np

from studio.controllers.base import CasadiController


class SineVoltage(CasadiController):
    """``v(t) = offset + amplitude sin(2 pi f t)`` (V), independent of the measurements.

    The paper's identification runs a 2 Hz sine of 5 V peak to peak between 0 and 5 V:
    ``SineVoltage(2.0, offset_v=2.5, amplitude_v=2.5, dt=0.002)``. The state is the time (s).
    """

    def __init__(self, frequency_hz: float, offset_v: float, amplitude_v: float, dt: float):
        self.frequency_hz, self.offset_v, self.amplitude_v = float(frequency_hz), float(offset_v), float(amplitude_v)
        t = ca.SX.sym("t")
        meas = ca.SX.sym("meas", 0)
        v = offset_v + amplitude_v * ca.sin(2 * np.pi * frequency_hz * t)
        f = ca.Function("sine_voltage_step", [t, meas], [t + dt, v], ["xc", "meas"], ["xc_next", "v"])
        super().__init__(f"sine:{frequency_hz:g}Hz", f, [0.0], inputs=())
