"""Problem files: the shipped testbed loads, bad fields give errors naming them."""

import tomllib
from pathlib import Path

import numpy as np
import pytest

from studio.errors import StudioInputError
from studio.problem import default_problem_path, load_problem

ROOT = Path(__file__).resolve().parent.parent


def test_top_level_problem_equals_packaged():
    assert (ROOT / "problems" / "paper_testbed.toml").read_text() == default_problem_path().read_text()


def test_default_problem_values(problem):
    assert problem.structure.mass[0, 0] == 1.958
    assert problem.damper.model == "modified-bingham"
    assert problem.damper.params == {"f_a": 0.35, "f_b": 0.05, "c_0": 26.7, "c_0v": 3.1, "v_0": 0.5}
    assert problem.sensors.sample_rate_hz == 500.0
    assert len(problem.cases) == 4


def _write(tmp_path, mutate):
    data = tomllib.loads(default_problem_path().read_text())
    mutate(data)
    path = tmp_path / "p.toml"
    path.write_text(_dump(data))
    return path


def _dump(d, prefix=""):
    """Minimal TOML writer for the problem layout (tables of scalars and arrays, arrays of tables)."""
    lines, tables = [], []
    for k, v in d.items():
        if isinstance(v, dict):
            tables.append((k, v))
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            for item in v:
                lines.append(f"[[{prefix}{k}]]")
                lines += [f"{ik} = {_val(iv)}" for ik, iv in item.items()]
        else:
            lines.append(f"{k} = {_val(v)}")
    out = "\n".join(lines)
    for k, v in tables:
        out += f"\n[{prefix}{k}]\n" + _dump(v, prefix=f"{prefix}{k}.")
    return out + "\n"


def _val(v):
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float) and not np.isfinite(v):
        return "nan" if np.isnan(v) else ("inf" if v > 0 else "-inf")
    if isinstance(v, list):
        return "[" + ", ".join(_val(x) for x in v) + "]"
    return repr(v)


@pytest.mark.parametrize("mutate, message", [
    (lambda d: d["structure"].update(mass_kg=[[1.0, 0.1, 0], [0, 1.0, 0], [0, 0, 1.0]]), "mass_kg' is not symmetric"),
    (lambda d: d["structure"].update(mass_kg=[[1.0, 0, 0], [0, -1.0, 0], [0, 0, 1.0]]), "mass_kg' is not positive definite"),
    (lambda d: d["structure"].update(stiffness_n_m=[[1.0, 2.0, 0], [2.0, 1.0, 0], [0, 0, 1.0]]),
     "stiffness_n_m' is not positive definite"),
    (lambda d: d["structure"].update(stiffness_n_m=[[1.0, 0], [0, 1.0]]), "stiffness_n_m' is 2x2"),
    (lambda d: d["structure"].update(damper_location=[-1.0, 0.0]), "damper_location' has 2 entries"),
    (lambda d: d["structure"].update(mass_kg=[[float("nan"), 0, 0], [0, 1.0, 0], [0, 0, 1.0]]), "NaN or inf"),
    (lambda d: d["structure"].pop("stiffness_n_m"), "missing field 'stiffness_n_m'"),
    (lambda d: d["damper"].update(model="magic"), "unknown damper model 'magic'"),
    (lambda d: d["damper"].update(c_0=-2.0), "'c_0' must be >= 0"),
    (lambda d: d["damper"].update(c_0="a lot"), "'c_0' must be a number"),
    (lambda d: d["damper"].update(k_9=1.0), "unknown modified-bingham damper parameter .k_9."),
    (lambda d: d["simulation"].update(time_scal=5.25), "unknown field 'time_scal' .did you mean 'time_scale'"),
    (lambda d: d.update(simulaton={"time_scale": 5.25}), "unknown table 'simulaton' .did you mean 'simulation'"),
    (lambda d: d.update(design={"lpv": {"grid_point": 11}}), "design.lpv.*unknown field 'grid_point' .did you mean"),
    (lambda d: d.update(design={"lvp": {}}), "unknown design table 'lvp'"),
    (lambda d: d.update(design={"nmpc": {"horizon": 1.5}}), "design.nmpc.*'horizon' must be an integer"),
    (lambda d: d["damper"].pop("f_b"), "missing damper parameter.*f_b"),
    (lambda d: d["sensors"].update(lowpass_hz=300.0), "Nyquist"),
    (lambda d: d["simulation"].update(substeps=0), "substeps"),
    (lambda d: d["cases"][0].update(pga_g=-0.2), "pga_g"),
])
def test_bad_problem_fields(tmp_path, mutate, message):
    path = _write(tmp_path, mutate)
    with pytest.raises(StudioInputError, match=message.replace("(", r"\(").replace("'", "'")) as exc:
        load_problem(path)
    assert "p.toml" in str(exc.value)


def test_round_trip_writer_is_faithful(tmp_path):
    path = _write(tmp_path, lambda d: None)
    p = load_problem(path)
    np.testing.assert_array_equal(p.structure.stiffness, load_problem().structure.stiffness)


def test_missing_and_invalid_files(tmp_path):
    with pytest.raises(StudioInputError, match="not found"):
        load_problem(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[structure\nmass = 1")
    with pytest.raises(StudioInputError, match="bad.toml: not valid TOML"):
        load_problem(bad)
