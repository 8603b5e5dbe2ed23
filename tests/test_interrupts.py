"""One Ctrl-C stops any command with exit 130 and one line: inside IPOPT (which swallows a first
KeyboardInterrupt), in a study on a local Dask cluster (whose workers would print their
tracebacks), and no ``except BaseException`` anywhere to catch it.

The scenarios are those of ``benchmarks/interrupts.py``, which measures how fast each stops
(issue 15: "within about a second"); here each runs once and its behaviour is checked, with only
a ceiling against a hang: timings on a shared, loaded machine are no test."""

import ast
import importlib.util
import signal
import sys
import threading
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("bench_interrupts", ROOT / "benchmarks" / "interrupts.py")
bench = sys.modules[_spec.name] = importlib.util.module_from_spec(_spec)  # registered: it has dataclasses
_spec.loader.exec_module(bench)

#: not a speed target (the latencies are in benchmarks/interrupts.py): a stop slower than this hangs
HANG_S = 20.0


def test_ctrl_c_inside_ipopt_stops_it_at_once():
    stop = bench.stop_ipopt()
    assert stop.stdout.startswith("interrupted") and stop.stdout.split()[2] == "True", stop.stdout + stop.stderr
    # from the signal to the KeyboardInterrupt in the solving process (the solve alone is ~10 s)
    assert stop.latency_s < HANG_S, f"IPOPT took {stop.latency_s:.2f} s to stop"
    assert "KeyboardInterruptException" not in stop.stderr and "WARNING" not in stop.stderr


def test_the_wrapper_is_transparent_without_a_ctrl_c():
    from studio import interrupts

    with interrupts.interruptible():
        value = 41 + 1
    assert value == 42 and not interrupts.interrupted()
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    # outside the main thread (a Dask worker's task) it does nothing and raises nothing
    seen = []

    def body():
        with interrupts.interruptible():
            seen.append(signal.getsignal(signal.SIGINT))

    t = threading.Thread(target=body)
    t.start()
    t.join()
    assert seen == [signal.default_int_handler]


@pytest.fixture(scope="module")
def experiment_csv(tmp_path_factory):
    return bench.experiment_csv(tmp_path_factory.mktemp("exp"))


def test_ctrl_c_during_identification_exits_130_with_one_line(experiment_csv, tmp_path):
    out = tmp_path / "fit.json"
    stop = bench.stop_identify(experiment_csv, out)  # inside the IPOPT multi-start
    assert stop.returncode == 130 and stop.stderr == "studio identify: interrupted\n", stop.stderr
    assert stop.latency_s < HANG_S and not out.exists()


def test_ctrl_c_during_a_study_stops_the_workers_quietly_and_resumes(tmp_path):
    import pandas as pd

    from studio.cli import main

    spec, out = tmp_path / "spec.toml", tmp_path / "out"
    stop = bench.stop_sweep(spec, out)  # os.killpg, as a terminal does: the client and every worker
    assert stop.returncode == 130 and stop.stderr == "studio sweep: interrupted\n", stop.stderr
    assert stop.latency_s < HANG_S, f"the study took {stop.latency_s:.2f} s to stop"
    assert stop.workers and not stop.workers_left, (stop.workers, stop.workers_left)
    done = len(bench.stored_cases(out))
    assert bench.SWEEP_STORED_BEFORE <= done < bench.SWEEP_CASES and not list((out / "cases").glob(".*"))
    assert main(bench.sweep_argv(spec, out)) == 0
    rows = pd.read_csv(out / "cases.csv")
    assert len(rows) == bench.SWEEP_CASES and rows["key"].is_unique and (rows["status"] == "ok").all()
    assert rows["run_token"].nunique() == 2


def _worker_processes() -> set[int]:
    import psutil

    found = set()
    for p in psutil.Process().children(recursive=True):
        try:
            cmd = " ".join(p.cmdline())
        except psutil.Error:
            continue
        if "spawn_main" in cmd and p.status() != psutil.STATUS_ZOMBIE:
            found.add(p.pid)
    return found


def test_an_interrupted_study_closes_its_cluster_without_new_workers(monkeypatch):
    """After a Ctrl-C the local workers are killed; their nannies must not start new ones (the
    close would wait for them to start, then time out with a traceback), even when the close
    comes late, after the nannies have seen their workers die (as on a loaded machine)."""
    from studio.study import execute

    before = _worker_processes()
    client, cluster = execute._connect(None, 2)
    started = _worker_processes() - before
    assert len(started) == 2
    close = client.close

    def late_close(*args, **kwargs):
        time.sleep(1.0)
        return close(*args, **kwargs)

    monkeypatch.setattr(client, "close", late_close)
    seen, closed = set(), threading.Event()

    def watch():  # every worker process that exists while the cluster closes
        while not closed.is_set():
            seen.update(_worker_processes() - before)
            time.sleep(0.05)

    watcher = threading.Thread(target=watch)
    watcher.start()
    try:
        execute._close_quietly(client, cluster, interrupted=True)
    finally:
        closed.set()
        watcher.join()
    assert seen <= started and _worker_processes() - before == set(), (seen, started)


def test_no_handler_catches_keyboard_interrupt():
    """No ``except BaseException`` and no bare ``except:`` in studio (either would swallow a
    Ctrl-C); a KeyboardInterrupt handler re-raises, except in the CLI's main (exit 130)."""
    offenders = []
    for path in sorted((ROOT / "studio").rglob("*.py")):
        rel = str(path.relative_to(ROOT))
        for node in ast.walk(ast.parse(path.read_text())):
            if not isinstance(node, ast.ExceptHandler):
                continue
            names = {n.id for n in ast.walk(node.type) if isinstance(n, ast.Name)} if node.type else {"<bare>"}
            reraises = isinstance(node.body[-1], ast.Raise) and node.body[-1].exc is None
            if names & {"BaseException", "<bare>"} or ("KeyboardInterrupt" in names and not reraises
                                                          and rel != "studio/cli/__init__.py"):
                offenders.append(f"{rel}:{node.lineno}")
    assert offenders == [], offenders


def test_ctrl_c_during_the_semi_active_bound_exits_130():
    """The bound is one long IPOPT solve (with a Python iteration callback): one Ctrl-C stops it."""
    stop = bench.stop_bound()  # at its first IPOPT progress line
    assert stop.returncode == 130 and stop.stderr.splitlines()[-1] == "studio bound: interrupted", stop.stderr[-500:]
    assert "Traceback" not in stop.stderr and "KeyboardInterruptException" not in stop.stderr
    assert stop.latency_s < HANG_S
