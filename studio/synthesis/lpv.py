"""Gridded, rate-bounded LPV output-feedback synthesis for the quasi-LPV structure + damper.

Procedure (``docs/synthesis.md`` explains each step and its reasons):

1. Quasi-LPV model ``A(rho), B2(rho)`` from the CasADi plant
   (:meth:`studio.models.plant.CoupledPlant.quasi_lpv`), ``rho`` = damper (base) velocity,
   augmented with the paper's weights (:mod:`studio.synthesis.weights`).
2. One Osborne state balancing for the whole grid, ``u`` in units of ``v_max``, ``w``, ``y`` and
   ``z`` in ``g`` (:mod:`studio.synthesis.scaling`).
3. Mirror symmetry: the paper's plant satisfies ``A(-rho) = A(rho)``, ``B2(-rho) = -B2(rho)``;
   flipping the sign of ``u`` and of the ``W_u`` state maps the problem at ``-rho`` onto the one at
   ``rho``. The LMIs are convex, so a mirror-symmetric solution exists whenever any does: ``X`` and
   the even part of ``Y`` carry no coupling to the ``W_u`` state, the odd part only that coupling,
   and only the grid points with ``rho >= 0`` are needed. Detected numerically, never assumed.
4. Eliminated LMIs (:mod:`studio.synthesis.lmi`) in ``X``, ``Y_k`` and the bounds only:
   minimise ``gamma`` (phase 1, ``gamma_opt``).
5. Second objective at the backed-off bound ``gamma <= (1 + backoff) gamma_opt`` (phase 2):
   ``"modal"`` adds a modal-band channel ``W_m y`` (band-pass 1.5-10 Hz) with a bound ``g_m(rho_i)``
   per grid point and minimises their mean (a parameter-dependent output weight, still an
   induced-L2 statement along any admissible trajectory); ``"gamma"`` stops after phase 1 and
   rebuilds the controller at the backed-off bound.
6. Explicit controller reconstruction at any ``rho`` (:mod:`studio.synthesis.reconstruct`), with
   ``N = I``, ``M^T = I - X Y(rho)``: no ``rho'`` needed.
7. A-posteriori verification on a grid ten times denser (:mod:`studio.synthesis.verify`).
"""

from __future__ import annotations

import dataclasses
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from studio.errors import SolverError, StudioInputError, VerificationError
from studio.settings import LPV_OBJECTIVES, LPVSettings
from studio.synthesis import lmi
from studio.synthesis import reconstruct as rc
from studio.synthesis.scaling import Scaling, make_scaling
from studio.synthesis.weights import (
    DesignWeights,
    GeneralizedPlant,
    TransferWeight,
    augment,
    modal_band_weight,
)

OBJECTIVES = LPV_OBJECTIVES
#: Gravity (m/s^2), the unit of ``w``, ``y`` and ``z`` inside the solver.
G_UNIT = 9.81
#: Relative increase of the bound at which the controller is rebuilt when phase 2 is skipped.
RECONSTRUCTION_SLACK = 1e-4
#: Default relative relaxation of the bounds at which the controller is rebuilt after phase 2.
DEFAULT_RELAX = 0.05


class PlantFamily:
    """The generalised plant as a function of ``rho`` (physical units) for given weights."""

    def __init__(self, problem, weights: DesignWeights, eps: float, measurement: tuple[float, float] = (0.0, 0.0)):
        from studio.models.plant import CoupledPlant

        if not (np.isfinite(eps) and eps > 0):
            raise StudioInputError(f"eps must be a positive number (m/s), got {eps!r}")
        try:
            self.qlpv = CoupledPlant.from_problem(problem).quasi_lpv(eps)
        except ValueError as exc:
            raise StudioInputError(f"problem {getattr(problem, 'name', '?')}: {exc}") from None
        self.weights = weights
        self.eps = float(eps)
        self.measurement = (float(measurement[0]), float(measurement[1]))
        # measured y = -(a2 + kd x_b + kv v_b); x_b, v_b are the states q0, q0' (no feedthrough)
        n = self.qlpv.C2.shape[1] // 2
        blend = np.zeros((1, 2 * n))
        blend[0, 0], blend[0, n] = self.measurement
        self.C2_measured = self.qlpv.C2 - blend
        self._cache: dict[float, GeneralizedPlant] = {}

    def at(self, rho: float) -> GeneralizedPlant:
        """Generalised plant at ``rho`` (cached; do not modify the returned arrays)."""
        key = float(rho)
        gp = self._cache.get(key)
        if gp is None:
            q = self.qlpv
            blended = self.measurement != (0.0, 0.0)
            gp = augment(q.A(key), q.B1, q.B2(key), self.C2_measured, q.D21, q.D22, self.weights,
                         C_perf=q.C2 if blended else None)
            if len(self._cache) < 4096:
                self._cache[key] = gp
        return gp


