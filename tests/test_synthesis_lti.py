"""LTI H-infinity by LMIs: agreement with python-control's hinfsyn, reconstruction, bad input."""

import control
import numpy as np
import pytest

from studio.errors import SolverError, StudioInputError
from studio.models.plant import CoupledPlant
from studio.problem import default_problem
from studio.synthesis import lmi
from studio.synthesis import reconstruct as rc
from studio.synthesis import lti
from studio.synthesis.lti import LTI_BACKOFF, RECONSTRUCTION_SLACK, check_stabilisable_detectable, hinf_lmi
from studio.synthesis.scaling import make_scaling
from studio.synthesis.weights import (
    DesignWeights,
    GeneralizedPlant,
    TransferWeight,
    augment,
)


def _random_plant(index, d11=0.0):
    """The ``index``-th of a seeded sequence of 4-state plants (odd indices shifted unstable)."""
    rng = np.random.default_rng(1)
    n = 4
    for i in range(index + 1):
        A = rng.standard_normal((n, n))
        A -= (np.linalg.eigvals(A).real.max() + 0.5) * np.eye(n)
        if i % 2:
            A += np.eye(n)
        B1, B2 = rng.standard_normal((n, 2)), rng.standard_normal((n, 1))
        C1, C2 = rng.standard_normal((2, n)), rng.standard_normal((1, n))
        D11 = d11 * rng.standard_normal((2, 2))
    return GeneralizedPlant(A, B1, B2, C1, D11, np.array([[0.0], [1.0]]), C2, np.array([[0.0, 1.0]]), np.zeros((1, 1)))


def _hinfsyn_norm(gp):
    """Closed-loop H-inf norm achieved by control.hinfsyn's controller (its gamma estimate is
    not always the norm its controller attains, so the attained norm is what is compared)."""
    P = control.ss(gp.A, np.hstack([gp.B1, gp.B2]), np.vstack([gp.C1, gp.C2]),
                   np.block([[gp.D11, gp.D12], [gp.D21, gp.D22]]))
    K, CL, gam, _ = control.hinfsyn(P, gp.ny, gp.nu)
    assert np.all(CL.poles().real < 0)
    return control.norm(CL, p="inf")


def _hinfsyn(gp):
    """``(gamma, attained)`` of control.hinfsyn, or ``None`` where it fails."""
    P = control.ss(gp.A, np.hstack([gp.B1, gp.B2]), np.vstack([gp.C1, gp.C2]),
                   np.block([[gp.D11, gp.D12], [gp.D21, gp.D22]]))
    try:
        K, CL, gam, _ = control.hinfsyn(P, gp.ny, gp.nu)
    except (ValueError, ArithmeticError):  # slycot's errors when the Riccati route fails
        return None
    if np.any(CL.poles().real >= 0):
        return None
    return float(gam), float(control.norm(CL, p="inf"))


def _check_against_hinfsyn(gp, d):
    """Our design is consistent (attains its gamma to 1 %) and, where hinfsyn solves (its
    controller attains its own gamma to 1 %), matches hinfsyn's gamma to 1 %; where hinfsyn's
    answer is inconsistent, ours is at most what its controller attains."""
    assert d.closed_loop_norm() == pytest.approx(d.gamma, rel=1e-2)
    ref = _hinfsyn(gp)
    if ref is None:
        return "hinfsyn failed"
    gam, attained = ref
    if abs(attained - gam) <= 1e-2 * gam:
        assert d.gamma == pytest.approx(gam, rel=1e-2)
        assert d.gamma >= gam * (1 - 1e-2)
        return "matched"
    assert d.gamma <= attained * (1 + LTI_BACKOFF + 1e-3)  # up to the back-off of the conditioning stage
    return "hinfsyn inconsistent"


def _augw(g, w1, w2):
    """Mixed-sensitivity generalised plant (S weighted by ``w1``, KS by ``w2``) from python-control."""
    P = control.ss(control.augw(g, w1, w2))
    nu, ny = g.ninputs, g.noutputs
    nw, nz = P.ninputs - nu, P.noutputs - ny
    A, B, C, D = P.A, P.B, P.C, P.D
    return GeneralizedPlant(A, B[:, :nw], B[:, nw:], C[:nz], D[:nz, :nw], D[:nz, nw:], C[nz:], D[nz:, :nw], D[nz:, nw:])


def _textbook(name):
    s = control.tf("s")
    if name == "skogestad_2_11":
        # Skogestad & Postlethwaite Example 2.11, as in python-control's robust_siso example
        g = 200 / (10 * s + 1) / (0.05 * s + 1) ** 2
        return _augw(g, (s / 1.5 + 10) / (s + 10 * 1e-4), control.tf(1, 1))
    if name == "distillation":
        # a 2 x 2 distillation-type plant (LV configuration), integrator-like performance weight
        den = [[[75, 1], [75, 1]], [[75, 1], [75, 1]]]
        g = control.tf([[[87.8], [-86.4]], [[108.2], [-109.6]]], den)
        wp = (s / 2 + 0.05) / (s + 0.05 * 1e-4)
        return _augw(g, control.append(wp, wp), control.append(control.tf(1, 1), control.tf(1, 1)))
    if name == "unstable":
        return _augw(1 / ((s - 1) * (0.1 * s + 1)), (s / 2 + 1) / (s + 0.01), control.tf(0.1, 1))
    raise KeyError(name)


