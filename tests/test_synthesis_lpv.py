"""Gridded rate-bounded LPV synthesis of the paper's plant: the certificate, conditioning, the
sampled loop, behaviour (numbers from the real pipeline)."""

import dataclasses
from pathlib import Path

import control
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from studio.errors import SolverError, StudioInputError
from studio.problem import default_problem as _testbed
from studio.synthesis import LPVSettings, design_lpv


def default_problem():
    """The testbed with the studio's default [design.lpv] (the paper's weights, the accelerometer
    alone): the physics below is that of the studio's design problem; the testbed's own table is
    tuned (docs/tuning.md)."""
    import dataclasses

    p = _testbed()
    return dataclasses.replace(p, design=dataclasses.replace(p.design, lpv=LPVSettings()))
from studio.synthesis import reconstruct as rc
from studio.synthesis.lpv import PlantFamily, mirror_signs
from studio.synthesis.figures import frozen_responses, peak_table
from studio.synthesis.scaling import Scaling
from studio.synthesis.storage import load_design
from studio.synthesis.verify import ONE_SIDED, check_grid, verify_design
from studio.synthesis.weights import DesignWeights, TransferWeight

DATA = Path(__file__).resolve().parent / "data"


@pytest.fixture(scope="module")
def design(studio_default_problem):
    from studio.controllers.lpv import default_design

    return default_design(studio_default_problem)  # the session's cached design of the defaults


def test_gamma_opt_is_the_open_loop_peak_at_zero_velocity(design):
    """At rho = 0 the damper has no voltage authority (B2 = 0), so no controller beats the
    open-loop peak of W_s G_yw there, and the LMIs find nothing better anywhere else."""
    fam = PlantFamily(default_problem(), DesignWeights.paper(), design.eps)
    gp = fam.at(0.0)
    assert np.allclose(gp.B2[:6], 0.0)
    ol = control.norm(control.ss(gp.A, gp.B1, gp.C1, gp.D11), p="inf")
    assert design.gamma_opt == pytest.approx(ol, rel=5e-3)
    assert design.gamma_opt == pytest.approx(0.343, abs=2e-3)
    assert design.gamma_opt < design.gamma <= (1 + design.backoff) * design.gamma_opt * (1 + 1e-9)


def test_default_design_earns_its_certificate(design):
    """Verified means: the bounded-real inequality holds on the dense sub-grids for the requested
    rate, every frozen norm (paper's channel with its own W_u, continuous and sampled) is within
    gamma, the modal group within its bounds, P > 0 relative to its size."""
    v = design.verification
    assert v.verified, v.messages
    assert v.certified_rate_bound >= design.rate_bound == 5.0
    assert v.synthesis_rate_bound >= design.rate_bound
    assert v.brl_max_eig.max() < -v.lmi_tol
    assert v.stable.all() and v.sampled_stable.all()
    assert v.worst_frozen_norm <= design.gamma
    assert np.all(v.modal_norms <= v.modal_bounds * (1 + v.norm_tol))
    assert v.lyapunov_min_ratio.min() > 1e-13
    # the dense sub-grids: every interval split 10 times, and the kink refined to 1e-9
    assert v.points > 10 * (design.grid.size - 1)
    assert np.any(np.abs(v.rho) <= ONE_SIDED * 1.01) and np.sum(np.abs(v.rho) < np.abs(design.grid[design.grid != 0]).min()) >= 20


def test_default_controller_is_well_conditioned_and_slow_enough_to_sample(design):
    """No variable near the safety box, slack in the conditioning stage's bound, I - XY well
    away from singular, and the fastest controller pole below a fifth of Nyquist (314 rad/s)."""
    c = design.conditioning
    assert c["bound_margin"] > 100 and c["level_margin"] > 1.5
    assert c["min_eig_XY"] > 1.0 + 1e-3
    v = design.verification
    assert design.pole_limit_rad_s == pytest.approx(0.2 * np.pi * 500.0)
    assert v.controller_max_pole_rad_s <= design.pole_limit_rad_s
    for r in (-0.2, 0.0, 0.004, 0.15, 0.3):
        assert np.abs(design.controller_poles(r)).max() <= design.pole_limit_rad_s


