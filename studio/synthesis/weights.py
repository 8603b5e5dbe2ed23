"""Weights and the generalised plant of a mixed-sensitivity design, for any plant.

A plant ``x' = A x + B1 w + B2 u``, ``y = C2 x + D21 w + D22 u`` (``D22 = 0``) is augmented
with stable weights into the generalised plant

    z = [ W_s y ; -W_u u ; (W_m y) ],   inputs [w ; u],   measured output y,

with the states ordered ``[plant, W_s, W_u, (W_m)]``. ``W_m`` is the optional modal-band
channel of the second design objective (see :mod:`studio.synthesis.lpv`). The paper's weights
(section IV-E) are :meth:`DesignWeights.paper`: ``W_s = 1/(s^2 + s + 10)`` on ``y`` (m/s^2) and
``W_u = 1.2e-4 s/(s + 40)`` on ``u`` (V).

Optional regularisation for Riccati-based cross-checks (``hinfsyn`` needs ``D12`` full column
rank, ``D21`` full row rank and no invariant zeros on the imaginary axis): a measurement-noise
input ``noise * w_n`` added to ``y`` and a constant control penalty ``control_penalty * u``
appended to ``z``. The paper's plant has ``D21 = 0``, and ``W_u(0) = 0`` puts a zero of the
control channel at ``s = 0``; both are removed by these two terms.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from scipy import signal

from studio.errors import StudioInputError

#: Frequencies (Hz) that bound the modal band of the second objective: the structure's three
#: modes (2.08, 5.48, 9.01 Hz for the paper's testbed) lie inside it.
MODAL_BAND_HZ = (1.5, 10.0)


@dataclass(frozen=True)
class TransferWeight:
    """A SISO weight ``num(s)/den(s)``, coefficients in descending powers of ``s``.

    Must be proper and stable (all poles with negative real part): an unstable or marginally
    stable weight makes the generalised plant undetectable/unstabilisable.
    """

    num: tuple[float, ...]
    den: tuple[float, ...]
    name: str = "W"

    def __post_init__(self):
        num = np.trim_zeros(np.atleast_1d(np.asarray(self.num, dtype=float)), "f")
        den = np.trim_zeros(np.atleast_1d(np.asarray(self.den, dtype=float)), "f")
        if den.size == 0 or not np.all(np.isfinite(den)) or not np.all(np.isfinite(num)):
            raise StudioInputError(f"weight {self.name}: coefficients must be finite, den must be non-zero "
                                   f"(num={list(self.num)}, den={list(self.den)})")
        if num.size > den.size:
            raise StudioInputError(f"weight {self.name}: improper (numerator degree {num.size - 1} > "
                                   f"denominator degree {den.size - 1})")
        poles = np.roots(den) if den.size > 1 else np.zeros(0)
        if poles.size and np.max(poles.real) >= 0:
            raise StudioInputError(f"weight {self.name} is not stable: poles {np.round(poles, 6).tolist()} "
                                   f"(den={list(self.den)}); weights must have all poles in Re(s) < 0")
        object.__setattr__(self, "num", tuple(float(x) for x in (num if num.size else [0.0])))
        object.__setattr__(self, "den", tuple(float(x) for x in den))

    @property
    def order(self) -> int:
        return len(self.den) - 1

    def state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(A, B, C, D)`` of a minimal realisation (controllable canonical form)."""
        if self.order == 0:
            return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[self.num[-1] / self.den[0]]])
        A, B, C, D = signal.tf2ss(self.num, self.den)
        return A, B, C, D

    def freqresp(self, omega: np.ndarray) -> np.ndarray:
        """Complex response at angular frequencies ``omega`` (rad/s)."""
        s = 1j * np.asarray(omega, dtype=float)
        return np.polyval(self.num, s) / np.polyval(self.den, s)

    def to_dict(self) -> dict:
        return {"num": list(self.num), "den": list(self.den), "name": self.name}

    @classmethod
    def from_dict(cls, d: dict) -> TransferWeight:
        return cls(tuple(d["num"]), tuple(d["den"]), d.get("name", "W"))


