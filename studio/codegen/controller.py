"""C for a :class:`~studio.controllers.base.CasadiController`: the problem's sensor filters and
velocity estimator, the controller step, saturation and the safety logic; its Python twin; and
controller files (JSON) to hand a controller to ``studio codegen``.

The generated step takes the problem's raw channels (the paper's four,
:data:`studio.models.sensors.RAW_NAMES`), runs ``SensorModel(problem.sensors).step_function()``
(raw -> the filtered measurements and velocities; the paper's five) and the controller's
``step_function`` on the measurements it reads (:func:`studio.controllers.loop.bound_step`),
then saturates ``v`` to ``[0, v_max]``. :class:`ReferenceController` is the same step evaluated by CasADi in Python, with
the same fault logic: the equality tests and ``codegen_report`` compare the two.
"""

from __future__ import annotations

import hashlib
import math
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from studio.codegen.core import Call, Channel, GeneratedCode, Program, StateBlock, c_identifier, emit_program
from studio.controllers.base import RAW, CasadiController
from studio.controllers.generated import check_problem, problem_summary
from studio.controllers.loop import bound_step, loop_stages, sensed_step, voltage_range
from studio.fileio import read_artifact, write_artifact
from studio.errors import StudioInputError
from studio.excitation import G_ACC
from studio.problem import Problem
from studio.models.sensors import SensorModel

#: full scale of the accelerometers (ADXL203: +-1.7 g)
ACCELEROMETER_RANGE_G = 1.7
#: valid laser readings: the damper stroke plus this fraction of it (the first floor moves a little
#: more than the base; beyond this the reading is a sensor fault, not a structural response)
DISPLACEMENT_MARGIN = 0.5
CONTROLLER_FORMAT = "studio.controller"
CONTROLLER_FORMAT_VERSION = 2
#: controller files before the common header of the studio's files (same content, no content hash)
CONTROLLER_LEGACY = ("studio-controller", (1,))

FAULT_NONFINITE, FAULT_RANGE, FAULT_NUMERIC, FAULT_EVAL = 1, 2, 4, 8

@dataclass(frozen=True)
class SafetyLimits:
    """Largest valid absolute raw readings: displacements (m), accelerations (m/s^2) and damper
    forces (N; no limit by default)."""

    disp_m: float
    acc_m_s2: float
    force_n: float = math.inf

    @classmethod
    def from_problem(cls, problem: Problem) -> "SafetyLimits":
        """Largest stroke plus :data:`DISPLACEMENT_MARGIN`, and the accelerometers' 1.7 g full scale."""
        stroke = max(d.stroke_m for d in problem.dampers)
        return cls(stroke * (1.0 + DISPLACEMENT_MARGIN), ACCELEROMETER_RANGE_G * G_ACC)

    def channel_limits(self, problem: Problem | None = None) -> np.ndarray:
        """Per raw channel of ``problem``'s sensors (default: the paper's four), in their order."""
        from studio.models.sensors import SensorSpec

        channels = SensorModel(problem.sensors if problem is not None else SensorSpec()).channels
        by_kind = {"displacement": self.disp_m, "damper-displacement": self.disp_m, "acceleration": self.acc_m_s2,
                   "damper-force": self.force_n}
        return np.array([by_kind[c.quantity] for c in channels])


def _check_controller(controller, problem: Problem | None = None) -> None:
    sf = getattr(controller, "step_function", None)
    if not isinstance(sf, ca.Function):
        raise StudioInputError(f"controller {getattr(controller, 'name', controller)!r} has no CasADi step_function: "
                               "only CasadiControllers can be generated to C")
    if sf.n_in() != 2 or sf.n_out() != 2:
        raise StudioInputError(f"controller {controller.name!r}: step_function must be (xc, meas) -> (xc_next, v), "
                               f"got {sf}")
    if problem is not None:
        bound_step(controller, SensorModel(problem.sensors))  # refuses a problem lacking the controller's inputs
        if sf.numel_out(1) != problem.n_dampers:
            raise StudioInputError(f"controller {controller.name!r} commands {sf.numel_out(1)} damper(s), the problem "
                                   f"{problem.name!r} has {problem.n_dampers}")


