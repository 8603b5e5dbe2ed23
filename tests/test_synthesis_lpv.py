"""Gridded rate-bounded LPV synthesis of the paper's plant: bounds, verification, behaviour."""

import control
import numpy as np
import pytest

from studio.errors import SolverError, StudioInputError
from studio.problem import default_problem as testbed


def default_problem():
    """The testbed with the studio's default [design.lpv] (the paper's weights, the accelerometer
    alone): the physics below is that of the paper's design problem; the testbed's own table is
    tuned (docs/tuning.md)."""
    import dataclasses

    from studio.settings import LPVSettings

    p = testbed()
    return dataclasses.replace(p, design=dataclasses.replace(p.design, lpv=LPVSettings()))
from studio.synthesis import design_lpv
from studio.synthesis import reconstruct as rc
from studio.synthesis.lpv import PlantFamily, mirror_signs
from studio.synthesis.figures import frozen_responses, peak_table
from studio.synthesis.verify import verify_design
from studio.synthesis.weights import DesignWeights, TransferWeight


@pytest.fixture(scope="module")
def design():
    return design_lpv(default_problem())


def test_gamma_opt_is_the_open_loop_peak_at_zero_velocity(design):
    """At rho = 0 the damper has no voltage authority (B2 = 0), so no controller beats the
    open-loop peak of W_s G_yw there, and the LMIs find nothing better anywhere else."""
    fam = PlantFamily(default_problem(), DesignWeights.paper(), design.eps)
    gp = fam.at(0.0)
    assert np.allclose(gp.B2[:6], 0.0)
    ol = control.norm(control.ss(gp.A, gp.B1, gp.C1, gp.D11), p="inf")
    assert design.gamma_opt == pytest.approx(ol, rel=5e-3)
    assert design.gamma_opt == pytest.approx(0.343, abs=2e-3)
    assert design.gamma == pytest.approx((1 + design.backoff) * design.gamma_opt, rel=1e-6)


def test_design_is_verified_on_a_ten_times_denser_grid(design):
    v = design.verification
    assert design.solver_stats["phase1"]["status"] == "optimal"
    assert design.solver_stats["phase2"]["status"] == "optimal"
    assert v.verified, v.messages
    assert v.points >= 10 * (design.grid.size - 1) + 1
    assert v.stable.all()
    assert v.worst_frozen_norm <= design.gamma
    assert v.brl_max_eig.max() <= v.lmi_tol
    assert np.all(v.modal_norms <= v.modal_bounds * (1 + 1e-3))
    assert design.n_states == 11


def test_mirrored_verification_equals_the_full_one():
    d = design_lpv(default_problem(), grid_points=11, verify=False)
    full = verify_design(d, use_symmetry=False)
    half = verify_design(d, use_symmetry=True)
    assert half.mirrored and not full.mirrored
    # equal up to the H-inf norm computation's own accuracy
    assert np.allclose(full.frozen_norms, half.frozen_norms, rtol=1e-3)
    assert np.allclose(full.modal_norms, half.modal_norms, rtol=1e-3)
    assert np.allclose(full.max_real_pole, half.max_real_pole, rtol=1e-6, atol=1e-9)


def test_one_controller_serves_both_rate_vertices(design):
    """The rebuilt transformed variables do not depend on rho': the full (non-eliminated) LMI
    holds at every design point for rho' = -nu and +nu with the same controller."""
    for r in design.grid:
        gps = design.scaled_at(r)
        Gw, Gz = design.bounds_at(r)
        t = design.transformed_at(r)
        for dfk in design._basis.derivatives(r):
            dY = sum(d * Yk for d, Yk in zip(dfk, design.Y))
            for rd in (-design.rate_bound, design.rate_bound):
                L = rc.transformed_lmi(gps, design.X, design.Y_at(r), rd * dY, t, Gw, Gz)
                assert np.linalg.eigvalsh(L).max() < 0, (r, rd)


