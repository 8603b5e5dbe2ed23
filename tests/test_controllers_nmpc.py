"""NMPC: prediction model, estimator, box QP, condensing, RTI against IPOPT, closed loop, fallbacks.

Numbers checked here come from running the real pipeline on the paper's testbed; the closed-loop
comparisons use the full El Centro record at the problem's time scale.
"""

import dataclasses

import casadi as ca
import numpy as np
import pytest

from studio.controllers import registry
from studio.controllers.nmpc import (
    NMPCRTI,
    STATUS_OK,
    STATUS_PASSIVE,
    STATUS_SHIFTED,
    STATUS_UNCONVERGED,
    NMPCIpopt,
    NMPCSettings,
    PredictionModel,
    parse_options,
)
from studio.controllers.nmpc.qp import BoxQP
from studio.errors import StudioInputError
from studio.excitation import GroundMotion
from studio.simulation.case import prepare_motion, run_case
from studio.simulation.simulate import simulate

SETTLE_S = 0.5  # estimator transient from rest, excluded from tracking errors


@pytest.fixture(scope="module")
def problem(problem):
    """The testbed with the studio's default [design.nmpc] (the figures below are that design's;
    the testbed's own table is tuned, docs/tuning.md)."""
    return dataclasses.replace(problem, design=dataclasses.replace(problem.design, nmpc=NMPCSettings()))


@pytest.fixture(scope="module")
def rti(problem):
    return NMPCRTI(problem)


@pytest.fixture(scope="module")
def el_centro_06(problem, rti):
    """Compiled closed loop with the default RTI on El Centro 0.6 g, and its replay."""
    run = run_case(problem, "el-centro", 0.6, rti)
    return run, rti.replay(run.result.measurements)


def _short(problem, record, pga_g, seconds):
    m = prepare_motion(problem, record, pga_g)
    n = round(seconds / m.dt)
    return GroundMotion(m.name, m.dt, m.acc[:n], m.source)


# -- settings and registry ------------------------------------------------------------------
def test_kinds_registered_and_options_parsed(problem):
    assert {"nmpc_rti", "nmpc_ipopt"} <= set(registry.known_kinds())
    s = parse_options("horizon=25,rate_weight=1.5,hold_force_error=true,ground_prediction=zero")
    assert (s.horizon, s.rate_weight, s.hold_force_error, s.ground_prediction) == (25, 1.5, True, "zero")
    for bad, word in (("horizon=0", "horizon"), ("nope=1", "nope"), ("horizon=abc", "horizon"),
                      ("ground_prediction=future", "ground_prediction"), ("horizon", "field=value")):
        with pytest.raises(StudioInputError, match=word):
            parse_options(bad)
    with pytest.raises(StudioInputError, match="passive_voltage_v"):
        PredictionModel(problem, NMPCSettings(passive_voltage_v=9.0))
    with pytest.raises(StudioInputError, match="Bingham"):
        PredictionModel(problem.with_damper("bouc-wen"), NMPCSettings())


# -- prediction model -----------------------------------------------------------------------
def test_prediction_over_the_horizon_matches_fine_integration(problem):
    """20 intervals of 8 ms (one RK4 step each) against 64 RK4 steps per interval of the same
    ODE, random voltages and ground accelerations: largest error per state over the horizon,
    relative to that state's largest value (measured: 1.2 % for the base velocity, below 0.6 %
    for the rest; 2 substeps would give 0.15 %)."""
    model = PredictionModel(problem, NMPCSettings())
    assert model.N * model.h == pytest.approx(0.16)
    fine = model.rk4(model.h, 64, "fine")
    rng = np.random.default_rng(3)
    worst = np.zeros(6)
    for _ in range(10):
        xa = xb = np.concatenate([rng.uniform(-0.01, 0.01, 3), rng.uniform(-0.2, 0.2, 3)])
        u, ag = rng.uniform(0, 8, model.N), rng.uniform(-5, 5, model.N + 1)
        A, B = [], []
        for j in range(model.N):
            xa = np.asarray(model.step(xa, u[j], ag[j], ag[j + 1], 0.0)).ravel()
            xb = np.asarray(fine(xb, u[j], ag[j], ag[j + 1], 0.0)).ravel()
            A.append(xa)
            B.append(xb)
        A, B = np.array(A), np.array(B)
        worst = np.maximum(worst, np.max(np.abs(A - B), axis=0) / np.max(np.abs(B), axis=0))
    assert worst.max() < 0.02, worst
    assert worst.max() > 1e-4  # a real discretisation error, not the same integrator twice