def controller_program(controller: CasadiController, problem: Problem, name: str | None = None,
                       limits: SafetyLimits | None = None) -> Program:
    """The :class:`Program` of ``controller`` on ``problem``'s sensors: two calls, sensors then
    the controller step; state blocks ``sensors`` and ``controller``."""
    _check_controller(controller, problem)
    name = c_identifier(name or controller.name)
    limits = limits or SafetyLimits.from_problem(problem)
    sensors = SensorModel(problem.sensors)
    lim = limits.channel_limits(problem)
    inputs = tuple(Channel(ch.name, float(lim[i]), f"{ch.doc}, |x| <= {lim[i]:g}")
                   for i, ch in enumerate(sensors.channels))
    s = problem.sensors
    cutoffs = sorted({s.cutoff(c) for c in sensors.channels})
    filters = " and ".join("no filter" if f == 0 else f"{f:g} Hz low-pass" for f in cutoffs)
    states = (StateBlock("sensors", sensors.initial_state(),
                         f"sensor filters ({filters}) and the previous filtered displacements of "
                         + ", ".join(v.name for v in sensors.layout.velocities)),
              StateBlock("controller", np.asarray(controller.x0, dtype=float), f"state of {controller.name}"))
    calls = tuple(Call(st.function, st.inputs, st.outputs, st.label, st.kernel) for st in loop_stages(controller, sensors))
    desc = (f"Controller {controller.name!r} ({type(controller).__name__}) for problem {problem.name!r}.",
            f"Inputs: the raw sensor channels {', '.join(sensors.raw_names)}; each passes",
            f"its filter ({filters}, second-order Butterworth at {s.sample_rate_hz:g} Hz); the velocities",
            f"{', '.join(v.name for v in sensors.layout.velocities) or '(none)'} are backward differences of filtered",
            f"displacements. The controller step ({controller.step_function.name()}, {controller.x0.size} states) maps",
            f"the measurements it reads ({', '.join(controller.inputs) if controller.inputs is not None else 'all'})",
            "to the damper voltage" + ("s" if problem.n_dampers > 1 else "") + ", saturated to [0, "
            + ", ".join(f"{v:g}" for v in problem.v_max) + "] V.")
    return Program(name=name, inputs=inputs, states=states, calls=calls, output="v",
                   output_range=voltage_range(problem.v_max),
                   title=f"{controller.name} at {s.sample_rate_hz:g} Hz",
                   description=desc, sample_rate_hz=s.sample_rate_hz,
                   meta={"controller": controller.name, "controller_class": type(controller).__name__,
                         "problem": problem_summary(problem), "limits": {"disp_m": limits.disp_m,
                                                                         "acc_m_s2": limits.acc_m_s2}})


def generate(controller: CasadiController, problem: Problem, out_dir: str | Path, name: str | None = None,
             real: str = "double", limits: SafetyLimits | None = None) -> GeneratedCode:
    """Generate the C of ``controller`` on ``problem`` into ``out_dir`` (see :mod:`studio.codegen`),
    and save the controller itself as ``out_dir/controller.json``."""
    program = controller_program(controller, problem, name, limits)
    code = emit_program(program, out_dir, real=real)
    save_controller(controller, Path(out_dir) / "controller.json", problem)
    return code


# -- the Python twin --------------------------------------------------------------------------
class ReferenceController:
    """The generated step evaluated in Python by CasADi: same inputs (raw channels), same
    saturation, same fault logic; it ``reads`` the raw channels.

    Attributes after each step: ``fault_code`` (this sample's fault bits), ``fault_latched``,
    ``fault_count``; ``fault`` is True once any sample was faulty since :meth:`reset`.
    """

    reads = RAW
    damper = True

    def __init__(self, controller: CasadiController, problem: Problem, limits: SafetyLimits | None = None):
        _check_controller(controller, problem)
        self.name = f"reference_{controller.name}"
        self.kind = controller.kind
        self.sensors = SensorModel(problem.sensors)
        self.v_max = float(problem.damper.v_max)
        self._n_out = problem.n_dampers
        self._loop = sensed_step(controller, self.sensors, problem.v_max)
        self._x0s = self.sensors.initial_state()
        self._x0c = np.asarray(controller.x0, dtype=float)
        self.limits = (limits or SafetyLimits.from_problem(problem)).channel_limits(problem)
        self.reset()

    def reset(self) -> None:
        self._s, self._xc = self._x0s.copy(), self._x0c.copy()
        self.fault_code, self.fault_latched, self.fault_count = 0, 0, 0

    @property
    def fault(self) -> bool:
        return self.fault_latched != 0

    @property
    def state(self) -> np.ndarray:
        return np.concatenate([self._s, self._xc])

    def step(self, raw) -> float:
        raw = np.asarray(raw, dtype=float).reshape(-1)
        fault = 0
        if not np.all(np.isfinite(raw)):
            fault |= FAULT_NONFINITE
        if np.any(np.isfinite(raw) & (np.abs(raw) > self.limits)):
            fault |= FAULT_RANGE
        if not fault:
            s_next, xc_next, v_cmd, v, _ = self._loop(self._s, self._xc, raw)
            s_next, xc_next = np.asarray(s_next).ravel(), np.asarray(xc_next).ravel()
            v_cmd, v = np.asarray(v_cmd).ravel(), np.asarray(v).ravel()
            if not (np.all(np.isfinite(s_next)) and np.all(np.isfinite(xc_next)) and np.all(np.isfinite(v_cmd))):
                fault |= FAULT_NUMERIC
        self.fault_code = fault
        if fault:
            self.fault_latched |= fault
            self.fault_count += 1
            return 0.0 if self._n_out == 1 else np.zeros(self._n_out)
        self._s, self._xc = s_next, xc_next
        return float(v[0]) if v.size == 1 else v


