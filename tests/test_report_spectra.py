"""Response spectra and intensity measures (eqsig) against closed forms."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from studio.errors import StudioInputError
from studio.excitation import G_ACC
from studio.report.spectra import arias_intensity, record_measures, response_spectrum, significant_duration


def sine(amplitude, freq_hz, periods, per_period=400):
    dt = 1.0 / (freq_hz * per_period)
    t = np.arange(int(periods * per_period) + 1) * dt
    return amplitude * np.sin(2 * np.pi * freq_hz * t), dt, t


def test_undamped_oscillator_under_a_sine_from_rest():
    """u'' + w^2 u = -A sin(W t), u(0) = u'(0) = 0: u = -A/(w^2 - W^2) (sin W t - W/w sin w t)."""
    A, f_in = 2.0, 1.3
    acc, dt, t = sine(A, f_in, 12)
    W = 2 * np.pi * f_in
    periods = np.array([0.25, 0.5, 1.1, 2.0])
    sp = response_spectrum(acc, dt, periods, damping=0.0)
    for T, sd, psa in zip(periods, sp.sd_m, sp.psa_m_s2):
        w = 2 * np.pi / T
        u = -A / (w**2 - W**2) * (np.sin(W * t) - W / w * np.sin(w * t))
        assert sd == pytest.approx(np.max(np.abs(u)), rel=2e-3), T
        assert psa == pytest.approx(w**2 * sd, rel=1e-6)


def test_damped_oscillator_at_resonance_reaches_the_steady_amplitude():
    """At resonance the steady amplitude of u'' + 2 z w u' + w^2 u = -A sin(w t) is A / (2 z w^2)."""
    A, f, z = 1.0, 2.0, 0.05
    acc, dt, _ = sine(A, f, 60)
    w = 2 * np.pi * f
    sp = response_spectrum(acc, dt, [1 / f], damping=z)
    assert sp.sd_m[0] == pytest.approx(A / (2 * z * w**2), rel=0.01)


def test_arias_intensity_and_significant_duration_of_a_sine():
    A, f, n = 3.0, 5.0, 40
    acc, dt, t = sine(A, f, n)
    T = n / f
    assert arias_intensity(acc, dt) == pytest.approx(np.pi / (2 * G_ACC) * A**2 * T / 2, rel=1e-4)
    t5, t95 = significant_duration(acc, dt)
    assert t95 - t5 == pytest.approx(0.9 * T, abs=0.5 / f)  # the Husid curve of a sine is a line with ripple
    m = record_measures(acc, dt)
    assert m["pga_g"] == pytest.approx(A / G_ACC, rel=1e-4) and m["d5_95_s"] == pytest.approx(t95 - t5)


def test_time_compression_shifts_the_spectrum():
    """A record played s times faster has, at period T / s, the spectrum the original has at T."""
    rng = np.random.default_rng(3)
    acc = np.convolve(rng.standard_normal(3000), np.ones(8) / 8, mode="same")
    dt, s = 0.01, 5.25
    periods = np.array([0.3, 0.6, 1.2])
    a = response_spectrum(acc, dt, periods)
    b = response_spectrum(acc, dt / s, periods / s)
    assert b.psa_m_s2 == pytest.approx(a.psa_m_s2, rel=1e-6)  # PSA is unchanged...
    assert b.sd_m == pytest.approx(a.sd_m / s**2, rel=1e-6)          # ...SD shrinks by s^2


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 10_000), c=st.floats(0.1, 10.0), s=st.floats(1.0, 8.0))
def test_intensity_scaling_properties(seed, c, s):
    """Scaling the record by c multiplies I_a by c^2 and keeps the significant duration; playing
    it s times faster divides both by s."""
    acc = np.random.default_rng(seed).standard_normal(800) * np.hanning(800)
    dt = 0.01
    base, scaled, faster = record_measures(acc, dt), record_measures(c * acc, dt), record_measures(acc, dt / s)
    assert scaled["arias_m_s"] == pytest.approx(c**2 * base["arias_m_s"], rel=1e-9)
    assert scaled["d5_95_s"] == pytest.approx(base["d5_95_s"], rel=1e-9, abs=1e-12)
    assert faster["arias_m_s"] == pytest.approx(base["arias_m_s"] / s, rel=1e-9)
    assert faster["d5_95_s"] == pytest.approx(base["d5_95_s"] / s, rel=1e-9)


def test_bad_input_is_named():
    with pytest.raises(StudioInputError, match="periods"):
        response_spectrum(np.ones(10), 0.01, [0.0, 1.0])
    with pytest.raises(StudioInputError, match="dt"):
        arias_intensity(np.ones(10), -1.0)
    with pytest.raises(StudioInputError, match="finite"):
        record_measures([1.0, np.nan], 0.01)