def test_linearised_step_is_the_step_with_its_jacobians(problem):
    """The RTI's interval linearisation (the chain rule through the RK4 stages) gives the RK4
    step and its Jacobians as CasADi's differentiation of the step itself, to rounding, with one
    and two substeps."""
    rng = np.random.default_rng(5)
    for substeps in (1, 2):
        model = PredictionModel(problem, NMPCSettings(rk4_substeps=substeps))
        x, v, a0, a1, dF = ca.SX.sym("x", 6), ca.SX.sym("v"), ca.SX.sym("a0"), ca.SX.sym("a1"), ca.SX.sym("dF")
        xn = model.step(x, v, a0, a1, dF)
        ref = ca.Function("ref", [x, v, a0, a1, dF], [xn, ca.jacobian(xn, x), ca.jacobian(xn, v)])
        for _ in range(5):
            args = [np.concatenate([rng.uniform(-0.01, 0.01, 3), rng.uniform(-0.2, 0.2, 3)]), rng.uniform(0, 8),
                    rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-1, 1)]
            for a, b in zip(model.step_linearised(*args), ref(*args)):
                a, b = np.asarray(a), np.asarray(b)
                assert np.max(np.abs(a - b)) <= 1e-12 * np.max(np.abs(b)), substeps


def test_condensed_gradient_is_the_exact_gradient(problem, rti):
    """Gauss-Newton changes the Hessian only: the condensed gradient J'r is the gradient of the
    NMPC cost itself (central differences), and the condensed cost is that cost."""
    m = rti.model
    x0 = np.array([0.004, 0.005, 0.006, 0.08, 0.05, -0.02])
    u = np.linspace(1.0, 7.0, m.N)
    H, g, cost = rti.functions.condense(ca.DM(x0), 2.0, 0.0, u, 3.0)
    g = np.asarray(g).ravel()
    J = lambda uu: float(m.objective(ca.DM(x0), 2.0, 0.0, uu, 3.0))
    fd = np.array([(J(u + 1e-5 * e) - J(u - 1e-5 * e)) / 2e-5 for e in np.eye(m.N)])
    assert float(cost) == pytest.approx(J(u), rel=1e-12)
    assert np.max(np.abs(g - fd)) < 1e-6 * np.max(np.abs(g))
    H = np.asarray(H)
    assert np.allclose(H, H.T) and np.linalg.eigvalsh(H).min() > 0


# -- the box QP -----------------------------------------------------------------------------
def test_box_qp_matches_active_set_reference():
    n = 20
    qp = BoxQP(n, 10)
    ref = ca.conic("ref", "qrqp", {"h": ca.Sparsity.dense(n, n)},
                   {"print_iter": False, "print_header": False, "print_info": False, "max_iter": 500})
    rng = np.random.default_rng(0)
    n_active = []
    for _ in range(30):
        J = rng.standard_normal((60, n)) * np.logspace(0, rng.uniform(0, 2), n)
        H = J.T @ J + 1e-2 * np.eye(n)
        g = rng.standard_normal(n) * rng.uniform(1, 1000)
        lb = -rng.uniform(0, 1, n)
        ub = lb + 1
        d, pg = qp(H, g, lb, ub)
        dr = np.asarray(ref(h=H, g=g, lbx=lb, ubx=ub)["x"]).ravel()
        assert pg < 1e-9 and np.all(d >= lb) and np.all(d <= ub)
        assert np.max(np.abs(d - dr)) < 1e-9
        n_active.append(np.sum((d <= lb) | (d >= ub)))
    assert min(n_active) < 5 < max(n_active)  # the set covers few and many active bounds


