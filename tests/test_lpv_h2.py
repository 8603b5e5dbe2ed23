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


#: a continuous two-channel design with moderate noise intensities (the table shipped before the
#: sampled-data design): the synthesis checks below compare with Riccati equations solved in
#: physical units, which the shipped table's tiny noise intensities would make ill-conditioned
MODERATE = dict(drift_weight=274.2, force_weight=0.1917, acc_noise=0.02, drift_noise=0.00179, ground_hz=3.165,
                ground_damping=0.937, force_error_n=39.6, force_error_tau_s=0.3105, extra_channels=(),
                discretisation="tustin", disturbance_feedback=True, force_estimate="model")


@pytest.fixture(scope="module")
def shipped(problem):
    return design_lpv_h2(problem)


@pytest.fixture(scope="module")
def scheduled(problem):
    return design_lpv_h2(problem, **dict(MODERATE, passive="scheduled", eps=0.05, voltage_law="continuous"))


#: the exact sampled-data design reading all four channels
SAMPLED_FOUR = dict(MODERATE, discretisation="sampled", voltage_law="continuous",
                    extra_channels=("base_acc_m_s2", "floor1_disp_m"))


@pytest.fixture(scope="module")
def sampled(problem):
    return design_lpv_h2(problem, **SAMPLED_FOUR)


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

    s = problem.design.lpv_h2.replace(**MODERATE, sensor_filters=False)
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


def test_the_certificate_bounds_the_frozen_norms(shipped, scheduled):
    for d in (shipped, scheduled):
        v = d.verification
        assert d.verified and not v.messages
        # the certified bound is above every frozen loop's H2 norm (python-control) ...
        assert max(v.frozen_h2_norms) <= d.bound
        assert v.sampled_spectral_radius < 1.0 and v.meets_pole_limit
        assert v.worst_decrease < 0.0 < v.worst_output
    # ... and tight where there is one frozen loop (the LTI case): the analysis backs off 0.2 %
    assert shipped.bound <= 1.003 * shipped.verification.frozen_h2_norms[0]
    assert scheduled.verification.points == 11 and shipped.verification.points == 1
    lo, hi = scheduled.plant.theta
    assert 0 < lo < hi  # N s/m: the passive secant at rho_max and at 0


def test_a_tampered_controller_loses_its_certificate(shipped):
    """The check is not a formality: the same certificate with the state feedback tripled fails."""
    bad = dataclasses.replace(shipped, K=tuple(3.0 * k for k in shipped.K), verification=None)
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


def test_the_design_file_round_trip_and_its_errors(shipped, problem, tmp_path):
    path = tmp_path / "h2.json"
    shipped.save(path)
    back = LPVH2Design.load(path)
    assert back.verified and back.bound == shipped.bound and back.settings == shipped.settings
    a, b = controller_for(problem, shipped), controller_for(problem, back)
    x = np.zeros(a.x0.size)
    meas = np.array([1.5, 0.1, 0.004, 0.8, 0.003][:a.step_function.size1_in(1)])
    assert np.array_equal(np.asarray(a.step_function(x, meas)[1]), np.asarray(b.step_function(x, meas)[1]))
    (tmp_path / "bad.json").write_text('{"format": "other"}')
    with pytest.raises(StudioInputError, match="bad.json: not an LPV H2 design file"):
        LPVH2Design.load(tmp_path / "bad.json")
    with pytest.raises(StudioInputError, match="no such LPV H2 design file"):
        LPVH2Design.load(tmp_path / "missing.json")
    unverified = dataclasses.replace(shipped, verification=None)
    with pytest.raises(StudioInputError, match="not verified"):
        unverified.save(tmp_path / "u.json")


def test_bad_settings_name_the_field(problem):
    with pytest.raises(StudioInputError, match="field 'passive' is 'both'; known: inverted, scheduled"):
        design_lpv_h2(problem, passive="both")
    with pytest.raises(StudioInputError, match="force_weight"):
        design_lpv_h2(problem, force_weight=0.0)
    with pytest.raises(StudioInputError, match="Bingham-type"):
        design_lpv_h2(problem.with_damper("bouc-wen"))


