"""Running a study on Dask: batching, progress, storing, resuming, and the output files.

The client expands the cases, skips the ones already stored in ``DIR/cases/``, groups the rest
into batches (consecutive cases of one record) and submits one task per batch. Each finished
batch's rows are written at once, one file per case, by the client: a study interrupted at any
point resumes with the missing cases only. A worker lost mid-batch is
handled by Dask (the batch runs again elsewhere); a batch that keeps killing workers
(``KilledWorker``) is split into single cases, and a single case that still kills its worker
:data:`SINGLE_ATTEMPTS` times is stored as a failed case. A local cluster (processes, one
thread each) is started when no scheduler address is given.
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import json
import logging
import math
import os
import pickle
import signal
import sys
import threading
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd

from studio import interrupts
from studio.errors import StudioError, StudioInputError
from studio.study.cases import StudyCase, StudyPlan, plan_study
from studio.study.figures import figure_columns, figure_list, figure_png
from studio.metrics import METRICS
from studio.study.progress import ProgressBar
from studio.study.runner import case_row, check_columns, run_batch
from studio.study import workers as workers_module
from studio.study.spec import StudySpec
from studio.study.store import CaseStore
from studio.study.summary import format_summary, summarise, with_benchmark_indices, with_efficiency

#: cases per task never exceed this (so progress, load balance and lost work stay fine-grained)
MAX_BATCH = 32
#: seconds the workers of a local cluster may take to start
WORKER_START_S = 120.0
#: a single case is given up (stored as failed) after this many KilledWorker errors: a case
#: queued on a worker dies with whatever kills it, so one KilledWorker does not convict it
SINGLE_ATTEMPTS = 3


@dataclass
class StudyResult:
    """What :func:`run_study` did and made.

    ``rows`` has one row per case in plan order; ``computed`` cases were simulated by this run,
    ``reused`` were found stored; ``files`` maps an output's name to its path.
    """

    plan: StudyPlan
    out_dir: Path
    rows: pd.DataFrame
    summary: pd.DataFrame
    summary_by_pga: pd.DataFrame
    computed: int
    reused: int
    failed: int
    workers: int
    seconds: float
    timings: dict[str, float] = field(default_factory=dict)
    files: dict[str, Path] = field(default_factory=dict)


def auto_batch_size(n_cases: int, n_workers: int) -> int:
    """About 8 tasks per worker, at most :data:`MAX_BATCH` cases per task."""
    return max(1, min(MAX_BATCH, math.ceil(n_cases / (8 * max(1, n_workers)))))


def make_batches(cases: list[StudyCase], batch_size: int) -> list[list[StudyCase]]:
    """Consecutive chunks of at most ``batch_size`` cases, never mixing records."""
    batches: list[list[StudyCase]] = []
    for c in cases:
        if batches and len(batches[-1]) < batch_size and batches[-1][-1].record == c.record:
            batches[-1].append(c)
        else:
            batches.append([c])
    return batches


def _shippable(plan: StudyPlan) -> dict:
    """Resolved controllers that pickle travel with the tasks; others go as spec strings. Bound
    tasks travel as their :class:`~studio.study.cases.BoundTask`."""
    out = {}
    for label, setup in plan.setups.items():
        try:
            pickle.dumps(setup)
            out[label] = setup
        except Exception:  # noqa: BLE001 - any pickling failure: let the worker resolve it
            out[label] = plan.controller_specs[label]
    out.update(plan.bound_tasks)
    return out


def _failed_row(case: StudyCase, message: str, token: str) -> dict:
    row = case_row(case)
    row.update({k: float("nan") for k in METRICS})
    row.update(check_columns({}))
    row.update(status="error", error=message, controller_name="", duration_s=float("nan"), wall_s=float("nan"),
               worker="", run_token=token)
    return row


def _connect(scheduler: str | None, workers: int | None, wait: bool = True):
    from dask.distributed import Client, LocalCluster

    if scheduler:
        if workers:
            raise StudioInputError("--workers applies to the local cluster only; a cluster at --scheduler has its own")
        try:
            return Client(scheduler, timeout="20s"), None
        except (OSError, TimeoutError, ValueError) as exc:
            raise StudioInputError(f"cannot connect to the Dask scheduler at {scheduler!r}: {exc}") from None
    if workers is not None and workers < 1:
        raise StudioInputError(f"workers must be >= 1, got {workers}")
    n = workers or os.cpu_count() or 1
    # A Ctrl-C in a terminal goes to the whole process group. SIGINT is blocked while the
    # cluster starts: its IO thread, and through it every worker process (the mask is inherited
    # across fork and exec, restarts included), keeps it blocked, so only this process sees a
    # Ctrl-C; one that arrives meanwhile is delivered when it is unblocked here.
    blocked = threading.current_thread() is threading.main_thread()
    if blocked:
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    cluster = None
    try:
        try:
            cluster = LocalCluster(n_workers=n if wait else 0, threads_per_worker=1, processes=True,
                                   dashboard_address=":0", silence_logs=logging.ERROR,
                                   preload=[workers_module.PRELOAD])
            client = Client(cluster)
            if not wait:  # the workers start in the background (a client made after this would wait for them)
                cluster.scale(n)
        finally:
            if blocked:
                signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
        return client, cluster
    except KeyboardInterrupt:
        if cluster is not None:
            _close_quietly(None, cluster, interrupted=True)
        raise


class _QuietAfterCtrlC(logging.Filter):
    """Drops Dask's and tornado's records once a Ctrl-C came during the command. The interrupt
    reaches Dask's event-loop thread on its own: there a callback of the interrupted call can
    fail and log a traceback (``distributed.utils.sync``'s ``cancel``, a NameError) before the
    main thread has got to :func:`_close_quietly`; the command then says only its one line."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not interrupts.requested()


#: the loggers that write from Dask's threads during a shutdown (a filter acts on the records
#: created at its own logger, so each is named)
_DASK_LOGGERS = ("distributed", "tornado", "tornado.application", "tornado.general", "asyncio")
for _name in _DASK_LOGGERS:
    logging.getLogger(_name).addFilter(_QuietAfterCtrlC())


def _close_quietly(client, cluster, interrupted: bool = False) -> None:
    """Close the client and the local cluster without the tracebacks and warnings Dask logs when
    it is shut down in the middle of work. After an interrupt the local workers are killed first
    (their cases are lost work, not lost results: the store is the resume state), which makes
    the shutdown take a fraction of a second instead of a graceful drain. Each nanny is told
    first that its worker is meant to go: one that sees its worker die otherwise starts a new one,
    and the close then waits for that start (10 s and more on a loaded machine, then a timeout)."""
    loggers = [logging.getLogger(n) for n in ("distributed", "tornado", "asyncio")]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(logging.CRITICAL)
    if interrupted:
        interrupts.acknowledge()  # an orderly stop: the command line's watchdog is not needed
    try:
        if interrupted and cluster is not None:
            for nanny in list(getattr(cluster, "workers", {}).values()):
                if hasattr(nanny, "close_gracefully"):
                    nanny.close_gracefully()
                pid = getattr(nanny, "pid", None)
                if pid:
                    with contextlib.suppress(OSError):
                        os.kill(pid, signal.SIGKILL)
        if client is not None:
            client.close(timeout=10)
        if cluster is not None:
            cluster.close(timeout=10)
    finally:
        for lg, level in zip(loggers, levels):
            lg.setLevel(level)


def connect(scheduler: str | None = None, workers: int | None = None):
    """``(client, cluster)``: a Dask client of the scheduler at ``scheduler``, or of a local
    cluster of ``workers`` processes (one thread each; default one per core) that the caller
    closes (``cluster`` is ``None`` for a remote scheduler)."""
    return _connect(scheduler, workers)


def _dispatch(client, plan: StudyPlan, todo: list[StudyCase], batch_size: int, store: CaseStore, token: str,
              bar: ProgressBar | None, on_progress, done0: int) -> int:
    from dask.distributed import as_completed
    from distributed import KilledWorker

    setups = _shippable(plan)
    pending: dict[str, list[StudyCase]] = {}
    live: dict[str, object] = {}
    killed: dict[str, int] = {}  # case id -> KilledWorker errors as a single case
    counter = itertools.count()

    def submit(batch):
        motions = {r: plan.records[r] for r in dict.fromkeys(c.record for c in batch)}
        labels = dict.fromkeys(c.controller for c in batch)
        for c in batch:  # a bound task needs the controller whose drift is its limit
            if c.controller in plan.bound_tasks:
                labels[plan.bound_tasks[c.controller].drift_of] = None
        fut = client.submit(run_batch, plan.problem, motions, batch, {k: setups[k] for k in labels}, token,
                            key=f"studio-batch-{token}-{next(counter)}", pure=False)
        pending[fut.key] = batch
        live[fut.key] = fut
        return fut

    # bound cases are long (an IPOPT solve each): one task per case, submitted first
    bound = [[c] for c in todo if c.controller in plan.bound_tasks]
    rest = [c for c in todo if c.controller not in plan.bound_tasks]
    futures = [submit(b) for b in bound + make_batches(rest, batch_size)]
    done, computed, total = done0, 0, len(plan.cases)
    queue = as_completed(futures)
    try:
        for fut in queue:
            batch = pending.pop(fut.key)
            live.pop(fut.key)
            try:
                rows = fut.result()
            except KilledWorker as exc:
                if len(batch) > 1:  # find the culprit: run the cases one by one
                    for c in batch:
                        queue.add(submit([c]))
                    continue
                cid = batch[0].case_id
                killed[cid] = killed.get(cid, 0) + 1
                if killed[cid] < SINGLE_ATTEMPTS:
                    queue.add(submit(batch))
                    continue
                rows = [_failed_row(batch[0], f"KilledWorker: the case killed its worker {killed[cid]} times "
                                              f"({exc})", token)]
            for row in rows:
                computed += store.write(row)
            done += len(rows)
            if bar is not None:
                bar.update(len(rows))
            if on_progress is not None:
                on_progress(done, total)
    finally:
        if pending:
            client.cancel(list(live.values()), force=True)
    return computed


def run_study(spec: StudySpec | StudyPlan, out_dir: str | Path, *, problem=None, scheduler: str | None = None,
              workers: int | None = None, client=None, batch_size: int | None = None, progress: bool = True,
              on_progress: Callable[[int, int], None] | None = None, retry_failed: bool = False) -> StudyResult:
    """Run (or resume) a study and write its tables and figures to ``out_dir``.

    Parameters
    ----------
    spec : a :class:`StudySpec` (expanded here) or an already expanded :class:`StudyPlan`
    out_dir : output directory; its ``cases/`` folder is the resume state
    problem : overrides the spec's problem (ignored for a plan)
    scheduler : address of a Dask scheduler (``tcp://host:8786``); default: a local cluster
    workers : local cluster size (default: the number of cores)
    client : an existing ``dask.distributed.Client`` to use (not closed here)
    batch_size : cases per task (default: the spec's, else :func:`auto_batch_size`)
    progress : draw a progress bar on stderr
    on_progress : called as ``on_progress(done, total)`` after each finished batch
    retry_failed : recompute cases stored with status "error"

    Returns
    -------
    StudyResult

    Files in ``out_dir``: ``cases.csv``, ``cases.parquet`` (one row per case: the metrics, the
    per-level and per-damper columns ``<metric>[<level>]`` and the benchmark indices J1-J9
    against the study's "without" controller), ``summary.csv``
    (per controller), ``summary_by_pga.csv``, ``summary.txt``, ``figures/*.png``,
    ``study.json`` (what was run), and ``cases/<case_id>.json`` (one per finished case).
    """
    t0 = time.perf_counter()
    out = Path(out_dir)
    store = CaseStore(out)
    token = uuid.uuid4().hex[:12]
    timings: dict[str, float] = {}
    computed, n_workers = 0, 0
    own, cluster = client is None, None
    # A fresh folder computes every case: then the local cluster starts first, and its worker
    # processes start (and import the studio) while this process loads the records and plans.
    early = own and not isinstance(spec, StudyPlan) and not store.ids()
    interrupted = True  # until the outputs are written
    try:
        if early:
            t = time.perf_counter()
            client, cluster = _connect(scheduler, workers, wait=False)
            timings["cluster_s"] = time.perf_counter() - t
        t1 = time.perf_counter()
        plan = spec if isinstance(spec, StudyPlan) else plan_study(spec, problem)
        spec = plan.spec
        stored = store.ids()
        if retry_failed:
            for c in plan.cases:
                if c.case_id in stored and (store.read(c.case_id) or {}).get("status") == "error":
                    store.remove(c.case_id)
                    stored.discard(c.case_id)
        todo = [c for c in plan.cases if c.case_id not in stored]
        reused = len(plan.cases) - len(todo)
        timings["plan_s"] = time.perf_counter() - t1
        if todo:
            if client is None:
                t = time.perf_counter()
                client, cluster = _connect(scheduler, workers)
                timings["cluster_s"] = time.perf_counter() - t
            if cluster is not None:
                t = time.perf_counter()
                _wait_for_workers(client, len(cluster.worker_spec))
                timings["workers_s"] = time.perf_counter() - t
            n_workers = len(client.scheduler_info()["workers"])
            bs = batch_size or spec.batch_size or auto_batch_size(len(todo), n_workers)
            bar = ProgressBar(len(plan.cases), reused, label=f"study {spec.name}") if progress else None
            t2 = time.perf_counter()
            try:
                computed = _dispatch(client, plan, todo, bs, store, token, bar, on_progress, reused)
            finally:
                if bar is not None:
                    bar.close()
            timings["compute_s"] = time.perf_counter() - t2
        t3 = time.perf_counter()
        result = write_outputs(plan, out, computed=computed, reused=reused, workers=n_workers, client=client,
                               token=token)
        timings.update(result.timings)
        timings["outputs_s"] = time.perf_counter() - t3
        interrupted = False
    finally:
        if own and client is not None:
            t4 = time.perf_counter()
            _close_quietly(client, cluster, interrupted)
            timings["close_s"] = time.perf_counter() - t4
    result.seconds = time.perf_counter() - t0
    result.timings = timings
    _write_manifest(result)
    return result


def _wait_for_workers(client, n: int) -> None:
    """Wait until the local cluster's ``n`` workers have started (a StudioError after
    :data:`WORKER_START_S` s)."""
    try:
        client.wait_for_workers(n, timeout=WORKER_START_S)
    except TimeoutError:
        raise StudioError(f"the local Dask cluster's {n} worker(s) did not start within {WORKER_START_S:g} s") from None


def collect_rows(plan: StudyPlan, store: CaseStore) -> pd.DataFrame:
    """The stored rows of the plan's cases, in plan order."""
    rows, missing = [], []
    for c in plan.cases:
        row = store.read(c.case_id)
        (rows.append(row) if row is not None else missing.append(c.key))
    if missing:
        raise RuntimeError(f"{len(missing)} case(s) of the study are not stored, e.g. {missing[:3]}")
    df = pd.DataFrame(rows)
    first = ["key", "record", "pga_g", "time_scale", "controller", "sample", *METRICS, "status", "error"]
    df = df[[c for c in first if c in df.columns] + [c for c in df.columns if c not in first]]
    if "noise_seed" in df:
        df["noise_seed"] = df["noise_seed"].astype("Int64")
    return df


def write_outputs(plan: StudyPlan, out: Path, computed: int = 0, reused: int = 0, workers: int = 0, client=None,
                  token: str = "") -> StudyResult:
    """Tables, text summary and figures from the stored cases of ``plan``.

    With a Dask ``client`` the figures are drawn by its workers (PNG bytes sent back, written
    here) while this process writes the tables; ``result.timings`` has the seconds of reading the
    stored cases (``collect_s``), of the tables (``tables_s``), of the figures (``figures_s``, from
    their submission to the last file written), the sum of their drawing times (``figures_draw_s``)
    and the figures' count (``figures``) and how many were drawn by workers (``figures_on_workers``)."""
    spec = plan.spec
    store = CaseStore(out)
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    rows = collect_rows(plan, store)
    timings["collect_s"] = time.perf_counter() - t0
    metrics, controllers = list(spec.metrics), plan.labels
    t_fig = time.perf_counter()
    figures = figure_list(rows, metrics) if spec.figures else []
    drawing = _submit_figures(client, rows, figures, metrics, controllers, token) if client is not None else []
    t1 = time.perf_counter()
    rows = with_benchmark_indices(rows, plan.without_reference)
    if plan.bound_tasks:
        objective = next(iter(plan.bound_tasks.values())).objective
        rows = with_efficiency(rows, plan.bound_tasks, "peak_acc2_cm_s2" if objective == "peak" else "rms_acc2_cm_s2")
        metrics.append("efficiency")
    summary = summarise(rows, metrics, controllers, plan.passive_reference, plan.without_reference)
    by_pga = summarise(rows, metrics, controllers, plan.passive_reference, plan.without_reference,
                       by=("time_scale", "pga_g"))
    files = {"cases_csv": out / "cases.csv", "cases_parquet": out / "cases.parquet", "summary_csv": out / "summary.csv",
             "summary_by_pga_csv": out / "summary_by_pga.csv", "summary_txt": out / "summary.txt",
             "manifest": out / "study.json"}
    rows.to_csv(files["cases_csv"], index=False)
    rows.to_parquet(files["cases_parquet"], index=False)
    summary.to_csv(files["summary_csv"], index=False)
    by_pga.to_csv(files["summary_by_pga_csv"], index=False)
    n_rec = len(plan.records)
    title = (f"study {spec.name}: {len(rows)} cases = {n_rec} records x {len(spec.pga_g)} PGA x "
             f"{len(plan.time_scales)} time scales x {len(controllers)} controllers x {spec.uncertainty.samples} samples")
    if plan.bound_tasks:
        title += (f" (controllers include {len(plan.bound_tasks)} bound task(s) {', '.join(plan.bound_tasks)}; "
                  "efficiency = (passive frontier - controller) / (passive frontier - bound) at the controller's drift)")
    text = format_summary(summary, title, plan.passive_reference, plan.without_reference)
    text += "\nby PGA\n" + format_summary(by_pga, "", plan.passive_reference, plan.without_reference).lstrip("\n")
    files["summary_txt"].write_text(text)
    timings["tables_s"] = time.perf_counter() - t1
    if spec.figures:
        fig_dir = out / "figures"
        fig_dir.mkdir(parents=True, exist_ok=True)
        draw_s, on_workers = 0.0, 0
        for i, (kind, m) in enumerate(figures):
            png = _drawn(drawing[i]) if i < len(drawing) else None
            if png is None:
                png = figure_png(rows, kind, m, controllers)
            else:
                on_workers += 1
            path = fig_dir / f"{kind}_{m}.png"
            path.write_bytes(png[0])
            draw_s += png[1]
            files[path.stem] = path
        timings.update(figures_s=time.perf_counter() - t_fig, figures_draw_s=draw_s, figures=float(len(figures)),
                       figures_on_workers=float(on_workers))
    failed = int((rows["status"] != "ok").sum())
    return StudyResult(plan, out, rows, summary, by_pga, computed, reused, failed, workers, 0.0, timings=timings,
                       files=files)


def _submit_figures(client, rows: pd.DataFrame, figures: list[tuple[str, str]], metrics: list[str],
                    controllers: list[str], token: str) -> list:
    """One task per figure (:func:`~studio.study.figures.figure_png`) on the rows' columns it reads."""
    if not figures:
        return []
    slim = rows[figure_columns(metrics)]
    return [client.submit(figure_png, slim, kind, m, controllers, pure=False, key=f"studio-figure-{token}-{kind}-{m}")
            for kind, m in figures]


def _drawn(future) -> tuple[bytes, float] | None:
    """A figure task's result, or ``None`` when its worker or the cluster was lost (the client
    then draws it itself)."""
    from distributed import KilledWorker
    from distributed.client import FutureCancelledError
    from distributed.comm.core import CommClosedError

    try:
        return future.result()
    except (KilledWorker, FutureCancelledError, CommClosedError, OSError):
        return None


def _jsonable(x):
    if isinstance(x, Path):
        return str(x)
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    return x


def _write_manifest(result: StudyResult) -> None:
    plan = result.plan
    manifest = {
        "spec": _jsonable(dataclasses.asdict(plan.spec)),
        "problem": {"name": plan.problem.name, "source": plan.problem.source,
                    "fingerprint": plan.problem.fingerprint()},
        "records": {name: {"dt": gm.dt, "n": gm.n, "source": gm.source} for name, gm in plan.records.items()},
        "time_scales": list(plan.time_scales),
        "passive_reference": plan.passive_reference,
        "without_reference": plan.without_reference,
        "cases": len(plan.cases), "computed": result.computed, "reused": result.reused, "failed": result.failed,
        "workers": result.workers, "seconds": result.seconds, "timings": result.timings,
        "files": {k: str(v) for k, v in result.files.items()},
        "python": sys.version.split()[0],
    }
    tmp = result.files["manifest"].with_suffix(".json.tmp")
    tmp.write_text(json.dumps(manifest, indent=2, sort_keys=True))
    os.replace(tmp, result.files["manifest"])
