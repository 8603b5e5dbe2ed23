"""Explicit controller reconstruction from the synthesis solution ``X``, ``Y(rho)`` and the bounds.

Notation (continuous time, ``D22 = 0``): plant ``(A, B1, B2, C1, D11, D12, C2, D21)``,
controller ``xK' = AK xK + BK y``, ``u = CK xK + DK y``. The bounded-real lemma with the
closed-loop Lyapunov matrix ``P = [[X, N], [N^T, *]]``, ``P^-1 = [[Y, M], [M^T, *]]`` is
transformed by the congruence ``Pi1 = [[Y, I], [M^T, 0]]`` (``P Pi1 = Pi2 = [[I, X], [0, N^T]]``)
into an LMI affine in the transformed controller variables

    C^ = DK C2 Y + CK M^T,   B^ = X B2 DK + N BK,
    A^ = X (A + B2 DK C2) Y + X B2 CK M^T + N BK C2 Y + N AK M^T - (X Y' + N M'^T)

(``'`` = time derivative). Its blocks, rows ``[Y-side, X-side, w, z]``, are

    L11 = A Y + B2 C^ + (.)^T - Y'          L21 = A^ + (A + B2 DK C2)^T
    L22 = X A + B^ C2 + (.)^T + X'          L31 = (B1 + B2 DK D21)^T,   L32 = (X B1 + B^ D21)^T
    L41 = C1 Y + D12 C^,   L42 = C1 + D12 DK C2,   L43 = D11 + D12 DK D21,
    L33 = -Gw,   L44 = -Gz.

With ``X`` constant take ``N = I`` and ``M^T = I - X Y(rho)``: then ``X Y' + N M'^T = 0``, the
rate terms drop out of ``A^``, and inverting the change of variables gives

    DK = DK,   CK = (C^ - DK C2 Y) M^-T,   BK = B^ - X B2 DK,
    AK = (A^ - X (A - B2 DK C2) Y - X B2 C^ - B^ C2 Y) M^-T,

a controller that needs ``rho`` but not ``rho'`` (``docs/synthesis.md`` has the derivation).

Choosing the transformed variables explicitly
---------------------------------------------
``A^`` is a free off-diagonal block: with ``Q = [[L33, L43^T], [L43, L44]]``,
``A^ = -(A + B2 DK C2)^T + [L32^T L42^T] Q^-1 [L31; L41]`` makes the Schur complement of ``Q``
block diagonal, so the full LMI holds iff ``Q < 0`` and the two Schur complements

    f_Y(C^) = L11 - [L31^T L41^T] Q^-1 [L31; L41] < 0,   f_X(B^) = L22 - [L32^T L42^T] Q^-1 [L32; L42] < 0

hold. ``f_Y`` is a matrix quadratic ``F0 + C^T G + G^T C^ + C^T R C^`` (``R >= 0``), and ``Y'``
enters only ``F0``. The family ``C^(tau) = -(R + I/tau)^-1 G`` makes ``f_Y`` decrease
monotonically (in the matrix order) in ``tau`` towards its infimum, and it does not depend on
``Y'``: one ``C^`` serves both rate vertices, which is what makes the rate-independent controller
possible after the elimination. ``B^(tau)`` is the dual choice for ``f_X`` (with ``D21 = 0``,
``R = 0`` and ``B^ = -tau C2^T``: a high-gain observer along ``y``). ``tau`` sets the gain:
:func:`choose_tau` takes the smallest ``tau`` that keeps half of the best achievable margin.
``DK = 0`` when ``D11 = 0``; otherwise the least-squares ``DK = -D12^+ D11 D21^+``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from studio.errors import SolverError


@dataclass
class Transformed:
    """Transformed controller variables at one parameter value."""

    Ah: np.ndarray
    Bh: np.ndarray
    Ch: np.ndarray
    Dk: np.ndarray


def feedthrough(gp) -> np.ndarray:
    """The controller feedthrough ``DK``: zero when ``D11 = 0``, else ``-D12^+ D11 D21^+``."""
    if not np.any(gp.D11):
        return np.zeros((gp.nu, gp.ny))
    return -np.linalg.pinv(gp.D12) @ gp.D11 @ np.linalg.pinv(gp.D21)


def _q_blocks(gp, Dk, Gw, Gz):
    Dcl = gp.D11 + gp.D12 @ Dk @ gp.D21
    nw = gp.nw
    Q = np.block([[-Gw, Dcl.T], [Dcl, -Gz]])
    lam = np.linalg.eigvalsh(Q).max()
    if lam >= 0:
        raise SolverError(f"controller reconstruction: ||D11 + D12 DK D21|| is not below the bound "
                          f"(max eigenvalue {lam:.3g} of the feedthrough block)")
    T = -np.linalg.inv(Q)
    return Q, T[:nw, :nw], T[:nw, nw:], T[nw:, :nw], T[nw:, nw:]


@dataclass
class SideQuadratics:
    """``f(V) = F0 + V^T G + G^T V + V^T R V`` (Y-side, ``V = C^``) and the dual X-side form
    ``f(V) = F0 + V G + G^T V^T + V R V^T`` (``V = B^``), per rate vertex for ``F0``."""

    F0_y: list[np.ndarray]
    G_y: np.ndarray
    R_y: np.ndarray
    F0_x: np.ndarray
    G_x: np.ndarray
    R_x: np.ndarray


def side_quadratics(gp, X, Y, Ydots, Dk, Gw, Gz) -> SideQuadratics:
    A, B1, B2, C1, D11, D12, C2, D21, _ = gp.matrices()
    _, Tww, Twz, Tzw, Tzz = _q_blocks(gp, Dk, Gw, Gz)
    L31 = (B1 + B2 @ Dk @ D21).T
    W0 = C1 @ Y
    base = (A @ Y + Y @ A.T + L31.T @ Tww @ L31 + L31.T @ Twz @ W0 + W0.T @ Tzw @ L31 + W0.T @ Tzz @ W0)
    F0_y = [base - Yd for Yd in Ydots]
    G_y = B2.T + D12.T @ (Tzw @ L31 + Tzz @ W0)
    R_y = D12.T @ Tzz @ D12
    V0 = X @ B1
    L42 = C1 + D12 @ Dk @ C2
    F0_x = (X @ A + A.T @ X + V0 @ Tww @ V0.T + V0 @ Twz @ L42 + L42.T @ Tzw @ V0.T + L42.T @ Tzz @ L42)
    G_x = C2 + D21 @ (Tww @ V0.T + Twz @ L42)
    R_x = D21 @ Tww @ D21.T
    return SideQuadratics(F0_y, G_y, 0.5 * (R_y + R_y.T), F0_x, G_x, 0.5 * (R_x + R_x.T))


def _ch(q: SideQuadratics, tau: float) -> np.ndarray:
    R = q.R_y + np.eye(q.R_y.shape[0]) / tau
    return -np.linalg.solve(R, q.G_y)


def _bh(q: SideQuadratics, tau: float) -> np.ndarray:
    R = q.R_x + np.eye(q.R_x.shape[0]) / tau
    return -np.linalg.solve(R, q.G_x).T


def lam_y(q: SideQuadratics, tau: float) -> float:
    """Largest eigenvalue of ``f_Y(C^(tau))`` over the rate vertices."""
    C = _ch(q, tau)
    return max(np.linalg.eigvalsh(F + C.T @ q.G_y + q.G_y.T @ C + C.T @ q.R_y @ C).max() for F in q.F0_y)


def lam_x(q: SideQuadratics, tau: float) -> float:
    B = _bh(q, tau)
    return np.linalg.eigvalsh(q.F0_x + B @ q.G_x + q.G_x.T @ B.T + B @ q.R_x @ B.T).max()


def _tau_scale(R: np.ndarray, G: np.ndarray, F0: np.ndarray) -> float:
    return max(np.abs(F0).max(), 1e-300) / max(np.abs(G).max() ** 2, 1e-300)


def choose_tau(lam, q: SideQuadratics, which: str, keep: float = 0.5) -> tuple[float, float]:
    """Smallest ``tau`` with ``lam(tau) <= keep * lam(inf)`` (both negative), by bisection on
    ``log tau``; returns ``(tau, lam(inf))``, ``tau = nan`` when the variable does not enter (any
    value will do). Raises :class:`SolverError` if even the limit is not negative (the eliminated
    LMI does not hold at this point)."""
    R, G, F0 = (q.R_y, q.G_y, q.F0_y[0]) if which == "y" else (q.R_x, q.G_x, q.F0_x)
    if np.abs(G).max() <= 1e-12 * max(np.abs(F0).max(), np.abs(R).max(), 1e-300):
        # the controller variable does not enter (no authority, e.g. B2 = 0): any tau will do
        lam0 = lam(q, 1.0)
        if not lam0 < 0:
            raise SolverError(f"controller reconstruction ({which}-side): the Schur complement is not negative "
                              f"(eigenvalue {lam0:.3g}) and no controller variable enters it")
        return float("nan"), lam0
    s = _tau_scale(R, G, F0)
    # lam(tau) decreases monotonically towards its limit; approach it by decades and stop once it
    # settles (further decades only add rounding error of size tau * |G|^2 * eps)
    hi, lam_inf = s, lam(q, s)
    for _ in range(14):
        nxt = lam(q, hi * 10.0)
        if nxt >= lam_inf or abs(nxt - lam_inf) <= 1e-7 * abs(lam_inf):
            lam_inf = min(lam_inf, nxt)
            break
        hi, lam_inf = hi * 10.0, nxt
    if not lam_inf < 0:
        raise SolverError(f"controller reconstruction ({which}-side): the Schur complement cannot be made "
                          f"negative (limit eigenvalue {lam_inf:.3g}); the LMI solution is not strictly feasible here")
    target = keep * lam_inf
    lo = s * 1e-12
    if lam(q, lo) <= target:
        return lo, lam_inf
    a, b = np.log(lo), np.log(hi)
    for _ in range(60):
        mid = 0.5 * (a + b)
        if lam(q, np.exp(mid)) <= target:
            b = mid
        else:
            a = mid
        if b - a < 1e-3:
            break
    return float(np.exp(b)), lam_inf


def transformed_variables(gp, X, Y, Dk, Gw, Gz, tau_y: float, tau_x: float) -> Transformed:
    """``A^, B^, C^, DK`` at one parameter value for given ``tau`` (see module docstring)."""
    q = side_quadratics(gp, X, Y, [np.zeros_like(Y)], Dk, Gw, Gz)
    Ch = _ch(q, tau_y)
    Bh = _bh(q, tau_x)
    A, B1, B2, C1, D11, D12, C2, D21, _ = gp.matrices()
    Q, *_ = _q_blocks(gp, Dk, Gw, Gz)
    L31 = (B1 + B2 @ Dk @ D21).T
    L41 = C1 @ Y + D12 @ Ch
    L32 = (X @ B1 + Bh @ D21).T
    L42 = C1 + D12 @ Dk @ C2
    Ah = -(A + B2 @ Dk @ C2).T + np.hstack([L32.T, L42.T]) @ np.linalg.solve(Q, np.vstack([L31, L41]))
    return Transformed(Ah, Bh, Ch, Dk)


def controller_from_transformed(gp, X, Y, t: Transformed):
    """Invert the change of variables with ``N = I``, ``M^T = I - X Y``: ``(AK, BK, CK, DK)``."""
    A, B1, B2, C1, D11, D12, C2, D21, _ = gp.matrices()
    n = A.shape[0]
    Mt = np.eye(n) - X @ Y
    Dk = t.Dk
    CK = np.linalg.solve(Mt.T, (t.Ch - Dk @ C2 @ Y).T).T
    BK = t.Bh - X @ B2 @ Dk
    AK = np.linalg.solve(Mt.T, (t.Ah - X @ (A - B2 @ Dk @ C2) @ Y - X @ B2 @ t.Ch - t.Bh @ C2 @ Y).T).T
    return AK, BK, CK, Dk.copy()


def transformed_lmi(gp, X, Y, Ydot, t: Transformed, Gw, Gz) -> np.ndarray:
    """The full transformed LMI matrix (rows ``[Y-side, X-side, w, z]``; ``X`` constant)."""
    A, B1, B2, C1, D11, D12, C2, D21, _ = gp.matrices()
    Dk = t.Dk
    L11 = A @ Y + B2 @ t.Ch
    L11 = L11 + L11.T - Ydot
    L21 = t.Ah + (A + B2 @ Dk @ C2).T
    L22 = X @ A + t.Bh @ C2
    L22 = L22 + L22.T
    L31 = (B1 + B2 @ Dk @ D21).T
    L32 = (X @ B1 + t.Bh @ D21).T
    L41 = C1 @ Y + D12 @ t.Ch
    L42 = C1 + D12 @ Dk @ C2
    L43 = D11 + D12 @ Dk @ D21
    return np.block([[L11, L21.T, L31.T, L41.T], [L21, L22, L32.T, L42.T],
                     [L31, L32, -Gw, L43.T], [L41, L42, L43, -Gz]])


def closed_loop_lyapunov(X, Y, dY=None):
    """``P(rho) = [[X, I], [I, (X - Y^-1)^-1]]`` (with ``N = I``, ``M^T = I - X Y``) and, if the
    derivative ``dY`` of ``Y`` is given, ``dP`` (same rho-derivative or time-derivative)."""
    n = X.shape[0]
    Yi = np.linalg.inv(Y)
    P22 = np.linalg.inv(X - Yi)
    P22 = 0.5 * (P22 + P22.T)
    P = np.block([[X, np.eye(n)], [np.eye(n), P22]])
    if dY is None:
        return P, None
    dP22 = -P22 @ Yi @ dY @ Yi @ P22
    dP = np.block([[np.zeros((n, n)), np.zeros((n, n))], [np.zeros((n, n)), 0.5 * (dP22 + dP22.T)]])
    return P, dP
