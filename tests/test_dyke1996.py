"""The second shipped testbed: Dyke, Spencer, Sain and Carlson (1996)'s three-storey frame with an
MR damper and a force sensor, and ``studio reproduce`` on it against the paper's Table 2."""

import dataclasses
import json
import re
from pathlib import Path

import numpy as np
import pytest

import studio
from studio.cli import main
from studio.controllers.clipped_optimal import design_clipped_optimal
from studio.models.dampers import SPENCER_1997_SI
from studio.problem import load_problem, shipped_problem_path

ROOT = Path(__file__).resolve().parent.parent
FILE = ROOT / "problems" / "dyke1996_three_story.toml"


@pytest.fixture(scope="module")
def dyke():
    return load_problem(FILE)


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    out = tmp_path_factory.mktemp("dyke")
    assert main(["reproduce", "--problem", str(FILE), "--out", str(out)]) == 0
    return out, json.loads((out / "results.json").read_text())


def test_shipped_as_package_data_like_the_papers():
    assert FILE.is_symlink() and FILE.read_text() == shipped_problem_path("dyke1996_three_story").read_text()


def test_the_published_numbers(dyke):
    st = dyke.structure
    assert st.kind == "fixed-base" and st.levels == ("floor1", "floor2", "floor3")
    np.testing.assert_array_equal(np.diag(st.mass), [98.3, 98.3, 98.3])
    np.testing.assert_allclose(st.stiffness, 1e5 * np.array([[12.0, -6.84, 0], [-6.84, 13.7, -6.84], [0, -6.84, 6.84]]))
    d = dyke.damper
    assert d.model == "bouc-wen" and d.between == (0, 1) and d.v_max == 2.25
    # the N-cm numbers of the file are Spencer et al. (1997)'s, converted to SI
    for key, value in SPENCER_1997_SI.items():
        assert d.params[key] == pytest.approx(value, rel=1e-12), key
    assert dyke.sensors.raw_names == ("damper_disp_m", "floor1_acc_m_s2", "floor2_acc_m_s2", "floor3_acc_m_s2",
                                      "damper_force_n")
    assert dyke.simulation.time_scale == 5.0


def test_every_damper_number_is_sourced():
    text = FILE.read_text()
    block = text[text.index("[damper]"):text.index("[sensors]")]
    for line in block.splitlines():
        if re.match(r"^(c0a|c0b|k0|c1a|c1b|k1|x0|alpha_a|alpha_b|gamma|beta|A|n|eta|v_max|stroke_m)\s*=", line):
            assert "[D96]" in line or "assumption" in line, line


def test_clipped_optimal_feeds_back_the_measured_force(dyke):
    design = design_clipped_optimal(dyke)
    assert design.force_inputs == ("damper_force_n",)
    assert design.inputs[:4] == ("damper_disp_m", "floor1_acc_m_s2", "floor2_acc_m_s2", "floor3_acc_m_s2")
    assert design.weights["force_weight"] == 1e-10


def test_reproduce_writes_the_comparison(reproduced):
    out, res = reproduced
    assert [c["label"] for c in res["cases"]] == ["uncontrolled", "passive-off", "passive-on", "clipped-optimal"]
    assert res["sections"] == ["cases"] and "lpv" not in res and "identification" not in res
    for f in ("table_floors.csv", "table_floors.txt", "time_histories_el_centro_0.348g.png",
              "peak_floors_el_centro_0.348g.png", "index.html"):
        assert (out / f).stat().st_size > 1000, f
    page = (out / "index.html").read_text()
    assert "Simulated against published" in page and "Per-floor responses" in page and "J5" in page
    assert res["figures"]["peak_floors_el_centro_0.348g"] == "peak_floors_el_centro_0.348g.png"
    comparison = res["published"]["comparison"]
    assert len(comparison) == 9 * 4 + 3  # three quantities on three floors for four rows, three forces
    ratios = np.array([c["ratio"] for c in comparison])
    # the record is the NGA version of El Centro, not the paper's (docs/dyke1996.md): measured
    # ratios 0.86-1.26; every simulated peak within 30 % of the published one
    assert np.all((ratios > 0.7) & (ratios < 1.3)), [(c["label"], c["metric"], c["at"], c["ratio"]) for c in comparison]
    rows = {c["label"]: c for c in res["cases"]}
    # the physics of Table 2: the damper at 2.25 V holds the first floor best; clipped-optimal
    # cuts the top-floor acceleration below both passive settings; every controlled row below
    # the uncontrolled one
    disp1 = {k: r["per_floor"]["peak_disp_cm"][0] for k, r in rows.items()}
    assert disp1["passive-on"] < disp1["clipped-optimal"] < disp1["passive-off"] < disp1["uncontrolled"]
    acc3 = {k: r["per_floor"]["peak_abs_acc_cm_s2"][2] for k, r in rows.items()}
    assert acc3["clipped-optimal"] < min(acc3["passive-on"], acc3["passive-off"])
    assert rows["clipped-optimal"]["j_indices"]["J5"] < 0.6  # measured 0.51; the paper's Table 2: 739 / 1400 = 0.53


def test_model_based_clipped_optimal_with_the_bouc_wen_design_model(dyke):
    """Without the load cell the force in the switching law is the design model's: Spencer's
    Bouc-Wen, integrated inside the controller (its three internal states)."""
    channels = tuple(c for c in dyke.sensors.channels if c.quantity != "damper-force")
    no_cell = dataclasses.replace(dyke, sensors=dataclasses.replace(dyke.sensors, channels=channels))
    design = design_clipped_optimal(no_cell)
    assert design.force_inputs == ("",) and design.displacement_inputs == ("damper_disp_m",)
    ctl = studio.controller("clipped_optimal", no_cell)
    assert ctl.x0.size == design.n_estimator + 1 + 3
    run = studio.run_case(no_cell, "el-centro", 0.348, ctl)
    without = studio.run_case(no_cell, "el-centro", 0.348, "without")
    assert run.metrics["peak_acc2_cm_s2"] < 0.6 * without.metrics["peak_acc2_cm_s2"]
    rep = ctl.replay(run.result.measurements)
    # the model's force tracks the plant's where the damper moves (the filtered voltage and the
    # hysteresis are simulated, not measured): measured correlation 0.9
    moving = np.abs(run.result["damper_velocity"]) > 0.01
    assert np.corrcoef(rep["f_model"][moving], run.result["damper_force"][moving])[0, 1] > 0.8
