"""Response metrics of a simulation, in the paper's units (cm/s^2, cm) where the tables use them.

:func:`case_metrics` gives the scalar keys of a ``results.json`` case and a study row
(:data:`METRICS`): ``peak_acc2_cm_s2``, ``rms_acc2_cm_s2`` (absolute top-floor acceleration),
``peak_drift_cm``, ``rms_drift_cm`` (drift of the lowest level relative to the ground: the base
drift of an isolated structure), ``peak_voltage_v``, and more. :func:`floor_metrics` gives the
per-level and per-damper arrays (:data:`FLOOR_METRICS`, :data:`DAMPER_METRICS`).

:func:`benchmark_indices` gives the smart base-isolation benchmark's indices J1-J9 (Narasimhan,
Nagarajaiah, Johnson and Gavin 2006) from a case's metrics and those of the same case without the
damper (``docs/metrics.md`` has the definitions); :func:`j_indices` is the older form with
descriptive names (``J1_base_shear``, ...), computed from the two responses.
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
    "peak_drift_cm": ("cm", "peak base drift (the lowest level relative to the table)"),
    "rms_drift_cm": ("cm", "RMS base drift"),
    "peak_voltage_v": ("V", "peak applied (saturated) voltage, over the dampers"),
    "mean_voltage_v": ("V", "mean applied voltage, over the dampers"),
    "rms_voltage_v": ("V", "RMS applied voltage, over the dampers"),
    "peak_interstory_drift_cm": ("cm", "peak interstory drift over the stories above the base (0 without stories)"),
    "peak_floor_acc_cm_s2": ("cm/s^2", "peak absolute acceleration over all floors, base included"),
    "rms_floor_acc_cm_s2": ("cm/s^2", "largest RMS absolute acceleration over all floors, base included"),
    "peak_force_n": ("N", "peak damper force (the largest over the dampers)"),
    "rms_force_n": ("N", "RMS damper force (the largest over the dampers)"),
    "peak_ground_acc_cm_s2": ("cm/s^2", "peak table (ground) acceleration as played"),
    "rms_ground_acc_cm_s2": ("cm/s^2", "RMS table (ground) acceleration as played"),
    "peak_damper_velocity_m_s": ("m/s", "peak damper velocity (the largest over the dampers)"),
    "peak_base_shear_n": ("N", "peak base shear: the force the ground transmits, sum of the inertial forces"),
    "peak_structural_shear_n": ("N", "peak shear in the story above the lowest level (0 for one level)"),
    "peak_superstructure_acc_cm_s2": ("cm/s^2", "peak absolute acceleration over the floors above the base "
                                                "(every floor of a fixed-base structure)"),
    "rms_superstructure_acc_cm_s2": ("cm/s^2", "largest RMS absolute acceleration over those floors"),
    "damper_force_ratio": ("-", "peak total force of the dampers at the ground over the peak base shear (J6)"),
    "damper_energy_ratio": ("-", "energy the dampers dissipate over the energy the ground puts in (J9)"),
}
METRIC_NAMES = tuple(METRICS)

#: per-level arrays (bottom up: the levels' and the stories' names in ``levels`` and ``stories``)
#: metrics that are NaN where they have no meaning (no damper force at the ground, no damper
#: energy, e.g. the structure without damper): not a sign of a diverged simulation
OPTIONAL_METRICS = ("damper_force_ratio", "damper_energy_ratio")

FLOOR_METRICS: dict[str, tuple[str, str]] = {
    "peak_disp_cm": ("cm", "peak displacement of each level relative to the ground"),
    "rms_disp_cm": ("cm", "RMS displacement of each level"),
    "peak_interstory_drift_cm": ("cm", "peak drift of each story (each level relative to the one below; the "
                                       "first is the base drift)"),
    "rms_interstory_drift_cm": ("cm", "RMS drift of each story"),
    "peak_abs_acc_cm_s2": ("cm/s^2", "peak absolute acceleration of each level"),
    "rms_abs_acc_cm_s2": ("cm/s^2", "RMS absolute acceleration of each level"),
}
#: per-damper arrays (in the order of ``dampers``)
DAMPER_METRICS: dict[str, tuple[str, str]] = {
    "peak_force_n": ("N", "peak force of each damper"),
    "rms_force_n": ("N", "RMS force of each damper"),
    "peak_velocity_m_s": ("m/s", "peak velocity of each damper"),
    "peak_voltage_v": ("V", "peak applied voltage of each damper"),
}
#: the benchmark indices: name -> (the metric whose ratio to the case without damper it is, or
#: None for a ratio within the run, and what it measures)
BENCHMARK_INDICES: dict[str, tuple[str | None, str]] = {
    "J1": ("peak_base_shear_n", "peak base shear"),
    "J2": ("peak_structural_shear_n", "peak structural (superstructure) shear"),
    "J3": ("peak_drift_cm", "peak base displacement"),
    "J4": ("peak_interstory_drift_cm", "peak interstory drift of the superstructure"),
    "J5": ("peak_superstructure_acc_cm_s2", "peak absolute floor acceleration"),
    "J6": (None, "peak total damper force over the peak base shear (same run: damper_force_ratio)"),
    "J7": ("rms_drift_cm", "RMS base displacement"),
    "J8": ("rms_superstructure_acc_cm_s2", "RMS absolute floor acceleration"),
    "J9": (None, "energy dissipated by the dampers over the input energy (same run: damper_energy_ratio)"),
}


def _peak(x) -> float:
    return float(np.max(np.abs(x))) if np.size(x) else float("nan")


def _rms(x) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if np.size(x) else float("nan")


def _floors(result: "SimulationResult", prefix: str) -> list[np.ndarray]:
    return [v for k, v in result.outputs.items() if k.startswith(prefix)]


def _levels(result: "SimulationResult") -> list[str]:
    return list(getattr(result, "levels", ("base", "floor1", "floor2")))


def _accelerations(result: "SimulationResult") -> np.ndarray:
    return np.vstack([result.outputs[f"acc_{x}"] for x in _levels(result)])


def _drifts(result: "SimulationResult") -> np.ndarray:
    return np.vstack([result.outputs[f"drift_{x}"] for x in getattr(result, "stories", ("base", "story1", "story2"))])


def _superstructure(result: "SimulationResult") -> np.ndarray:
    """The absolute accelerations of the floors above the base (all floors without a base)."""
    levels = _levels(result)
    acc = _accelerations(result)
    return acc[1:] if levels[0] == "base" and len(levels) > 1 else acc


def _damper_series(result: "SimulationResult", quantity: str) -> list[np.ndarray]:
    return [result.outputs[f"{d}_{quantity}"] for d in getattr(result, "damper_names", ("damper",))]


def shears(result: "SimulationResult", mass: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Base shear (force into the foundation, N) and the shear in the story above the lowest
    level (N; the first story of the superstructure of a base-isolated building)."""
    inertial = np.asarray(mass, float) @ _accelerations(result)
    return inertial.sum(axis=0), inertial[1:].sum(axis=0)


