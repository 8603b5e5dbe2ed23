"""Every closed loop of one ``studio reproduce`` run, run once.

The sections of ``reproduce`` ask for overlapping closed loops: the passive sweep, the tables,
the NMPC comparison and the robustness checks all need passive 4 V on El Centro 0.6 g, and the
NMPC section needs every table controller again. :class:`RunCache` resolves each controller spec
once (designed on the design problem) and keeps each case by (record, PGA, spec, plant variant,
noise seed): a second request returns the first run. It counts the loops it ran, the requests it
served from memory and the seconds those would have cost (the first run's time).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from studio.controllers.base import Controller
from studio.controllers.registry import resolve
from studio.problem import Problem
from studio.simulation.case import CaseRun, run_case
from studio.simulation.variants import PlantVariant, variant_plant


@dataclass
class _Entry:
    run: CaseRun
    seconds: float
    cpu_seconds: float
    hits: int = 0


class RunCache:
    """Closed loops of ``problem`` with controllers designed on ``design_problem``.

    Parameters
    ----------
    problem : the problem every closed loop runs on (its own damper is the truth)
    design_problem : the problem the controllers are designed on (default ``problem``)
    """

    def __init__(self, problem: Problem, design_problem: Problem | None = None):
        self.problem = problem
        self.design_problem = design_problem if design_problem is not None else problem
        self._controllers: dict[str, Controller] = {}
        self._runs: dict[tuple, _Entry] = {}
        self._plants: dict[tuple, object] = {}

    @staticmethod
    def _spec_key(spec: str) -> str:
        kind, _, arg = spec.partition(":")
        if kind == "passive" and arg:
            try:
                return "passive:" + ",".join(f"{float(v):g}" for v in arg.split(","))
            except ValueError:
                return spec  # the registry says what is wrong with it
        return spec

    def controller(self, spec: str) -> Controller:
        """The controller of ``spec``, resolved once (on the design problem)."""
        key = self._spec_key(spec)
        if key not in self._controllers:
            self._controllers[key] = resolve(key, self.design_problem)
        return self._controllers[key]

    def add_controller(self, spec: str, controller: Controller) -> None:
        """Use ``controller`` for ``spec`` (e.g. one built with settings the registry does not take)."""
        self._controllers[self._spec_key(spec)] = controller

    def _plant(self, variant: PlantVariant, damper: bool):
        key = (variant, damper)
        if key not in self._plants:
            self._plants[key] = variant_plant(self.problem, variant, damper)
        return self._plants[key]

    def case(self, record: str, pga_g: float, spec: str, variant: PlantVariant | None = None,
             noise_seed: int | None = None, wrap=None) -> CaseRun:
        """The closed loop of ``spec`` on ``record`` at ``pga_g`` (g), on the problem's plant or a
        ``variant`` of it, with seeded sensor noise or none; run on the first request only.

        ``wrap(controller) -> controller`` runs the loop through a wrapper (e.g. one that reports
        progress); the cache key stays the spec's.
        """
        spec = self._spec_key(spec)
        key = self._key(record, pga_g, spec, variant, noise_seed)
        variant = key[3]
        entry = self._runs.get(key)
        if entry is not None:
            entry.hits += 1
            return entry.run
        controller = self.controller(spec)
        plant = self._plant(variant, controller.damper) if variant is not None else None
        t0, c0 = time.perf_counter(), time.process_time()
        run = run_case(self.problem, record, pga_g, wrap(controller) if wrap else controller,
                       noise_seed=noise_seed, plant=plant)
        run.row["controller"] = controller.kind
        run.row["controller_spec"] = spec
        self._runs[key] = _Entry(run, time.perf_counter() - t0, time.process_time() - c0)
        return run

    def put(self, record: str, pga_g: float, spec: str, run: CaseRun, seconds: float, cpu_seconds: float) -> None:
        """Keep a loop of the problem's own plant, without noise, that ran elsewhere (e.g. in a
        worker process) as if it had run here."""
        self._runs[self._key(record, pga_g, spec, None, None)] = _Entry(run, seconds, cpu_seconds)

    def _key(self, record, pga_g, spec, variant, noise_seed) -> tuple:
        variant = variant if variant is not None and not variant.nominal else None
        return (record, round(float(pga_g), 9), self._spec_key(spec), variant, noise_seed)

    def has(self, record: str, pga_g: float, spec: str, variant=None, noise_seed=None) -> bool:
        return self._key(record, pga_g, spec, variant, noise_seed) in self._runs

    def seconds(self, record: str, pga_g: float, spec: str, variant=None, noise_seed=None) -> float:
        """Wall seconds of the loop's one run (``nan`` if it has not run)."""
        entry = self._runs.get(self._key(record, pga_g, spec, variant, noise_seed))
        return entry.seconds if entry is not None else float("nan")

    def stats(self) -> dict:
        """``closed_loops_run``, ``reused`` (requests served from memory), ``seconds_run`` and
        ``seconds_saved`` (wall seconds the reused requests would have cost), and the same in
        CPU seconds of this process (``cpu_seconds_run``, ``cpu_seconds_saved``: steadier on a
        shared machine)."""
        entries = list(self._runs.values())
        return {"closed_loops_run": len(entries), "reused": sum(e.hits for e in entries),
                "seconds_run": round(sum(e.seconds for e in entries), 3),
                "seconds_saved": round(sum(e.hits * e.seconds for e in entries), 3),
                "cpu_seconds_run": round(sum(e.cpu_seconds for e in entries), 3),
                "cpu_seconds_saved": round(sum(e.hits * e.cpu_seconds for e in entries), 3)}
