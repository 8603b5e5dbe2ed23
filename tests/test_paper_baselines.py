"""Passive sweep and time-scale fit, on the real pipeline."""

import numpy as np
import pytest

from studio.paper.baselines import fit_time_scale, passive_sweep


def test_passive_sweep_shape_and_best(problem):
    sweep = passive_sweep(problem, pga_g=[0.2, 0.8], voltages=[0.0, 4.0, 8.0])
    assert sweep.peak_acc2_cm_s2.shape == (2, 3)
    for row, best in zip(sweep.peak_acc2_cm_s2, sweep.best_v):
        assert best == [0.0, 4.0, 8.0][int(np.argmin(row))]
    # a stronger earthquake gives a larger response at every voltage
    assert np.all(sweep.peak_acc2_cm_s2[1] > 2 * sweep.peak_acc2_cm_s2[0])
    # more voltage, more damper force: the base drifts less
    assert sweep.peak_drift_cm[1, 2] < sweep.peak_drift_cm[1, 0]


def test_time_scale_fit_prefers_faster_playback(problem):
    fit = fit_time_scale(problem, candidates=[1.0, 3.0, problem.simulation.time_scale])
    # at the recorded time scale the response is about 3x the paper's: the worst candidate
    assert fit.residuals[0] == max(fit.residuals)
    assert fit.best == pytest.approx(problem.simulation.time_scale)
    assert fit.best_residual < 0.35
