"""LPV designs kept on disk: found again, checked again, never trusted blindly."""

import json

import numpy as np
import pytest

from studio.controllers import design_cache


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("STUDIO_DESIGN_CACHE", str(tmp_path / "designs"))
    return tmp_path / "designs"


def test_second_design_comes_from_the_cache_and_is_verified_again(problem, cache):
    first, cached = design_cache.lpv_design(problem, rate_bound=10.0)
    assert not cached and first.verified
    files = list(cache.iterdir())
    assert len(files) == 1 and files[0].name.startswith("lpv-")
    second, cached = design_cache.lpv_design(problem, rate_bound=10.0)
    assert cached and second.verified and second.gamma == first.gamma
    assert second.verification is not first.verification  # verified again, on load
    for a, b in zip(first.controller_matrices(0.1), second.controller_matrices(0.1)):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12)
    # the problem's own grid is no explicit setting: the same design as no settings at all
    assert design_cache.lpv_path(problem, {}) == design_cache.lpv_path(problem, {"grid_points": problem.design.lpv.grid_points})
    assert design_cache.lpv_path(problem, {"rate_bound": 10.0}) != design_cache.lpv_path(problem, {})


def test_a_damaged_or_foreign_file_is_designed_anew(problem, cache):
    design, _ = design_cache.lpv_design(problem, rate_bound=10.0)
    path = design_cache.lpv_path(problem, {"rate_bound": 10.0})
    data = json.loads(path.read_text())
    data["X"][0][0] *= 1.5  # the stored solution no longer rebuilds the stored controller
    path.write_text(json.dumps(data))
    again, cached = design_cache.lpv_design(problem, rate_bound=10.0)
    assert not cached and again.verified and json.loads(path.read_text())["X"][0][0] == pytest.approx(design.X[0, 0])
    other = problem.with_damper(c_0=problem.damper.params["c_0"] * 1.1)
    assert design_cache.lpv_path(other, {"rate_bound": 10.0}) != path  # another damper, another key
    foreign = design_cache.lpv_path(other, {"rate_bound": 10.0})
    foreign.write_text(path.read_text())  # a design of the first problem under the second's key
    assert design_cache._load_verified(foreign, other) is None