def ground_damper_force(result: "SimulationResult", between=None) -> np.ndarray:
    """The total force of the dampers connected to the ground (all dampers when ``between`` is not
    known or none is), N."""
    forces = _damper_series(result, "force")
    at_ground = [f for f, b in zip(forces, between or [None] * len(forces)) if b is not None and b[0] == 0]
    return np.sum(at_ground or forces, axis=0)


def energy_ratio(result: "SimulationResult", mass: np.ndarray) -> float:
    """``int sum_j F_j xd_j dt / int V0 v_g dt``: the energy the dampers dissipate over the energy
    the ground puts in (the base shear ``V0`` times the ground velocity ``v_g``, both absolute)."""
    dt = float(result.dt)
    dissipated = sum(float(np.sum(f * v)) * dt for f, v in zip(_damper_series(result, "force"),
                                                                 _damper_series(result, "velocity")))
    ag = np.asarray(result.ground_acc, float)
    vg = np.concatenate([[0.0], np.cumsum(0.5 * (ag[1:] + ag[:-1]) * dt)])
    base, _ = shears(result, mass)
    put_in = float(np.sum(base * vg)) * dt
    return dissipated / put_in if put_in > 0 else float("nan")


def case_metrics(result: "SimulationResult", mass: np.ndarray | None = None, between=None) -> dict[str, float]:
    """Peaks and RMS values of one run: the keys of :data:`METRICS` (each carries its unit).
    ``mass`` (kg, n x n) gives the shears and the benchmark ratios (NaN without it);
    ``between`` the levels each damper connects (which dampers act at the ground)."""
    acc = _floors(result, "acc_")
    top = acc[-1]
    drift = _drifts(result)[0]
    stories = [v for k, v in result.outputs.items() if k.startswith("drift_story")]
    forces = _damper_series(result, "force")
    volts = np.atleast_2d(result.voltage)
    sup = _superstructure(result)
    out = {
        "peak_acc2_cm_s2": _peak(top) * CM,
        "rms_acc2_cm_s2": _rms(top) * CM,
        "peak_drift_cm": _peak(drift) * CM,
        "rms_drift_cm": _rms(drift) * CM,
        "peak_voltage_v": _peak(volts),
        "mean_voltage_v": float(np.mean(volts)),
        "rms_voltage_v": _rms(volts),
        "peak_interstory_drift_cm": max((_peak(s) for s in stories), default=0.0) * CM,
        "peak_floor_acc_cm_s2": max(_peak(a) for a in acc) * CM,
        "rms_floor_acc_cm_s2": max(_rms(a) for a in acc) * CM,
        "peak_force_n": max(_peak(f) for f in forces),
        "rms_force_n": max(_rms(f) for f in forces),
        "peak_ground_acc_cm_s2": _peak(result.ground_acc) * CM,
        "rms_ground_acc_cm_s2": _rms(result.ground_acc) * CM,
        "peak_damper_velocity_m_s": max(_peak(v) for v in _damper_series(result, "velocity")),
        "peak_superstructure_acc_cm_s2": max(_peak(a) for a in sup) * CM,
        "rms_superstructure_acc_cm_s2": max(_rms(a) for a in sup) * CM,
    }
    nan = float("nan")
    if mass is None:
        out.update(peak_base_shear_n=nan, peak_structural_shear_n=nan, damper_force_ratio=nan, damper_energy_ratio=nan)
    else:
        base, story = shears(result, mass)
        peak_base = _peak(base)
        out.update(peak_base_shear_n=peak_base, peak_structural_shear_n=_peak(story) if story.size else 0.0,
                   damper_force_ratio=_peak(ground_damper_force(result, between)) / peak_base if peak_base > 0 else nan,
                   damper_energy_ratio=energy_ratio(result, mass))
    return {k: out[k] for k in METRICS}


