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
closed loop as :func:`simulate` (``tests/test_batch.py`` compares the metrics); metrics come
from :func:`studio.metrics.case_metrics_from_stats`, the same definitions as
:func:`studio.metrics.case_metrics`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from studio import jit
from studio.controllers.base import CasadiController, Controller
from studio.controllers.parametric import parametric
from studio.errors import StudioInputError
from studio.metrics import case_metrics_from_stats
from studio.models.plant import CoupledPlant
from studio.models.sensors import N_RAW, SensorModel
from studio.problem import Problem
from studio.simulation.simulate import _plant_signature, _sample_function, build_plant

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


_LOOPS: dict[tuple, object] = {}


def _loop(plant: CoupledPlant, sensors: SensorModel, controller: CasadiController, dt: float, substeps: int,
          v_max: float):
    key = (_plant_signature(plant), getattr(controller, "family", None) or id(controller.step_function),
           sensors.spec, dt, substeps, v_max)
    if key not in _LOOPS:
        F = _sample_function(plant, sensors, controller, dt, substeps, v_max)
        _LOOPS[key] = (controller.step_function, jit.batch_rollout(F))
    return _LOOPS[key][1]


def _inputs(motion: "GroundMotion", dt: float, sensors: SensorModel, noise_seed: int | None) -> np.ndarray:
    """``U`` of the sample function, one row per sample: ``[ag_k, ag_k+1, noise(4)]``."""
    m = motion.resampled(dt) if abs(motion.dt - dt) > 1e-12 else motion
    ag = np.asarray(m.acc, dtype=float)
    U = np.zeros((ag.size, 2 + N_RAW))
    U[:, 0] = ag
    U[:-1, 1], U[-1, 1] = ag[1:], ag[-1]
    if noise_seed is not None:
        U[:, 2:] = np.random.default_rng(noise_seed).standard_normal((N_RAW, ag.size)).T * sensors.noise_std()
    return U


def simulate_batch(problem: Problem, cases: list[BatchCase], substeps: int | None = None) -> list[dict[str, float]]:
    """The metrics (:data:`studio.metrics.METRICS`) of every case, in order, each with
    ``samples`` and ``controller_faults`` (samples whose command was not finite) beside them.

    Cases whose controller is not a :class:`~studio.controllers.base.CasadiController` (Python
    controllers, generated C) cannot be compiled into the loop: a :class:`StudioInputError`
    says so (run them with :func:`studio.simulation.simulate`).
    """
    sensors = SensorModel(problem.sensors)
    dt, v_max = problem.sensors.dt, problem.damper.v_max
    substeps = substeps or problem.simulation.substeps
    groups: dict[int, list[int]] = {}
    prepared = []
    for i, case in enumerate(cases):
        ctl = parametric(case.controller)
        if not isinstance(ctl, CasadiController):
            raise StudioInputError(f"simulate_batch: controller {case.controller.name!r} is not compiled into the "
                                   "loop (a Python or generated-C controller); simulate it with studio.simulate")
        plant = case.plant if case.plant is not None else build_plant(problem, damper=ctl.damper)
        run = _loop(plant, sensors, ctl, dt, substeps, v_max)
        groups.setdefault(id(run), []).append(i)
        prepared.append((ctl, plant, run))
    results: list[dict | None] = [None] * len(cases)
    s0 = sensors.initial_state()
    for idx in groups.values():
        run = prepared[idx[0]][2]
        Us = [_inputs(cases[i].motion, dt, sensors, cases[i].noise_seed) for i in idx]
        offsets = np.concatenate([[0], np.cumsum([U.shape[0] for U in Us])])
        carry0 = np.stack([np.concatenate([p.initial_state(), s0, c.x0, [0.0]])
                           for c, p, _ in (prepared[i] for i in idx)])
        P = np.stack([np.concatenate([p.parameter_vector(), getattr(c, "parameters", np.zeros(0))])
                      for c, p, _ in (prepared[i] for i in idx)])
        stats, _ = run(offsets, carry0, np.concatenate(Us), P)
        for j, i in enumerate(idx):
            plant = prepared[i][1]
            ag = Us[j][:, 0]
            results[i] = case_metrics_from_stats(plant.output_names, stats[j], Us[j].shape[0], ag)
            # beside the metrics: the samples and the samples with a non-finite command (0 V applied)
            results[i]["samples"] = int(Us[j].shape[0])
            results[i]["controller_faults"] = int(round(stats[j][1][-1]))
    return results
