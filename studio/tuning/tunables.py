"""What can be tuned: per controller kind, its search space and how a candidate becomes a
controller (designed, and certified where the design has a certificate).

=====================  =====================================================================
``lpv``                the ``[design.lpv]`` weights (W_s gain, corner and damping; W_u gain
                       and corner), the second objective and its modal channel (the
                       transmissibility itself or a band, and its voltage price), noise
                       weight, eps, scheduling range and rate bound, back-off, and which
                       measurements the LPV reads (drift and velocity blended into its input);
                       the LPV design must earn its certificate (``design.verified``: the
                       rate-bounded inequality on dense sub-grids, frozen and sampled-loop
                       norms within gamma) and its fastest controller pole must stay below
                       ``pole_limit_fraction`` of Nyquist (a fifth), else the candidate is
                       infeasible
``lpv_h2``             the ``[design.lpv_h2]`` performance weights (drift, force), noise
                       intensities, Kanai-Tajimi ground filter, force-error model, whether
                       the passive force is inverted or scheduled, whether the sensor filters
                       are modelled and the disturbance estimates fed back, and the voltage
                       law (the model's inverse or Dyke's switch) and the force the switch
                       compares (the model's, or corrected by the observer), the discretisation (a
                       continuous design run by Tustin, or the exact sampled-data design) and
                       which measurements the observer reads (the top acceleration and the base
                       drift, or all the problem's displacement and acceleration channels); the
                       design must earn its certificate (:func:`studio.synthesis.h2.verify_h2`,
                       a continuous design's fastest pole included), else the candidate is
                       infeasible
``clipped_optimal``    the ``[design.clipped_optimal]`` LQR weight factors, design PGA, ground
                       band, velocity source, force estimate and voltage law
``nmpc``               the ``[design.nmpc]`` cost weights, design PGA, ground prediction and
                       horizon (RTI, compiled per candidate: small budgets)
=====================  =====================================================================

The LPV scheduling range and rate bound are searched from the paper's 0.3 m/s and 5 m/s^2 up:
a smaller range is clipped on the shipped records (the base velocity reaches 0.17 m/s on
Northridge at 0.7 g), and below 5 m/s^2 the certificate would hold for a rate the records exceed.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Callable

import numpy as np

from studio.errors import StudioError, StudioInputError
from studio.problem import Problem
from studio.tuning.space import Parameter, SearchSpace

LPV_SPACE = SearchSpace((
    Parameter("ws_gain", 0.1, 10.0, log=True, doc="gain of W_s (x the paper's)"),
    Parameter("ws_freq_hz", 0.2, 3.0, log=True, doc="corner of W_s (Hz)"),
    Parameter("ws_damping", 0.05, 1.0, log=True, doc="damping ratio of W_s"),
    Parameter("wu_gain", 1e-6, 1e-2, log=True, doc="gain of W_u (1/V)"),
    Parameter("wu_corner_hz", 1.0, 60.0, log=True, doc="corner of W_u (Hz)"),
    Parameter("objective", choices=("modal", "gamma"), doc="second objective: modal channel or none"),
    Parameter("modal_channel", choices=("transmissibility", "band"),
              doc="the modal channel: the transmissibility itself (W_m = 1) or a band-pass"),
    Parameter("modal_low_hz", 0.5, 3.0, log=True, doc="lower corner of the modal band (Hz)"),
    Parameter("modal_high_hz", 5.0, 30.0, log=True, doc="upper corner of the modal band (Hz)"),
    Parameter("modal_penalty", 0.01, 1.0, log=True, doc="price of the voltage in the modal group"),
    Parameter("sensor_noise", 0.05, 3.0, log=True, doc="measurement-noise weight"),
    Parameter("eps", 2e-3, 5e-2, log=True, doc="quasi-LPV eps (m/s)"),
    Parameter("rho_max", 0.3, 0.6, doc="scheduling range (m/s)"),
    Parameter("rate_bound", 5.0, 20.0, log=True, doc="rate bound (m/s^2)"),
    Parameter("backoff", 0.08, 1.5, log=True, doc="back-off of gamma"),
    Parameter("drift_gain", -150.0, 150.0, doc="base drift in the measured output (1/s^2)"),
    Parameter("velocity_gain", -15.0, 15.0, doc="base velocity in the measured output (1/s)"),
))
#: the LPV search-space entries that are not settings fields: they set ``modal_band_hz``
LPV_DERIVED = ("modal_channel", "modal_low_hz", "modal_high_hz")

CLIPPED_SPACE = SearchSpace((
    Parameter("acc_weight", 0.01, 100.0, log=True, doc="top-floor acceleration weight factor"),
    Parameter("drift_weight", 0.001, 100.0, log=True, doc="base drift weight factor"),
    Parameter("force_weight", 0.01, 100.0, log=True, doc="damper force weight factor"),
    Parameter("ground_band_hz", 2.0, 60.0, log=True, doc="ground-acceleration model corner (Hz)"),
    Parameter("design_pga_g", 0.1, 0.8, doc="design PGA (g)"),
    Parameter("velocity_source", choices=("measured", "estimated")),
    Parameter("force_estimate", choices=("model", "corrected")),
    Parameter("voltage_law", choices=("switched", "continuous"), doc="0 or v_max, or the model's inverse"),
))

LPV_H2_SPACE = SearchSpace((
    Parameter("passive", choices=("inverted", "scheduled"), doc="passive force: in the inverse, or scheduled"),
    Parameter("eps", 5e-3, 0.2, log=True, doc="the scheduled secant's eps (m/s)"),
    Parameter("drift_weight", 1.0, 3000.0, log=True, doc="base drift weight (1/s^2)"),
    Parameter("force_weight", 3e-3, 3.0, log=True, doc="force weight ((m/s^2)/N)"),
    Parameter("acc_noise", 1e-5, 1.0, log=True, doc="accelerometer noise (m/s^2 sqrt(s))"),
    Parameter("drift_noise", 1e-10, 0.1, log=True, doc="drift sensor noise (m sqrt(s))"),
    Parameter("ground_hz", 0.3, 20.0, log=True, doc="Kanai-Tajimi frequency (Hz)"),
    Parameter("ground_damping", 0.1, 2.0, log=True, doc="Kanai-Tajimi damping"),
    Parameter("force_error_n", 0.01, 100.0, log=True, doc="force-error intensity (N sqrt(s))"),
    Parameter("force_error_tau_s", 0.03, 10.0, log=True, doc="force-error time constant (s)"),
    Parameter("sensor_filters", choices=(True, False), doc="the channels' low-pass filters in the model"),
    Parameter("voltage_law", choices=("continuous", "switched"), doc="the model's inverse, or 0 / v_max"),
    Parameter("disturbance_feedback", choices=(True, False), doc="feed back the ground and force-error estimates"),
    Parameter("force_estimate", choices=("model", "corrected"),
              doc="the force Dyke's switch compares: the model's, or plus the force-error estimate"),
    Parameter("discretisation", choices=("tustin", "sampled"),
              doc="a continuous design run by Tustin, or the exact sampled-data design (passive inverted)"),
    Parameter("measurements", choices=("two", "all"),
              doc="the observer's channels: the top acceleration and the base drift, or every displacement and "
                  "acceleration channel of the problem"),
))
#: the LPV H2 search-space entries that are not settings fields: ``measurements`` sets ``extra_channels``
LPV_H2_DERIVED = ("measurements",)

NMPC_SPACE = SearchSpace((
    Parameter("drift_weight", 0.01, 100.0, log=True, doc="base drift weight"),
    Parameter("rate_weight", 0.01, 10.0, log=True, doc="voltage rate weight"),
    Parameter("terminal_weight", 0.0, 2.0, doc="terminal energy weight"),
    Parameter("design_pga_g", 0.1, 0.8, doc="estimator design PGA (g)"),
    Parameter("ground_prediction", choices=("decay", "zero", "hold")),
    Parameter("horizon", 8, 30, integer=True, doc="prediction intervals"),
))


def lpv_settings(problem: Problem, values: dict):
    """The problem's ``[design.lpv]`` with a candidate's values."""
    v = dict(values)
    channel = v.pop("modal_channel", None)
    lo, hi = v.pop("modal_low_hz", None), v.pop("modal_high_hz", None)
    if channel == "transmissibility":
        v["modal_band_hz"] = ()
    elif channel == "band" or (channel is None and lo is not None and hi is not None):
        v["modal_band_hz"] = (float(lo), float(hi))
    return problem.design.lpv.replace(**v)


def lpv_values(settings) -> dict:
    """The search-space values of LPV settings (the start point of a tuning)."""
    from studio.models.plant import LPV_EPS
    from studio.synthesis.weights import MODAL_BAND_HZ

    out = {p.name: getattr(settings, p.name) for p in LPV_SPACE.parameters if hasattr(settings, p.name)}
    band = tuple(settings.modal_band_hz)
    out["modal_channel"] = "band" if len(band) == 2 else "transmissibility"
    out["modal_low_hz"], out["modal_high_hz"] = band if len(band) == 2 else MODAL_BAND_HZ
    if out.get("eps") is None:
        out["eps"] = LPV_EPS
    return out


def build_lpv(problem: Problem, values: dict):
    """``(controller or None, certificate dict, message)`` of an LPV candidate."""
    from studio.synthesis import design_lpv

    settings = lpv_settings(problem, values)
    # the staged synthesis takes the solver's "almost solved" answers and never retries with the
    # slow fallback solver: a candidate stands or falls by its verification, the certificate
    return certificate_of(problem, design_lpv(problem, settings))


def certificate_of(problem: Problem, design):
    """``(controller or None, certificate, message)``: the runtime controller of a certified
    (verified) design, or ``None`` and why not."""
    from studio.controllers.lpv import controller_for

    v = design.verification
    cert = {"verified": bool(design.verified), "gamma": float(design.gamma), "gamma_opt": float(design.gamma_opt),
            "worst_frozen_norm": getattr(v, "worst_frozen_norm", None),
            "sampled_worst_norm": getattr(v, "sampled_worst_norm", None),
            "certified_rate_bound": getattr(v, "certified_rate_bound", None),
            "requested_rate_bound": float(design.rate_bound),
            "controller_max_pole_rad_s": getattr(v, "controller_max_pole_rad_s", None),
            "controller_states": int(design.n_states)}
    if not design.verified:
        messages = "; ".join(getattr(v, "messages", None) or ["not verified"])
        return None, cert, f"not certified: {messages}"
    if not v.meets_pole_limit:
        # the design becomes the problem's lpv: it must also be slow enough for the sampled loop
        return None, cert, (f"not certified: the controller's fastest pole {v.controller_max_pole_rad_s:.4g} rad/s is "
                            f"above the limit {v.pole_limit_rad_s:.4g} rad/s (pole_limit_fraction of Nyquist)")
    return controller_for(problem, design), cert, ""


def lpv_h2_settings(problem: Problem, values: dict):
    """The problem's ``[design.lpv_h2]`` with a candidate's values (``measurements = "all"``:
    every channel the design can read as ``extra_channels``; ``"two"``: none). The sampled-data
    design is LTI: a candidate that schedules the passive force is a continuous (Tustin) design,
    whatever its ``discretisation``."""
    from studio.synthesis.h2 import readable_extra_channels

    v = dict(values)
    if v.get("passive", problem.design.lpv_h2.passive) == "scheduled":
        v["discretisation"] = "tustin"
    measurements = v.pop("measurements", None)
    if measurements is not None:
        v["extra_channels"] = readable_extra_channels(problem) if measurements == "all" else ()
    return problem.design.lpv_h2.replace(**v)


def lpv_h2_values(problem: Problem) -> dict:
    """The search-space values of the problem's ``[design.lpv_h2]`` (a partial ``extra_channels``
    starts from ``"all"``)."""
    s = problem.design.lpv_h2
    out = {p.name: getattr(s, p.name) for p in LPV_H2_SPACE.parameters if p.name not in LPV_H2_DERIVED}
    out["measurements"] = "all" if s.extra_channels else "two"
    return out


def build_lpv_h2(problem: Problem, values: dict):
    """``(controller or None, certificate, message)`` of an LPV H2 candidate: certified (the
    closed-loop analysis LMI and its a posteriori checks, :func:`studio.synthesis.h2.verify_h2`)
    and slow enough for the sampled loop, or infeasible."""
    from studio.controllers.lpv_h2 import controller_for
    from studio.synthesis.h2 import design_lpv_h2

    design = design_lpv_h2(problem, lpv_h2_settings(problem, values))
    v = design.verification
    cert = {"verified": design.verified, "bound": design.bound, "output_bounds": v.output_bounds,
            "worst_frozen_h2_norm": max(v.frozen_h2_norms), "sampled_spectral_radius": v.sampled_spectral_radius,
            "controller_max_pole_rad_s": v.controller_max_pole_rad_s, "controller_states": design.n_states}
    if not design.verified:
        return None, cert, "not certified: " + "; ".join(v.messages)
    return controller_for(problem, design), cert, ""


def build_clipped_optimal(problem: Problem, values: dict):
    from studio.controllers.clipped_optimal import ClippedOptimal, design_clipped_optimal

    settings = problem.design.clipped_optimal.replace(**values)
    design = design_clipped_optimal(problem, settings)
    return ClippedOptimal(design), {"verified": True}, ""


def build_nmpc(problem: Problem, values: dict):
    from studio.controllers.nmpc import NMPCRTI

    settings = problem.design.nmpc.replace(**values)
    settings.validate(problem.damper.v_max)
    return NMPCRTI(problem, settings), {"verified": True}, ""


@dataclass(frozen=True)
class Tunable:
    """A controller kind's search space, its settings table and its candidate builder."""

    kind: str
    table: str                     # the problem's [design.<table>]
    space: SearchSpace
    build: Callable
    start: Callable                # problem -> start values

    def settings(self, problem: Problem, values: dict):
        if self.kind == "lpv":
            return lpv_settings(problem, values)
        if self.kind == "lpv_h2":
            return lpv_h2_settings(problem, values)
        return getattr(problem.design, self.table).replace(**values)