def floor_metrics(result: "SimulationResult") -> dict:
    """Per-level and per-damper arrays of one run: ``{"levels": [...], "stories": [...],
    <FLOOR_METRICS>: [...]}`` and ``{"dampers": [...], <DAMPER_METRICS>: [...]}`` under the keys
    ``per_floor`` and ``per_damper``."""
    n = len(_levels(result))
    disp = np.asarray(result.states)[:n]
    drift, acc = _drifts(result), _accelerations(result)
    per_floor = {"levels": _levels(result), "stories": list(getattr(result, "stories", ())),
                 "peak_disp_cm": [_peak(x) * CM for x in disp], "rms_disp_cm": [_rms(x) * CM for x in disp],
                 "peak_interstory_drift_cm": [_peak(x) * CM for x in drift],
                 "rms_interstory_drift_cm": [_rms(x) * CM for x in drift],
                 "peak_abs_acc_cm_s2": [_peak(x) * CM for x in acc], "rms_abs_acc_cm_s2": [_rms(x) * CM for x in acc]}
    volts = np.atleast_2d(result.voltage)
    forces = _damper_series(result, "force")
    per_damper = {"dampers": list(getattr(result, "damper_names", ("damper",))),
                  "peak_force_n": [_peak(f) for f in forces], "rms_force_n": [_rms(f) for f in forces],
                  "peak_velocity_m_s": [_peak(v) for v in _damper_series(result, "velocity")],
                  "peak_voltage_v": [_peak(v) for v in volts]}
    return {"per_floor": per_floor, "per_damper": per_damper}


