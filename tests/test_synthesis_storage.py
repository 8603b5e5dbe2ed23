"""Saving, loading and exporting LPV designs; the ``studio design lpv`` command."""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from studio.cli import main
from studio.errors import StudioInputError, VerificationError
from studio.fileio import content_hash
from studio.problem import default_problem
from studio.synthesis import LPVDesign, design_lpv
from studio.synthesis.storage import FORMAT_VERSION, load_design

DATA = Path(__file__).resolve().parent / "data"


@pytest.fixture(scope="module")
def design(studio_default_problem):
    from studio.controllers.lpv import default_design

    # the session's cached design of the studio's defaults (the paper's weights; the testbed's own
    # [design.lpv] is tuned)
    return default_design(studio_default_problem)


def test_round_trip_rebuilds_the_same_controller(design, tmp_path):
    path = tmp_path / "d.json"
    design.save(path)
    data = json.loads(path.read_text())
    assert data["format"] == "studio.lpv-design" and data["version"] == FORMAT_VERSION and data["studio_version"]
    assert data["metadata"]["studio_version"]
    assert data["grid"] == pytest.approx(list(design.grid))
    assert data["weights"]["ws"]["den"] == [1.0, 1.0, 10.0]
    back = LPVDesign.load(path)
    assert back.verified and back.gamma == design.gamma and back.gamma_opt == design.gamma_opt
    assert back.problem.structure.mass == pytest.approx(design.problem.structure.mass)
    for r in (-0.3, -0.05, 0.0, 0.123, 0.3):
        for a, b in zip(design.controller_matrices(r), back.controller_matrices(r)):
            assert np.array_equal(a, b)


def test_the_testbeds_tuned_design_round_trips_with_its_weights_and_measurement(problem, tmp_path):
    """The tuned [design.lpv] (its own weights, drift and velocity blended into the measured
    output): the file carries them in its settings and the loaded design rebuilds the same
    controller, which reads the base drift as a third input."""
    from studio.controllers.lpv import controller_for, default_design
    from studio.synthesis.lpv import settings_weights

    tuned = default_design(problem)
    assert tuned.measurement == (problem.design.lpv.drift_gain, problem.design.lpv.velocity_gain) != (0.0, 0.0)
    assert tuned.base_weights == settings_weights(problem.design.lpv)
    tuned.save(tmp_path / "tuned.json")
    back = LPVDesign.load(tmp_path / "tuned.json")
    assert back.measurement == tuned.measurement and back.base_weights == tuned.base_weights
    for r in (-0.1, 0.0, 0.05):
        for a, b in zip(tuned.controller_matrices(r), back.controller_matrices(r)):
            assert np.array_equal(a, b)
    assert controller_for(problem, back).inputs[-1] == "base_disp_m"


def test_unverified_designs_cannot_be_exported(design, tmp_path):
    failed = dataclasses.replace(design.verification, verified=False, messages=["forced failure"])
    bad = dataclasses.replace(design, verification=failed)
    with pytest.raises(VerificationError, match="forced failure"):
        bad.save(tmp_path / "bad.json")
    unchecked = design_lpv(default_problem(), grid_points=5, verify=False)
    with pytest.raises(VerificationError, match="not been verified"):
        unchecked.save(tmp_path / "unchecked.json")
    assert not (tmp_path / "bad.json").exists() and not (tmp_path / "unchecked.json").exists()


def test_tampered_or_foreign_files_are_refused(design, tmp_path):
    path = tmp_path / "d.json"
    design.save(path)
    data = json.loads(path.read_text())
    data["X"][0][0] *= 1.01
    (tmp_path / "tampered.json").write_text(json.dumps(data))
    with pytest.raises(StudioInputError, match="'content_sha256' does not match"):
        LPVDesign.load(tmp_path / "tampered.json")
    # re-hashed, as after a change of the plant model: the controller no longer comes out the same
    data["content_sha256"] = content_hash(data)
    (tmp_path / "rehashed.json").write_text(json.dumps(data))
    with pytest.raises(StudioInputError, match="differs from the one saved"):
        LPVDesign.load(tmp_path / "rehashed.json")
    (tmp_path / "other.json").write_text(json.dumps({"format": "something-else"}))
    with pytest.raises(StudioInputError, match="studio LPV design"):
        LPVDesign.load(tmp_path / "other.json")
    data = json.loads(path.read_text())
    data["version"] = 99
    (tmp_path / "future.json").write_text(json.dumps(data))
    with pytest.raises(StudioInputError, match="'version' is 99"):
        LPVDesign.load(tmp_path / "future.json")
    with pytest.raises(StudioInputError, match="not found"):
        LPVDesign.load(tmp_path / "missing.json")


