"""Shear buildings: matrices, storey-by-storey construction, damping, modes, and the checks
that the sampled loop can simulate a structure.

``M q'' + C q' + K q = Gamma F - M Lambda x_g''`` (paper eq. 2), ``q`` relative to the ground
(table), so that the absolute accelerations are ``q'' + Lambda x_g''``. ``F`` holds one force per
damper (N), ``Gamma`` (n x n_d) maps them to the DOF.

Levels are counted from the ground: level 0 is the ground, level ``i`` is DOF ``i - 1``. A
*base-isolated* structure calls its first DOF ``base`` and the others ``floor1``, ``floor2``, ...;
a *fixed-base* one calls them ``floor1``, ``floor2``, .... A damper between levels ``i < j``
(``j = i + 1``: the ground and a floor, or two adjacent floors) has displacement ``d = q_j - q_i``
(``q_0 = 0``) and pushes DOF ``j`` by ``-F`` and DOF ``i`` by ``+F``: its column of ``Gamma`` holds
``-1`` at ``j`` and ``+1`` at ``i``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from studio.errors import StudioInputError

STRUCTURE_KINDS = ("base-isolated", "fixed-base")
#: Largest ``|lambda| h`` of the structure's state matrix the fixed-step RK4 integrator may take
#: (``h`` the substep): at 0.8 a lightly damped mode loses about ``0.8^5 / 144 = 0.23 %`` of
#: critical damping to the integrator per unit of its own damping and its period is off by
#: ``0.8^4 / 120 = 0.34 %``; the limit of stability is 2.8.
RK4_MAX_LAMBDA_H = 0.8


def level_names(n_dof: int, kind: str = "base-isolated") -> tuple[str, ...]:
    """Names of the DOF, bottom up: ``base, floor1, ...`` (base-isolated) or ``floor1, ...``."""
    if kind == "base-isolated":
        return ("base",) + tuple(f"floor{i}" for i in range(1, n_dof))
    return tuple(f"floor{i}" for i in range(1, n_dof + 1))


def story_names(n_dof: int, kind: str = "base-isolated") -> tuple[str, ...]:
    """Names of the drifts (each level relative to the one below), bottom up: ``base, story1,
    ...`` (base-isolated: the isolation layer, then the stories above it) or ``story1, ...``."""
    if kind == "base-isolated":
        return ("base",) + tuple(f"story{i}" for i in range(1, n_dof))
    return tuple(f"story{i}" for i in range(1, n_dof + 1))


def damper_column(between: tuple[int, int], n_dof: int) -> np.ndarray:
    """The column of ``Gamma`` of a damper between levels ``(i, j)``, ``0 <= i < j <= n``."""
    i, j = between
    g = np.zeros(n_dof)
    g[j - 1] = -1.0
    if i > 0:
        g[i - 1] = 1.0
    return g


def chain_stiffness(k) -> np.ndarray:
    """Stiffness matrix of a shear-building chain from story stiffnesses (N/m), bottom up (the
    first connects DOF 0 to the ground)."""
    k = np.asarray(k, dtype=float).reshape(-1)
    n = k.size
    K = np.zeros((n, n))
    for i in range(n):
        K[i, i] += k[i]
        if i > 0:
            K[i - 1, i - 1] += k[i]
            K[i - 1, i] -= k[i]
            K[i, i - 1] -= k[i]
    return K


def story_stiffnesses(K: np.ndarray) -> np.ndarray | None:
    """Story stiffnesses ``k`` of a shear-building chain (``K[i,i+1] = -k[i+1]``, ``K[i,i] = k[i] +
    k[i+1]``, last ``K[n-1,n-1] = k[n-1]``), or ``None`` if ``K`` is not one."""
    n = K.shape[0]
    k = np.empty(n)
    for i in range(1, n):
        k[i] = -K[i - 1, i]
    k[0] = K[0, 0] - (k[1] if n > 1 else 0.0)
    if np.any(k <= 0):
        return None
    rebuilt = chain_stiffness(k)
    return k if np.allclose(rebuilt, K, rtol=1e-12, atol=1e-12 * np.abs(K).max()) else None


def modal_damping(M, K, ratios) -> np.ndarray:
    """The damping matrix (N s/m) with damping ratio ``ratios[i]`` in mode ``i`` (one ratio for
    every mode, or one per mode): ``C = M Phi diag(2 zeta_i omega_i) Phi^T M`` with the
    mass-normalised mode shapes ``Phi``."""
    M, K = np.asarray(M, float), np.asarray(K, float)
    w2, phi = _generalised_eigh(K, M)
    z = np.broadcast_to(np.asarray(ratios, dtype=float), w2.shape)
    if np.any(z < 0) or np.any(z >= 1):
        raise StudioInputError(f"modal damping ratios must be in [0, 1), got {np.asarray(ratios).tolist()}")
    C = M @ phi @ np.diag(2.0 * z * np.sqrt(w2)) @ phi.T @ M
    return 0.5 * (C + C.T)


@dataclass(frozen=True)
class StructureSpec:
    """Shear-building matrices in SI units (kg, N s/m, N/m), the damper map ``Gamma`` (n x n_d,
    one column per damper) and the ground influence ``Lambda``; ``kind`` names the levels."""

    mass: np.ndarray
    damping: np.ndarray
    stiffness: np.ndarray
    damper_location: np.ndarray
    ground_influence: np.ndarray
    kind: str = "base-isolated"

    @property
    def n_dof(self) -> int:
        return self.mass.shape[0]

    @property
    def n_dampers(self) -> int:
        return self.damper_location.shape[1]

    @property
    def levels(self) -> tuple[str, ...]:
        """DOF names bottom up (:func:`level_names`)."""
        return level_names(self.n_dof, self.kind)

    @property
    def stories(self) -> tuple[str, ...]:
        """Drift names bottom up (:func:`story_names`)."""
        return story_names(self.n_dof, self.kind)


def validate_structure(mass, damping, stiffness, gamma, lam, where: str = "structure",
                       kind: str = "base-isolated") -> StructureSpec:
    """Check shapes, symmetry and definiteness of M, C, K; ``gamma`` is one column (n) or one
    column per damper (n x n_d). Returns a :class:`StructureSpec`."""
    m, c, k = (np.asarray(a, dtype=float) for a in (mass, damping, stiffness))
    if kind not in STRUCTURE_KINDS:
        raise StudioInputError(f"{where}: field 'kind' is {kind!r}; known: {', '.join(STRUCTURE_KINDS)}")
    n = m.shape[0] if m.ndim == 2 else -1
    for name, a in (("mass_kg", m), ("damping_n_s_m", c), ("stiffness_n_m", k)):
        if a.ndim != 2 or a.shape[0] != a.shape[1]:
            raise StudioInputError(f"{where}: field '{name}' must be a square matrix, got shape {a.shape}")
        if a.shape[0] != n:
            raise StudioInputError(f"{where}: field '{name}' is {a.shape[0]}x{a.shape[0]}, mass_kg is {n}x{n}")
        if not np.all(np.isfinite(a)):
            raise StudioInputError(f"{where}: field '{name}' contains NaN or inf")
        if not np.allclose(a, a.T, rtol=1e-9, atol=1e-12 * max(1.0, np.abs(a).max())):
            raise StudioInputError(f"{where}: field '{name}' is not symmetric")
    if np.linalg.eigvalsh(m).min() <= 0:
        raise StudioInputError(f"{where}: field 'mass_kg' is not positive definite (eigenvalues {np.linalg.eigvalsh(m)})")
    if np.linalg.eigvalsh(k).min() <= 0:
        raise StudioInputError(f"{where}: field 'stiffness_n_m' is not positive definite (eigenvalues {np.linalg.eigvalsh(k)})")
    if np.linalg.eigvalsh(c).min() < -1e-9 * np.abs(c).max():
        raise StudioInputError(f"{where}: field 'damping_n_s_m' is not positive semi-definite")
    if np.linalg.cond(m) > 1e12:
        raise StudioInputError(f"{where}: field 'mass_kg' is singular to working precision (condition number "
                               f"{np.linalg.cond(m):.3g})")
    with np.errstate(all="ignore"):
        dyn = np.linalg.solve(m, np.hstack([k, c]))
    if not np.all(np.isfinite(dyn)) or np.abs(dyn).max() > 1e300:
        raise StudioInputError(f"{where}: M^-1 K and M^-1 C overflow: mass_kg is far too small for stiffness_n_m "
                               "and damping_n_s_m (check the units)")
    g = np.asarray(gamma, dtype=float)
    g = g.reshape(-1, 1) if g.ndim == 1 else g
    l = np.asarray(lam, dtype=float).reshape(-1)
    if g.ndim != 2 or g.shape[0] != n or g.shape[1] < 1:
        raise StudioInputError(f"{where}: field 'damper_location' has {g.shape[0] if g.ndim == 2 else g.size} "
                               f"entries, expected {n}")
    if l.shape != (n,):
        raise StudioInputError(f"{where}: field 'ground_influence' has {l.size} entries, expected {n}")
    for name, a in (("damper_location", g), ("ground_influence", l)):
        if not np.all(np.isfinite(a)):
            raise StudioInputError(f"{where}: field '{name}' contains NaN or inf")
    for j in range(g.shape[1]):
        if not np.any(g[:, j] != 0):
            raise StudioInputError(f"{where}: damper {j + 1} acts on no DOF (its damper_location column is zero)")
    return StructureSpec(m, c, k, g, l, kind)


@dataclass(frozen=True)
class ModalResult:
    """Natural frequencies (Hz, ascending), damping ratios (-) and mass-normalised mode shapes."""

    frequencies_hz: np.ndarray
    damping_ratios: np.ndarray
    mode_shapes: np.ndarray
    undamped_frequencies_hz: np.ndarray


@dataclass(frozen=True)
class LoopResolution:
    """How well the sampled loop resolves a structure: its fastest mode against the Nyquist
    frequency, and the largest ``|lambda| h`` of its state matrix against the RK4 limit
    :data:`RK4_MAX_LAMBDA_H` (``h = 1 / (sample_rate_hz * substeps)``)."""

    highest_mode_hz: float
    nyquist_hz: float
    max_rate_1_s: float
    substep_s: float
    lambda_h: float
    min_substeps: int
    min_sample_rate_hz: float

    @property
    def ok(self) -> bool:
        return self.highest_mode_hz < self.nyquist_hz and self.lambda_h <= RK4_MAX_LAMBDA_H

    def as_dict(self) -> dict:
        return {"highest_mode_hz": self.highest_mode_hz, "nyquist_hz": self.nyquist_hz,
                "max_rate_1_s": self.max_rate_1_s, "substep_s": self.substep_s, "lambda_h": self.lambda_h,
                "lambda_h_limit": RK4_MAX_LAMBDA_H, "min_substeps": self.min_substeps,
                "min_sample_rate_hz": self.min_sample_rate_hz, "ok": self.ok}


@dataclass(frozen=True)
class ShearBuilding:
    """A linear n-DOF structure with its dampers acting through ``Gamma``.

    Attributes are SI: ``M`` (kg), ``C`` (N s/m), ``K`` (N/m); ``Gamma`` (n x n_d) maps the
    damper forces (N) to generalised forces (a single column may be given as a vector),
    ``Lambda`` the ground acceleration to each DOF; ``kind`` names the levels.
    """

    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    Gamma: np.ndarray
    Lambda: np.ndarray
    kind: str = "base-isolated"

    def __post_init__(self):
        spec = validate_structure(self.M, self.C, self.K, self.Gamma, self.Lambda, kind=self.kind)
        for name, src in (("M", spec.mass), ("C", spec.damping), ("K", spec.stiffness), ("Gamma", spec.damper_location),
                          ("Lambda", spec.ground_influence)):
            object.__setattr__(self, name, src)

    @classmethod
    def from_spec(cls, spec: StructureSpec) -> "ShearBuilding":
        return cls(spec.mass, spec.damping, spec.stiffness, spec.damper_location, spec.ground_influence, spec.kind)

    @property
    def n_dof(self) -> int:
        return self.M.shape[0]

    @property
    def n_dampers(self) -> int:
        return self.Gamma.shape[1]

    @property
    def levels(self) -> tuple[str, ...]:
        return level_names(self.n_dof, self.kind)

    @property
    def damper_selector(self) -> np.ndarray:
        """``E`` (n_d x n) with the damper displacements ``d = E q`` (``E = -Gamma^T``)."""
        return -self.Gamma.T

    def state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``xi' = A xi + B_F F + B_w x_g''`` with ``xi = [q, q']`` (paper eq. 3); ``B_F`` has one
        column per damper.

        ``B_w = [0; -Lambda]``: ``M^-1 (M Lambda) = Lambda``, so eq. (6)'s ``-M^-1 Lambda`` is a
        misprint for the ``-Lambda`` of eqs. (3) and (5).
        """
        n = self.n_dof
        Minv = np.linalg.inv(self.M)
        A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ self.K, -Minv @ self.C]])
        B_F = np.vstack([np.zeros((n, self.n_dampers)), Minv @ self.Gamma])
        B_w = np.concatenate([np.zeros(n), -self.Lambda]).reshape(-1, 1)
        return A, B_F, B_w

    def modal(self) -> ModalResult:
        """Modal analysis: undamped frequencies from ``K phi = w^2 M phi``; damped frequencies
        and damping ratios from the eigenvalues of the state matrix (valid for any C)."""
        w2, phi = _generalised_eigh(self.K, self.M)
        f_undamped = np.sqrt(w2) / (2 * np.pi)
        A, _, _ = self.state_space()
        lam = np.linalg.eigvals(A)
        lam = lam[np.imag(lam) > 0]
        wn = np.abs(lam)
        order = np.argsort(wn)
        wn, lam = wn[order], lam[order]
        zeta = -np.real(lam) / wn
        if wn.size != self.n_dof:  # overdamped modes: report undamped frequencies, zeta >= 1
            return ModalResult(f_undamped, np.full(self.n_dof, np.nan), phi, f_undamped)
        return ModalResult(wn / (2 * np.pi), zeta, phi, f_undamped)

    def loop_resolution(self, sample_rate_hz: float, substeps: int) -> LoopResolution:
        """The structure against a loop sampled at ``sample_rate_hz`` and integrated with
        ``substeps`` RK4 steps per sample (see :class:`LoopResolution`)."""
        A, _, _ = self.state_space()
        rate = float(np.max(np.abs(np.linalg.eigvals(A))))
        modes = self.modal()
        f_max = float(max(np.max(modes.frequencies_hz), np.max(modes.undamped_frequencies_hz)))
        h = 1.0 / (sample_rate_hz * substeps)
        return LoopResolution(f_max, 0.5 * sample_rate_hz, rate, h, rate * h,
                              max(1, math.ceil(rate / (sample_rate_hz * RK4_MAX_LAMBDA_H))), 2.0 * f_max)


