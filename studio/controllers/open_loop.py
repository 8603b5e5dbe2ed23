"""Open-loop voltage signals: sines for identification experiments, and given voltage histories."""

from __future__ import annotations

import casadi as ca
import numpy as np

from studio.controllers.base import CasadiController, PythonController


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


class VoltageSchedule(PythonController):
    """A given voltage history ``v_k`` (V), one value per sample, whatever the measurements.

    For replaying a voltage computed offline (e.g. the clairvoyant optimum of
    :mod:`studio.bound`) in the exact simulator. Sample ``k`` of a run gets ``voltages[k]``; past
    the end the last value is held. No ``step_function``: the simulator runs it in its Python loop
    around the same compiled plant, so the replay is sample for sample what the plant does.

    Parameters
    ----------
    voltages : the voltage of each sample (V); saturated to ``[0, v_max]`` by the simulator
    name : the controller's name and kind in results
    """

    def __init__(self, voltages, name: str = "voltage_schedule"):
        v = np.array(voltages, dtype=float).reshape(-1)  # a copy: frozen below
        if v.size == 0 or not np.all(np.isfinite(v)):
            raise ValueError("a voltage schedule needs at least one sample, all finite")
        self.voltages = v
        self.voltages.setflags(write=False)
        self.name = name
        self.reset()

    def reset(self) -> None:
        self._k = 0

    def step(self, measurements) -> float:
        v = self.voltages[min(self._k, self.voltages.size - 1)]
        self._k += 1
        return float(v)
