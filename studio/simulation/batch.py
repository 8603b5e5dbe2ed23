"""Many closed-loop cases per compiled call: records, plant samples and controllers of a family.

:func:`simulate` runs one case and keeps its time histories; studies and tuning need thousands
of cases and only their metrics. :func:`simulate_batch` groups the cases by compiled closed loop
(plant structure, sensors, controller *family*), and rolls each group through one call of a
compiled C driver (:func:`studio.jit.batch_rollout`) that loops over the cases and keeps, per
output channel, the peak, the sum and the sum of squares: no Python per sample or per case, no
time histories in memory. Each case has its own ground motion (any length), its own plant
parameters (a :class:`~studio.simulation.variants.PlantVariant` is just another parameter
vector) and its own controller numbers: LPV and passive controllers are run through their
parametric twins (:mod:`studio.controllers.parametric`), so a family of designs (every
candidate of a tuning, every voltage of a passive sweep) is compiled once.

The sample function is :mod:`studio.simulation.simulate`'s, so a batched case is the same
closed loop as :func:`simulate` (``tests/test_simulation_batch.py`` compares the metrics); the
summarised series add the displacements, shears and powers the metrics need, and the metrics
come from :func:`studio.metrics.case_metrics_from_summaries`, the same definitions as
:func:`studio.metrics.case_metrics` and :func:`studio.metrics.floor_metrics`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

import casadi as ca

from studio import jit
from studio.controllers.base import CasadiController, Controller
from studio.controllers.parametric import parametric
from studio.errors import StudioInputError
from studio.parallel import count_from_env
from studio.metrics import SUMMARY_SERIES, case_metrics_from_summaries
from studio.models.plant import CoupledPlant
from studio.models.sensors import SensorModel
from studio.problem import Problem
from studio.simulation.simulate import _check_commands, _plant_signature, _sample_function, build_plant, check_resolved

if TYPE_CHECKING:
    from studio.excitation import GroundMotion


@dataclass
class BatchCase:
    """One case of a batch: a table motion (already scaled and time-scaled), a controller, the
    plant it meets (default: the problem's, without damper for ``without``) and the seed of its
    sensor noise (``None``: none)."""

    motion: "GroundMotion"
    controller: Controller
    plant: CoupledPlant | None = None
    noise_seed: int | None = None
    tag: dict = field(default_factory=dict)


_LOOPS: dict[tuple, tuple] = {}


def summary_names(plant: CoupledPlant, damper_names) -> list[str]:
    """The series a batched case summarises, in the order of :func:`_summarised`'s output."""
    return (list(plant.output_names) + [f"voltage[{d}]" for d in damper_names]
            + [f"disp_{x}" for x in plant.structure.levels] + [f"stroke[{d}]" for d in damper_names]
            + list(SUMMARY_SERIES) + ["command_faults"])


def _summarised(F: ca.Function, plant: CoupledPlant, problem: Problem) -> ca.Function:
    """``(carry, [u; v_ground], theta) -> (carry_next, series)``: the sample function ``F`` with
    the series of :func:`summary_names` as its output (the plant's outputs, the applied voltages,
    the displacements, the shears, the ground damper force, the dampers' and the ground's power
    with the ground velocity ``v_ground`` an extra input; the last: a non-finite command)."""
    carry, u, theta = (ca.SX.sym(nm, F.size1_in(i)) for i, nm in enumerate(("carry", "u", "theta")))
    vg = ca.SX.sym("vg")
    carry_next, out = F(carry, u, theta)
    names = list(plant.output_names)
    idx = {nm: i for i, nm in enumerate(names)}
    ny, nv, n = len(names), plant.n_v, plant.n_dof
    y = out[:ny]
    acc = ca.vertcat(*[y[idx[f"acc_{x}"]] for x in plant.structure.levels])
    inertial = ca.mtimes(ca.DM(np.asarray(problem.structure.mass, dtype=float)), acc)
    base = ca.sum1(inertial)
    story = ca.sum1(inertial[1:]) if n > 1 else ca.SX(0)
    dn = [d.name for d in problem.dampers]
    at_ground = [j for j, d in enumerate(problem.dampers) if d.between is not None and d.between[0] == 0]
    force = [y[idx[f"{d}_force"]] for d in dn]
    vel = [y[idx[f"{d}_velocity"]] for d in dn]
    ground = sum(force[j] for j in (at_ground or range(len(dn))))
    power = sum(f * v for f, v in zip(force, vel))
    q = carry[:n]
    E = np.asarray(plant.structure.damper_selector, dtype=float)
    strokes = [(q[d.between[1] - 1] - (q[d.between[0] - 1] if d.between[0] > 0 else 0.0)) if d.between is not None
               else ca.mtimes(ca.DM(E[j:j + 1, :]), q) for j, d in enumerate(problem.dampers)]
    series = ca.vertcat(y, out[ny:ny + nv], q, *strokes, base, story, ground, power, base * vg, out[out.numel() - 1])
    return ca.Function(f"{F.name()}_summary", [carry, ca.vertcat(u, vg), theta], [carry_next, series],
                       ["carry", "u", "theta"], ["carry_next", "series"])


def _loop(problem: Problem, plant: CoupledPlant, sensors: SensorModel, controller: CasadiController, dt: float,
          substeps: int):
    key = (_plant_signature(plant), getattr(controller, "family", None) or id(controller.step_function),
           controller.inputs, sensors.spec, dt, substeps, tuple(np.ravel(problem.v_max)),
           np.asarray(problem.structure.mass, dtype=float).tobytes(), tuple(d.between for d in problem.dampers))
    if key not in _LOOPS:
        F = _sample_function(plant, sensors, controller, dt, substeps, problem.v_max)
        _LOOPS[key] = (controller.step_function, jit.batch_rollout(_summarised(F, plant, problem)))
    return _LOOPS[key][1]


def _inputs(motion: "GroundMotion", dt: float, sensors: SensorModel, noise_seed: int | None) -> np.ndarray:
    """``U`` of the summarised sample function, one row per sample: ``[ag_k, ag_k+1,
    noise(n_raw), v_ground_k]`` (the noise as :func:`studio.simulation.simulate` draws it, the
    ground velocity by the trapezoidal rule, as :func:`studio.metrics.energy_ratio`)."""
    m = motion.resampled(dt) if abs(motion.dt - dt) > 1e-12 else motion
    ag = np.asarray(m.acc, dtype=float)
    nr = sensors.n_raw
    U = np.zeros((ag.size, 3 + nr))
    U[:, 0] = ag
    U[:-1, 1], U[-1, 1] = ag[1:], ag[-1]
    if noise_seed is not None:
        U[:, 2:2 + nr] = (np.random.default_rng(noise_seed).standard_normal((nr, ag.size))
                          * sensors.noise_std()[:, None]).T
    U[1:, -1] = np.cumsum(0.5 * (ag[1:] + ag[:-1]) * dt)
    return U


def default_threads() -> int:
    """Threads per batched call: ``$STUDIO_THREADS`` (default 1: studies and tunings already run
    one worker per core)."""
    return count_from_env("STUDIO_THREADS", 1, "threads")


def simulate_batch(problem: Problem, cases: list[BatchCase], substeps: int | None = None,
                   per_floor: bool = False, threads: int | None = None) -> list[dict]:
    """The metrics (:data:`studio.metrics.METRICS`) of every case, in order, each with
    ``samples``, ``controller_faults`` (samples whose command was not finite) and
    ``damper_peak_disp_m`` (each damper's peak displacement, m) beside them,
    and with ``per_floor`` the per-level and per-damper arrays (:func:`studio.metrics.floor_metrics`)
    under ``per_floor`` and ``per_damper``.

    Cases whose controller is not a :class:`~studio.controllers.base.CasadiController` (Python
    controllers, generated C) cannot be compiled into the loop: a :class:`StudioInputError`
    says so (run them with :func:`studio.simulation.simulate`).

    ``threads``: threads inside each compiled call (default :func:`default_threads`); each case
    is computed by one thread, so the numbers do not depend on it.
    """
    threads = default_threads() if threads is None else int(threads)
    if threads < 1:
        raise StudioInputError(f"simulate_batch: threads={threads}, at least 1")
    sensors = SensorModel(problem.sensors)
    dt = problem.sensors.dt
    substeps = substeps or problem.simulation.substeps
    groups: dict[int, list[int]] = {}
    prepared = []
    # per call: the problem's own plants (with and without dampers), each plant checked and its
    # numbers taken once, each controller's twin made once (thousands of cases share a few)
    nominal: dict[bool, CoupledPlant] = {}
    plants: dict[int, tuple] = {}
    twins: dict[int, Controller] = {}
    for i, case in enumerate(cases):
        if id(case.controller) not in twins:
            twins[id(case.controller)] = parametric(case.controller)
        ctl = twins[id(case.controller)]
        if not isinstance(ctl, CasadiController):
            raise StudioInputError(f"simulate_batch: controller {case.controller.name!r} is not compiled into the "
                                   "loop (a Python or generated-C controller); simulate it with studio.simulate")
        _check_commands(ctl, problem.n_dampers)
        if case.plant is not None:
            plant = case.plant
        else:
            if ctl.damper not in nominal:
                nominal[ctl.damper] = build_plant(problem, damper=ctl.damper)
            plant = nominal[ctl.damper]
        if id(plant) not in plants:
            if plant.n_v != problem.n_dampers:
                raise StudioInputError(f"simulate_batch: the plant has {plant.n_v} damper(s), the problem "
                                       f"{problem.n_dampers}")
            check_resolved(plant, problem.sensors.sample_rate_hz, plant.substeps_for(substeps), problem.source)
            plants[id(plant)] = (plant.initial_state(), plant.parameter_vector())
        run = _loop(problem, plant, sensors, ctl, dt, substeps)
        groups.setdefault(id(run), []).append(i)
        prepared.append((ctl, plant, run))
    results: list[dict | None] = [None] * len(cases)
    inputs: dict[tuple, np.ndarray] = {}
    for case in cases:
        key = (id(case.motion), case.noise_seed)
        if key not in inputs:
            inputs[key] = _inputs(case.motion, dt, sensors, case.noise_seed)
    s0 = sensors.initial_state()
    st = problem.structure
    dampers = tuple(d.name for d in problem.dampers)
    for idx in groups.values():
        run = prepared[idx[0]][2]
        # cases of one motion and noise seed (the candidates of a tuning, a study's controllers)
        # read the same input rows
        Us = [inputs[(id(cases[i].motion), cases[i].noise_seed)] for i in idx]
        offsets = np.concatenate([[0], np.cumsum([U.shape[0] for U in Us])])
        carry0 = np.stack([np.concatenate([plants[id(p)][0], s0, c.x0, np.zeros(p.n_v)])
                           for c, p, _ in (prepared[i] for i in idx)])
        P = np.stack([np.concatenate([plants[id(p)][1], getattr(c, "parameters", np.zeros(0))])
                      for c, p, _ in (prepared[i] for i in idx)])
        stats, _ = run(offsets, carry0, Us, P, threads=threads)  # each case's inputs in place: no copy
        names = summary_names(prepared[idx[0]][1], dampers)  # one loop: one plant structure
        for j, i in enumerate(idx):
            summ = {nm: stats[j][:, k] for k, nm in enumerate(names)}
            with np.errstate(over="ignore", invalid="ignore"):
                metrics, per = case_metrics_from_summaries(summ, Us[j].shape[0], dt, Us[j][:, 0], st.levels,
                                                           st.stories, dampers)
            # beside the metrics: the samples and the samples with a non-finite command (0 V applied)
            metrics["samples"] = int(Us[j].shape[0])
            metrics["controller_faults"] = int(round(summ["command_faults"][1]))
            metrics["damper_peak_disp_m"] = [float(summ[f"stroke[{d}]"][0]) for d in dampers]
            if per_floor:
                metrics.update(per)
            results[i] = metrics
    return results