def mirror_signs(family: PlantFamily, rhos: np.ndarray, tol: float = 1e-10):
    """State signs ``T`` (+-1) of the mirror symmetry, or ``None`` if the problem lacks it.

    Candidate: ``u -> -u``, the ``W_u`` states and the control-penalty outputs change sign.
    Accepted only if every generalised-plant matrix at ``-rho`` maps exactly (to ``tol``
    relative) onto the one at ``rho`` for every grid point.
    """
    if not np.allclose(np.sort(rhos), np.sort(-rhos), atol=1e-12 * max(1.0, np.abs(rhos).max())):
        return None
    gp = family.at(float(rhos[0]))
    t = np.array([-1.0 if name.startswith(("wu", "wr")) else 1.0 for name in gp.state_names])
    sz = np.ones(gp.nz)
    sz[gp.z_groups[0][1:]] = -1.0  # -W_u u, the optional constant penalty and roll-off weight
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


@dataclass
class LPVDesign:
    """A designed LPV controller and everything needed to rebuild, verify and export it.

    The controller maps the measured ``y = -(absolute 2nd-floor acceleration)`` (m/s^2) to the
    damper voltage ``u`` (V), scheduled by ``rho`` = base velocity (m/s, ``|rho| <= rho_max``):
    ``xK' = AK(rho) xK + BK(rho) y``, ``u = CK(rho) xK + DK y``; :meth:`controller_matrices`.

    Attributes
    ----------
    gamma : float
        Guaranteed induced-L2 bound of the paper's channel ``w -> [W_s y, -W_u u]``
        (``w`` in m/s^2) along every trajectory with ``|rho| <= rho_max``, ``|rho'| <= rate_bound``.
    gamma_opt : float
        Minimum of that bound (phase 1), before the back-off.
    grid : ndarray
        Design grid of ``rho`` (m/s).
    modal_bounds : ndarray or None
        Per grid point, the bound on the modal-band channel ``w -> W_m y`` (objective "modal").
    verification : Verification or None
    """

    problem: object
    grid: np.ndarray
    rho_max: float
    rate_bound: float
    eps: float
    backoff: float
    objective: str
    basis_name: str
    weights: DesignWeights
    gamma: float
    gamma_opt: float
    X: np.ndarray
    Y: list[np.ndarray]
    bound_mode: str
    bound_values: np.ndarray  # (n_grid, n_groups) values of the bound variables per grid point
    scaling: Scaling
    tau_y: float
    tau_x: float
    symmetric: bool
    modal_bounds: np.ndarray | None = None
    relax: float = 0.0
    measurement: tuple = (0.0, 0.0)
    verification: object = None
    solver_stats: dict = field(default_factory=dict)
    solve_seconds: float = 0.0
    design_seconds: float = 0.0
    metadata: dict = field(default_factory=dict)

    def __post_init__(self):
        self._family = None
        self._basis = lmi.basis(self.basis_name, self.rho_max)

    # -- plant and controller at any rho ------------------------------------------------
    @property
    def family(self) -> PlantFamily:
        if self._family is None:
            self._family = PlantFamily(self.problem, self.weights, self.eps, self.measurement)
        return self._family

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

    def bounds_at(self, rho: float) -> tuple[np.ndarray, np.ndarray]:
        """``(Gw, Gz)`` at ``rho`` (scaled plant): point-wise bounds interpolated linearly."""
        vals = [float(np.interp(rho, self.grid, self.bound_values[:, j])) for j in range(self.bound_values.shape[1])]
        Gw, Gz = lmi.bound_matrices(self.plant_at(rho), self.bound_mode, vals)
        return Gw * (1.0 + self.relax), Gz * (1.0 + self.relax)

    def scaled_at(self, rho: float) -> GeneralizedPlant:
        return self.scaling.apply(self.plant_at(rho))

    def transformed_at(self, rho: float) -> rc.Transformed:
        gps = self.scaled_at(rho)
        Gw, Gz = self.bounds_at(rho)
        return rc.transformed_variables(gps, self.X, self.Y_at(rho), rc.feedthrough(gps), Gw, Gz,
                                        self.tau_y, self.tau_x)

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
        """Frozen closed loop ``(A, B, C, D)`` from ``w`` to ``z`` in physical units."""
        return self.plant_at(rho).closed_loop(*self.controller_matrices(rho))

    # -- verification and storage -------------------------------------------------------
    @property
    def verified(self) -> bool:
        return bool(self.verification is not None and self.verification.verified)

    def verify(self, density: int = 10):
        from studio.synthesis.verify import verify_design

        self.verification = verify_design(self, density=density)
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
        v = self.verification
        return {"gamma": self.gamma, "gamma_opt": self.gamma_opt, "grid_points": int(self.grid.size),
                "rho_max": self.rho_max, "rate_bound": self.rate_bound, "eps": self.eps,
                "objective": self.objective, "backoff": self.backoff, "basis": self.basis_name,
                "measurement_gains": list(self.measurement),
                "controller_states": self.n_states, "symmetric": self.symmetric,
                "verified": self.verified, "worst_frozen_norm": v.worst_frozen_norm if v else None,
                "worst_rho": v.worst_rho if v else None,
                "solvers": v.solvers if v else {}, "solver_notes": v.solver_notes if v else [],
                "modal_bound_mean": float(np.mean(self.modal_bounds)) if self.modal_bounds is not None else None,
                "solve_seconds": self.solve_seconds, "design_seconds": self.design_seconds}