def _fields(space: SearchSpace, table: str):
    def start(problem):
        s = getattr(problem.design, table)
        values = {p.name: getattr(s, p.name) for p in space.parameters}
        if values.get("design_pga_g") is None and "design_pga_g" in values:
            from studio.controllers.clipped_optimal import DEFAULT_DESIGN_PGA_G

            # the design's own default: the mean PGA of the problem's cases
            pgas = [c.pga_g for c in problem.cases]
            values["design_pga_g"] = float(np.mean(pgas)) if pgas else DEFAULT_DESIGN_PGA_G
        return values
    return start


TUNABLES = {
    "lpv": Tunable("lpv", "lpv", LPV_SPACE, build_lpv, lambda problem: lpv_values(problem.design.lpv)),
    "lpv_h2": Tunable("lpv_h2", "lpv_h2", LPV_H2_SPACE, build_lpv_h2, lpv_h2_values),
    "clipped_optimal": Tunable("clipped_optimal", "clipped_optimal", CLIPPED_SPACE, build_clipped_optimal,
                               _fields(CLIPPED_SPACE, "clipped_optimal")),
    "nmpc": Tunable("nmpc", "nmpc", NMPC_SPACE, build_nmpc, _fields(NMPC_SPACE, "nmpc")),
}


def tunable(kind: str) -> Tunable:
    key = kind.strip().lower().replace("-", "_")
    if key not in TUNABLES:
        raise StudioInputError(f"studio tune: unknown controller {kind!r}; tunable: {', '.join(TUNABLES)}")
    return TUNABLES[key]