def modal_band_weight(f_lo_hz: float = MODAL_BAND_HZ[0], f_hi_hz: float = MODAL_BAND_HZ[1],
                      gain: float = 1.0) -> TransferWeight:
    """Band-pass ``gain * (w_h s) / ((s + w_l)(s + w_h))``: unit gain (x ``gain``) in the band.

    A second-order band-pass with corners at ``f_lo_hz`` and ``f_hi_hz``; flat to within 3 dB
    between them when the corners are a decade apart or more, 0.6 dB down at the band centre
    for the default 1.5-10 Hz band.
    """
    if not (0 < f_lo_hz < f_hi_hz) or not np.isfinite(f_hi_hz):
        raise StudioInputError(f"modal band must satisfy 0 < f_lo < f_hi, got ({f_lo_hz}, {f_hi_hz}) Hz")
    wl, wh = 2 * np.pi * f_lo_hz, 2 * np.pi * f_hi_hz
    return TransferWeight((gain * wh, 0.0), (1.0, wl + wh, wl * wh), name="W_m")


@dataclass(frozen=True)
class DesignWeights:
    """The weights of the mixed-sensitivity design and the optional regularisation terms.

    Attributes
    ----------
    ws : TransferWeight
        Performance weight on the measured output ``y`` (m/s^2).
    wu : TransferWeight
        Control weight on ``u`` (V).
    wm : TransferWeight or None
        Modal-band channel on ``y``; ``None`` for the paper's two-channel problem.
    noise : float
        Measurement noise gain (m/s^2 per unit noise input); 0 in the paper's problem.
    control_penalty : float
        Constant penalty on ``u`` appended to ``z`` (1/V); 0 in the paper's problem.
    """

    ws: TransferWeight
    wu: TransferWeight
    wm: TransferWeight | None = None
    noise: float = 0.0
    control_penalty: float = 0.0
    wr: TransferWeight | None = None

    def __post_init__(self):
        for name in ("noise", "control_penalty"):
            v = getattr(self, name)
            if not np.isfinite(v) or v < 0:
                raise StudioInputError(f"weights: {name} must be a finite number >= 0, got {v!r}")

    @classmethod
    def paper(cls) -> DesignWeights:
        """The paper's weights, taken literally."""
        return cls(TransferWeight((1.0,), (1.0, 1.0, 10.0), "W_s"),
                   TransferWeight((1.2e-4, 0.0), (1.0, 40.0), "W_u"))

    def with_modal_channel(self, wm: TransferWeight | None) -> DesignWeights:
        return dataclasses.replace(self, wm=wm)

    def regularised(self, noise: float, control_penalty: float) -> DesignWeights:
        return dataclasses.replace(self, noise=float(noise), control_penalty=float(control_penalty))

    def with_rolloff(self, wr: TransferWeight | None) -> DesignWeights:
        return dataclasses.replace(self, wr=wr)

    def to_dict(self) -> dict:
        return {"ws": self.ws.to_dict(), "wu": self.wu.to_dict(),
                "wm": self.wm.to_dict() if self.wm is not None else None,
                "noise": self.noise, "control_penalty": self.control_penalty,
                "wr": self.wr.to_dict() if self.wr is not None else None}

    @classmethod
    def from_dict(cls, d: dict) -> DesignWeights:
        return cls(TransferWeight.from_dict(d["ws"]), TransferWeight.from_dict(d["wu"]),
                   TransferWeight.from_dict(d["wm"]) if d.get("wm") else None,
                   float(d.get("noise", 0.0)), float(d.get("control_penalty", 0.0)),
                   TransferWeight.from_dict(d["wr"]) if d.get("wr") else None)


