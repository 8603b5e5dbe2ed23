"""Fuzz the command line: random arguments, random values and mutated input files must give exit
status 2 with one line (``studio CMD: error: ...``), or exit 0 with finite output; never a
traceback, never NaN. Profiles in ``tests/_fuzz.py`` (``STUDIO_FUZZ=long``)."""

from __future__ import annotations

import json
import re
import uuid

import pytest
from hypothesis import given
from hypothesis import strategies as st

from _fuzz import all_finite, examples, mutated_text, numbers, token_text

from studio.cli import build_parser, main

pytestmark = pytest.mark.fuzz

COMMANDS = ["reproduce", "simulate", "modal", "records", "passive-sweep", "fit-time-scale", "identify",
            "identify-experiment", "design", "codegen", "sweep", "bound"]
OPTIONS = ["--problem", "--out", "--quick", "--record", "--pga", "--time-scale", "--controller", "--noise-seed",
           "--json", "--plot", "--model", "--starts", "--seed", "--max-iter", "--min-speed", "--guard", "--grid",
           "--rho-max", "--rate-bound", "--solver", "--workers", "--batch-size", "--name", "--single", "lpv", "-h"]
#: controllers whose closed loops are compiled once and cached, so that valid cases stay quick
CONTROLLERS = ["without", "passive:4", "passive:0"]
NAN = re.compile(r"\bnan\b|\binf\b", re.IGNORECASE)


def run(capsys, argv):
    capsys.readouterr()
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def check(code, out, err, command: str, json_out: bool = False):
    """Exit 2 with one line, or exit 0 with finite output and only warnings on stderr."""
    assert "Traceback" not in err and "Traceback" not in out
    assert code in (0, 2), (code, err)
    if code == 2:
        assert err.count("\n") == 1 and err.startswith("studio"), err
        assert ": error: " in err
        return
    for line in err.splitlines():
        assert line.startswith(f"studio {command}: warning: ") or line.startswith("[studio]"), line
    if json_out:
        assert all_finite(json.loads(out)), out
    assert not NAN.search(out), out


@examples(80)
@given(argv=st.lists(st.one_of(st.sampled_from(OPTIONS), token_text, numbers.map(str)), max_size=6),
       command=st.one_of(st.sampled_from(COMMANDS), token_text))
def test_any_arguments_parse_or_fail_in_one_line(capsys, command, argv):
    capsys.readouterr()
    try:
        build_parser().parse_args([command, *argv])
        code = 0
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    assert code in (0, 2) and "Traceback" not in err
    if code == 2:
        assert err.count("\n") == 1 and err.startswith("studio") and ": error: " in err, err


value = st.one_of(numbers.map(str), token_text, st.sampled_from(["0.2", "0.6", "5.25", "1", "1e-9", "1e5", "1000"]))


@examples(25)
@given(pga=value, time_scale=st.one_of(st.none(), value), controller=st.one_of(st.sampled_from(CONTROLLERS),
                                                                                token_text.map(lambda t: f"passive:{t}"),
                                                                                token_text),
       record=st.one_of(st.sampled_from(["el-centro", "northridge"]), token_text), seed=st.one_of(st.none(), value))
def test_simulate_with_fuzzed_values(capsys, pga, time_scale, controller, record, seed):
    argv = ["simulate", "--record", record, "--pga", pga, "--controller", controller, "--json"]
    argv += ["--time-scale", time_scale] if time_scale is not None else []
    argv += ["--noise-seed", seed] if seed is not None else []
    check(*run(capsys, argv), "simulate", json_out=True)


@pytest.fixture(scope="module")
def problem_text():
    from studio.problem import default_problem_path

    return default_problem_path().read_text()


@examples(25)
@given(data=st.data(), command=st.sampled_from(["modal", "simulate"]))
def test_commands_on_a_mutated_problem_file(capsys, tmp_path_factory, problem_text, data, command):
    path = tmp_path_factory.getbasetemp() / f"p{uuid.uuid4().hex[:8]}.toml"
    path.write_bytes(data.draw(mutated_text(problem_text)).encode("utf-8", "replace"))
    argv = [command, "--problem", path, "--json"]
    if command == "simulate":
        argv += ["--record", "el-centro", "--pga", "0.3", "--controller", "passive:4"]
    code, out, err = run(capsys, argv)
    check(code, out, err, command, json_out=True)
    if code == 2 and "problem file" not in err:
        assert str(path) in err or "[structure]" in err or "pga" in err, err


@pytest.fixture(scope="module")
def direct_csv_text():
    import numpy as np

    from studio.identification import ForceData, write_csv

    t = np.arange(400) * 0.002
    xd = 0.1 * np.sin(2 * np.pi * 3 * t)
    v = 4 + 4 * np.sin(2 * np.pi * t)
    d = pytest.importorskip("tempfile").mkdtemp()
    return write_csv(f"{d}/direct.csv", ForceData(t, xd, v, 26.7 * xd + 0.3 * np.sign(xd) + 0.05 * v * np.sign(xd))
                     ).read_text()


@examples(20)
@given(data=st.data(), model=st.sampled_from(["modified-bingham", "bingham"]))
def test_identify_on_a_mutated_csv(capsys, tmp_path_factory, direct_csv_text, data, model):
    base = tmp_path_factory.getbasetemp()
    path = base / f"d{uuid.uuid4().hex[:8]}.csv"
    path.write_bytes(data.draw(mutated_text(direct_csv_text)).encode("utf-8", "replace"))
    out_file = base / f"{path.stem}.json"
    code, out, err = run(capsys, ["identify", path, "--model", model, "--starts", 1, "--max-iter", 30, "--no-figure",
                                  "--out", out_file, "--json"])
    check(code, out, err, "identify", json_out=True)
    if code == 0:
        assert all_finite(json.loads(out_file.read_text()))
    else:
        assert not out_file.exists()
