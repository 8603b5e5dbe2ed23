"""Passive control: a constant coil voltage (the paper's passive damping baseline), and the
structure without its damper (the "without" rows)."""

from __future__ import annotations

import casadi as ca

from studio.controllers.base import CasadiController
from studio.models.sensors import N_MEAS


class Passive(CasadiController):
    """Constant voltage ``voltage_v`` (V) whatever the measurements."""

    def __init__(self, voltage_v: float):
        self.voltage_v = float(voltage_v)
        xc = ca.SX.sym("xc", 0)
        meas = ca.SX.sym("meas", N_MEAS)
        f = ca.Function("passive_step", [xc, meas], [xc, ca.SX(self.voltage_v)], ["xc", "meas"], ["xc_next", "v"])
        super().__init__(f"passive:{self.voltage_v:g}", f, [], kind="passive")


class Without(Passive):
    """The structure without its damper (the plant has no damper; the command is 0 V)."""

    damper = False

    def __init__(self):
        super().__init__(0.0)
        self.name = self.kind = "without"
