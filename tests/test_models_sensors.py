"""The sensor model as data: each channel's filter, sample rate and noise; the velocities; the
paper's layout as the default."""

import dataclasses

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy import signal

from studio.models.sensors import MEASUREMENT_NAMES, RAW_NAMES, ChannelSpec, SensorModel, SensorSpec, resolve_layout

LEVELS = ("floor1", "floor2", "floor3")


def _run(model: SensorModel, raw: np.ndarray) -> np.ndarray:
    f = model.step_function()
    s = model.initial_state()
    out = []
    for k in range(raw.shape[1]):
        s, m = f(s, raw[:, k])
        out.append(np.asarray(m).ravel())
    return np.array(out).T


def test_default_layout_is_the_papers():
    spec = SensorSpec()
    assert spec.raw_names == RAW_NAMES and spec.measurement_names == MEASUREMENT_NAMES
    assert SensorModel(spec).n_states == 4 * 2 + 1


def test_each_channel_has_its_own_filter_and_rate():
    spec = SensorSpec(lowpass_hz=18.0, channels=(
        ChannelSpec("acceleration", 2, ""), ChannelSpec("acceleration", 0, "", lowpass_hz=0.0),
        ChannelSpec("displacement", 0, "", lowpass_hz=5.0, sample_rate_hz=100.0)))
    spec = resolve_layout(spec, LEVELS, ["damper"], [(0, 1)])
    model = SensorModel(spec)
    t = np.arange(600) * spec.dt
    x = np.sin(2 * np.pi * 3.0 * t) + 0.3 * np.sin(2 * np.pi * 40.0 * t)
    meas = _run(model, np.vstack([x, x, x]))
    # channel 0: the default 18 Hz Butterworth, exactly scipy's
    b, a = signal.butter(2, 18.0, fs=500.0)
    np.testing.assert_allclose(meas[0], signal.lfilter(b, a, x), atol=1e-12)
    # channel 1: unfiltered
    np.testing.assert_array_equal(meas[1], x)
    # channel 2: sampled at 100 Hz (held for 5 loop samples), then its own 5 Hz filter
    held = np.repeat(x[::5], 5)[:x.size]
    b, a = signal.butter(2, 5.0, fs=500.0)
    np.testing.assert_allclose(meas[2], signal.lfilter(b, a, held), atol=1e-12)
    # the damper (ground-floor1) velocity: backward difference of the filtered floor1 displacement
    assert spec.measurement_names[3] == "floor1_vel_m_s"
    np.testing.assert_allclose(meas[3], np.diff(np.r_[0.0, meas[2]]) * 500.0, atol=1e-9)


def test_velocity_of_a_damper_between_two_floors():
    spec = resolve_layout(SensorSpec(channels=(ChannelSpec("displacement", 0, ""), ChannelSpec("displacement", 1, ""))),
                          LEVELS, ["d1", "d2"], [(0, 1), (1, 2)])
    assert [v.name for v in spec.velocities] == ["floor1_vel_m_s", "d2_vel_m_s"]
    model = SensorModel(spec)
    t = np.arange(300) * spec.dt
    x1, x2 = 1e-3 * np.sin(2 * np.pi * 2 * t), 3e-3 * np.sin(2 * np.pi * 2 * t + 0.5)
    meas = _run(model, np.vstack([x1, x2]))
    rel = meas[1] - meas[0]
    np.testing.assert_allclose(meas[3], np.diff(np.r_[0.0, rel]) * 500.0, atol=1e-9)
    # a damper with only one end measured gets no velocity
    spec = resolve_layout(SensorSpec(channels=(ChannelSpec("displacement", 1, ""),)), LEVELS, ["d2"], [(1, 2)])
    assert spec.velocities == () and spec.velocity_of(0) is None


def test_noise_levels_per_channel():
    spec = resolve_layout(SensorSpec(noise_force_n=2.0, channels=(
        ChannelSpec("damper-force", 0, ""), ChannelSpec("acceleration", 0, "", noise=0.05),
        ChannelSpec("damper-displacement", 0, ""))), LEVELS, ["damper"], [(0, 1)])
    np.testing.assert_array_equal(SensorModel(spec).noise_std(), [2.0, 0.05, spec.noise_disp_m])
    assert spec.raw_names == ("damper_force_n", "floor1_acc_m_s2", "damper_disp_m")
    assert spec.velocity_of(0) == "damper_vel_m_s"  # from the damper-displacement channel


def test_unfiltered_layout_keeps_only_the_velocity_state():
    spec = dataclasses.replace(SensorSpec(), lowpass_hz=0.0)
    model = SensorModel(spec)
    assert model.n_states == 1  # no filter states: only the previous base displacement
    raw = np.array([[1e-3, 2e-3], [2e-3, 1e-3], [0.5, 0.4], [0.2, 0.1]])
    meas = _run(model, raw)
    np.testing.assert_array_equal(meas[:4], raw)
    np.testing.assert_allclose(meas[4], [0.5, 0.5])  # (1e-3 - 0) * 500, (2e-3 - 1e-3) * 500


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 4), st.floats(0.5, 240.0), st.sampled_from([500.0, 1000.0, 600.0]))
def test_lowpass_is_scipys_butterworth_bit_for_bit(order, cutoff_hz, fs_hz):
    """The numpy filter design (no scipy.signal import in the workers) equals SciPy's."""
    from studio.models.sensors import lowpass_ss

    assume(cutoff_hz < 0.45 * fs_hz)
    want = signal.tf2ss(*signal.butter(order, cutoff_hz, fs=fs_hz))
    for got, ref in zip(lowpass_ss(cutoff_hz, fs_hz, order), want):
        assert got.shape == ref.shape
        assert np.array_equal(got, ref)


def test_lowpass_has_unit_dc_gain_and_refuses_a_cutoff_above_nyquist():
    from studio.models.sensors import lowpass_ss

    A, B, C, D = lowpass_ss(18.0, 500.0)
    dc = (C @ np.linalg.solve(np.eye(2) - A, B) + D).item()
    assert dc == pytest.approx(1.0, rel=1e-12)
    assert np.abs(np.linalg.eigvals(A)).max() < 1.0
    with pytest.raises(ValueError, match="half the sample rate"):
        lowpass_ss(250.0, 500.0)