def _paper_plant_at(rho, noise, penalty):
    q = CoupledPlant.from_problem(default_problem()).quasi_lpv()
    return augment(q.A(rho), q.B1, q.B2(rho), q.C2, q.D21, q.D22, DesignWeights.paper().regularised(noise, penalty))


@pytest.mark.parametrize("index", range(10))
def test_gamma_matches_hinfsyn_on_random_plants_stable_and_unstable(index):
    """Odd indices are open-loop unstable (they ended in SolverError before the balancing of
    [A B; C 0] and the conditioning stage)."""
    gp = _random_plant(index)
    assert (np.linalg.eigvals(gp.A).real.max() > 0) == bool(index % 2)
    d = hinf_lmi(gp)
    _check_against_hinfsyn(gp, d)
    # the LMI minimum cannot be worse than any stabilising controller, up to the back-off
    assert d.gamma <= d.solver_stats["gamma_min"] * (1 + LTI_BACKOFF) * (1 + 2 * RECONSTRUCTION_SLACK)


@pytest.mark.filterwarnings("ignore::FutureWarning")
@pytest.mark.parametrize("name,hinfsyn_gamma", [("skogestad_2_11", 1.3659), ("distillation", 1.7553), ("unstable", 0.7521)])
def test_textbook_mixed_sensitivity_examples_match_hinfsyn(name, hinfsyn_gamma):
    """Integrator-like weights (poles at 1e-3 and 5e-6 rad/s), a MIMO plant and an unstable one:
    before, Clarabel ended in infeasible/numerical_error on the first two and the third returned
    gamma = 324 (its controller attained 1.116)."""
    gp = _textbook(name)
    d = hinf_lmi(gp)
    assert _check_against_hinfsyn(gp, d) == "matched"
    assert d.gamma == pytest.approx(hinfsyn_gamma, rel=1e-2)


def test_a_controller_that_does_not_attain_its_gamma_is_an_error(monkeypatch):
    """Rebuilding at a bound 5 % above the solved one gives a controller 5 % better than the
    reported gamma: the mismatch check turns that into an error, never a result."""
    monkeypatch.setattr(lti, "RECONSTRUCTION_SLACK", 0.05)
    with pytest.raises(SolverError, match="not the reported gamma"):
        hinf_lmi(_random_plant(0))


@pytest.mark.parametrize("reg", [0.1, 0.01])
def test_paper_plant_frozen_at_0p1_made_regular_matches_hinfsyn(reg):
    """rho = 0.1 m/s, with measurement noise ``reg`` on y (D21 full row rank) and a constant
    control penalty ``reg`` on u (moves the s = 0 zero of W_u off the axis)."""
    gp = _paper_plant_at(0.1, reg, reg)
    d = hinf_lmi(gp)
    _check_against_hinfsyn(gp, d)
    assert d.gamma == pytest.approx(_hinfsyn_norm(gp), rel=1e-2)


def test_paper_plant_nearly_singular_is_solved():
    """With regularisation 1e-3 hinfsyn's controller is far from optimal (its Riccati equations
    are nearly singular); the LMIs still find a bound well below the open-loop peak, and the
    rebuilt controller attains it."""
    gp = _paper_plant_at(0.1, 1e-3, 1e-3)
    ol = control.norm(control.ss(gp.A, gp.B1, gp.C1, gp.D11), p="inf")
    d = hinf_lmi(gp)
    assert d.gamma < 0.75 * ol
    assert d.closed_loop_norm() <= d.gamma * (1 + 1e-3)


def test_nonzero_feedthrough_controller_attains_its_bound():
    gp = _random_plant(0, d11=0.3)
    d = hinf_lmi(gp)
    assert np.abs(d.DK).max() > 1e-3
    # DK = -D12^+ D11 D21^+ is the least-squares feedthrough, not the optimal one: the rebuilt
    # controller attains the LMI bound to within 1 %
    assert d.closed_loop_norm() <= d.gamma * 1.01
    assert d.closed_loop_norm() >= 0.99 * d.gamma


