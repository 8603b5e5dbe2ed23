"""The clairvoyant bound (studio.bound) on a short segment of El Centro: physics of the bound, the
exact replay, the hand-assembled derivatives, failures that must not give a number, the CLI,
bound tasks in a Dask study and the reproduce section."""

import dataclasses
import json

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from studio.bound import BoundSettings, MultipleShooting, TranscriptionSettings, bound_section, semi_active_bound
from studio.cli import main
from studio.controllers.open_loop import VoltageSchedule
from studio.errors import SolverError, StudioInputError
from studio.excitation import GroundMotion, load_record, suite
from studio.metrics import case_metrics
from studio.models.plant import CoupledPlant
from studio.problem import Case
from studio.simulation import prepare_motion, run_case, simulate
from studio.simulation.case import CHECKS

PGA = 0.6


@pytest.fixture(scope="module")
def segment():
    """The first 4 s of El Centro (its strongest shaking): 381 intervals after the 5.25 time scale."""
    m = load_record("el-centro")
    return GroundMotion("el-centro-4s", m.dt, m.acc[:400], source="first 4 s of El Centro")


@pytest.fixture(scope="module")
def at2_segment(segment, tmp_path_factory):
    path = tmp_path_factory.mktemp("records") / "ELC_4S.AT2"
    values = segment.acc / 9.80665
    lines = ["PEER NGA STRONG MOTION DATABASE RECORD", "El Centro, first 4 s", "ACCELERATION TIME SERIES IN UNITS OF G",
             f"NPTS= {values.size}, DT= {segment.dt:.4f} SEC"]
    lines += ["".join(f"{v:15.7E}" for v in values[i:i + 5]) for i in range(0, values.size, 5)]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture(scope="module")
def peak(problem, segment):
    return semi_active_bound(problem, segment, PGA)


def test_bound_beats_the_passive_damper_at_the_same_drift(peak):
    passive_4v = peak.passive.at(peak.drift_limit_cm)
    assert peak.drift_reference == "passive:4"
    assert peak.ipopt_status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    assert peak.bound_cm_s2 < 0.9 * passive_4v
    # and no constant voltage with at most that drift comes close
    ok = peak.passive.drifts <= peak.drift_limit_cm * (1 + 1e-9)
    assert ok.any() and peak.bound_cm_s2 < 0.9 * peak.passive.values[ok].min()


def test_replay_is_the_exact_simulator_within_the_drift_limit(problem, segment, peak):
    assert peak.peak_drift_cm <= peak.drift_limit_cm * (1 + 1e-4)
    assert abs(peak.replay_gap_pct) < 2.0
    # the reported figure is what the studio's simulator gives for that voltage history
    motion = prepare_motion(problem, segment, PGA)
    again = case_metrics(simulate(problem, motion, VoltageSchedule(peak.voltage)))
    assert again["peak_acc2_cm_s2"] == pytest.approx(peak.bound_cm_s2, rel=1e-12)
    assert again["peak_drift_cm"] == pytest.approx(peak.peak_drift_cm, rel=1e-12)
    assert peak.voltage.min() >= 0 and peak.voltage.max() <= problem.damper.v_max
    assert peak.intervals == motion.resampled(problem.sensors.dt).n
    # and it carries the same checks as any case
    assert set(CHECKS) <= set(peak.checks)
    assert peak.checks["controller_faults"] == 0 and not peak.checks["stroke_exceeded"]


def test_optimal_voltage_is_not_a_constant(peak):
    vs = peak.voltage_summary()
    assert np.ptp(peak.voltage) > 0.5 * peak.v_max
    assert 0 < vs["mean_v"] < peak.v_max


