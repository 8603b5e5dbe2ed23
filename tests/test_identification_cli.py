"""CSV input and the ``studio identify`` / ``studio identify-experiment`` commands, including
every kind of bad input (exit status 2 and a message naming the problem)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from studio.cli import main
from studio.errors import StudioInputError
from studio.identification import ForceData, MeasuredSignals, load_csv, reconstruct_force, write_csv
from studio.models.dampers import make_damper
from studio.problem import default_problem

PARAMS = ("f_a", "f_b", "c_0", "c_0v", "v_0")

DEVICE = default_problem().damper.params  # the paper's device


@pytest.fixture(scope="module")
def experiment_csv(tmp_path_factory):
    path = tmp_path_factory.mktemp("exp") / "chirp.csv"
    assert main(["identify-experiment", str(path), "--with-truth"]) == 0
    return path


def _direct_rows(n=4000, voltage=None):
    t = np.arange(n) * 0.002
    xd = 0.2 * np.sin(2 * np.pi * 3.0 * t) * (0.6 + 0.4 * np.sin(2 * np.pi * 0.25 * t))
    v = 2.5 + 2.5 * np.sin(2 * np.pi * 2.0 * t) if voltage is None else np.full(n, voltage)
    return t, xd, v, make_damper("modified-bingham", DEVICE).force(xd, v)


@pytest.fixture()
def direct_csv(tmp_path):
    path = tmp_path / "direct.csv"
    write_csv(path, ForceData(*_direct_rows()), extra={"comment_col": np.zeros(4000)})
    return path


def _edit(path, out, fn):
    lines = path.read_text().splitlines()
    out.write_text("\n".join(fn(lines)) + "\n")
    return out


def _set_cells(path, out, lines, column, value):
    """Copy of the CSV with ``column`` set to ``value`` on the given (1-based) file lines."""
    def fn(ls):
        j = ls[0].split(",").index(column)
        for line in lines:
            cells = ls[line - 1].split(",")
            cells[j] = value
            ls[line - 1] = ",".join(cells)
        return ls
    return _edit(path, out, fn)


def run(capsys, *argv):
    code = main(list(map(str, argv)))
    cap = capsys.readouterr()
    return code, cap.out, cap.err


# -- success paths ---------------------------------------------------------------------------
def test_experiment_csv_round_trip(experiment_csv, tmp_path, capsys):
    data = load_csv(experiment_csv)
    assert isinstance(data, MeasuredSignals) and data.n == 35001
    assert data.table_acc is not None  # written, though this testbed does not need it
    out = tmp_path / "fit.json"
    code, stdout, _ = run(capsys, "identify", experiment_csv, "--model", "modified-bingham", "--json", "--out", out,
                          "--starts", 8)
    assert code == 0
    doc = json.loads(stdout)
    assert json.loads(out.read_text()) == doc
    assert set(PARAMS) <= set(doc) and doc["model"] == "modified-bingham" and doc["rms_n"] > 0
    truth = dict(DEVICE)
    for k in PARAMS:
        assert doc[k] == pytest.approx(truth[k], rel=0.05), k
    assert doc["form"] == "measured" and doc["comparison"]["model"] == "bingham"
    assert len(doc["starts"]) == 8
    assert (tmp_path / "fit.png").read_bytes()[:4] == b"\x89PNG"


def test_direct_form_bingham_extra_columns_ignored(direct_csv, tmp_path, capsys, monkeypatch):
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    code, stdout, _ = run(capsys, "identify", direct_csv, "--model", "bingham", "--starts", 4)
    assert code == 0
    assert "bingham (linear least squares)" in stdout and "wrote no file" in stdout
    assert list(work.iterdir()) == []  # no --out: no file, in the current folder or beside the data
    assert sorted(p.name for p in tmp_path.iterdir()) == ["direct.csv", "work"]
    code, stdout, _ = run(capsys, "identify", direct_csv, "--model", "bingham", "--starts", 4, "--json")
    doc = json.loads(stdout)
    assert set(doc) >= {"f_a", "f_b", "c_0", "c_0v", "rms_n"} and "v_0" not in doc
    assert doc["form"] == "direct" and doc["method"] == "linear least squares"
    assert list(work.iterdir()) == []


def test_constant_voltage_is_refused(tmp_path, capsys):
    """f_b and c_0v cannot be identified from one voltage: exit 2 naming the file, nothing written
    (never f_b = 13258 +- inf with exit 0)."""
    for voltage in (0.0, 3.0):
        path = tmp_path / f"constant_{voltage:g}v.csv"
        write_csv(path, ForceData(*_direct_rows(voltage=voltage)))
        code, out, err = run(capsys, "identify", path, "--no-figure", "--out", tmp_path / "o.json", "--starts", 2)
        assert code == 2 and err.count("\n") == 1
        assert str(path) in err and "voltage hardly varies" in err and "f_b" in err
        assert not (tmp_path / "o.json").exists() and out == ""


def test_poorly_determined_parameter_warns_and_says_so(tmp_path, capsys):
    """Full rank but v_0 out of reach (2 % of the velocity amplitude): the file is written with
    identifiable = false, and the warning is printed."""
    t, xd, v, _ = _direct_rows()
    xd = 0.02 * xd
    f = make_damper("modified-bingham", DEVICE).force(xd, v) + 0.01 * np.random.default_rng(0).standard_normal(t.size)
    path = tmp_path / "slow.csv"
    write_csv(path, ForceData(t, xd, v, f))
    code, _, err = run(capsys, "identify", path, "--no-figure", "--out", tmp_path / "o.json", "--starts", 4,
                       "--min-speed", 1e-4)
    assert code == 0 and "warning" in err and "v_0" in err
    doc = json.loads((tmp_path / "o.json").read_text())
    assert doc["identifiable"] is False and doc["warnings"]
    assert all(math.isfinite(doc["std_errors"][k]) for k in PARAMS)


def test_a_three_row_file_says_it_is_too_short(experiment_csv, tmp_path, capsys):
    short = tmp_path / "three.csv"
    short.write_text("\n".join(experiment_csv.read_text().splitlines()[:4]) + "\n")
    code, _, err = run(capsys, "identify", short, "--no-figure", "--out", tmp_path / "o.json")
    assert code == 2 and err.count("\n") == 1
    assert "3 rows" in err and "too short" in err and "hardly moved" not in err
    direct = tmp_path / "direct3.csv"
    write_csv(direct, ForceData(*(a[:3] for a in _direct_rows())))
    code, _, err = run(capsys, "identify", direct, "--no-figure", "--out", tmp_path / "o.json")
    assert code == 2 and "only 3 rows" in err


def test_output_paths_are_checked_before_the_fit(direct_csv, tmp_path, capsys):
    for args, message in ((["--out", "/proc/nope/x.json"], "the folder /proc/nope does not exist"),
                          (["--out", str(tmp_path / "missing" / "x.json")], "does not exist"),
                          (["--out", str(tmp_path)], "is a folder, not a file"),
                          (["--out", str(tmp_path / "p.json"), "--figure", str(tmp_path / "no" / "f.png")],
                           "--figure")):
        code, out, err = run(capsys, "identify", direct_csv, "--starts", 500, *args)
        assert code == 2 and message in err and err.count("\n") == 1 and out == ""
    assert not (tmp_path / "p.json").exists()


def test_drop_nan_direct_and_measured(direct_csv, experiment_csv, tmp_path):
    bad = _set_cells(direct_csv, tmp_path / "nan.csv", [6, 10], "voltage_v", "nan")
    d = load_csv(bad, drop_nan=True)
    assert d.n == 4000 - 2 and d.info["dropped_lines"] == [6, 10]
    assert d.time[3] == pytest.approx(0.006) and d.time[4] == pytest.approx(0.010)  # t = 0.008 s dropped
    badm = _set_cells(experiment_csv, tmp_path / "nanm.csv", [1001], "base_acc_m_s2", "")
    m = load_csv(badm, drop_nan=True)
    # file line 1001 is data row 999
    assert m.n == 35001 and not m.valid[999] and m.valid.sum() == 35000
    assert math.isfinite(m.base_acc[999])  # bridged for filtering, excluded from the fit
    assert m.base_acc[999] == pytest.approx(0.5 * (m.base_acc[998] + m.base_acc[1000]))
    assert reconstruct_force(m, default_problem().structure).weight[999] == 0


# -- bad input -------------------------------------------------------------------------------
def test_missing_columns_named(tmp_path, capsys):
    p = tmp_path / "m.csv"
    p.write_text("time_s,base_disp_m,voltage_v\n0,0,0\n0.002,0,0\n")
    code, _, err = run(capsys, "identify", p)
    assert code == 2
    assert "missing column(s) floor1_disp_m, base_acc_m_s2" in err and "measured" in err


def test_non_monotonic_time_names_the_line(direct_csv, tmp_path, capsys):
    def swap(ls):
        ls[10], ls[11] = ls[11], ls[10]
        return ls
    p = _edit(direct_csv, tmp_path / "t.csv", swap)
    code, _, err = run(capsys, "identify", p)
    # lines 11 and 12 swapped: the time first decreases at line 12
    assert code == 2 and "not strictly increasing at line 12 (t = 0.018 s after 0.02 s)" in err


def test_nan_rows_listed(direct_csv, tmp_path, capsys):
    p = _set_cells(direct_csv, tmp_path / "n.csv", [4, 8], "force_n", "NaN")
    code, _, err = run(capsys, "identify", p)
    assert code == 2 and "2 row(s) with NaN" in err and "line(s) 4, 8" in err and "--drop-nan" in err
    out = tmp_path / "n.json"
    code, _, _ = run(capsys, "identify", p, "--drop-nan", "--no-figure", "--starts", 2, "--out", out)
    doc = json.loads(out.read_text())
    assert code == 0 and doc["nan_rows"] == 2 and doc["n_samples"] == 3998


def test_not_a_number_and_empty(tmp_path, capsys):
    p = tmp_path / "x.csv"
    p.write_text("time_s,velocity_m_s,voltage_v,force_n\n0,0.1,1,abc\n")
    code, _, err = run(capsys, "identify", p)
    assert code == 2 and "line 2, column force_n: not a number: 'abc'" in err
    e = tmp_path / "e.csv"
    e.write_text("")
    assert run(capsys, "identify", e)[0] == 2
    code, _, err = run(capsys, "identify", tmp_path / "nothere.csv")
    assert code == 2 and "not found" in err


def test_non_uniform_measured_grid(experiment_csv, tmp_path):
    lines = experiment_csv.read_text().splitlines()[:2001]
    del lines[500]
    p = tmp_path / "gap.csv"
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(StudioInputError, match="not uniformly sampled"):
        load_csv(p)


def test_ipopt_failure_exit_2_with_status(direct_csv, tmp_path, capsys):
    code, _, err = run(capsys, "identify", direct_csv, "--max-iter", "1", "--starts", 2, "--out", tmp_path / "f.json")
    assert code == 2 and "Maximum_Iterations_Exceeded" in err


def test_bad_options(direct_csv, tmp_path, capsys):
    assert run(capsys, "identify", direct_csv, "--starts", 0)[0] == 2
    code, _, err = run(capsys, "identify", direct_csv, "--min-speed", 5.0, "--out", tmp_path / "s.json")
    assert code == 2 and "hardly moved" in err
    code, _, err = run(capsys, "identify", direct_csv, "--problem", tmp_path / "none.toml")
    assert code == 2 and "problem file not found" in err
    code, _, err = run(capsys, "identify-experiment", tmp_path / "x.csv", "--peak-acc", -1)
    assert code == 2 and "peak" in err
