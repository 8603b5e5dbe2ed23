"""Closed-loop simulation at the sampling rate, compiled.

One sample (2 ms at 500 Hz) is: read the sensors at ``t_k`` (accelerations with the voltage
held from the previous sample), filter them, run the controller, saturate each damper's command to
``[0, v_max]``, and integrate the plant over the sample with ``substeps`` RK4 steps (voltage
held, ground acceleration linear between samples). For controllers with a CasADi
``step_function`` the whole sample is one CasADi Function, compiled to native code
(:mod:`studio.jit`) and rolled over the record with ``mapaccum``: no Python per step. Any other
controller (e.g. one calling IPOPT, or generated C through ctypes) runs in a Python loop around
the same compiled plant and sensor functions; a controller that ``reads`` :data:`~studio.controllers.base.RAW`
(generated C that contains the sensor filters itself) receives the raw, noisy channels of the
problem's sensors (the paper's four, :data:`studio.models.sensors.RAW_NAMES`) instead of the
filtered measurements (the paper's five).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from studio import jit
from studio.controllers.base import RAW, CasadiController, Controller
from studio.controllers.loop import applied_voltage, finite, sensed_step
from studio.errors import StudioInputError
from studio.models.dampers import make_damper
from studio.models.plant import CoupledPlant
from studio.models.structure import ShearBuilding, check_loop_resolution
from studio.problem import Problem
from studio.models.sensors import MEASUREMENT_NAMES, SensorModel

if TYPE_CHECKING:
    from studio.excitation import GroundMotion


@dataclass
class SimulationResult:
    """Sampled closed-loop response, SI units. ``outputs`` maps the plant's output names
    (``acc_floor2`` m/s^2 absolute, ``drift_base`` m, ``damper_force`` N, ...) to arrays;
    ``voltage`` is (N,) for one damper, (n_dampers, N) for several (:attr:`voltages` is always
    2-D); ``measurements`` has one row per :attr:`measurement_names` entry."""

    time: np.ndarray
    ground_acc: np.ndarray
    outputs: dict[str, np.ndarray]
    voltage: np.ndarray
    measurements: np.ndarray
    states: np.ndarray
    controller: str
    record: str = ""
    pga_g: float = float("nan")
    dt: float = 0.002
    info: dict = field(default_factory=dict)
    measurement_names: tuple[str, ...] = MEASUREMENT_NAMES
    levels: tuple[str, ...] = ("base", "floor1", "floor2")
    stories: tuple[str, ...] = ("base", "story1", "story2")
    damper_names: tuple[str, ...] = ("damper",)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.outputs[name]

    @property
    def voltages(self) -> np.ndarray:
        """The applied voltages, one row per damper (V)."""
        return np.atleast_2d(self.voltage)

    def measurement(self, name: str) -> np.ndarray:
        """One measurement row by name (e.g. ``"base_vel_m_s"``)."""
        return self.measurements[list(self.measurement_names).index(name)]


def build_plant(problem: Problem, damper: bool = True, damper_model: str | None = None,
                damper_params=None, with_energy: bool = False) -> CoupledPlant:
    """The plant for simulation: the problem's dampers (or another "truth" model for each, with
    the parameters :meth:`~studio.problem.Problem.damper_params` gives it, then
    ``damper_params``: one dict for every damper or one per damper), or none."""
    structure = ShearBuilding.from_spec(problem.structure)
    models = [None] * problem.n_dampers
    if damper:
        per = damper_params if isinstance(damper_params, (list, tuple)) else [damper_params] * problem.n_dampers
        for j, spec in enumerate(problem.dampers):
            name = damper_model or spec.model
            params = problem.damper_params(name, j)
            params.update(per[j] or {})
            models[j] = make_damper(name, params)
    return CoupledPlant(structure, models, with_energy=with_energy, damper_names=[d.name for d in problem.dampers])


def _raw_channels(plant: CoupledPlant, sensors: SensorModel, x, y):
    """The raw sensor channels (noise-free) from the plant state and outputs."""
    n, nd = plant.n_dof, plant.n_v
    E = plant.structure.damper_selector
    q = x[:n]
    disp = [ca.mtimes(ca.DM(E[j:j + 1, :]), q) for j in range(nd)]
    force = [y[2 * n + 2 * j] for j in range(nd)]
    return sensors.raw_channels(q, y[:n], disp, force)


def _sample_function(plant: CoupledPlant, sensors: SensorModel, controller, dt: float, substeps: int,
                     v_max):
    """One sample ``(carry, u_k, theta) -> (carry', out_k)``, ``carry = [x, s, xc, v_prev]``,
    ``u_k = [ag_k, ag_k+1, noise(n_raw)]``, ``theta`` the plant's parameter vector (so one
    compiled function serves every parameter sample). Without a controller: the two halves of a
    sample for Python-loop controllers, ``sense(x, s, v_prev, u, theta) -> (s', meas, raw)`` and
    ``advance(x, v, u, theta) -> (x', y)``."""
    nv = plant.n_v
    x = ca.SX.sym("x", plant.nx)
    s = ca.SX.sym("s", sensors.n_states)
    v_prev = ca.SX.sym("v_prev", nv)
    u = ca.SX.sym("u", 2 + sensors.n_raw)
    theta = ca.SX.sym("theta", plant.theta.numel())
    step_p = plant.rk4_step(dt, plant.substeps_for(substeps), parametric=True)
    step = lambda xx, vv, a0, a1: step_p(xx, vv, a0, a1, theta)  # noqa: E731
    outputs = lambda xx, vv, a: plant.outputs_p(xx, vv, a, theta)  # noqa: E731
    # the sensors see the accelerations at t_k with the voltage held from the previous sample
    raw = _raw_channels(plant, sensors, x, outputs(x, v_prev, u[0])) + u[2:]
    if controller is None:
        s_next, meas = sensors.step_function()(s, raw)
        vin = ca.SX.sym("v", nv)
        sense = ca.Function("loop_sense", [x, s, v_prev, u, theta], [s_next, meas, raw])
        advance = ca.Function("loop_advance", [x, vin, u, theta], [step(x, vin, u[0], u[1]), outputs(x, vin, u[0])])
        return sense, advance
    loop = sensed_step(controller, sensors, v_max)
    xc = ca.SX.sym("xc", loop.size1_in(1))
    # a parametric controller's numbers follow the plant's in the parameter input
    pc = ca.SX.sym("pc", loop.size1_in(3) if loop.n_in() == 4 else 0)
    s_next, xc_next, v_cmd, v, meas = loop(s, xc, raw, pc) if loop.n_in() == 4 else loop(s, xc, raw)
    y = outputs(x, v, u[0])
    bad = 1 - finite(v_cmd) if plant.n_v == 1 else ca.mmax(1 - finite(v_cmd))
    out = ca.vertcat(y, v, meas, bad)  # the last: a non-finite command this sample
    return ca.Function("closed_loop_sample", [ca.vertcat(x, s, xc, v_prev), u, ca.vertcat(theta, pc)],
                       [ca.vertcat(step(x, v, u[0], u[1]), s_next, xc_next, v), out], ["carry", "u", "theta"],
                       ["carry_next", "out"])


def _check_commands(controller, n_dampers: int) -> None:
    n = getattr(controller, "n_outputs", None)
    if n is not None and n != n_dampers:
        raise StudioInputError(f"controller {controller.name!r} commands {n} damper(s), the problem has {n_dampers} "
                               "(make it for this problem, e.g. from its spec string)")


def simulate(problem: Problem, motion: "GroundMotion", controller: Controller, *, plant: CoupledPlant | None = None,
             noise_seed: int | None = None, substeps: int | None = None, compiled: bool = True,
             pga_g: float = float("nan")) -> SimulationResult:
    """Simulate the closed loop on ``motion`` (already scaled and time-scaled).

    Parameters
    ----------
    problem : the design problem (sensors, sampling, voltage limits, default plant)
    motion : table acceleration; resampled to the controller rate by linear interpolation
    controller : any :class:`~studio.controllers.base.Controller`
    plant : the "truth" plant; default the problem's (see :func:`build_plant`)
    noise_seed : seeded white sensor noise at the problem's levels; ``None`` for none
    substeps : RK4 substeps per sample (default the problem's; raised to the dampers' minimum)
    compiled : native code (default) or CasADi's virtual machine
    """
    if not isinstance(controller, Controller):
        raise StudioInputError(f"simulate: {controller!r} is not a controller: it needs name, kind, reads, damper, "
                               "reset() and step() (see studio.controllers.base; PythonController has the defaults)")
    plant = plant or build_plant(problem)
    if plant.n_v != problem.n_dampers:
        raise StudioInputError(f"simulate: the plant has {plant.n_v} damper(s), the problem {problem.n_dampers}")
    _check_commands(controller, problem.n_dampers)
    sensors = SensorModel(problem.sensors)
    dt = problem.sensors.dt
    substeps = substeps or problem.simulation.substeps
    m = motion.resampled(dt) if abs(motion.dt - dt) > 1e-12 else motion
    ag = np.asarray(m.acc, dtype=float)
    N = ag.size
    noise = np.zeros((sensors.n_raw, N))
    if noise_seed is not None:
        noise = np.random.default_rng(noise_seed).standard_normal((sensors.n_raw, N)) * sensors.noise_std()[:, None]
    U = np.vstack([ag, np.append(ag[1:], ag[-1]), noise])
    v_max = problem.v_max
    check_resolved(plant, problem.sensors.sample_rate_hz, plant.substeps_for(substeps), problem.source)
    controller.reset()
    if isinstance(controller, CasadiController):
        Y, V, MEAS, X, F = _run_compiled(plant, sensors, controller, dt, substeps, v_max, U, compiled)
    else:
        Y, V, MEAS, X, F = _run_python_loop(plant, sensors, controller, dt, substeps, v_max, U, compiled)
    outputs = {n: Y[i] for i, n in enumerate(plant.output_names)}
    st = problem.structure
    return SimulationResult(np.arange(N) * dt, ag, outputs, V[0] if V.shape[0] == 1 else V, MEAS, X, controller.name,
                            record=motion.name, pga_g=pga_g, dt=dt,
                            info={"substeps": plant.substeps_for(substeps), "noise_seed": noise_seed,
                                  "controller_faults": int(np.count_nonzero(F)), "fault_samples": F},
                            measurement_names=sensors.measurement_names, levels=st.levels, stories=st.stories,
                            damper_names=tuple(d.name for d in problem.dampers))


def check_resolved(plant: CoupledPlant, sample_rate_hz: float, substeps: int, source: str = "") -> None:
    """Refuse a structure whose modes the sampled loop cannot resolve
    (:func:`studio.models.structure.check_loop_resolution`, also run when a problem is loaded;
    here for plants built in code, e.g. a study's stiffness variant).

    The highest natural frequency of the structure must lie below the Nyquist frequency of the
    loop (the sensors and the controller see nothing faster), and the RK4 substep ``h`` must
    resolve the fastest eigenvalue of the state matrix (``|lambda| h <= 0.8``,
    :data:`~studio.models.structure.RK4_MAX_LAMBDA_H`). Raises :class:`StudioInputError` naming
    the mode and the remedy.
    """
    check_loop_resolution(plant.structure, sample_rate_hz, substeps, f"{source} [structure]" if source else "[structure]")


_ROLLOUTS: dict[tuple, tuple] = {}


def _plant_signature(plant: CoupledPlant) -> tuple:
    """What the compiled closed loop depends on besides the plant's parameter vector."""
    return (plant.nx, plant.n_dof, tuple(type(d).__name__ if d is not None else None for d in plant.dampers),
            plant.smooth, plant.delta, plant.with_energy, plant.stiction_band, plant.stick_tau,
            tuple(plant.structure.damper_selector.ravel()), plant.structure.kind)


def _run_compiled(plant, sensors, controller, dt, substeps, v_max, U, compiled):
    # the roll-out is memoised per plant structure and controller object, so that studies
    # running many cases skip rebuilding and hashing the sample function
    key = (_plant_signature(plant), id(controller.step_function), controller.inputs, sensors.spec, dt, substeps,
           tuple(np.ravel(v_max)), compiled)
    if key not in _ROLLOUTS:
        F = _sample_function(plant, sensors, controller, dt, substeps, v_max)
        _ROLLOUTS[key] = (controller.step_function, F, jit.rollout(F) if compiled else None)
    _, F, run = _ROLLOUTS[key]
    nv = plant.n_v
    carry0 = np.concatenate([plant.initial_state(), sensors.initial_state(), controller.x0, np.zeros(nv)])
    theta = np.concatenate([plant.parameter_vector(), getattr(controller, "parameters", np.zeros(0))])
    if compiled:
        carry, out = run(carry0, U, theta)
    else:
        N = U.shape[1]
        carry, out = (np.asarray(a) for a in F.mapaccum("closed_loop", N)(carry0, U, np.repeat(theta[:, None], N, axis=1)))
    ny = len(plant.output_names)
    X = np.hstack([plant.initial_state()[:, None], carry[:plant.nx, :-1]])
    return out[:ny], out[ny:ny + nv], out[ny + nv:-1], X, out[-1] > 0.5


def _run_python_loop(plant, sensors, controller, dt, substeps, v_max, U, compiled):
    sense, advance = _sample_function(plant, sensors, None, dt, substeps, v_max)
    if compiled:
        sense, advance = jit.compiled(sense), jit.compiled(advance)
    N = U.shape[1]
    nv = plant.n_v
    theta = plant.parameter_vector()
    x, s, v_prev = plant.initial_state(), sensors.initial_state(), np.zeros(nv)
    ny = len(plant.output_names)
    Y, V = np.empty((ny, N)), np.empty((nv, N))
    MEAS, X = np.empty((sensors.n_meas, N)), np.empty((plant.nx, N))
    F = np.zeros(N, dtype=bool)
    raw_input = controller.reads == RAW
    for k in range(N):
        # sensors first (they do not depend on the new voltage), then the controller, then the plant
        s_next, meas, raw = sense(x, s, v_prev, U[:, k], theta)
        meas = np.asarray(meas).ravel()
        command = controller.step(np.asarray(raw).ravel() if raw_input else meas)
        try:
            v, F[k] = applied_voltage(command, v_max)
        except (TypeError, ValueError):
            raise StudioInputError(f"controller {controller.name!r}: step() returned {command!r}, "
                                   "not a voltage (a number, or one per damper)") from None
        if np.size(v) != nv:
            raise StudioInputError(f"controller {controller.name!r} commanded {np.size(v)} voltage(s), the problem "
                                   f"has {nv} damper(s)")
        # generated C reports its own faults (it applies 0 V itself)
        F[k] |= bool(getattr(controller, "fault_code", 0))
        x_next, y = advance(x, v, U[:, k], theta)
        X[:, k] = x
        Y[:, k], V[:, k], MEAS[:, k] = np.asarray(y).ravel(), v, meas
        x, s, v_prev = np.asarray(x_next).ravel(), np.asarray(s_next).ravel(), v
    return Y, V, MEAS, X, F