def test_todays_default_design_is_caught():
    """The default design before this verification (uniform grid, no sampled loop, X and Y on the
    1e4 box; stored in tests/data): its Lyapunov matrix has condition 2.6e15 and its Y-side LMI
    fails between the grid points 0 and 0.03 above |rho'| = 3.2 m/s^2."""
    old = load_design(DATA / "lpv_design_v1_default.json", require_verified=False)
    assert old.verification is None
    v = old.verify()
    assert not v.verified
    assert v.lyapunov_min_ratio.min() < 1e-14
    assert any("not positive definite" in m for m in v.messages)
    assert any("certifies" in m for m in v.messages)
    assert v.certified_rate_bound < 5.0
    assert 2.5 < v.synthesis_rate_bound < 4.0
    bad = v.rho[v.synthesis_max_eig > -v.lmi_tol]
    assert bad.size and np.all(np.abs(bad) < 0.03)  # between the grid points 0 and +-0.03
    assert v.controller_max_pole_rad_s > 1e4 > old.pole_limit_rad_s


def test_verification_cannot_be_fooled_by_the_state_coordinates(design):
    """The same controller in other state coordinates (x_s = D x_s', X' = D X D,
    Y' = D^-1 Y D^-1, D a random diagonal of powers of two) gives the same certificate."""
    rng = np.random.default_rng(3)
    d = 2.0 ** rng.integers(-6, 7, design.n_states)
    D, Di = np.diag(d), np.diag(1 / d)
    sc = design.scaling
    other = dataclasses.replace(design, scaling=Scaling(sc.state * d, sc.w, sc.u, sc.z, sc.y), X=D @ design.X @ D,
                                Y=[Di @ Yk @ Di for Yk in design.Y], verification=None)
    other._family = design.family
    w = np.array([2.0, 13.0, 60.0])
    for r in (0.01, 0.2):
        a, b = control.ss(*design.controller_matrices(r)), control.ss(*other.controller_matrices(r))
        assert np.allclose(a(1j * w), b(1j * w), rtol=1e-6)
    v1, v2 = design.verification, verify_design(other, sampled=False)
    assert v2.verified
    assert v2.certified_rate_bound == pytest.approx(v1.certified_rate_bound, rel=1e-3)
    assert np.allclose(v2.brl_max_eig, v1.brl_max_eig, rtol=1e-4, atol=1e-9)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(0.001, 0.3), min_size=2, max_size=8, unique=True), st.integers(2, 12))
def test_check_grid_covers_every_interval_and_both_sides_of_zero(pos, density):
    grid = np.unique(np.concatenate([-np.array(pos), [0.0], pos]))
    assume(np.diff(grid).min() > 1e-6)  # grid points closer than that are one point
    rho = check_grid(grid, density)
    assert np.all(np.diff(rho) > 0)
    assert np.all(np.isin(np.round(grid, 15), rho))
    for a, b in zip(grid[:-1], grid[1:]):
        assert np.sum((rho > a) & (rho < b)) >= density - 1
    assert ONE_SIDED in rho and -ONE_SIDED in rho


def test_mirrored_verification_equals_the_full_one():
    d = design_lpv(default_problem(), grid_points=11, verify=False)
    full = verify_design(d, use_symmetry=False, sampled=False)
    half = verify_design(d, use_symmetry=True, sampled=False)
    assert half.mirrored and not full.mirrored
    # equal up to the H-inf norm computation's own accuracy
    assert np.allclose(full.frozen_norms, half.frozen_norms, rtol=1e-6)
    assert np.allclose(full.modal_norms, half.modal_norms, rtol=1e-6)
    assert np.allclose(full.max_real_pole, half.max_real_pole, rtol=1e-6, atol=1e-9)
    assert np.allclose(full.brl_max_eig, half.brl_max_eig, rtol=1e-4, atol=1e-9)
    assert full.certified_rate_bound == pytest.approx(half.certified_rate_bound, rel=1e-3)


