"""`studio reproduce --quick` end to end: the results.json contract and the tables."""

import csv
import json
import os
from pathlib import Path

import numpy as np
import pytest

from studio.cli import main

CASE_KEYS = {"record", "pga_g", "controller", "peak_acc2_cm_s2", "rms_acc2_cm_s2", "peak_drift_cm", "rms_drift_cm",
             "peak_voltage_v"}


LOOPS: list[tuple] = []  # every closed loop reproduce ran: (motion, pga, controller, plant, noise)


def _counting(real, problem_keep: list):
    """``simulate`` that records what each closed loop is (to show none runs twice)."""
    from studio.simulation.simulate import _plant_signature, build_plant

    def simulate(problem, motion, controller, plant=None, noise_seed=None, pga_g=None, **kw):
        inner = getattr(controller, "inner", controller)
        problem_keep.append(inner)  # keeps every controller alive, so that id() stays unique
        p = plant if plant is not None else build_plant(problem, damper=controller.damper)
        LOOPS.append((motion.name, motion.n, round(motion.dt, 12), round(float(np.max(np.abs(motion.acc))), 9),
                      id(inner), _plant_signature(p), tuple(np.round(p.parameter_vector(), 12)), noise_seed))
        return real(problem, motion, controller, plant=plant, noise_seed=noise_seed, pga_g=pga_g, **kw)
    return simulate


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    import studio.paper.codegen
    import studio.paper.nmpc
    import studio.simulation.case
    from studio.simulation import simulate as real

    out = tmp_path_factory.mktemp("reproduce")
    keep: list = []
    with pytest.MonkeyPatch.context() as mp:
        for module in (studio.simulation.case, studio.paper.nmpc, studio.paper.codegen):
            mp.setattr(module, "simulate", _counting(real, keep))
        assert main(["reproduce", "--quick", "--out", str(out)]) == 0
    return out, json.loads((out / "results.json").read_text())


def test_no_closed_loop_runs_twice(reproduced):
    """Every closed loop of the run is unique (same motion, controller, plant and noise only once);
    results.json says how many ran and how many requests were served from memory."""
    _, res = reproduced
    assert LOOPS and len(LOOPS) == len(set(LOOPS))
    stats = res["closed_loops"]
    assert stats["reused"] > stats["closed_loops_run"] / 2 and stats["seconds_saved"] > 0
    assert stats["closed_loops_run"] <= len(LOOPS)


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


def test_the_run_was_staged_and_moved_into_place(reproduced):
    from studio.fileio import INCOMPLETE

    out, res = reproduced
    assert not (out / INCOMPLETE).exists() and not list(out.parent.glob(f"{out.name}.incomplete-*"))
    text = (out / "results.json").read_text()
    assert ".incomplete-" not in text and str(out) in text  # paths name the final folder
    assert all(c["controller_faults"] == 0 and "warnings" in c for c in res["cases"])


def test_an_interrupted_reproduce_leaves_the_last_complete_run(tmp_path, monkeypatch, capsys):
    from studio.fileio import INCOMPLETE
    from studio.paper import identification

    out = tmp_path / "results"
    out.mkdir()
    (out / "results.json").write_text('{"complete": true}')

    def interrupted(problem, folder, quick, **kwargs):
        (folder / "identification.json").write_text("{")
        raise KeyboardInterrupt

    monkeypatch.setattr(identification, "identify_testbed", interrupted)
    assert main(["reproduce", "--quick", "--out", str(out)]) == 130
    assert capsys.readouterr().err.splitlines()[-1] == "studio reproduce: interrupted"
    assert sorted(p.name for p in out.iterdir()) == ["results.json"]
    assert json.loads((out / "results.json").read_text()) == {"complete": True}
    partial, = tmp_path.glob("results.incomplete-*")
    assert {p.name for p in partial.iterdir()} == {"identification.json", INCOMPLETE}
    assert "did not finish" in (partial / INCOMPLETE).read_text()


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


# -- the report ----------------------------------------------------------------------------------
def test_report_page_in_a_browser(reproduced, tmp_path):
    """index.html: no console message, every image decoded, every table there, not blank; each
    section with its take-away written from this run's numbers."""
    from browser import check_page, chromium

    out, res = reproduced
    page = out / "index.html"
    html = page.read_text()
    for title in ("Ground motions as played", "Damper identification", "LPV design", "Passive voltage sweep (Fig. 3)",
                  "Table I: maximum responses", "Table II: RMS responses", "Controllers", "Robustness",
                  "Code generation", "NMPC beside the other controllers"):
        assert f">{title}</h2>" in html, title
    assert html.count('class="takeaway"') >= 10
    assert html.count("<img ") == len(set(res["figures"].values()))
    assert 'src="data:image/png;base64,' in html and "<figcaption><b>Figure 1.</b>" in html
    best = res["passive_sweep"]["best_voltage_v"]
    assert f"{best[0]:g} V at {res['passive_sweep']['pga_g'][0]:g} g" in html  # the numbers of this run
    assert "NOT reproduced" in html
    for name, ok in res["summary"]["generated_c_within_budget"].items():
        assert ok or "within_budget: false" in html
    if chromium() is None:
        pytest.skip("chromium not installed (.ci/setup-system)")
    check_page(page, tmp_path)


def test_results_json_surfaces_the_headline(reproduced):
    out, res = reproduced
    s = res["summary"]
    assert set(s["generated_c_within_budget"]) >= {"lpv", "clipped_optimal", "nmpc_rti"}
    for name, t in s["generated_c_timing"].items():
        assert t["within_budget"] == (t["max_ns"] <= t["budget_ns"])
    assert s["tables_passive_voltage_v"] == 4.0 and len(s["best_voltage_by_case_v"]) == 4
    assert list(res)[:1] == ["studio_version"] and "summary" in list(res)[:8]
    recs = {(r["record"], r["pga_g"]): r for r in res["records"]}
    assert set(recs) == {(c["record"], c["pga_g"]) for c in res["cases"]}
    for r in recs.values():  # the motions as played: the PGA of the case, I_a and D5-95 > 0
        assert r["pga_g"] == pytest.approx(r["pga_m_s2"] / 9.81, rel=1e-9) and r["arias_m_s"] > 0
        assert 0 < r["d5_95_s"] < r["duration_s"]
    assert (out / "records.csv").exists()
    assert {"identification", "lpv", "cases", "robustness", "codegen", "nmpc", "total"} <= set(res["timings_s"])


def test_text_tables_are_narrow(reproduced):
    out, _ = reproduced
    for name in ("table1.txt", "table2.txt"):
        lines = (out / name).read_text().splitlines()
        assert max(len(line) for line in lines) <= 130, name
    rows = list(csv.reader(open(out / "table1.csv")))
    assert rows[0][-1].endswith("change vs paper (%)")
    without = next(r for r in rows if r[1] == "Without damper")
    n = (len(rows[0]) - 2) // 3
    sim, pub, change = float(without[2]), float(without[3]), float(without[2 + 2 * n])
    assert change == pytest.approx(100 * (sim - pub) / pub, abs=1e-4)
