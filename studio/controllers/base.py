"""The one controller protocol every controller implements, Python or generated C.

A controller declares

* ``name``: a label for this instance (``"passive:4"``, ``"c_lpv"``);
* ``kind``: its family, the row name in tables, ``results.json`` and studies (``"without"``,
  ``"passive"``, ``"lpv"``, ``"clipped_optimal"``, ``"nmpc_rti"``, ...);
* ``reads``: what :meth:`step` takes each sample, :data:`MEASUREMENTS` (the problem's sensed,
  filtered channels and velocities, :attr:`studio.models.sensors.SensorSpec.measurement_names`,
  SI units; the paper's five by default) or :data:`RAW` (the raw, noisy channels: a controller
  that filters its own inputs, such as generated C);
* ``damper``: ``False`` only for the "without damper" baseline, whose plant has no damper;

and implements ``reset()`` and ``step(inputs) -> voltage`` (V; one per damper, a float for a
one-damper problem). The simulator saturates each command to ``[0, v_max]`` of its damper at the
plant input. :class:`PythonController` gives the defaults to a controller written in Python.

A :class:`CasadiController` also has ``step_function``, a :class:`casadi.Function`
``(xc, inputs) -> (xc_next, v)`` with initial state ``x0``, and ``inputs``: the names of the
measurements that function reads, in order (``None``: the problem's whole measurement vector).
The compiled simulator inlines it into the closed loop (:mod:`studio.controllers.loop` picks its
inputs out of the problem's measurements by name and composes it with the sensors and the
saturation), and the C code generator emits it. A problem that lacks one of a controller's
inputs is refused with a message naming the missing measurement (:func:`input_indices`).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import casadi as ca
import numpy as np

from studio.errors import StudioInputError
from studio.models.sensors import MEASUREMENT_NAMES

#: ``Controller.reads``: the sensed, filtered measurements (:attr:`studio.models.sensors.SensorSpec.measurement_names`)
MEASUREMENTS = "measurements"
#: ``Controller.reads``: the raw sensor channels (:attr:`studio.models.sensors.SensorSpec.raw_names`)
RAW = "raw"


def input_indices(who: str, inputs, available) -> list[int]:
    """The positions of ``inputs`` among the measurement names ``available``; a
    :class:`StudioInputError` naming the missing ones otherwise."""
    available = list(available)
    missing = [n for n in inputs if n not in available]
    if missing:
        raise StudioInputError(
            f"controller {who!r} needs the measurement(s) {', '.join(missing)}, which the problem's sensors do not "
            f"give (they give: {', '.join(available)}); add the channel(s) to [[sensors.channels]]")
    return [available.index(n) for n in inputs]


def voltages(v, n: int | None = None):
    """A controller's command as a float (one damper) or an array (several)."""
    a = np.asarray(v, dtype=float).ravel()
    if n is not None and a.size != n:
        raise StudioInputError(f"the controller commands {a.size} damper(s), the problem has {n}")
    return float(a[0]) if a.size == 1 else a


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
    step_function : ``(xc, inputs) -> (xc_next, v)``, ``v`` in V before saturation (one per damper)
    x0 : initial controller state
    kind : table row name (default: ``name``)
    inputs : names of the measurements ``step_function`` reads, in order; ``None``: the
        problem's whole measurement vector (its size must then match)
    measurements : the measurement names :meth:`step` is given (default: the paper's layout)
    """

    reads = MEASUREMENTS
    damper = True

    def __init__(self, name: str, step_function: ca.Function, x0, kind: str | None = None, inputs=None,
                 measurements=None):
        self.name = name
        self.kind = kind or name
        self.step_function = step_function
        self.x0 = np.asarray(x0, dtype=float).reshape(-1)
        #: names of the measurements ``step_function`` reads (None: the problem's whole vector)
        self.inputs = tuple(inputs) if inputs is not None else None
        #: the measurement names :meth:`step` is given (the problem it was made for)
        self.measurements = tuple(measurements) if measurements is not None else MEASUREMENT_NAMES
        if step_function.size1_in(0) != self.x0.size:
            raise ValueError(f"controller {name}: x0 has {self.x0.size} entries, step function expects "
                             f"{step_function.size1_in(0)}")
        if self.inputs is not None and step_function.size1_in(1) != len(self.inputs):
            raise ValueError(f"controller {name}: {len(self.inputs)} inputs named, the step function reads "
                             f"{step_function.size1_in(1)}")
        self.reset()

    @property
    def n_outputs(self) -> int:
        """Number of voltages the controller commands (one per damper)."""
        return self.step_function.numel_out(1)

    def reset(self) -> None:
        self._x = self.x0.copy()

    def select(self, measurements: np.ndarray) -> np.ndarray:
        """The step function's inputs out of measurements laid out as :attr:`measurements`
        (rows of a 2-D array); already selected inputs pass unchanged."""
        m = np.asarray(measurements, dtype=float)
        if self.inputs is None or m.shape[0] == len(self.inputs) and len(self.inputs) != len(self.measurements):
            return m
        if m.shape[0] != len(self.measurements):
            raise StudioInputError(f"controller {self.name!r}: {m.shape[0]} measurements given, expected "
                                   f"{len(self.measurements)} ({', '.join(self.measurements)})")
        return m[input_indices(self.name, self.inputs, self.measurements)]

    def step(self, measurements) -> float | np.ndarray:
        x_next, v = self.step_function(self._x, self.select(np.asarray(measurements, dtype=float).ravel()))
        self._x = np.asarray(x_next).reshape(-1)
        return voltages(v)

    @property
    def n_states(self) -> int:
        return self.x0.size

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.name!r} ({self.kind}), {self.n_states} states>"
