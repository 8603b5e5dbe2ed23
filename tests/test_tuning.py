"""studio.tuning: the frontier at equal drift, the robust statistics, the search space, and the
engine on small budgets (the objective improves, resume re-evaluates nothing, failed and
uncertified designs are infeasible candidates), the CLI and the validation table."""

import dataclasses
import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from studio.frontier import passive_frontier
from studio.tuning import STATISTICS, Parameter, SearchSpace, build_suite, parse_suite, ratio_at_equal_drift, statistic
from studio.tuning.evaluate import INFEASIBLE, evaluate_candidate
from studio.tuning.tunables import LPV_SPACE, build_candidate, lpv_values, tunable

# a hand-made frontier: 0 V drifts most and accelerates least until 4 V, then acceleration rises
VOLTS = [0.0, 2.0, 4.0, 8.0]
DRIFTS = [0.30, 0.24, 0.20, 0.15]
ACCS = [150.0, 146.0, 150.0, 170.0]


def test_frontier_at_equal_drift_interpolates_between_the_bracketing_voltages():
    f = passive_frontier(VOLTS, DRIFTS, ACCS)
    # at a voltage's own drift: that voltage's acceleration
    for d, a in zip(DRIFTS, ACCS):
        assert f.at(d) == pytest.approx(a)
    # between 2 V (0.24) and 4 V (0.20): linear in drift
    assert f.at(0.22) == pytest.approx(148.0)
    assert f.bracket(0.22) == (2.0, 4.0)
    # a controller at 0.22 cm with 133.2 cm/s^2 is 10 % below the frontier
    r, where = ratio_at_equal_drift(133.2, 0.22, f)
    assert where == "inside" and r == pytest.approx(0.9)
    # stiffer than 8 V: against 8 V's acceleration; softer than 0 V: 0 V's, times the excess drift
    assert ratio_at_equal_drift(153.0, 0.10, f) == (pytest.approx(153.0 / 170.0), "stiffer")
    r, where = ratio_at_equal_drift(150.0, 0.36, f)
    assert where == "softer" and r == pytest.approx(1.2)
    assert ratio_at_equal_drift(float("nan"), 0.2, f)[1] == "failed"


def test_statistics_are_the_robust_figures_they_name():
    r = np.array([0.8, 0.85, 0.9, 0.95, 1.0, 1.05, 1.1, 1.2, 1.3, 2.0])
    assert statistic(r, "median") == pytest.approx(1.025)
    assert statistic(r, "q80") == pytest.approx(np.quantile(r, 0.8))
    assert statistic(r, "cvar20") == pytest.approx((1.3 + 2.0) / 2)
    assert statistic(r, "median+q80") == pytest.approx(0.5 * (1.025 + np.quantile(r, 0.8)))
    # a failed case (nan) is worst: it moves the tail, never improves it
    assert statistic(np.append(r, np.nan), "cvar20") > statistic(r, "cvar20")
    assert set(STATISTICS) == {"median", "q80", "cvar20", "median+q80"}


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(0.0, 1.0), min_size=len(LPV_SPACE.parameters), max_size=len(LPV_SPACE.parameters)))
def test_search_space_decodes_inside_its_box_and_encodes_back(u):
    values = LPV_SPACE.decode(u)
    for p in LPV_SPACE.parameters:
        v = values[p.name]
        if p.choices:
            assert v in p.choices
        else:
            assert p.low - 1e-12 * abs(p.low) <= v <= p.high + 1e-12 * abs(p.high)
    again = LPV_SPACE.decode(LPV_SPACE.encode(values))
    for p in LPV_SPACE.parameters:
        if p.choices:
            assert again[p.name] == values[p.name]
        else:
            assert again[p.name] == pytest.approx(values[p.name], rel=1e-9, abs=1e-9 * max(abs(p.low), abs(p.high)))


