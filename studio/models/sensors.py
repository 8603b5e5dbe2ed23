"""Sensors as data, and their discrete-time CasADi model at the loop's sampling rate.

A problem measures a list of *channels* (:class:`ChannelSpec`), each one of

* ``displacement`` of a level relative to the ground (m; a laser on a shaking table),
* ``acceleration`` of a level, absolute (m/s^2; an accelerometer),
* ``damper-displacement`` of a damper (m; an LVDT across it),
* ``damper-force`` of a damper (N; a load cell),

each with its own white noise (1 sigma), low-pass filter (a second-order Butterworth, bilinear
transform with pre-warping at the loop rate, or none) and sample rate (the loop's, or an integer
fraction of it: the channel is then sampled and held between its samples, before its filter).
From the filtered displacements come *velocities*: for each damper, the backward difference of its
filtered displacement (a damper-displacement channel, or the displacement channels of the levels
at its two ends), a filtered differentiation with a half-sample delay.

The controller sees the filtered channels in order, then the velocities
(:attr:`SensorSpec.measurement_names`). The paper's testbed is the default layout: lasers on the
base and the first floor, accelerometers on the base and the top floor, all through the same
18 Hz filter at 500 Hz, and the base velocity (:data:`RAW_NAMES`, :data:`MEASUREMENT_NAMES`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from studio.errors import StudioInputError

QUANTITIES = ("displacement", "acceleration", "damper-displacement", "damper-force")
_SUFFIX = {"displacement": "disp_m", "acceleration": "acc_m_s2", "damper-displacement": "disp_m",
           "damper-force": "force_n"}
_DOC = {"displacement": "displacement relative to the ground (m)", "acceleration": "absolute acceleration (m/s^2)",
        "damper-displacement": "damper displacement (m)", "damper-force": "damper force (N)"}

#: the default layout (the paper's testbed): raw channels, then the measurements the controller sees
RAW_NAMES = ("base_disp_m", "floor1_disp_m", "base_acc_m_s2", "floor2_acc_m_s2")
MEASUREMENT_NAMES = RAW_NAMES + ("base_vel_m_s",)
N_RAW = len(RAW_NAMES)
N_MEAS = len(MEASUREMENT_NAMES)


@dataclass(frozen=True)
class ChannelSpec:
    """One measured channel.

    ``index`` is the DOF (``displacement``, ``acceleration``) or the damper (damper channels),
    0-based; ``noise`` the white-noise level (1 sigma, the channel's SI unit), ``None`` for the
    :class:`SensorSpec` level of its kind; ``lowpass_hz`` the filter's cut-off, ``None`` for the
    :class:`SensorSpec` default, ``0`` for no filter; ``sample_rate_hz`` ``None`` for the loop rate.
    """

    quantity: str
    index: int
    name: str
    noise: float | None = None
    lowpass_hz: float | None = None
    sample_rate_hz: float | None = None

    @property
    def doc(self) -> str:
        return f"{self.name.rsplit('_', 2)[0]}: {_DOC[self.quantity]}"


@dataclass(frozen=True)
class VelocitySpec:
    """The backward difference (m/s) of the filtered channel ``plus`` minus the filtered channel
    ``minus`` (``-1``: none); the velocity of the dampers ``dampers`` (0-based)."""

    name: str
    plus: int
    minus: int = -1
    dampers: tuple[int, ...] = ()


@dataclass(frozen=True)
class SensorSpec:
    """Sampling, default filter and noise levels, and the channels of a problem's sensors.

    ``channels`` and ``velocities`` empty: the default layout, the paper's (see the module
    docstring); a problem fills them for its own structure (:func:`resolve_layout`).
    """

    sample_rate_hz: float = 500.0
    lowpass_hz: float = 18.0
    noise_disp_m: float = 2.0e-5
    noise_acc_m_s2: float = 0.01
    noise_force_n: float = 1.0
    channels: tuple[ChannelSpec, ...] = ()
    velocities: tuple[VelocitySpec, ...] = ()

    @property
    def dt(self) -> float:
        """Sample interval (s)."""
        return 1.0 / self.sample_rate_hz

    @property
    def layout(self) -> "SensorSpec":
        """This spec with the default layout filled in when it has no channels."""
        if self.channels:
            return self
        levels = ("base", "floor1", "floor2")
        return replace(self, channels=default_channels(levels), velocities=(VelocitySpec("base_vel_m_s", 0, -1, (0,)),))

    @property
    def raw_names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.layout.channels)

    @property
    def measurement_names(self) -> tuple[str, ...]:
        """What a controller reading the measurements gets: the filtered channels, then the velocities."""
        lay = self.layout
        return tuple(c.name for c in lay.channels) + tuple(v.name for v in lay.velocities)

    def noise_level(self, channel: ChannelSpec) -> float:
        if channel.noise is not None:
            return channel.noise
        return {"displacement": self.noise_disp_m, "damper-displacement": self.noise_disp_m,
                "acceleration": self.noise_acc_m_s2, "damper-force": self.noise_force_n}[channel.quantity]

    def cutoff(self, channel: ChannelSpec) -> float:
        """The channel's filter cut-off (Hz), 0 for none."""
        return self.lowpass_hz if channel.lowpass_hz is None else channel.lowpass_hz

    def hold_samples(self, channel: ChannelSpec) -> int:
        """Loop samples per sample of the channel (1: sampled every loop sample)."""
        if channel.sample_rate_hz is None:
            return 1
        return int(round(self.sample_rate_hz / channel.sample_rate_hz))

    def velocity_of(self, damper: int) -> str | None:
        """The name of the velocity measurement of damper ``damper`` (0-based), or ``None``."""
        for v in self.layout.velocities:
            if damper in v.dampers:
                return v.name
        return None

    def channels_for(self, names) -> list[ChannelSpec]:
        """The channels named ``names``, in that order."""
        by_name = {c.name: c for c in self.layout.channels}
        return [by_name[n] for n in names]

    def channel(self, quantity: str, index: int) -> str | None:
        """The name of the channel measuring ``quantity`` at ``index``, or ``None``."""
        for c in self.layout.channels:
            if c.quantity == quantity and c.index == index:
                return c.name
        return None