def check_loop_resolution(structure: StructureSpec | ShearBuilding, sample_rate_hz: float, substeps: int,
                          where: str = "problem") -> LoopResolution:
    """Raise :class:`StudioInputError` if the loop cannot simulate the structure: a mode at or
    above the Nyquist frequency (the sampled sensors and the controller cannot resolve it), or
    a state-matrix eigenvalue too fast for the RK4 substep (``|lambda| h`` above
    :data:`RK4_MAX_LAMBDA_H`). The message says what to raise."""
    sb = structure if isinstance(structure, ShearBuilding) else ShearBuilding.from_spec(structure)
    r = sb.loop_resolution(sample_rate_hz, substeps)
    if not (np.isfinite(r.highest_mode_hz) and np.isfinite(r.max_rate_1_s)):
        raise StudioInputError(f"{where}: the structure's natural frequencies are not finite")
    if r.highest_mode_hz >= r.nyquist_hz:
        raise StudioInputError(
            f"{where}: the highest natural frequency, {r.highest_mode_hz:.4g} Hz, is above the Nyquist frequency "
            f"{r.nyquist_hz:g} Hz of the {sample_rate_hz:g} Hz loop: the sampled sensors and controller cannot "
            f"resolve it; raise [sensors] sample_rate_hz above {r.min_sample_rate_hz:.4g} Hz (or check the units: "
            "mass_kg in kg, stiffness_n_m in N/m)")
    if r.lambda_h > RK4_MAX_LAMBDA_H:
        raise StudioInputError(
            f"{where}: RK4 with {substeps} substep(s) per {1e3 / sample_rate_hz:g} ms sample cannot resolve the "
            f"structure's fastest eigenvalue, |lambda| = {r.max_rate_1_s:.4g} 1/s (|lambda| h = {r.lambda_h:.3g} > "
            f"{RK4_MAX_LAMBDA_H}); set [simulation] substeps >= {r.min_substeps}")
    return r