#: the derived series a batched roll-out summarises beside the plant's outputs and voltages
#: (:func:`case_metrics_from_summaries`): the base and structural shears (N), the total force of
#: the dampers at the ground (N), the power the dampers dissipate (W) and the power the ground
#: puts in, base shear times ground velocity (W)
SUMMARY_SERIES = ("base_shear", "structural_shear", "ground_damper_force", "damper_power", "input_power")


def case_metrics_from_summaries(summaries: dict, n_samples: int, dt: float, ground_acc: np.ndarray,
                                levels, stories, damper_names) -> tuple[dict[str, float], dict]:
    """:func:`case_metrics` and :func:`floor_metrics` from per-series summaries instead of time
    histories (a batched roll-out keeps no histories).

    Parameters
    ----------
    summaries : name -> ``(max |x|, sum x, sum x^2)`` over the samples, for the plant outputs
        (``acc_<level>``, ``drift_<story>``, ``<damper>_force``, ``<damper>_velocity``), the
        applied voltages ``voltage[<damper>]``, the displacements ``disp_<level>`` and the
        :data:`SUMMARY_SERIES` (without them the mass-dependent metrics are NaN)
    n_samples : number of samples; ``dt`` the sample interval (s)
    ground_acc : table acceleration as played (m/s^2)
    levels, stories, damper_names : the names (bottom up; per damper)

    Returns
    -------
    (metrics, per) : the keys of :data:`METRICS`, and ``{"per_floor": ..., "per_damper": ...}``
    """
    n = max(int(n_samples), 1)

    def peak(name):
        return float(summaries[name][0])

    def rms(name):
        sq = float(summaries[name][2])
        return float(np.sqrt(max(sq, 0.0) / n)) if np.isfinite(sq) else float("nan")

    acc = [f"acc_{x}" for x in levels]
    drifts = [f"drift_{x}" for x in stories]
    story_drifts = [k for k in drifts if k.startswith("drift_story")]
    forces = [f"{d}_force" for d in damper_names]
    vels = [f"{d}_velocity" for d in damper_names]
    volts = [f"voltage[{d}]" for d in damper_names]
    sup = acc[1:] if levels[0] == "base" and len(levels) > 1 else acc
    nv = len(volts)
    out = {
        "peak_acc2_cm_s2": peak(acc[-1]) * CM,
        "rms_acc2_cm_s2": rms(acc[-1]) * CM,
        "peak_drift_cm": peak(drifts[0]) * CM,
        "rms_drift_cm": rms(drifts[0]) * CM,
        "peak_voltage_v": max(peak(v) for v in volts),
        "mean_voltage_v": sum(float(summaries[v][1]) for v in volts) / (n * nv),
        "rms_voltage_v": float(np.sqrt(max(sum(float(summaries[v][2]) for v in volts), 0.0) / (n * nv))),
        "peak_interstory_drift_cm": max((peak(k) for k in story_drifts), default=0.0) * CM,
        "peak_floor_acc_cm_s2": max(peak(a) for a in acc) * CM,
        "rms_floor_acc_cm_s2": max(rms(a) for a in acc) * CM,
        "peak_force_n": max(peak(f) for f in forces),
        "rms_force_n": max(rms(f) for f in forces),
        "peak_ground_acc_cm_s2": _peak(ground_acc) * CM,
        "rms_ground_acc_cm_s2": _rms(ground_acc) * CM,
        "peak_damper_velocity_m_s": max(peak(v) for v in vels),
        "peak_superstructure_acc_cm_s2": max(peak(a) for a in sup) * CM,
        "rms_superstructure_acc_cm_s2": max(rms(a) for a in sup) * CM,
    }
    nan = float("nan")
    if not set(SUMMARY_SERIES) <= set(summaries):
        out.update(peak_base_shear_n=nan, peak_structural_shear_n=nan, damper_force_ratio=nan, damper_energy_ratio=nan)
    else:
        peak_base = peak("base_shear")
        put_in = float(summaries["input_power"][1]) * dt
        out.update(peak_base_shear_n=peak_base, peak_structural_shear_n=peak("structural_shear"),
                   damper_force_ratio=peak("ground_damper_force") / peak_base if peak_base > 0 else nan,
                   damper_energy_ratio=float(summaries["damper_power"][1]) * dt / put_in if put_in > 0 else nan)
    per_floor = {"levels": list(levels), "stories": list(stories),
                 "peak_disp_cm": [peak(f"disp_{x}") * CM for x in levels],
                 "rms_disp_cm": [rms(f"disp_{x}") * CM for x in levels],
                 "peak_interstory_drift_cm": [peak(k) * CM for k in drifts],
                 "rms_interstory_drift_cm": [rms(k) * CM for k in drifts],
                 "peak_abs_acc_cm_s2": [peak(a) * CM for a in acc], "rms_abs_acc_cm_s2": [rms(a) * CM for a in acc]}
    per_damper = {"dampers": list(damper_names), "peak_force_n": [peak(f) for f in forces],
                  "rms_force_n": [rms(f) for f in forces], "peak_velocity_m_s": [peak(v) for v in vels],
                  "peak_voltage_v": [peak(v) for v in volts]}
    return {k: out[k] for k in METRICS}, {"per_floor": per_floor, "per_damper": per_damper}