def test_box_qp_stops_at_its_tolerance_and_says_so_for_non_finite_data():
    """The iterations stop once the projected-gradient norm is at most the tolerance (here at the
    start, where it is that of d = 0, or after the first iteration); without one they run to the
    exact solution. A non-finite number in the data gives pg = inf (the RTI's status 2)."""
    n = 20
    rng = np.random.default_rng(4)
    J = rng.standard_normal((60, n))
    H = J.T @ J + 1e-1 * np.eye(n)
    g = 100 * rng.standard_normal(n)
    lb, ub = -np.ones(n), np.ones(n)
    pg0 = float(np.max(np.abs(np.clip(-g, lb, ub))))
    d_exact, pg_exact = BoxQP(n, 20)(H, g, lb, ub)
    assert pg_exact < 1e-12 and np.sum((d_exact <= lb) | (d_exact >= ub)) > 5
    d, pg = BoxQP(n, 5, tolerance=pg0)(H, g, lb, ub)
    assert pg == pg0 and not np.any(d)  # d = 0 already meets it: no iteration
    d1, pg1 = BoxQP(n, 1)(H, g, lb, ub)
    assert 1e-12 < pg1 < pg0  # one iteration does not solve this one
    d, pg = BoxQP(n, 5, tolerance=pg1)(H, g, lb, ub)
    assert pg == pg1 and np.array_equal(d, d1)  # stopped after the first iteration
    d, pg = BoxQP(n, 5, tolerance=1e-9)(H, g, lb, ub)
    assert pg <= 1e-9 and np.max(np.abs(d - d_exact)) < 1e-8
    for bad in (np.inf, np.nan):
        Hb = H.copy()
        Hb[3, 7] = Hb[7, 3] = bad
        assert BoxQP(n, 3, tolerance=1e-6)(Hb, g, lb, ub)[1] == np.inf
        gb = g.copy()
        gb[5] = bad
        assert BoxQP(n, 3, tolerance=1e-6)(H, gb, lb, ub)[1] == np.inf


# -- RTI against IPOPT ----------------------------------------------------------------------
def test_repeated_gauss_newton_iterations_reach_the_ipopt_optimum(problem, rti):
    """Fixed points of the RTI iteration are stationary points of the NMPC cost: iterating the
    condensed QP from one state reaches IPOPT's solution of the full problem."""
    ip = NMPCIpopt(problem)
    m = rti.model
    x0 = np.array([0.004, 0.005, 0.006, 0.08, 0.05, -0.02])
    u = np.full(m.N, 4.0)
    vm = m.v_max
    for _ in range(12):
        H, g, _ = rti.functions.condense(ca.DM(x0), 2.0, 0.0, u, 3.0)
        d, _ = rti.functions.qp(np.asarray(H) * vm**2, np.asarray(g).ravel() * vm, -u / vm, (vm - u) / vm)
        u = np.clip(u + vm * d, 0.0, vm)
    z = np.zeros(rti.nz)
    z[:6], z[6] = x0, 2.0
    u_ip, _, stats, _, cost_ip = ip.solve(z, 3.0, np.full(m.N, 4.0))
    assert stats["success"]
    assert np.max(np.abs(u - u_ip)) < 2e-3
    assert float(m.objective(ca.DM(x0), 2.0, 0.0, u, 3.0)) == pytest.approx(cost_ip, rel=1e-7)
    # both bounds and the interior: the solution is neither bang-bang nor unconstrained
    assert u.min() == 0.0 and u.max() == vm and np.any((u > 0.1) & (u < vm - 0.1))


def test_rti_follows_ipopt_in_closed_loop(problem, rti):
    """1.2 s of El Centro 0.6 g (the strong part): RTI and IPOPT in the same loop."""
    motion = _short(problem, "el-centro", 0.6, 1.2)
    ip = NMPCIpopt(problem)
    r_ip = simulate(problem, motion, ip)
    r_rti = simulate(problem, motion, rti)
    assert set(ip.log["status"]) == {STATUS_OK}
    # measured: median |dV| 1e-8 V, 95th percentile 0.09 V, RMS 0.11 V (a few samples at the
    # switching instants differ by up to 1.4 V); peak and RMS acceleration equal within 0.1 %
    dv = np.abs(r_ip.voltage - r_rti.voltage)
    assert np.median(dv) < 1e-3 and np.percentile(dv, 95) < 0.2 and np.sqrt(np.mean(dv**2)) < 0.2
    for stat in (lambda a: np.abs(a).max(), lambda a: np.sqrt(np.mean(a**2))):
        assert stat(r_rti["acc_floor2"]) == pytest.approx(stat(r_ip["acc_floor2"]), rel=5e-3)