def channel_name(quantity: str, index: int, levels, damper_names) -> str:
    where = levels[index] if quantity in ("displacement", "acceleration") else damper_names[index]
    return f"{where}_{_SUFFIX[quantity]}"


def default_channels(levels) -> tuple[ChannelSpec, ...]:
    """The paper's pattern on any structure: displacements of the two lowest levels,
    accelerations of the lowest and the top level."""
    n = len(levels)
    idx = [("displacement", 0)] + ([("displacement", 1)] if n > 1 else []) + [("acceleration", 0)]
    if n > 1:
        idx.append(("acceleration", n - 1))
    return tuple(ChannelSpec(q, i, channel_name(q, i, levels, ())) for q, i in idx)


def resolve_layout(spec: SensorSpec, levels, damper_names, damper_between, where: str = "[sensors]") -> SensorSpec:
    """``spec`` with its channels (the default pattern if none) checked against the structure,
    named, and the damper velocities derived.

    Parameters
    ----------
    levels : DOF names bottom up
    damper_names : one name per damper
    damper_between : per damper, the levels ``(i, j)`` it connects (0 the ground), or ``None``
        for a damper given by a ``damper_location`` column (its velocity then needs a
        damper-displacement channel)
    """
    channels = spec.channels or default_channels(levels)
    n, nd = len(levels), len(damper_names)
    named = []
    for c in channels:
        if c.quantity not in QUANTITIES:
            raise StudioInputError(f"{where}: unknown measured quantity {c.quantity!r}; known: {', '.join(QUANTITIES)}")
        limit = n if c.quantity in ("displacement", "acceleration") else nd
        if not 0 <= c.index < limit:
            raise StudioInputError(f"{where}: channel {c.quantity} at index {c.index} does not exist "
                                   f"({limit} {'levels' if limit == n else 'dampers'})")
        named.append(replace(c, name=channel_name(c.quantity, c.index, levels, damper_names)))
    names = [c.name for c in named]
    dup = sorted({x for x in names if names.count(x) > 1})
    if dup:
        raise StudioInputError(f"{where}: channel(s) {', '.join(dup)} measured twice")
    for c in named:
        cut = spec.cutoff(c)
        if cut < 0 or (cut > 0 and cut >= spec.sample_rate_hz / 2):
            raise StudioInputError(f"{where}: channel {c.name}: lowpass_hz {cut} must be 0 (no filter) or below the "
                                   f"Nyquist frequency {spec.sample_rate_hz / 2:g} Hz")
        if spec.noise_level(c) < 0 or not math.isfinite(spec.noise_level(c)):
            raise StudioInputError(f"{where}: channel {c.name}: noise must be a finite number >= 0")
        if c.sample_rate_hz is not None:
            k = spec.sample_rate_hz / c.sample_rate_hz
            if not (c.sample_rate_hz > 0 and k >= 1 and abs(k - round(k)) < 1e-9):
                raise StudioInputError(f"{where}: channel {c.name}: sample_rate_hz {c.sample_rate_hz:g} must divide "
                                       f"the loop rate {spec.sample_rate_hz:g} Hz")
    disp_at = {c.index: i for i, c in enumerate(named) if c.quantity == "displacement"}
    ddisp = {c.index: i for i, c in enumerate(named) if c.quantity == "damper-displacement"}
    velocities: dict[tuple[int, int], VelocitySpec] = {}
    for j in range(nd):
        if j in ddisp:
            key, name = (ddisp[j], -1), f"{damper_names[j]}_vel_m_s"
        elif damper_between[j] is not None:
            lo, hi = damper_between[j]
            if hi - 1 not in disp_at or (lo > 0 and lo - 1 not in disp_at):
                continue
            key = (disp_at[hi - 1], disp_at[lo - 1] if lo > 0 else -1)
            name = f"{levels[hi - 1]}_vel_m_s" if lo == 0 else f"{damper_names[j]}_vel_m_s"
        else:
            continue
        old = velocities.get(key)
        velocities[key] = VelocitySpec(old.name if old else name, key[0], key[1], (old.dampers if old else ()) + (j,))
    return replace(spec, channels=tuple(named), velocities=tuple(velocities.values()))


