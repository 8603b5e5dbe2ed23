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
import functools
from dataclasses import dataclass, field

import numpy as np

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
        """``(A, B, C, D)`` of a minimal realisation (controllable canonical form; copies)."""
        return tuple(m.copy() for m in _realisation(self.num, self.den))

    def freqresp(self, omega: np.ndarray) -> np.ndarray:
        """Complex response at angular frequencies ``omega`` (rad/s)."""
        s = 1j * np.asarray(omega, dtype=float)
        return np.polyval(self.num, s) / np.polyval(self.den, s)

    def to_dict(self) -> dict:
        return {"num": list(self.num), "den": list(self.den), "name": self.name}

    @classmethod
    def from_dict(cls, d: dict) -> TransferWeight:
        return cls(tuple(d["num"]), tuple(d["den"]), d.get("name", "W"))


@functools.lru_cache(maxsize=256)
def _realisation(num: tuple, den: tuple):
    """Controllable canonical form of ``num/den`` (``den[0] != 0``, ``len(num) <= len(den)``)."""
    den_a = np.asarray(den, dtype=float)
    num_a = np.asarray(num, dtype=float)
    n = den_a.size - 1
    if n == 0:
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[num_a[-1] / den_a[0]]])
    a = den_a / den_a[0]
    b = np.concatenate([np.zeros(n + 1 - num_a.size), num_a]) / den_a[0]
    A = np.zeros((n, n))
    A[0, :] = -a[1:]
    A[1:, :-1] = np.eye(n - 1)
    B = np.zeros((n, 1))
    B[0, 0] = 1.0
    D = np.array([[b[0]]])
    C = (b[1:] - b[0] * a[1:]).reshape(1, n)
    return A, B, C, D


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
    modal_penalty: float = 0.0
    modal_rolloff: TransferWeight | None = None

    def __post_init__(self):
        for name in ("noise", "control_penalty", "modal_penalty"):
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

    def with_modal_penalty(self, penalty: float) -> DesignWeights:
        return dataclasses.replace(self, modal_penalty=float(penalty))

    def with_rolloff(self, wr: TransferWeight | None) -> DesignWeights:
        return dataclasses.replace(self, wr=wr)

    def to_dict(self) -> dict:
        return {"ws": self.ws.to_dict(), "wu": self.wu.to_dict(),
                "wm": self.wm.to_dict() if self.wm is not None else None,
                "noise": self.noise, "control_penalty": self.control_penalty,
                "wr": self.wr.to_dict() if self.wr is not None else None, "modal_penalty": self.modal_penalty,
                "modal_rolloff": self.modal_rolloff.to_dict() if self.modal_rolloff is not None else None}

    @classmethod
    def from_dict(cls, d: dict) -> DesignWeights:
        return cls(TransferWeight.from_dict(d["ws"]), TransferWeight.from_dict(d["wu"]),
                   TransferWeight.from_dict(d["wm"]) if d.get("wm") else None,
                   float(d.get("noise", 0.0)), float(d.get("control_penalty", 0.0)),
                   TransferWeight.from_dict(d["wr"]) if d.get("wr") else None, float(d.get("modal_penalty", 0.0)),
                   TransferWeight.from_dict(d["modal_rolloff"]) if d.get("modal_rolloff") else None)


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
    #: the plant's own measured quantity (before any sensor filter and noise): ``C2_true x + D21_true w``
    C2_true: np.ndarray | None = None
    D21_true: np.ndarray | None = None

    @property
    def y_true(self) -> tuple[np.ndarray, np.ndarray]:
        """``(C, D)`` of the unfiltered, noiseless measured quantity."""
        if self.C2_true is None:
            return self.C2, self.D21
        return self.C2_true, self.D21_true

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
        Ct, Dt = self.y_true
        return GeneralizedPlant(Ti @ self.A @ T, Ti @ self.B1 @ Sw, Ti @ self.B2 @ Su,
                                Szi @ self.C1 @ T, Szi @ self.D11 @ Sw, Szi @ self.D12 @ Su,
                                Syi @ self.C2 @ T, Syi @ self.D21 @ Sw, Syi @ self.D22 @ Su,
                                [list(g) for g in self.z_groups], list(self.state_names),
                                Syi @ Ct @ T, Syi @ Dt @ Sw)


