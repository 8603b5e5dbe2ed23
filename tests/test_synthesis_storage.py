"""Saving, loading and exporting LPV designs; the ``studio design lpv`` command."""

import dataclasses
import json

import numpy as np
import pytest

from studio.cli import main
from studio.errors import StudioInputError, VerificationError
from studio.problem import default_problem
from studio.synthesis import LPVDesign, design_lpv
from studio.synthesis.storage import FORMAT_VERSION


@pytest.fixture(scope="module")
def design():
    from studio.settings import LPVSettings

    # the paper's weights explicitly: the testbed's [design.lpv] holds tuned ones
    return design_lpv(default_problem(), LPVSettings(), grid_points=7)


def test_round_trip_rebuilds_the_same_controller(design, tmp_path):
    path = tmp_path / "d.json"
    design.save(path)
    data = json.loads(path.read_text())
    assert data["format_version"] == FORMAT_VERSION
    assert data["metadata"]["studio_version"]
    assert data["grid"] == pytest.approx(list(design.grid))
    assert data["weights"]["ws"]["den"] == [1.0, 1.0, 10.0]
    back = LPVDesign.load(path)
    assert back.verified and back.gamma == design.gamma and back.gamma_opt == design.gamma_opt
    assert back.problem.structure.mass == pytest.approx(design.problem.structure.mass)
    for r in (-0.3, -0.05, 0.0, 0.123, 0.3):
        for a, b in zip(design.controller_matrices(r), back.controller_matrices(r)):
            assert np.array_equal(a, b)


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
    with pytest.raises(StudioInputError, match="differs from the one saved"):
        LPVDesign.load(tmp_path / "tampered.json")
    (tmp_path / "other.json").write_text(json.dumps({"format": "something-else"}))
    with pytest.raises(StudioInputError, match="not a studio LPV design"):
        LPVDesign.load(tmp_path / "other.json")
    data = json.loads(path.read_text())
    data["format_version"] = 99
    (tmp_path / "future.json").write_text(json.dumps(data))
    with pytest.raises(StudioInputError, match="version 99"):
        LPVDesign.load(tmp_path / "future.json")
    with pytest.raises(StudioInputError, match="not found"):
        LPVDesign.load(tmp_path / "missing.json")


def test_cli_design_lpv_writes_a_loadable_design(tmp_path, capsys):
    out = tmp_path / "cli.json"
    fig = tmp_path / "cli.png"
    assert main(["design", "lpv", "--grid", "5", "--out", str(out), "--figure", str(fig)]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["verified"] is True and summary["grid_points"] == 5
    assert fig.stat().st_size > 10_000
    assert LPVDesign.load(out).gamma == pytest.approx(summary["gamma"])


def test_cli_bad_input_exits_2(tmp_path, capsys):
    assert main(["design", "lpv", "--grid", "1", "--out", str(tmp_path / "x.json")]) == 2
    assert "grid_points" in capsys.readouterr().err
    assert main(["design", "lpv", "--problem", str(tmp_path / "nope.toml")]) == 2
    assert "not found" in capsys.readouterr().err