def test_the_lpv_start_point_is_the_problem_settings(problem):
    values = lpv_values(problem.design.lpv)
    s = tunable("lpv").settings(problem, values)
    eps = problem.design.lpv.eps
    assert s == problem.design.lpv.replace(eps=values["eps"]) and (eps is None or eps == values["eps"])
    # the modal channel: the transmissibility itself (no band) or a band-pass
    assert tunable("lpv").settings(problem, {**values, "modal_channel": "transmissibility"}).modal_band_hz == ()
    band = tunable("lpv").settings(problem, {**values, "modal_channel": "band", "modal_low_hz": 1.0,
                                             "modal_high_hz": 12.0})
    assert band.modal_band_hz == (1.0, 12.0)
    # the tuned table holds the searched fields only, and it parses as a [design.lpv] table
    from studio.settings import LPVSettings, settings_from_table
    from studio.tuning.tunables import tuned_table

    table = tuned_table(tunable("lpv"), problem, {**values, "modal_channel": "band"})
    assert "modal_channel" not in table and "grid_points" not in table and table["rate_bound"] == s.rate_bound
    assert settings_from_table(LPVSettings, table, "tuned").modal_band_hz == tuple(table["modal_band_hz"])
    space = SearchSpace((Parameter("n", 1, 9, integer=True), Parameter("c", choices=("a", "b", "c"))))
    assert space.decode([0.5, 0.99]) == {"n": 5, "c": "c"}


def test_suite_spec_is_parsed_strictly():
    s = parse_suite("n=4,seed=3,pga=0.2/0.5,cases=problem")
    assert (s.n, s.seed, s.pga_g, s.problem_cases) == (4, 3, (0.2, 0.5), True)
    from studio.errors import StudioInputError

    for bad in ("n=4,sed=3", "n=x", "pga=0", "seed=1", "cases=all"):
        with pytest.raises(StudioInputError):
            parse_suite(bad)


@pytest.fixture(scope="module")
def toy_suite(problem):
    return build_suite(problem, "n=3,seed=7,pga=0.3/0.5,duration=6")


def test_suite_frontiers_are_physical(problem, toy_suite):
    assert toy_suite.n_cases == 3 and toy_suite.pga_g == [0.3, 0.5, 0.3]
    for f in toy_suite.frontiers:
        assert np.all(np.diff(f.drifts) < 0)          # more voltage, less drift, on every record
        assert f.voltages_v[0] == 0.0 and f.voltages_v[-1] == problem.damper.v_max


def test_a_noisy_suite_runs_the_controllers_with_the_sensor_noise(problem, toy_suite):
    """``noise=SEED``: the controllers' closed loops read the problem's sensor noise (case ``i``
    with seed ``SEED + i``); the passive frontier, which reads no sensor, is the clean suite's;
    the suite's fingerprint differs (stored candidates of the two never mix)."""
    from studio.controllers.registry import resolve
    from studio.errors import StudioInputError
    from studio.simulation.batch import simulate_batch

    noisy = build_suite(problem, "n=3,seed=7,pga=0.3/0.5,duration=6,noise=5")
    assert noisy.spec.noise_seed == 5 and noisy.noise_seeds == [5, 6, 7] and toy_suite.noise_seeds == [None] * 3
    assert noisy.fingerprint != toy_suite.fingerprint
    assert [f.values.tolist() for f in noisy.frontiers] == [f.values.tolist() for f in toy_suite.frontiers]
    ctl = resolve("clipped_optimal", problem)
    clean = simulate_batch(problem, toy_suite.controller_cases(ctl))
    with_noise = simulate_batch(problem, noisy.controller_cases(ctl))
    again = simulate_batch(problem, noisy.controller_cases(ctl))
    assert [m["peak_acc2_cm_s2"] for m in with_noise] == [m["peak_acc2_cm_s2"] for m in again]  # seeded
    assert all(a["peak_acc2_cm_s2"] != b["peak_acc2_cm_s2"] for a, b in zip(clean, with_noise))
    with pytest.raises(StudioInputError, match="n, seed and noise must be >= 0"):
        parse_suite("n=3,noise=-1")
    with pytest.raises(StudioInputError, match="keys: n, seed, pga, at2, records, cases, duration, prefix, noise"):
        parse_suite("n=3,noisy=1")


