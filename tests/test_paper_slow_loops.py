"""reproduce's slow closed loops (IPOPT at every sample) run on worker processes while the other
sections run, and give the numbers the same loop gives here."""

import dataclasses
import os

import numpy as np
import pytest

import studio
from studio.problem import Case, ReproduceSpec


@pytest.fixture(scope="module")
def short_problem(problem):
    # one short case (El Centro played 20 times faster: 2.7 s, 1,340 samples)
    return dataclasses.replace(problem.with_time_scale(20.0), cases=(Case("el-centro", 0.3),),
                               reproduce=ReproduceSpec(controllers=(("passive", "passive:4"), ("IPOPT", "nmpc_ipopt")),
                                                       sections=("cases",), design_damper="nominal"))


def test_the_slow_loop_in_the_background_gives_the_loop_run_here(short_problem, tmp_path, capsys):
    results = studio.reproduce(short_problem, tmp_path / "out")
    rows = {r["controller"]: r for r in results["cases"]}
    assert set(rows) == {"passive", "nmpc_ipopt"}
    here = studio.run_case(short_problem, "el-centro", 0.3, "nmpc_ipopt").row
    for key in ("peak_acc2_cm_s2", "peak_drift_cm", "rms_acc2_cm_s2"):
        assert rows["nmpc_ipopt"][key] == pytest.approx(here[key], rel=1e-12), key
    assert rows["nmpc_ipopt"]["peak_acc2_cm_s2"] != rows["passive"]["peak_acc2_cm_s2"]  # a loop of its own
    cpus = len(os.sched_getaffinity(0))
    err = capsys.readouterr().err
    if cpus > 1:
        assert "closed loops on 1 process, in the background" in err
    assert np.isfinite(results["timings_s"]["sections"]["NMPC (IPOPT) closed loops"])


def test_the_loop_workers_end_when_reproduce_is_killed(short_problem, tmp_path):
    """Killed outright (SIGKILL: no cleanup runs), reproduce leaves no loop worker behind."""
    import pickle
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    import psutil

    if len(os.sched_getaffinity(0)) < 2:
        pytest.skip("one processor: the loops run in the main process")
    (tmp_path / "problem.pkl").write_bytes(pickle.dumps(short_problem))
    code = ("import pickle, sys, studio; studio.reproduce(pickle.load(open(sys.argv[1], 'rb')), sys.argv[2])")
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parent.parent))
    proc = subprocess.Popen([sys.executable, "-c", code, str(tmp_path / "problem.pkl"), str(tmp_path / "out")],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline, workers = time.time() + 120, []
    while time.time() < deadline and not workers:
        workers = [c for c in psutil.Process(proc.pid).children(recursive=True) if "spawn_main" in " ".join(c.cmdline())]
        time.sleep(0.1)
    assert workers, "no loop worker started"
    proc.send_signal(signal.SIGKILL)
    proc.wait(10)
    gone, alive = psutil.wait_procs(workers, timeout=15)
    assert not alive, f"{len(alive)} loop worker(s) outlived their parent"
