"""Scaling of generalised plants before the SDP solve, and its undoing on the controller.

Physical variables are ``x = T xs``, ``w = Sw ws``, ``u = Su us``, ``z = Sz zs``,
``y = Sy ys`` with diagonal ``T, Sw, Su, Sz, Sy``. The state scaling is one Osborne-style
diagonal balancing of ``sum_i |A(rho_i)|`` over the whole grid (a single ``T`` for every grid
point keeps ``X`` and ``Y(rho)`` in one coordinate system); the input/output scaling is given
in engineering units (for the paper's plant: ``u`` in units of ``v_max = 8 V``, ``w`` and ``y``
in ``g``, and ``z`` scaled like ``w`` so that the H-infinity bounds keep their values).

The controller designed on the scaled plant maps ``ys -> us``; in physical units
``BK -> BK Sy^-1``, ``CK -> Su CK``, ``DK -> Su DK Sy^-1`` (its own state needs no change).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import matrix_balance


@dataclass(frozen=True)
class Scaling:
    state: np.ndarray
    w: np.ndarray
    u: np.ndarray
    z: np.ndarray
    y: np.ndarray

    def apply(self, gp):
        return gp.scaled(self.state, self.w, self.u, self.z, self.y)

    def controller_to_physical(self, AK, BK, CK, DK):
        Syi = np.diag(1.0 / self.y)
        Su = np.diag(self.u)
        return AK, BK @ Syi, Su @ CK, Su @ DK @ Syi

    def to_dict(self) -> dict:
        return {k: getattr(self, k).tolist() for k in ("state", "w", "u", "z", "y")}

    @classmethod
    def from_dict(cls, d: dict) -> Scaling:
        return cls(*(np.asarray(d[k], dtype=float) for k in ("state", "w", "u", "z", "y")))


def osborne_state_scaling(A_list) -> np.ndarray:
    """Diagonal state scaling (powers of two) that balances ``sum_i |A_i|`` in Osborne's sense."""
    S = sum(np.abs(np.asarray(A, dtype=float)) for A in A_list)
    S = S + np.eye(S.shape[0]) * 1e-300
    _, (scale, _) = matrix_balance(S, permute=False, separate=True)
    return np.asarray(scale, dtype=float)


def identity(gp) -> Scaling:
    return Scaling(np.ones(gp.n), np.ones(gp.nw), np.ones(gp.nu), np.ones(gp.nz), np.ones(gp.ny))


def make_scaling(plants, w_unit: float = 1.0, u_unit: float = 1.0, y_unit: float = 1.0,
                 balance: bool | str = True) -> Scaling:
    """Scaling for a list of generalised plants over a grid (same dimensions).

    ``balance``: ``True`` or ``"state"`` balances ``sum |A_i|`` (Osborne), ``"system"`` the
    state rows and columns of ``[A B; C 0]`` in the scaled input/output units
    (:func:`system_balancing`), ``False`` none.
    """
    gp = plants[0]
    io = Scaling(np.ones(gp.n), np.full(gp.nw, float(w_unit)), np.full(gp.nu, float(u_unit)),
                 np.full(gp.nz, float(w_unit)), np.full(gp.ny, float(y_unit)))
    if balance == "system":
        state = system_balancing([io.apply(p) for p in plants])
    elif balance:
        state = osborne_state_scaling([p.A for p in plants])
    else:
        state = np.ones(gp.n)
    return Scaling(state, io.w, io.u, io.z, io.y)


def system_balancing(plants, iterations: int = 60) -> np.ndarray:
    """Diagonal state scaling (powers of two) that balances the state rows and columns of
    ``[sum |A_i|, sum |B_i|; sum |C_i|, 0]`` (Osborne's iteration on the states only, the
    inputs and outputs kept in their units, as MATLAB's ``ssbal`` does).

    Balancing ``A`` alone ignores how strongly each state is driven and seen: for plants with
    slow (integrator-like) weights it leaves a state scaled by 1e5 against the rest, and the
    LMIs in those coordinates end in solver breakdowns (``tests/test_synthesis_lti.py``).
    """
    A = sum(np.abs(np.asarray(p.A, dtype=float)) for p in plants)
    B = sum(np.abs(np.hstack([p.B1, p.B2])) for p in plants)
    C = sum(np.abs(np.vstack([p.C1, p.C2])) for p in plants)
    n = A.shape[0]
    d = np.ones(n)
    off = A - np.diag(np.diag(A))
    for _ in range(iterations):
        changed = False
        for i in range(n):
            r = (off[i] * d / d[i]).sum() + B[i].sum() / d[i]
            c = (off[:, i] * d[i] / d).sum() + C[:, i].sum() * d[i]
            if r <= 0 or c <= 0:
                continue
            f = 2.0 ** np.round(0.5 * np.log2(r / c))
            if f != 1.0:
                d[i] *= f
                changed = True
        if not changed:
            break
    return d
