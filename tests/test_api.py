"""The designer's API: the README's session runs, and ``import studio`` is the documented face."""

import re
from pathlib import Path

import numpy as np
import pytest

import studio

ROOT = Path(__file__).resolve().parent.parent


def readme_session() -> str:
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"^```python\n(.*?)^```", text, re.S | re.M)
    assert blocks, "the README has no python example"
    return blocks[0]


def test_the_readme_session_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code = readme_session()
    assert len([line for line in code.splitlines() if line.strip()]) <= 12
    ns: dict = {}
    exec(compile(code, "README.md", "exec"), ns)
    problem, fit, run, c_run = ns["problem"], ns["fit"], ns["run"], ns["c_run"]
    # the identified damper flowed into the problem the controller was designed on
    assert problem.damper.params == fit.params
    assert fit.params["f_a"] == pytest.approx(0.35, rel=0.05)
    # the LPV controller reduces the 2nd-floor acceleration against the structure without damper
    without = studio.run_case(problem, "el-centro", 0.6, "without")
    assert run.metrics["peak_acc2_cm_s2"] < 0.8 * without.metrics["peak_acc2_cm_s2"]
    # generated C in the loop gives the Python controller's numbers
    np.testing.assert_allclose(c_run.result.voltage, run.result.voltage, atol=1e-9)
    assert c_run.metrics["peak_acc2_cm_s2"] == pytest.approx(run.metrics["peak_acc2_cm_s2"], rel=1e-9)
    assert (tmp_path / "out" / "lpv_c" / "codegen.json").exists()
    # a case plots itself
    fig = run.plot(tmp_path / "case.png")
    # the table motion above the four responses, the time compression in the title
    assert (tmp_path / "case.png").stat().st_size > 10_000 and len(fig.axes) == 5
    assert fig.axes[0].get_ylabel().startswith("table acc.") and "5.25x faster" in fig.axes[0].get_title()


def test_public_names_are_documented():
    assert 15 <= len(studio.__all__) <= 30
    api_doc = (ROOT / "docs" / "api.md").read_text()
    for name in studio.__all__:
        obj = getattr(studio, name)
        if callable(obj):
            assert obj.__doc__ and len(obj.__doc__.strip()) > 20, f"studio.{name} has no docstring"
        assert f"::: studio.{name}" in api_doc, f"studio.{name} is missing from docs/api.md"


def test_run_case_takes_a_controller_or_a_spec(problem):
    by_spec = studio.run_case(problem, "northridge", 0.3, "passive:4")
    by_object = studio.run_case(problem, "northridge", 0.3, studio.controller("passive:4", problem))
    assert by_spec.metrics == by_object.metrics
    assert set(by_spec.metrics) == set(studio.METRICS)
    with pytest.raises(studio.StudioInputError, match="not a controller"):
        studio.run_case(problem, "northridge", 0.3, object())