@dataclass
class GeneralizedPlant:
    """``x' = A x + B1 w + B2 u``, ``z = C1 x + D11 w + D12 u``, ``y = C2 x + D21 w + D22 u``.

    ``z_groups`` lists, per performance group, the row indices of ``z`` it owns (the paper's
    channel ``[W_s y, -W_u u]`` and, if present, the modal-band channel); each group may get its
    own bound in the synthesis.
    """

    A: np.ndarray
    B1: np.ndarray
    B2: np.ndarray
    C1: np.ndarray
    D11: np.ndarray
    D12: np.ndarray
    C2: np.ndarray
    D21: np.ndarray
    D22: np.ndarray
    z_groups: list[list[int]] = field(default_factory=list)
    state_names: list[str] = field(default_factory=list)

    @property
    def n(self) -> int:
        return self.A.shape[0]

    @property
    def nw(self) -> int:
        return self.B1.shape[1]

    @property
    def nu(self) -> int:
        return self.B2.shape[1]

    @property
    def nz(self) -> int:
        return self.C1.shape[0]

    @property
    def ny(self) -> int:
        return self.C2.shape[0]

    def matrices(self) -> tuple[np.ndarray, ...]:
        return (self.A, self.B1, self.B2, self.C1, self.D11, self.D12, self.C2, self.D21, self.D22)

    def closed_loop(self, AK, BK, CK, DK) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Closed loop with ``xK' = AK xK + BK y``, ``u = CK xK + DK y``; states ``[x, xK]``."""
        A, B1, B2, C1, D11, D12, C2, D21, _ = self.matrices()
        Acl = np.block([[A + B2 @ DK @ C2, B2 @ CK], [BK @ C2, AK]])
        Bcl = np.vstack([B1 + B2 @ DK @ D21, BK @ D21])
        Ccl = np.hstack([C1 + D12 @ DK @ C2, D12 @ CK])
        Dcl = D11 + D12 @ DK @ D21
        return Acl, Bcl, Ccl, Dcl

    def scaled(self, state: np.ndarray, w: np.ndarray, u: np.ndarray, z: np.ndarray,
               y: np.ndarray) -> GeneralizedPlant:
        """The plant in scaled variables ``x = T xs``, ``w = Sw ws``, ``u = Su us``, ``z = Sz zs``,
        ``y = Sy ys`` (diagonal scalings given as vectors)."""
        T, Ti = np.diag(state), np.diag(1.0 / state)
        Sw, Su, Szi, Syi = np.diag(w), np.diag(u), np.diag(1.0 / z), np.diag(1.0 / y)
        return GeneralizedPlant(Ti @ self.A @ T, Ti @ self.B1 @ Sw, Ti @ self.B2 @ Su,
                                Szi @ self.C1 @ T, Szi @ self.D11 @ Sw, Szi @ self.D12 @ Su,
                                Syi @ self.C2 @ T, Syi @ self.D21 @ Sw, Syi @ self.D22 @ Su,
                                [list(g) for g in self.z_groups], list(self.state_names))


