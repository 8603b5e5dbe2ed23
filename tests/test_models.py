"""Physics of the symbolic models: frequencies, Rayleigh damping, dampers, quasi-LPV."""

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from studio.errors import StudioInputError
from studio.models import (Bingham, BoucWen, CoupledPlant, ModifiedBingham, ShearBuilding, make_damper,
                           rayleigh_coefficients, rayleigh_damping)
from studio.problem import default_problem

#: the paper's device, as its problem file gives it (the damper models have no defaults)
PAPER = default_problem()
DEVICE = dict(PAPER.damper.params)


@pytest.fixture(scope="module")
def building(problem):
    return ShearBuilding.from_spec(problem.structure)


def test_natural_frequencies_match_paper(building):
    f = building.modal().undamped_frequencies_hz
    np.testing.assert_allclose(f, [2.08, 5.48, 9.01], rtol=0.005)


def test_damping_ratios_about_one_percent(building):
    z = building.modal().damping_ratios
    assert np.all((z > 0.009) & (z < 0.014))


def test_rayleigh_reproduces_printed_damping_matrix(building):
    a0, a1 = rayleigh_coefficients(building.M, building.K, 0.01, (0, 1))
    assert round(a0, 4) == 0.1893
    assert round(a1, 4) == 0.0004
    # the paper's C is a0 M + a1 K with the printed a0, a1, to the printed digits
    C = 0.1893 * building.M + 0.0004 * building.K
    np.testing.assert_array_equal(np.round(C, 3), building.C)
    assert rayleigh_damping(building.M, building.K)[0, 0] == pytest.approx(a0 * 1.958 + a1 * 2275.6)


def test_state_space_disturbance_is_minus_lambda(building):
    A, B_F, B_w = building.state_space()
    np.testing.assert_array_equal(B_w.ravel(), [0, 0, 0, -1, -1, -1])
    np.testing.assert_allclose(B_F.ravel()[3], -1 / 1.958)


FORCES = {m: (make_damper(m, PAPER.damper_params(m)).force_function(),
              make_damper(m, PAPER.damper_params(m)).force_function(smooth=True))
          for m in ("modified-bingham", "bingham")}


@settings(max_examples=300, deadline=None)
@given(xd=st.floats(-0.5, 0.5), v=st.floats(0.0, 8.0), model=st.sampled_from(sorted(FORCES)))
def test_bingham_dampers_are_dissipative(xd, v, model):
    exact, smooth = FORCES[model]
    F = float(exact(xd, 0.0, v, ca.DM()))
    Fs = float(smooth(xd, 0.0, v, ca.DM()))
    assert F * xd >= 0.0
    assert Fs * xd >= 0.0


def test_modified_bingham_equation_1():
    d = ModifiedBingham(DEVICE)
    xd, v = 0.2, 3.0
    expected = (0.35 + 0.05 * v) * 1 + (26.7 + 3.1 * v) * xd * np.exp(-(xd / 0.5) ** 2)
    assert d.force(xd, v) == pytest.approx(expected, rel=1e-12)
    # the smoothed form differs only close to zero velocity
    fs = float(d.force_function(smooth=True)(xd, 0, v, ca.DM()))
    assert fs == pytest.approx(expected, rel=1e-9)
    assert float(d.force_function(smooth=True)(0.0, 0, v, ca.DM())) == 0.0


def test_bingham_is_linear_in_velocity_above_zero():
    d = Bingham(PAPER.damper_params("bingham"))
    f1, f2 = d.force(0.1, 2.0), d.force(0.2, 2.0)
    assert f2 - f1 == pytest.approx((26.7 + 3.1 * 2) * 0.1, rel=1e-12)


