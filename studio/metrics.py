"""Response metrics of a simulation, in the paper's units (cm/s^2, cm) where the tables use them.

:func:`case_metrics` gives the keys of a ``results.json`` case: ``peak_acc2_cm_s2``,
``rms_acc2_cm_s2`` (absolute top-floor acceleration), ``peak_drift_cm``, ``rms_drift_cm`` (base
drift relative to the table), ``peak_voltage_v``, and more. :func:`j_indices` gives the
smart base-isolation benchmark's J-style ratios (Narasimhan et al. 2006), normalised by the
without-damper response: J1 peak base shear, J2 peak structural (first-story) shear, J3 peak
base drift, J4 peak interstory drift, J5 peak absolute floor acceleration, J6 peak damper force
over the uncontrolled peak base shear, J7 RMS base drift, J8 RMS absolute floor acceleration.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # metrics are pure functions of a response: no import of the simulator
    from studio.simulation.simulate import SimulationResult

CM = 100.0
#: metric name -> (unit, description), in the order of :func:`case_metrics`; every results.json
#: case and every study row has these keys
METRICS: dict[str, tuple[str, str]] = {
    "peak_acc2_cm_s2": ("cm/s^2", "peak absolute acceleration of the top floor"),
    "rms_acc2_cm_s2": ("cm/s^2", "RMS absolute acceleration of the top floor"),
    "peak_drift_cm": ("cm", "peak base drift (base relative to the table)"),
    "rms_drift_cm": ("cm", "RMS base drift"),
    "peak_voltage_v": ("V", "peak applied (saturated) voltage"),
    "mean_voltage_v": ("V", "mean applied voltage"),
    "rms_voltage_v": ("V", "RMS applied voltage"),
    "peak_interstory_drift_cm": ("cm", "peak interstory drift over the stories above the base (0 without stories)"),
    "peak_floor_acc_cm_s2": ("cm/s^2", "peak absolute acceleration over all floors, base included"),
    "rms_floor_acc_cm_s2": ("cm/s^2", "largest RMS absolute acceleration over all floors, base included"),
    "peak_force_n": ("N", "peak damper force"),
    "rms_force_n": ("N", "RMS damper force"),
    "peak_ground_acc_cm_s2": ("cm/s^2", "peak table (ground) acceleration as played"),
    "rms_ground_acc_cm_s2": ("cm/s^2", "RMS table (ground) acceleration as played"),
    "peak_damper_velocity_m_s": ("m/s", "peak damper velocity"),
}
METRIC_NAMES = tuple(METRICS)


def _peak(x) -> float:
    return float(np.max(np.abs(x))) if np.size(x) else float("nan")


def _rms(x) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if np.size(x) else float("nan")


def _floors(result: "SimulationResult", prefix: str) -> list[np.ndarray]:
    return [v for k, v in result.outputs.items() if k.startswith(prefix)]


def case_metrics(result: "SimulationResult") -> dict[str, float]:
    """Peaks and RMS values of one run: the keys of :data:`METRICS` (each carries its unit)."""
    acc = _floors(result, "acc_")
    top = acc[-1]
    drift = result.outputs["drift_base"]
    stories = [v for k, v in result.outputs.items() if k.startswith("drift_story")]
    force = result.outputs["damper_force"]
    return {
        "peak_acc2_cm_s2": _peak(top) * CM,
        "rms_acc2_cm_s2": _rms(top) * CM,
        "peak_drift_cm": _peak(drift) * CM,
        "rms_drift_cm": _rms(drift) * CM,
        "peak_voltage_v": _peak(result.voltage),
        "mean_voltage_v": float(np.mean(result.voltage)),
        "rms_voltage_v": _rms(result.voltage),
        "peak_interstory_drift_cm": max((_peak(s) for s in stories), default=0.0) * CM,
        "peak_floor_acc_cm_s2": max(_peak(a) for a in acc) * CM,
        "rms_floor_acc_cm_s2": max(_rms(a) for a in acc) * CM,
        "peak_force_n": _peak(force),
        "rms_force_n": _rms(force),
        "peak_ground_acc_cm_s2": _peak(result.ground_acc) * CM,
        "rms_ground_acc_cm_s2": _rms(result.ground_acc) * CM,
        "peak_damper_velocity_m_s": _peak(result.outputs["damper_velocity"]),
    }


def case_metrics_from_stats(output_names, stats: np.ndarray, n_samples: int, ground_acc: np.ndarray) -> dict[str, float]:
    """:func:`case_metrics` from per-channel summaries instead of time histories.

    Parameters
    ----------
    output_names : the plant's output names; the channels are these outputs, then the applied
        voltage (then anything else, ignored)
    stats : ``(3, channels)``: ``max |x|``, ``sum x``, ``sum x^2`` over the samples
    n_samples : number of samples
    ground_acc : table acceleration as played (m/s^2)
    """
    peak, total, sumsq = (np.asarray(r, dtype=float) for r in stats)
    n = max(int(n_samples), 1)
    rms = np.sqrt(np.maximum(sumsq, 0.0) / n)
    rms[~np.isfinite(sumsq)] = np.nan
    idx = {name: i for i, name in enumerate(output_names)}
    acc = [i for name, i in idx.items() if name.startswith("acc_")]
    stories = [i for name, i in idx.items() if name.startswith("drift_story")]
    top, drift, force, vel, volt = acc[-1], idx["drift_base"], idx["damper_force"], idx["damper_velocity"], len(idx)
    return {
        "peak_acc2_cm_s2": float(peak[top]) * CM,
        "rms_acc2_cm_s2": float(rms[top]) * CM,
        "peak_drift_cm": float(peak[drift]) * CM,
        "rms_drift_cm": float(rms[drift]) * CM,
        "peak_voltage_v": float(peak[volt]),
        "mean_voltage_v": float(total[volt]) / n,
        "rms_voltage_v": float(rms[volt]),
        "peak_interstory_drift_cm": max((float(peak[i]) for i in stories), default=0.0) * CM,
        "peak_floor_acc_cm_s2": max(float(peak[i]) for i in acc) * CM,
        "rms_floor_acc_cm_s2": max(float(rms[i]) for i in acc) * CM,
        "peak_force_n": float(peak[force]),
        "rms_force_n": float(rms[force]),
        "peak_ground_acc_cm_s2": _peak(ground_acc) * CM,
        "rms_ground_acc_cm_s2": _rms(ground_acc) * CM,
        "peak_damper_velocity_m_s": float(peak[vel]),
    }


def shears(result: "SimulationResult", mass: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Base shear (force into the foundation, N) and first-story (structural) shear (N)."""
    acc = np.vstack(_floors(result, "acc_"))
    inertial = np.asarray(mass, float) @ acc
    return inertial.sum(axis=0), inertial[1:].sum(axis=0)


