"""The runtime LPV controller's mechanics on synthetic scheduled controllers: Tustin
discretisation, interpolation between grid points, saturation, the zero-velocity rule and the
anti-windup (the synthesised design is exercised in tests/test_lpv_closed_loop.py)."""

from dataclasses import dataclass

import numpy as np
import pytest
from scipy import signal

from studio.controllers.lpv import (LPVController, antiwindup_gain, interpolated, interpolation_error,
                                    runtime_from_design, tustin)


@dataclass
class Verified:
    verified: bool = True


class SyntheticDesign:
    """A stable SISO controller whose matrices depend on rho: ``A(rho) = A0 + rho A1 + rho^2 A2``."""

    def __init__(self, n=3, seed=0, quadratic=0.0):
        rng = np.random.default_rng(seed)
        self.A0 = -np.diag(rng.uniform(5, 50, n)) + 0.5 * rng.normal(size=(n, n))
        self.A1 = rng.normal(size=(n, n))
        self.A2 = quadratic * rng.normal(size=(n, n))
        self.B = rng.normal(size=(n, 1))
        self.C = rng.normal(size=(1, n))
        self.D = np.array([[0.3]])
        self.grid = np.linspace(-0.3, 0.3, 7)
        self.verification = Verified()

    def controller_matrices(self, rho):
        return self.A0 + rho * self.A1 + rho ** 2 * self.A2, self.B, self.C, self.D


def test_tustin_matches_scipy_bilinear():
    d = SyntheticDesign()
    A, B, C, D = d.controller_matrices(0.1)
    ours = tustin(A, B, C, D, 0.002)
    ref = signal.cont2discrete((A, B, C, D), 0.002, method="bilinear")[:4]
    # same transfer function (realisations may differ by a state transformation)
    for w in (0.1, 1.0, 2.0):
        z = np.exp(1j * w)
        h = lambda M: (M[2] @ np.linalg.solve(z * np.eye(3) - M[0], M[1]) + M[3]).item()  # noqa: E731
        assert h(ours) == pytest.approx(h(ref), rel=1e-10)


def test_interpolation_exact_for_affine_and_bounded_for_quadratic():
    lin = SyntheticDesign(quadratic=0.0)
    rt = runtime_from_design(lin, 0.002, 8.0)
    # Tustin of an affine A(rho) is not affine, but very nearly so at 500 Hz
    assert interpolation_error(lin, rt)["max_relative_error"] < 1e-4
    quad = SyntheticDesign(quadratic=20.0)
    coarse = interpolation_error(quad, runtime_from_design(quad, 0.002, 8.0, grid_points=4))
    fine = interpolation_error(quad, runtime_from_design(quad, 0.002, 8.0, grid_points=7))
    # linear interpolation: the error falls with the square of the spacing
    assert fine["max_relative_error"] < 0.35 * coarse["max_relative_error"]
    # at grid points the tables are exact
    Ad = np.asarray(interpolated(rt, float(rt.rho_grid[2]))[0])
    np.testing.assert_allclose(Ad, rt.Ad[2], rtol=0, atol=1e-14)


def test_antiwindup_gain_stabilises_the_observer():
    d = SyntheticDesign()
    Ad, Bd, Cd, Dd = tustin(*d.controller_matrices(0.0), 0.002)
    L = antiwindup_gain(Ad, Cd)
    assert np.max(np.abs(np.linalg.eigvals(Ad - L @ Cd))) < 1.0


def _meas(acc2, rho):
    return np.array([0.0, 0.0, 0.0, acc2, rho])


def test_output_saturated_and_zero_at_rest():
    ctrl = LPVController(runtime_from_design(SyntheticDesign(), 0.002, 8.0))
    ctrl.reset()
    vs = [ctrl.step(_meas(100 * np.sin(0.05 * k), 0.1)) for k in range(400)]
    assert min(vs) >= 0.0 and max(vs) <= 8.0
    assert min(vs) == 0.0 and max(vs) == 8.0  # both bounds reached with this large input
    ctrl.reset()
    # below the zero-velocity threshold the command is zero whatever the acceleration
    assert all(ctrl.step(_meas(50.0, 1e-4)) == 0.0 for _ in range(10))


class SlowIntegrator(SyntheticDesign):
    """A near-integrating controller, the kind that winds up: ``u = int y``, pole at -0.05 1/s."""

    def controller_matrices(self, rho):
        return np.array([[-0.05]]), np.array([[1.0]]), np.array([[1.0]]), np.array([[0.0]])


def test_antiwindup_recovers_from_saturation():
    """Two seconds of demand for negative voltage (saturated at 0 V), then a positive demand:
    without anti-windup the wound-up state holds the command at 0 V for a long time; with it the
    command responds at once."""
    delays = {}
    for aw in (True, False):
        ctrl = LPVController(runtime_from_design(SlowIntegrator(), 0.002, 8.0, antiwindup=aw))
        ctrl.reset()
        for _ in range(1000):  # y = -acc2 = -5: the integrator asks for negative voltage
            ctrl.step(_meas(5.0, 0.05))
        k = 0
        while ctrl.step(_meas(-5.0, 0.05)) == 0.0 and k < 5000:
            k += 1
        delays[aw] = k
    assert delays[True] <= 5
    assert delays[False] > 500