def _validate(grid_points, rho_max, rate_bound, eps, backoff, objective, basis_name):
    if isinstance(grid_points, bool) or not isinstance(grid_points, (int, np.integer)) or grid_points < 2:
        raise StudioInputError(f"grid_points must be an integer >= 2, got {grid_points!r}")
    for name, v, lo in (("rho_max", rho_max, 0.0), ("eps", eps, 0.0)):
        if not (isinstance(v, (int, float)) and np.isfinite(v) and v > lo):
            raise StudioInputError(f"{name} must be a positive number, got {v!r}")
    if not (isinstance(rate_bound, (int, float)) and np.isfinite(rate_bound) and rate_bound >= 0):
        raise StudioInputError(f"rate_bound must be a number >= 0 (m/s^2), got {rate_bound!r}")
    if not (isinstance(backoff, (int, float)) and np.isfinite(backoff) and 0 <= backoff <= 10):
        raise StudioInputError(f"backoff must be a number in [0, 10], got {backoff!r}")
    if objective not in OBJECTIVES:
        raise StudioInputError(f"unknown objective {objective!r}; known: {', '.join(OBJECTIVES)}")
    if basis_name not in lmi.BASES:
        raise StudioInputError(f"unknown basis {basis_name!r}; known: {', '.join(lmi.BASES)}")


def _solve(prob, objective, solver, label, stats, fallback=True, accept_inaccurate=False):
    res = prob.solve(objective, solver=solver, check=False, fallback=fallback)
    stats[label] = res.stats()
    if res.status in ("infeasible", "infeasible_inaccurate"):
        return res
    if accept_inaccurate and res.status == "optimal_inaccurate" and res.x is not None and np.all(np.isfinite(res.x)):
        # the caller relies on the a-posteriori verification of the rebuilt controller
        res.optimal = True
        return res
    if not res.optimal:
        raise SolverError(f"LPV synthesis ({label}): solver status '{res.status}' "
                          f"({res.solver}, {res.iterations} iterations); the result is not used")
    return res


