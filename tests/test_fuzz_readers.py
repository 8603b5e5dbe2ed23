"""Fuzz every reader with random and mutated files: each either reads a file whose numbers are
all finite, or refuses it with a one-line StudioError naming the file (exit 2 in the CLI);
never another exception, never NaN. Profiles in ``tests/_fuzz.py`` (``STUDIO_FUZZ=long``)."""

from __future__ import annotations

import json
import uuid

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from _fuzz import all_finite, examples, json_values, mutated_data, mutated_text, read_or_refuse, toml_values

pytestmark = pytest.mark.fuzz


@pytest.fixture(scope="module")
def scratch(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")


def write(folder, suffix: str, text: str):
    path = folder / f"f{uuid.uuid4().hex[:8]}{suffix}"
    path.write_bytes(text.encode("utf-8", "replace"))
    return path


# -- AT2 ------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def at2_text():
    from studio.excitation import packaged_records

    lines = packaged_records()["el-centro"].read_text().splitlines()
    return "\n".join(lines[:3] + ["NPTS=    300, DT=   .0100 SEC,"] + lines[4:64]) + "\n"


def _check_at2(path):
    from studio.excitation import read_at2

    motion = read_or_refuse(lambda: read_at2(path), str(path))
    if motion is not None:
        assert motion.n >= 1 and np.isfinite(motion.dt) and motion.dt > 0 and np.all(np.isfinite(motion.acc))


@examples(60)
@given(data=st.data())
def test_at2_mutated(at2_text, scratch, data):
    _check_at2(write(scratch, ".AT2", data.draw(mutated_text(at2_text))))


@examples(20)
@given(text=st.text(max_size=300))
def test_at2_random(scratch, text):
    _check_at2(write(scratch, ".AT2", text))


# -- identification CSV ---------------------------------------------------------------------
@pytest.fixture(scope="module")
def csv_texts(tmp_path_factory):
    from studio.identification import ForceData, write_csv
    from studio.identification.experiment import simulate_experiment
    from studio.problem import default_problem

    d = tmp_path_factory.mktemp("csv")
    t = np.arange(200) * 0.002
    xd = 0.1 * np.sin(2 * np.pi * 3 * t)
    v = 4 + 4 * np.sin(2 * np.pi * t)
    direct = write_csv(d / "direct.csv", ForceData(t, xd, v, 26.7 * xd + 0.3 * np.sign(xd)))
    exp = simulate_experiment(default_problem(), duration_s=2.0)
    measured = d / "measured.csv"
    write_csv(measured, exp.signals)
    head = measured.read_text().splitlines()[:201]
    return {"direct": direct.read_text(), "measured": "\n".join(head) + "\n"}


def _check_csv(path, drop_nan):
    from studio.identification import load_csv

    data = read_or_refuse(lambda: load_csv(path, drop_nan=drop_nan), str(path))
    if data is not None:
        assert data.n >= 2 and all_finite(data)


@examples(60)
@given(data=st.data(), form=st.sampled_from(["direct", "measured"]), drop_nan=st.booleans())
def test_identification_csv_mutated(csv_texts, scratch, data, form, drop_nan):
    _check_csv(write(scratch, ".csv", data.draw(mutated_text(csv_texts[form]))), drop_nan)


@examples(20)
@given(text=st.text(max_size=300))
def test_identification_csv_random(scratch, text):
    _check_csv(write(scratch, ".csv", text), False)


# -- problem TOML ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def problem_text():
    from studio.problem import default_problem_path

    return default_problem_path().read_text()


def _check_problem_file(path):
    from studio.problem import load_problem

    problem = read_or_refuse(lambda: load_problem(path), str(path))
    if problem is not None:
        assert all_finite(problem)


@examples(60)
@given(data=st.data())
def test_problem_toml_mutated(problem_text, scratch, data):
    _check_problem_file(write(scratch, ".toml", data.draw(mutated_text(problem_text))))


@examples(60)
@given(data=st.data())
def test_problem_tables_mutated(problem_text, data):
    import tomllib

    from studio.problem import problem_from_dict

    tables = data.draw(mutated_data(tomllib.loads(problem_text), values=toml_values))
    problem = read_or_refuse(lambda: problem_from_dict(tables, source="fuzz-problem.toml"), "fuzz-problem.toml")
    if problem is not None:
        assert all_finite(problem)


# -- study spec -----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def spec_text():
    from pathlib import Path

    return (Path(__file__).resolve().parent.parent / "examples" / "study.toml").read_text()


@examples(50)
@given(data=st.data())
def test_study_spec_mutated(spec_text, scratch, data):
    from studio.study import load_spec

    path = write(scratch, ".toml", data.draw(mutated_text(spec_text)))
    spec = read_or_refuse(lambda: load_spec(path), str(path))
    if spec is not None:
        assert all_finite(spec)


@examples(50)
@given(data=st.data())
def test_study_spec_tables_mutated(spec_text, data):
    import tomllib

    from studio.study import spec_from_dict

    tables = data.draw(mutated_data(tomllib.loads(spec_text), values=toml_values))
    spec = read_or_refuse(lambda: spec_from_dict(tables, source="fuzz-spec.toml"), "fuzz-spec.toml")
    if spec is not None:
        assert all_finite(spec)


# -- design and controller JSON -------------------------------------------------------------
@pytest.fixture(scope="module")
def design_files(tmp_path_factory):
    from studio.codegen import save_controller
    from studio.controllers.clipped_optimal import design_clipped_optimal
    from studio.controllers.lpv import default_design
    from studio.controllers.registry import resolve
    from studio.problem import default_problem

    problem = default_problem()
    d = tmp_path_factory.mktemp("designs")
    default_design(problem).save(d / "lpv.json")
    design_clipped_optimal(problem).save(d / "co.json")
    save_controller(resolve("clipped_optimal", problem), d / "controller.json", problem)
    return {k: json.loads((d / f"{k}.json").read_text()) for k in ("lpv", "co", "controller")}


def _check_design(kind, path):
    from studio.codegen import load_controller
    from studio.controllers.clipped_optimal import ClippedOptimalDesign
    from studio.problem import default_problem
    from studio.synthesis.storage import load_design

    read = {"lpv": lambda: load_design(path), "co": lambda: ClippedOptimalDesign.load(path),
            "controller": lambda: load_controller(path, default_problem())}[kind]
    out = read_or_refuse(read, str(path))
    if kind == "controller" and out is not None:
        assert np.all(np.isfinite(out.x0))
    elif kind == "lpv" and out is not None:
        assert out.verified and all(np.all(np.isfinite(m)) for m in out.controller_matrices(out.rho_max))


@examples(40)
@given(data=st.data(), kind=st.sampled_from(["lpv", "co", "controller"]))
def test_design_and_controller_json_mutated(design_files, scratch, data, kind):
    from studio.fileio import content_hash

    doc = data.draw(mutated_data(design_files[kind], values=json_values))
    if isinstance(doc, dict) and "content_sha256" in design_files[kind] and data.draw(st.booleans()):
        doc["content_sha256"] = content_hash(doc)  # signed again: past the hash, into the fields
    _check_design(kind, write(scratch, ".json", json.dumps(doc)))


@examples(25)
@given(data=st.data(), kind=st.sampled_from(["lpv", "co", "controller"]))
def test_design_and_controller_json_text_mutated(design_files, scratch, data, kind):
    text = json.dumps(design_files[kind], indent=1)
    _check_design(kind, write(scratch, ".json", data.draw(mutated_text(text, max_edits=2))))
