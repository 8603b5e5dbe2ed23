"""The one controller protocol every controller implements, Python or generated C.

A controller declares

* ``name``: a label for this instance (``"passive:4"``, ``"c_lpv"``);
* ``kind``: its family, the row name in tables, ``results.json`` and studies (``"without"``,
  ``"passive"``, ``"lpv"``, ``"clipped_optimal"``, ``"nmpc_rti"``, ...);
* ``reads``: what :meth:`step` takes each sample, :data:`MEASUREMENTS` (the five sensed,
  filtered channels of :data:`studio.models.sensors.MEASUREMENT_NAMES`, SI units) or :data:`RAW`
  (the four raw, noisy channels of :data:`studio.models.sensors.RAW_NAMES`: a controller that
  filters its own inputs, such as generated C);
* ``damper``: ``False`` only for the "without damper" baseline, whose plant has no damper;

and implements ``reset()`` and ``step(inputs) -> voltage`` (V). The simulator saturates the
command to ``[0, v_max]`` at the plant input. :class:`PythonController` gives the defaults to a
controller written in Python.

A :class:`CasadiController` also has ``step_function``, a :class:`casadi.Function`
``(xc, meas) -> (xc_next, v)`` with initial state ``x0``: the compiled simulator inlines it into
the closed loop (:mod:`studio.controllers.loop` composes it with the sensors and the
saturation), and the C code generator emits it.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import casadi as ca
import numpy as np

#: ``Controller.reads``: the sensed, filtered measurements (:data:`studio.models.sensors.MEASUREMENT_NAMES`)
MEASUREMENTS = "measurements"
#: ``Controller.reads``: the raw sensor channels (:data:`studio.models.sensors.RAW_NAMES`)
RAW = "raw"


@runtime_checkable
class Controller(Protocol):
    """What every controller is: ``name``, ``kind``, ``reads`` (:data:`MEASUREMENTS` or
    :data:`RAW`), ``damper``, ``reset()`` and ``step(inputs) -> voltage`` (V, before the
    simulator's saturation to ``[0, v_max]``). See the module docstring."""

    name: str
    kind: str
    reads: str
    damper: bool

    def reset(self) -> None: ...

    def step(self, inputs: np.ndarray) -> float: ...


class PythonController:
    """Base of a controller written in Python: subclass it, set ``name`` and implement
    :meth:`step` (and :meth:`reset` if it keeps state). It reads the measurements, keeps the
    damper, and its ``kind`` is its ``name`` unless set.

    Examples
    --------
    >>> class Skyhook(PythonController):
    ...     name = "skyhook"
    ...     def step(self, measurements):
    ...         return 8.0 if measurements[4] > 0 else 0.0
    >>> Skyhook().step([0, 0, 0, 0, 0.1])
    8.0
    """

    name = "python"
    reads = MEASUREMENTS
    damper = True

    @property
    def kind(self) -> str:
        return self.name

    def reset(self) -> None:
        pass

    def step(self, inputs: np.ndarray) -> float:
        raise NotImplementedError


class CasadiController:
    """A controller given by a CasADi step function ``(xc, meas) -> (xc_next, v)``.

    Parameters
    ----------
    name : label of this instance
    step_function : ``(xc, meas[5]) -> (xc_next, v)``, ``v`` in V before saturation
    x0 : initial controller state
    kind : table row name (default: ``name``)
    """

    reads = MEASUREMENTS
    damper = True

    def __init__(self, name: str, step_function: ca.Function, x0, kind: str | None = None):
        self.name = name
        self.kind = kind or name
        self.step_function = step_function
        self.x0 = np.asarray(x0, dtype=float).reshape(-1)
        if step_function.size1_in(0) != self.x0.size:
            raise ValueError(f"controller {name}: x0 has {self.x0.size} entries, step function expects "
                             f"{step_function.size1_in(0)}")
        self.reset()

    def reset(self) -> None:
        self._x = self.x0.copy()

    def step(self, measurements) -> float:
        x_next, v = self.step_function(self._x, np.asarray(measurements, dtype=float))
        self._x = np.asarray(x_next).reshape(-1)
        return float(v)

    @property
    def n_states(self) -> int:
        return self.x0.size

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.name!r} ({self.kind}), {self.n_states} states>"
