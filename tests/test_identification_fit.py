"""Fitting: IPOPT multi-start on direct-form data, least squares for the standard Bingham model,
uncertainty, identifiability warnings and solver failures.

Direct-form data come from the simulated chirp experiment's base velocity and voltage with the
force of the exact model (``ca.sign``), so the answer is known exactly.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from studio.errors import SolverError, StudioInputError
from studio.identification import (
    FitResult,
    ForceData,
    IdentifiabilityWarning,
    NoiseLevels,
    fit_bingham_ls,
    fit_nonlinear,
    identify,
    select_moving,
    simulate_experiment,
    start_ranges,
)
from studio.models.dampers import make_damper
from studio.problem import default_problem

TRUTH = dict(default_problem().damper.params)  # the paper's device


@pytest.fixture(scope="module")
def experiment():
    return simulate_experiment(default_problem(), noise=NoiseLevels(), noise_seed=None)


@pytest.fixture(scope="module")
def direct(experiment):
    """Exact modified-Bingham force at the experiment's velocity and voltage (35,001 samples)."""
    tr = experiment.truth
    force = make_damper("modified-bingham", TRUTH).force(tr.velocity, tr.voltage)
    return ForceData(tr.time, tr.velocity, tr.voltage, force, source="exact model")


def rel_err(params: dict, truth: dict) -> dict:
    return {k: (v - truth[k]) / truth[k] for k, v in params.items()}


def test_noise_free_direct_form_recovers_all_parameters(direct):
    with warnings.catch_warnings():
        warnings.simplefilter("error", IdentifiabilityWarning)
        fit = identify(direct, "modified-bingham")
    err = rel_err(fit.params, TRUTH)
    # acceptance: 0.5 %; the direct form is exact up to IPOPT's tolerance (measured ~1e-9)
    assert max(abs(e) for e in err.values()) < 1e-5, err
    assert fit.rms_n < 1e-6
    assert fit.identifiable and fit.stats.rank == 5
    # the samples in stiction (|xd| < 1 mm/s, about 29 % of this record) are not fitted
    assert 0.6 < fit.n_samples / direct.n < 0.8


def test_multistart_reports_every_start_and_keeps_the_best(direct):
    fit = fit_nonlinear(select_moving(direct), starts=20, seed=3)
    assert len(fit.starts) == 20
    assert [s.index for s in fit.starts] == list(range(20))
    good = [s for s in fit.starts if s.success]
    assert fit.best_start == min(good, key=lambda s: s.rms_n).index
    assert fit.params == fit.starts[fit.best_start].params
    # starts lie in the documented ranges, and the ranges contain the paper's values
    ranges = start_ranges(select_moving(direct), list(TRUTH))
    for s in fit.starts:
        for k, v in s.x0.items():
            assert ranges[k][0] <= v <= ranges[k][1]
    for k, (lo, hi) in ranges.items():
        assert lo < TRUTH[k] < hi, k
    # the objective has local minima: not every start reaches the best one
    assert len({round(s.rms_n, 6) for s in good}) > 1
    # seeded: the same seed gives the same starts
    again = fit_nonlinear(select_moving(direct), starts=20, seed=3)
    assert [s.x0 for s in again.starts] == [s.x0 for s in fit.starts]


def test_fitted_force_is_the_model_force(direct):
    fit = identify(direct, "modified-bingham", starts=4)
    m = np.abs(direct.velocity) > 1e-3
    pred = fit.predict(direct.velocity, direct.voltage)
    np.testing.assert_allclose(fit.fitted[m], pred[m], atol=1e-8)


def test_realistic_force_noise_within_5_percent_with_uncertainty(direct):
    # a force transducer with 0.05 N white noise (1 sigma), about 1.4 % of the force RMS
    rng = np.random.default_rng(7)
    noisy = ForceData(direct.time, direct.velocity, direct.voltage, direct.force + 0.05 * rng.standard_normal(direct.n))
    fit = identify(noisy, "modified-bingham", starts=8)
    err = rel_err(fit.params, TRUTH)
    assert max(abs(e) for e in err.values()) < 0.05, err
    for k in TRUTH:
        se = fit.std_errors[k]
        assert 0 < se < 0.05 * TRUTH[k]
        assert abs(fit.params[k] - TRUTH[k]) < 4 * se, (k, fit.params[k], se)
    assert fit.rms_n == pytest.approx(0.05, rel=0.03)
    c = fit.correlation
    np.testing.assert_allclose(np.diag(c), 1.0)
    np.testing.assert_allclose(c, c.T, atol=1e-12)
    assert np.all(np.abs(c) <= 1 + 1e-12)


