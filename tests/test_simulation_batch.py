"""Batched roll-outs (studio.simulation.batch): the same closed loop as simulate(), case by case,
for every controller family, plant variant and sensor noise; parametric twins equal the originals."""

import numpy as np
import pytest

from studio.controllers.clipped_optimal import ClippedOptimal, design_clipped_optimal
from studio.controllers.parametric import ParametricController, parametric
from studio.controllers.passive import Passive, Without
from studio.metrics import METRICS, case_metrics, case_metrics_from_stats
from studio.simulation import build_plant, prepare_motion, simulate
from studio.simulation.batch import BatchCase, simulate_batch
from studio.simulation.variants import PlantVariant, variant_plant


@pytest.fixture(scope="module")
def lpv(problem):
    from studio.api import lpv_controller
    from studio.synthesis import design_lpv

    return lpv_controller(problem, design_lpv(problem, grid_points=7))


@pytest.fixture(scope="module")
def motions(problem):
    from studio.excitation import suite

    recs = suite(3, seed=5, duration_s=6.0, dt=0.01)
    return [prepare_motion(problem, gm, pga) for gm, pga in zip(recs, (0.2, 0.4, 0.6))]


def _close(a: dict, b: dict, rtol=1e-10):
    for k in METRICS:
        assert a[k] == pytest.approx(b[k], rel=rtol, abs=1e-12), k


def test_batch_equals_one_case_at_a_time_for_every_family(problem, motions, lpv):
    co = ClippedOptimal(design_clipped_optimal(problem))
    controllers = [Passive(0.0), Passive(4.0), Passive(8.0), Without(), lpv, co]
    cases = [BatchCase(m, c) for c in controllers for m in motions]
    batched = simulate_batch(problem, cases)
    for case, got in zip(cases, batched):
        plant = build_plant(problem, damper=case.controller.damper)
        _close(got, case_metrics(simulate(problem, case.motion, case.controller, plant=plant)))
    # physics, not just agreement: more voltage, less drift; no damper drifts most
    drift = {c.name: [r["peak_drift_cm"] for r in batched[i * 3:(i + 1) * 3]] for i, c in enumerate(controllers)}
    assert all(a > b > c for a, b, c in zip(drift["passive:0"], drift["passive:4"], drift["passive:8"]))
    assert all(w > p for w, p in zip(drift["without"], drift["passive:0"]))


def test_batch_carries_plant_variants_and_noise_per_case(problem, motions):
    variant = PlantVariant((1.1, 0.9, 1.0), (0.95, 1.05, 1.0), (("c_0", 1.2),))
    plant = variant_plant(problem, variant)
    ctl = Passive(2.0)
    cases = [BatchCase(motions[1], ctl, plant=plant, noise_seed=11), BatchCase(motions[1], ctl, noise_seed=None)]
    got = simulate_batch(problem, cases)
    _close(got[0], case_metrics(simulate(problem, motions[1], ctl, plant=plant, noise_seed=11)))
    _close(got[1], case_metrics(simulate(problem, motions[1], ctl)))
    assert got[0]["peak_drift_cm"] != got[1]["peak_drift_cm"]


def test_parametric_twins_are_the_same_controller(problem, motions, lpv):
    co = ClippedOptimal(design_clipped_optimal(problem, acc_weight=3.0))
    for ctl in (lpv, co, Passive(3.0)):
        twin = parametric(ctl)
        assert isinstance(twin, ParametricController) and twin.kind == ctl.kind and twin.name == ctl.name
        a = simulate(problem, motions[2], ctl)
        b = simulate(problem, motions[2], twin)
        assert np.max(np.abs(a["acc_floor2"] - b["acc_floor2"])) <= 1e-12 * np.max(np.abs(a["acc_floor2"]))
        np.testing.assert_allclose(b.voltage, a.voltage, rtol=0, atol=1e-9)  # rounding: the same sample
    # one family: two different LPV designs share one step function, their numbers differ
    from studio.api import lpv_controller
    from studio.synthesis import design_lpv

    other = parametric(lpv_controller(problem, design_lpv(problem, grid_points=7, backoff=0.5)))
    assert other.step_function is parametric(lpv).step_function
    assert not np.array_equal(other.parameters, parametric(lpv).parameters)


def test_metrics_from_statistics_are_the_metrics_of_the_time_histories(problem, motions):
    r = simulate(problem, motions[0], Passive(1.0))
    chans = np.vstack([r.outputs[n] for n in r.outputs] + [r.voltage[None, :]])
    stats = np.stack([np.max(np.abs(chans), axis=1), chans.sum(axis=1), np.square(chans).sum(axis=1)])
    _close(case_metrics_from_stats(list(r.outputs), stats, r.time.size, r.ground_acc), case_metrics(r), rtol=1e-12)


def test_a_study_batch_gives_the_rows_of_one_case_at_a_time(problem):
    """The study runner's batched path: the same metrics as run_study_case, case by case."""
    from studio.study import plan_study, spec_from_dict
    from studio.study.runner import run_batch, run_study_case

    spec = spec_from_dict({"study": {"controllers": ["without", "passive:0", "passive:6", "clipped_optimal"],
                                     "figures": False},
                           "records": {"stochastic": {"n": 2, "seed": 9, "duration_s": 5.0}},
                           "intensity": {"pga_g": [0.2, 0.5]},
                           "uncertainty": {"samples": 2, "damper_pct": 20.0, "mass_pct": 5.0, "sensor_noise": True}},
                          source="test")
    plan = plan_study(spec, problem)
    rows = run_batch(problem, plan.records, plan.cases, plan.setups)
    assert [r["case_id"] for r in rows] == [c.case_id for c in plan.cases]
    for case, row in zip(plan.cases, rows):
        ref = run_study_case(problem, plan.records[case.record], case, plan.setups[case.controller])
        assert row["status"] == ref["status"] == "ok"
        assert row["duration_s"] == pytest.approx(ref["duration_s"])
        for k in METRICS:
            assert row[k] == pytest.approx(ref[k], rel=1e-9, abs=1e-12), (case.key, k)
