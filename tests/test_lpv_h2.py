"""The observer-based LPV H2 design in force coordinates: its synthesis against the LQG optimum,
its certificate against python-control, the model inverse of its runtime, files and errors."""

import dataclasses

import control
import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st

from studio.controllers.lpv_h2 import ACC, DISP, RHO, controller_for, runtime_from_design, step_function
from studio.errors import StudioInputError
from studio.models.dampers import make_damper
from studio.synthesis.h2 import LPVH2Design, design_lpv_h2, force_plant, verify_h2


@pytest.fixture(scope="module")
def inverted(problem):
    return design_lpv_h2(problem)


@pytest.fixture(scope="module")
def scheduled(problem):
    return design_lpv_h2(problem, passive="scheduled", eps=0.05, voltage_law="continuous")


def _lqg_closed_loop_h2(plant) -> float:
    """The H2 norm of the LQG-optimal loop of the (LTI) design model: two Riccati equations."""
    A, B1, B2, C1, D12, C2, D21 = (plant.A[0], plant.B1, plant.B2, plant.C1, plant.D12, plant.C2, plant.D21)
    R, S = D12.T @ D12, C1.T @ D12
    P = scipy.linalg.solve_continuous_are(A, B2, C1.T @ C1, R, s=S)
    K = -np.linalg.solve(R, B2.T @ P + S.T)
    V, Sw = D21 @ D21.T, B1 @ D21.T
    Pf = scipy.linalg.solve_continuous_are(A.T, C2.T, B1 @ B1.T, V, s=Sw)
    L = (Pf @ C2.T + Sw) @ np.linalg.inv(V)
    Acl = np.block([[A, B2 @ K], [L @ C2, A + B2 @ K - L @ C2]])
    Bcl = np.vstack([B1, L @ D21])
    Ccl = np.hstack([C1, D12 @ K])
    return float(control.norm(control.ss(Acl, Bcl, Ccl, 0), p=2))


def test_the_lmi_synthesis_attains_the_lqg_optimum(problem):
    """With the passive force inverted the design model is LTI: the two LMI problems (state
    feedback, filter) must give a loop whose H2 norm (python-control) is the LQG optimum's (two
    Riccati equations), to 0.5 %; the design itself then takes the Riccati gains."""
    from studio.synthesis.h2 import LPVH2Design, _force_scale, _synthesise

    s = problem.design.lpv_h2.replace(sensor_filters=False)
    plant = force_plant(problem, s)
    K, L = _synthesise(plant, _force_scale(problem), lti_by_riccati=False)
    d = LPVH2Design(s, plant, K, L, problem.damper.model, dict(problem.damper.params), problem.sensors.dt,
                    np.zeros((0, 0)), np.zeros((0, 0)), np.zeros(0))
    A, B, C = d.closed_loop(0.0)
    norm = float(control.norm(control.ss(A, B, C, 0), p=2))
    optimum = _lqg_closed_loop_h2(plant)
    assert optimum <= norm <= 1.005 * optimum
    riccati = design_lpv_h2(problem, s)
    assert riccati.verification.frozen_h2_norms[0] == pytest.approx(optimum, rel=1e-6)


def test_the_certificate_bounds_the_frozen_norms(inverted, scheduled):
    for d in (inverted, scheduled):
        v = d.verification
        assert d.verified and not v.messages
        # the certified bound is above every frozen loop's H2 norm (python-control) ...
        assert max(v.frozen_h2_norms) <= d.bound
        assert v.sampled_spectral_radius < 1.0 and v.controller_max_pole_rad_s <= v.pole_limit_rad_s
        assert v.worst_decrease < 0.0 < v.worst_output
    # ... and tight where there is one frozen loop (the LTI case): the analysis backs off 0.2 %
    assert inverted.bound <= 1.003 * inverted.verification.frozen_h2_norms[0]
    assert scheduled.verification.points == 11 and inverted.verification.points == 1
    lo, hi = scheduled.plant.theta
    assert 0 < lo < hi  # N s/m: the passive secant at rho_max and at 0