def _bad_clipped(problem):
    """A deliberately poor start: the LQR almost ignores acceleration."""
    co = problem.design.clipped_optimal.replace(acc_weight=0.02, drift_weight=50.0, force_weight=0.05)
    return dataclasses.replace(problem, design=dataclasses.replace(problem.design, clipped_optimal=co))


def test_tuning_improves_the_objective_and_resumes_without_evaluating_again(problem, toy_suite, tmp_path):
    from studio.tuning import tune

    bad = _bad_clipped(problem)
    first = tune("clipped_optimal", bad, toy_suite, budget=5, out_dir=tmp_path, seed=3, population=4, workers=0,
                 progress=False)
    assert first.evaluated == 5 and first.reused == 0
    # resumed with a larger budget: the 5 stored candidates are read, only the new ones evaluated
    more = tune("clipped_optimal", bad, toy_suite, budget=9, out_dir=tmp_path, seed=3, population=4, workers=0,
                progress=False)
    assert more.reused == 5 and more.evaluated == 4
    assert [r["key"] for r in more.history[:5]] == [r["key"] for r in first.history]
    again = tune("clipped_optimal", bad, toy_suite, budget=9, out_dir=tmp_path, seed=3, population=4, workers=0,
                 progress=False)
    assert again.evaluated == 0 and again.reused == 9
    assert [r["objective"] for r in again.history] == [r["objective"] for r in more.history]
    # the objective improved on the poor start, and the tuned settings are what the best candidate ran
    assert more.best["objective"] < more.start["objective"]
    assert more.table["acc_weight"] == pytest.approx(more.best["values"]["acc_weight"])
    assert (tmp_path / "convergence.png").stat().st_size > 10_000
    summary = json.loads((tmp_path / "tuning.json").read_text())
    assert summary["candidates"] == 9 and summary["best"]["key"] == more.best["key"]
    assert len(list((tmp_path / "candidates").glob("*.json"))) == 9


def test_a_failed_or_uncertified_design_is_an_infeasible_candidate(problem, toy_suite):
    from studio.tuning.engine import suite_payload

    payload = suite_payload(toy_suite, problem)
    values = lpv_values(problem.design.lpv)
    # a back-off below the reconstruction slack cannot be certified: stage 2 is infeasible by construction
    res = evaluate_candidate("lpv", problem, {**values, "backoff": 0.04}, payload, "median+q80")
    assert res["status"] == "design_failed" and not res["feasible"] and res["objective"] > INFEASIBLE
    assert res["closed_loops"] == 0
    ok = evaluate_candidate("lpv", problem, values, payload, "median+q80")
    assert ok["status"] == "ok" and ok["certificate"]["verified"]
    cert = ok["certificate"]
    assert cert["certified_rate_bound"] >= cert["requested_rate_bound"]
    assert cert["controller_max_pole_rad_s"] <= 0.2 * np.pi / problem.sensors.dt
    assert ok["closed_loops"] == toy_suite.n_cases and len(ok["ratios"]) == toy_suite.n_cases
    assert all(math.isfinite(r) and 0.5 < r < 2.0 for r in ok["ratios"])
    # a certified design is scored by its statistic unless it breaks the drift constraints
    expected = statistic(ok["ratios"], "median+q80") if ok["drift_violation"] == 0 else INFEASIBLE + ok["drift_violation"]
    assert ok["objective"] == pytest.approx(expected) and ok["objective"] < res["objective"]
    # an unverified design is refused before any closed loop runs
    from studio.synthesis import design_lpv

    design = design_lpv(problem, grid_points=5, verify=False)
    assert not design.verified
    ctl, cert, status, message = build_candidate(_Unverified(design), problem, values)
    assert ctl is None and status == "uncertified" and "not certified" in message


