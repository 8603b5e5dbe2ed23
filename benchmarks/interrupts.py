"""Benchmark: how fast one Ctrl-C stops a command (issue 15: "within about a second").

Each scenario starts a child process, waits until it is busy, sends SIGINT and times the stop:

- ``ipopt``: a long IPOPT solve (Rosenbrock, 3,000 variables) inside
  :func:`studio.interrupts.interruptible`; timed from the signal to the KeyboardInterrupt in the
  solving process (its exit is not counted);
- ``identify``: ``studio identify --starts 400`` inside its IPOPT multi-start;
- ``sweep``: ``studio sweep`` of 48 cases on a local Dask cluster of 2 workers, once 6 cases are
  stored, signalled with ``os.killpg`` as a terminal does (the client and every worker);
- ``bound``: ``studio bound`` inside its IPOPT solve (at its first progress line).

The CLI scenarios are timed from the signal to the exit of the command with its stderr closed
(what a caller waiting for the output sees). The baseline, in the same run: a plain Python child
sleeping, stopped by SIGINT; ``*_vs_baseline`` divides a scenario's median by the baseline's,
which factors out the machine's load. Beside the timings, what must hold every time: exit 130,
exactly the one line ``studio COMMAND: interrupted`` on stderr, no worker left behind.

    python benchmarks/interrupts.py [--repeat 5] [--scenarios ipopt,identify,sweep,bound]

The last line printed is a JSON object: ``repeat``; per scenario and for ``baseline``,
``<name>_median_s`` and ``<name>_max_s``; ``<name>_vs_baseline``; ``all_exit_130``,
``all_one_line``, ``workers_left_behind``, ``load_average_1min``, ``child_peak_rss_mb`` (the
largest process the benchmark started) and ``peak_rss_mb`` (this process).

The scenarios are also the behavioural tests of ``tests/test_interrupts.py`` (which import
this module), run there once each.
"""

from __future__ import annotations

import argparse
import os
import resource
import signal
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
from dataclasses import dataclass, field
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import emit  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
ENV = dict(os.environ, PYTHONPATH=str(ROOT))
#: how long a child may take to reach the point where it is signalled (a loaded machine is slow)
READY_TIMEOUT_S = 300.0
#: a stopped child that has not exited after this long is killed and reported as a hang
HANG_TIMEOUT_S = 60.0

# a long IPOPT solve: Rosenbrock in 3000 variables to a tolerance it cannot reach (~10 s)
LONG_IPOPT = """
    import casadi as ca, numpy as np
    n = 3000
    x = ca.SX.sym("x", n)
    f = ca.sum1(100 * (x[1:] - x[:-1] ** 2) ** 2 + (1 - x[:-1]) ** 2)
    solver = ca.nlpsol("s", "ipopt", {"x": x, "f": f}, {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                       "ipopt.max_iter": 100000, "ipopt.tol": 1e-14, "ipopt.hessian_approximation": "limited-memory"})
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
"""

SWEEP_SPEC = """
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
"""
#: cases of SWEEP_SPEC (8 records x 2 PGAs x 3 controllers), and how many are stored before the Ctrl-C
SWEEP_CASES, SWEEP_STORED_BEFORE = 48, 6


@dataclass
class Stop:
    """One stopped child: ``latency_s`` from the signal to the stop, its exit status and output.
    For a study also the worker processes it had and those still alive after its exit."""

    latency_s: float
    returncode: int
    stdout: str
    stderr: str
    workers: list[int] = field(default_factory=list)
    workers_left: list[int] = field(default_factory=list)


def start(code: str, *, session: bool = False) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", textwrap.dedent(code)], env=ENV, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=session)


def cli_code(argv: list[str]) -> str:
    """A child running ``studio ARGV`` as the ``studio`` executable does (its entry point) that
    prints "ready" once the command line is imported (the Ctrl-C lands in the command, not in
    the imports: ``tests/test_interrupts_startup.py`` covers those)."""
    return f"""
    import sys
    from studio.cli import entry
    print("ready", flush=True)
    sys.argv = ["studio", *{argv!r}]
    entry()
    """


