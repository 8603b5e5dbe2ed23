"""Tests of studio.excitation.synthetic: the chirp, the Clough-Penzien / Kanai-Tajimi stochastic
records and their suite. Expected numbers come from analytic results (sweep phase, envelope,
Clough-Penzien spectrum), never from a previous run of the code under test."""

from __future__ import annotations

import re

import numpy as np
import pytest
from scipy.signal import welch

from studio.errors import StudioInputError
from studio.excitation import G_ACC, chirp, kanai_tajimi, suite


# ---------------------------------------------------------------------------------------------
# chirp
# ---------------------------------------------------------------------------------------------
def crossings(x: np.ndarray) -> int:
    s = np.sign(x)
    s = s[s != 0]
    return int(np.count_nonzero(s[1:] != s[:-1]))


def test_chirp_peak_duration_and_sweep():
    f0, f1, big_t, dt = 1.0, 10.0, 70.0, 0.002
    c = chirp()
    assert c.n == 35001 and c.dt == dt
    assert c.duration == pytest.approx(big_t)
    assert c.pga == 2.0
    assert c.acc[0] == 0.0 and c.acc[-1] == pytest.approx(0.0, abs=1e-12)  # tapered ends

    def phase(t):  # rad, linear sweep from f0 to f1
        return 2 * np.pi * (f0 * t + (f1 - f0) * t**2 / (2 * big_t))

    t = c.time
    for a, b in [(1.0, 3.0), (34.0, 36.0), (67.0, 69.0)]:
        window = (t >= a) & (t <= b)
        expected = (phase(b) - phase(a)) / np.pi  # two crossings per cycle
        assert abs(crossings(c.acc[window]) - expected) <= 1.5, (a, b)
    # instantaneous frequency about 1 Hz at the start, 10 Hz at the end
    first = crossings(c.acc[(t > 0.5) & (t <= 1.5)]) / 2
    last = crossings(c.acc[(t >= 68.5) & (t < 69.5)]) / 2
    assert first == pytest.approx(1.0, abs=0.6)
    assert last == pytest.approx(10.0, abs=0.6)


def test_chirp_amplitude_varies_and_options():
    c = chirp(f0_hz=2.0, f1_hz=5.0, duration_s=20.0, dt=0.005, peak_acc_m_s2=3.0)
    assert c.pga == 3.0 and c.n == 4001
    # envelope 0.55 + 0.45 sin(2 pi t / 5): 1.0 at t = 1.25 s + k 5 s, 0.1 at 3.75 s + k 5 s.
    # Within +-0.2 s (more than one 3-4 Hz cycle) the envelope stays above 0.986 near a maximum
    # and below 0.55 - 0.45 cos(2 pi 0.2 / 5) = 0.114 near a minimum.
    t = c.time
    for k in range(4):
        hi = np.max(np.abs(c.acc[np.abs(t - (1.25 + 5 * k)) < 0.2]))
        lo = np.max(np.abs(c.acc[np.abs(t - (3.75 + 5 * k)) < 0.2]))
        assert 0.9 * 3.0 < hi <= 3.0
        assert 0.09 < lo / hi < 0.125
    assert np.array_equal(chirp(seed=3).acc, chirp(seed=3).acc)
    assert not np.array_equal(chirp(seed=3).acc, chirp().acc)
    with pytest.raises(StudioInputError):
        chirp(f1_hz=300.0)  # above the Nyquist frequency of dt = 0.002 s
    with pytest.raises(StudioInputError):
        chirp(peak_acc_m_s2=0.0)
    with pytest.raises(StudioInputError):
        chirp(duration_s=-1.0)


# ---------------------------------------------------------------------------------------------
# stochastic records
# ---------------------------------------------------------------------------------------------
def test_kanai_tajimi_deterministic_and_exact_pga():
    a = kanai_tajimi(seed=7)
    b = kanai_tajimi(seed=7)
    c = kanai_tajimi(seed=8)
    assert np.array_equal(a.acc, b.acc) and a == b
    assert not np.allclose(a.acc, c.acc)
    assert a.pga == 0.3 * G_ACC
    assert a.n == 2001 and a.dt == 0.01 and a.duration == pytest.approx(20.0)
    assert a.name == "kt-seed7"
    assert kanai_tajimi(pga_g=0.55, name="x").pga == 0.55 * G_ACC