@dataclass(frozen=True)
class SampledLoop:
    """What the 500 Hz loop adds between the plant and the controller, for the design model.

    Attributes
    ----------
    dt : float
        Sampling period (s).
    sensor_filter : TransferWeight or None
        Continuous equivalent of the anti-alias low-pass on the measured channel (the runtime
        filter is its bilinear transform with pre-warping at the cut-off).
    hold : {"filter", "pade", "none"}
        The zero-order hold's average delay of half a sample. ``"filter"`` folds it into the
        sensor filter by matching the series of ``F(s) exp(-s dt/2)`` to second order
        (:meth:`effective_filter`; no extra state); ``"pade"`` puts a first-order Pade
        approximation ``(1 - s dt/4) / (1 + s dt/4)`` on the control input (one state with a
        pole at ``4/dt``, which the controller copies); ``"none"`` leaves it out.
    """

    dt: float
    sensor_filter: TransferWeight | None = None
    hold: str = "filter"
    noise_before_filter: float = 0.0
    noise_shape: TransferWeight | None = None

    def __post_init__(self):
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise StudioInputError(f"sampled loop: dt must be a positive number of seconds, got {self.dt!r}")
        if self.hold not in HOLDS:
            raise StudioInputError(f"sampled loop: unknown hold model {self.hold!r}; known: {', '.join(HOLDS)}")
        if self.sensor_filter is not None and len(self.sensor_filter.num) >= len(self.sensor_filter.den):
            raise StudioInputError("sampled loop: the sensor filter must be strictly proper")

    @classmethod
    def butterworth(cls, dt: float, cutoff_hz: float, order: int = 2, hold: str = "filter") -> SampledLoop:
        """The loop of a sampled controller behind a Butterworth low-pass of ``cutoff_hz``."""
        if not (np.isfinite(cutoff_hz) and 0 < cutoff_hz < 0.5 / dt):
            raise StudioInputError(f"sampled loop: the filter cut-off {cutoff_hz!r} Hz must lie below the Nyquist "
                                   f"frequency {0.5 / dt:g} Hz")
        from scipy import signal

        b, a = signal.butter(order, 2 * np.pi * cutoff_hz, analog=True)
        return cls(float(dt), TransferWeight(tuple(np.atleast_1d(b)), tuple(a), "F_y"), hold)

    def effective_filter(self) -> TransferWeight:
        """The sensor filter, times the hold's delay when ``hold == "filter"``.

        ``1/F(s) = 1 + a1 s + a2 s^2 + ...`` and ``exp(s dt/2) = 1 + s dt/2 + s^2 dt^2/8 + ...``:
        their product's first terms give ``1 + (a1 + dt/2) s + (a2 + a1 dt/2 + dt^2/8) s^2``, the
        denominator of the second-order model of filter and delay (exact at ``s = 0`` up to the
        second derivative; 0.1 degree of phase error at 10 Hz for the paper's 18 Hz, 500 Hz loop).
        """
        f = self.sensor_filter
        if f is None or self.hold != "filter":
            return f
        den = np.asarray(f.den) / f.num[-1]  # normalised to unit DC gain: 1 + a1 s + a2 s^2 + ...
        if den[-1] <= 0 or len(den) != 3:
            raise StudioInputError("sampled loop: folding the hold into the filter needs a second-order low-pass")
        a2, a1 = den[0] / den[2], den[1] / den[2]
        h = self.dt / 2
        return TransferWeight((1.0,), (a2 + a1 * h + h * h / 2, a1 + h, 1.0), f"{f.name}*hold")

    def hold_state_space(self):
        """``(A, B, C, D)`` of the hold model from the command to the applied input (SISO)."""
        if self.hold in ("none", "filter"):
            return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.ones((1, 1))
        a = 4.0 / self.dt  # (1 - s/a)/(1 + s/a) = -1 + 2 a/(s + a)
        return np.array([[-a]]), np.array([[a]]), np.array([[2.0]]), np.array([[-1.0]])

    def to_dict(self) -> dict:
        return {"dt": self.dt, "sensor_filter": self.sensor_filter.to_dict() if self.sensor_filter else None,
                "hold": self.hold, "noise_before_filter": self.noise_before_filter}

    @classmethod
    def from_dict(cls, d: dict) -> SampledLoop:
        f = d.get("sensor_filter")
        return cls(float(d["dt"]), TransferWeight.from_dict(f) if f else None, d.get("hold", "filter"),
                   float(d.get("noise_before_filter", 0.0)))


