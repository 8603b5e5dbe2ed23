"""Safety of generated controllers: NaN, inf and out-of-range measurements give 0 V and a fault
flag and leave the state unchanged; the output is always finite and within [0, v_max]."""

import shutil

import casadi as ca
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from studio.codegen import (FAULT_NONFINITE, FAULT_NUMERIC, FAULT_RANGE, GeneratedController, ReferenceController,
                            SafetyLimits, generate)
from studio.controllers.base import CasadiController
from studio.controllers.clipped_optimal import ClippedOptimal, design_clipped_optimal
from studio.models.sensors import N_MEAS

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")


@pytest.fixture(scope="module")
def gen(problem, tmp_path_factory):
    co = ClippedOptimal(design_clipped_optimal(problem))
    d = tmp_path_factory.mktemp("c_safety")
    generate(co, problem, d)
    return {"co": co, "dir": d, "c": GeneratedController(d), "c32": GeneratedController(d, real="float"),
            "twin": ReferenceController(co, problem), "limits": SafetyLimits.from_problem(problem).channel_limits()}


def _excite(ctl, n=200, seed=0):
    """Drive a controller to a non-trivial state (a few hundred plausible raw samples)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.002
    for k in range(n):
        ctl.step([2e-3 * np.sin(9 * t[k]), 4e-3 * np.sin(9 * t[k] + 0.3), 2 * np.sin(13 * t[k]), 3 * np.cos(11 * t[k])]
                 + rng.normal(size=4) * [2e-5, 2e-5, 0.01, 0.01])


def test_limits_come_from_the_problem(problem):
    lim = SafetyLimits.from_problem(problem)
    assert lim.disp_m == pytest.approx(1.5 * problem.damper.stroke_m)
    assert lim.acc_m_s2 == pytest.approx(1.7 * 9.81)


@pytest.mark.parametrize("real", ["double", "float"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("channel", range(4))
def test_non_finite_measurement_gives_0v_fault_and_keeps_the_state(gen, real, bad, channel):
    c = gen["c"] if real == "double" else gen["c32"]
    c.reset()
    _excite(c)
    before = c.state
    good = [1e-3, 2e-3, 0.5, -0.5]
    raw = list(good)
    raw[channel] = bad
    assert c.step(raw) == 0.0
    assert c.fault_code == FAULT_NONFINITE and c.fault and c.fault_count == 1
    np.testing.assert_array_equal(c.state, before)
    assert np.all(np.isfinite(c.state))
    # the bad sample is skipped: the next samples are those of a run without it
    ref = GeneratedController(gen["dir"], real=real)
    _excite(ref)
    for k in range(50):
        assert c.step(good) == ref.step(good)
    np.testing.assert_array_equal(c.state, ref.state)
    assert c.fault and c.fault_code == 0  # latched, but this sample is fine


@pytest.mark.parametrize("channel", range(4))
def test_out_of_range_measurement_gives_0v_and_a_fault(gen, channel):
    c, lim = gen["c"], gen["limits"]
    c.reset()
    _excite(c)
    before = c.state
    raw = np.array([1e-3, 2e-3, 0.5, -0.5])
    for sign in (1, -1):
        raw_bad = raw.copy()
        raw_bad[channel] = sign * lim[channel] * (1 + 1e-9)
        assert c.step(raw_bad) == 0.0 and c.fault_code == FAULT_RANGE
        np.testing.assert_array_equal(c.state, before)
    raw_ok = raw.copy()
    raw_ok[channel] = lim[channel]  # the limit itself is valid
    c.step(raw_ok)
    assert c.fault_code == 0 and c.fault_count == 2


def test_non_finite_computation_is_a_fault(problem, tmp_path):
    """A controller that computes inf from valid data (1/x at x = 0) is caught after the math."""
    xc, meas = ca.SX.sym("xc", 1), ca.SX.sym("meas", N_MEAS)
    f = ca.Function("inv", [xc, meas], [xc + 1, 1.0 / meas[0]])
    generate(CasadiController("inverse", f, [0.0]), problem, tmp_path)
    c = GeneratedController(tmp_path)
    assert c.step([0.0, 0.0, 0.0, 0.0]) == 0.0 and c.fault_code == FAULT_NUMERIC
    assert np.all(c.state == 0)
    # a valid but huge command is saturated, not a fault; a negative one is clipped to 0
    assert c.step([1e-9, 0.0, 0.0, 0.0]) == problem.damper.v_max and c.fault_code == 0
    assert c.step([-1e-3, 0.0, 0.0, 0.0]) == 0.0 and c.fault_code == 0


def _raw_value(limit):
    return st.one_of(st.floats(-1.2 * limit, 1.2 * limit), st.floats(allow_nan=True, allow_infinity=True),
                     st.sampled_from([np.nan, np.inf, -np.inf, 0.0, limit, -limit]))


def _raw_sample(limits):
    return st.tuples(*(_raw_value(float(x)) for x in limits))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_random_inputs_keep_output_bounded_state_finite_and_match_python(gen, data):
    c, twin, lim = gen["c"], gen["twin"], gen["limits"]
    seq = data.draw(st.lists(_raw_sample(lim), min_size=1, max_size=40))
    c.reset()
    twin.reset()
    for raw in seq:
        raw = np.array(raw, dtype=float)
        v, v_ref = c.step(raw), twin.step(raw)
        expect_fault = (0 if np.all(np.isfinite(raw)) else FAULT_NONFINITE) | \
                       (FAULT_RANGE if np.any(np.abs(raw[np.isfinite(raw)]) > lim[np.isfinite(raw)]) else 0)
        assert c.fault_code == twin.fault_code == expect_fault
        assert np.isfinite(v) and 0.0 <= v <= 8.0
        if expect_fault:
            assert v == 0.0
        assert v == pytest.approx(v_ref, abs=1e-9)
        assert np.all(np.isfinite(c.state))
        np.testing.assert_allclose(c.state, twin.state, rtol=1e-9, atol=1e-9)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seq=st.lists(st.tuples(*(st.floats(allow_nan=True, allow_infinity=True) for _ in range(4))), min_size=1,
                    max_size=30))
def test_single_precision_build_output_always_within_bounds(gen, seq):
    c = gen["c32"]
    c.reset()
    for raw in seq:
        v = c.step(raw)
        assert np.isfinite(v) and 0.0 <= v <= 8.0
        assert np.all(np.isfinite(c.state))
