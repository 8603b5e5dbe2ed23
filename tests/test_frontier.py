"""The passive frontier at equal drift and the efficiency metric (studio.frontier)."""

import numpy as np
import pytest
from hypothesis import given, strategies as st

from studio.errors import StudioInputError
from studio.frontier import efficiency, efficiency_at_drift, frontier_from_rows, passive_frontier, passive_voltage

# a frontier shaped like El Centro 0.6 g in the studio: more voltage, less drift, less acceleration
VOLTS = [0.0, 2.0, 4.0, 6.0, 8.0]
DRIFTS = [0.879, 0.784, 0.705, 0.639, 0.583]
ACCS = [461.8, 456.7, 453.0, 449.8, 447.4]


def test_frontier_passes_through_its_voltages_and_interpolates_between_the_bracketing_pair():
    f = passive_frontier(VOLTS, DRIFTS, ACCS)
    for d, a in zip(DRIFTS, ACCS):
        assert f.at(d) == pytest.approx(a)
    mid = 0.5 * (DRIFTS[1] + DRIFTS[2])
    assert f.bracket(mid) == (2.0, 4.0)
    assert f.at(mid) == pytest.approx(0.5 * (ACCS[1] + ACCS[2]))
    assert np.isnan(f.at(1.0)) and np.isnan(f.at(0.5)) and f.bracket(1.0) is None


def test_order_of_the_results_does_not_matter():
    order = [3, 0, 4, 1, 2]
    f = passive_frontier([VOLTS[i] for i in order], [DRIFTS[i] for i in order], [ACCS[i] for i in order])
    assert f.voltages_v.tolist() == VOLTS and f.at(0.7) == passive_frontier(VOLTS, DRIFTS, ACCS).at(0.7)


def test_a_non_monotone_frontier_takes_the_best_bracketing_pair():
    # drift falls then rises again with voltage: 0.65 cm is bracketed twice
    f = passive_frontier([0, 4, 8], [0.8, 0.6, 0.7], [300.0, 310.0, 200.0])
    assert f.bracket(0.65) == (4.0, 8.0)
    assert f.at(0.65) == pytest.approx(255.0)


@given(w=st.floats(0.0, 1.0), i=st.integers(0, 3))
def test_interpolation_stays_between_the_bracketing_values(w, i):
    f = passive_frontier(VOLTS, DRIFTS, ACCS)
    d = DRIFTS[i] + w * (DRIFTS[i + 1] - DRIFTS[i])
    lo, hi = sorted((ACCS[i], ACCS[i + 1]))
    assert lo - 1e-9 <= f.at(d) <= hi + 1e-9


@given(c=st.floats(100, 500), b=st.floats(100, 400), gain=st.floats(1.0, 200.0))
def test_efficiency_is_zero_at_the_frontier_and_one_at_the_bound(c, b, gain):
    frontier = b + gain
    assert efficiency(frontier, frontier, b) == pytest.approx(0.0, abs=1e-12)
    assert efficiency(b, frontier, b) == pytest.approx(1.0)
    assert efficiency(c, frontier, b) == pytest.approx((frontier - c) / gain)


def test_efficiency_is_undefined_without_a_gain_or_a_frontier():
    assert np.isnan(efficiency(300.0, 300.0, 310.0))
    assert np.isnan(efficiency(300.0, float("nan"), 250.0))
    f = passive_frontier(VOLTS, DRIFTS, ACCS)
    assert np.isnan(efficiency_at_drift(400.0, 2.0, f, 300.0))  # softer than 0 V: no passive match
    assert efficiency_at_drift(ACCS[2], DRIFTS[2], f, 310.0) == pytest.approx(0.0, abs=1e-12)


def test_frontier_from_rows_reads_passive_labels():
    rows = [{"controller_spec": f"passive:{v:g}", "peak_drift_cm": d, "peak_acc2_cm_s2": a}
            for v, d, a in zip(VOLTS, DRIFTS, ACCS)]
    rows.append({"controller_spec": "lpv", "peak_drift_cm": 0.7, "peak_acc2_cm_s2": 430.0})
    f = frontier_from_rows(rows)
    assert f.voltages_v.tolist() == VOLTS
    assert frontier_from_rows(rows[:1]) is None
    assert passive_voltage("passive:2.5") == 2.5 and passive_voltage("lpv") is None and passive_voltage("passive:x") is None


@pytest.mark.parametrize("args, match", [
    (([0, 1], [0.5], [1.0, 2.0]), "differ in number"),
    (([0], [0.5], [1.0]), "two constant voltages"),
    (([0, 0], [0.5, 0.4], [1.0, 2.0]), "repeat"),
    (([0, 1], [0.5, np.nan], [1.0, 2.0]), "finite"),
])
def test_bad_frontier_input(args, match):
    with pytest.raises(StudioInputError, match=match):
        passive_frontier(*args)
