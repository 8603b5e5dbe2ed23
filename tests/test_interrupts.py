"""One Ctrl-C stops any command within about a second with exit 130 and one line: inside IPOPT
(which swallows a first KeyboardInterrupt), in a study on a local Dask cluster (whose workers
would print their tracebacks), and no ``except BaseException`` anywhere to catch it."""

import ast
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
ENV = dict(os.environ, PYTHONPATH=str(ROOT))


def start(code: str, *, session: bool = False) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", textwrap.dedent(code)], env=ENV, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=session)


def wait_line(proc: subprocess.Popen, marker: str, timeout: float = 120.0) -> str:
    """Read stdout until a line starts with ``marker`` (the child says it is ready)."""
    t0 = time.time()
    while time.time() - t0 < timeout:
        line = proc.stdout.readline()
        if line.startswith(marker):
            return line
        if not line and proc.poll() is not None:
            break
    proc.kill()
    raise AssertionError(f"the child never printed {marker!r}: {proc.stderr.read()[-2000:]}")


# a long IPOPT solve: Rosenbrock in 3000 variables to a tolerance it cannot reach (~10 s)
LONG_IPOPT = """
    import casadi as ca, numpy as np
    n = 3000
    x = ca.SX.sym("x", n)
    f = ca.sum1(100 * (x[1:] - x[:-1] ** 2) ** 2 + (1 - x[:-1]) ** 2)
    solver = ca.nlpsol("s", "ipopt", {"x": x, "f": f}, {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                       "ipopt.max_iter": 100000, "ipopt.tol": 1e-14, "ipopt.hessian_approximation": "limited-memory"})
"""


def test_ctrl_c_inside_ipopt_stops_it_at_once():
    proc = start(LONG_IPOPT + """
    import time
    from studio import interrupts
    print("solving", flush=True)
    t0 = time.perf_counter()
    try:
        with interrupts.interruptible():
            solver(x0=np.full(n, -1.2))
        print("finished", solver.stats()["return_status"], flush=True)
    except KeyboardInterrupt:
        # perf_counter is the system-wide monotonic clock on Linux: the parent compares it
        print(f"interrupted {time.perf_counter() - t0:.3f} {interrupts.interrupted()} {time.perf_counter():.6f}",
              flush=True)
    """)
    wait_line(proc, "solving")
    time.sleep(1.5)  # well inside the solve
    t_sig = time.perf_counter()
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert out.startswith("interrupted") and out.split()[2] == "True", out + err
    # from the signal to the KeyboardInterrupt in the solving process (its exit is not counted)
    latency = float(out.split()[3]) - t_sig
    assert latency < 1.5, f"IPOPT took {latency:.2f} s to stop"
    assert "KeyboardInterruptException" not in err and "WARNING" not in err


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


def _cli(argv: list[str]) -> str:
    """A child running ``studio ARGV`` that prints "ready" once studio is imported (so that the
    Ctrl-C lands in the command, not in the imports)."""
    return f"""
    import sys
    from studio.cli import main
    print("ready", flush=True)
    sys.exit(main({argv!r}))
    """


@pytest.fixture(scope="module")
def experiment_csv(tmp_path_factory):
    from studio.cli import main

    path = tmp_path_factory.mktemp("exp") / "chirp.csv"
    assert main(["identify-experiment", str(path)]) == 0
    return path


def test_ctrl_c_during_identification_exits_130_with_one_line(experiment_csv, tmp_path):
    out = tmp_path / "fit.json"
    proc = start(_cli(["identify", str(experiment_csv), "--starts", "400", "--no-figure", "--out", str(out)]))
    wait_line(proc, "ready")
    time.sleep(4.0)  # CSV read and force reconstruction done, inside the IPOPT multi-start
    t_sig = time.perf_counter()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    latency = time.perf_counter() - t_sig
    assert proc.returncode == 130 and err == "studio identify: interrupted\n", err
    assert latency < 2.0 and not out.exists()


def test_ctrl_c_during_a_study_stops_the_workers_quietly_and_resumes(tmp_path):
    import pandas as pd
    import psutil

    from studio.cli import main

    spec = tmp_path / "spec.toml"
    spec.write_text("""
[study]
name = "ctrl-c"
controllers = ["without", "passive:4", "passive:8"]
figures = false
batch_size = 2
[records]
[[records.stochastic]]
n = 8
seed = 2
duration_s = 12.0
[intensity]
pga_g = [0.2, 0.4]
""")
    out = tmp_path / "out"
    proc = start(_cli(["sweep", str(spec), "--out", str(out), "--workers", "2", "--no-progress"]), session=True)
    wait_line(proc, "ready")
    cases = out / "cases"
    deadline = time.time() + 300
    while not (cases.is_dir() and len(list(cases.glob("*.json"))) >= 6) and time.time() < deadline:
        assert proc.poll() is None, proc.stderr.read()
        time.sleep(0.02)
    workers = [c.pid for c in psutil.Process(proc.pid).children(recursive=True)]
    assert workers, "no worker processes"
    t_sig = time.perf_counter()
    os.killpg(proc.pid, signal.SIGINT)  # as a terminal does: the client and every worker
    _, err = proc.communicate(timeout=60)
    latency = time.perf_counter() - t_sig
    assert proc.returncode == 130 and err == "studio sweep: interrupted\n", err
    assert latency < 2.5, f"the study took {latency:.2f} s to stop"
    time.sleep(0.5)
    assert not [p for p in workers if psutil.pid_exists(p) and psutil.Process(p).status() != psutil.STATUS_ZOMBIE]
    done = len(list(cases.glob("*.json")))
    assert 6 <= done < 48 and not list(cases.glob(".*"))
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "2", "--no-progress"]) == 0
    rows = pd.read_csv(out / "cases.csv")
    assert len(rows) == 48 and rows["key"].is_unique and (rows["status"] == "ok").all()
    assert rows["run_token"].nunique() == 2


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


def test_ctrl_c_during_the_semi_active_bound_exits_130(tmp_path):
    """The bound is one long IPOPT solve (with a Python iteration callback): one Ctrl-C stops it."""
    proc = start(_cli(["bound", "--record", "northridge", "--pga", "0.7", "--drift-of", "passive:4", "--substeps", "4"]))
    wait_line(proc, "ready")
    deadline = time.time() + 120
    line = ""
    while "IPOPT iteration" not in line and time.time() < deadline:  # inside the solve
        line = proc.stderr.readline()
        assert line or proc.poll() is None, "the bound ended before IPOPT started"
    t_sig = time.perf_counter()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    latency = time.perf_counter() - t_sig
    assert proc.returncode == 130 and err.splitlines()[-1] == "studio bound: interrupted", err[-500:]
    assert "Traceback" not in err and "KeyboardInterruptException" not in err and latency < 2.0
