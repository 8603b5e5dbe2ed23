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
