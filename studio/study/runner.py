"""Running cases: one case -> one row of metrics; a batch of cases -> rows (the Dask task).

A batch carries everything its cases need (the problem, the records, the resolved controllers),
so a worker needs only the installed package. Controllers are designed for the nominal problem
(the designer does not know the true plant); the simulated plant is the perturbed one.
"""

from __future__ import annotations

import os
import socket
import threading
import time

import numpy as np

from studio.controllers.base import CasadiController, Controller
from studio.controllers.registry import resolve
from studio.errors import StudioError
from studio.excitation import GroundMotion
from studio.metrics import METRICS
from studio.problem import Problem
from studio.simulation.batch import BatchCase, simulate_batch
from studio.simulation.case import prepare_motion, run_case
from studio.simulation.variants import variant_plant
from studio.study.cases import StudyCase

_local = threading.local()
_PLANTS: dict[tuple, object] = {}


def _resolved(spec: str, problem: Problem) -> Controller:
    """``resolve`` once per thread (controllers keep state while they run)."""
    cache = getattr(_local, "setups", None)
    if cache is None:
        cache = _local.setups = {}
    key = (spec, problem.fingerprint())
    if key not in cache:
        cache[key] = resolve(spec, problem)
    return cache[key]


def case_row(case: StudyCase) -> dict:
    """The identifying columns of a case's row."""
    row = {"case_id": case.case_id, "key": case.key, "record": case.record, "pga_g": case.pga_g,
           "time_scale": case.time_scale, "controller": case.controller, "sample": case.sample,
           "noise_seed": case.noise_seed}
    row.update(case.variant.columns())
    return row


def run_study_case(problem: Problem, motion: GroundMotion, case: StudyCase, controller: Controller) -> dict:
    """Simulate one case of a study and return its row (identifying columns, metrics, status, timing).

    ``motion`` is the raw record; :func:`studio.simulation.run_case` scales it to the case's PGA
    (g), plays it ``time_scale`` times faster and runs ``controller`` on the case's plant variant.
    A :class:`~studio.errors.StudioError` (e.g. a solver failure inside a controller) gives a row
    with ``status = "error"`` and the message; other exceptions propagate.
    """
    row = case_row(case)
    t0 = time.perf_counter()
    try:
        plant = variant_plant(problem, case.variant, damper=controller.damper)
        run = run_case(problem, motion, case.pga_g, controller, time_scale=case.time_scale,
                       noise_seed=case.noise_seed, plant=plant)
        metrics = run.metrics
        finite = all(np.isfinite(v) for v in metrics.values())
        row.update(metrics)
        t = run.result.time
        row.update(status="ok" if finite else "diverged", error="" if finite else "non-finite response",
                   controller_name=controller.kind, duration_s=float(t[-1]) if t.size else 0.0)
    except StudioError as exc:
        row.update({k: float("nan") for k in METRICS})
        row.update(status="error", error=f"{type(exc).__name__}: {exc}", controller_name=controller.kind,
                   duration_s=float("nan"))
    row["wall_s"] = time.perf_counter() - t0
    return row


def run_batch(problem: Problem, motions: dict[str, GroundMotion], cases: list[StudyCase],
              setups: dict[str, Controller | str], token: str = "") -> list[dict]:
    """Run ``cases`` and return their rows in order (the unit of work of a Dask task).

    ``setups[label]`` is the controller resolved on the client, or, when that could not be
    shipped (not picklable), its spec string: then the worker resolves it, once per thread.
    ``token`` identifies the study run that computed the rows (stored with them). Cases whose
    controller is compiled into the loop run together through
    :func:`studio.simulation.batch.simulate_batch` (one compiled call per controller family);
    the others one by one.
    """
    where = f"{socket.gethostname()}:{os.getpid()}"
    resolved = {}
    for case in cases:
        setup = setups[case.controller]
        resolved[case.controller] = _resolved(setup, problem) if isinstance(setup, str) else setup
    compiled = [c for c in cases if isinstance(resolved[c.controller], CasadiController)]
    rows = {c.case_id: r for c, r in zip(compiled, _run_compiled_cases(problem, motions, compiled, resolved))}
    out = []
    for case in cases:
        row = rows.get(case.case_id)
        if row is None:
            row = run_study_case(problem, motions[case.record], case, resolved[case.controller])
        row["worker"] = where
        row["run_token"] = token
        out.append(row)
    return out


def _run_compiled_cases(problem: Problem, motions: dict[str, GroundMotion], cases: list[StudyCase],
                        resolved: dict[str, Controller]) -> list[dict]:
    """The rows of :func:`run_study_case` for compiled controllers, through one batched roll-out."""
    if not cases:
        return []
    t0 = time.perf_counter()
    dt = problem.sensors.dt
    plants, prepared, batch = {}, {}, []
    for case in cases:
        ctl = resolved[case.controller]
        pkey = (problem.fingerprint(), repr(case.variant), ctl.damper)
        if pkey not in plants:
            if pkey not in _PLANTS:  # a worker builds each plant variant once, whatever the batch
                _PLANTS[pkey] = variant_plant(problem, case.variant, damper=ctl.damper)
            plants[pkey] = _PLANTS[pkey]
        mkey = (case.record, case.pga_g, case.time_scale)
        if mkey not in prepared:
            m = prepare_motion(problem, motions[case.record], case.pga_g, case.time_scale)
            prepared[mkey] = m.resampled(dt) if abs(m.dt - dt) > 1e-12 else m
        batch.append(BatchCase(prepared[mkey], ctl, plant=plants[pkey], noise_seed=case.noise_seed))
    try:
        metrics = simulate_batch(problem, batch)
        errors = [""] * len(cases)
    except StudioError as exc:
        metrics = [{k: float("nan") for k in METRICS} for _ in cases]
        errors = [f"{type(exc).__name__}: {exc}"] * len(cases)
    wall = (time.perf_counter() - t0) / len(cases)
    rows = []
    for case, m, err, b in zip(cases, metrics, errors, batch):
        row = case_row(case)
        row.update(m)
        finite = all(np.isfinite(v) for v in m.values())
        n = b.motion.n
        row.update(status="error" if err else ("ok" if finite else "diverged"),
                   error=err or ("" if finite else "non-finite response"),
                   controller_name=resolved[case.controller].kind, duration_s=(n - 1) * dt if not err else float("nan"),
                   wall_s=wall)
        rows.append(row)
    return rows
