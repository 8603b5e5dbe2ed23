"""Passive control: a constant coil voltage (the paper's passive damping baseline), and the
structure without its damper (the "without" rows)."""

from __future__ import annotations

import casadi as ca
import numpy as np

from studio.controllers.base import CasadiController


class Passive(CasadiController):
    """Constant voltage ``voltage_v`` (V) whatever the measurements: one voltage for every damper,
    or one per damper (``voltage_v`` a sequence); ``n_dampers`` repeats a single voltage."""

    def __init__(self, voltage_v, n_dampers: int = 1):
        volts = np.atleast_1d(np.asarray(voltage_v, dtype=float)).ravel()
        if volts.size == 1:
            volts = np.repeat(volts, n_dampers)
        #: the voltage of every damper (V)
        self.voltages_v = tuple(float(v) for v in volts)
        self.voltage_v = self.voltages_v[0]
        xc = ca.SX.sym("xc", 0)
        meas = ca.SX.sym("meas", 0)
        out = ca.SX(self.voltage_v) if volts.size == 1 else ca.SX(ca.DM(volts))
        f = ca.Function("passive_step", [xc, meas], [xc, out], ["xc", "meas"], ["xc_next", "v"])
        label = f"{self.voltage_v:g}" if len(set(self.voltages_v)) == 1 else ",".join(f"{v:g}" for v in volts)
        super().__init__(f"passive:{label}", f, [], kind="passive", inputs=())


class Without(Passive):
    """The structure without its damper (the plant has no damper; the command is 0 V)."""

    damper = False

    def __init__(self, n_dampers: int = 1):
        super().__init__(0.0, n_dampers)
        self.name = self.kind = "without"
