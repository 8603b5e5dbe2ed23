"""Tests of studio.excitation.motion: the constant g and GroundMotion (validation, scaling,
time scaling, resampling, padding, table motion). Expected numbers come from analytic results or
the record headers, never from a previous run of the code under test."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from studio.errors import StudioInputError
from studio.excitation import G, G_ACC, GroundMotion


# ---------------------------------------------------------------------------------------------
# the constant g
# ---------------------------------------------------------------------------------------------
def test_g_is_the_papers_value():
    # Table I of the paper: 0.2 g = 196.2 cm/s^2
    assert G_ACC == 9.81
    assert G == G_ACC
    assert 0.2 * G_ACC * 100 == pytest.approx(196.2)


# ---------------------------------------------------------------------------------------------
# GroundMotion basics
# ---------------------------------------------------------------------------------------------
def test_ground_motion_is_an_immutable_copy():
    src = np.array([0.0, 1.0, -2.0, 0.5])
    gm = GroundMotion("x", 0.1, src)
    src[1] = 99.0
    assert gm.acc[1] == 1.0
    with pytest.raises(ValueError):
        gm.acc[0] = 1.0
    assert gm.n == 4
    assert gm.duration == pytest.approx(0.3)
    np.testing.assert_allclose(gm.time, [0.0, 0.1, 0.2, 0.3])
    assert gm.pga == 2.0
    assert gm.pga_g == 2.0 / G_ACC
    assert gm == GroundMotion("x", 0.1, [0.0, 1.0, -2.0, 0.5])
    assert hash(gm) == hash(GroundMotion("x", 0.1, [0.0, 1.0, -2.0, 0.5]))


@pytest.mark.parametrize(
    "dt, acc",
    [(0.0, [1.0]), (-0.01, [1.0]), (float("nan"), [1.0]), (0.01, []),
     (0.01, [[1.0, 2.0]]), (0.01, [1.0, float("nan")]), (0.01, [float("inf")])],
)
def test_ground_motion_rejects_bad_input(dt, acc):
    with pytest.raises(StudioInputError):
        GroundMotion("bad", dt, acc)


# ---------------------------------------------------------------------------------------------
# transformations
# ---------------------------------------------------------------------------------------------
@settings(max_examples=60, deadline=None)
@given(pga=st.floats(min_value=1e-4, max_value=20.0, allow_nan=False, allow_infinity=False))
def test_scaled_to_pga_is_exact(pga, el_centro):
    base = el_centro
    gm = base.scaled_to_pga(pga)
    assert gm.pga == pga * G_ACC  # bit for bit
    assert gm.pga_g == pytest.approx(pga, rel=1e-15)
    # a pure amplitude scaling: same shape, same dt, same name
    np.testing.assert_allclose(gm.acc, base.acc * (pga / base.pga_g), rtol=1e-13, atol=0)
    assert gm.dt == base.dt and gm.name == base.name


@pytest.mark.parametrize("bad", [0.0, -0.2, float("nan"), float("inf"), "x", None])
def test_scaled_to_pga_rejects_bad_values(bad, el_centro):
    with pytest.raises(StudioInputError):
        el_centro.scaled_to_pga(bad)


def test_scaled_to_pga_rejects_zero_record():
    with pytest.raises(StudioInputError):
        GroundMotion("zeros", 0.01, np.zeros(10)).scaled_to_pga(0.2)


def test_time_scaled_keeps_values_and_divides_dt(el_centro):
    base = el_centro
    fast = base.time_scaled(4.0)
    assert np.array_equal(fast.acc, base.acc)
    assert fast.dt == 0.01 / 4.0
    assert fast.duration == pytest.approx(base.duration / 4.0)
    assert fast.pga == base.pga
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(StudioInputError):
            base.time_scaled(bad)


@settings(max_examples=40, deadline=None)
@given(new_dt=st.floats(min_value=1e-3, max_value=0.3))
def test_resampled_preserves_a_linear_ramp(new_dt):
    t = np.arange(101) * 0.01  # 0 .. 1 s
    gm = GroundMotion("ramp", 0.01, 3.0 - 2.0 * t)
    rs = gm.resampled(new_dt)
    t_new = rs.time
    assert rs.dt == new_dt
    assert t_new[-1] <= gm.duration + 1e-12
    assert gm.duration - t_new[-1] < new_dt  # the grid covers [0, duration]
    np.testing.assert_allclose(rs.acc, 3.0 - 2.0 * t_new, rtol=0, atol=1e-12)


def test_resampled_exact_grid_count():
    gm = GroundMotion("ramp", 0.01, np.linspace(0.0, 1.0, 101))
    assert gm.resampled(0.002).n == 501
    assert gm.resampled(0.003).n == 334  # floor(1 / 0.003) + 1
    with pytest.raises(StudioInputError):
        gm.resampled(0.0)


def test_padded_appends_zeros(el_centro):
    base = el_centro
    pad = base.padded(5.0)
    assert pad.n == base.n + 500
    assert np.array_equal(pad.acc[: base.n], base.acc)
    assert not pad.acc[base.n:].any()
    assert base.padded(0.0) == base
    with pytest.raises(StudioInputError):
        base.padded(-1.0)


def test_table_motion_of_a_sine_matches_analytic_amplitudes():
    amp, f_hz, periods = 2.0, 1.5, 10
    omega = 2 * np.pi * f_hz
    dt = 0.001
    t = np.arange(int(round(periods / f_hz / dt)) + 1) * dt
    gm = GroundMotion("sine", dt, amp * np.sin(omega * t))
    vel, disp = gm.table_motion()
    assert vel.shape == disp.shape == (gm.n,)
    # steady state of a = A sin(w t): v = -A/w cos(w t), d = -A/w^2 sin(w t)
    assert np.max(np.abs(disp)) == pytest.approx(amp / omega**2, rel=0.02)
    assert np.max(np.abs(vel)) == pytest.approx(amp / omega, rel=0.02)
    analytic = -amp / omega**2 * np.sin(omega * t)
    np.testing.assert_allclose(disp, analytic, atol=0.02 * amp / omega**2)
    assert disp[0] == 0.0 and disp[-1] == 0.0


def test_table_motion_returns_home_and_is_consistent(el_centro):
    vel, disp = el_centro.table_motion()
    dt = el_centro.dt
    assert disp[0] == 0.0 and abs(disp[-1]) < 1e-12
    assert vel[0] == pytest.approx(vel[-1], abs=1e-12)
    # the displacement is the trapezoidal integral of the velocity
    d_check = np.concatenate([[0.0], np.cumsum((vel[1:] + vel[:-1]) * dt / 2)])
    np.testing.assert_allclose(disp, d_check, atol=1e-9)