def test_a_tampered_controller_loses_its_certificate(inverted):
    """The check is not a formality: the same certificate with the state feedback tripled fails."""
    bad = dataclasses.replace(inverted, K=tuple(3.0 * k for k in inverted.K), verification=None)
    v = verify_h2(bad)
    assert not v.verified and v.messages
    with pytest.raises(StudioInputError, match="not verified"):
        bad.require_verified()


def test_the_plant_carries_the_secant_between_its_vertices(problem, scheduled):
    damper = make_damper(problem.damper.model, problem.damper.params)
    s = scheduled.settings
    p = force_plant(problem, s)
    lo, hi = p.theta
    # the secant k(rho) = f_a / (|rho| + eps) + c_0 exp(-(rho/v_0)^2) at rho_max and at 0
    q = damper.params
    assert hi == pytest.approx(q["f_a"] / s.eps + q["c_0"], rel=1e-12)
    assert lo == pytest.approx(q["f_a"] / (s.rho_max + s.eps) + q["c_0"] * np.exp(-(s.rho_max / q["v_0"]) ** 2),
                               rel=1e-12)
    # the vertices differ only in the damper's velocity column
    diff = p.A[1] - p.A[0]
    assert np.count_nonzero(np.abs(diff).sum(axis=0)) == 1


@settings(max_examples=60, deadline=None)
@given(a2=st.floats(-20, 20), rho=st.floats(-0.5, 0.5), xb=st.floats(-0.02, 0.02),
       seed=st.integers(0, 10_000))
def test_the_voltage_is_the_model_inverse(problem, scheduled, a2, rho, xb, seed):
    """The step's voltage makes the model force the asked total force wherever it is inside
    [0, v_max]; at a bound, the asked force lies beyond what that bound gives."""
    runtime = runtime_from_design(scheduled, problem.damper.v_max)
    f = step_function(scheduled, runtime)
    xh = np.random.default_rng(seed).normal(scale=1e-3, size=runtime.n_states)
    meas = np.zeros(3)
    meas[ACC], meas[RHO], meas[DISP] = a2, rho, xb
    _, v = f(xh, meas)
    v = float(v)
    assert 0.0 <= v <= problem.damper.v_max
    if abs(rho) < runtime.zero_velocity_threshold:
        assert v == 0.0
        return
    # the asked total force, recomputed from the tables and the secant
    damper = make_damper(scheduled.damper_model, scheduled.damper_params)
    from studio.synthesis.h2 import secant_function

    s = scheduled.settings
    theta = float(secant_function(damper, s.eps)(min(abs(rho), s.rho_max)))
    t = scheduled.t_of_theta(theta)
    i = np.searchsorted(runtime.t_grid, t, side="right") - 1
    i = min(max(i, 0), runtime.t_grid.size - 2)
    w = (t - runtime.t_grid[i]) / (runtime.t_grid[i + 1] - runtime.t_grid[i])
    Cd = (1 - w) * runtime.Cd[i] + w * runtime.Cd[i + 1]
    Dd = (1 - w) * runtime.Dd[i] + w * runtime.Dd[i + 1]
    asked = float((Cd @ xh + Dd @ np.array([a2, xb]))[0]) + theta * rho
    force = float(damper.force(rho, v))
    f0, f8 = float(damper.force(rho, 0.0)), float(damper.force(rho, problem.damper.v_max))
    if 0.0 < v < problem.damper.v_max:
        assert force == pytest.approx(asked, rel=1e-9, abs=1e-9)
    elif v == 0.0:
        assert (asked - f0) * np.sign(f8 - f0) <= 1e-9
    else:
        assert (asked - f8) * np.sign(f8 - f0) >= -1e-9