def _generalised_eigh(K: np.ndarray, M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    L = np.linalg.cholesky(M)
    Linv = np.linalg.inv(L)
    w2, v = np.linalg.eigh(Linv @ K @ Linv.T)
    phi = Linv.T @ v
    return w2, phi


def rayleigh_coefficients(M, K, zeta: float = 0.01, modes: tuple[int, int] = (0, 1)) -> tuple[float, float]:
    """``(a0, a1)`` of ``C = a0 M + a1 K`` giving damping ratio ``zeta`` at two modes (0-based).

    For the paper's M, K, 1 % at the first two modes gives a0 = 0.1893 1/s and a1 = 0.000421 s.
    """
    if not 0 <= zeta < 1:
        raise StudioInputError(f"damping ratio must be in [0, 1), got {zeta}")
    w2, _ = _generalised_eigh(np.asarray(K, float), np.asarray(M, float))
    i, j = modes
    if not (0 <= i < w2.size and 0 <= j < w2.size and i != j):
        raise StudioInputError(f"modes {modes} must be two different indices below {w2.size}")
    wi, wj = np.sqrt(w2[i]), np.sqrt(w2[j])
    a0 = 2 * zeta * wi * wj / (wi + wj)
    a1 = 2 * zeta / (wi + wj)
    return float(a0), float(a1)


def rayleigh_damping(M, K, zeta: float = 0.01, modes: tuple[int, int] = (0, 1)) -> np.ndarray:
    """The Rayleigh damping matrix ``a0 M + a1 K`` (N s/m)."""
    a0, a1 = rayleigh_coefficients(M, K, zeta, modes)
    return a0 * np.asarray(M, float) + a1 * np.asarray(K, float)
