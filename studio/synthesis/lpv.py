"""Gridded, rate-bounded LPV output-feedback synthesis for the quasi-LPV structure + damper.

Procedure (``docs/synthesis.md`` explains each step and its reasons; the options are
:class:`studio.synthesis.settings.LPVSettings`):

1. Quasi-LPV model ``A(rho), B2(rho)`` from the CasADi plant
   (:meth:`studio.models.plant.CoupledPlant.quasi_lpv`), ``rho`` = damper (base) velocity, on a
   grid graded towards ``rho = 0`` (:func:`studio.synthesis.settings.design_grid`).
2. One Osborne state balancing for the whole grid, ``u`` in units of ``v_max``, ``w``, ``y`` and
   ``z`` in ``g`` (:mod:`studio.synthesis.scaling`).
3. Mirror symmetry: the paper's plant satisfies ``A(-rho) = A(rho)``, ``B2(-rho) = -B2(rho)``;
   flipping the sign of ``u`` and of the states driven by ``u`` maps the problem at ``-rho`` onto
   the one at ``rho``. The LMIs are convex, so a mirror-symmetric solution exists whenever any
   does, and only the grid points with ``rho >= 0`` are needed. Detected numerically, never
   assumed.
4. Stage 1: the paper's problem taken literally (its weights on the plant alone), minimum
   ``gamma`` = ``gamma_opt``.
5. Stage 2, on the design model (for the default: the sampled loop's sensor filter and hold,
   measurement noise, the paper's ``W_u`` replaced by its peak gain, a modal channel ``W_m y``
   with its own voltage penalty), at ``gamma <= (1 + backoff) gamma_opt``: objective
   ``"modal"`` minimises the mean of per-point modal bounds plus ``level_weight`` times the
   bound ``level`` on ``X`` and ``Y``; objective ``"gamma"`` minimises ``level``.
6. Stage 3, the back-off and conditioning stage (as LPVTools does after its minimum): the
   stage-2 bounds may rise by ``conditioning_backoff``, ``X, Y <= conditioning_level`` times
   their stage-2 size, and the solver returns the analytic centre of that set (zero objective):
   every LMI, ``[X I; I Y] > 0`` (so ``I - X Y``) and the bounds on ``X``, ``Y`` get slack at
   once, which keeps the rebuilt controller's gains and poles moderate.
7. Explicit controller reconstruction at any ``rho`` (:mod:`studio.synthesis.reconstruct`), with
   ``N = I``, ``M^T = I - X Y(rho)`` (no ``rho'`` needed) and reconstruction gains chosen per
   grid point (interpolated in ``log``).
8. Verification (:mod:`studio.synthesis.verify`): synthesis LMIs and the closed-loop
   parameter-dependent bounded-real inequality on dense sub-grids, the certified rate bound,
   frozen and sampled-loop norms.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from studio.errors import SolverError, StudioInputError, VerificationError
from studio.synthesis import lmi
from studio.synthesis import reconstruct as rc
from studio.settings import LPV_OBJECTIVES, LPVSettings
from studio.synthesis.scaling import Scaling, make_scaling
from studio.synthesis.weights import (
    DesignWeights,
    GeneralizedPlant,
    SampledLoop,
    TransferWeight,
    augment,
    modal_band_weight,
)

OBJECTIVES = LPV_OBJECTIVES
#: Gravity (m/s^2), the unit of ``w``, ``y`` and ``z`` inside the solver.
G_UNIT = 9.81
#: Default relative back-off of the bound for the second objective.
DEFAULT_BACKOFF = LPVSettings.backoff
#: Default relative relaxation of the bounds at which the controller is rebuilt.
DEFAULT_RELAX = LPVSettings.reconstruction_relax
#: Reconstruction gains: each grid point takes the largest of this many neighbours on each side
#: (the interpolated gain then covers what either end of an interval needs, and it varies slowly
#: enough for the runtime's table).
TAU_DILATION = 2
#: Names of generalised-plant states driven by the control input (they flip with ``u``).
_U_STATES = ("wu", "wr", "hold")


def design_grid(settings: LPVSettings, eps: float) -> np.ndarray:
    """The design grid of ``settings`` (m/s), symmetric, increasing; contains 0 for odd sizes.

    ``"graded"``: uniform in ``u = log(1 + |rho|/eps)`` on each side (for the paper's 21 points
    the positive half is 0, 4.1, 9.9, 18, 29.5, 45.7, 68.5, 101, 146, 210, 300 mm/s)."""
    n, r = int(settings.grid_points), float(settings.rho_max)
    if settings.grid_spacing == "uniform":
        return np.linspace(-r, r, n)
    half = n // 2
    u = np.linspace(0.0, np.log1p(r / eps), half + 1)
    pos = eps * np.expm1(u)
    pos[-1] = r
    if n % 2:
        return np.concatenate([-pos[:0:-1], pos])
    return np.concatenate([-pos[:0:-1], pos[1:]])  # an even count has no point at 0


class PlantFamily:
    """The generalised plant as a function of ``rho`` (physical units) for given weights.

    ``measurement = (drift_gain, velocity_gain)``: the measured output is
    ``y = -(a2 + drift_gain x_b + velocity_gain v_b)`` (``x_b``, ``v_b`` the damper's displacement
    and velocity, states of the plant), the weights still see ``a2``; ``(0, 0)``: the
    accelerometer alone."""

    def __init__(self, problem, weights: DesignWeights, eps: float, loop: SampledLoop | None = None,
                 measurement: tuple[float, float] = (0.0, 0.0)):
        from studio.models.plant import CoupledPlant

        if not (np.isfinite(eps) and eps > 0):
            raise StudioInputError(f"eps must be a positive number (m/s), got {eps!r}")
        try:
            plant = CoupledPlant.from_problem(problem)
            self.qlpv = plant.quasi_lpv(eps)
        except ValueError as exc:
            raise StudioInputError(f"problem {getattr(problem, 'name', '?')}: {exc}") from None
        self.weights = weights
        self.loop = loop
        self.eps = float(eps)
        self.measurement = (float(measurement[0]), float(measurement[1]))
        if not all(np.isfinite(self.measurement)):
            raise StudioInputError(f"measurement gains must be finite numbers, got {measurement!r}")
        self.C2_measured = self.qlpv.C2 - blend_row(plant.structure.damper_selector, self.measurement)
        self._cache: dict[float, GeneralizedPlant] = {}

    def at(self, rho: float) -> GeneralizedPlant:
        """Generalised plant at ``rho`` (cached; do not modify the returned arrays)."""
        key = float(rho)
        gp = self._cache.get(key)
        if gp is None:
            q = self.qlpv
            blended = self.measurement != (0.0, 0.0)
            gp = augment(q.A(key), q.B1, q.B2(key), self.C2_measured, q.D21, q.D22, self.weights, self.loop,
                         C_perf=q.C2 if blended else None)
            if len(self._cache) < 4096:
                self._cache[key] = gp
        return gp


def blend_row(damper_selector: np.ndarray, measurement: tuple[float, float]) -> np.ndarray:
    """``(1, 2n)``: ``drift_gain x_b + velocity_gain v_b`` on the plant state ``[q, q']``, with
    ``x_b = E q`` the (one) damper's displacement and ``v_b`` its velocity (``E`` the
    ``damper_selector`` row)."""
    E = np.asarray(damper_selector, dtype=float).reshape(1, -1)
    kd, kv = measurement
    return np.hstack([kd * E, kv * E])


def mirror_signs(family: PlantFamily, rhos: np.ndarray, tol: float = 1e-10):
    """State signs ``T`` (+-1) of the mirror symmetry, or ``None`` if the problem lacks it.

    Candidate: ``u -> -u``, the states driven by ``u`` (control weights, hold) and the outputs
    that are multiples of ``u`` change sign. Accepted only if every generalised-plant matrix at
    ``-rho`` maps exactly (to ``tol`` relative) onto the one at ``rho`` for every grid point.
    """
    if not np.allclose(np.sort(rhos), np.sort(-rhos), atol=1e-12 * max(1.0, np.abs(rhos).max())):
        return None
    gp = family.at(float(rhos[0]))
    t = np.array([-1.0 if name.startswith(_U_STATES) else 1.0 for name in gp.state_names])
    sz = np.ones(gp.nz)
    for group in gp.z_groups:
        sz[group[1:]] = -1.0  # -W_u u, the constant penalties and the roll-off weight: all in u
    T, Sz = np.diag(t), np.diag(sz)
    for r in rhos[rhos >= 0]:
        p, m = family.at(float(r)), family.at(float(-r))
        pairs = [(T @ m.A @ T, p.A), (T @ m.B1, p.B1), (-T @ m.B2, p.B2), (Sz @ m.C1 @ T, p.C1),
                 (Sz @ m.D11, p.D11), (-Sz @ m.D12, p.D12), (m.C2 @ T, p.C2), (m.D21, p.D21)]
        for a, b in pairs:
            if not np.allclose(a, b, rtol=tol, atol=tol * max(1.0, np.abs(b).max())):
                return None
    return t


def _masks(t: np.ndarray, bas: lmi.Basis):
    even = np.outer(t, t) > 0
    masks = {"X": even, "Y": []}
    probe = np.array([0.37, 0.81]) * 1.0
    for k in range(bas.size):
        fp = np.array([bas.f(r)[k] for r in probe])
        fm = np.array([bas.f(-r)[k] for r in probe])
        if np.allclose(fp, fm):
            masks["Y"].append(even)
        elif np.allclose(fp, -fm):
            masks["Y"].append(~even)
        else:
            return None
    return masks


def design_weights(settings: LPVSettings, base: DesignWeights | None = None) -> DesignWeights:
    """The weights of the design model (stages 2 and 3) for ``settings``."""
    w = base if base is not None else DesignWeights.paper()
    if settings.static_control_weight and w.wu.order > 0:
        w = dataclasses.replace(w, wu=TransferWeight((peak_gain(w.wu),), (1.0,), f"|{w.wu.name}|_inf"))
    if settings.objective == "modal":
        wm = (modal_band_weight(*settings.modal_band_hz) if len(settings.modal_band_hz) == 2
              else TransferWeight((1.0,), (1.0,), "W_m"))
        w = w.with_modal_channel(wm).with_modal_penalty(settings.modal_penalty)
    return w.regularised(settings.sensor_noise, w.control_penalty)


def settings_weights(settings: LPVSettings) -> DesignWeights:
    """``W_s = ws_gain (w^2/10) / (s^2 + 2 zeta w s + w^2)``, ``W_u = wu_gain s / (s + 2 pi f_u)``
    of ``settings`` (:class:`~studio.settings.LPVSettings`). Coefficients are rounded to 12
    significant digits, so that the default settings give the paper's weights exactly
    (``1/(s^2 + s + 10)``, ``1.2e-4 s/(s + 40)``, :meth:`DesignWeights.paper`)."""
    r = lambda x: float(f"{x:.12g}")  # noqa: E731
    w = 2.0 * np.pi * settings.ws_freq_hz
    ws = TransferWeight((r(settings.ws_gain * w * w / 10.0),), (1.0, r(2.0 * settings.ws_damping * w), r(w * w)),
                        "W_s")
    wu = TransferWeight((r(settings.wu_gain), 0.0), (1.0, r(2.0 * np.pi * settings.wu_corner_hz)), "W_u")
    return DesignWeights(ws, wu)


def analysis_weights(weights: DesignWeights, base: DesignWeights | None = None) -> DesignWeights:
    """The paper's channel with its own (dynamic) ``W_u`` beside the design's modal channel,
    without noise or penalties: what the frozen and sampled-loop norms are computed on."""
    b = base if base is not None else DesignWeights.paper()
    return DesignWeights(b.ws, b.wu, weights.wm)


def peak_gain(w: TransferWeight) -> float:
    """``||W||_inf`` of a stable SISO weight, rounded up by a relative 1e-9."""
    from studio.synthesis.sampled import hinf_norm

    A, B, C, D = w.state_space()
    if A.shape[0] == 0:
        return abs(float(D.item()))
    return hinf_norm(A, B, C, D, tol=1e-12) * (1 + 1e-9)


def sampled_loop_for(problem, settings: LPVSettings) -> SampledLoop | None:
    if not settings.sampled_loop:
        return None
    se = problem.sensors
    return SampledLoop.butterworth(se.dt, se.lowpass_hz, hold=settings.hold)


@dataclass
class LPVDesign:
    """A designed LPV controller and everything needed to rebuild, verify and export it.

    The controller maps the measured ``y = -(absolute 2nd-floor acceleration)`` (m/s^2, after
    the sensor filter) to the damper voltage ``u`` (V), scheduled by ``rho`` = base velocity (m/s,
    ``|rho| <= rho_max``): ``xK' = AK(rho) xK + BK(rho) y``, ``u = CK(rho) xK + DK y``;
    :meth:`controller_matrices`.

    Attributes
    ----------
    settings : LPVSettings
        The options it was designed with (``settings.name`` is its name).
    gamma : float
        Guaranteed induced-L2 bound of the paper's channel ``w -> [W_s y, -W_u u]``
        (``w`` in m/s^2) along every trajectory with ``|rho| <= rho_max``, ``|rho'| <= rate_bound``
        (if the verification certifies that rate).
    gamma_opt : float
        Minimum of that bound for the paper's problem (stage 1), before the back-off.
    grid : ndarray
        Design grid of ``rho`` (m/s).
    modal_bounds : ndarray or None
        Per grid point, the bound on the modal channel (objective "modal").
    tau_y, tau_x : ndarray
        Reconstruction gains per grid point.
    conditioning : dict
        Sizes of ``X``, ``Y``, ``I - X Y`` and their margins to the bounds (see :func:`conditioning_report`).
    verification : Verification or None
    """

    problem: object
    settings: LPVSettings
    grid: np.ndarray
    eps: float
    weights: DesignWeights
    loop: SampledLoop | None
    gamma: float
    gamma_opt: float
    X: np.ndarray
    Y: list[np.ndarray]
    bound_mode: str
    bound_values: np.ndarray  # (n_grid, n_groups) values of the bound variables per grid point
    scaling: Scaling
    tau_y: np.ndarray
    tau_x: np.ndarray
    symmetric: bool
    modal_bounds: np.ndarray | None = None
    relax: float = 0.0
    base_weights: DesignWeights | None = None
    conditioning: dict = field(default_factory=dict)
    verification: object = None
    solver_stats: dict = field(default_factory=dict)
    solve_seconds: float = 0.0
    design_seconds: float = 0.0
    metadata: dict = field(default_factory=dict)

    def __post_init__(self):
        self._family = None
        self._analysis = None
        self._scaled: dict = {}
        self._basis = lmi.basis(self.settings.basis, self.settings.rho_max)
        self.tau_y = np.broadcast_to(np.asarray(self.tau_y, dtype=float), self.grid.shape).copy()
        self.tau_x = np.broadcast_to(np.asarray(self.tau_x, dtype=float), self.grid.shape).copy()

    # -- the settings, under their old names -------------------------------------------
    @property
    def name(self) -> str:
        return self.settings.name

    @property
    def rho_max(self) -> float:
        return float(self.settings.rho_max)

    @property
    def rate_bound(self) -> float:
        return float(self.settings.rate_bound)

    @property
    def backoff(self) -> float:
        return float(self.settings.backoff)

    @property
    def objective(self) -> str:
        return self.settings.objective

    @property
    def measurement(self) -> tuple[float, float]:
        """``(drift_gain, velocity_gain)`` of the measured output (see :class:`PlantFamily`)."""
        return float(self.settings.drift_gain), float(self.settings.velocity_gain)

    @property
    def basis_name(self) -> str:
        return self.settings.basis

    # -- plant and controller at any rho ------------------------------------------------
    @property
    def family(self) -> PlantFamily:
        if self._family is None:
            self._family = PlantFamily(self.problem, self.weights, self.eps, self.loop, self.measurement)
        return self._family

    @property
    def analysis_family(self) -> PlantFamily:
        """The paper's channel (its dynamic ``W_u``) and the modal channel, with the design's loop
        model and no noise: the frozen norms are computed on it."""
        if self._analysis is None:
            self._analysis = PlantFamily(self.problem, analysis_weights(self.weights, self.base_weights),
                                         self.eps, self.loop, self.measurement)
        return self._analysis

    @property
    def n_states(self) -> int:
        """Controller state dimension (the generalised plant's, fixed over rho)."""
        return self.X.shape[0]

    def _check_rho(self, rho: float) -> float:
        rho = float(rho)
        if not np.isfinite(rho) or abs(rho) > self.rho_max * (1 + 1e-12):
            raise StudioInputError(f"rho = {rho!r} m/s is outside the design range [-{self.rho_max}, {self.rho_max}] m/s")
        return rho

    def plant_at(self, rho: float) -> GeneralizedPlant:
        """Generalised plant at ``rho`` in physical units."""
        return self.family.at(self._check_rho(rho))

    def Y_at(self, rho: float) -> np.ndarray:
        return sum(f * Yk for f, Yk in zip(self._basis.f(rho), self.Y))

    def dY_at(self, rho: float) -> np.ndarray:
        return sum(f * Yk for f, Yk in zip(self._basis.df(rho), self.Y))

    def dY_sides(self, rho: float) -> list[np.ndarray]:
        """``dY/drho`` at ``rho``; both one-sided derivatives at a kink of the basis."""
        return [sum(d * Yk for d, Yk in zip(dfk, self.Y)) for dfk in self._basis.derivatives(rho)]

    def bounds_at(self, rho: float, relaxed: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """``(Gw, Gz)`` at ``rho`` (scaled plant): point-wise bounds interpolated linearly;
        ``relaxed`` (default) gives the bounds the controller is rebuilt at."""
        vals = [float(np.interp(rho, self.grid, self.bound_values[:, j])) for j in range(self.bound_values.shape[1])]
        Gw, Gz = lmi.bound_matrices(self.plant_at(rho), self.bound_mode, vals)
        f = (1.0 + self.relax) if relaxed else 1.0
        return Gw * f, Gz * f

    def scaled_at(self, rho: float) -> GeneralizedPlant:
        key = (float(rho), id(self.scaling))
        gps = self._scaled.get(key)
        if gps is None:
            gps = self.scaling.apply(self.plant_at(rho))
            if len(self._scaled) < 4096:
                self._scaled[key] = gps
        return gps

    def tau_at(self, rho: float) -> tuple[float, float]:
        """Reconstruction gains at ``rho``: interpolated between grid points in ``log tau``."""
        r = abs(rho) if self.symmetric else rho
        grid = np.abs(self.grid) if self.symmetric else self.grid
        order = np.argsort(grid)
        g = grid[order]
        ty = float(np.exp(np.interp(r, g, np.log(self.tau_y[order]))))
        tx = float(np.exp(np.interp(r, g, np.log(self.tau_x[order]))))
        return ty, tx

    def transformed_at(self, rho: float) -> rc.Transformed:
        gps = self.scaled_at(rho)
        Gw, Gz = self.bounds_at(rho)
        ty, tx = self.tau_at(rho)
        return rc.transformed_variables(gps, self.X, self.Y_at(rho), rc.feedthrough(gps), Gw, Gz, ty, tx)

    def controller_matrices_scaled(self, rho: float):
        gps = self.scaled_at(rho)
        Y = self.Y_at(rho)
        return rc.controller_from_transformed(gps, self.X, Y, self.transformed_at(rho))

    def controller_matrices(self, rho: float):
        """``(AK, BK, CK, DK)`` at ``rho`` (m/s): continuous time, from ``y`` (m/s^2) to ``u`` (V).

        Raises :class:`StudioInputError` for ``|rho| > rho_max``.
        """
        rho = self._check_rho(rho)
        return self.scaling.controller_to_physical(*self.controller_matrices_scaled(rho))

    def closed_loop(self, rho: float):
        """Frozen closed loop ``(A, B, C, D)`` of the design model from ``w`` to ``z`` (physical units)."""
        return self.plant_at(rho).closed_loop(*self.controller_matrices(rho))

    def analysis_closed_loop(self, rho: float):
        """Frozen closed loop of :attr:`analysis_family` with the controller: ``(A, B, C, D, gp)``."""
        gp = self.analysis_family.at(self._check_rho(rho))
        return (*gp.closed_loop(*self.controller_matrices(rho)), gp)

    def controller_poles(self, rho: float) -> np.ndarray:
        return np.linalg.eigvals(self.controller_matrices(rho)[0])

    @property
    def pole_limit_rad_s(self) -> float:
        """The limit of the controller's fastest pole: a fraction of the Nyquist frequency."""
        return float(self.settings.pole_limit_fraction * np.pi / self.problem.sensors.dt)

    # -- verification and storage -------------------------------------------------------
    @property
    def verified(self) -> bool:
        return bool(self.verification is not None and self.verification.verified)

    def verify(self, density: int | None = None, **options):
        from studio.synthesis.verify import verify_design

        self.verification = verify_design(self, density=density or self.settings.verify_density, **options)
        return self.verification

    def require_verified(self) -> None:
        if self.verification is None:
            raise VerificationError("the LPV design has not been verified (run design.verify())")
        if not self.verification.verified:
            raise VerificationError(f"the LPV design failed verification: {'; '.join(self.verification.messages)}")

    def save(self, path) -> None:
        """Write the design to a JSON file; refuses an unverified design."""
        from studio.synthesis.storage import save_design

        save_design(self, path)

    @classmethod
    def load(cls, path) -> LPVDesign:
        from studio.synthesis.storage import load_design

        return load_design(path)

    def summary(self) -> dict:
        """The figures of the design (the ``studio design lpv --json`` object)."""
        v = self.verification
        out = {"name": self.name, "gamma": self.gamma, "gamma_opt": self.gamma_opt, "grid_points": int(self.grid.size),
               "grid_spacing": self.settings.grid_spacing, "rho_max": self.rho_max,
               "rate_bound": self.rate_bound, "requested_rate_bound": self.rate_bound, "eps": self.eps,
               "objective": self.objective, "backoff": self.backoff,
               "conditioning_backoff": self.settings.conditioning_backoff, "basis": self.basis_name,
               "sampled_loop": self.loop is not None, "hold": self.loop.hold if self.loop is not None else None,
               "sensor_noise": self.settings.sensor_noise, "controller_states": self.n_states,
               "symmetric": self.symmetric, "verified": self.verified,
               "modal_bound_mean": float(np.mean(self.modal_bounds)) if self.modal_bounds is not None else None,
               "pole_limit_rad_s": self.pole_limit_rad_s, "conditioning": dict(self.conditioning),
               "solve_seconds": self.solve_seconds, "design_seconds": self.design_seconds,
               "seconds": self.design_seconds}
        if v is not None:
            out |= v.summary()
        return out


def design_lpv(problem=None, settings: LPVSettings | None = None, *, verify: bool = True,
               weights: DesignWeights | None = None, **options) -> LPVDesign:
    """Design the gridded, rate-bounded LPV H-infinity controller (see the module docstring).

    Parameters
    ----------
    problem : Problem, optional
        Default: the paper's testbed.
    settings : LPVSettings, optional
        Default: the problem's ``[design.lpv]`` (``problem.design.lpv``; the defaults are the
        studio's ``lpv``); ``LPVSettings.paper()`` is the paper's procedure (``lpv_paper``).
    verify : bool
        Run the verification (needed before :meth:`LPVDesign.save`).
    weights : DesignWeights, optional
        Replace the paper's ``W_s``, ``W_u``.
    **options
        Any :class:`LPVSettings` field, overriding ``settings`` (e.g. ``grid_points=41``,
        ``rate_bound=10``).

    Returns
    -------
    LPVDesign

    Raises
    ------
    StudioInputError
        Bad options, unstable weights, an undetectable or unstabilisable frozen plant.
    SolverError
        Infeasible LMIs (with the best bound found) or a failed solver.
    """
    from studio.synthesis.verify import single_threaded_blas

    with single_threaded_blas():
        return _design(problem, settings, verify, weights, options)


def _design(problem, settings, verify, weights, options) -> LPVDesign:
    from studio import __version__
    from studio.models.plant import LPV_EPS
    from studio.problem import default_problem
    from studio.synthesis.lti import check_d12, check_stabilisable_detectable

    t_start = time.perf_counter()
    problem = problem if problem is not None else default_problem()
    problem.single_damper("LPV synthesis (docs/synthesis.md says what several dampers would need)")
    settings = settings if settings is not None else problem.design.lpv
    if options:
        settings = settings.replace(**options)
    eps = float(LPV_EPS if settings.eps is None else settings.eps)
    if not (np.isfinite(eps) and eps > 0):
        raise StudioInputError(f"eps must be a positive number (m/s), got {settings.eps!r}")
    base = weights if weights is not None else settings_weights(settings)
    measurement = (float(settings.drift_gain), float(settings.velocity_gain))
    rhos = design_grid(settings, eps)
    bas = lmi.basis(settings.basis, settings.rho_max)
    relax = float(settings.reconstruction_relax)
    stats: dict = {}
    v_unit = float(problem.damper.v_max)

    # stage 1: the paper's problem taken literally
    fam1 = PlantFamily(problem, base.with_modal_channel(None).regularised(0.0, 0.0), eps, None, measurement)
    plants1 = [fam1.at(float(r)) for r in rhos]
    for r, gp in zip(rhos, plants1):
        check_stabilisable_detectable(gp, where=f"generalised plant at rho = {r:+.4f} m/s")
    check_d12(plants1[0], where="generalised plant")
    st1 = _Stage(fam1, rhos, bas, settings, v_unit)
    prob1, h1 = st1.build("gamma", bound=settings.variable_bound)
    res1 = _solve(prob1, {h1.gains[0][0]: 1.0}, settings.solver, "stage1", stats)
    if not res1.optimal and not _usable(res1):
        raise SolverError(_infeasible_message(problem, rhos, settings, base, eps, measurement))
    gamma_opt = h1.gains[0][0].value(res1.x)
    _log(f"stage 1 gamma_opt = {gamma_opt:.6g} ({res1.iterations} iterations, {res1.solve_seconds:.2f} s)")
    gamma_max = (1.0 + settings.backoff) * gamma_opt
    if (1.0 + settings.backoff) <= (1.0 + relax) * (1.0 + 1e-3):
        raise SolverError(f"LPV synthesis: infeasible by construction: the backed-off bound "
                          f"gamma_opt (1 + backoff) / (1 + relax) = {gamma_max / (1 + relax):.6g} is not above the "
                          f"minimum gamma_opt = {gamma_opt:.6g} (best bound found); increase the back-off "
                          f"above reconstruction_relax = {relax:g}")

    # stages 2 and 3 on the design model
    loop = sampled_loop_for(problem, settings)
    wd = design_weights(settings, base)
    fam = PlantFamily(problem, wd, eps, loop, measurement)
    plants = [fam.at(float(r)) for r in rhos]
    for r, gp in zip(rhos, plants):
        check_stabilisable_detectable(gp, where=f"design model at rho = {r:+.4f} m/s")
    st = _Stage(fam, rhos, bas, settings, v_unit)
    mode = "groups" if settings.objective == "modal" else "gamma"
    cap = gamma_max / (1.0 + relax)
    gamma_cap = cap ** 2 if mode == "groups" else cap

    prob2, h2 = st.build(mode, bound="variable")
    prob2.add_linear_le({h2.level: 1.0}, settings.variable_bound)
    prob2.add_linear_le({h2.gains[0][0]: 1.0}, gamma_cap)
    if mode == "groups":
        w = st.point_weights()
        obj2 = {g: wi for g, wi in zip(h2.gains[1], w)}
        obj2[h2.level] = settings.level_weight
    else:
        obj2 = {h2.level: 1.0}
    res2 = _solve(prob2, obj2, settings.solver, "stage2", stats)
    if not (res2.optimal or _usable(res2)):
        raise SolverError(f"LPV synthesis (stage 2, objective {settings.objective!r}): status '{res2.status}' at "
                          f"gamma <= {gamma_max:.6g}; increase the back-off")
    level2 = _largest_eigenvalue(h2, res2.x, st)
    _log(f"stage 2 ({settings.objective}) done ({res2.iterations} iterations, {res2.solve_seconds:.2f} s)")

    prob3, h3 = st.build(mode, bound="variable")
    level_bound = settings.conditioning_level * level2
    prob3.add_linear_le({h3.level: 1.0}, level_bound)
    prob3.add_linear_le({h3.gains[0][0]: 1.0}, gamma_cap)
    if mode == "groups":
        for g, g2 in zip(h3.gains[1], h2.gains[1]):
            prob3.add_linear_le({g: 1.0}, g2.value(res2.x) * (1.0 + settings.conditioning_backoff) ** 2)
    res3 = _solve(prob3, {}, settings.solver, "stage3", stats)  # zero objective: the analytic centre
    if not (res3.optimal or _usable(res3)):
        raise SolverError(f"LPV synthesis (stage 3, conditioning): status '{res3.status}'; the stage-2 solution "
                          f"has no interior to centre in (increase conditioning_backoff)")
    _log(f"stage 3 (conditioning) done ({res3.iterations} iterations, {res3.solve_seconds:.2f} s)")
    x = res3.x
    vals_kept = np.array([h3.gain_values(x, i) for i in range(len(st.keep))])
    bvals = _mirror_values(rhos, st.keep, vals_kept)
    if mode == "groups":
        gamma = float(np.sqrt(bvals[:, 0].max())) * (1.0 + relax)
        modal_bounds = np.sqrt(bvals[:, 1]) * (1.0 + relax)
    else:
        gamma = float(bvals[:, 0].max()) * (1.0 + relax)
        modal_bounds = None
    X = h3.X.value(x)
    Ys = [Yk.value(x) for Yk in h3.Y]
    solve_seconds = sum(s["solve_seconds"] + s["setup_seconds"] for s in stats.values())
    design = LPVDesign(problem=problem, settings=settings, grid=rhos, eps=eps, weights=wd, loop=loop,
                       gamma=gamma, gamma_opt=float(gamma_opt), X=X, Y=Ys, bound_mode=mode, bound_values=bvals,
                       scaling=st.scaling, tau_y=1.0, tau_x=1.0, symmetric=st.masks is not None,
                       modal_bounds=modal_bounds, relax=relax, base_weights=base, solver_stats=stats,
                       solve_seconds=solve_seconds)
    design._family = fam
    design.tau_y, design.tau_x = choose_taus(design)
    design.conditioning = conditioning_report(design, level_bound=level_bound,
                                              variable_bound=settings.variable_bound)
    design.metadata = _metadata(__version__)
    if verify:
        design.verify()
    design.design_seconds = time.perf_counter() - t_start
    return design


class _Stage:
    """Scaling, symmetry and LMI assembly of one generalised-plant family on the design grid."""

    def __init__(self, family: PlantFamily, rhos: np.ndarray, bas: lmi.Basis, settings: LPVSettings, v_unit: float):
        self.family, self.rhos, self.bas, self.settings = family, rhos, bas, settings
        plants = [family.at(float(r)) for r in rhos]
        self.scaling = make_scaling(plants, w_unit=G_UNIT, u_unit=v_unit, y_unit=G_UNIT, balance=settings.balancing)
        t = mirror_signs(family, rhos) if settings.exploit_symmetry else None
        self.masks = _masks(t, bas) if t is not None else None
        self.keep = np.nonzero(rhos >= -1e-15)[0] if self.masks is not None else np.arange(rhos.size)
        self.scaled = [self.scaling.apply(plants[i]) for i in self.keep]
        self.coupling = _coupling(bas, rhos, self.keep, self.masks)

    def build(self, mode: str, bound):
        s = self.settings
        return lmi.build(self.scaled, self.rhos[self.keep], self.bas, s.rate_bound, mode=mode, margin=s.margin,
                         coupling_margin=s.margin, bound=bound, masks=self.masks, coupling_points=self.coupling,
                         pointwise=(1,) if mode == "groups" else ())

    def point_weights(self) -> np.ndarray:
        """Weights of the per-point bounds in the mean (each kept point stands for its mirror)."""
        kept = self.rhos[self.keep]
        w = np.where(np.abs(kept) > 1e-15, 2.0, 1.0) if self.masks is not None else np.ones(kept.size)
        return w / w.sum()


def _largest_eigenvalue(h: lmi.Handles, x: np.ndarray, st: _Stage) -> float:
    lam = np.linalg.eigvalsh(h.X.value(x)).max()
    for r in st.rhos[st.keep]:
        lam = max(lam, np.linalg.eigvalsh(h.Y_at(x, float(r))).max())
    return float(lam)


def _usable(res) -> bool:
    """An answer close enough to use: Clarabel's "almost solved" (the design is verified anyway)."""
    return res.status == "optimal_inaccurate"


#: Solver tolerances per stage: the minimum and the second objective are figures of the design;
#: the centring stage only has to land inside the set (its result is verified anyway).
STAGE_TOL = {"stage1": 1e-7, "stage2": 1e-7, "stage3": 1e-5}
#: Clarabel's static regularisation per stage, tried in order after a numerical breakdown. Stage 1
#: (the paper's plant alone) is degenerate at its minimum: at the default 1e-7 Clarabel breaks down
#: a few iterations short of it on the 21-point grid and the retry at 1e-6 solves it again from the
#: start (62 iterations in all, against 34 when it starts at 1e-6, with the same ``gamma_opt``).
STAGE_REGULARISATION = {"stage1": (1e-6, 1e-5)}


def _solve(prob, objective, solver, label, stats):
    # no SCS fallback: on these problems it takes minutes and ends inaccurate
    extra = {"regularisation": STAGE_REGULARISATION[label]} if label in STAGE_REGULARISATION else {}
    res = prob.solve(objective, solver=solver, check=False, fallback=False, tol=STAGE_TOL.get(label, 1e-8), **extra)
    stats[label] = res.stats()
    if res.status in ("infeasible", "infeasible_inaccurate") or res.optimal or _usable(res):
        return res
    raise SolverError(f"LPV synthesis ({label}): solver status '{res.status}' "
                      f"({res.solver}, {res.iterations} iterations); the result is not used")


def _log(msg: str) -> None:
    print(f"lpv: {msg}", file=sys.stderr)


def choose_taus(design: LPVDesign) -> tuple[np.ndarray, np.ndarray]:
    """Reconstruction gains per design grid point: the smallest ``tau`` that keeps half of the
    best achievable Schur-complement margin there (both rate vertices, both sides of a kink).

    Points where the control input has no effect on the Y-side condition (``G = 0``, e.g. at
    ``rho = 0`` where ``b(rho) = 0``) take the neighbouring point's value.
    """
    nu = design.rate_bound
    taus = []
    for r in design.grid:
        r = float(r)
        if design.symmetric and r < 0:
            taus.append(None)  # mirrored below
            continue
        gps = design.scaled_at(r)
        Gw, Gz = design.bounds_at(r)
        Y = design.Y_at(r)
        ydots = [s * nu * dY for dY in design.dY_sides(r) for s in (-1.0, 1.0)] \
            if len(design.Y) > 1 and nu > 0 else [np.zeros_like(Y)]
        q = rc.side_quadratics(gps, design.X, Y, ydots, rc.feedthrough(gps), Gw, Gz)
        try:
            ty, _ = rc.choose_tau(rc.lam_y, q, "y")
            tx, _ = rc.choose_tau(rc.lam_x, q, "x")
        except SolverError as exc:
            raise SolverError(f"at rho = {r:+.4f} m/s: {exc}") from None
        taus.append((ty, tx))
    if design.symmetric:
        for i, r in enumerate(design.grid):
            if taus[i] is None:
                taus[i] = taus[int(np.argmin(np.abs(design.grid + r)))]
    ty = np.array([t[0] for t in taus], dtype=float)
    tx = np.array([t[1] for t in taus], dtype=float)
    for arr in (ty, tx):
        bad = ~np.isfinite(arr)
        if bad.all():
            arr[:] = 1.0
        elif bad.any():
            idx = np.arange(arr.size)
            arr[bad] = np.exp(np.interp(idx[bad], idx[~bad], np.log(arr[~bad])))
    # each point takes the largest value of its neighbourhood: the interpolated tau between two
    # grid points is then at least what either needs (the margin grows with tau)
    return _dilate(ty), _dilate(tx)


def _dilate(a: np.ndarray, radius: int = TAU_DILATION) -> np.ndarray:
    """Running maximum over ``2 radius + 1`` neighbouring grid points."""
    out = a.copy()
    for k in range(1, radius + 1):
        out[k:] = np.maximum(out[k:], a[:-k])
        out[:-k] = np.maximum(out[:-k], a[k:])
    return out


def conditioning_report(design: LPVDesign, level_bound: float | None = None,
                        variable_bound: float | None = None) -> dict:
    """How well-conditioned the solution is (scaled units), over the design grid.

    ``bound_margin`` is ``variable_bound`` over the largest eigenvalue of ``X`` and ``Y(rho)``
    (how far the solution stays from the safety box), ``level_margin`` the same for the
    conditioning stage's bound; ``min_eig_XY`` the smallest eigenvalue of ``X Y(rho)`` (``> 1``
    by the coupling; ``I - X Y`` is singular at 1), ``cond_I_minus_XY`` its worst condition number.
    """
    X = design.X
    lam_x = np.linalg.eigvalsh(X)
    lam_y_max, lam_y_min, xy_min, cond_m = 0.0, np.inf, np.inf, 0.0
    for r in design.grid:
        Y = design.Y_at(float(r))
        ly = np.linalg.eigvalsh(Y)
        lam_y_max, lam_y_min = max(lam_y_max, ly.max()), min(lam_y_min, ly.min())
        xy_min = min(xy_min, np.linalg.eigvals(X @ Y).real.min())
        cond_m = max(cond_m, np.linalg.cond(np.eye(X.shape[0]) - X @ Y))
    largest = max(lam_x.max(), lam_y_max)
    out = {"max_eig_X": float(lam_x.max()), "min_eig_X": float(lam_x.min()), "max_eig_Y": float(lam_y_max),
           "min_eig_Y": float(lam_y_min), "cond_X": float(lam_x.max() / lam_x.min()),
           "min_eig_XY": float(xy_min), "cond_I_minus_XY": float(cond_m)}
    if variable_bound is not None:
        out |= {"variable_bound": float(variable_bound), "bound_margin": float(variable_bound / largest)}
    if level_bound is not None:
        out |= {"level_bound": float(level_bound), "level_margin": float(level_bound / largest)}
    return out


def _coupling(bas, rhos, keep, masks):
    """Coupling points on the kept grid: with the mirror symmetry, the constraint at ``-rho``
    is the mirror image of the one at ``rho``, so only the points with ``rho >= 0`` of the
    full-grid set are needed."""
    full = lmi.default_coupling_points(bas, rhos)
    if masks is None:
        return sorted(full)
    kept = list(keep)
    return sorted({kept.index(i) for i in full if i in kept} | {kept.index(int(np.argmin(np.abs(rhos + rhos[i]))))
                                                                 for i in full if i not in kept})


def _mirror_values(rhos, keep, vals_kept):
    """Bound values on the full grid from those on the kept (rho >= 0) points."""
    if keep.size == rhos.size:
        return vals_kept
    kept = rhos[keep]
    out = np.zeros((rhos.size, vals_kept.shape[1]))
    for i, r in enumerate(rhos):
        j = int(np.argmin(np.abs(kept - abs(r))))
        out[i] = vals_kept[j]
    return out


def _infeasible_message(problem, rhos, settings, weights, eps, measurement=(0.0, 0.0)) -> str:
    """Explain an infeasible stage 1, with the best bound found on a relaxed problem."""
    best = None
    try:
        fam = PlantFamily(problem, weights.with_modal_channel(None).regularised(0.0, 0.0), eps, None, measurement)
        plants = [fam.at(float(r)) for r in rhos]
        sc = make_scaling(plants, w_unit=G_UNIT, u_unit=float(problem.damper.v_max), y_unit=G_UNIT)
        prob, h = lmi.build([sc.apply(p) for p in plants], rhos, lmi.basis("constant"), 0.0, mode="gamma",
                            margin=0.0, coupling_margin=0.0, bound=None)
        res = prob.solve({h.gains[0][0]: 1.0}, solver=settings.solver, check=False)
        if res.optimal:
            best = h.gains[0][0].value(res.x)
    except (SolverError, np.linalg.LinAlgError, ValueError):  # the message is best effort
        best = None
    hint = (f"; the best bound found without the strictness margins and variable bounds was gamma = {best:.6g}"
            if best is not None else "; no finite bound was found even without margins and variable bounds")
    return (f"LPV synthesis: the LMIs are infeasible for rho in [{rhos.min()}, {rhos.max()}] m/s, "
            f"|rho'| <= {settings.rate_bound} m/s^2 (margin {settings.margin:g}, |X|, |Y| <= "
            f"{settings.variable_bound:g} in scaled units){hint}. "
            f"The weights may be too aggressive or the plant not stabilisable over the whole range.")


def _metadata(version: str) -> dict:
    import platform

    import clarabel
    import scipy

    return {"studio_version": version, "numpy": np.__version__, "scipy": scipy.__version__,
            "clarabel": clarabel.__version__, "python": platform.python_version(),
            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