def test_the_closed_loop_beats_passive_at_equal_drift_on_el_centro(problem, shipped):
    """On El Centro at 0.6 g: less peak acceleration than the passive voltage whose drift is no
    smaller (the frontier's neighbour), and the damper used (mean voltage above 0.5 V)."""
    from studio.controllers import Passive
    from studio.excitation import load_record
    from studio.simulation.batch import BatchCase, simulate_batch

    motion = load_record("el-centro").scaled_to_pga(0.6)
    ctl = controller_for(problem, shipped)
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
                force_error_tau_s=0.4504, sensor_filters=False, voltage_law="continuous", discretisation="tustin",
                measurements="two", disturbance_feedback=True, force_estimate="model")
    ctl, cert, status, msg = build_candidate(t, problem, fast)
    assert ctl is None and status == "uncertified" and "the sampled loop is unstable" in msg
    assert cert["sampled_spectral_radius"] > 1.0 and not cert["verified"]


@pytest.mark.parametrize("force_estimate", ["model", "corrected"])
def test_the_switched_law_is_dykes_on_the_model_force(problem, force_estimate):
    """``voltage_law = "switched"``: v_max exactly when the asked force is beyond the damper
    force at the voltage applied (the model's, or with the observer's force-error estimate, the
    tables' second output row), in the direction that force pushes; the previous voltage is a
    state."""
    d = design_lpv_h2(problem, **dict(MODERATE, voltage_law="switched", force_estimate=force_estimate))
    runtime = runtime_from_design(d, problem.damper.v_max)
    assert runtime.Cd.shape[1] == (2 if force_estimate == "corrected" else 1)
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
        outputs = runtime.Cd[0] @ xh + runtime.Dd[0] @ np.array([a2, xb])
        asked = float(outputs[0])
        now = float(damper.force(rho, v_prev)) + (float(outputs[1]) if force_estimate == "corrected" else 0.0)
        expect = problem.damper.v_max if (asked - now) * now > 0 and abs(rho) >= runtime.zero_velocity_threshold \
            else 0.0
        assert v == expect and float(np.asarray(x_next).ravel()[-1]) == v
        seen.add(v)
    assert seen == {0.0, problem.damper.v_max}


def test_extra_displacement_channels(problem):
    """``extra_channels``: the first floor's laser as a third channel of the observer (a third
    measured output, a fourth step input); an acceleration only through its modelled filter;
    unknown names are refused."""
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


def _sampled_model(d):
    """``Phi, Gam`` (ZOH), the sampled cost ``Qd, Nd, Rd``, and ``C2``, the noise covariances
    ``W``, ``V`` with each channel in units of its noise (``sy``)."""
    from studio.synthesis.sampled import sampled_cost, van_loan_noise, zoh

    p, dt = d.plant, d.dt
    A = p.A[0]
    Phi, Gam = zoh(A, p.B2, dt)
    Qd, Nd, Rd, _, _ = sampled_cost(A, p.B2, p.C1.T @ p.C1, p.C1.T @ p.D12, p.D12.T @ p.D12, dt)
    sy = np.linalg.norm(p.D21, axis=1)
    C2, D21 = p.C2 / sy[:, None], p.D21 / sy[:, None]
    return Phi, Gam, Qd, Nd, Rd, C2, van_loan_noise(A, p.B1 @ p.B1.T, dt), D21 @ D21.T / dt, sy


