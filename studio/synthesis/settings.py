"""The options of an LPV design in one validated, frozen dataclass, and the named designs.

Two designs have names (``studio design lpv --design NAME``, ``--controller NAME``):

* ``lpv`` (:meth:`LPVSettings.default`), the studio's design: a grid graded towards
  ``rho = 0``, the sampled loop (sensor filter and hold) in the design model, a per-point
  modal-band objective at a backed-off ``gamma``, then a conditioning stage;
* ``lpv_paper`` (:meth:`LPVSettings.paper`), the paper's procedure taken literally: the paper's
  weights on the plant alone, ``Y(rho) = Y0 + rho Y1``, ``gamma`` as the only objective, a
  uniform grid. The studio adds only what any LMI design needs (scaling, the back-off and
  conditioning stage, verification).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from studio.errors import StudioInputError

OBJECTIVES = ("modal", "gamma")
BALANCINGS = ("state", "system")
GRID_SPACINGS = ("graded", "uniform")
BASES = ("affine", "abs", "constant", "quadratic")
HOLDS = ("filter", "pade", "none")
SOLVERS = ("CLARABEL", "SCS")
NAMES = ("lpv", "lpv_paper")


@dataclass(frozen=True)
class LPVSettings:
    """Every option of :func:`studio.synthesis.design_lpv` (SI units).

    Attributes
    ----------
    name : str
        The design's name in tables and files.
    grid_points : int
        Design grid points over ``[-rho_max, rho_max]`` (odd numbers put a point at 0).
    grid_spacing : {"graded", "uniform"}
        ``"graded"``: uniform in ``log(1 + |rho|/eps)``, so that the Coulomb secant
        ``f_a/(|rho| + eps)`` changes by the same factor over every interval (spacing 4 mm/s next
        to 0, 85 mm/s at the ends for the paper's 21 points); ``"uniform"``: equal spacing.
    rho_max : float
        Range of the scheduling parameter (base velocity), m/s.
    rate_bound : float
        Design bound on ``|rho'|`` (m/s^2).
    eps : float or None
        Quasi-LPV ``sign(rho)/rho -> 1/(|rho| + eps)`` (m/s); ``None``: the plant model's default.
    basis : {"abs", "affine", "constant", "quadratic"}
        Basis of ``Y(rho)``.
    objective : {"modal", "gamma"}
        Second objective at the backed-off ``gamma``: per-point modal-band bounds, or none.
    backoff : float
        ``gamma <= (1 + backoff) gamma_opt`` in the later stages.
    conditioning_backoff : float
        The conditioning stage lets the second objective's bounds rise by this fraction.
    conditioning_level : float
        The conditioning stage keeps ``X, Y(rho) <= level I`` with ``level`` this many times the
        largest eigenvalue of the second stage's ``X`` and ``Y``.
    level_weight : float
        Weight of ``level`` (the bound on ``X`` and ``Y``) beside the mean modal bound in the
        second stage: without it the optimum lies at ``X, Y -> infinity``.
    sensor_noise : float
        Measurement noise of the second objective (m/s^2 on the filtered ``y`` per m/s^2 of
        ground acceleration). It sets how fast the controller's estimate of the filtered
        measurement is (its fastest pole).
    modal_penalty : float
        Price of the voltage in the modal group (per V, in the units of ``z``).
    static_control_weight : bool
        Replace ``W_u(s)`` by its peak gain in the later stages: ``||W_u u|| <= ||W_u||_inf ||u||``,
        so a bound with the constant weight implies the paper's, and the weight's state (which the
        LMIs leave free, and which becomes a fast controller pole) disappears.
    modal_band_hz : tuple or None
        Band-pass corners of the modal channel ``W_m``; ``None``: ``W_m = 1`` (the
        transmissibility itself).
    sampled_loop : bool
        Put the sensor filter and the hold into the design model.
    hold : {"filter", "pade", "none"}
        Model of the zero-order hold (see :class:`studio.synthesis.weights.SampledLoop`).
    solver : {"CLARABEL", "SCS"}
    balancing : {"system", "state"}
        State scaling before the solve: ``"system"`` balances the state rows and columns of
        ``[A B; C 0]`` over the grid (:func:`studio.synthesis.scaling.system_balancing`),
        ``"state"`` only ``A`` (Osborne), as the first version did.
    exploit_symmetry : bool
        Use the mirror symmetry ``rho -> -rho`` when the problem has it.
    margin : float
        Strictness margin of the LMIs (relative).
    variable_bound : float
        Safety box ``X, Y <= variable_bound I`` of the first two stages (scaled units); the design
        reports how far its solution stays from it.
    reconstruction_relax : float
        The controller is rebuilt at bounds ``1 + relax`` times those solved for.
    pole_limit_fraction : float
        Limit of the controller's fastest pole as a fraction of the Nyquist frequency.
    verify_density : int
        Frozen-point checks per design-grid interval.
    """

    name: str = "lpv"
    grid_points: int = 21
    grid_spacing: str = "graded"
    rho_max: float = 0.3
    rate_bound: float = 5.0
    eps: float | None = None
    basis: str = "abs"
    objective: str = "modal"
    backoff: float = 0.2
    conditioning_backoff: float = 0.1
    conditioning_level: float = 8.0
    level_weight: float = 1e-4
    sensor_noise: float = 0.5
    modal_penalty: float = 0.1
    static_control_weight: bool = True
    modal_band_hz: tuple[float, float] | None = None
    sampled_loop: bool = True
    hold: str = "filter"
    solver: str = "CLARABEL"
    balancing: str = "system"
    exploit_symmetry: bool = True
    margin: float = 1e-7
    variable_bound: float = 1e6
    reconstruction_relax: float = 0.05
    pole_limit_fraction: float = 0.2
    verify_density: int = 10

    def __post_init__(self):
        self.validate()

    @classmethod
    def default(cls) -> LPVSettings:
        """The studio's design (``lpv``)."""
        return cls()

    @classmethod
    def paper(cls) -> LPVSettings:
        """The paper's literal procedure (``lpv_paper``)."""
        return cls(name="lpv_paper", grid_spacing="uniform", basis="affine", objective="gamma",
                   sampled_loop=False, static_control_weight=False, sensor_noise=0.0, modal_penalty=0.0)

    @classmethod
    def named(cls, name: str) -> LPVSettings:
        if name == "lpv":
            return cls.default()
        if name == "lpv_paper":
            return cls.paper()
        raise StudioInputError(f"unknown LPV design {name!r}; known: {', '.join(NAMES)}")

    def replace(self, **changes) -> LPVSettings:
        unknown = sorted(set(changes) - {f.name for f in dataclasses.fields(self)})
        if unknown:
            raise StudioInputError(f"unknown LPV design option(s): {', '.join(unknown)}")
        return dataclasses.replace(self, **changes)

    def validate(self) -> None:
        """Raise :class:`StudioInputError` naming the first bad field."""
        g = self.grid_points
        if isinstance(g, bool) or not isinstance(g, (int, np.integer)) or g < 2:
            raise StudioInputError(f"grid_points must be an integer >= 2, got {g!r}")
        for name, lo, hi in (("rho_max", 0.0, np.inf), ("backoff", -1e-300, 10.0),
                             ("conditioning_backoff", -1e-300, 10.0), ("conditioning_level", 1.0, 1e6),
                             ("rate_bound", -1e-300, np.inf), ("sensor_noise", -1e-300, np.inf),
                             ("modal_penalty", -1e-300, np.inf), ("level_weight", -1e-300, np.inf),
                             ("margin", -1e-300, 1.0), ("variable_bound", 0.0, np.inf),
                             ("pole_limit_fraction", 0.0, 1.0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating)) or not np.isfinite(v) \
                    or not lo < v <= hi:
                raise StudioInputError(f"LPV design option {name} = {v!r} is out of range ({max(lo, 0.0):g}, {hi:g}]")
        if self.eps is not None and not (isinstance(self.eps, (int, float)) and np.isfinite(self.eps) and self.eps > 0):
            raise StudioInputError(f"eps must be a positive number (m/s), got {self.eps!r}")
        if not (isinstance(self.reconstruction_relax, (int, float)) and 0 < self.reconstruction_relax < 1):
            raise StudioInputError(f"reconstruction_relax must be in (0, 1), got {self.reconstruction_relax!r}")
        for name, allowed in (("balancing", BALANCINGS), ("objective", OBJECTIVES), ("grid_spacing", GRID_SPACINGS), ("basis", BASES),
                              ("hold", HOLDS), ("solver", SOLVERS)):
            if getattr(self, name) not in allowed:
                raise StudioInputError(f"unknown {name} {getattr(self, name)!r}; known: {', '.join(allowed)}")
        if self.modal_band_hz is not None:
            lo, hi = self.modal_band_hz
            if not (0 < lo < hi and np.isfinite(hi)):
                raise StudioInputError(f"modal_band_hz must satisfy 0 < f_lo < f_hi, got {self.modal_band_hz!r}")
        if not isinstance(self.verify_density, (int, np.integer)) or self.verify_density < 2:
            raise StudioInputError(f"verify_density must be an integer >= 2, got {self.verify_density!r}")

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["modal_band_hz"] = list(self.modal_band_hz) if self.modal_band_hz is not None else None
        return d

    @classmethod
    def from_dict(cls, d: dict) -> LPVSettings:
        d = dict(d)
        if d.get("modal_band_hz") is not None:
            d["modal_band_hz"] = tuple(float(x) for x in d["modal_band_hz"])
        known = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in known})


def design_grid(settings: LPVSettings, eps: float) -> np.ndarray:
    """The design grid of ``settings`` (m/s), symmetric, increasing; contains 0 for odd sizes."""
    n, r = int(settings.grid_points), float(settings.rho_max)
    if settings.grid_spacing == "uniform":
        return np.linspace(-r, r, n)
    # uniform in u = log(1 + |rho|/eps) on each side
    half = n // 2
    u = np.linspace(0.0, np.log1p(r / eps), half + 1)
    pos = eps * np.expm1(u)
    pos[-1] = r
    if n % 2:
        return np.concatenate([-pos[:0:-1], pos])
    # even count: no point at 0; mirror the positive points, dropping 0
    return np.concatenate([-pos[:0:-1], pos[1:]])
