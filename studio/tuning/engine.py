"""The tuning loop: CMA-ES over a search space, candidates evaluated on Dask, stored, resumable.

Why CMA-ES (the ``cmaes`` package, the implementation Optuna's CMA-ES sampler is built on):
the objective is a robust statistic of peaks over a record suite, so it is noisy in its
parameters, not differentiable, and its dozen parameters interact (a weight's gain and corner,
the back-off and the noise weight); CMA-ES needs no gradient, learns those interactions in its
covariance, is invariant to the parameters' scaling, and asks a whole generation at a time,
which is what a Dask cluster evaluates in parallel. ``cmaes`` is small (NumPy only), maintained,
seeded and has an ask/tell interface, which makes the replay below exact.

Resume: every evaluated candidate is stored as ``DIR/candidates/<key>.json``, ``key`` a hash of
the candidate's full settings table, the controller kind, the problem's plant and the training
suite. The optimiser is seeded, so a rerun asks the same candidates in the same order; a stored
candidate is read instead of evaluated, and the run goes on where it stopped (nothing is
evaluated twice).

Generation 0 is the problem's own settings (the start point); then generations of ``population``
candidates until ``budget`` candidates are evaluated.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import studio
from studio.errors import StudioInputError
from studio.problem import Problem
from studio.study.progress import ProgressBar
from studio.tuning.space import SearchSpace
from studio.tuning.evaluate import evaluate_candidate
from studio.tuning.objective import STATISTICS
from studio.tuning.suite import Suite, build_suite, plant_fingerprint
from studio.tuning.tunables import Tunable, as_settings_table, start_values, tunable, tuned_table

#: initial step of CMA-ES in the unit cube
SIGMA0 = 0.25


def suite_payload(s: Suite, problem: Problem) -> dict:
    """What a candidate's evaluation needs of a suite (shipped once to every worker)."""
    v4 = min(s.passive, key=lambda v: abs(v - 0.5 * problem.damper.v_max))
    return {"motions": s.motions, "frontiers": s.frontiers, "noise_seeds": s.noise_seeds,
            "passive4_drift": [m["peak_drift_cm"] for m in s.passive[v4]]}


def candidate_key(t: Tunable, problem: Problem, values: dict, suite_fp: str, stat: str) -> str:
    table = as_settings_table(t, problem, values)
    text = json.dumps([t.kind, table, plant_fingerprint(problem), suite_fp, stat], sort_keys=True,
                      default=lambda x: f"{x:.12g}" if isinstance(x, float) else str(x))
    return hashlib.sha256(text.encode()).hexdigest()[:24]


class CandidateStore:
    """``DIR/candidates/<key>.json``, written atomically."""

    def __init__(self, out_dir: str | Path):
        self.dir = Path(out_dir) / "candidates"
        self.dir.mkdir(parents=True, exist_ok=True)

    def read(self, key: str) -> dict | None:
        try:
            rec = json.loads((self.dir / f"{key}.json").read_text())
        except (OSError, ValueError):
            return None
        return rec if rec.get("key") == key else None

    def write(self, rec: dict) -> None:
        tmp = self.dir / f".{rec['key']}.{os.getpid()}.tmp"
        tmp.write_text(json.dumps(rec, sort_keys=True, default=_json_default))
        os.replace(tmp, self.dir / f"{rec['key']}.json")

    def __len__(self) -> int:
        return sum(1 for p in self.dir.glob("*.json"))


def _json_default(x):
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (tuple, Path)):
        return list(x) if isinstance(x, tuple) else str(x)
    raise TypeError(f"not JSON: {type(x).__name__}")


def _clean(values: dict) -> dict:
    return {k: (float(v) if isinstance(v, (float, np.floating)) else v) for k, v in values.items()}


@dataclass
class TuningResult:
    """A finished (or resumed) tuning: every candidate in evaluation order, the best, the files."""

    kind: str
    history: list[dict]
    best: dict
    start: dict
    evaluated: int
    reused: int
    seconds: float
    cpu_seconds: float
    train: Suite
    table: dict
    files: dict[str, Path] = field(default_factory=dict)
    validation: dict = field(default_factory=dict)