class _Unverified:
    """The LPV candidate builder on a design whose verification was not run."""

    kind = "lpv"

    def __init__(self, design):
        self.design = design

    def build(self, problem, values):
        from studio.tuning.tunables import certificate_of

        return certificate_of(problem, self.design)


def test_a_design_that_reads_drift_and_velocity_is_certified_and_runs_batched(problem, toy_suite):
    """The tuner's measurement choice: y = -(a2 + kd x_b + kv v_b). The design is certified on that
    measured output, its controller reads the base drift as a third input, and the batched loop
    (its parametric twin) is the simulated one."""
    from studio.controllers.lpv import controller_for
    from studio.metrics import case_metrics
    from studio.simulation import simulate
    from studio.simulation.batch import BatchCase, simulate_batch
    from studio.synthesis import design_lpv

    design = design_lpv(problem, drift_gain=-25.0, velocity_gain=-8.0)
    assert design.verified and design.measurement == (-25.0, -8.0)
    gp = design.plant_at(0.05)
    own = design_lpv(problem, verify=False).plant_at(0.05)
    assert not np.allclose(gp.y_true[0], own.y_true[0])   # the measurement blends drift and velocity in
    ws = [i for i, n in enumerate(gp.state_names) if n.startswith("ws")]
    assert ws and [own.state_names[i] for i in ws] == [gp.state_names[i] for i in ws]
    np.testing.assert_allclose(gp.A[ws], own.A[ws], atol=1e-12)  # W_s still weighs the acceleration
    ctl = controller_for(problem, design)
    assert ctl.inputs == ("floor2_acc_m_s2", "base_vel_m_s", "base_disp_m")
    m = toy_suite.motions[1]
    batched = simulate_batch(problem, [BatchCase(m, ctl)])[0]
    ref = case_metrics(simulate(problem, m, ctl), problem.structure.mass, [d.between for d in problem.dampers])
    assert batched["peak_acc2_cm_s2"] == pytest.approx(ref["peak_acc2_cm_s2"], rel=1e-9)
    assert batched["peak_drift_cm"] == pytest.approx(ref["peak_drift_cm"], rel=1e-9)


def test_the_paper_design_keeps_the_papers_weights_under_a_tuned_table():
    from studio.settings import LPV_MEASUREMENT_GAINS, LPV_WEIGHT_FIELDS, LPVSettings

    tuned = LPVSettings(ws_gain=0.5, wu_gain=1e-3, drift_gain=-20.0, rate_bound=7.0)
    paper = tuned.named("lpv_paper")
    assert all(getattr(paper, f) == getattr(LPVSettings, f) for f in LPV_WEIGHT_FIELDS + LPV_MEASUREMENT_GAINS)
    assert paper.rate_bound == 7.0 and paper.objective == "gamma"


def test_cli_tune_writes_the_tuned_table_and_the_validation(problem, tmp_path, capsys):
    import tomllib

    from studio.cli import main

    out = tmp_path / "co.toml"
    code = main(["tune", "clipped_optimal", "--budget", "2", "--workers", "0", "--train", "n=2,seed=7,duration=4",
                 "--validation", "n=2,seed=8,duration=4", "--dir", str(tmp_path / "d"), "--out", str(out),
                 "--no-progress"])
    assert code == 0
    table = tomllib.loads(out.read_text())["design"]["clipped_optimal"]
    from studio.settings import ClippedOptimalSettings, settings_from_table

    assert isinstance(settings_from_table(ClippedOptimalSettings, table, "tuned"), ClippedOptimalSettings)
    text = capsys.readouterr().out
    assert "vs frontier at equal drift" in text and "clipped_optimal (tuned)" in text and "passive 4 V" in text
    assert (tmp_path / "d" / "pareto.png").stat().st_size > 10_000
    assert main(["tune", "lpv", "--budget", "0"]) == 2


