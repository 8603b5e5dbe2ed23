"""Design settings of every stage, as carried by a problem's ``[design.*]`` tables.

Each stage of the pipeline has one frozen settings dataclass, the one place where its defaults
live: :class:`IdentificationSettings` (``[design.identification]``), :class:`LPVSettings`
(``[design.lpv]``), :class:`LPVH2Settings` (``[design.lpv_h2]``), :class:`ClippedOptimalSettings`
(``[design.clipped_optimal]``) and :class:`NMPCSettings` (``[design.nmpc]``), gathered in
:class:`DesignSettings` (``problem.design``). The CLI and the API read their defaults from the
problem. :func:`settings_from_table` parses a table strictly: an unknown key is an error that
names it and suggests the nearest known one, a value of the wrong type names the field.

All values SI (s, m, m/s, m/s^2, V, Hz) unless the name says otherwise.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import typing
from dataclasses import dataclass, field

from studio.errors import StudioInputError


def unknown_key_message(key: str, known, where: str, what: str = "field") -> str:
    """``"<where>: unknown <what> 'tme_scale' (did you mean 'time_scale'?); known: ..."``."""
    known = sorted(known)
    close = difflib.get_close_matches(key, known, n=1, cutoff=0.6)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    return f"{where}: unknown {what} {key!r}{hint}; known: {', '.join(known)}"


def check_keys(table: dict, known, where: str, what: str = "field") -> None:
    """Raise :class:`StudioInputError` for the first key of ``table`` not in ``known``."""
    for key in table:
        if key not in known:
            raise StudioInputError(unknown_key_message(key, known, where, what))


def _coerce(value, annotation, name: str, where: str):
    """``value`` as the field's type (``int``, ``float``, ``bool``, ``str``, ``tuple[float, ...]``,
    ``tuple[str, ...]``, optionally ``| None``), or a :class:`StudioInputError` naming the field."""
    args = typing.get_args(annotation)
    if type(None) in args:
        annotation = next(a for a in args if a is not type(None))
    origin = typing.get_origin(annotation)

    def bad(kind: str):
        return StudioInputError(f"{where}: field '{name}' must be {kind}, got {value!r}")

    if annotation is bool:
        if not isinstance(value, bool):
            raise bad("true or false")
        return value
    if annotation is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad("an integer")
        return value
    if annotation is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise bad("a finite number")
        return float(value)
    if annotation is str:
        if not isinstance(value, str):
            raise bad("a string")
        return value
    if origin is tuple:
        item = typing.get_args(annotation)[0]
        if not isinstance(value, (list, tuple)):
            raise bad("a list of strings" if item is str else "a list of numbers")
        return tuple(_coerce(v, item, f"{name}[{i}]", where) for i, v in enumerate(value))
    raise TypeError(f"settings field {name}: unsupported type {annotation!r}")


def settings_from_table(cls, table: dict, where: str):
    """An instance of the settings dataclass ``cls`` from a TOML table: the defaults, replaced by
    the table's values (each checked against its field's type), then ``validate()``."""
    if not isinstance(table, dict):
        raise StudioInputError(f"{where}: must be a table of settings, got {table!r}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    check_keys(table, fields, where)
    hints = typing.get_type_hints(cls)
    values = {k: _coerce(v, hints[k], k, where) for k, v in table.items()}
    out = cls(**values)
    out.validate(where=where)
    return out


def settings_as_table(settings) -> dict:
    """The fields that differ from the defaults, as a TOML-ready table (the inverse of
    :func:`settings_from_table`)."""
    default = type(settings)()
    out = {}
    for f in dataclasses.fields(settings):
        v = getattr(settings, f.name)
        if v != getattr(default, f.name) and v is not None:
            out[f.name] = list(v) if isinstance(v, tuple) else v
    return out


def _check_numbers(settings, where: str, positive=(), nonneg=(), positive_int=(), optional=()) -> None:
    """Raise naming the first field that is not a positive integer (``positive_int``), a
    positive or a non-negative finite number; the fields in ``optional`` may also be ``None``."""
    for name in positive_int:
        value = getattr(settings, name)
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise StudioInputError(f"{where}: field '{name}' must be a positive integer, got {value!r}")
    for name in tuple(positive) + tuple(nonneg):
        value = getattr(settings, name)
        if value is None and name in optional:
            continue
        ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
        if not ok or (value <= 0 if name in positive else value < 0):
            kind = "positive" if name in positive else "non-negative"
            raise StudioInputError(f"{where}: field '{name}' must be a {kind} number, got {value!r}")


def _check_choice(settings, name: str, choices, where: str) -> None:
    value = getattr(settings, name)
    if value not in choices:
        raise StudioInputError(f"{where}: field '{name}' is {value!r}; known: {', '.join(choices)}")


class _Settings:
    """The common methods of the settings dataclasses: list values of their tuple fields become
    tuples (a list from the API, as a TOML table gives one), and ``replace`` returns a validated
    copy."""

    def __post_init__(self):
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, list) and str(f.type).startswith("tuple"):
                object.__setattr__(self, f.name, tuple(value))

    def replace(self, **changes):
        fields = {f.name for f in dataclasses.fields(self)}
        for key in changes:
            if key not in fields:
                raise StudioInputError(unknown_key_message(key, fields, type(self).__name__, "option"))
        return dataclasses.replace(self, **changes).validate()


LPV_OBJECTIVES = ("modal", "gamma")
LPV_BASES = ("abs", "affine", "constant", "quadratic")
LPV_SOLVERS = ("CLARABEL", "SCS")
LPV_GRID_SPACINGS = ("graded", "uniform")
LPV_HOLDS = ("filter", "pade", "none")
LPV_BALANCINGS = ("system", "state")
#: the fields of :class:`LPVSettings` that shape the weights ``W_s``, ``W_u``
LPV_WEIGHT_FIELDS = ("ws_gain", "ws_freq_hz", "ws_damping", "wu_gain", "wu_corner_hz")
#: the fields of :class:`LPVSettings` that blend more measurements into the LPV's input
LPV_MEASUREMENT_GAINS = ("drift_gain", "velocity_gain")
#: the named LPV designs (``studio design lpv --design NAME``, ``--controller NAME``)
LPV_NAMES = ("lpv", "lpv_paper")


@dataclass(frozen=True)
class LPVSettings(_Settings):
    """The gridded, rate-bounded LPV H-infinity design (:func:`studio.synthesis.design_lpv`).

    Two designs have names: ``lpv`` (these defaults, the studio's design) and ``lpv_paper``
    (:meth:`paper`, the paper's procedure taken literally). ``docs/synthesis.md`` explains every
    choice with measured figures.

    Design problem
    --------------
    name : the design's name in tables and files (``"lpv"`` or ``"lpv_paper"``)
    grid_points : design grid points over ``[-rho_max, rho_max]`` (odd: a point at 0)
    grid_spacing : ``"graded"`` (uniform in ``log(1 + |rho|/eps)``: the Coulomb secant
        ``f_a/(|rho| + eps)`` changes by the same factor over every interval) or ``"uniform"``
    rho_max : range of the scheduling parameter, the base velocity (m/s)
    rate_bound : ``|d rho/dt| <= rate_bound`` (m/s^2)
    eps : quasi-LPV ``sign(rho)/rho -> 1/(|rho| + eps)`` (m/s); ``None``: the plant model's
        :data:`studio.models.plant.LPV_EPS`
    basis : basis of ``Y(rho)``: ``"affine"`` the paper's ``Y0 + rho Y1``, ``"abs"`` adds
        ``|rho| Y2``
    objective : second objective at the backed-off gamma, ``"modal"`` (per-point bounds of a
        modal channel) or ``"gamma"`` (none: the paper's procedure)
    backoff : ``gamma <= (1 + backoff) gamma_opt`` in the later stages
    modal_band_hz : band-pass corners (Hz) of the modal channel ``W_m``; empty: ``W_m = 1`` (the
        transmissibility itself)
    modal_penalty : price of the voltage in the modal group (per V, in the units of ``z``)
    sensor_noise : measurement noise of the later stages (m/s^2 on the filtered ``y`` per m/s^2
        of ground acceleration); it sets how fast the controller's estimate of the filtered
        measurement is, so its fastest pole
    static_control_weight : replace ``W_u(s)`` by its peak gain in the later stages
        (``||W_u u|| <= ||W_u||_inf ||u||``: a bound with the constant implies the paper's)
    sampled_loop : put the sensor filter and the hold of the 500 Hz loop into the design model
    hold : the zero-order hold's model, ``"filter"`` (its half-sample delay folded into the
        filter), ``"pade"`` (first order) or ``"none"``

    Weights and measurements (what ``studio tune lpv`` tunes)
    ---------------------------------------------------------
    ws_gain : gain of the performance weight on ``a_2`` (m/s^2),
        ``W_s(s) = ws_gain (w^2 / 10) / (s^2 + 2 zeta w s + w^2)`` with ``w = 2 pi ws_freq_hz``,
        ``zeta = ws_damping``; the defaults are the paper's ``1 / (s^2 + s + 10)``
    ws_freq_hz, ws_damping : corner (Hz) and damping ratio of ``W_s``
    wu_gain : control weight ``W_u(s) = wu_gain s / (s + 2 pi wu_corner_hz)`` (1/V); the paper's
        ``1.2e-4 s / (s + 40)``
    wu_corner_hz : corner (Hz) of ``W_u``
    drift_gain, velocity_gain : which measurements the LPV reads: its measured output is
        ``y = -(a_2 + drift_gain x_b + velocity_gain v_b)`` with ``a_2`` the absolute top-floor
        acceleration (m/s^2), ``x_b`` the damper's (base) displacement (m) and ``v_b`` its
        velocity, the scheduling parameter (m/s); gains in 1/s^2 and 1/s. 0 and 0: the paper's
        one accelerometer. The performance channels stay on ``a_2``.

    Back-off and conditioning
    -------------------------
    conditioning_backoff : the conditioning stage lets the second objective's bounds rise by
        this fraction
    conditioning_level : the conditioning stage keeps ``X, Y <= level I`` with ``level`` this
        many times the largest eigenvalue of the second stage's ``X`` and ``Y``
    level_weight : weight of that ``level`` beside the mean modal bound in the second stage
    variable_bound : safety box ``X, Y <= variable_bound I`` (scaled units); the design reports
        how far its solution stays from it
    reconstruction_relax : the controller is rebuilt at bounds ``1 + relax`` times those solved for
    pole_limit_fraction : limit of the controller's fastest pole, as a fraction of Nyquist

    Numerics
    --------
    solver : SDP solver, ``"CLARABEL"`` or ``"SCS"``
    balancing : state scaling, ``"system"`` (the state rows and columns of ``[A B; C 0]``) or
        ``"state"`` (``A`` alone, Osborne)
    exploit_symmetry : use the mirror symmetry ``rho -> -rho`` when the problem has it
    margin : strictness margin of the LMIs (relative)
    verify_density : frozen-point checks per design-grid interval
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
    modal_band_hz: tuple[float, ...] = ()
    modal_penalty: float = 0.1
    sensor_noise: float = 0.5
    static_control_weight: bool = True
    sampled_loop: bool = True
    hold: str = "filter"
    conditioning_backoff: float = 0.1
    conditioning_level: float = 8.0
    level_weight: float = 1e-4
    variable_bound: float = 1e6
    reconstruction_relax: float = 0.05
    pole_limit_fraction: float = 0.2
    solver: str = "CLARABEL"
    balancing: str = "system"
    exploit_symmetry: bool = True
    margin: float = 1e-7
    verify_density: int = 10
    ws_gain: float = 1.0
    ws_freq_hz: float = 0.5032921210448704      # sqrt(10) / (2 pi)
    ws_damping: float = 0.15811388300841897     # 1 / (2 sqrt(10))
    wu_gain: float = 1.2e-4
    wu_corner_hz: float = 6.366197723675814     # 40 / (2 pi)
    drift_gain: float = 0.0
    velocity_gain: float = 0.0

    def paper(self=None) -> "LPVSettings":
        """The paper's procedure (``lpv_paper``) on this design's grid size, range and rate bound:
        its weights on the plant alone, ``Y0 + rho Y1``, ``gamma`` only, a uniform grid. The one
        addition is measurement noise at the accelerometer's level (0.01 m/s^2 per m/s^2): with
        ``D21 = 0`` the filter side of the problem is singular and the rebuilt controller does not
        even stabilise every frozen loop (measured on the identified damper: 106 of 221 points).

        The paper's weights and its one accelerometer are restored whatever this design's
        (a tuned ``[design.lpv]`` changes them, :data:`LPV_WEIGHT_FIELDS`,
        :data:`LPV_MEASUREMENT_GAINS`). Called on the class (``LPVSettings.paper()``) it starts
        from the defaults."""
        base = self if isinstance(self, LPVSettings) else LPVSettings()
        own = {f: getattr(LPVSettings, f) for f in LPV_WEIGHT_FIELDS + LPV_MEASUREMENT_GAINS}
        return dataclasses.replace(base, name="lpv_paper", grid_spacing="uniform", basis="affine", objective="gamma",
                                   sampled_loop=False, static_control_weight=False, sensor_noise=0.01,
                                   modal_penalty=0.0, **own).validate()

    def named(self, name: str) -> "LPVSettings":
        """``"lpv"``: these settings; ``"lpv_paper"``: :meth:`paper`."""
        if name == "lpv":
            return self
        if name == "lpv_paper":
            return self.paper()
        raise StudioInputError(f"unknown LPV design {name!r}; known: {', '.join(LPV_NAMES)}")

    def to_dict(self) -> dict:
        """Every field (a design file's ``settings``); :meth:`from_dict` reads it back."""
        d = dataclasses.asdict(self)
        d["modal_band_hz"] = list(self.modal_band_hz)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "LPVSettings":
        known = {f.name for f in dataclasses.fields(cls)}
        kw = {k: v for k, v in d.items() if k in known}
        if "modal_band_hz" in kw:
            kw["modal_band_hz"] = tuple(float(x) for x in (kw["modal_band_hz"] or ()))
        return cls(**kw).validate(where="design file settings")

    def validate(self, where: str = "LPV settings") -> "LPVSettings":
        _check_numbers(self, where, positive=("rho_max", "rate_bound", "eps", "conditioning_level", "variable_bound",
                                               "pole_limit_fraction", *LPV_WEIGHT_FIELDS),
                       nonneg=("backoff", "sensor_noise", "modal_penalty", "conditioning_backoff", "level_weight",
                               "margin"),
                       optional=("eps",), positive_int=("grid_points", "verify_density"))
        for name_ in LPV_MEASUREMENT_GAINS:
            value = getattr(self, name_)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise StudioInputError(f"{where}: field '{name_}' must be a finite number, got {value!r}")
        if self.grid_points < 3:
            raise StudioInputError(f"{where}: field 'grid_points' must be at least 3, got {self.grid_points}")
        if self.verify_density < 2:
            raise StudioInputError(f"{where}: field 'verify_density' must be at least 2, got {self.verify_density}")
        if not isinstance(self.reconstruction_relax, (int, float)) or not 0 < self.reconstruction_relax < 1:
            raise StudioInputError(f"{where}: field 'reconstruction_relax' must be in (0, 1), "
                                   f"got {self.reconstruction_relax!r}")
        if self.conditioning_level <= 1 or self.pole_limit_fraction > 1 or self.margin >= 1:
            raise StudioInputError(f"{where}: fields 'conditioning_level' (> 1), 'pole_limit_fraction' (<= 1) and "
                                   f"'margin' (< 1) out of range: {self.conditioning_level}, "
                                   f"{self.pole_limit_fraction}, {self.margin}")
        for name_, choices in (("objective", LPV_OBJECTIVES), ("basis", LPV_BASES), ("solver", LPV_SOLVERS),
                               ("grid_spacing", LPV_GRID_SPACINGS), ("hold", LPV_HOLDS),
                               ("balancing", LPV_BALANCINGS), ("name", LPV_NAMES)):
            _check_choice(self, name_, choices, where)
        for name_ in ("static_control_weight", "sampled_loop", "exploit_symmetry"):
            if not isinstance(getattr(self, name_), bool):
                raise StudioInputError(f"{where}: field '{name_}' must be true or false, got {getattr(self, name_)!r}")
        band = self.modal_band_hz
        if len(band) not in (0, 2) or (len(band) == 2 and not 0 < band[0] < band[1]):
            raise StudioInputError(f"{where}: field 'modal_band_hz' must be [low, high] Hz with 0 < low < high, or "
                                   f"[] for the transmissibility itself, got {list(band)}")
        return self


@dataclass(frozen=True)
class IdentificationSettings(_Settings):
    """The damper identification experiment (simulated, :func:`studio.identification.simulate_experiment`)
    and its fit (:func:`studio.identification.identify`).

    The table plays a chirp from ``chirp_f0_hz`` to ``chirp_f1_hz`` over ``duration_s`` with peak
    acceleration ``peak_table_acc_m_s2`` while the damper voltage is a sine of
    ``voltage_freq_hz`` around ``voltage_offset_v`` with amplitude ``voltage_amplitude_v``;
    ``voltage_noise_v`` is the white noise (1 sigma) on the recorded voltage (a 12-bit DAQ on
    +-10 V is 5 mV per count). ``starts``: IPOPT multi-start points of the nonlinear fit.
    """

    chirp_f0_hz: float = 1.0
    chirp_f1_hz: float = 10.0
    duration_s: float = 70.0
    peak_table_acc_m_s2: float = 2.0
    voltage_freq_hz: float = 2.0
    voltage_offset_v: float = 2.5
    voltage_amplitude_v: float = 2.5
    voltage_noise_v: float = 0.01
    starts: int = 20

    def validate(self, where: str = "identification settings") -> "IdentificationSettings":
        _check_numbers(self, where, positive=("chirp_f0_hz", "chirp_f1_hz", "duration_s", "peak_table_acc_m_s2",
                                              "voltage_freq_hz"),
                       nonneg=("voltage_offset_v", "voltage_amplitude_v", "voltage_noise_v"), positive_int=("starts",))
        if self.chirp_f1_hz <= self.chirp_f0_hz:
            raise StudioInputError(f"{where}: field 'chirp_f1_hz' ({self.chirp_f1_hz}) must be above 'chirp_f0_hz' "
                                   f"({self.chirp_f0_hz})")
        return self


CLIPPED_VELOCITY_SOURCES = ("measured", "estimated")
CLIPPED_FORCE_ESTIMATES = ("model", "corrected")
CLIPPED_VOLTAGE_LAWS = ("switched", "continuous")


@dataclass(frozen=True)
class ClippedOptimalSettings(_Settings):
    """The clipped-optimal (LQG) design (:func:`studio.controllers.clipped_optimal.design_clipped_optimal`).

    acc_weight, drift_weight, force_weight : dimensionless factors on Bryson's-rule weights of
        the top-floor acceleration, the base drift and the damper force
    design_pga_g : PGA (g) of the design ground motion; ``None``: the mean of the problem's
        cases (0.4 g without cases)
    ground_band_hz : corner (Hz) of the Gauss-Markov model of the ground acceleration
    velocity_source : base velocity in the force model, ``"measured"`` or ``"estimated"``
    force_estimate : ``"model"`` or ``"corrected"`` force in the switching law
    voltage_law : ``"switched"`` (Dyke et al.: 0 or ``v_max``) or ``"continuous"`` (the voltage
        whose model force is the desired force, clipped to ``[0, v_max]``)
    estimator_channels : the channels the Kalman filter reads (names of the problem's
        displacement, acceleration and damper-displacement channels); empty: all of them
    """

    acc_weight: float = 1.0
    drift_weight: float = 1.0
    force_weight: float = 1.0
    design_pga_g: float | None = None
    ground_band_hz: float = 20.0
    velocity_source: str = "measured"
    force_estimate: str = "model"
    voltage_law: str = "switched"
    estimator_channels: tuple[str, ...] = ()

    def validate(self, where: str = "clipped-optimal settings") -> "ClippedOptimalSettings":
        _check_numbers(self, where, positive=("acc_weight", "force_weight", "ground_band_hz", "design_pga_g"),
                       optional=("design_pga_g",),
                       nonneg=("drift_weight",))
        _check_choice(self, "velocity_source", CLIPPED_VELOCITY_SOURCES, where)
        _check_choice(self, "force_estimate", CLIPPED_FORCE_ESTIMATES, where)
        _check_choice(self, "voltage_law", CLIPPED_VOLTAGE_LAWS, where)
        names = self.estimator_channels
        if not isinstance(names, tuple) or not all(isinstance(n, str) and n for n in names):
            raise StudioInputError(f"{where}: field 'estimator_channels' must be a list of channel names, "
                                   f"got {names!r}")
        if len(set(names)) != len(names):
            raise StudioInputError(f"{where}: field 'estimator_channels' names a channel twice: {list(names)}")
        return self


LPV_H2_PASSIVE = ("inverted", "scheduled")
LPV_H2_DISCRETISATIONS = ("tustin", "sampled")


@dataclass(frozen=True)
class LPVH2Settings(_Settings):
    """The observer-based LPV H2 design in force coordinates
    (:func:`studio.synthesis.h2.design_lpv_h2`, ``docs/lpv-h2.md``).

    The design model has the damper force as its input; the voltage is the damper model's inverse
    at the measured velocity, ``v = clip((f - F(xd, 0)) / (dF/dv)(xd), 0, v_max)``.

    passive : ``"inverted"`` (the passive force ``F(xd, 0 V)`` is part of the inverse, the design
        model is the bare structure) or ``"scheduled"`` (the model carries the passive secant
        ``k(rho) = F(rho, 0) / rho`` over ``[0, rho_max]``, a polytope of two vertices, and the
        controller is scheduled on it)
    eps : the secant's ``eps`` (m/s) of the scheduled model (``k = f_a / (|rho| + eps) + ...``)
    rho_max : range of the scheduled model (m/s)
    drift_weight : weight of the base drift in the performance output (1/s^2: m to m/s^2)
    force_weight : weight of the controllable damper force in it ((m/s^2)/N)
    acc_noise : intensity of the accelerometer's noise in the design model (m/s^2 sqrt(s))
    drift_noise : intensity of the base-drift sensor's noise (m sqrt(s))
    ground_hz, ground_damping : Kanai-Tajimi filter of the design ground acceleration (Hz, 1),
        driven by white noise of intensity ``ground_intensity`` (m/s^2 sqrt(s))
    force_error_n, force_error_tau_s : a first-order force error ``dF' = -dF/tau + w`` acting
        like the damper force, ``w`` of intensity ``force_error_n`` (N sqrt(s)); it lets the
        observer follow what the force model misses (stiction, the measured velocity's delay)
    sensor_filters : model the problem's low-pass filters of the channels it reads
    extra_channels : displacement or acceleration channels read besides the top level's
        acceleration and the damper's displacement (names of the problem's channels; noise
        ``drift_noise`` each displacement, ``acc_noise`` each acceleration)
    disturbance_feedback : the asked force feeds back the estimated disturbance states (ground
        filter, force error) too, as the H2 optimum does; ``False``: the structure's states only,
        as clipped-optimal control's LQR does (the estimates still shape the observer)
    voltage_law : ``"continuous"`` (the model's inverse at the asked force, clipped) or
        ``"switched"`` (Dyke et al.: ``v_max`` while the asked force is beyond the model force
        at the voltage applied, in the direction the damper pushes, else 0)
    discretisation : ``"tustin"`` (a continuous-time design, run as its bilinear transform; the
        certificate is on the continuous loop) or ``"sampled"`` (the exact sampled-data design
        of the zero-order-hold model at the loop's period: the LQR of the cost integrated over
        each sample and the current-estimator Kalman filter; the certificate is on the sampled
        loop itself; ``passive = "inverted"`` only)
    force_estimate : the damper force that Dyke's switch compares with the asked one:
        ``"model"`` (the model force at the voltage applied) or ``"corrected"`` (plus the
        observer's estimate of the force error ``dF``, as clipped-optimal control's option)
    """

    passive: str = "inverted"
    eps: float = 0.02
    rho_max: float = 0.4
    drift_weight: float = 10.0
    force_weight: float = 0.1
    acc_noise: float = 0.05
    drift_noise: float = 1e-3
    ground_hz: float = 1.0
    ground_damping: float = 0.6
    ground_intensity: float = 1.0
    force_error_n: float = 1.0
    force_error_tau_s: float = 0.5
    sensor_filters: bool = True
    disturbance_feedback: bool = True
    voltage_law: str = "continuous"
    extra_channels: tuple[str, ...] = ()
    discretisation: str = "tustin"
    force_estimate: str = "model"

    def validate(self, where: str = "LPV H2 settings") -> "LPVH2Settings":
        _check_numbers(self, where, positive=("eps", "rho_max", "force_weight", "acc_noise", "drift_noise",
                                              "ground_hz", "ground_damping", "ground_intensity",
                                              "force_error_tau_s"),
                       nonneg=("drift_weight", "force_error_n"))
        _check_choice(self, "passive", LPV_H2_PASSIVE, where)
        _check_choice(self, "voltage_law", CLIPPED_VOLTAGE_LAWS, where)
        _check_choice(self, "discretisation", LPV_H2_DISCRETISATIONS, where)
        _check_choice(self, "force_estimate", CLIPPED_FORCE_ESTIMATES, where)
        if self.discretisation == "sampled" and self.passive != "inverted":
            raise StudioInputError(f"{where}: field 'discretisation' is 'sampled', which needs passive = 'inverted' "
                                   f"(the sampled-data design is LTI; passive is {self.passive!r})")
        return self


GROUND_PREDICTIONS = ("decay", "zero", "hold")


@dataclass(frozen=True)
class NMPCSettings(_Settings):
    """One NMPC design.

    Prediction model
    ----------------
    horizon : number of prediction intervals ``N``
    interval_samples : prediction interval as a multiple of the 2 ms control sample
        (``h = interval_samples * dt``); the horizon covers ``N h`` seconds
    rk4_substeps : classical RK4 steps per prediction interval
    smooth_delta_m_s : ``sign(xd) -> tanh(xd / delta)`` in the damper model of the optimiser (m/s)
    ground_prediction : the unknown future ground acceleration over the horizon:
        ``"decay"`` (the conditional mean of the estimator's Gauss-Markov ground model,
        ``ag(t) = ag_hat exp(-2 pi ground_band_hz t)``), ``"zero"`` or ``"hold"`` (``ag_hat``)
    hold_force_error : keep the estimated damper-force model error ``dF`` constant over the
        horizon (``True``) or drop it from the prediction (``False``)

    Cost (each term summed over the nodes ``t_1 .. t_N`` of the horizon)
    ----------------------------------------------------------------------
    ``0.5 sum (a2 / acc_scale)^2 + drift_weight (x_b / drift_scale)^2
    + stroke_weight (max(0, |x_b| - stroke) / stroke)^2
    + 0.5 rate_weight sum ((u_j - u_{j-1}) / v_max)^2 + 0.5 terminal_weight * E(x_N) / energy_scale``
    with ``a2`` the absolute 2nd-floor acceleration (m/s^2), ``x_b`` the base drift (m), the
    stroke the problem's ``damper.stroke_m`` (soft constraint, squared-hinge penalty), ``u_{-1}``
    the voltage applied at the previous sample, ``E`` the structure's mechanical energy (J).

    Estimator (constant-gain extended Kalman filter)
    ------------------------------------------------
    design_pga_g : design ground motion (g): stationary RMS ``g pga / peak_factor`` of the
        Gauss-Markov ground-acceleration state with corner ``ground_band_hz``
    force_error_time_s : the force-model error ``dF`` is a random walk that may move by the
        damper's force range in this time

    Solvers
    -------
    qp_iterations : most active-set / projected-Newton iterations of the RTI's box-constrained QP
        per sample, which bound its run time (with 3 the generated step needs at most 141k
        instructions on a Cortex-M7, ``benchmarks/embedded.py``); at the cap the last iterate,
        feasible and no costlier than the warm start, is applied and the next samples carry on
        from it (status 3)
    qp_tolerance : projected-gradient norm of the scaled QP (voltages in units of ``v_max``)
        at or below which the QP counts as solved and stops
    passive_voltage_v : fallback voltage when no valid plan exists (status 2); ``None``: half the
        (smallest) damper ``v_max`` (4 V on the paper's testbed)
    ipopt_max_iter, ipopt_budget_s : IPOPT iteration and CPU-time limits per sample; beyond them
        the IPOPT controller falls back like the RTI
    """

    horizon: int = 20
    interval_samples: int = 4
    rk4_substeps: int = 1
    smooth_delta_m_s: float = 5.0e-3
    ground_prediction: str = "decay"
    hold_force_error: bool = False
    acc_scale_m_s2: float = 1.0
    drift_scale_m: float = 0.01
    drift_weight: float = 1.0
    stroke_weight: float = 1.0e3
    rate_weight: float = 0.3
    terminal_weight: float = 0.0
    energy_scale_j: float = 1.0e-3
    design_pga_g: float = 0.45
    ground_band_hz: float = 20.0
    peak_factor: float = 3.0
    force_error_time_s: float = 0.01
    qp_iterations: int = 3
    qp_tolerance: float = 1.0e-6
    passive_voltage_v: float | None = None
    ipopt_max_iter: int = 100
    ipopt_budget_s: float = 1.0

    def passive_voltage(self, v_max: float) -> float:
        """The fallback voltage: ``passive_voltage_v``, or half of ``v_max`` when it is ``None``."""
        return 0.5 * float(v_max) if self.passive_voltage_v is None else float(self.passive_voltage_v)

    def validate(self, v_max: float | None = None, where: str = "NMPC settings") -> NMPCSettings:
        """Check every field; raise :class:`StudioInputError` naming the first bad one."""
        _check_numbers(self, where, positive_int=("horizon", "interval_samples", "rk4_substeps", "qp_iterations",
                                                  "ipopt_max_iter"))
        if self.horizon < 2:
            raise StudioInputError(f"{where}: field 'horizon' must be at least 2, got {self.horizon}")
        _check_numbers(self, where, positive=("smooth_delta_m_s", "acc_scale_m_s2", "drift_scale_m", "energy_scale_j",
                                              "design_pga_g", "ground_band_hz", "peak_factor", "force_error_time_s",
                                              "qp_tolerance", "ipopt_budget_s", "rate_weight"),
                       nonneg=("drift_weight", "stroke_weight", "terminal_weight", "passive_voltage_v"),
                       optional=("passive_voltage_v",))
        if self.ground_prediction not in GROUND_PREDICTIONS:
            raise StudioInputError(f"{where}: field 'ground_prediction' is {self.ground_prediction!r}; "
                                   f"known: {', '.join(GROUND_PREDICTIONS)}")
        if v_max is not None and self.passive_voltage_v is not None and self.passive_voltage_v > v_max:
            raise StudioInputError(f"{where}: field 'passive_voltage_v' is {self.passive_voltage_v} V, "
                                   f"above the damper's v_max = {v_max} V")
        return self


@dataclass(frozen=True)
class DesignSettings:
    """The ``[design.*]`` tables of a problem: one settings object per designed controller."""

    identification: IdentificationSettings = field(default_factory=IdentificationSettings)
    lpv: LPVSettings = field(default_factory=LPVSettings)
    lpv_h2: LPVH2Settings = field(default_factory=LPVH2Settings)
    clipped_optimal: ClippedOptimalSettings = field(default_factory=ClippedOptimalSettings)
    nmpc: NMPCSettings = field(default_factory=NMPCSettings)

    @classmethod
    def from_table(cls, table: dict, source: str) -> "DesignSettings":
        """Parse the ``[design]`` table of the file ``source`` (sub-tables ``[design.lpv]``,
        ``[design.clipped_optimal]``, ``[design.nmpc]``, ...)."""
        if not isinstance(table, dict):
            raise StudioInputError(f"{source} [design]: must be a table, got {table!r}")
        kinds = {f.name: f for f in dataclasses.fields(cls)}
        check_keys(table, kinds, f"{source} [design]", "design table")
        hints = typing.get_type_hints(cls)
        return cls(**{k: settings_from_table(hints[k], v, f"{source} [design.{k}]") for k, v in table.items()})