def wait_line(proc: subprocess.Popen, marker: str, stream: str = "stdout") -> str:
    """Read ``stream`` until a line contains ``marker`` (the child is where it should be signalled)."""
    pipe = getattr(proc, stream)
    t0 = time.time()
    while time.time() - t0 < READY_TIMEOUT_S:
        line = pipe.readline()
        if marker in line:
            return line
        if not line and proc.poll() is not None:
            break
    proc.kill()
    raise RuntimeError(f"the child never printed {marker!r}: {proc.stderr.read()[-2000:]}")


def signal_and_wait(proc: subprocess.Popen, group: bool = False) -> Stop:
    """SIGINT to the child (or, ``group``, to its whole process group), then wait for its exit."""
    t_sig = time.perf_counter()
    if group:
        os.killpg(proc.pid, signal.SIGINT)
    else:
        proc.send_signal(signal.SIGINT)
    try:
        out, err = proc.communicate(timeout=HANG_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        (os.killpg(proc.pid, signal.SIGKILL) if group else proc.kill())
        out, err = proc.communicate()
        return Stop(float("inf"), proc.returncode, out, err + "\n(hung: killed)")
    return Stop(time.perf_counter() - t_sig, proc.returncode, out, err)


def stop_baseline() -> Stop:
    """A plain Python child sleeping, stopped by SIGINT (the reference for the machine's load)."""
    proc = start("""
    import time
    print("ready", flush=True)
    time.sleep(600)
    """)
    wait_line(proc, "ready")
    return signal_and_wait(proc)


def stop_ipopt(delay_s: float = 1.5) -> Stop:
    """Ctrl-C ``delay_s`` into the long IPOPT solve; the latency is to the KeyboardInterrupt."""
    proc = start(LONG_IPOPT)
    wait_line(proc, "solving")
    time.sleep(delay_s)  # well inside the solve
    t_sig = time.perf_counter()
    stop = signal_and_wait(proc)
    words = stop.stdout.split()
    if stop.stdout.startswith("interrupted") and len(words) == 4:
        stop.latency_s = float(words[3]) - t_sig
    return stop


def experiment_csv(directory: Path) -> Path:
    """The chirp experiment ``studio identify`` fits (made by ``studio identify-experiment``)."""
    path = Path(directory) / "chirp.csv"
    subprocess.run([sys.executable, "-m", "studio.cli", "identify-experiment", str(path)], env=ENV, check=True,
                   stdout=subprocess.DEVNULL)
    return path


def stop_identify(csv: Path, out: Path, delay_s: float = 4.0) -> Stop:
    """Ctrl-C ``delay_s`` after studio is imported: the CSV is read, the IPOPT multi-start runs."""
    proc = start(cli_code(["identify", str(csv), "--starts", "400", "--no-figure", "--out", str(out)]))
    wait_line(proc, "ready")
    time.sleep(delay_s)
    return signal_and_wait(proc)


def sweep_argv(spec: Path, out: Path) -> list[str]:
    return ["sweep", str(spec), "--out", str(out), "--workers", "2", "--no-progress"]


def stored_cases(out: Path) -> list[Path]:
    d = out / "cases"
    return list(d.glob("*.json")) if d.is_dir() else []


def stop_sweep(spec: Path, out: Path) -> Stop:
    """Ctrl-C to the process group of ``studio sweep`` once SWEEP_STORED_BEFORE cases are stored."""
    import psutil

    spec.write_text(SWEEP_SPEC)
    proc = start(cli_code(sweep_argv(spec, out)), session=True)
    wait_line(proc, "ready")
    deadline = time.time() + READY_TIMEOUT_S
    while len(stored_cases(out)) < SWEEP_STORED_BEFORE:
        if proc.poll() is not None or time.time() > deadline:
            os.killpg(proc.pid, signal.SIGKILL)
            raise RuntimeError(f"the study did not store {SWEEP_STORED_BEFORE} cases: {proc.stderr.read()[-2000:]}")
        time.sleep(0.02)
    workers = [c.pid for c in psutil.Process(proc.pid).children(recursive=True)]
    stop = signal_and_wait(proc, group=True)
    stop.workers = workers

    def alive(pid):
        try:
            return psutil.Process(pid).status() != psutil.STATUS_ZOMBIE
        except psutil.NoSuchProcess:
            return False

    deadline = time.time() + 5.0  # the kernel may take a moment to reap a killed worker
    while [p for p in workers if alive(p)] and time.time() < deadline:
        time.sleep(0.05)
    stop.workers_left = [p for p in workers if alive(p)]
    return stop


def stop_bound() -> Stop:
    """Ctrl-C at the first IPOPT progress line of ``studio bound`` (one long solve)."""
    proc = start(cli_code(["bound", "--record", "northridge", "--pga", "0.7", "--drift-of", "passive:4",
                           "--substeps", "4"]))
    wait_line(proc, "ready")
    wait_line(proc, "IPOPT iteration", stream="stderr")
    return signal_and_wait(proc)


SCENARIOS = ("ipopt", "identify", "sweep", "bound")


def one_line(stop: Stop, command: str) -> bool:
    """The stop was quiet: no traceback, no CasADi warning about the exception it caught, and for
    a command exactly the line ``studio COMMAND: interrupted`` (after the bound's progress lines)."""
    err = stop.stderr
    if "Traceback" in err or "KeyboardInterruptException" in err:
        return False
    if command == "ipopt":
        return stop.stdout.startswith("interrupted") and "WARNING" not in err
    lines = err.splitlines()
    return bool(lines) and lines[-1] == f"studio {command}: interrupted" and (command == "bound" or len(lines) == 1)


def run_scenario(name: str, directory: Path, csv: Path | None) -> Stop:
    """One Ctrl-C of scenario ``name``, its files in the empty ``directory``."""
    if name == "ipopt":
        return stop_ipopt()
    if name == "identify":
        return stop_identify(csv, directory / "fit.json")
    if name == "sweep":
        return stop_sweep(directory / "spec.toml", directory / "out")
    return stop_bound()


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="Ctrl-Cs per scenario")
    ap.add_argument("--scenarios", default=",".join(SCENARIOS), help="comma-separated subset of " + ",".join(SCENARIOS))
    args = ap.parse_args(argv)
    names = [s for s in args.scenarios.split(",") if s]
    unknown = set(names) - set(SCENARIOS)
    if unknown:
        ap.error(f"unknown scenario(s) {sorted(unknown)}")
    latencies: dict[str, list[float]] = {"baseline": []}
    exit_130, said_one_line, left = True, True, 0
    with tempfile.TemporaryDirectory(prefix="studio-interrupts-") as tmp:
        root = Path(tmp)
        csv = experiment_csv(root) if "identify" in names else None
        for i in range(args.repeat):
            latencies["baseline"].append(stop_baseline().latency_s)
            for name in names:
                run = root / f"{name}-{i}"
                run.mkdir()
                stop = run_scenario(name, run, csv)
                latencies.setdefault(name, []).append(stop.latency_s)
                exit_130 &= name == "ipopt" or stop.returncode == 130
                quiet = one_line(stop, name)
                said_one_line &= quiet
                left += len(stop.workers_left)
                print(f"{name} #{i + 1}: {stop.latency_s:.3f} s (exit {stop.returncode})"
                      + ("" if quiet else f", not one line: {stop.stderr[-1500:]!r}"), file=sys.stderr)
    base = statistics.median(latencies["baseline"])
    figures: dict = {"repeat": args.repeat}
    for name, values in latencies.items():
        figures[f"{name}_median_s"] = round(statistics.median(values), 3)
        figures[f"{name}_max_s"] = round(max(values), 3)
        if name != "baseline":
            figures[f"{name}_vs_baseline"] = round(statistics.median(values) / base, 1)
    figures.update(all_exit_130=exit_130, all_one_line=said_one_line, workers_left_behind=left,
                   load_average_1min=round(os.getloadavg()[0], 2),
                   child_peak_rss_mb=round(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0, 1))
    emit(figures)
    return figures


if __name__ == "__main__":
    main()
