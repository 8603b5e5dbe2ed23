"""Names for people: controllers, metrics and units as figures, tables and reports print them.

Every figure and table says ``LPV`` or ``Passive 4 V``, never ``lpv`` or ``passive_4v``; every
axis says what a metric is and its unit (``Peak top-floor acceleration (cm/s²)``), never the
results.json key.
"""

from __future__ import annotations

import re

from studio.metrics import METRICS

#: a controller kind (results.json, studies) -> its name in figures and tables
CONTROLLER_NAMES = {
    "without": "Without damper",
    "passive": "Passive",
    "lpv": "LPV",
    "lpv_no_aw": "LPV without anti-windup",
    "lpv_paper": "LPV (paper's procedure)",
    "lpv_h2": "LPV H2 (force coordinates)",
    "clipped_optimal": "Clipped-optimal",
    "nmpc_rti": "NMPC (RTI)",
    "nmpc_ipopt": "NMPC (IPOPT)",
    "c": "Generated C",
}

#: unit as written in results.json keys -> as printed
UNITS = {"cm/s^2": "cm/s²", "m/s^2": "m/s²", "cm": "cm", "m": "m", "N": "N", "V": "V", "m/s": "m/s", "s": "s",
         "g": "g", "Hz": "Hz"}

_PASSIVE = re.compile(r"^passive[:_ ]?([0-9.]+)\s*v?$", re.I)


def controller_name(key: str) -> str:
    """The printed name of a controller kind, registry spec or study label.

    >>> controller_name("passive_4v"), controller_name("passive:0"), controller_name("lpv:results/lpv_design.json")
    ('Passive 4 V', 'Passive 0 V', 'LPV')
    """
    key = str(key).strip()
    m = _PASSIVE.match(key)
    if m:
        return f"Passive {float(m.group(1)):g} V"
    kind, _, arg = key.partition(":")
    kind = kind.strip().lower().replace("-", "_")
    if kind in CONTROLLER_NAMES:
        if kind == "c" and arg:
            return f"Generated C ({arg.rstrip('/').rsplit('/', 1)[-1]})"
        return CONTROLLER_NAMES[kind]
    return key


def unit(metric: str) -> str:
    """The printed unit of a metric key (``cm/s²``), or ``""``."""
    u = METRICS.get(metric, ("", ""))[0]
    return UNITS.get(u, u)


def metric_name(metric: str) -> str:
    """The metric's description with a capital first letter (``Peak absolute acceleration of the top floor``)."""
    text = METRICS.get(metric, ("", metric.replace("_", " ")))[1]
    return text[:1].upper() + text[1:]


#: short axis names of the table metrics
SHORT = {"peak_acc2_cm_s2": "Peak top-floor acceleration", "rms_acc2_cm_s2": "RMS top-floor acceleration",
         "peak_drift_cm": "Peak base drift", "rms_drift_cm": "RMS base drift",
         "peak_interstory_drift_cm": "Peak interstory drift", "peak_voltage_v": "Peak voltage",
         "peak_force_n": "Peak damper force", "rms_force_n": "RMS damper force",
         "peak_floor_acc_cm_s2": "Peak floor acceleration", "mean_voltage_v": "Mean voltage"}


def axis_label(metric: str) -> str:
    """``Peak top-floor acceleration (cm/s²)``: a metric as an axis or column label."""
    name = SHORT.get(metric) or metric_name(metric)
    u = unit(metric)
    return f"{name} ({u})" if u else name


def record_name(record: str) -> str:
    """``el-centro`` -> ``El Centro``; a path -> its file name."""
    known = {"el-centro": "El Centro", "northridge": "Northridge"}
    if record in known:
        return known[record]
    return str(record).rstrip("/").rsplit("/", 1)[-1]


def case_name(record: str, pga_g: float) -> str:
    """``El Centro 0.6 g``."""
    return f"{record_name(record)} {pga_g:g} g"