def _evaluate_all(todo, kind, problem, payload, stat, client, bar):
    """Evaluate ``[(i, values)]``: on ``client`` if given, else here; results by index."""
    out = {}
    if client is None:
        for i, values in todo:
            out[i] = evaluate_candidate(kind, problem, values, payload, stat)
            if bar is not None:
                bar.update(1)
        return out
    from dask.distributed import as_completed

    futures = {client.submit(evaluate_candidate, kind, problem, values, payload, stat, pure=False): i
               for i, values in todo}
    for fut in as_completed(list(futures)):
        out[futures[fut]] = fut.result()
        if bar is not None:
            bar.update(1)
    return out


def tune(kind: str, problem: Problem | None = None, train: Suite | str | None = None, budget: int = 200,
         out_dir: str | Path = "tune", seed: int = 0, population: int | None = None, statistic: str = "median+q80",
         workers: int | None = None, scheduler: str | None = None, client=None, progress: bool = True,
         fixed=()) -> TuningResult:
    """Tune controller ``kind`` (``lpv``, ``clipped_optimal``, ``nmpc``) on a training suite.

    Parameters
    ----------
    kind : the controller (:data:`studio.tuning.tunables.TUNABLES`)
    problem : default the paper's testbed; the start point is its ``[design.<kind>]`` table
    train : a :class:`~studio.tuning.suite.Suite` or its spec (default
        :data:`~studio.tuning.suite.TRAIN_SPEC`)
    budget : candidates to evaluate in all (the start point included)
    out_dir : the store (``candidates/``), ``history.csv``, ``convergence.png``, ``tuning.json``
    seed : seed of CMA-ES (the same seed resumes the same run)
    population : candidates per generation (default CMA-ES's ``4 + 3 ln d``)
    statistic : one of :data:`~studio.tuning.objective.STATISTICS`
    workers : local Dask workers (``0``: evaluate in this process); ``scheduler`` a Dask address
    client : an existing Dask client (not closed here)
    fixed : names of search-space parameters held at the problem's own values (the others are
        searched), e.g. ``("voltage_law",)`` to tune the weights of one law
    """
    from cmaes import CMA

    from studio.problem import default_problem
    from studio.study.execute import connect
    from studio.tuning.figures import convergence_figure

    t0, c0 = time.perf_counter(), time.process_time()
    problem = problem if problem is not None else default_problem()
    t = tunable(kind)
    if statistic not in STATISTICS:
        raise StudioInputError(f"studio tune: unknown statistic {statistic!r}; known: {', '.join(STATISTICS)}")
    if isinstance(budget, bool) or not isinstance(budget, int) or budget < 1:
        raise StudioInputError(f"studio tune: budget must be a positive integer, got {budget!r}")
    from studio.tuning.suite import TRAIN_SPEC

    train = train if isinstance(train, Suite) else build_suite(problem, train or TRAIN_SPEC, "--train")
    out = Path(out_dir)
    store = CandidateStore(out)
    payload = suite_payload(train, problem)
    start = start_values(t, problem)
    space = free_space(t, fixed)
    held = {name: start[name] for name in fixed if name in start}
    u0 = np.clip(space.encode(start), 1e-3, 1 - 1e-3)
    pop = population or 4 + int(3 * math.log(space.dimension))
    opt = CMA(mean=u0, sigma=SIGMA0, bounds=np.tile([0.0, 1.0], (space.dimension, 1)), seed=seed,
              population_size=pop)
    bar = ProgressBar(budget, 0, label=f"tune {t.kind}", unit="candidates") if progress else None
    own = None
    history: list[dict] = []
    evaluated = reused = 0
    cpu_workers = 0.0
    try:
        if client is None and workers != 0:
            client, own = connect(scheduler, workers)
            own = (client, own)
        if client is not None:
            payload = client.scatter(payload, broadcast=True)
        generation = 0
        while len(history) < budget:
            if generation == 0:
                asked = [None]
                values_list = [_clean(start)]
            else:
                n = min(pop, budget - len(history))
                asked = [opt.ask() for _ in range(pop)]
                values_list = [_clean({**held, **space.decode(u)}) for u in asked][:n]
            keys = [candidate_key(t, problem, v, train.fingerprint, statistic) for v in values_list]
            recs: dict[int, dict] = {}
            todo = []
            for i, (k, v) in enumerate(zip(keys, values_list)):
                rec = store.read(k)
                if rec is not None:
                    recs[i] = rec
                    reused += 1
                    if bar is not None:
                        bar.update(1)
                else:
                    todo.append((i, v))
            for i, res in _evaluate_all(todo, t.kind, problem, payload, statistic, client, bar).items():
                rec = {"key": keys[i], "generation": generation, "index": i, **res,
                       "table": as_settings_table(t, problem, values_list[i]), "studio_version": studio.__version__}
                store.write(rec)
                recs[i] = rec
                evaluated += 1
                cpu_workers += float(res.get("cpu_seconds", 0.0))
            for i in range(len(values_list)):
                history.append({**recs[i], "generation": generation, "index": i})
            if generation > 0 and len(values_list) == pop:
                opt.tell([(asked[i], float(recs[i]["objective"])) for i in range(pop)])
            generation += 1
            convergence_figure(history, out / "convergence.png", title=f"tune {t.kind}: {train.n_cases} cases, "
                                                                         f"statistic {statistic}")
    finally:
        if bar is not None:
            bar.close()
        if own is not None:
            own[0].close()
            if own[1] is not None:
                own[1].close()
    best = min(history, key=lambda r: (float(r["objective"]), r["generation"], r["index"]))
    seconds = time.perf_counter() - t0
    cpu = time.process_time() - c0 + (cpu_workers if client is not None else 0.0)
    result = TuningResult(t.kind, history, best, history[0], evaluated, reused, seconds, cpu, train,
                          tuned_table(t, problem, best["values"]))
    result.files = write_outputs(result, out, statistic)
    return result