def _random_transformed(seed, n=5, nw=2, nz=2):
    rng = np.random.default_rng(seed)
    gp = GeneralizedPlant(rng.standard_normal((n, n)), rng.standard_normal((n, nw)), rng.standard_normal((n, 1)),
                          rng.standard_normal((nz, n)), rng.standard_normal((nz, nw)), rng.standard_normal((nz, 1)),
                          rng.standard_normal((1, n)), rng.standard_normal((1, nw)), np.zeros((1, 1)))
    R = rng.standard_normal((n, n))
    X = R @ R.T + 3 * np.eye(n)
    R = rng.standard_normal((n, n))
    Y = R @ R.T + 3 * np.eye(n)
    S = rng.standard_normal((n, n))
    Ydot = S + S.T
    t = rc.Transformed(rng.standard_normal((n, n)), rng.standard_normal((n, 1)), rng.standard_normal((1, n)),
                       rng.standard_normal((1, 1)))
    return gp, X, Y, Ydot, t


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_reconstruction_formulas_with_nonzero_dk_and_varying_y(seed):
    """diag(Pi1, I, I)^T BRL(P, P') diag(Pi1, I, I) equals the transformed LMI, with the
    controller rebuilt by N = I, M^T = I - X Y: the rate terms cancel for any Y' (no rho')."""
    gp, X, Y, Ydot, t = _random_transformed(seed)
    assert abs(t.Dk.item()) > 0
    n = X.shape[0]
    AK, BK, CK, DK = rc.controller_from_transformed(gp, X, Y, t)
    Acl, Bcl, Ccl, Dcl = gp.closed_loop(AK, BK, CK, DK)
    P, dP = rc.closed_loop_lyapunov(X, Y, Ydot)
    Gw, Gz = 1.7 * np.eye(gp.nw), 0.9 * np.eye(gp.nz)
    brl = np.block([[dP + Acl.T @ P + P @ Acl, P @ Bcl, Ccl.T], [Bcl.T @ P, -Gw, Dcl.T], [Ccl, Dcl, -Gz]])
    Mt = np.eye(n) - X @ Y
    Pi1 = np.block([[Y, np.eye(n)], [Mt, np.zeros((n, n))]])
    T = np.zeros((2 * n + gp.nw + gp.nz, 2 * n + gp.nw + gp.nz))
    T[:2 * n, :2 * n] = Pi1
    T[2 * n:, 2 * n:] = np.eye(gp.nw + gp.nz)
    lhs = T.T @ brl @ T
    rhs = rc.transformed_lmi(gp, X, Y, Ydot, t, Gw, Gz)
    assert np.allclose(lhs, rhs, rtol=1e-8, atol=1e-8 * np.abs(rhs).max())
    # and P is the Lyapunov matrix whose blocks are X and, of its inverse, Y
    assert np.allclose(P[:n, :n], X)
    assert np.allclose(np.linalg.inv(P)[:n, :n], Y, atol=1e-8 * np.abs(Y).max())


def test_clarabel_and_scs_agree():
    gp = _random_plant(0)
    gps = make_scaling([gp]).apply(gp)
    out = {}
    for solver in ("CLARABEL", "SCS"):
        prob, h = lmi.build([gps], [0.0], lmi.basis("constant"), 0.0, margin=1e-9, coupling_margin=1e-9)
        res = prob.solve({h.gains[0][0]: 1.0}, solver=solver, check=False, fallback=False, tol=1e-7)
        assert res.status in ("optimal", "optimal_inaccurate")
        out[solver] = h.gains[0][0].value(res.x)
    assert out["SCS"] == pytest.approx(out["CLARABEL"], rel=2e-3)


def test_unstable_weight_is_rejected():
    with pytest.raises(StudioInputError, match="not stable"):
        TransferWeight((1.0,), (1.0, -1.0, 10.0), "W_s")
    with pytest.raises(StudioInputError, match="not stable"):
        TransferWeight((1.0,), (1.0, 0.0), "W_s")  # an integrator is marginal
    with pytest.raises(StudioInputError, match="improper"):
        TransferWeight((1.0, 0.0, 0.0), (1.0, 1.0), "W_u")


def test_undetectable_and_unstabilisable_plants_are_rejected():
    A = np.diag([1.0, -2.0])
    base = dict(B1=np.ones((2, 1)), C1=np.ones((1, 2)), D11=np.zeros((1, 1)), D12=np.ones((1, 1)),
                D21=np.zeros((1, 1)), D22=np.zeros((1, 1)))
    with pytest.raises(StudioInputError, match="not detectable"):
        check_stabilisable_detectable(GeneralizedPlant(A, B2=np.ones((2, 1)), C2=np.array([[0.0, 1.0]]), **base))
    with pytest.raises(StudioInputError, match="not stabilisable"):
        hinf_lmi(GeneralizedPlant(A, B2=np.array([[0.0], [1.0]]), C2=np.ones((1, 2)), **base))


def test_feedthrough_from_u_to_y_is_rejected():
    q = CoupledPlant.from_problem(default_problem()).quasi_lpv()
    with pytest.raises(StudioInputError, match="D22"):
        augment(q.A(0.1), q.B1, q.B2(0.1), q.C2, q.D21, np.ones((1, 1)), DesignWeights.paper())