def test_kanai_tajimi_envelope():
    gm = kanai_tajimi(duration_s=40.0, seed=1)
    t, acc = gm.time, gm.acc
    assert acc[0] == 0.0  # (t / t1)^2 = 0 at t = 0
    rms = lambda lo, hi: float(np.sqrt(np.mean(acc[(t >= lo) & (t < hi)] ** 2)))  # noqa: E731
    strong = rms(2.0, 10.0)
    # quadratic rise: mean of (t/2)^4 over [0, 1) is 1/80 -> rms ratio 0.11
    assert rms(0.0, 1.0) < 0.3 * strong
    # exp(-0.25 (t - 10)): about 0.05 over 20..30 s (rms of the envelope there)
    assert rms(20.0, 30.0) < 0.2 * strong
    with pytest.raises(StudioInputError):
        kanai_tajimi(envelope=(5.0, 2.0, 0.25))
    with pytest.raises(StudioInputError):
        kanai_tajimi(envelope=(1.0, 2.0))
    with pytest.raises(StudioInputError):
        kanai_tajimi(omega_g=-1.0)


def cp_psd(w, wg, zg, wf, zf):
    kt = (wg**4 + 4 * zg**2 * wg**2 * w**2) / ((wg**2 - w**2) ** 2 + 4 * zg**2 * wg**2 * w**2)
    cp = w**4 / ((wf**2 - w**2) ** 2 + 4 * zf**2 * wf**2 * w**2)
    return kt * cp


@pytest.mark.parametrize("omega_g", [10.0, 15.6, 25.0])
def test_kanai_tajimi_spectrum_peaks_near_omega_g(omega_g):
    gm = kanai_tajimi(
        duration_s=300.0, omega_g=omega_g, zeta_g=0.3, envelope=(0.0, 300.0, 0.0), seed=11
    )
    f, p = welch(gm.acc, fs=1.0 / gm.dt, nperseg=1024)
    w_peak = 2 * np.pi * f[np.argmax(p)]
    assert omega_g / 1.5 < w_peak < 1.5 * omega_g


def test_kanai_tajimi_spectrum_shape_matches_clough_penzien():
    wg, zg, wf, zf = 15.6, 0.6, 1.5, 0.6  # the defaults
    gm = kanai_tajimi(duration_s=300.0, envelope=(0.0, 300.0, 0.0), seed=3)
    f, p = welch(gm.acc, fs=1.0 / gm.dt, nperseg=512)
    w = 2 * np.pi * f
    band = (w > 3.0) & (w < 80.0)
    ratio = p[band] / cp_psd(w[band], wg, zg, wf, zf)
    ratio /= ratio.mean()
    assert np.mean(np.abs(ratio - 1.0)) < 0.15
    # the high-pass: little power far below omega_f compared to the plateau
    # (|H_CP|^2 < 0.03 for w < 0.6 rad/s, while the plateau is about 1 to 1.8)
    f4, p4 = welch(gm.acc, fs=1.0 / gm.dt, nperseg=8192)
    w4 = 2 * np.pi * f4
    low = p4[(w4 > 0.05) & (w4 < 0.6)].mean() / p4[(w4 > 3.0) & (w4 < 80.0)].mean()
    assert low < 0.05


def test_suite_reproducible_and_named():
    a = suite(4, seed=5, duration_s=8.0)
    b = suite(4, seed=5, duration_s=8.0)
    assert [g.name for g in a] == ["kt-000", "kt-001", "kt-002", "kt-003"]
    assert a == b
    assert all(g.duration == pytest.approx(8.0) and g.pga == 0.3 * G_ACC for g in a)
    assert len({g.acc.tobytes() for g in a}) == 4
    assert suite(2, seed=5, duration_s=8.0) == a[:2]  # record i does not depend on n
    assert suite(2, seed=6, duration_s=8.0)[0] != a[0]
    for g in a:
        og = float(re.search(r"omega_g=([0-9.]+)", g.source).group(1))
        zg = float(re.search(r"zeta_g=([0-9.]+)", g.source).group(1))
        assert 10.0 <= og <= 25.0 and 0.4 <= zg <= 0.8
    fixed = suite(2, seed=5, duration_s=8.0, omega_g=12.0)
    assert all("omega_g=12 " in g.source for g in fixed)
    with pytest.raises(StudioInputError):
        suite(2, seed=5, name="x")
    with pytest.raises(StudioInputError):
        suite(0)
    with pytest.raises(StudioInputError):
        suite(2, bogus=1)