def build_candidate(t: Tunable, problem: Problem, values: dict):
    """``(controller or None, certificate, status, message)``: a design that fails (solver,
    infeasible LMIs, bad settings) or is not certified is an infeasible candidate, not an error."""
    try:
        ctl, cert, msg = t.build(problem, values)
    except (StudioError, ArithmeticError, np.linalg.LinAlgError, ValueError) as exc:
        # ArithmeticError: slycot's H-infinity norm not converging inside the verification;
        # ValueError: scipy's Riccati solver on an ill-conditioned grid point of the runtime tables
        return None, {"verified": False}, "design_failed", f"{type(exc).__name__}: {exc}"
    if ctl is None:
        return None, cert, "uncertified", msg
    return ctl, cert, "ok", ""


def start_values(t: Tunable, problem: Problem) -> dict:
    values = t.start(problem)
    clean = {}
    for p in t.space.parameters:
        v = values[p.name]
        if v is None:
            continue
        clean[p.name] = v
    return clean


def as_settings_table(t: Tunable, problem: Problem, values: dict) -> dict:
    """The candidate's settings as a ``[design.<table>]`` TOML table (every field)."""
    s = t.settings(problem, values)
    out = {}
    for f in dataclasses.fields(s):
        v = getattr(s, f.name)
        if v is None:
            continue
        out[f.name] = list(v) if isinstance(v, tuple) else v
    return out


def tuned_table(t: Tunable, problem: Problem, values: dict) -> dict:
    """The tuned fields of a candidate's settings (those its search space sets), as a TOML table."""
    full = as_settings_table(t, problem, values)
    names = [p.name for p in t.space.parameters if p.name not in LPV_DERIVED + LPV_H2_DERIVED]
    if t.kind == "lpv":
        names.append("modal_band_hz")
    if t.kind == "lpv_h2":
        names.append("extra_channels")
    return {k: full[k] for k in names if k in full}