def test_the_design_file_round_trip_and_its_errors(inverted, problem, tmp_path):
    path = tmp_path / "h2.json"
    inverted.save(path)
    back = LPVH2Design.load(path)
    assert back.verified and back.bound == inverted.bound and back.settings == inverted.settings
    a, b = controller_for(problem, inverted), controller_for(problem, back)
    x = np.zeros(a.x0.size)
    meas = np.array([1.5, 0.1, 0.004])
    assert np.array_equal(np.asarray(a.step_function(x, meas)[1]), np.asarray(b.step_function(x, meas)[1]))
    (tmp_path / "bad.json").write_text('{"format": "other"}')
    with pytest.raises(StudioInputError, match="bad.json: not an LPV H2 design file"):
        LPVH2Design.load(tmp_path / "bad.json")
    with pytest.raises(StudioInputError, match="no such LPV H2 design file"):
        LPVH2Design.load(tmp_path / "missing.json")
    unverified = dataclasses.replace(inverted, verification=None)
    with pytest.raises(StudioInputError, match="not verified"):
        unverified.save(tmp_path / "u.json")


def test_bad_settings_name_the_field(problem):
    with pytest.raises(StudioInputError, match="field 'passive' is 'both'; known: inverted, scheduled"):
        design_lpv_h2(problem, passive="both")
    with pytest.raises(StudioInputError, match="force_weight"):
        design_lpv_h2(problem, force_weight=0.0)
    with pytest.raises(StudioInputError, match="Bingham-type"):
        design_lpv_h2(problem.with_damper("bouc-wen"))


def test_the_closed_loop_beats_passive_at_equal_drift_on_el_centro(problem, inverted):
    """On El Centro at 0.6 g: less peak acceleration than the passive voltage whose drift is no
    smaller (the frontier's neighbour), and the damper used (mean voltage above 0.5 V)."""
    from studio.controllers import Passive
    from studio.excitation import load_record
    from studio.simulation.batch import BatchCase, simulate_batch

    motion = load_record("el-centro").scaled_to_pga(0.6)
    ctl = controller_for(problem, inverted)
    volts = [0.0, 0.5, 1.0, 2.0, 4.0, 8.0]
    m = simulate_batch(problem, [BatchCase(motion, ctl)] + [BatchCase(motion, Passive(v)) for v in volts])
    h2, passive = m[0], m[1:]
    assert h2["mean_voltage_v"] > 0.5
    # the passive curve at the controller's drift (linear between the voltages around it)
    drifts = np.array([x["peak_drift_cm"] for x in passive])
    accs = np.array([x["peak_acc2_cm_s2"] for x in passive])
    order = np.argsort(drifts)
    acc_at = np.interp(h2["peak_drift_cm"], drifts[order], accs[order])
    assert drifts.min() <= h2["peak_drift_cm"] <= drifts.max()
    assert h2["peak_acc2_cm_s2"] < acc_at


def test_the_tuner_knows_it(problem, tmp_path):
    from studio.tuning.tunables import build_candidate, start_values, tunable

    t = tunable("lpv_h2")
    values = start_values(t, problem)
    assert values["passive"] == problem.design.lpv_h2.passive
    ctl, cert, status, msg = build_candidate(t, problem, values)
    assert status == "ok" and cert["verified"] and cert["bound"] >= cert["worst_frozen_h2_norm"]
    # a candidate whose continuous loop is stable but whose sampled loop is not (a fast observer
    # on a quiet accelerometer) is infeasible, not an error
    fast = dict(passive="inverted", eps=0.02, drift_weight=32.55, force_weight=0.1016, acc_noise=1e-3,
                drift_noise=0.001355, ground_hz=1.157, ground_damping=0.6058, force_error_n=1.432,
                force_error_tau_s=0.4504, sensor_filters=False, voltage_law="continuous")
    ctl, cert, status, msg = build_candidate(t, problem, fast)
    assert ctl is None and status == "uncertified" and "the sampled loop is unstable" in msg
    assert cert["sampled_spectral_radius"] > 1.0 and not cert["verified"]