def augment(A, B1, B2, C2, D21, D22, weights: DesignWeights, C_perf=None) -> GeneralizedPlant:
    """Mixed-sensitivity generalised plant of a SISO-measurement plant (see module docstring).

    Parameters
    ----------
    A, B1, B2, C2, D21, D22 : array_like
        Plant with disturbance ``w`` (``B1``, ``D21``), control ``u`` (``B2``, ``D22``) and one
        measured output ``y``. ``D22`` must be zero.
    weights : DesignWeights
    C_perf : array_like, optional
        Row of the performance output that ``W_s`` and ``W_m`` weigh, when it is not the
        measured output ``C2`` (a measurement that blends other channels in); same ``D21``.

    Returns
    -------
    GeneralizedPlant
        Inputs ``[w, (w_n)]`` and ``u``; outputs ``z = [W_s y, -W_u u, (penalty u), (W_m y)]``.
    """
    A, B1, B2, C2, D21, D22 = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (A, B1, B2, C2, D21, D22))
    n, nu, ny = A.shape[0], B2.shape[1], C2.shape[0]
    if A.shape != (n, n) or B1.shape[0] != n or B2.shape[0] != n or C2.shape[1] != n:
        raise StudioInputError(f"plant matrices have inconsistent shapes: A {A.shape}, B1 {B1.shape}, "
                               f"B2 {B2.shape}, C2 {C2.shape}")
    if ny != 1 or nu != 1:
        raise StudioInputError(f"mixed-sensitivity augmentation expects one measurement and one control "
                               f"input, got ny={ny}, nu={nu}")
    if np.any(D22 != 0):
        raise StudioInputError(f"D22 must be zero (measured output without feedthrough from u), got {D22.tolist()}")
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B2))):
        raise StudioInputError("plant matrices contain NaN or inf")
    Cp = C2 if C_perf is None else np.atleast_2d(np.asarray(C_perf, dtype=float))
    As, Bs, Cs, Ds = weights.ws.state_space()
    Au, Bu, Cu, Du = weights.wu.state_space()
    ns, nuw = As.shape[0], Au.shape[0]
    # w inputs: ground acceleration (plant) and optional noise on y
    noise = weights.noise
    B1e = np.hstack([B1, np.zeros((n, 1))]) if noise > 0 else B1
    D21e = np.hstack([D21, [[noise]]]) if noise > 0 else D21
    nwe = B1e.shape[1]
    rows_C1, rows_D11, rows_D12 = [], [], []
    # W_s driven by y = C2 x + D21e w
    Ws_row = np.hstack([Bs @ Cp, As, np.zeros((ns, nuw))])
    Wu_row = np.hstack([np.zeros((nuw, n + ns)), Au])
    Atot = np.vstack([np.hstack([A, np.zeros((n, ns + nuw))]), Ws_row, Wu_row])
    B1tot = np.vstack([B1e, Bs @ D21e, np.zeros((nuw, nwe))])
    B2tot = np.vstack([B2, np.zeros((ns, nu)), Bu])
    ntot = n + ns + nuw
    # z1 = W_s y = Cs xs + Ds y
    rows_C1.append(np.hstack([Ds @ Cp, Cs, np.zeros((1, nuw))]))
    rows_D11.append(Ds @ D21e)
    rows_D12.append(np.zeros((1, nu)))
    # z2 = -W_u u
    rows_C1.append(np.hstack([np.zeros((1, n + ns)), -Cu]))
    rows_D11.append(np.zeros((1, nwe)))
    rows_D12.append(-Du)
    group0 = [0, 1]
    if weights.control_penalty > 0:
        rows_C1.append(np.zeros((1, ntot)))
        rows_D11.append(np.zeros((1, nwe)))
        rows_D12.append(np.array([[weights.control_penalty]]))
        group0.append(2)
    names = [f"x{i}" for i in range(n)] + [f"ws{i}" for i in range(ns)] + [f"wu{i}" for i in range(nuw)]
    if weights.wr is not None:
        Ar, Br, Cr, Dr = weights.wr.state_space()
        nr = Ar.shape[0]
        Atot = np.vstack([np.hstack([Atot, np.zeros((ntot, nr))]), np.hstack([np.zeros((nr, ntot)), Ar])])
        B1tot = np.vstack([B1tot, np.zeros((nr, nwe))])
        B2tot = np.vstack([B2tot, Br])
        rows_C1 = [np.hstack([r, np.zeros((1, nr))]) for r in rows_C1]
        rows_C1.append(np.hstack([np.zeros((1, ntot)), Cr]))
        rows_D11.append(np.zeros((1, nwe)))
        rows_D12.append(Dr)
        group0.append(len(rows_C1) - 1)
        names += [f"wr{i}" for i in range(nr)]
        ntot += nr
    groups = [group0]
    if weights.wm is not None:
        Am, Bm, Cm, Dm = weights.wm.state_space()
        nm = Am.shape[0]
        Atot = np.vstack([np.hstack([Atot, np.zeros((ntot, nm))]),
                          np.hstack([Bm @ Cp, np.zeros((nm, ntot - n)), Am])])
        B1tot = np.vstack([B1tot, Bm @ D21e])
        B2tot = np.vstack([B2tot, np.zeros((nm, nu))])
        rows_C1 = [np.hstack([r, np.zeros((1, nm))]) for r in rows_C1]
        rows_C1.append(np.hstack([Dm @ Cp, np.zeros((1, ntot - n)), Cm]))
        rows_D11.append(Dm @ D21e)
        rows_D12.append(np.zeros((1, nu)))
        groups.append([len(rows_C1) - 1])
        names += [f"wm{i}" for i in range(nm)]
        ntot += nm
    C2tot = np.hstack([C2, np.zeros((1, ntot - n))])
    return GeneralizedPlant(Atot, B1tot, B2tot, np.vstack(rows_C1), np.vstack(rows_D11), np.vstack(rows_D12),
                            C2tot, D21e, np.zeros((1, nu)), groups, names)


def paper_channel(gp: GeneralizedPlant) -> list[int]:
    """Rows of ``z`` that form the paper's performance channel ``[W_s y, -W_u u]``."""
    return list(gp.z_groups[0]) if gp.z_groups else list(range(gp.nz))
