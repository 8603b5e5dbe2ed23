"""Batched roll-outs (studio.simulation.batch): the same closed loop as simulate(), case by case,
for every controller family, plant variant and sensor noise; parametric twins equal the originals."""

import numpy as np
import pytest

from studio.controllers.clipped_optimal import ClippedOptimal, design_clipped_optimal
from studio.controllers.parametric import ParametricController, parametric
from studio.controllers.passive import Passive, Without
from studio.metrics import METRICS, SUMMARY_SERIES, case_metrics, case_metrics_from_summaries, floor_metrics
from studio.simulation import build_plant, prepare_motion, simulate
from studio.simulation.batch import BatchCase, simulate_batch
from studio.simulation.variants import PlantVariant, variant_plant


@pytest.fixture(scope="module")
def lpv(problem):
    from studio.controllers.lpv import controller_for

    return controller_for(problem)  # the problem's (cached, certified) design


@pytest.fixture(scope="module")
def motions(problem):
    from studio.excitation import suite

    recs = suite(3, seed=5, duration_s=6.0, dt=0.01)
    return [prepare_motion(problem, gm, pga) for gm, pga in zip(recs, (0.2, 0.4, 0.6))]


def _close(a: dict, b: dict, rtol=1e-10):
    for k in METRICS:
        if np.isnan(b[k]):
            assert np.isnan(a[k]), k
        else:
            assert a[k] == pytest.approx(b[k], rel=rtol, abs=1e-12), k


def _metrics(problem, result):
    """What run_case reports of a simulation: every metric (with the mass) and the per-floor arrays."""
    return case_metrics(result, problem.structure.mass, [d.between for d in problem.dampers]) | floor_metrics(result)


def _close_floors(a: dict, b: dict, rtol=1e-10):
    for part in ("per_floor", "per_damper"):
        for k, v in b[part].items():
            if isinstance(v[0], str):
                assert a[part][k] == v, k
            else:
                np.testing.assert_allclose(a[part][k], v, rtol=rtol, atol=1e-12, err_msg=k)


def test_batch_equals_one_case_at_a_time_for_every_family(problem, motions, lpv):
    co = ClippedOptimal(design_clipped_optimal(problem))
    controllers = [Passive(0.0), Passive(4.0), Passive(8.0), Without(), lpv, co]
    cases = [BatchCase(m, c) for c in controllers for m in motions]
    batched = simulate_batch(problem, cases, per_floor=True)
    for case, got in zip(cases, batched):
        plant = build_plant(problem, damper=case.controller.damper)
        ref = _metrics(problem, simulate(problem, case.motion, case.controller, plant=plant))
        _close(got, ref)
        _close_floors(got, ref)
        assert (got["damper_energy_ratio"] > 0) == case.controller.damper  # J9: a damper dissipates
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
    _close(got[0], _metrics(problem, simulate(problem, motions[1], ctl, plant=plant, noise_seed=11)))
    _close(got[1], _metrics(problem, simulate(problem, motions[1], ctl)))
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

    other = parametric(lpv_controller(problem, design_lpv(problem, backoff=0.4)))
    assert other.family == parametric(lpv).family
    assert other.step_function is parametric(lpv).step_function
    assert not np.array_equal(other.parameters, parametric(lpv).parameters)


def test_metrics_from_summaries_are_the_metrics_of_the_time_histories(problem, motions):
    from studio.metrics import ground_damper_force, shears

    r = simulate(problem, motions[0], Passive(1.0))
    base, story = shears(r, problem.structure.mass)
    ag = r.ground_acc
    vg = np.concatenate([[0.0], np.cumsum(0.5 * (ag[1:] + ag[:-1]) * r.dt)])
    series = dict(r.outputs) | {"voltage[damper]": r.voltage, "base_shear": base, "structural_shear": story,
                                "ground_damper_force": ground_damper_force(r, [(0, 1)]),
                                "damper_power": r["damper_force"] * r["damper_velocity"], "input_power": base * vg}
    series |= {f"disp_{x}": r.states[i] for i, x in enumerate(r.levels)}
    assert set(SUMMARY_SERIES) <= set(series)
    summ = {k: np.array([np.max(np.abs(v)), np.sum(v), np.sum(np.square(v))]) for k, v in series.items()}
    got, per = case_metrics_from_summaries(summ, r.time.size, r.dt, ag, r.levels, r.stories, r.damper_names)
    ref = _metrics(problem, r)
    _close(got, ref, rtol=1e-12)
    _close_floors(per, ref, rtol=1e-12)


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
        assert set(row) - {"worker", "run_token"} == set(ref)  # the same columns: metrics, per-floor, checks
        for k in METRICS:
            assert row[k] == pytest.approx(ref[k], rel=1e-9, abs=1e-12, nan_ok=True), (case.key, k)
        for k in (k for k in ref if "[" in k):
            assert row[k] == pytest.approx(ref[k], rel=1e-9, abs=1e-12), (case.key, k)
        assert row["stroke_exceeded"] == ref["stroke_exceeded"]


def test_two_dampers_batch_as_one_case_at_a_time():
    """Several dampers (one voltage each, one between two floors): the batched loop is simulate()."""
    import copy

    from studio.excitation import load_record
    from studio.problem import problem_from_dict
    from test_multi_damper import TWO_DAMPERS

    two = problem_from_dict(copy.deepcopy(TWO_DAMPERS), "two.toml")
    m = prepare_motion(two, load_record("el-centro"), 0.3)
    m = type(m)(m.name, m.dt, m.acc[: int(6.0 / m.dt)], m.source)
    controllers = [Passive([1.0, 5.0]), Passive(0.0, n_dampers=2), ClippedOptimal(design_clipped_optimal(two))]
    got = simulate_batch(two, [BatchCase(m, c) for c in controllers], per_floor=True)
    for c, g in zip(controllers, got):
        ref = _metrics(two, simulate(two, m, c))
        _close(g, ref, rtol=1e-9)
        _close_floors(g, ref, rtol=1e-9)
    assert got[0]["per_damper"]["peak_voltage_v"] == [1.0, 5.0]