def design_lpv(problem=None, settings: LPVSettings | None = None, **options) -> LPVDesign:
    """Design the gridded, rate-bounded LPV H-infinity controller of ``problem``.

    Parameters
    ----------
    problem : Problem, optional
        Default: the paper's testbed.
    settings : LPVSettings, optional
        Default: the problem's ``[design.lpv]`` (``problem.design.lpv``).
    **options
        Fields of :class:`~studio.settings.LPVSettings` to replace (``grid_points=41``,
        ``rate_bound=10.0``, ...), and the numerical options of :func:`design_lpv_with`.

    Examples
    --------
    >>> import studio
    >>> design = studio.design_lpv(studio.load_problem(), grid_points=11)   # doctest: +SKIP
    >>> design.verified                                                       # doctest: +SKIP
    True
    """
    from studio.problem import default_problem

    problem = problem if problem is not None else default_problem()
    settings = settings if settings is not None else problem.design.lpv
    fields = settings.__dataclass_fields__
    chosen = {k: v for k, v in options.items() if k in fields}
    settings = dataclasses.replace(settings, **chosen).validate(where="design_lpv")
    numerics = {k: v for k, v in options.items() if k not in fields}
    table = dataclasses.asdict(settings)
    shaped = {k: table.pop(k) for k in WEIGHT_FIELDS}
    if numerics.get("weights") is None:
        numerics["weights"] = settings_weights(**shaped)
    gains = (table.pop("drift_gain"), table.pop("velocity_gain"))
    numerics.setdefault("measurement", gains)
    if table.pop("accept_inaccurate"):
        numerics.setdefault("accept_inaccurate", True)
        numerics.setdefault("fallback", False)  # Clarabel's answer, judged by the verification
    return design_lpv_with(problem, **table, **numerics)


#: the fields of :class:`~studio.settings.LPVSettings` that shape the weights ``W_s``, ``W_u``
WEIGHT_FIELDS = ("ws_gain", "ws_freq_hz", "ws_damping", "wu_gain", "wu_corner_hz")


def settings_weights(ws_gain: float, ws_freq_hz: float, ws_damping: float, wu_gain: float,
                     wu_corner_hz: float) -> DesignWeights:
    """``W_s = ws_gain (w^2/10) / (s^2 + 2 zeta w s + w^2)``, ``W_u = wu_gain s / (s + 2 pi f_u)``
    (see :class:`~studio.settings.LPVSettings`). Coefficients are rounded to 12 significant
    digits, so that the default settings give the paper's weights exactly (``1/(s^2 + s + 10)``,
    ``1.2e-4 s/(s + 40)``)."""
    r = lambda x: float(f"{x:.12g}")  # noqa: E731
    w = 2.0 * np.pi * ws_freq_hz
    ws = TransferWeight((r(ws_gain * w * w / 10.0),), (1.0, r(2.0 * ws_damping * w), r(w * w)), "W_s")
    wu = TransferWeight((r(wu_gain), 0.0), (1.0, r(2.0 * np.pi * wu_corner_hz)), "W_u")
    return DesignWeights(ws, wu)


