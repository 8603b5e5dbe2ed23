"""The sampled loop of the 500 Hz controller, frozen at one ``rho``: ZOH plant, filter, Tustin.

What the runtime does (:mod:`studio.simulate`): at ``t_k`` the sensors read the plant, the
second-order Butterworth low-pass (bilinear with pre-warping, :func:`studio.sensors.lowpass_ss`)
filters the measurement, the controller (the continuous design discretised with the bilinear
transform, :func:`tustin`) computes the voltage, and the voltage is held until ``t_{k+1}``. For a
frozen ``rho`` the whole loop is a discrete LTI system; its H-infinity norm (on the unit circle)
is the sampled counterpart of the design's continuous frozen norm.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg


def tustin(A, B, C, D, dt):
    """Bilinear discretisation of ``(A, B, C, D)`` with period ``dt`` (s)."""
    n = A.shape[0]
    I = np.eye(n)
    Minv = np.linalg.inv(I - dt / 2 * A)
    Ad = Minv @ (I + dt / 2 * A)
    Bd = Minv @ B * dt
    Cd = C @ Minv
    Dd = D + C @ Minv @ B * dt / 2
    return Ad, Bd, Cd, Dd


def zoh(A, B, dt):
    """Zero-order-hold discretisation ``(Ad, Bd)`` of ``x' = A x + B u``."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = scipy.linalg.expm(M * dt)
    return E[:n, :n], E[:n, n:]


def van_loan_noise(A: np.ndarray, W: np.ndarray, dt: float) -> np.ndarray:
    """Covariance ``int_0^dt e^{A t} W e^{A' t} dt`` of the state driven by continuous white
    noise of intensity matrix ``W`` over one sample (Van Loan 1978)."""
    n = A.shape[0]
    E = scipy.linalg.expm(np.block([[-A, W], [np.zeros((n, n)), A.T]]) * dt)
    Phi_T = E[n:, n:]
    Qd = Phi_T.T @ E[:n, n:]
    return 0.5 * (Qd + Qd.T)


def sampled_cost(A, B, Q, N, R, dt):
    """Exact discrete weights ``(Qd, Nd, Rd)`` of ``int [x;u]' [Q N; N' R] [x;u] dt`` over one
    ZOH sample (Van Loan), and the ZOH model ``(Ad, Bd)``."""
    n, m = B.shape
    Ab = np.block([[A, B], [np.zeros((m, n + m))]])
    W = np.block([[Q, N], [N.T, R]])
    k = n + m
    E = scipy.linalg.expm(np.block([[-Ab.T, W], [np.zeros((k, k)), Ab]]) * dt)
    Phi = E[k:, k:]
    Wd = Phi.T @ E[:k, k:]
    Wd = 0.5 * (Wd + Wd.T)
    return Wd[:n, :n], Wd[:n, n:], Wd[n:, n:], Phi[:n, :n], Phi[:n, n:]


def hinf_norm(A, B, C, D, discrete: bool = False, tol: float = 1e-10) -> float:
    """H-infinity norm of a stable system (``inf`` if it is not stable), SLICOT's ``ab13dd``."""
    import slycot

    n = A.shape[0]
    if n == 0:
        return float(np.linalg.norm(D, 2))
    eig = np.linalg.eigvals(A)
    if (np.abs(eig).max() >= 1.0) if discrete else (eig.real.max() >= 0.0):
        return float("inf")
    gpeak, _ = slycot.ab13dd("D" if discrete else "C", "I", "S", "D", n, B.shape[1], C.shape[0],
                             A, np.eye(n), B, C, D, tol)
    return float(gpeak)


def sampled_closed_loop(gp, controller, dt: float, sensor_filter, w_cols=(0,)):
    """Discrete closed loop ``(A, B, C, D)`` of the frozen plant ``gp`` (no filter model in it:
    inputs ``[w, u]``, measured ``y = C2 x + D21 w``) under ZOH, behind the discrete
    ``sensor_filter = (Af, Bf, Cf, Df)``, with the Tustin-discretised ``controller``
    ``(Ak, Bk, Ck, Dk)``; from ``w[w_cols]`` to ``z``. States ``[plant, filter, controller]``."""
    A, B1, B2, C1, D11, D12, C2, D21, _ = gp.matrices()
    w_cols = list(w_cols)
    Bw, D11w, D21w = B1[:, w_cols], D11[:, w_cols], D21[:, w_cols]
    nw = len(w_cols)
    Ad, Bd = zoh(A, np.hstack([Bw, B2]), dt)
    Bwd, Bud = Bd[:, :nw], Bd[:, nw:]
    Af, Bf, Cf, Df = (np.atleast_2d(np.asarray(m, dtype=float)) for m in sensor_filter)
    Ak, Bk, Ck, Dk = (np.atleast_2d(np.asarray(m, dtype=float)) for m in tustin(*controller, dt))
    nf, nk = Af.shape[0], Ak.shape[0]
    # ym = Cf xf + Df (C2 x + D21 w);  u = Ck xk + Dk ym
    Ym_x, Ym_f, Ym_w = Df @ C2, Cf, Df @ D21w
    U_x, U_f, U_k, U_w = Dk @ Ym_x, Dk @ Ym_f, Ck, Dk @ Ym_w
    Acl = np.block([[Ad + Bud @ U_x, Bud @ U_f, Bud @ U_k],
                    [Bf @ C2, Af, np.zeros((nf, nk))],
                    [Bk @ Ym_x, Bk @ Ym_f, Ak]])
    Bcl = np.vstack([Bwd + Bud @ U_w, Bf @ D21w, Bk @ Ym_w])
    Ccl = np.hstack([C1 + D12 @ U_x, D12 @ U_f, D12 @ U_k])
    Dcl = D11w + D12 @ U_w
    return Acl, Bcl, Ccl, Dcl