def test_standard_bingham_least_squares_agrees_with_ipopt(direct):
    d = select_moving(direct)
    ls = fit_bingham_ls(d)
    nl = fit_nonlinear(d, "bingham", starts=4)
    for k in ls.params:
        assert nl.params[k] == pytest.approx(ls.params[k], rel=1e-5, abs=1e-9)
    assert nl.rms_n == pytest.approx(ls.rms_n, rel=1e-6)
    assert all(v >= 0 for v in ls.params.values())
    # the standard model cannot represent the fading viscous term: a real model error
    assert ls.rms_n > 0.05


def test_modified_model_never_worse_than_standard(direct):
    # the modified model contains the standard one (v_0 -> infinity), so its best fit is at least as good
    rng = np.random.default_rng(1)
    bumped = ForceData(direct.time, direct.velocity, direct.voltage,
                       direct.force + 0.3 * np.tanh(direct.velocity / 0.05) * rng.uniform(0.5, 1.5))
    d = select_moving(bumped)
    assert fit_nonlinear(d, starts=8).rms_n <= fit_bingham_ls(d).rms_n * (1 + 1e-6)


def test_constant_voltage_is_not_identifiable(direct):
    v = np.full(direct.n, 2.5)
    d = ForceData(direct.time, direct.velocity, v, make_damper("modified-bingham", TRUTH).force(direct.velocity, v))
    with pytest.raises(StudioInputError, match="voltage hardly varies.*f_b, c_0v"):
        identify(d, "modified-bingham", starts=4)
    # the Jacobian analysis names the lost combinations when the fit is forced on such data
    d = select_moving(d)
    with pytest.warns(IdentifiabilityWarning, match=r"rank 3 < 5.*f_a.*f_b|rank 3 < 5.*f_b.*f_a"):
        fit = identify(d, "modified-bingham", starts=4, prepared=True)
    assert not fit.identifiable and fit.stats.rank == 3
    with pytest.warns(IdentifiabilityWarning, match="rank 2 < 4"):
        identify(d, "bingham", prepared=True)


def test_tiny_velocities_do_not_determine_v0(direct):
    # at 2 % of the amplitude the exponential is 1 - 1e-4: v_0 is out of reach
    xd = 0.02 * direct.velocity
    f = make_damper("modified-bingham", TRUTH).force(xd, direct.voltage)
    d = ForceData(direct.time, xd, direct.voltage, f + 0.01 * np.random.default_rng(0).standard_normal(direct.n))
    with pytest.warns(IdentifiabilityWarning, match="v_0"):
        fit = identify(d, "modified-bingham", starts=4, min_speed=1e-4)
    assert "v_0" in " ".join(fit.warnings)


def test_ipopt_failure_raises_solver_error_with_status(direct):
    with pytest.raises(SolverError, match="Maximum_Iterations_Exceeded"):
        identify(direct, "modified-bingham", starts=3, ipopt_options={"max_iter": 1})


def test_bad_fit_arguments(direct):
    with pytest.raises(StudioInputError, match="unknown model"):
        identify(direct, "bouc-wen")
    with pytest.raises(StudioInputError, match="starts"):
        fit_nonlinear(direct, starts=0)
    with pytest.raises(StudioInputError, match="start range of c_0"):
        fit_nonlinear(direct, ranges={"c_0": (5.0, 1.0)})
    with pytest.raises(StudioInputError, match="unknown parameter 'k'"):
        fit_nonlinear(direct, ranges={"k": (1.0, 2.0)})
    still = ForceData(direct.time, np.zeros(direct.n), direct.voltage, direct.force)
    with pytest.raises(StudioInputError, match="hardly moved"):
        identify(still, "modified-bingham")


def test_fit_result_serialises(direct):
    import json

    fit = identify(direct, "bingham")
    assert isinstance(fit, FitResult)
    doc = json.loads(json.dumps(fit.as_dict()))
    assert set(doc["params"]) == {"f_a", "f_b", "c_0", "c_0v"}
    assert doc["method"] == "linear least squares"