def _bouc_wen_cycle(d, v, amp=0.01, f=2.5, dt=2e-5, periods=3):
    """Force and velocity over the last period of a displacement-driven sinusoid (RK4, compiled
    into one CasADi roll-out)."""
    w = 2 * np.pi * f
    t, s = ca.SX.sym("t"), ca.SX.sym("s", d.n_states)

    def rate(tt, ss):
        return d.state_rate_expr(amp * w * ca.cos(w * tt), amp * ca.sin(w * tt), v, ss)

    k1 = rate(t, s)
    k2 = rate(t + dt / 2, s + dt / 2 * k1)
    k3 = rate(t + dt / 2, s + dt / 2 * k2)
    k4 = rate(t + dt, s + dt * k3)
    s1 = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    xd1, x1 = amp * w * ca.cos(w * (t + dt)), amp * ca.sin(w * (t + dt))
    step = ca.Function("cycle", [s, t], [s1, ca.vertcat(d.force_expr(xd1, x1, v, s1), xd1)])
    n = int(periods / f / dt)
    s0 = d.initial_state()
    s0[2] = d.params["voltage_scale"] * v
    _, out = step.mapaccum(n)(s0, np.arange(n) * dt)
    out = np.asarray(out)[:, -int(1 / f / dt):]
    return out[0], out[1]


def test_bouc_wen_scaled_to_paper_device():
    d = BoucWen(PAPER.truth_damper.params)
    F8, xd = _bouc_wen_cycle(d, 8.0)
    F0, _ = _bouc_wen_cycle(d, 0.0)
    assert np.abs(F8).max() == pytest.approx(10.0, rel=0.05)  # about the paper's 10 N at 8 V
    assert np.abs(F0).max() < 0.5 * np.abs(F8).max()           # the field raises the force
    # a hysteretic damper dissipates energy over a cycle
    assert np.trapezoid(F8 * xd, dx=2e-5) > 0


def test_unknown_damper_and_bad_parameter():
    with pytest.raises(StudioInputError, match="unknown damper model"):
        make_damper("magic")
    with pytest.raises(StudioInputError, match="c_0"):
        make_damper("modified-bingham", {**DEVICE, "c_0": -1.0})
    with pytest.raises(StudioInputError, match="unknown parameter"):
        make_damper("bingham", {**PAPER.damper_params("bingham"), "v_0": 0.5})
    with pytest.raises(StudioInputError, match="missing parameter.*f_b"):
        make_damper("modified-bingham", {"f_a": 0.35})


def test_bouc_wen_defaults_are_spencers_published_device():
    # unscaled, Spencer et al. (1997)'s damper gives about 1.5 kN at 2.25 V
    F, _ = _bouc_wen_cycle(BoucWen(), 2.25, amp=0.01, f=2.5)
    assert 1000 < np.abs(F).max() < 3000


def test_plant_outputs_absolute_acceleration(problem):
    plant = CoupledPlant.from_problem(problem, damper=False)
    x = np.array([0.01, 0.02, 0.03, 0, 0, 0])
    y = np.asarray(plant.outputs(x, 0.0, 1.0)).ravel()
    A, _, B_w = plant.structure.state_space()
    qdd = (A @ x + B_w.ravel() * 1.0)[3:]
    np.testing.assert_allclose(y[:3], qdd + 1.0)
    np.testing.assert_allclose(y[3:6], [0.01, 0.01, 0.01])


def test_quasi_lpv_matches_plant_away_from_zero(problem):
    """A(rho) xi + B2(rho) v equals the plant's smooth ODE when rho is the base velocity."""
    plant = CoupledPlant.from_problem(problem, smooth=True, delta=1e-6)
    lpv = plant.quasi_lpv(eps=1e-9)
    rng = np.random.default_rng(1)
    for _ in range(5):
        xi = rng.normal(size=6) * 0.01
        xi[3] = rng.uniform(0.05, 0.3) * rng.choice([-1, 1])
        v = rng.uniform(0, 8)
        lhs = lpv.A(xi[3]) @ xi + lpv.B2(xi[3]).ravel() * v
        rhs = np.asarray(plant.ode(xi, v, 0.0)).ravel()
        np.testing.assert_allclose(lhs, rhs, rtol=1e-6, atol=1e-9)
    y = lpv.C2 @ xi  # y = -(absolute 2nd-floor acceleration), which no damper term reaches
    np.testing.assert_allclose(y, -np.asarray(plant.outputs(xi, v, 0.0)).ravel()[2], rtol=1e-9)
    assert lpv.D21.item() == 0.0