# -- closed loop ----------------------------------------------------------------------------
def test_rti_closed_loop_el_centro(problem, el_centro_06):
    run, rep = el_centro_06
    passive = run_case(problem, "el-centro", 0.6, "passive:4").row
    row = run.row
    # the compiled simulator and the controller's own replay agree exactly
    assert np.array_equal(rep["voltage"], run.result.voltage)
    assert np.mean(rep["status"] == STATUS_OK) > 0.99
    assert 0.0 <= run.result.voltage.min() and run.result.voltage.max() <= 8.0
    # semi-active, not bang-bang nor constant: both bounds and the interior are used
    v = run.result.voltage
    assert np.mean(v < 0.01) > 0.1 and np.mean(v > 7.99) > 0.05 and np.mean((v > 0.5) & (v < 7.5)) > 0.05
    # less top-floor acceleration than the paper's passive 4 V (measured: -14 % peak, -9 % RMS)
    assert row["peak_acc2_cm_s2"] < 0.9 * passive["peak_acc2_cm_s2"]
    assert row["rms_acc2_cm_s2"] < 0.95 * passive["rms_acc2_cm_s2"]
    # the base drift stays well inside the +-2 cm stroke (soft constraint never needed)
    assert row["peak_drift_cm"] < 0.5 * 100 * problem.damper.stroke_m


def test_rti_lowers_the_cost_it_minimises(problem, el_centro_06):
    """The NMPC stage cost along the closed-loop response, per sample: lower with the RTI than
    with any constant voltage and than with the clipped-optimal controller."""
    from studio.paper.nmpc import realised_cost_per_step

    run, _ = el_centro_06
    s = NMPCSettings()
    ours = realised_cost_per_step(run.result, s, problem)
    others = {spec: realised_cost_per_step(run_case(problem, "el-centro", 0.6, spec).result, s, problem)
              for spec in ("passive:0", "passive:2", "passive:4", "passive:8", "clipped_optimal")}
    assert ours < 0.95 * min(others.values()), (ours, others)


def test_cli_runs_and_rejects_bad_options(capsys):
    from studio.cli import main

    assert main(["simulate", "--record", "northridge", "--pga", "0.3", "--controller", "nmpc_rti", "--json"]) == 0
    assert '"controller": "nmpc_rti"' in capsys.readouterr().out
    assert main(["simulate", "--record", "northridge", "--pga", "0.3", "--controller", "nmpc_rti:nope=1"]) == 2
    assert "nope" in capsys.readouterr().err


def test_estimator_tracks_the_true_state(problem, el_centro_06):
    """Measured (noise-free loop): displacements 1.5 %, 0.9 %, 0.8 %; velocities 24 %, 15 %, 12 %
    relative RMS error. The velocities are limited by the ground acceleration, which the sensors
    hardly observe (absolute accelerations do not see it directly): its estimate is poor."""
    run, rep = el_centro_06
    z, X = rep["z_filt"], run.result.states
    k = int(SETTLE_S / run.result.dt)

    def rel(a, b):
        return np.sqrt(np.mean((a[k:] - b[k:]) ** 2)) / np.sqrt(np.mean(b[k:] ** 2))

    disp = [rel(z[i], X[i]) for i in range(3)]
    vel = [rel(z[i], X[i]) for i in range(3, 6)]
    assert max(disp) < 0.03, disp
    assert max(vel) < 0.35 and vel[2] < vel[0], vel
    # better than the sensors' own base velocity (filtered backward difference)
    assert vel[0] < 0.8 * rel(run.result.measurements[4], X[3])
    # the estimator reproduces itself from the recorded measurements and voltages
    z_again = rti_estimates(problem, run.result)
    assert np.max(np.abs(z_again - z)) < 1e-9 * np.max(np.abs(z))


def rti_estimates(problem, result):
    from studio.controllers.nmpc import Estimator

    return Estimator(PredictionModel(problem, NMPCSettings())).run(result.measurements, result.voltage)


# -- fallbacks ------------------------------------------------------------------------------
def test_rti_non_finite_measurement_gives_passive_voltage_then_recovers(problem, el_centro_06):
    run, _ = el_centro_06
    ctl = NMPCRTI(problem)
    meas = run.result.measurements[:, :400].copy()
    meas[2, 300] = np.nan
    for k in range(300):
        ctl.step(meas[:, k])
    assert ctl.status == STATUS_OK
    v = ctl.step(meas[:, 300])
    assert ctl.status == STATUS_PASSIVE and v == ctl.passive_voltage_v
    assert np.array_equal(ctl._x[ctl.nz:ctl.nz + ctl.model.N], np.full(ctl.model.N, 4.0))  # plan reset
    assert np.all(np.isfinite(ctl._x))  # the estimate restarts from rest instead of carrying the NaN
    later = []
    for k in range(301, 400):
        ctl.step(meas[:, k])
        later.append(ctl.status)
    assert later[-1] == STATUS_OK and all(s != STATUS_PASSIVE for s in later)