def test_a_replay_over_the_drift_limit_tightens_the_solver_and_solves_again(problem):
    # on this generated record the first optimum, replayed exactly, overshoots the drift limit
    motion = suite(2, seed=3, duration_s=6.0)[1]
    r = semi_active_bound(problem, motion, 0.3)
    assert r.solves >= 2
    assert r.peak_drift_cm <= r.drift_limit_cm * (1 + r.settings.drift_rtol)
    assert r.bound_cm_s2 < r.passive.at(r.drift_limit_cm)


def test_more_drift_allowed_never_raises_the_bound(problem, segment, peak):
    looser = semi_active_bound(problem, segment, PGA, drift_cm=1.2 * peak.drift_limit_cm)
    assert looser.drift_reference == "given"
    assert looser.bound_cm_s2 <= peak.bound_cm_s2 * (1 + 5e-3)


def test_rms_objective_beats_passive_rms(problem, segment, peak):
    rms = semi_active_bound(problem, segment, PGA, objective="rms")
    passive_rms = run_case(problem, segment, PGA, "passive:4").row["rms_acc2_cm_s2"]
    assert rms.objective == "rms" and rms.bound_cm_s2 < passive_rms
    assert rms.bound_cm_s2 <= peak.metrics["rms_acc2_cm_s2"] * (1 + 1e-3)  # it is what it minimises
    assert rms.peak_drift_cm <= rms.drift_limit_cm * (1 + 1e-4)


def test_drift_of_a_controller_reports_its_efficiency(problem, segment):
    r = semi_active_bound(problem, segment, PGA, drift_of="clipped_optimal")
    ref = run_case(problem, segment, PGA, "clipped_optimal").row
    assert r.drift_limit_cm == pytest.approx(ref["peak_drift_cm"], rel=1e-12)
    frontier = r.passive.at(ref["peak_drift_cm"])
    expected = (frontier - ref["peak_acc2_cm_s2"]) / (frontier - r.bound_cm_s2)
    assert r.reference_efficiency == pytest.approx(expected, rel=1e-12)
    assert r.reference_efficiency < 1


def test_finer_mesh_and_smoothing_give_the_same_bound(problem, segment, peak):
    fine = semi_active_bound(problem, segment, PGA, settings=BoundSettings(TranscriptionSettings(substeps=4, delta=5e-4)))
    assert fine.bound_cm_s2 == pytest.approx(peak.bound_cm_s2, rel=0.01)


@pytest.fixture(scope="module")
def small_nlp(problem):
    plant = CoupledPlant.from_problem(problem, smooth=True)
    out = {}
    for objective in ("peak", "rms"):
        ms = MultipleShooting(plant, problem.sensors.dt, 5, TranscriptionSettings(objective=objective),
                              np.array([0.01, 0.01, 0.01, 0.1, 0.2, 0.2]))
        x, p, f, g = (ms.nlp[k] for k in ("x", "p", "f", "g"))
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.numel())
        ad = ca.Function("ad", [x, p, lam_f, lam_g], [f, g, ca.gradient(f, x), ca.jacobian(g, x),
                                                    ca.triu(ca.hessian(lam_f * f + ca.dot(lam_g, g), x)[0])])
        out[objective] = (ms, ad)
    return out


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), objective=st.sampled_from(["peak", "rms"]))
def test_hand_assembled_derivatives_equal_casadi_ad(small_nlp, seed, objective):
    ms, ad = small_nlp[objective]
    rng = np.random.default_rng(seed)
    w = rng.normal(size=ms.n_w)
    w[ms.n_z:ms.n_z + ms.N] = rng.uniform(0, 8, ms.N)
    ag = rng.normal(scale=3.0, size=ms.N + 1)
    lam_f, lam_g = rng.uniform(0.1, 2.0), rng.normal(size=ms.nlp["g"].numel())
    f0, g0, grad0, J0, H0 = (np.asarray(ca.densify(a)) for a in ad(w, ag, lam_f, lam_g))
    f1, grad1 = (np.asarray(ca.densify(a)) for a in ms.derivatives["grad_f"](w, ag))
    g1, J1 = (np.asarray(ca.densify(a)) for a in ms.derivatives["jac_g"](w, ag))
    H1 = np.asarray(ca.densify(ms.derivatives["hess_lag"](w, ag, lam_f, lam_g)))
    for a, b in ((f0, f1), (g0, g1), (grad0, grad1), (J0, J1), (H0, H1)):
        assert np.allclose(a, b, rtol=1e-10, atol=1e-12 * max(1.0, np.abs(a).max()))


