"""The simulated identification experiment, the force reconstruction from the base's equation of
motion, and identification through the whole measured-signal path (paper section III)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from studio.errors import StudioInputError
from studio.identification import (
    MeasuredSignals,
    NoiseLevels,
    compare_models,
    needs_table_acc,
    reconstruct_force,
    simulate_experiment,
    zero_phase_lowpass,
)
from studio.problem import default_problem

TRUTH = dict(default_problem().damper.params)  # the paper's device


@pytest.fixture(scope="module")
def clean(problem):
    return simulate_experiment(problem, noise=NoiseLevels(), noise_seed=None)


@pytest.fixture(scope="module")
def noisy(problem):
    return simulate_experiment(problem, noise_seed=0)


def rel_err(params, truth):
    return {k: (v - truth[k]) / truth[k] for k, v in params.items()}


def test_experiment_matches_the_paper_and_the_limits(clean, problem):
    s = clean.signals
    assert s.n == 35001 and s.dt == pytest.approx(0.002)
    assert clean.info["shaker_ok"], clean.info["shaker"]
    # base velocity in the paper's operating range, damper stroke respected
    assert 0.2 < clean.info["peak_base_velocity_m_s"] < 0.3
    assert clean.info["peak_base_drift_m"] < problem.damper.stroke_m
    # voltage: 2 Hz sine between 0 and 5 V
    assert s.voltage.min() == pytest.approx(0.0, abs=0.01) and s.voltage.max() == pytest.approx(5.0, abs=0.01)
    spec = np.abs(np.fft.rfft(s.voltage - s.voltage.mean()))
    f = np.fft.rfftfreq(s.n, s.dt)
    assert f[np.argmax(spec)] == pytest.approx(2.0, abs=0.02)
    assert clean.truth_params == pytest.approx(TRUTH)


def test_noise_levels_are_the_stated_ones(clean, noisy, problem):
    assert noisy.noise.disp_m == problem.sensors.noise_disp_m == 2e-5
    assert noisy.noise.acc_m_s2 == 0.01 and noisy.noise.voltage_v == 0.01
    d = noisy.signals.base_disp - clean.signals.base_disp
    a = noisy.signals.base_acc - clean.signals.base_acc
    assert np.std(d) == pytest.approx(2e-5, rel=0.03)
    assert np.std(a) == pytest.approx(0.01, rel=0.03)


def test_reconstruction_is_the_filtered_true_force(clean, problem):
    """The base equation is exact: the reconstructed force equals the plant's damper force passed
    through the same zero-phase filter, up to the finite-difference error of the velocities."""
    d = reconstruct_force(clean.signals, problem.structure, 18.0)
    lf = zero_phase_lowpass(clean.truth.force, 18.0, 500.0)
    m = d.weight > 0
    assert np.sqrt(np.mean((d.force - lf)[m] ** 2)) < 1e-4
    assert np.sqrt(np.mean((d.velocity - zero_phase_lowpass(clean.truth.velocity, 18.0, 500.0))[m] ** 2)) < 1e-4
    # the filtered force is not the force: the Coulomb jumps are smeared (what the regressor handles)
    assert np.sqrt(np.mean((d.force - clean.truth.force)[m] ** 2)) > 0.05
    assert d.info["table_acc_used"] is False and not needs_table_acc(problem.structure)


def test_coupled_base_mass_needs_and_uses_the_table_acceleration(problem):
    M = problem.structure.mass.copy()
    M[0, 1] = M[1, 0] = 0.1
    pr = dataclasses.replace(problem, structure=dataclasses.replace(problem.structure, mass=M))
    assert needs_table_acc(pr.structure)
    exp = simulate_experiment(pr, noise=NoiseLevels(), noise_seed=None, duration_s=20.0)
    s = exp.signals
    no_ag = MeasuredSignals(s.time, s.base_disp, s.floor1_disp, s.base_acc, s.voltage, None)
    with pytest.raises(StudioInputError, match="missing column table_acc_m_s2"):
        reconstruct_force(no_ag, pr.structure)
    d = reconstruct_force(s, pr.structure)
    lf = zero_phase_lowpass(exp.truth.force, 18.0, 500.0)
    m = d.weight > 0
    assert np.sqrt(np.mean((d.force - lf)[m] ** 2)) < 2e-3


def test_unmeasured_coupling_is_refused(problem):
    K = problem.structure.stiffness.copy()
    K[0, 2] = K[2, 0] = -10.0
    st = dataclasses.replace(problem.structure, stiffness=K)
    s = simulate_experiment(problem, noise=NoiseLevels(), duration_s=2.0).signals
    with pytest.raises(StudioInputError, match="couples to floor"):
        reconstruct_force(s, st)


def test_noise_free_reconstruction_path_within_half_percent(clean, problem):
    cmp = compare_models(clean.signals, problem, starts=8)
    err = rel_err(cmp.modified.params, TRUTH)
    # measured: largest error 0.39 % (f_b), from the filter's residual effect on the viscous term
    assert max(abs(e) for e in err.values()) < 0.005, err
    assert cmp.modified.identifiable


def test_realistic_noise_reconstruction_path_within_5_percent(noisy, problem):
    cmp = compare_models(noisy.signals, problem, starts=8)
    fit = cmp.modified
    err = rel_err(fit.params, TRUTH)
    assert max(abs(e) for e in err.values()) < 0.05, err
    for k in TRUTH:
        assert abs(fit.params[k] - TRUTH[k]) < 3 * fit.std_errors[k], (k, fit.params[k], fit.std_errors[k])
        assert fit.std_errors[k] < 0.05 * TRUTH[k]
    # correlated residuals after filtering: the standard errors are inflated accordingly
    assert fit.stats.correlation_time > 3
    # paper-like comparison: with the modified model as the truth the standard one is much worse
    assert cmp.standard.rms_n > 3 * fit.rms_n
    assert cmp.rms_improvement_pct > 50


def test_bouc_wen_truth_both_fits(problem):
    exp = simulate_experiment(problem, truth="bouc-wen", noise_seed=0)
    assert exp.info["shaker_ok"]
    cmp = compare_models(exp.signals, problem, starts=8)
    for fit in (cmp.modified, cmp.standard):
        assert all(v >= 0 for v in fit.params.values())
        # mismatch: a few percent of the force RMS remains unexplained (measured 7.8 %)
        assert 0.03 < fit.nrms < 0.15
    # nested models: the modified one is at least as good; under mismatch only marginally
    assert cmp.modified.rms_n <= cmp.standard.rms_n * (1 + 1e-6)
    assert cmp.rms_improvement_pct < 10


def test_reproduce_section(tmp_path, problem):
    from studio.paper.identification import reproduce_section

    out = reproduce_section(problem, tmp_path, quick=True)
    doc = json.loads(json.dumps(out))
    assert set(doc["modified"]["params"]) == set(TRUTH)
    assert set(doc["standard"]["params"]) == {"f_a", "f_b", "c_0", "c_0v"}
    assert doc["rms_improvement_pct"] == pytest.approx(
        100 * (doc["standard"]["rms_n"] - doc["modified"]["rms_n"]) / doc["standard"]["rms_n"])
    assert max(abs(e) for e in doc["modified"]["relative_error_pct"].values()) < 5
    assert doc["bouc_wen_truth"]["modified"]["rms_n"] > 0
    for name in (doc["figure"], doc["bouc_wen_truth"]["figure"]):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