def design_lpv_with(problem, *, grid_points: int, rho_max: float, rate_bound: float, eps: float | None,
                    backoff: float, objective: str, basis: str, modal_band_hz: tuple[float, float],
                    solver: str, sensor_noise: float | None, verify: bool = True,
                    weights: DesignWeights | None = None, exploit_symmetry: bool = True, margin: float = 1e-7,
                    variable_bound: float = 1e4, reconstruction_relax: float = DEFAULT_RELAX,
                    verify_density: int = 10, fallback: bool = True, accept_inaccurate: bool = False,
                    measurement: tuple[float, float] = (0.0, 0.0)) -> LPVDesign:
    """:func:`design_lpv` with every setting explicit (see the module docstring).

    Parameters
    ----------
    problem : Problem, optional
        Default: the paper's testbed.
    grid_points : int
        Number of design grid points, uniform in ``[-rho_max, rho_max]``.
    rho_max : float
        Range of the scheduling parameter (base velocity), m/s.
    rate_bound : float
        ``|rho'| <= rate_bound`` (m/s^2).
    eps : float, optional
        Quasi-LPV ``sign(rho)/rho -> 1/(|rho| + eps)`` (m/s); default
        :data:`studio.models.plant.LPV_EPS` (0.01 m/s).
    backoff : float
        Relative back-off of ``gamma`` for the second objective.
    objective : {"modal", "gamma"}
    verify : bool
        Run the a-posteriori verification (needed before :meth:`LPVDesign.save`).
    weights : DesignWeights, optional
        Default: the paper's ``W_s``, ``W_u``.
    basis : {"abs", "affine", "constant", "quadratic"}
        Basis of ``Y(rho)``: ``"affine"`` is the paper's ``Y0 + rho Y1``; the default ``"abs"``
        adds ``|rho| Y2`` (under the mirror symmetry the affine term can only couple the ``W_u``
        state, so ``"affine"`` leaves ``Y`` practically constant).
    sensor_noise : float, optional
        Measurement-noise input of the second objective, in m/s^2 on ``y`` per m/s^2 of ``w``;
        default ``problem.sensors.noise_acc_m_s2`` (the accelerometer's noise, 0.01 m/s^2):
        without it ``D21 = 0`` and the modal objective drives the observer gain to infinity.
        Not used in phase 1 (``gamma_opt`` is the paper's problem taken literally).
    measurement : (drift_gain, velocity_gain)
        The measured output ``y = -(a2 + drift_gain x_b + velocity_gain v_b)`` (1/s^2, 1/s);
        ``(0, 0)``: the top-floor accelerometer alone. The performance channel stays ``a2``.
    fallback : bool
        Retry a failed Clarabel solve with SCS (slow; a tuner that can afford a failed candidate
        switches it off).
    accept_inaccurate : bool
        Use an "optimal_inaccurate" solver answer (recorded in ``solver_stats``) instead of
        raising: the design then stands or falls by its verification (an unverified design is
        neither saved nor run).
    reconstruction_relax : float
        The controller is rebuilt at bounds ``(1 + relax)`` times those solved for (phase 2 is
        solved with ``gamma <= (1 + backoff) gamma_opt / (1 + relax)``, so that the guaranteed
        ``gamma`` is ``(1 + backoff) gamma_opt``): the slack keeps the explicit reconstruction's
        gains moderate.

    Returns
    -------
    LPVDesign

    Raises
    ------
    StudioInputError
        Bad options, unstable weights, an undetectable or unstabilisable frozen plant.
    SolverError
        Infeasible LMIs (with the best bound found) or an inaccurate solver answer.
    """
    from studio import __version__
    from studio.models.plant import LPV_EPS
    from studio.problem import default_problem
    from studio.synthesis.lti import check_d12, check_stabilisable_detectable

    t_start = time.perf_counter()
    problem = problem if problem is not None else default_problem()
    eps = LPV_EPS if eps is None else eps
    _validate(grid_points, rho_max, rate_bound, eps, backoff, objective, basis)
    noise = float(sensor_noise)
    relax = float(reconstruction_relax)
    if not (np.isfinite(noise) and noise >= 0):
        raise StudioInputError(f"sensor_noise must be a number >= 0 (m/s^2), got {sensor_noise!r}")
    if not (np.isfinite(relax) and 0 < relax < 1):
        raise StudioInputError(f"reconstruction_relax must be in (0, 1), got {reconstruction_relax!r}")
    base_weights = weights if weights is not None else DesignWeights.paper()
    rhos = np.linspace(-rho_max, rho_max, int(grid_points))
    bas = lmi.basis(basis, rho_max)
    stats: dict = {}

    measurement = (float(measurement[0]), float(measurement[1]))
    if not all(np.isfinite(measurement)):
        raise StudioInputError(f"measurement gains must be finite numbers, got {measurement!r}")
    fam1 = PlantFamily(problem, base_weights.with_modal_channel(None), eps, measurement)
    plants1 = [fam1.at(float(r)) for r in rhos]
    for r, gp in zip(rhos, plants1):
        check_stabilisable_detectable(gp, where=f"generalised plant at rho = {r:+.4f} m/s")
    check_d12(plants1[0], where="generalised plant")
    v_unit = float(problem.damper.v_max)

    def setup(family, plants):
        sc = make_scaling(plants, w_unit=G_UNIT, u_unit=v_unit, y_unit=G_UNIT)
        t = mirror_signs(family, rhos) if exploit_symmetry else None
        masks = _masks(t, bas) if t is not None else None
        keep = np.nonzero(rhos >= -1e-15)[0] if masks is not None else np.arange(rhos.size)
        scaled = [sc.apply(plants[i]) for i in keep]
        return sc, masks, keep, scaled

    # phase 1: minimise gamma on the paper's channel
    sc1, masks1, keep1, scaled1 = setup(fam1, plants1)
    coupling = _coupling(bas, rhos, keep1, masks1)
    prob1, h1 = lmi.build(scaled1, rhos[keep1], bas, rate_bound, mode="gamma", margin=margin,
                          coupling_margin=margin, bound=variable_bound, masks=masks1, coupling_points=coupling)
    res1 = _solve(prob1, {h1.gains[0][0]: 1.0}, solver, "phase1", stats, fallback, accept_inaccurate)
    if not res1.optimal:
        raise SolverError(_infeasible_message(problem, rhos, rate_bound, base_weights, eps, solver, margin, variable_bound))
    gamma_opt = h1.gains[0][0].value(res1.x)
    print(f"lpv: phase 1 gamma_opt = {gamma_opt:.6g} ({res1.iterations} iterations, {res1.solve_seconds:.2f} s)",
          file=sys.stderr)

    gamma_max = (1.0 + backoff) * gamma_opt
    modal_bounds = None
    if objective == "gamma":
        family, scaling, masks, keep, h, x = fam1, sc1, masks1, keep1, h1, res1.x
        bound_mode = "gamma"
        bvals = np.full((rhos.size, 1), gamma_opt * (1.0 + max(backoff, RECONSTRUCTION_SLACK)))
        gamma = float(bvals[0, 0])
    else:
        if (1.0 + backoff) <= (1.0 + relax) * (1.0 + 1e-3):
            raise SolverError(f"LPV synthesis (phase 2): infeasible by construction: the backed-off bound "
                              f"gamma_opt (1 + backoff) / (1 + relax) = {gamma_max / (1 + relax):.6g} is not above the "
                              f"minimum gamma_opt = {gamma_opt:.6g} (best bound found); increase the back-off "
                              f"above reconstruction_relax = {relax:g}")
        if objective == "modal":
            wm = modal_band_weight(*modal_band_hz)
            family = PlantFamily(problem, base_weights.with_modal_channel(wm).regularised(noise, base_weights.control_penalty),
                                 eps, measurement)
            plants = [family.at(float(r)) for r in rhos]
        else:
            family = PlantFamily(problem, base_weights.regularised(noise, base_weights.control_penalty), eps, measurement)
        plants = [family.at(float(r)) for r in rhos]
        scaling, masks, keep, scaled = setup(family, plants)
        coupling = _coupling(bas, rhos, keep, masks)
        pointwise = (1,)
        prob, h = lmi.build(scaled, rhos[keep], bas, rate_bound, mode="groups", margin=margin,
                            coupling_margin=margin, bound=variable_bound, masks=masks,
                            coupling_points=coupling, pointwise=pointwise)
        g1 = h.gains[0][0]
        prob.add_linear_le({g1: 1.0}, (gamma_max / (1.0 + relax)) ** 2)
        kept = rhos[keep]
        w = np.where(np.abs(kept) > 1e-15, 2.0, 1.0) if masks is not None else np.ones(kept.size)
        obj = {g: wi / w.sum() for g, wi in zip(h.gains[1], w)}
        try:
            res2 = _solve(prob, obj, solver, "phase2", stats, fallback, accept_inaccurate)
        except SolverError as exc:
            raise SolverError(f"{exc}; the phase-2 bound gamma <= {gamma_max:.6g} may be too tight: increase the back-off") from None
        if not res2.optimal:
            raise SolverError(f"LPV synthesis (phase 2, objective {objective!r}): status '{res2.status}' at "
                              f"gamma <= {gamma_max:.6g} (infeasible); increase the back-off")
        x = res2.x
        print(f"lpv: phase 2 ({objective}) done ({res2.iterations} iterations, {res2.solve_seconds:.2f} s)",
              file=sys.stderr)
        bound_mode = "groups"
        vals_kept = np.array([h.gain_values(x, i) for i in range(len(keep))])
        bvals = _mirror_values(rhos, keep, vals_kept)
        gamma = float(np.sqrt(bvals[0, 0])) * (1.0 + relax)
        modal_bounds = np.sqrt(bvals[:, 1]) * (1.0 + relax)
    X = h.X.value(x)
    Ys = [Yk.value(x) for Yk in h.Y]
    solve_seconds = sum(s["solve_seconds"] + s["setup_seconds"] for s in stats.values())

    design = LPVDesign(problem=problem, grid=rhos, rho_max=float(rho_max), rate_bound=float(rate_bound),
                       eps=float(eps), backoff=float(backoff), objective=objective, basis_name=basis,
                       weights=family.weights, gamma=gamma, gamma_opt=float(gamma_opt), X=X, Y=Ys,
                       bound_mode=bound_mode, bound_values=bvals, scaling=scaling, tau_y=1.0, tau_x=1.0,
                       symmetric=masks is not None, modal_bounds=modal_bounds, solver_stats=stats,
                       solve_seconds=solve_seconds, relax=relax if objective != "gamma" else 0.0,
                       measurement=measurement)
    design._family = family
    design.tau_y, design.tau_x = _choose_taus(design, rhos[keep])
    design.design_seconds = time.perf_counter() - t_start
    design.metadata = _metadata(__version__)
    if verify:
        design.verify(density=verify_density)
    design.design_seconds = time.perf_counter() - t_start
    return design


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