def test_an_impossible_drift_is_a_solver_error_not_a_number(problem, segment):
    with pytest.raises(SolverError, match="IPOPT did not converge"):
        semi_active_bound(problem, segment, PGA, drift_cm=1e-3)


def test_iteration_limit_is_a_solver_error(problem, segment):
    with pytest.raises(SolverError, match="Maximum_Iterations_Exceeded"):
        semi_active_bound(problem, segment, PGA, settings=BoundSettings(max_iter=2))


def test_an_unconfirmed_replay_is_a_solver_error(problem, segment):
    with pytest.raises(SolverError, match="differs from the solver's figure"):
        semi_active_bound(problem, segment, PGA, settings=BoundSettings(gap_tolerance_pct=1e-9))


@pytest.mark.parametrize("kwargs, match", [
    ({"drift_cm": -0.1}, "drift limit"),
    ({"drift_cm": 0.3, "drift_of": "passive:4"}, "either as drift_cm or as drift_of"),
    ({"drift_of": "no-such-controller"}, "unknown controller"),
    ({"objective": "max"}, "objective"),
    ({"passive_voltages": [0.0, 9.0]}, "passive voltages"),
])
def test_bad_input(problem, segment, kwargs, match):
    with pytest.raises(StudioInputError, match=match):
        semi_active_bound(problem, segment, PGA, **kwargs)


def test_bad_settings_and_models(problem, segment):
    with pytest.raises(StudioInputError, match="substeps"):
        TranscriptionSettings(substeps=0)
    with pytest.raises(StudioInputError, match="delta"):
        TranscriptionSettings(delta=-1.0)
    with pytest.raises(StudioInputError, match="tol"):
        BoundSettings(tol=0.0)
    with pytest.raises(StudioInputError, match="Bingham-type"):
        semi_active_bound(problem.with_damper("bouc-wen"), segment, PGA)
    with pytest.raises(StudioInputError, match="pga"):
        semi_active_bound(problem, segment, -0.2)


