"""reproduce's bound section: every controller's efficiency at equal drift in the fair-ground
table, from bounds solved once and kept on disk."""

import dataclasses

import numpy as np
import pytest

import studio
from studio.bound import cache
from studio.problem import Case, ReproduceSpec


@pytest.fixture(scope="module")
def short_problem(problem):
    # one short case (El Centro played 20 times faster: 2.7 s, 1,340 samples)
    return dataclasses.replace(problem.with_time_scale(20.0), cases=(Case("el-centro", 0.3),),
                               reproduce=ReproduceSpec(controllers=(("passive", "passive:4"),
                                                                    ("clipped", "clipped_optimal")),
                                                       sections=("cases", "bound"), design_damper="nominal"))


def test_efficiency_in_the_fair_table_and_bounds_from_the_cache(short_problem, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(cache, "bounds_dir", lambda: tmp_path / "bounds")
    (tmp_path / "bounds").mkdir()
    results = studio.reproduce(short_problem, tmp_path / "out")
    rows = {r["controller"]: r for r in results["cases"]}
    passive, clipped = rows["passive"], rows["clipped_optimal"]
    # passive 4 V is a point of the frontier it is judged against: it captures none of the gain
    assert passive["efficiency"] == pytest.approx(0.0, abs=1e-6)
    for row in (passive, clipped):
        assert row["bound_acc2_cm_s2"] < row["frontier_acc2_cm_s2"]
        assert row["efficiency"] == pytest.approx((row["frontier_acc2_cm_s2"] - row["peak_acc2_cm_s2"])
                                                  / (row["frontier_acc2_cm_s2"] - row["bound_acc2_cm_s2"]), rel=1e-12)
    assert np.isfinite(clipped["efficiency"]) and clipped["efficiency"] < 1
    (block,) = results["bound"]["cases"]
    assert len(block["bound_curve"]) == 5 and results["bound"]["bound_at_controller"] == "interpolated on the bound curve"
    table = (tmp_path / "out" / "table_frontier.txt").read_text()
    assert "efficiency" in table and "bound acc2" in table
    solved = len(list((tmp_path / "bounds").glob("bound-*.pkl")))
    assert solved >= 5
    capsys.readouterr()
    again = studio.reproduce(short_problem, tmp_path / "again")
    assert "from the cache" in capsys.readouterr().err
    assert len(list((tmp_path / "bounds").glob("bound-*.pkl"))) == solved
    assert {r["controller"]: r["efficiency"] for r in again["cases"] if "efficiency" in r} == \
        {k: r["efficiency"] for k, r in rows.items() if "efficiency" in r}


def test_quick_runs_skip_the_bound(short_problem, tmp_path):
    results = studio.reproduce(short_problem, tmp_path / "out", quick=True)
    assert "bound" in results["skipped"] and "bound" not in results
    assert all("efficiency" not in r for r in results["cases"])
