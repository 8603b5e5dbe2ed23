"""Running cases: one case -> one row of metrics; a batch of cases -> rows (the Dask task).
A bound case (:class:`~studio.study.cases.BoundTask`) runs the clairvoyant bound instead.

A batch carries everything its cases need (the problem, the records, the resolved controllers),
so a worker needs only the installed package. Controllers are designed for the nominal problem
(the designer does not know the true plant); the simulated plant is the perturbed one.
"""

from __future__ import annotations

import dataclasses
import os
import socket
import threading
import time

import numpy as np

from studio.bound import BoundSettings, TranscriptionSettings, semi_active_bound
from studio.controllers.base import CasadiController, Controller
from studio.controllers.registry import resolve
from studio.errors import StudioError
from studio.excitation import GroundMotion, ShakerLimits, check_shaker
from studio.metrics import METRICS, OPTIONAL_METRICS, flat_floor_columns, floor_metrics
from studio.problem import Problem
from studio.simulation.batch import BatchCase, simulate_batch
from studio.simulation.case import case_checks, prepare_motion, run_case
from studio.simulation.simulate import SimulationResult
from studio.simulation.variants import apply_variant, variant_plant
from studio.study.cases import BoundTask, StudyCase

#: columns a bound row adds to the metrics (NaN in the rows of controllers)
BOUND_COLUMNS = ("bound_drift_limit_cm", "bound_solver_cm_s2", "bound_replay_gap_pct", "bound_ipopt_iterations",
                 "bound_solves", "bound_warm_start_v", "bound_seconds")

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


def check_columns(case_row_: dict) -> dict:
    """The :data:`studio.simulation.case.CHECKS` flags of a case as flat study columns:
    ``controller_faults`` (int, -1 when the case did not run), booleans (``rate_bound_exceeded``
    None without a rate bound), ``shaker_exceeded`` and ``warnings`` as text (comma- and
    semicolon-separated)."""
    return {"controller_faults": int(case_row_.get("controller_faults", -1)),
            "stroke_exceeded": bool(case_row_.get("stroke_exceeded", False)),
            "shaker_exceeded": ",".join(case_row_.get("shaker_exceeded", [])),
            "pga_played_ratio": float(case_row_.get("pga_played_ratio", float("nan"))),
            "pga_shortfall": bool(case_row_.get("pga_shortfall", False)),
            "rate_bound_exceeded": case_row_.get("rate_bound_exceeded"),
            "warnings": "; ".join(case_row_.get("warnings", []))}