def flat_floor_columns(per: dict) -> dict[str, float]:
    """The per-level and per-damper arrays as flat columns ``<metric>[<level>]`` (study tables)."""
    cols = {}
    pf, pd = per["per_floor"], per["per_damper"]
    for key in FLOOR_METRICS:
        names = pf["stories"] if "drift" in key else pf["levels"]
        cols.update({f"{key}[{nm}]": v for nm, v in zip(names, pf[key])})
    for key in DAMPER_METRICS:
        cols.update({f"damper_{key}[{nm}]": v for nm, v in zip(pd["dampers"], pd[key])})
    return cols


def benchmark_indices(metrics: dict, uncontrolled: dict) -> dict[str, float]:
    """J1-J9 of the smart base-isolation benchmark (:data:`BENCHMARK_INDICES`): the ratios of a
    case's metrics to those of the same case without the damper (``uncontrolled``), and J6, J9
    within the run."""
    return {name: float(v) for name, v in benchmark_index_columns(metrics, uncontrolled).items()}


def benchmark_index_columns(metrics, uncontrolled) -> dict[str, np.ndarray]:
    """:func:`benchmark_indices` of many cases at once: ``metrics`` and ``uncontrolled`` map each
    metric to an array over the cases (case ``i`` of ``uncontrolled`` is the structure without
    damper on case ``i``; NaN where there is none, or a metric missing) or, for one case, to a
    number; the same ratios, elementwise (a table's columns, e.g. a study's rows)."""
    out = {}
    for name, (metric, _) in BENCHMARK_INDICES.items():
        if metric is None:
            out[name] = np.asarray(metrics["damper_force_ratio" if name == "J6" else "damper_energy_ratio"], dtype=float)
            continue
        num = np.asarray(metrics[metric], dtype=float)
        den = np.asarray(uncontrolled[metric], dtype=float) if metric in uncontrolled else np.full(num.shape, np.nan)
        with np.errstate(divide="ignore", invalid="ignore"):
            out[name] = np.where(den > 0, num / den, np.nan)
    return out


def j_indices(result: "SimulationResult", uncontrolled: "SimulationResult", mass: np.ndarray) -> dict[str, float]:
    """J1..J8 with descriptive names, normalised by the ``uncontrolled`` run (``J6_device_force``:
    the peak damper force over the *uncontrolled* peak base shear), then J1-J9 under the
    benchmark's names (:func:`benchmark_indices`)."""
    base, story = shears(result, mass)
    base0, story0 = shears(uncontrolled, mass)
    m, m0 = case_metrics(result, mass), case_metrics(uncontrolled, mass)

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
        **benchmark_indices(m, m0),
    }