def test_the_switched_law_is_dykes_on_the_model_force(problem):
    """``voltage_law = "switched"``: v_max exactly when the asked force is beyond the model force
    at the voltage applied, in the direction that force pushes; the previous voltage is a state."""
    d = design_lpv_h2(problem, voltage_law="switched")
    runtime = runtime_from_design(d, problem.damper.v_max)
    f = step_function(d, runtime)
    n = runtime.n_states
    assert f.size1_in(0) == n + 1
    damper = make_damper(d.damper_model, d.damper_params)
    rng = np.random.default_rng(3)
    seen = set()
    for _ in range(200):
        xh = rng.normal(scale=2e-3, size=n)
        v_prev = rng.choice([0.0, problem.damper.v_max])
        a2, rho, xb = rng.normal(scale=3.0), rng.normal(scale=0.1), rng.normal(scale=5e-3)
        x_next, v = f(np.r_[xh, v_prev], np.array([a2, rho, xb]))
        v = float(v)
        asked = float((runtime.Cd[0] @ xh + runtime.Dd[0] @ np.array([a2, xb]))[0])
        now = float(damper.force(rho, v_prev))
        expect = problem.damper.v_max if (asked - now) * now > 0 and abs(rho) >= runtime.zero_velocity_threshold \
            else 0.0
        assert v == expect and float(np.asarray(x_next).ravel()[-1]) == v
        seen.add(v)
    assert seen == {0.0, problem.damper.v_max}


def test_extra_displacement_channels(problem):
    """``extra_channels``: the first floor's laser as a third channel of the observer (a third
    measured output, a fourth step input); accelerations and unknown names are refused."""
    d = design_lpv_h2(problem, extra_channels=["floor1_disp_m"], voltage_law="continuous")
    assert d.verified and d.plant.C2.shape[0] == 3
    ctl = controller_for(problem, d)
    assert ctl.inputs[-1] == "floor1_disp_m" and ctl.step_function.size1_in(1) == 4
    # the base accelerometer sees the damper force directly: only through its modelled filter,
    # where the force drives the filter's state (and the filtered channel has no feedthrough)
    with pytest.raises(StudioInputError, match="'base_acc_m_s2' sees the damper force directly"):
        design_lpv_h2(problem, extra_channels=("base_acc_m_s2",), sensor_filters=False)
    plant = force_plant(problem, problem.design.lpv_h2.replace(extra_channels=("base_acc_m_s2",)))
    i = plant.state_names.index("sensor_filter_2_1")
    assert plant.B2[i, 0] != 0.0 and plant.B2[plant.state_names.index("sensor_filter_0_1"), 0] == 0.0
    assert np.all(plant.C2[2, :-6] == 0.0)  # the filtered channel reads its filter's state only
    with pytest.raises(StudioInputError, match=r"extra_channels\[0\] is 'floor9_disp'"):
        design_lpv_h2(problem, extra_channels=("floor9_disp",))
    with pytest.raises(StudioInputError, match="names 'floor1_disp_m' twice"):
        design_lpv_h2(problem, extra_channels=("floor1_disp_m", "floor1_disp_m"))


def test_the_cli_designs_saves_and_runs_it(tmp_path, capsys):
    import json

    from studio.cli import main

    out = tmp_path / "h2.json"
    assert main(["design", "lpv_h2", "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["verified"] and summary["design_file"] == str(out) and LPVH2Design.load(out).verified
    assert main(["simulate", "--record", "el-centro", "--pga", "0.2", "--controller", f"lpv_h2:{out}", "--json"]) == 0
    run = json.loads(capsys.readouterr().out)
    assert 0.0 < run["peak_acc2_cm_s2"] < 236.5 and run["controller_faults"] == 0  # below the bare structure
    assert main(["design", "lpv_h2", "--out", str(tmp_path / "no" / "h2.json")]) == 2
    assert "does not exist" in capsys.readouterr().err
