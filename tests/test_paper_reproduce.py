"""`studio reproduce --quick` end to end: the results.json contract and the tables."""

import csv
import json
import os
from pathlib import Path

import pytest

from studio.cli import main

CASE_KEYS = {"record", "pga_g", "controller", "peak_acc2_cm_s2", "rms_acc2_cm_s2", "peak_drift_cm", "rms_drift_cm",
             "peak_voltage_v"}


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    assert main(["reproduce", "--quick", "--out", str(out)]) == 0
    return out, json.loads((out / "results.json").read_text())


def test_results_json_contract(reproduced):
    out, res = reproduced
    assert res["cases"] and all(CASE_KEYS <= set(c) for c in res["cases"])
    controllers = {c["controller"] for c in res["cases"]}
    assert {"without", "passive", "lpv", "lpv_no_aw", "clipped_optimal", "nmpc_rti"} <= controllers
    keys = [(c["record"], c["pga_g"], c["controller"]) for c in res["cases"]]
    assert len(keys) == len(set(keys))  # one row per case and controller
    assert res["lpv"]["verified"] and res["lpv"]["gamma"] > 0
    assert {"modified", "standard", "rms_improvement_pct"} <= set(res["identification"])
    assert res["robustness"]["degradation"] and res["codegen"]
    assert {(c["record"], c["pga_g"]) for c in res["cases"]} == {("el-centro", 0.2), ("el-centro", 0.6),
                                                               ("northridge", 0.3), ("northridge", 0.7)}
    assert {"cases", "ground", "best_passive_v"} <= set(res["paper"])
    assert res["passive_sweep"]["best_voltage_v"] and len(res["passive_sweep"]["pga_g"]) == 4
    # the damper reduces the peak 2nd-floor acceleration in every case
    for c in res["cases"]:
        if c["controller"] == "passive":
            w = next(x for x in res["cases"] if x["controller"] == "without" and x["record"] == c["record"]
                     and x["pga_g"] == c["pga_g"])
            assert c["peak_acc2_cm_s2"] < w["peak_acc2_cm_s2"]
            assert 0 < c["j_indices"]["J5_floor_acc"] < 1


def test_every_controller_is_judged_against_the_passive_frontier(reproduced):
    out, res = reproduced
    volts = res["frontier"]["voltages_v"]
    assert volts[0] == 0.0 and volts[-1] == 8.0
    for c in res["cases"]:
        if c["controller"] == "without":
            assert "acc2_vs_frontier" not in c
            continue
        assert {"frontier_acc2_cm_s2", "acc2_vs_frontier", "acc2_vs_passive4"} <= set(c)
        if c["controller"] == "passive":  # 4 V is a point of its own frontier
            assert c["acc2_vs_passive4"] == pytest.approx(1.0) and c["acc2_vs_frontier"] == pytest.approx(1.0, abs=1e-9)
        # the frontier at the controller's drift, recomputed from the stored curve
        from studio.frontier import passive_frontier

        curve = res["frontier"]["cases"][f"{c['record']} {c['pga_g']:g} g"]
        f = passive_frontier(volts, curve["drifts_cm"], curve["acc2_cm_s2"])
        expected = f.at(c["peak_drift_cm"])
        if expected == expected:
            assert c["frontier_acc2_cm_s2"] == pytest.approx(expected)
    assert "vs frontier" in (out / "table_frontier.txt").read_text()
    assert (out / "pareto_cases.png").stat().st_size > 10_000


def test_tables_laid_out_like_paper(reproduced):
    out, res = reproduced
    rows = list(csv.reader(open(out / "table1.csv")))
    assert rows[0][2] == "El Centro (0.2 g) sim" and rows[0][3] == "El Centro (0.2 g) paper"
    labels = [r[1] for r in rows[2:]]
    assert "Without damper" in labels and "Passive damping" in labels
    without = next(r for r in rows if r[1] == "Without damper")
    assert float(without[3]) == 250.5  # the published value beside the simulated one
    assert (out / "table2.csv").exists()
    for fig in ("fig3_passive_sweep.png", "fig4_northridge_0.7g.png", "fig5_el_centro_0.6g.png"):
        assert (out / fig).stat().st_size > 10_000


# -- the key figures, kept as a snapshot so that later work sees drift ---------------------------
SNAPSHOT = Path(__file__).resolve().parent / "snapshots" / "reproduce_quick.json"
TABLE_METRICS = ("peak_acc2_cm_s2", "rms_acc2_cm_s2", "peak_drift_cm", "rms_drift_cm")


def key_figures(res: dict) -> dict:
    """Tables I-II (every case and controller), the LPV design's gamma, the identification."""
    ident = res["identification"]
    return {
        "tables": {f"{c['record']} {c['pga_g']:g} g {c['controller']}": {m: c[m] for m in TABLE_METRICS}
                   for c in res["cases"]},
        "lpv": {"gamma": res["lpv"]["gamma"], "gamma_opt": res["lpv"]["gamma_opt"]},
        "identification": {"relative_error_pct": ident["modified"]["relative_error_pct"],
                           "rms_improvement_pct": ident["rms_improvement_pct"],
                           "modified_rms_n": ident["modified"]["rms_n"]},
        "design_damper": res["design_damper"]["params"],
    }


def test_key_figures_match_the_snapshot(reproduced):
    """``STUDIO_UPDATE_SNAPSHOTS=1 pytest tests/test_paper_reproduce.py`` rewrites the snapshot
    after a deliberate change; the diff of the file then shows what moved."""
    now = key_figures(reproduced[1])
    if os.environ.get("STUDIO_UPDATE_SNAPSHOTS"):
        SNAPSHOT.parent.mkdir(exist_ok=True)
        SNAPSHOT.write_text(json.dumps(now, indent=1, sort_keys=True) + "\n")
    kept = json.loads(SNAPSHOT.read_text())
    assert set(now["tables"]) == set(kept["tables"])

    def compare(a, b, path):
        if isinstance(b, dict):
            assert set(a) == set(b), path
            for k in b:
                compare(a[k], b[k], f"{path}/{k}")
        else:
            assert a == pytest.approx(b, rel=1e-6, abs=1e-9), f"{path}: {a} now, {b} in the snapshot"

    compare(now, kept, "")