def lowpass_ss(cutoff_hz: float, fs_hz: float, order: int = 2):
    """Discrete state space ``(A, B, C, D)`` of a Butterworth low-pass (bilinear, pre-warped).

    The steps of SciPy's ``signal.butter(order, cutoff_hz, fs=fs_hz)`` and ``signal.tf2ss``
    (analogue prototype poles, pre-warped cutoff, bilinear map, controller canonical form), in
    numpy: importing ``scipy.signal`` costs most of a second in every process that builds a sensor
    model (each worker of a study). ``tests/test_sensors.py`` checks the result against SciPy's.
    """
    if not (0.0 < cutoff_hz < fs_hz / 2.0):
        raise ValueError(f"low-pass cutoff {cutoff_hz!r} Hz must lie between 0 and half the sample rate "
                         f"{fs_hz!r} Hz")
    fs = 2.0  # SciPy normalises the frequencies to a sample rate of 2
    warped = 2 * fs * np.tan(np.pi * (cutoff_hz / (fs_hz / 2)) / fs)
    m = np.arange(-order + 1, order, 2, dtype=np.float64)
    poles = warped * -np.exp(1j * np.pi * m / (2 * order))  # the prototype's, moved to the cutoff
    gain = warped ** order
    fs2 = 2.0 * fs
    poles_z = (fs2 + poles) / (fs2 - poles)
    gain_z = gain * np.real(1.0 / np.prod(fs2 - poles))
    b = gain_z * np.poly(-np.ones(order))
    a = np.poly(poles_z)
    A = np.r_[-np.array([a[1:]]), np.eye(order - 1, order)]
    B = np.eye(order, 1)
    C = b[None, 1:] - np.outer(b[:1], a[1:])
    D = np.array([[b[0]]])
    return A, B, C, D