def _choose_taus(design: LPVDesign, rhos_kept) -> tuple[float, float]:
    """One ``(tau_y, tau_x)`` for the whole range: the largest needed at any design grid point
    (both rate vertices) to keep half of the best achievable Schur-complement margin."""
    tau_y, tau_x = 0.0, 0.0
    nu = design.rate_bound
    for r in rhos_kept:
        r = float(r)
        gps = design.scaled_at(r)
        Gw, Gz = design.bounds_at(r)
        Y = design.Y_at(r)
        ydots = [s * nu * sum(d * Yk for d, Yk in zip(dfk, design.Y))
                 for dfk in design._basis.derivatives(r) for s in (-1.0, 1.0)] \
            if len(design.Y) > 1 and nu > 0 else [np.zeros_like(Y)]
        q = rc.side_quadratics(gps, design.X, Y, ydots, rc.feedthrough(gps), Gw, Gz)
        try:
            ty, _ = rc.choose_tau(rc.lam_y, q, "y")
            tx, _ = rc.choose_tau(rc.lam_x, q, "x")
        except SolverError as exc:
            raise SolverError(f"at rho = {r:+.4f} m/s: {exc}") from None
        tau_y, tau_x = max(tau_y, ty), max(tau_x, tx)
    return tau_y, tau_x