# -- controller files -------------------------------------------------------------------------
def save_controller(controller: CasadiController, path: str | Path, problem: Problem | None = None,
                    meta: dict | None = None) -> Path:
    """Write any :class:`CasadiController` as JSON: its name, ``x0`` and the serialised CasADi
    ``step_function`` (plus, if given, the problem's sampling/filter/voltage settings, checked
    when the file is used on a problem)."""
    _check_controller(controller, problem)
    inputs = getattr(controller, "inputs", None)
    data = {"kind": "casadi", "name": controller.name, "class": type(controller).__name__,
            "n_meas": controller.step_function.size1_in(1), "inputs": list(inputs) if inputs is not None else None,
            "measurements": list(getattr(controller, "measurements", ()) or ()),
            "x0": np.asarray(controller.x0, dtype=float).tolist(),
            "step_function": (serialized := controller.step_function.serialize()),
            "step_function_sha256": hashlib.sha256(serialized.encode()).hexdigest(),
            "problem": problem_summary(problem) if problem is not None else None, "meta": meta or {}}
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_artifact(path, CONTROLLER_FORMAT, CONTROLLER_FORMAT_VERSION, data)


def read_controller_file(path: str | Path) -> tuple[CasadiController, dict]:
    """``(controller, file contents)`` of a file written by :func:`save_controller`."""
    path = Path(path)
    data = read_artifact(path, CONTROLLER_FORMAT, CONTROLLER_FORMAT_VERSION,
                         "controller file, written by studio.codegen.save_controller", legacy=CONTROLLER_LEGACY)
    for key in ("name", "x0", "step_function"):
        if key not in data:
            raise StudioInputError(f"{path}: missing field '{key}'")
    try:
        x0 = np.asarray(data["x0"], dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise StudioInputError(f"{path}: field 'x0' is not a list of numbers") from None
    if not np.all(np.isfinite(x0)):
        raise StudioInputError(f"{path}: field 'x0' contains NaN or inf")
    _check_serialized(path, data)
    try:
        f = ca.Function.deserialize(str(data["step_function"]))
    except RuntimeError as exc:
        raise StudioInputError(f"{path}: field 'step_function' is not a serialised CasADi Function "
                               f"({str(exc).splitlines()[-1][:200]})") from None
    inputs = data.get("inputs")
    n_meas = len(inputs) if inputs is not None else int(data.get("n_meas", 5))
    if f.n_in() != 2 or f.n_out() != 2 or f.size1_in(1) != n_meas:
        raise StudioInputError(f"{path}: field 'step_function' must be (xc, meas[{n_meas}]) -> (xc_next, v), got {f}")
    if f.size1_in(0) != x0.size:
        raise StudioInputError(f"{path}: field 'x0' has {x0.size} entries, the step function's state has "
                               f"{f.size1_in(0)}")
    return CasadiController(str(data["name"]), f, x0, inputs=inputs, measurements=data.get("measurements") or None), \
        data


def _check_serialized(path: Path, data: dict) -> None:
    """CasADi's deserializer can crash the process on damaged input: the step function is
    handed to it only if it matches the checksum written with it, or (files without one) if a
    separate process deserialised it without crashing."""
    text = data["step_function"]
    if not isinstance(text, str):
        raise StudioInputError(f"{path}: field 'step_function' must be a string (a serialised CasADi Function)")
    digest = data.get("step_function_sha256")
    if digest is not None:
        if digest != hashlib.sha256(text.encode()).hexdigest():
            raise StudioInputError(f"{path}: field 'step_function' does not match its checksum "
                                   "'step_function_sha256': the file is damaged")
        return
    probe = subprocess.run([sys.executable, "-c", "import sys, casadi; casadi.Function.deserialize(sys.stdin.read())"],
                           input=text, capture_output=True, text=True)
    if probe.returncode != 0:
        raise StudioInputError(f"{path}: field 'step_function' is not a serialised CasADi Function (it cannot be "
                               "read back)")


def load_controller(path: str | Path, problem: Problem | None = None) -> CasadiController:
    """Read a controller file; with ``problem``, check it was made for the same sampling,
    filters and voltage limit."""
    controller, data = read_controller_file(path)
    if problem is not None and data.get("problem"):
        check_problem(data["problem"], problem, str(path))
    return controller