def test_one_controller_serves_both_rate_vertices(design):
    """The rebuilt transformed variables do not depend on rho': the full (non-eliminated) LMI
    holds at every design point for rho' = -nu and +nu with the same controller."""
    for r in design.grid:
        gps = design.scaled_at(r)
        Gw, Gz = design.bounds_at(r)
        t = design.transformed_at(r)
        for dY in design.dY_sides(r):
            for rd in (-design.rate_bound, design.rate_bound):
                L = rc.transformed_lmi(gps, design.X, design.Y_at(r), rd * dY, t, Gw, Gz)
                assert np.linalg.eigvalsh(L).max() < 0, (r, rd)


def test_sampled_loop_is_what_was_designed(design):
    """With the filter and the hold in the design model, the sampled loop's norms (ZOH plant,
    the runtime's discrete filter, the Tustin controller) match the continuous ones."""
    v = design.verification
    assert v.sampled_worst_norm == pytest.approx(v.worst_frozen_norm, rel=0.01)
    assert np.allclose(v.sampled_norms, v.frozen_norms, rtol=0.02)


def test_controller_acts_on_the_isolation_mode(design):
    """Frozen transmissibility |a2/ag| around the first mode: the LPV loop is below both passive
    0 V and passive 4 V wherever the damper moves; at rho = 0 it has nothing to act with."""
    res = frozen_responses(design, rhos=(0.0, 0.05, 0.15, 0.3))
    rows = {(r["rho"], r["band_hz"]): r for r in peak_table(res)}
    first = (1.5, 3.0)
    assert rows[(0.0, first)]["lpv"] == pytest.approx(rows[(0.0, first)]["passive_0v"], rel=0.02)
    for rho in (0.05, 0.15, 0.3):
        r = rows[(rho, first)]
        assert r["lpv"] < 0.85 * r["passive_4v"] < r["passive_0v"]
        assert r["lpv_voltage_peak"] > 1.0  # volts per m/s^2 of ground acceleration: it does act


def test_controller_is_mirror_symmetric(design):
    for r in (0.04, 0.2):
        Kp = control.ss(*design.controller_matrices(r))
        Km = control.ss(*design.controller_matrices(-r))
        w = np.array([3.0, 13.0, 35.0, 57.0])
        assert np.allclose(Kp(1j * w), -Km(1j * w), rtol=1e-6)


def test_controller_dimensions_and_range(design):
    n = design.n_states
    assert n == 6 + 2 + 2  # plant, W_s, the filter (W_u and W_m are constants in the design model)
    for r in (-0.3, -0.01, 0.0, 0.17, 0.3):
        AK, BK, CK, DK = design.controller_matrices(r)
        assert AK.shape == (n, n) and BK.shape == (n, 1) and CK.shape == (1, n) and DK.shape == (1, 1)
    with pytest.raises(StudioInputError, match="outside the design range"):
        design.controller_matrices(0.31)
    with pytest.raises(StudioInputError):
        design.controller_matrices(float("nan"))


def test_paper_problem_is_mirror_symmetric_and_a_skewed_grid_is_not():
    fam = PlantFamily(default_problem(), DesignWeights.paper(), 0.01)
    t = mirror_signs(fam, np.linspace(-0.3, 0.3, 7))
    assert t is not None and list(t).count(-1.0) == 1
    assert mirror_signs(fam, np.linspace(-0.2, 0.3, 7)) is None


def test_named_designs():
    own = default_problem().design.lpv
    assert own.named("lpv") == own == LPVSettings()
    p = own.named("lpv_paper")
    assert p == LPVSettings.paper()
    assert (p.name, p.basis, p.objective, p.sampled_loop, p.grid_spacing) == ("lpv_paper", "affine", "gamma", False,
                                                                              "uniform")
    assert (p.grid_points, p.rho_max, p.rate_bound) == (own.grid_points, own.rho_max, own.rate_bound)
    with pytest.raises(StudioInputError, match="unknown LPV design"):
        own.named("lpv_fast")
    with pytest.raises(StudioInputError, match="unknown option 'grid_pionts'.*did you mean 'grid_points'"):
        own.replace(grid_pionts=5)


def test_backoff_zero_is_infeasible_by_construction_with_a_clear_message():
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
    ({"hold": "foh"}, "hold"),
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