def j_indices(result: "SimulationResult", uncontrolled: "SimulationResult", mass: np.ndarray) -> dict[str, float]:
    """J1..J8 of the base-isolation benchmark, normalised by the ``uncontrolled`` run."""
    base, story = shears(result, mass)
    base0, story0 = shears(uncontrolled, mass)
    m, m0 = case_metrics(result), case_metrics(uncontrolled)

    def ratio(a, b):
        return float(a / b) if b > 0 else float("nan")

    return {
        "J1_base_shear": ratio(_peak(base), _peak(base0)),
        "J2_structural_shear": ratio(_peak(story), _peak(story0)),
        "J3_base_drift": ratio(m["peak_drift_cm"], m0["peak_drift_cm"]),
        "J4_interstory_drift": ratio(m["peak_interstory_drift_cm"], m0["peak_interstory_drift_cm"]),
        "J5_floor_acc": ratio(m["peak_floor_acc_cm_s2"], m0["peak_floor_acc_cm_s2"]),
        "J6_device_force": ratio(m["peak_force_n"], _peak(base0)),
        "J7_rms_base_drift": ratio(m["rms_drift_cm"], m0["rms_drift_cm"]),
        "J8_rms_floor_acc": ratio(m["rms_floor_acc_cm_s2"], m0["rms_floor_acc_cm_s2"]),
    }
