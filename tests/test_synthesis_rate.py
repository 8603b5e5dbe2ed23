"""The rate assumption checked on simulations: largest |rho'| and the fraction beyond the bound."""

from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from studio.errors import StudioInputError
from studio.synthesis.rate import rate_assumption


def _result(v, dt=0.002):
    return SimpleNamespace(outputs={"damper_velocity": np.asarray(v, dtype=float)}, dt=dt)


def test_a_sine_velocity_has_the_rate_its_amplitude_and_frequency_give():
    dt, w, a = 0.002, 2 * np.pi * 2.0, 0.1  # 0.1 m/s at 2 Hz: |rho'| up to a w = 1.257 m/s^2
    t = np.arange(0, 5, dt)
    check = rate_assumption(_result(a * np.sin(w * t), dt), 1.0)
    assert check.max_rho_dot == pytest.approx(a * w, rel=1e-3)
    # |cos| > 1/1.257 for the fraction (2/pi) arccos(1/1.257) of the time
    assert check.rho_dot_beyond_bound_fraction == pytest.approx(2 / np.pi * np.arccos(1.0 / (a * w)), abs=5e-3)
    assert rate_assumption(_result(a * np.sin(w * t), dt), 5.0).rho_dot_beyond_bound_fraction == 0.0
    assert check.row() == {"max_rho_dot": check.max_rho_dot,
                           "rho_dot_beyond_bound_fraction": check.rho_dot_beyond_bound_fraction}


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-1.0, 1.0), min_size=2, max_size=60), st.floats(0.0, 100.0))
def test_fraction_counts_the_differences_beyond_the_bound(v, bound):
    dt = 0.01
    rd = np.abs(np.diff(v)) / dt
    check = rate_assumption(_result(v, dt), bound)
    assert check.max_rho_dot == pytest.approx(rd.max())
    assert check.rho_dot_beyond_bound_fraction == pytest.approx(np.mean(rd > bound))
    assert 0.0 <= check.rho_dot_beyond_bound_fraction <= 1.0


def test_a_design_object_gives_its_bound_and_bad_input_is_refused():
    d = SimpleNamespace(rate_bound=5.0)
    assert rate_assumption(_result([0.0, 0.02]), d).rate_bound == 5.0
    with pytest.raises(StudioInputError, match="damper_velocity"):
        rate_assumption(SimpleNamespace(outputs={}, dt=0.002), 5.0)
    with pytest.raises(StudioInputError, match="rate bound"):
        rate_assumption(_result([0.0, 1.0]), -1.0)
