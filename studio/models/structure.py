"""Shear building from M, C, K: state space, modal analysis, Rayleigh damping.

``M q'' + C q' + K q = Gamma F - M Lambda x_g''`` (paper eq. 2), ``q`` relative to the ground
(table), so that the absolute accelerations are ``q'' + Lambda x_g''``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from studio.errors import StudioInputError


@dataclass(frozen=True)
class StructureSpec:
    """Shear-building matrices in SI units (kg, N s/m, N/m) and the input maps Gamma, Lambda."""

    mass: np.ndarray
    damping: np.ndarray
    stiffness: np.ndarray
    damper_location: np.ndarray
    ground_influence: np.ndarray


def validate_structure(mass, damping, stiffness, gamma, lam, where: str = "structure") -> StructureSpec:
    """Check shapes, symmetry and definiteness of M, C, K; returns a :class:`StructureSpec`."""
    m, c, k = (np.asarray(a, dtype=float) for a in (mass, damping, stiffness))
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
    g, l = (np.asarray(a, dtype=float).reshape(-1) for a in (gamma, lam))
    for name, a in (("damper_location", g), ("ground_influence", l)):
        if a.shape != (n,):
            raise StudioInputError(f"{where}: field '{name}' has {a.size} entries, expected {n}")
        if not np.all(np.isfinite(a)):
            raise StudioInputError(f"{where}: field '{name}' contains NaN or inf")
    return StructureSpec(m, c, k, g, l)


@dataclass(frozen=True)
class ModalResult:
    """Natural frequencies (Hz, ascending), damping ratios (-) and mass-normalised mode shapes."""

    frequencies_hz: np.ndarray
    damping_ratios: np.ndarray
    mode_shapes: np.ndarray
    undamped_frequencies_hz: np.ndarray


@dataclass(frozen=True)
class ShearBuilding:
    """A linear n-DOF structure with one damper acting through ``Gamma``.

    Attributes are SI: ``M`` (kg), ``C`` (N s/m), ``K`` (N/m); ``Gamma`` maps the damper force
    (N) to generalised forces, ``Lambda`` the ground acceleration to each DOF.
    """

    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    Gamma: np.ndarray
    Lambda: np.ndarray

    def __post_init__(self):
        spec = validate_structure(self.M, self.C, self.K, self.Gamma, self.Lambda)
        for name in ("M", "C", "K", "Gamma", "Lambda"):
            src = {"M": spec.mass, "C": spec.damping, "K": spec.stiffness, "Gamma": spec.damper_location,
                   "Lambda": spec.ground_influence}[name]
            object.__setattr__(self, name, src)

    @classmethod
    def from_spec(cls, spec: StructureSpec) -> "ShearBuilding":
        return cls(spec.mass, spec.damping, spec.stiffness, spec.damper_location, spec.ground_influence)

    @property
    def n_dof(self) -> int:
        return self.M.shape[0]

    @property
    def damper_selector(self) -> np.ndarray:
        """Row vector ``e`` with damper displacement ``d = e q`` (``e = -Gamma^T``)."""
        return -self.Gamma.reshape(1, -1)

    def state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``xi' = A xi + B_F F + B_w x_g''`` with ``xi = [q, q']`` (paper eq. 3).

        ``B_w = [0; -Lambda]``: ``M^-1 (M Lambda) = Lambda``, so eq. (6)'s ``-M^-1 Lambda`` is a
        misprint for the ``-Lambda`` of eqs. (3) and (5).
        """
        n = self.n_dof
        Minv = np.linalg.inv(self.M)
        A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ self.K, -Minv @ self.C]])
        B_F = np.concatenate([np.zeros(n), Minv @ self.Gamma]).reshape(-1, 1)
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
