"""Benchmark: a study killed twice (a worker, then the scheduler and client) and resumed.

The study (default 1,000 cases: 25 generated records x 4 PGAs x 2 controllers x 5 plant
samples with sensor noise) runs three times through ``studio sweep`` on a local cluster:

1. uninterrupted, into ``ref/`` (the reference numbers);
2. into ``run/``: when a fifth of the cases is stored, one worker process is killed with
   SIGKILL (worker side: Dask reruns its batch); when half is stored, the ``studio sweep``
   process itself, which holds the scheduler and the client, is killed with SIGKILL (the study
   runs niced and stopped, moving in 5 ms steps while the watcher waits for each mark, so that
   each kill lands at the count it reports however fast the cases are);
3. ``studio sweep`` again into ``run/``: it resumes.

Checked: every case of the plan is stored exactly once (one file per case id, no temporaries,
the files stored before the kill untouched by the resume, the resume computing exactly the
missing cases) and every number of ``run/cases.parquet`` equals ``ref/cases.parquet`` exactly.

    python benchmarks/study_interrupts.py [--records 25] [--samples 5] [--workers 2] [--keep DIR]

The last line printed is a JSON object: cases, workers, reference_s, interrupted (when and what
was killed), resume (computed, reused, seconds), each_case_once, identical_numbers,
compared_columns, max_abs_difference, peak_rss_mb.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import emit  # noqa: E402

SPEC = """
[study]
name = "interrupts"
seed = 15
controllers = ["without", "passive:4"]
metrics = ["peak_acc2_cm_s2", "peak_drift_cm"]
figures = false
batch_size = 8
[records]
[[records.stochastic]]
n = {records}
seed = 5
duration_s = {duration}
[intensity]
pga_g = [0.2, 0.4, 0.6, 0.8]
[uncertainty]
samples = {samples}
mass_pct = 10.0
damper_pct = 20.0
sensor_noise = true
"""
#: columns that say when, where and by which run a case was computed: not part of the result
RUN_COLUMNS = {"worker", "run_token", "wall_s"}
#: niceness of the interrupted study, below the watcher that kills it
STUDY_NICENESS = 10


def sweep_command(spec: Path, out: Path, workers: int) -> list[str]:
    return [sys.executable, "-m", "studio.cli", "sweep", str(spec), "--out", str(out), "--workers", str(workers),
            "--no-progress"]


def stored(out: Path) -> int:
    d = out / "cases"
    return sum(1 for p in d.glob("*.json") if not p.name.startswith(".")) if d.is_dir() else 0


def worker_pids(pid: int) -> list[int]:
    """The Dask worker processes under the ``studio sweep`` process ``pid``."""
    import psutil

    try:
        kids = psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []
    out = []
    for k in kids:
        try:
            cmd = " ".join(k.cmdline())
        except psutil.Error:
            continue
        if "spawn_main" in cmd and "resource_tracker" not in cmd:
            out.append(k.pid)
    return out


#: while the watcher waits for a mark it lets the (stopped) study run this long at a time: with a
#: warm cache the 48 cases of the test take 40-80 ms in all after 3 s of start-up, far less
#: than a poll on a loaded host, so the study only moves while the watcher looks
STEP_S = 0.005


def advance_until(predicate, proc, timeout: float, what: str) -> None:
    """Run the stopped study (its session) in steps of :data:`STEP_S` until ``predicate()``
    holds; it is stopped again when this returns."""
    t0 = time.time()
    while not predicate():
        if proc.poll() is not None:
            raise RuntimeError(f"studio sweep ended (status {proc.returncode}) before {what}")
        if time.time() - t0 > timeout:
            raise RuntimeError(f"timed out waiting for {what}")
        os.killpg(proc.pid, signal.SIGCONT)
        time.sleep(STEP_S)
        os.killpg(proc.pid, signal.SIGSTOP)


def interrupted_run(spec: Path, out: Path, workers: int, n_cases: int, env: dict) -> dict:
    """Run the study, kill a worker at 20 % and the scheduler/client process at 50 %."""
    import psutil

    t0 = time.perf_counter()
    # the study runs niced (its workers inherit it), so that the watcher here wakes on time, and
    # stopped: it moves only in the watcher's steps (advance_until), and each kill lands while
    # the study is frozen at the count it reports
    proc = subprocess.Popen(sweep_command(spec, out, workers), env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=lambda: os.nice(STUDY_NICENESS))
    try:
        os.killpg(proc.pid, signal.SIGSTOP)
        advance_until(lambda: stored(out) >= 0.2 * n_cases, proc, 600, "20 % of the cases")
        at_worker = stored(out)
        workers_now = worker_pids(proc.pid)
        if not workers_now:
            raise RuntimeError("studio sweep has no worker process to kill at 20 % of the cases")
        victim = workers_now[0]
        os.kill(victim, signal.SIGKILL)
        advance_until(lambda: stored(out) >= 0.5 * n_cases, proc, 600, "50 % of the cases")
        # then the scheduler and client process, the workers left to run on and notice it
        at_scheduler = stored(out)
        family = [proc.pid] + worker_pids(proc.pid)
        os.kill(proc.pid, signal.SIGKILL)
        os.killpg(proc.pid, signal.SIGCONT)
        proc.wait(30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
    # the workers notice that their parent died and exit; report any that would not
    deadline, left = time.time() + 30, []
    while time.time() < deadline:
        left = [p for p in family[1:] if psutil.pid_exists(p) and psutil.Process(p).status() != psutil.STATUS_ZOMBIE]
        if not left:
            break
        time.sleep(0.2)
    for p in left:
        os.kill(p, signal.SIGKILL)
    return {"worker_killed_at_cases": at_worker, "worker_pid": victim, "scheduler_killed_at_cases": at_scheduler,
            "stored_after_kill": stored(out), "workers_left_behind": len(left),
            "seconds": round(time.perf_counter() - t0, 2)}


def compare(ref_dir: Path, run_dir: Path) -> dict:
    import numpy as np
    import pandas as pd

    ref = pd.read_parquet(ref_dir / "cases.parquet").set_index("key").sort_index()
    run = pd.read_parquet(run_dir / "cases.parquet").set_index("key").sort_index()
    cols = [c for c in ref.columns if c not in RUN_COLUMNS]
    same_index = ref.index.equals(run.index) and ref.index.is_unique
    numeric = [c for c in cols if pd.api.types.is_numeric_dtype(ref[c])]
    diff = max((float(np.nanmax(np.abs(ref[c].to_numpy(float) - run[c].to_numpy(float))))
                for c in numeric if ref[c].notna().any()), default=0.0) if same_index else float("inf")
    try:
        pd.testing.assert_frame_equal(ref[cols], run[cols], check_exact=True)
        identical = same_index
    except AssertionError:
        identical = False
    return {"identical_numbers": identical, "compared_columns": len(cols), "max_abs_difference": diff}


def each_case_once(spec: Path, out: Path, before: dict[str, int]) -> bool:
    """One file per case id of the plan, no temporaries, and the files stored before the kill
    untouched by the resume."""
    import json

    from studio.study import load_spec, plan_study

    files = list((out / "cases").iterdir())
    if any(f.name.startswith(".") for f in files):
        return False
    plan = plan_study(load_spec(spec))
    ids = sorted(f.stem for f in files)
    if ids != sorted(c.case_id for c in plan.cases):
        return False
    keys = [json.loads((out / "cases" / f"{c.case_id}.json").read_text())["key"] for c in plan.cases]
    untouched = all((out / "cases" / name).stat().st_mtime_ns == mtime for name, mtime in before.items())
    return keys == [c.key for c in plan.cases] and untouched


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--records", type=int, default=25)
    ap.add_argument("--samples", type=int, default=5)
    ap.add_argument("--duration", type=float, default=10.0, help="record length before time scaling (s)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--keep", metavar="DIR", default=None, help="keep the outputs in DIR")
    args = ap.parse_args(argv)
    n_cases = args.records * 4 * 2 * args.samples
    root = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="study-interrupts-"))
    root.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parent.parent))
    try:
        spec = root / "spec.toml"
        spec.write_text(SPEC.format(records=args.records, samples=args.samples, duration=args.duration))
        ref, run = root / "ref", root / "run"
        for d in (ref, run):
            shutil.rmtree(d, ignore_errors=True)
        t0 = time.perf_counter()
        subprocess.run(sweep_command(spec, ref, args.workers), env=env, check=True, stdout=subprocess.DEVNULL)
        reference_s = time.perf_counter() - t0
        killed = interrupted_run(spec, run, args.workers, n_cases, env)
        before = {p.name: p.stat().st_mtime_ns for p in (run / "cases").glob("*.json")}
        t1 = time.perf_counter()
        resumed = subprocess.run(sweep_command(spec, run, args.workers), env=env, check=True, capture_output=True,
                                 text=True)
        resume_s = time.perf_counter() - t1
        summary = [line for line in resumed.stdout.splitlines() if " cases: " in line][-1]
        computed = int(summary.split(" computed")[0].split()[-1])
        reused = int(summary.split(" reused")[0].split()[-1])
        once = each_case_once(spec, run, before) and computed == n_cases - len(before) and reused == len(before)
        figures = {"cases": n_cases, "workers": args.workers, "reference_s": round(reference_s, 2),
                   "interrupted": killed, "resume": {"computed": computed, "reused": reused,
                                                     "seconds": round(resume_s, 2)},
                   "each_case_once": once, **compare(ref, run)}
    finally:
        if not args.keep:
            shutil.rmtree(root, ignore_errors=True)
    emit(figures)
    return figures


if __name__ == "__main__":
    main()