def free_space(t, fixed) -> SearchSpace:
    """``t``'s search space without the ``fixed`` parameters; a clear error naming an unknown one
    or a space with nothing left to search."""
    fixed = tuple(fixed)
    unknown = [name for name in fixed if name not in t.space.names]
    if unknown:
        raise StudioInputError(f"studio tune {t.kind}: --fix names {unknown[0]!r}, which is not one of its free "
                               f"choices ({', '.join(t.space.names)})")
    space = t.space.without(*fixed)
    if space.dimension == 0:
        raise StudioInputError(f"studio tune {t.kind}: --fix holds every free choice; nothing is left to tune")
    return space


def write_outputs(result: TuningResult, out: Path, statistic: str) -> dict[str, Path]:
    """``history.csv`` (one row per candidate) and ``tuning.json`` (the summary)."""
    import csv

    files = {"history_csv": out / "history.csv", "tuning_json": out / "tuning.json",
             "convergence_png": out / "convergence.png"}
    cols = ["generation", "index", "key", "status", "objective", "feasible", "median_ratio", "q80_ratio",
            "share_better", "worst_ratio", "median_drift_cm", "seconds"]
    with open(files["history_csv"], "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols + list(result.history[0]["values"]))
        for r in result.history:
            w.writerow([r.get(c, "") for c in cols] + [r["values"].get(k, "") for k in result.history[0]["values"]])
    summary = {"kind": result.kind, "statistic": statistic, "candidates": len(result.history),
               "evaluated": result.evaluated, "reused": result.reused, "seconds": result.seconds,
               "cpu_seconds": result.cpu_seconds, "train_suite": result.train.spec.text,
               "train_cases": result.train.n_cases, "best": _figures(result.best), "start": _figures(result.start),
               "table": result.table, "validation": result.validation}
    files["tuning_json"].write_text(json.dumps(summary, indent=2, sort_keys=True, default=_json_default))
    return files


def _figures(rec: dict) -> dict:
    keys = ("key", "status", "objective", "feasible", "median_ratio", "q80_ratio", "share_better", "worst_ratio",
            "median_acc2_cm_s2", "median_drift_cm", "median_drift_vs_passive4", "certificate", "values")
    return {k: rec.get(k) for k in keys}