def test_the_sampled_design_is_the_sampled_data_lqg(sampled):
    """``discretisation = "sampled"``, cross-checked against python-control (SLICOT's Riccati
    solvers, not scipy's): the state feedback is ``dlqr`` of the zero-order-hold model with the
    continuous cost integrated over a sample, and the observer's current-estimator gain ``L`` is
    ``dlqe``'s predictor gain with ``Phi L`` (the process noise's covariance over a sample, the
    channels' white noise sampled)."""
    Phi, Gam, Qd, Nd, Rd, C2, W, V, sy = _sampled_model(sampled)
    K, _, _ = control.dlqr(Phi, Gam, Qd, Rd, Nd)
    assert np.linalg.norm(sampled.K[0] + K) <= 1e-6 * np.linalg.norm(K)
    L_pred, _, _ = control.dlqe(Phi, np.eye(sampled.n_states), C2, W, V)
    assert np.linalg.norm(Phi @ sampled.L[0] * sy[None, :] - L_pred) <= 1e-6 * np.linalg.norm(L_pred)
    p = sampled.plant
    assert p.C2.shape[0] == 4 and sampled.settings.extra_channels == ("base_acc_m_s2", "floor1_disp_m")


def test_the_shipped_sampled_gains_are_optimal(problem):
    """The shipped table's noise intensities (down to 1e-8 m sqrt(s)) leave the Kalman filter's
    covariance with a condition number near 1e17, where SLICOT's solver gives up. The gains are
    checked without a Riccati solver: each one's cost (``S``) or error covariance (``P``) from a
    Lyapunov equation of the loop it makes must give back the same gain."""
    import scipy.linalg

    d = design_lpv_h2(problem, disturbance_feedback=True)
    assert d.sampled and d.verified
    Phi, Gam, Qd, Nd, Rd, C2, W, V, sy = _sampled_model(d)
    K = d.K[0]
    S = scipy.linalg.solve_discrete_lyapunov((Phi + Gam @ K).T, Qd + Nd @ K + K.T @ Nd.T + K.T @ Rd @ K)
    K_again = -np.linalg.solve(Rd + Gam.T @ S @ Gam, Gam.T @ S @ Phi + Nd.T)
    assert np.linalg.norm(K_again - K) <= 1e-9 * np.linalg.norm(K)
    L_pred = Phi @ d.L[0] * sy[None, :]
    P = scipy.linalg.solve_discrete_lyapunov(Phi - L_pred @ C2, W + L_pred @ V @ L_pred.T)
    L_again = Phi @ P @ C2.T @ np.linalg.inv(C2 @ P @ C2.T + V)
    assert np.linalg.norm(L_again - L_pred) <= 1e-7 * np.linalg.norm(L_pred)
    # the check is not a formality: a gain 1 % off is no fixed point
    P = scipy.linalg.solve_discrete_lyapunov(Phi - 1.01 * L_pred @ C2, W + 1.0201 * L_pred @ V @ L_pred.T)
    assert np.linalg.norm(Phi @ P @ C2.T @ np.linalg.inv(C2 @ P @ C2.T + V) - 1.01 * L_pred) \
        > 1e-4 * np.linalg.norm(L_pred)


def test_the_sampled_certificate_is_on_the_sampled_loop(sampled):
    """The sampled design's certificate is a discrete one on the loop that runs: stable (the
    reported spectral radius is the analysed loop's), its bound above python-control's discrete
    H2 norm of that loop and within 0.3 % of it; no pole limit (nothing is approximated); the
    same certificate with the feedback tripled fails."""
    v = sampled.verification
    assert sampled.verified and v.pole_limit_rad_s is None and v.meets_pole_limit and v.points == 1
    A, B, C, D = sampled.sampled_closed_loop()
    assert v.sampled_spectral_radius == pytest.approx(float(np.abs(np.linalg.eigvals(A)).max()), rel=1e-9)
    assert v.sampled_spectral_radius < 1.0
    norm = float(control.norm(control.ss(A, B, C, D, sampled.dt), p=2))
    assert v.frozen_h2_norms == [pytest.approx(norm, rel=1e-9)]
    assert norm <= sampled.bound <= 1.003 * norm
    assert v.worst_decrease < 0.0 < v.worst_output
    bad = dataclasses.replace(sampled, K=tuple(3.0 * k for k in sampled.K), verification=None)
    assert not verify_h2(bad).verified
    with pytest.raises(ValueError, match="no continuous controller"):
        sampled.controller_matrices()


