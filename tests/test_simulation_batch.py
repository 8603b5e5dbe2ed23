"""Batched roll-outs (studio.simulation.batch): the same closed loop as simulate(), case by case,
for every controller family, plant variant and sensor noise; parametric twins equal the originals."""

import casadi as ca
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


def _batch_inputs(problem, motions, plants, controller, rng):
    """offsets, carry0, U, P of the summarised LPV loop for cases of different lengths and plants
    (one case without samples, one whose record turns NaN half way)."""
    from studio.models.sensors import SensorModel
    from studio.simulation.batch import _inputs

    sensors = SensorModel(problem.sensors)
    dt = problem.sensors.dt
    Us, c0, P = [], [], []
    for j in range(7):
        plant, m = plants[j % len(plants)], motions[j % len(motions)]
        U = _inputs(m, dt, sensors, noise_seed=j)[: [None, 0, 777, None, 1500, None, 2001][j]]
        if j == 5:
            U = U.copy()
            U[U.shape[0] // 2:, 0] = np.nan
        Us.append(U)
        c0.append(np.concatenate([plant.initial_state(), sensors.initial_state(), controller.x0, np.zeros(1)]))
        P.append(np.concatenate([plant.parameter_vector(), controller.parameters]))
    offsets = np.concatenate([[0], np.cumsum([U.shape[0] for U in Us])])
    return offsets, np.stack(c0), np.concatenate(Us), np.stack(P)


@pytest.mark.parametrize("setup", ["lpv", "bouc-wen"])
def test_lane_kernel_is_the_scalar_kernel_bit_for_bit(problem, motions, lpv, setup):
    """The lane kernel (cases side by side) against CasADi's own C one case at a time: the same
    statistics and final carries, exactly, for any number of threads, cases of any length
    (none, NaN part way), plant variants, LPV tables and Spencer's Bouc-Wen damper as the truth."""
    from studio import jit
    from studio.models.sensors import SensorModel
    from studio.simulation.batch import _summarised
    from studio.simulation.simulate import _sample_function

    if setup == "lpv":
        twin = parametric(lpv)
        plants = [build_plant(problem),
                  variant_plant(problem, PlantVariant((1.2, 1.0, 0.8), (0.9, 1.1, 1.0), (("f_a", 1.3),)))]
    else:
        twin = parametric(Passive(3.0))
        plants = [variant_plant(problem, PlantVariant(damper_model="bouc-wen")),
                  variant_plant(problem, PlantVariant((1.1, 1.0, 1.0), damper_model="bouc-wen"))]
    F = _sample_function(plants[0], SensorModel(problem.sensors), twin, problem.sensors.dt,
                         problem.simulation.substeps, problem.v_max)
    G = _summarised(F, plants[0], problem)
    assert jit._lane_kernel(jit.shared_subexpressions(G)) is not None  # this loop runs in lanes
    args = _batch_inputs(problem, motions, plants, twin, np.random.default_rng(1))
    ref_stats, ref_end = jit.batch_rollout(G, lanes=False)(*args)
    lanes = jit.batch_rollout(G)
    for threads in (1, 2, 3):
        stats, end = lanes(*args, threads=threads)
        assert np.array_equal(stats, ref_stats, equal_nan=True), threads
        assert np.array_equal(end, ref_end, equal_nan=True), threads
    # the NaN record: NaN peaks from then on; the others finite
    assert np.isnan(ref_stats[5, 0, 0]) and not np.isnan(ref_stats[4]).any()
    assert np.all(ref_stats[1] == 0) and np.array_equal(ref_end[1], args[1][1])  # no samples: no change


@pytest.mark.parametrize("lookup", ["binary", "linear"])
def test_lane_look_up_is_casadis_interpolant(lookup):
    """The lane kernel's table look-up against CasADi's linear interpolant: grid points, midpoints,
    beyond both ends, repeated values, NaN; the same numbers exactly."""
    from studio import jit

    g, m = 9, 6  # one block of 4 entries and two more
    x = ca.SX.sym("x", 1)
    u = ca.SX.sym("u", 1)
    theta = ca.SX.sym("theta", g + g * m + 1)
    lut = ca.interpolant("lut", "linear", [g], m, {"lookup_mode": [lookup]})
    y = lut(u * theta[-1], theta[:g], theta[g:g + g * m])
    f = ca.Function("lut_sample", [x, u, theta], [x + ca.sum1(y), y])
    assert jit._lane_kernel(f) is not None
    rng = np.random.default_rng(3)
    grid = np.cumsum(rng.uniform(0.1, 1.0, g)) - 2.0
    points = np.concatenate([grid, 0.5 * (grid[1:] + grid[:-1]), [grid[0] - 1, grid[-1] + 1, np.nan, 0.0, -0.0],
                             rng.uniform(grid[0] - 0.5, grid[-1] + 0.5, 40)])
    cases = 5
    U = np.tile(points, cases)[:, None]
    offsets = np.arange(cases + 1) * points.size
    P = np.stack([np.concatenate([grid, rng.standard_normal(g * m), [1.0 + c]]) for c in range(cases)])
    carry0 = np.zeros((cases, 1))
    ref = jit.batch_rollout(f, lanes=False)(offsets, carry0, U, P)
    got = jit.batch_rollout(f)(offsets, carry0, U, P, threads=2)
    for a, b in zip(got, ref):
        assert np.array_equal(a, b, equal_nan=True)


def test_lane_kernel_falls_back_for_operations_it_does_not_emit():
    from studio import jit

    x, u, theta = ca.SX.sym("x", 1), ca.SX.sym("u", 1), ca.SX.sym("theta", 1)
    f = ca.Function("atanh_sample", [x, u, theta], [x + ca.arctanh(u * theta), x])
    assert jit._lane_kernel(f) is None
    run = jit.batch_rollout(f)  # one case at a time through CasADi's C
    stats, end = run(np.array([0, 3]), np.zeros((1, 1)), np.full((3, 1), 0.5), np.ones((1, 1)))
    assert end[0, 0] == pytest.approx(3 * np.arctanh(0.5), rel=1e-15)


def test_threads_give_the_same_metrics_and_bad_thread_counts_are_refused(problem, motions, monkeypatch):
    from studio.errors import StudioInputError
    from studio.simulation.batch import default_threads

    cases = [BatchCase(m, Passive(v)) for m in motions for v in (0.0, 5.0)]
    one = simulate_batch(problem, cases, threads=1)
    monkeypatch.setenv("STUDIO_THREADS", "2")
    assert default_threads() == 2
    assert simulate_batch(problem, cases) == one  # two threads from the environment: the same numbers
    monkeypatch.setenv("STUDIO_THREADS", "two")
    with pytest.raises(StudioInputError, match=r"\$STUDIO_THREADS='two'"):
        simulate_batch(problem, cases)
    monkeypatch.setenv("STUDIO_THREADS", "0")
    with pytest.raises(StudioInputError, match="at least 1"):
        default_threads()
    with pytest.raises(StudioInputError, match="threads=0"):
        simulate_batch(problem, cases, threads=0)