def test_controller_acts_on_the_isolation_mode(design):
    """Frozen transmissibility |a2/ag| around the first mode: the LPV loop is well below both
    passive 0 V and passive 4 V wherever the damper moves; at rho = 0 it has nothing to act with."""
    res = frozen_responses(design, rhos=(0.0, 0.05, 0.15, 0.3))
    rows = {(r["rho"], r["band_hz"]): r for r in peak_table(res)}
    first = (1.5, 3.0)
    assert rows[(0.0, first)]["lpv"] == pytest.approx(rows[(0.0, first)]["passive_0v"], rel=0.02)
    for rho in (0.05, 0.15, 0.3):
        r = rows[(rho, first)]
        assert r["lpv"] < 0.75 * r["passive_4v"] < r["passive_0v"]
        assert r["lpv_voltage_peak"] > 1.0  # volts per m/s^2 of ground acceleration: it does act


def test_controller_is_mirror_symmetric(design):
    for r in (0.04, 0.2):
        Kp = control.ss(*design.controller_matrices(r))
        Km = control.ss(*design.controller_matrices(-r))
        w = np.array([3.0, 13.0, 35.0, 57.0])
        assert np.allclose(Kp(1j * w), -Km(1j * w), rtol=1e-6)


def test_controller_dimensions_and_range(design):
    for r in (-0.3, -0.01, 0.0, 0.17, 0.3):
        AK, BK, CK, DK = design.controller_matrices(r)
        assert AK.shape == (11, 11) and BK.shape == (11, 1) and CK.shape == (1, 11) and DK.shape == (1, 1)
    with pytest.raises(StudioInputError, match="outside the design range"):
        design.controller_matrices(0.31)
    with pytest.raises(StudioInputError):
        design.controller_matrices(float("nan"))


def test_paper_problem_is_mirror_symmetric_and_a_skewed_grid_is_not():
    fam = PlantFamily(default_problem(), DesignWeights.paper(), 0.01)
    t = mirror_signs(fam, np.linspace(-0.3, 0.3, 7))
    assert t is not None and list(t).count(-1.0) == 1
    assert mirror_signs(fam, np.linspace(-0.2, 0.3, 7)) is None


def test_backoff_zero_makes_phase_two_infeasible_with_a_clear_message():
    with pytest.raises(SolverError, match="infeasible.*back-off"):
        design_lpv(default_problem(), grid_points=5, backoff=0.0, verify=False)


def test_too_tight_variable_bounds_report_the_best_gamma():
    with pytest.raises(SolverError, match=r"infeasible.*best bound found.*gamma = 0\.3"):
        design_lpv(default_problem(), grid_points=5, variable_bound=1e-3, verify=False)


@pytest.mark.parametrize("kwargs,match", [
    ({"grid_points": 1}, "grid_points"),
    ({"rho_max": -0.3}, "rho_max"),
    ({"rate_bound": -1.0}, "rate_bound"),
    ({"eps": 0.0}, "eps"),
    ({"objective": "fastest"}, "objective"),
    ({"basis": "cubic"}, "basis"),
    ({"backoff": float("nan")}, "backoff"),
])
def test_bad_options_are_rejected(kwargs, match):
    with pytest.raises(StudioInputError, match=match):
        design_lpv(default_problem(), verify=False, **kwargs)


def test_unstable_weight_cannot_enter_a_design():
    with pytest.raises(StudioInputError, match="not stable"):
        DesignWeights(TransferWeight((1.0,), (1.0, 1.0, -10.0), "W_s"), DesignWeights.paper().wu)


def test_a_biproper_control_weight_is_required():
    w = DesignWeights(DesignWeights.paper().ws, TransferWeight((1.2e-4,), (1.0, 40.0), "W_u"))
    with pytest.raises(StudioInputError, match="D12 must have full column rank"):
        design_lpv(default_problem(), grid_points=5, weights=w, verify=False)