def run_study_case(problem: Problem, motion: GroundMotion, case: StudyCase, controller: Controller) -> dict:
    """Simulate one case of a study and return its row (identifying columns, metrics, the
    per-level and per-damper columns ``<metric>[<level>]``, status, timing).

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
        finite = all(np.isfinite(v) for k, v in metrics.items() if k not in OPTIONAL_METRICS)
        row.update(metrics)
        row.update(check_columns(run.row))
        row.update(flat_floor_columns(run.row))
        t = run.result.time
        row.update(status="ok" if finite else "diverged", error="" if finite else "non-finite response",
                   controller_name=controller.kind, duration_s=float(t[-1]) if t.size else 0.0)
    except StudioError as exc:
        row.update({k: float("nan") for k in METRICS})
        row.update(check_columns({}))
        row.update(status="error", error=f"{type(exc).__name__}: {exc}", controller_name=controller.kind,
                   duration_s=float("nan"))
    row["wall_s"] = time.perf_counter() - t0
    return row


def run_bound_case(problem: Problem, motion: GroundMotion, case: StudyCase, task: BoundTask,
                   reference: Controller) -> dict:
    """The bound of one case: the ``drift_of`` controller is simulated first exactly as its own
    case (same perturbed plant, same noise), its peak base drift is the limit, and
    :func:`~studio.bound.semi_active_bound` solves on the same perturbed plant. The row's
    metrics are those of the replayed optimal voltage; a solver failure gives ``status = "error"``."""
    row = case_row(case)
    t0 = time.perf_counter()
    try:
        ref_row = run_study_case(problem, motion, dataclasses.replace(case, controller=task.drift_of), reference)
        if ref_row["status"] != "ok":
            raise StudioError(f"the drift reference {task.drift_of} failed on this case: {ref_row['error']}")
        variant, damper_params = apply_variant(problem, case.variant)
        perturbed = variant.with_damper(case.variant.damper_model, **damper_params)
        settings = BoundSettings(TranscriptionSettings(task.objective, task.substeps, task.delta_m_s))
        result = semi_active_bound(perturbed, motion, case.pga_g, drift_cm=ref_row["peak_drift_cm"],
                                   time_scale=case.time_scale, settings=settings)
        row.update(result.metrics)
        row.update(check_columns(result.checks))
        row.update(flat_floor_columns(floor_metrics(result.replay)))
        row.update(status="ok", error="", controller_name="bound",
                   duration_s=float(result.time[-1]) if result.time.size else 0.0,
                   bound_drift_limit_cm=result.drift_limit_cm, bound_solver_cm_s2=result.solver_cm_s2,
                   bound_replay_gap_pct=result.replay_gap_pct, bound_ipopt_iterations=result.ipopt_iterations,
                   bound_solves=result.solves, bound_warm_start_v=result.warm_start_voltage_v,
                   bound_seconds=result.seconds)
    except StudioError as exc:
        row.update({k: float("nan") for k in (*METRICS, *BOUND_COLUMNS)})
        row.update(check_columns({}))
        row.update(status="error", error=f"{type(exc).__name__}: {exc}", controller_name="bound",
                   duration_s=float("nan"))
    row["wall_s"] = time.perf_counter() - t0
    return row


def run_batch(problem: Problem, motions: dict[str, GroundMotion], cases: list[StudyCase],
              setups: dict[str, Controller | BoundTask | str], token: str = "") -> list[dict]:
    """Run ``cases`` and return their rows in order (the unit of work of a Dask task).

    ``setups[label]`` is the controller resolved on the client, or, when that could not be
    shipped (not picklable), its spec string: then the worker resolves it, once per thread.
    ``token`` identifies the study run that computed the rows (stored with them). A bound case's
    entry is its :class:`~studio.study.cases.BoundTask`; ``setups`` then holds its ``drift_of``
    controller too. Cases whose controller is compiled into the loop (and has no scheduling
    check, which needs the time history) run together through
    :func:`studio.simulation.batch.simulate_batch`, one compiled call per controller family.
    """
    where = f"{socket.gethostname()}:{os.getpid()}"
    resolved = {}
    for case in cases:
        setup = setups[case.controller]
        resolved[case.controller] = _resolved(setup, problem) if isinstance(setup, str) else setup
    batched = [c for c in cases if isinstance(resolved[c.controller], CasadiController)
               and getattr(resolved[c.controller], "scheduling", None) is None]
    done = {c.case_id: r for c, r in zip(batched, _run_compiled_cases(problem, motions, batched, resolved))}
    rows = []
    for case in cases:
        setup = resolved[case.controller]
        row = done.get(case.case_id)
        if row is None and isinstance(setup, BoundTask):
            reference = setups[setup.drift_of]
            if isinstance(reference, str):
                reference = _resolved(reference, problem)
            row = run_bound_case(problem, motions[case.record], case, setup, reference)
        elif row is None:
            row = run_study_case(problem, motions[case.record], case, setup)
        row["worker"] = where
        row["run_token"] = token
        rows.append(row)
    return rows


def _run_compiled_cases(problem: Problem, motions: dict[str, GroundMotion], cases: list[StudyCase],
                        resolved: dict[str, Controller]) -> list[dict]:
    """The rows of :func:`run_study_case` for compiled controllers, through one batched roll-out."""
    if not cases:
        return []
    t0 = time.perf_counter()
    dt = problem.sensors.dt
    fingerprint = problem.fingerprint()
    prepared, batch = {}, []
    for case in cases:
        ctl = resolved[case.controller]
        pkey = (fingerprint, repr(case.variant), ctl.damper)
        if pkey not in _PLANTS:  # a worker builds each plant variant once, whatever the batch
            _PLANTS[pkey] = variant_plant(problem, case.variant, damper=ctl.damper)
        mkey = (case.record, case.pga_g, case.time_scale)
        if mkey not in prepared:
            prepared[mkey] = prepare_motion(problem, motions[case.record], case.pga_g, case.time_scale)
        batch.append(BatchCase(prepared[mkey], ctl, plant=_PLANTS[pkey], noise_seed=case.noise_seed))
    try:
        metrics = simulate_batch(problem, batch, per_floor=True)
        error = ""
    except StudioError as exc:
        metrics, error = [{k: float("nan") for k in METRICS} for _ in cases], f"{type(exc).__name__}: {exc}"
    wall = (time.perf_counter() - t0) / len(cases)
    limits = ShakerLimits(**problem.shaker) if problem.shaker else ShakerLimits()
    rows = []
    for case, m, b in zip(cases, metrics, batch):
        row = case_row(case)
        row.update({k: m[k] for k in METRICS})
        ctl = resolved[case.controller]
        if error:
            row.update(check_columns({}))
            row.update(status="error", error=error, controller_name=ctl.kind, duration_s=float("nan"), wall_s=wall)
            rows.append(row)
            continue
        n = int(m["samples"])
        # the checks of run_case, from the batch's counts (a run without its time histories)
        summary = SimulationResult(np.arange(n) * dt, np.zeros(0), {}, np.zeros(0), np.zeros((0, 0)),
                                   np.zeros((0, 0)), ctl.name, dt=dt, info={"controller_faults": m["controller_faults"]})
        shaker = check_shaker(b.motion, limits)
        case_row_ = {"pga_g": case.pga_g, "time_scale": case.time_scale, **row,
                     "shaker_exceeded": list(shaker.exceeded)}
        case_row_.update(case_checks(problem, ctl, b.motion, summary, case_row_, shaker,
                                     damper_peaks=m["damper_peak_disp_m"]))
        row.update(check_columns(case_row_))
        row.update(flat_floor_columns(m))
        finite = all(np.isfinite(row[k]) for k in METRICS if k not in OPTIONAL_METRICS)
        row.update(status="ok" if finite else "diverged", error="" if finite else "non-finite response",
                   controller_name=ctl.kind, duration_s=(n - 1) * dt, wall_s=wall)
        rows.append(row)
    return rows