def test_rti_qp_at_its_iteration_cap_applies_its_last_iterate(problem, el_centro_06):
    """A QP stopped at its iteration cap above the tolerance: status 3, and its last iterate is
    applied and kept as the plan; it is feasible and its QP cost is no higher than the warm
    start's (d = 0)."""
    run, _ = el_centro_06
    ctl = NMPCRTI(problem, NMPCSettings(qp_iterations=1, qp_tolerance=1e-12))
    one = BoxQP(ctl.model.N, 1)  # the same single iteration (no tolerance to stop before it)
    nz, N, vm = ctl.nz, ctl.model.N, ctl.model.v_max
    capped = 0
    for k in range(600):
        meas = run.result.measurements[:, k]
        H, g, lb, ub, u_bar = (np.asarray(a) for a in ctl.qp_data_function(ctl._x, ctl.select(meas)))
        g, lb, ub, u_bar = g.ravel(), lb.ravel(), ub.ravel(), u_bar.ravel()
        v = ctl.step(meas)
        if ctl.status != STATUS_UNCONVERGED:
            continue
        capped += 1
        d, pg = one(H, g, lb, ub)
        assert pg > 1e-12 and np.all(d >= lb) and np.all(d <= ub)
        assert 0.5 * d @ H @ d + g @ d <= 0.0
        plan = np.clip(u_bar + vm * d, 0.0, vm)
        assert v == pytest.approx(plan[0], abs=1e-12)
        assert np.allclose(ctl._x[nz:nz + N], plan, rtol=0, atol=1e-12)
    assert capped > 10


def test_rti_default_qp_cap_leaves_the_closed_loop_as_solved_to_convergence(problem, el_centro_06):
    """The default cap (3 iterations) against 20 on El Centro 0.6 g: the cap is reached in under
    1 % of the samples, and peak and RMS top-floor acceleration and base drift agree within
    0.01 % (measured: 5e-6 relative)."""
    run, rep = el_centro_06
    assert NMPCSettings().qp_iterations == 3
    assert 0 < np.mean(rep["status"] == STATUS_UNCONVERGED) < 0.01
    many = run_case(problem, "el-centro", 0.6, NMPCRTI(problem, NMPCSettings(qp_iterations=20))).row
    for key in ("peak_acc2_cm_s2", "rms_acc2_cm_s2", "peak_drift_cm", "rms_drift_cm"):
        assert run.row[key] == pytest.approx(many[key], rel=1e-4), key


def test_ipopt_failure_and_budget_overrun_fall_back(problem):
    motion = _short(problem, "el-centro", 0.6, 0.3)
    # a CPU budget no solve can meet: never a valid plan, so the passive voltage throughout
    ctl = NMPCIpopt(problem, NMPCSettings(ipopt_budget_s=1e-7))
    r = simulate(problem, motion, ctl)
    assert set(ctl.log["status"]) == {STATUS_PASSIVE}
    assert np.all(r.voltage == ctl.passive_voltage_v)
    # one IPOPT iteration per sample: solves after a success fail, and the shifted plan is used
    ctl = NMPCIpopt(problem, NMPCSettings(ipopt_max_iter=1))
    ok = NMPCIpopt(problem)
    meas = simulate(problem, motion, ok).measurements
    ctl.reset()
    ctl._plan_valid, ctl._plan = True, np.linspace(2.0, 6.0, ctl.model.N)
    S = ctl.model.warm_start_matrix()
    plan = ctl._plan.copy()
    v = ctl.step(meas[:, 50])
    assert ctl.log["status"][-1] == STATUS_SHIFTED and ctl.log["return_status"][-1] == "Maximum_Iterations_Exceeded"
    assert v == pytest.approx(float((S @ plan)[0]))


def test_settings_are_frozen_and_validated():
    s = NMPCSettings()
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.horizon = 3
    with pytest.raises(StudioInputError, match="qp_iterations"):
        s.replace(qp_iterations=0)
    assert s.horizon >= 20