def test_cli_bound_json_and_bad_input(at2_segment, capsys):
    assert main(["bound", "--record", str(at2_segment), "--pga", "0.6", "--json", "--quiet"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for key in ("bound_cm_s2", "solver_cm_s2", "replay_gap_pct", "drift_limit_cm", "intervals", "ipopt_iterations",
                "passive_frontier_cm_s2", "reference"):
        assert key in out
    assert out["bound_cm_s2"] < out["passive_frontier_cm_s2"]
    assert out["reference"]["controller"] == "passive:4" and out["reference"]["efficiency"] == pytest.approx(0, abs=1e-12)
    assert main(["bound", "--record", str(at2_segment), "--pga", "0.6", "--drift-cm", "-1"]) == 2
    assert "--drift-cm" in capsys.readouterr().err
    assert main(["bound", "--record", "no-such-record", "--pga", "0.6", "--quiet"]) == 2
    # mutually exclusive options: one line, exit 2 (the CLI's argument errors)
    assert main(["bound", "--record", str(at2_segment), "--pga", "0.6", "--drift-cm", "0.3", "--drift-of",
                 "passive:4"]) == 2
    assert "not allowed with" in capsys.readouterr().err


def test_cli_bound_text_and_voltage_file(at2_segment, tmp_path, capsys):
    csv = tmp_path / "v.csv"
    assert main(["bound", "--record", str(at2_segment), "--pga", "0.6", "--drift-of", "passive:2",
                 "--voltage-csv", str(csv)]) == 0
    cap = capsys.readouterr()
    assert "bound (replayed)" in cap.out and "efficiency" in cap.out
    assert "[bound] IPOPT" in cap.err and "[bound] replay" in cap.err
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert data.shape[1] == 2 and np.all((data[:, 1] >= 0) & (data[:, 1] <= 8))


def test_bound_section_gives_efficiencies(problem, at2_segment, tmp_path):
    p = dataclasses.replace(problem, cases=(Case(str(at2_segment), PGA),))
    rows = [run_case(p, str(at2_segment), PGA, spec).row for spec in ("passive:4", "clipped_optimal")]
    out = bound_section(p, tmp_path, quick=True, cases=rows)
    (case,) = out["cases"]
    by = {c["controller_spec"]: c for c in case["controllers"]}
    assert by["passive:4"]["efficiency"] == pytest.approx(0.0, abs=1e-9)
    assert by["passive:4"]["bound_cm_s2"] < by["passive:4"]["passive_frontier_cm_s2"]
    assert by["clipped_optimal"]["efficiency"] < 1
    assert len(case["bound_curve"]) == 3 and all("bound_cm_s2" in pt for pt in case["bound_curve"])
    curve = sorted((pt["drift_cm"], pt["bound_cm_s2"]) for pt in case["bound_curve"])
    assert all(b1 <= b0 * (1 + 5e-3) for (_, b0), (_, b1) in zip(curve, curve[1:]))  # more drift, lower bound
    assert (tmp_path / "bound_pareto.png").stat().st_size > 0 and (tmp_path / "bound_voltage.png").stat().st_size > 0
    json.dumps(out)  # results.json-ready


def test_bounds_are_solved_once_and_kept(problem, at2_segment, tmp_path, monkeypatch, capsys):
    from studio.bound import cache

    monkeypatch.setattr(cache, "bounds_dir", lambda: tmp_path)
    first, stored = cache.cached_bound(problem, str(at2_segment), PGA, 0.9, BoundSettings())
    assert not stored and len(list(tmp_path.glob("bound-*.pkl"))) == 1
    again, stored = cache.cached_bound(problem, str(at2_segment), PGA, 0.9, BoundSettings())
    assert stored and again.bound_cm_s2 == first.bound_cm_s2 and np.array_equal(again.voltage, first.voltage)
    # another drift, or another problem, is another bound
    _, stored = cache.cached_bound(problem, str(at2_segment), PGA, 0.8, BoundSettings())
    assert not stored
    heavier = problem.with_masses_scaled(1.1)
    assert cache.bound_key(heavier, str(at2_segment), PGA, 0.9, BoundSettings(), None) != \
        cache.bound_key(problem, str(at2_segment), PGA, 0.9, BoundSettings(), None)
    # a damaged file is solved again and replaced
    for f in tmp_path.glob("bound-*.pkl"):
        f.write_bytes(b"not a pickle")
    redone, stored = cache.cached_bound(problem, str(at2_segment), PGA, 0.9, BoundSettings())
    assert not stored and redone.bound_cm_s2 == pytest.approx(first.bound_cm_s2, rel=1e-9)


def test_the_bound_key_ignores_the_controllers_design_tables(problem, at2_segment):
    from studio.bound import cache

    retuned = dataclasses.replace(problem, design=dataclasses.replace(
        problem.design, lpv=problem.design.lpv.replace(rate_bound=2 * problem.design.lpv.rate_bound)))
    assert retuned.fingerprint() != problem.fingerprint()
    args = (str(at2_segment), PGA, 0.9, BoundSettings(), None)
    assert cache.bound_key(retuned, *args) == cache.bound_key(problem, *args)
    resampled = dataclasses.replace(problem, passive_sweep=dataclasses.replace(problem.passive_sweep,
                                                                               voltages_v=(0.0, 8.0)))
    assert cache.bound_key(resampled, *args) != cache.bound_key(problem, *args)