@dataclass(frozen=True)
class SensorModel:
    """Sample-and-hold, low-pass filters and velocities of a :class:`SensorSpec`.

    State layout, channel by channel: ``[counter, held value]`` for a channel slower than the
    loop, then its filter states; after the channels, the previous filtered displacement of each
    velocity.
    """

    spec: SensorSpec

    @property
    def layout(self) -> SensorSpec:
        return self.spec.layout

    @property
    def channels(self) -> tuple[ChannelSpec, ...]:
        return self.layout.channels

    @property
    def filter(self):
        """The default filter (the :class:`SensorSpec`'s ``lowpass_hz``) as ``(A, B, C, D)``."""
        return lowpass_ss(self.spec.lowpass_hz, self.spec.sample_rate_hz)

    def channel_filter(self, channel: ChannelSpec):
        """``(A, B, C, D)`` of the channel's filter; ``None`` for an unfiltered channel."""
        cut = self.spec.cutoff(channel)
        return lowpass_ss(cut, self.spec.sample_rate_hz) if cut > 0 else None

    @property
    def n_filter(self) -> int:
        return self.filter[0].shape[0]

    @property
    def n_raw(self) -> int:
        return len(self.channels)

    @property
    def n_meas(self) -> int:
        return len(self.channels) + len(self.layout.velocities)

    @property
    def raw_names(self) -> tuple[str, ...]:
        return self.spec.raw_names

    @property
    def measurement_names(self) -> tuple[str, ...]:
        return self.spec.measurement_names

    def _channel_states(self, channel: ChannelSpec) -> int:
        f = self.channel_filter(channel)
        return (2 if self.spec.hold_samples(channel) > 1 else 0) + (f[0].shape[0] if f is not None else 0)

    @property
    def n_states(self) -> int:
        return sum(self._channel_states(c) for c in self.channels) + len(self.layout.velocities)

    def initial_state(self) -> np.ndarray:
        return np.zeros(self.n_states)

    def noise_std(self) -> np.ndarray:
        """The noise level of every raw channel (1 sigma, SI units)."""
        return np.array([self.spec.noise_level(c) for c in self.channels])

    def raw_channels(self, q, acc, damper_disp, damper_force):
        """The raw channels (before noise) from the DOF displacements ``q`` (m), the absolute
        accelerations ``acc`` (m/s^2), the damper displacements (m) and forces (N)."""
        source = {"displacement": q, "acceleration": acc, "damper-displacement": damper_disp,
                  "damper-force": damper_force}
        return ca.vertcat(*[source[c.quantity][c.index] for c in self.channels])

    def step_function(self) -> ca.Function:
        """``(state, raw[n_raw]) -> (state_next, measurements[n_meas])``."""
        s = ca.SX.sym("s", self.n_states)
        raw = ca.SX.sym("raw", self.n_raw)
        nxt, out, k = [], [], 0
        for i, c in enumerate(self.channels):
            value = raw[i]
            hold = self.spec.hold_samples(c)
            if hold > 1:
                counter, held = s[k], s[k + 1]
                value = ca.if_else(counter == 0, raw[i], held)
                nxt += [ca.if_else(counter >= hold - 1, 0, counter + 1), value]
                k += 2
            f = self.channel_filter(c)
            if f is None:
                out.append(value)
                continue
            A, B, C, D = (ca.DM(m) for m in f)
            nf = f[0].shape[0]
            xi = s[k:k + nf]
            nxt.append(ca.mtimes(A, xi) + B * value)
            out.append(ca.mtimes(C, xi) + D * value)
            k += nf
        for v in self.layout.velocities:
            d = out[v.plus] if v.minus < 0 else out[v.plus] - out[v.minus]
            out.append((d - s[k]) * self.spec.sample_rate_hz)
            nxt.append(d)
            k += 1
        return ca.Function("sensors", [s, raw], [ca.vertcat(*nxt), ca.vertcat(*out)],
                           ["s", "raw"], ["s_next", "meas"])