HOLDS = ("filter", "pade", "none")


def augment(A, B1, B2, C2, D21, D22, weights: DesignWeights, loop: SampledLoop | None = None,
            C_perf=None) -> GeneralizedPlant:
    """Mixed-sensitivity generalised plant of a SISO-measurement plant (see module docstring).

    Parameters
    ----------
    A, B1, B2, C2, D21, D22 : array_like
        Plant with disturbance ``w`` (``B1``, ``D21``), control ``u`` (``B2``, ``D22``) and one
        measured output ``y``. ``D22`` must be zero.
    weights : DesignWeights
    loop : SampledLoop, optional
        Sensor filter and hold between plant and controller. With a loop the measurement noise
        enters after the filter and only the measurement: the weights see the true ``y``.
    C_perf : array_like, optional
        Row of the quantity that ``W_s`` and ``W_m`` weigh, when it is not the measured output
        ``C2`` (a measurement that blends other channels in); same ``D21``.

    Returns
    -------
    GeneralizedPlant
        Inputs ``[w, (w_n)]`` and ``u``; outputs
        ``z = [W_s y, -W_u u, (penalty u), (roll-off), (W_m y, (modal penalty u))]``; states
        ``[plant, W_s, W_u, (W_r), (W_m), (filter), (hold)]``.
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
    noise = weights.noise
    nwe = B1.shape[1] + (1 if noise > 0 else 0)
    # what the measurement sees (D_meas) and what the weights see (D_true) of y = C2 x + D w
    D_true = np.hstack([D21, np.zeros((1, nwe - D21.shape[1]))])
    D_meas = np.hstack([D21, [[noise]]]) if noise > 0 else D21
    if loop is None:
        D_true = D_meas  # without a loop model the noise stands for everything on y (regularisation)
    b = _Builder(A, np.hstack([B1, np.zeros((n, nwe - B1.shape[1]))]), B2)
    b.names = [f"x{i}" for i in range(n)]
    y_row = lambda: np.hstack([C2, np.zeros((1, b.n - n))])  # noqa: E731  (y = C2 x, padded)
    Cp = C2 if C_perf is None else np.atleast_2d(np.asarray(C_perf, dtype=float))
    perf_row = lambda: np.hstack([Cp, np.zeros((1, b.n - n))])  # noqa: E731  (what the weights see)
    z_ws = b.filtered(weights.ws, perf_row(), D_true, "ws")
    z_wu = b.filtered_input(weights.wu, "wu")
    group0 = [b.output(*z_ws), b.output(-z_wu[0], np.zeros((1, nwe)), -z_wu[2])]
    if weights.control_penalty > 0:
        group0.append(b.output(np.zeros((1, b.n)), np.zeros((1, nwe)), np.array([[weights.control_penalty]])))
    if weights.wr is not None:
        C_r, _, D_r = b.filtered_input(weights.wr, "wr")
        group0.append(b.output(C_r, np.zeros((1, nwe)), D_r))
    groups = [group0]
    if weights.wm is not None:
        group1 = [b.output(*b.filtered(weights.wm, perf_row(), D_true, "wm"))]
        if weights.modal_penalty > 0:
            # the modal group's own price of the voltage: without it the per-point modal bounds
            # are approached only with unbounded gains
            group1.append(b.output(np.zeros((1, b.n)), np.zeros((1, nwe)), np.array([[weights.modal_penalty]])))
        if weights.modal_rolloff is not None:
            C_r, _, D_r = b.filtered_input(weights.modal_rolloff, "wr")
            group1.append(b.output(C_r, np.zeros((1, nwe)), D_r))
        groups.append(group1)
    C2m, D21m = y_row(), D_meas
    if loop is not None and loop.sensor_filter is not None:
        D_in = D_true.copy()
        if noise > 0:
            D_in[0, -1] = loop.noise_before_filter * noise  # the sensor's own noise, filtered
        Cf, Df, _ = b.filtered(loop.effective_filter(), y_row(), D_in, "filt")
        C2m, D21m = Cf, Df + (D_meas - D_true)  # and the rest enters after the filter
        if noise > 0 and loop.noise_shape is not None:
            e_n = np.zeros((1, nwe))
            e_n[0, -1] = noise
            Cn, Dn, _ = b.filtered(loop.noise_shape, np.zeros((1, b.n)), e_n, "nshape")
            C2m = np.hstack([C2m, np.zeros((1, b.n - C2m.shape[1]))]) + Cn
            D21m = Df + Dn
    if loop is not None:
        b.hold(*loop.hold_state_space(), n)
    C1, D11, D12 = b.outputs()
    return GeneralizedPlant(b.A, b.B1, b.B2, C1, D11, D12, np.hstack([C2m, np.zeros((1, b.n - C2m.shape[1]))]),
                            D21m, np.zeros((1, nu)), groups, b.names, y_row(),
                            np.hstack([D21, np.zeros((1, nwe - D21.shape[1]))]))


class _Builder:
    """Grows a generalised plant state by state (weights, filter, hold) with padded outputs."""

    def __init__(self, A, B1, B2):
        self.A, self.B1, self.B2 = A, B1, B2
        self.names: list[str] = []
        self._rows: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []

    @property
    def n(self) -> int:
        return self.A.shape[0]

    def _grow(self, A_new_rows: np.ndarray, A_block: np.ndarray, B1_rows: np.ndarray, B2_rows: np.ndarray,
              prefix: str) -> int:
        k = A_block.shape[0]
        start = self.n
        self.A = np.vstack([np.hstack([self.A, np.zeros((start, k))]), np.hstack([A_new_rows, A_block])])
        self.B1 = np.vstack([self.B1, B1_rows])
        self.B2 = np.vstack([self.B2, B2_rows])
        self.names += [f"{prefix}{i}" for i in range(k)]
        return start

    def filtered(self, weight: TransferWeight, C_in: np.ndarray, D_in: np.ndarray, prefix: str):
        """States of ``weight`` driven by the signal ``C_in x + D_in w``; returns its output
        ``(C, D11, D12)`` (``C`` padded to the grown state)."""
        Aw, Bw, Cw, Dw = weight.state_space()
        k = Aw.shape[0]
        start = self._grow(Bw @ C_in, Aw, Bw @ D_in, np.zeros((k, self.B2.shape[1])), prefix)
        C = np.hstack([Dw @ C_in, np.zeros((1, start - C_in.shape[1])), Cw])
        return C, Dw @ D_in, np.zeros((1, self.B2.shape[1]))

    def filtered_input(self, weight: TransferWeight, prefix: str):
        """States of ``weight`` driven by ``u``; returns its output ``(C, 0, D)``."""
        Aw, Bw, Cw, Dw = weight.state_space()
        k = Aw.shape[0]
        start = self._grow(np.zeros((k, self.n)), Aw, np.zeros((k, self.B1.shape[1])), Bw, prefix)
        C = np.hstack([np.zeros((1, start)), Cw])
        return C, None, Dw

    def output(self, C: np.ndarray, D11: np.ndarray, D12: np.ndarray) -> int:
        self._rows.append((C, D11, D12))
        return len(self._rows) - 1

    def outputs(self):
        C = np.vstack([np.hstack([c, np.zeros((1, self.n - c.shape[1]))]) for c, _, _ in self._rows])
        return C, np.vstack([d for _, d, _ in self._rows]), np.vstack([e for _, _, e in self._rows])

    def hold(self, Ah, Bh, Ch, Dh, n_plant: int) -> None:
        """The plant (first ``n_plant`` states) sees the held input ``Ch xh + Dh u``; the weights
        on ``u`` keep seeing the command."""
        k = Ah.shape[0]
        Bp = np.vstack([self.B2[:n_plant], np.zeros((self.n - n_plant, self.B2.shape[1]))])
        self.B2 = self.B2 - Bp + Bp @ Dh
        if k:
            col = Bp @ Ch
            self.A = np.vstack([np.hstack([self.A, col]), np.hstack([np.zeros((k, self.n)), Ah])])
            self.B1 = np.vstack([self.B1, np.zeros((k, self.B1.shape[1]))])
            self.B2 = np.vstack([self.B2, Bh])
            self.names += [f"hold{i}" for i in range(k)]


def paper_channel(gp: GeneralizedPlant) -> list[int]:
    """Rows of ``z`` that form the paper's performance channel ``[W_s y, -W_u u]``."""
    return list(gp.z_groups[0]) if gp.z_groups else list(range(gp.nz))