def _infeasible_message(problem, rhos, rate_bound, weights, eps, solver, margin, bound) -> str:
    """Explain an infeasible phase 1, with the best bound found on a relaxed problem."""
    best = None
    try:
        fam = PlantFamily(problem, weights.with_modal_channel(None), eps)
        plants = [fam.at(float(r)) for r in rhos]
        sc = make_scaling(plants, w_unit=G_UNIT, u_unit=float(problem.damper.v_max), y_unit=G_UNIT)
        prob, h = lmi.build([sc.apply(p) for p in plants], rhos, lmi.basis("constant"), 0.0, mode="gamma",
                            margin=0.0, coupling_margin=0.0, bound=None)
        res = prob.solve({h.gains[0][0]: 1.0}, solver=solver, check=False)
        if res.optimal:
            best = h.gains[0][0].value(res.x)
    except Exception:  # the message is best effort; the infeasibility is what is reported
        best = None
    hint = (f"; the best bound found without the strictness margins and variable bounds was gamma = {best:.6g}"
            if best is not None else "; no finite bound was found even without margins and variable bounds")
    return (f"LPV synthesis: the LMIs are infeasible for rho in [{rhos.min()}, {rhos.max()}] m/s, "
            f"|rho'| <= {rate_bound} m/s^2 (margin {margin:g}, |X|, |Y| <= {bound:g} in scaled units){hint}. "
            f"The weights may be too aggressive or the plant not stabilisable over the whole range.")


def _metadata(version: str) -> dict:
    import platform

    import clarabel
    import scipy

    return {"studio_version": version, "numpy": np.__version__, "scipy": scipy.__version__,
            "clarabel": clarabel.__version__, "python": platform.python_version(),
            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