def test_version_2_files_from_before_the_common_header_load(design, tmp_path):
    path = tmp_path / "d.json"
    design.save(path)
    data = json.loads(path.read_text())
    payload = {k: v for k, v in data.items() if k not in ("format", "version", "studio_version", "content_sha256")}
    (tmp_path / "v2.json").write_text(json.dumps({"format": "studio-lpv-design", "format_version": 2, **payload}))
    back = LPVDesign.load(tmp_path / "v2.json")
    assert back.verified and back.gamma == design.gamma
    (tmp_path / "v7.json").write_text(json.dumps({"format": "studio-lpv-design", "format_version": 7, **payload}))
    with pytest.raises(StudioInputError, match="'format_version' is 7"):
        LPVDesign.load(tmp_path / "v7.json")


def test_version_1_files_load_only_for_re_verification():
    with pytest.raises(VerificationError, match="predates"):
        LPVDesign.load(DATA / "lpv_design_v1_default.json")
    old = load_design(DATA / "lpv_design_v1_default.json", require_verified=False)
    assert old.settings.grid_spacing == "uniform" and old.loop is None and old.verification is None


def _studio_defaults_file(tmp_path) -> str:
    """The testbed's problem file without its tuned [design.*] tables (the studio's defaults)."""
    from studio.problem import default_problem

    text = Path(default_problem().source).read_text()
    path = tmp_path / "testbed_defaults.toml"
    path.write_text(text[:text.index("[design.")])
    return str(path)


def test_cli_design_lpv_json_is_one_object_with_the_contract_keys(tmp_path, capsys):
    out, fig = tmp_path / "d.json", tmp_path / "d.png"
    assert main(["design", "lpv", "--problem", _studio_defaults_file(tmp_path), "--out", str(out), "--json",
                 "--figure", str(fig)]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 1
    summary = json.loads(lines[0])
    keys = ("gamma_opt", "gamma", "verified", "certified_rate_bound", "requested_rate_bound", "worst_frozen_norm",
            "sampled_worst_norm", "controller_max_pole_rad_s", "seconds")
    assert all(k in summary for k in keys), [k for k in keys if k not in summary]
    assert summary["verified"] is True and summary["grid_points"] == 21 and summary["name"] == "lpv"
    assert summary["certified_rate_bound"] >= summary["requested_rate_bound"] == 5.0
    assert summary["worst_frozen_norm"] <= summary["gamma"] and summary["seconds"] > 0
    assert summary["controller_max_pole_rad_s"] <= summary["pole_limit_rad_s"]
    assert fig.stat().st_size > 10_000
    assert LPVDesign.load(out).gamma == pytest.approx(summary["gamma"])


def test_cli_refuses_to_save_what_it_cannot_certify(tmp_path, capsys):
    """Five grid points are too few: the inequality fails between them, the design says what it
    certifies, and nothing is written."""
    out = tmp_path / "coarse.json"
    assert main(["design", "lpv", "--problem", _studio_defaults_file(tmp_path), "--grid", "5", "--out", str(out),
                 "--json"]) == 1
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    assert summary["verified"] is False and summary["certified_rate_bound"] < 5.0
    assert "not saved" in captured.err and not out.exists()


def test_cli_bad_input_exits_2(tmp_path, capsys):
    assert main(["design", "lpv", "--grid", "1", "--out", str(tmp_path / "x.json")]) == 2
    assert "grid_points" in capsys.readouterr().err
    assert main(["design", "lpv", "--problem", str(tmp_path / "nope.toml")]) == 2
    assert "not found" in capsys.readouterr().err