def test_the_sampled_step_is_the_current_estimator(problem, sampled):
    """The 500 Hz step of a sampled design, against the current estimator written out: with the
    prediction ``xh``, ``xe = xh + L (y - C2 xh)``, ``f = K xe``, and ``xh+ = Phi xe + Gamma F``
    with ``F`` the model force at the voltage the step returns."""
    from studio.synthesis.sampled import zoh

    runtime = runtime_from_design(sampled, problem.damper.v_max)
    f = step_function(sampled, runtime)
    p = sampled.plant
    Phi, Gam = zoh(p.A[0], p.B2, sampled.dt)
    K, L = sampled.K[0], sampled.L[0]
    damper = make_damper(sampled.damper_model, sampled.damper_params)
    rng = np.random.default_rng(5)
    v_max = problem.damper.v_max
    for _ in range(50):
        # a random estimate and measurement, scaled so that the asked force is the model force at
        # a voltage inside the range: the inverse is exact there
        rho = rng.choice([-1.0, 1.0]) * rng.uniform(0.01, 0.3)
        xh, y = rng.normal(scale=1e-3, size=p.n), rng.normal(scale=[3.0, 5e-3, 3.0, 5e-3])
        target = float(damper.force(rho, rng.uniform(0.1, 0.9) * v_max))
        c = target / float((K @ (xh + L @ (y - p.C2 @ xh)))[0])
        xh, y = c * xh, c * y
        x_next, v = f(xh, np.array([y[0], rho, *y[1:]]))
        xe = xh + L @ (y - p.C2 @ xh)
        assert 0.0 < float(v) < v_max
        applied = float(damper.force(rho, float(v)))
        assert applied == pytest.approx(float((K @ xe)[0]), rel=1e-9)
        assert np.allclose(np.asarray(x_next).ravel(), Phi @ xe + Gam[:, 0] * applied, rtol=1e-9, atol=1e-12)


def test_sampled_needs_the_passive_force_inverted(problem):
    with pytest.raises(StudioInputError, match="field 'discretisation' is 'sampled', which needs passive = 'inverted'"):
        design_lpv_h2(problem, discretisation="sampled", passive="scheduled")
    with pytest.raises(StudioInputError, match="field 'discretisation' is 'exact'; known: tustin, sampled"):
        design_lpv_h2(problem, discretisation="exact")


def test_an_extra_accelerometer_gets_the_accelerometer_noise(problem):
    """Each channel's noise by its quantity: an extra acceleration ``acc_noise``, an extra
    displacement ``drift_noise``."""
    s = problem.design.lpv_h2.replace(extra_channels=("base_acc_m_s2", "floor1_disp_m"), acc_noise=0.03,
                                      drift_noise=2e-3)
    plant = force_plant(problem, s)
    noise = np.abs(plant.D21[:, 2:6]).max(axis=1)
    assert noise == pytest.approx([0.03, 2e-3, 0.03, 2e-3])


def test_the_tuner_chooses_the_measurements_and_the_discretisation(problem):
    from studio.tuning.tunables import build_candidate, lpv_h2_settings, start_values, tunable, tuned_table

    t = tunable("lpv_h2")
    assert start_values(t, problem)["measurements"] == ("all" if problem.design.lpv_h2.extra_channels else "two")
    values = dict(start_values(t, problem), measurements="all", discretisation="sampled")
    s = lpv_h2_settings(problem, values)
    assert s.extra_channels == ("floor1_disp_m", "base_acc_m_s2") and s.discretisation == "sampled"
    assert tuned_table(t, problem, values)["extra_channels"] == ["floor1_disp_m", "base_acc_m_s2"]
    assert lpv_h2_settings(problem, dict(values, measurements="two")).extra_channels == ()
    # the sampled-data design is LTI: scheduling the passive force makes the candidate continuous
    assert lpv_h2_settings(problem, dict(values, passive="scheduled")).discretisation == "tustin"
    ctl, cert, status, msg = build_candidate(t, problem, values)
    assert status == "ok" and cert["verified"] and ctl.inputs[-2:] == ("floor1_disp_m", "base_acc_m_s2")
