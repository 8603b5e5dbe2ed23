"""Per-floor and per-damper metrics, and the benchmark indices J1-J9, from real runs."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import studio
from studio.metrics import BENCHMARK_INDICES, benchmark_indices, flat_floor_columns, j_indices


@pytest.fixture(scope="module")
def runs(problem):
    return {spec: studio.run_case(problem, "el-centro", 0.6, spec) for spec in ("without", "passive:4")}


def test_per_floor_arrays_agree_with_the_scalar_metrics(runs):
    for run in runs.values():
        pf, row = run.per_floor, run.row
        assert pf["levels"] == ["base", "floor1", "floor2"] and pf["stories"] == ["base", "story1", "story2"]
        assert pf["peak_abs_acc_cm_s2"][-1] == row["peak_acc2_cm_s2"]
        assert pf["peak_interstory_drift_cm"][0] == row["peak_drift_cm"] == pf["peak_disp_cm"][0]
        assert max(pf["peak_interstory_drift_cm"][1:]) == row["peak_interstory_drift_cm"]
        assert max(pf["peak_abs_acc_cm_s2"]) == row["peak_floor_acc_cm_s2"]
        # floor displacements are the running sums of the drifts: the top floor moves most here
        assert pf["peak_disp_cm"][2] <= sum(pf["peak_interstory_drift_cm"]) + 1e-12
        assert run.per_damper["peak_force_n"][0] == row["peak_force_n"]
    assert runs["without"].per_damper["peak_force_n"] == [0.0]


def test_benchmark_indices_are_ratios_to_the_structure_without_damper(problem, runs):
    w, p = runs["without"].row, runs["passive:4"].row
    same = benchmark_indices(w, w)
    for name, (metric, _) in BENCHMARK_INDICES.items():
        if metric is not None:
            assert same[name] == 1.0, name
    assert same["J6"] == 0.0 and same["J9"] == 0.0  # no damper: no device force, nothing it dissipates
    j = benchmark_indices(p, w)
    assert j["J3"] == p["peak_drift_cm"] / w["peak_drift_cm"] < 1.0
    assert 0 < j["J9"] <= 1.0  # the damper dissipates a share of what the ground puts in
    # J1: the base shear, the sum of the inertial forces; the passive damper transmits less of it here
    assert 0 < j["J1"] < 1.0
    # the same indices from the two responses (j_indices) and from the rows (benchmark_indices)
    full = j_indices(runs["passive:4"].result, runs["without"].result, problem.structure.mass)
    for name in BENCHMARK_INDICES:
        assert full[name] == pytest.approx(j[name], rel=1e-12), name
    assert full["J5_floor_acc"] == pytest.approx(p["peak_floor_acc_cm_s2"] / w["peak_floor_acc_cm_s2"])


def test_flat_columns_name_each_level(runs):
    cols = flat_floor_columns(runs["passive:4"].row)
    assert cols["peak_abs_acc_cm_s2[floor2]"] == runs["passive:4"].row["peak_acc2_cm_s2"]
    assert cols["peak_interstory_drift_cm[base]"] == runs["passive:4"].row["peak_drift_cm"]
    assert cols["damper_peak_force_n[damper]"] == runs["passive:4"].row["peak_force_n"]
    assert np.isfinite(list(cols.values())).all()


@given(st.lists(st.tuples(st.floats(-1e3, 1e3), st.sampled_from([0.0, -1.0, float("nan"), 2.5, 1e-3])),
                min_size=1, max_size=12))
def test_benchmark_index_columns_are_benchmark_indices_elementwise(pairs):
    """The vectorised J1-J9 (a study's columns) equal the scalar ones case by case, NaN where the
    case without damper has no positive value."""
    from studio.metrics import benchmark_index_columns

    names = [m for m, _ in BENCHMARK_INDICES.values() if m is not None]
    own = {m: np.array([a for a, _ in pairs]) for m in names}
    own.update(damper_force_ratio=np.array([a / 7 for a, _ in pairs]), damper_energy_ratio=np.full(len(pairs), 0.3))
    ref = {m: np.array([b for _, b in pairs]) for m in names}
    cols = benchmark_index_columns(own, ref)
    for i in range(len(pairs)):
        one = benchmark_indices({k: v[i] for k, v in own.items()}, {k: v[i] for k, v in ref.items()})
        assert {k: cols[k][i] for k in one} == pytest.approx(one, rel=0, abs=0, nan_ok=True)
    # and the definition itself: the ratio to the case without damper where that is positive
    for name, (metric, _) in BENCHMARK_INDICES.items():
        if metric is None:
            want = own["damper_force_ratio" if name == "J6" else "damper_energy_ratio"]
        else:
            want = np.array([a / b if b > 0 else np.nan for a, b in pairs])
        assert cols[name] == pytest.approx(want, rel=0, abs=0, nan_ok=True), name
