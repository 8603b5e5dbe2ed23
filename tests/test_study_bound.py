"""Bound tasks in a study: one Dask task per case, stored and resumed, with an efficiency column."""

import numpy as np
import pytest
from dask.distributed import Client, LocalCluster

from studio.errors import StudioInputError
from studio.study import run_study, spec_from_dict


def spec_data(**bound):
    return {
        "study": {"name": "bound-test", "seed": 5, "figures": False,
                  "controllers": ["passive:0", "passive:4", "passive:8", "clipped_optimal"],
                  "metrics": ["peak_acc2_cm_s2", "peak_drift_cm"]},
        "records": {"stochastic": {"n": 2, "seed": 3, "duration_s": 4.0}},
        "intensity": {"pga_g": [0.3]},
        "bound": {"drift_of": ["passive:4", "clipped_optimal"], **bound},
    }


@pytest.fixture(scope="module")
def client():
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0")
    c = Client(cluster)
    yield c
    c.close()
    cluster.close()


def test_bound_tasks_run_store_resume_and_rate_the_controllers(client, tmp_path):
    spec = spec_from_dict(spec_data(), source="bound-test.toml")
    r = run_study(spec, tmp_path, client=client, progress=False)
    assert r.failed == 0 and len(r.rows) == 2 * 6
    rows = r.rows.set_index(["record", "controller"])
    for rec in r.rows["record"].unique():
        for ref in ("passive:4", "clipped_optimal"):
            b, c = rows.loc[(rec, f"bound@{ref}")], rows.loc[(rec, ref)]
            assert b["peak_acc2_cm_s2"] < c["peak_acc2_cm_s2"]
            assert b["peak_drift_cm"] <= c["peak_drift_cm"] * (1 + 1e-4)
            assert abs(b["bound_replay_gap_pct"]) < 5.0 and b["bound_ipopt_iterations"] > 0  # the accepted gap
            assert b["controller_faults"] == 0 and not b["stroke_exceeded"]
        assert rows.loc[(rec, "passive:4"), "efficiency"] == pytest.approx(0.0, abs=1e-9)
        eff = rows.loc[(rec, "clipped_optimal"), "efficiency"]
        assert np.isnan(eff) or eff < 1  # nan where its drift lies outside the passive range
    assert "efficiency" in set(r.summary["metric"]) and "bound@passive:4" in set(r.summary["controller"])
    assert "bound task" in r.files["summary_txt"].read_text()
    again = run_study(spec, tmp_path, client=client, progress=False)
    assert again.computed == 0 and again.reused == len(r.rows)
    # other bound settings are other cases: only the bound tasks are recomputed
    other = run_study(spec_from_dict(spec_data(delta_mm_s=0.5), source="bound-test.toml"), tmp_path, client=client,
                      progress=False)
    assert other.computed == 4 and other.reused == 8


@pytest.mark.parametrize("bound, match", [
    ({"drift_of": ["lpv"]}, "not one of the study's controllers"),
    ({"drift_of": ["passive:4", "passive:4"]}, "repeat"),
    ({"objective": "max"}, "objective"),
    ({"substeps": 0}, "substeps"),
    ({"delta_mm_s": -1.0}, "delta_mm_s"),
    ({"gap": 1}, "unknown field"),
])
def test_bad_bound_tables(bound, match):
    data = spec_data()
    data["bound"] = {"drift_of": ["passive:4"], **bound} if "drift_of" not in bound else bound
    with pytest.raises(StudioInputError, match=match):
        spec_from_dict(data, source="s.toml")


def test_drift_of_defaults_to_the_passive_reference():
    data = spec_data()
    data["bound"] = {}
    spec = spec_from_dict(data, source="s.toml")
    assert spec.bound.drift_of == ("passive:4",)
    data["study"]["controllers"] = ["without", "clipped_optimal"]
    with pytest.raises(StudioInputError, match="no passive:V controller"):
        spec_from_dict(data, source="s.toml")
    data["bound"] = {"drift_of": ["without"]}
    with pytest.raises(StudioInputError, match="without damper"):
        spec_from_dict(data, source="s.toml")