def test_a_bad_suite_spec_stops_tune_and_fair_before_any_work(tmp_path, capsys):
    """A bad --validation (or a missing at2 folder) is refused before the tuning or the training
    suite runs: no tuning folder is made, no controller is designed."""
    from studio.cli import main

    d = tmp_path / "d"
    assert main(["tune", "clipped_optimal", "--budget", "2", "--workers", "0", "--train", "n=2,seed=7,duration=4",
                 "--validation", "n=2,noise=x", "--dir", str(d), "--no-progress"]) == 2
    assert "--validation: 'noise=x': the value is not a number" in capsys.readouterr().err and not d.exists()
    assert main(["fair", "--controllers", "lpv", "--validation", f"at2={tmp_path / 'nope'}", "--dir", str(d)]) == 2
    err = capsys.readouterr().err
    assert "--validation: at2=" in err and "folder not found" in err and "gamma_opt" not in err and not d.exists()


def test_fixed_choices_are_held_and_the_rest_searched(problem, toy_suite, tmp_path, capsys):
    from studio.cli import main
    from studio.tuning import tune

    cont = dataclasses.replace(problem, design=dataclasses.replace(
        problem.design, clipped_optimal=problem.design.clipped_optimal.replace(voltage_law="continuous")))
    res = tune("clipped_optimal", cont, toy_suite, budget=6, out_dir=tmp_path / "a", seed=1, population=5, workers=0,
               progress=False, fixed=("voltage_law", "velocity_source"))
    laws = {r["values"]["voltage_law"] for r in res.history}
    sources = {r["values"]["velocity_source"] for r in res.history}
    assert laws == {"continuous"} and sources == {cont.design.clipped_optimal.velocity_source}
    # the others moved: five new candidates, five different LQR acceleration weights
    assert len({r["values"]["acc_weight"] for r in res.history}) == 6
    assert res.table["voltage_law"] == "continuous"
    # without --fix the law is one of the free choices: a generation tries both
    free = tune("clipped_optimal", problem, toy_suite, budget=9, out_dir=tmp_path / "b", seed=1, population=8,
                workers=0, progress=False)
    assert {r["values"]["voltage_law"] for r in free.history} == {"switched", "continuous"}
    with pytest.raises(Exception, match="--fix names 'voltage'.*voltage_law"):
        tune("clipped_optimal", problem, toy_suite, budget=2, out_dir=tmp_path / "c", workers=0, progress=False,
             fixed=("voltage",))
    assert main(["tune", "clipped_optimal", "--fix", "voltag_law", "--budget", "2", "--workers", "0",
                 "--train", "n=2,seed=7,duration=4", "--dir", str(tmp_path / "d")]) == 2
    assert "--fix names 'voltag_law'" in capsys.readouterr().err
    # the written table is the whole [design.clipped_optimal]: a field the tuner does not search
    # (the estimator's channels) stays the problem's, so the table designs what the candidates ran
    import tomllib
    from importlib.resources import files

    text = (files("studio.data.problems") / "paper_testbed.toml").read_text()
    text = text.replace("[design.clipped_optimal]\n", '[design.clipped_optimal]\nvoltage_law = "continuous"\n'
                        'estimator_channels = ["base_disp_m", "floor2_acc_m_s2"]\n', 1)
    (tmp_path / "p.toml").write_text(text)
    out = tmp_path / "co.toml"
    assert main(["tune", "clipped_optimal", "--problem", str(tmp_path / "p.toml"), "--fix", "voltage_law",
                 "--budget", "2", "--workers", "0", "--train", "n=2,seed=7,duration=4", "--validation", "none",
                 "--dir", str(tmp_path / "e"), "--out", str(out), "--no-progress"]) == 0
    table = tomllib.loads(out.read_text())["design"]["clipped_optimal"]
    assert table["estimator_channels"] == ["base_disp_m", "floor2_acc_m_s2"] and table["voltage_law"] == "continuous"
