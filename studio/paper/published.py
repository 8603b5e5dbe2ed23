"""The paper's published results (Tables I and II, Fig. 3), for side-by-side comparison.

Experimental values from the paper, in its units: cm/s^2 for accelerations, cm for drifts.
Keys: ``(record, pga_g)`` then controller (``without``, ``passive`` = 4 V, ``lpv``).
"""

from __future__ import annotations

CASES = (("el-centro", 0.2), ("el-centro", 0.6), ("northridge", 0.3), ("northridge", 0.7))
CONTROLLERS = ("without", "passive", "lpv")

_PEAK_ACC2 = {"without": (250.5, 838.7, 312.3, 840.3), "passive": (193.8, 510.3, 204.6, 500.1),
              "lpv": (137.5, 464.7, 180.2, 454.9)}
_PEAK_DRIFT = {"without": (0.4309, 1.282, 0.6089, 1.531), "passive": (0.2285, 0.9130, 0.3639, 1.1857),
               "lpv": (0.3040, 0.9277, 0.4182, 1.016)}
_RMS_ACC2 = {"without": (44.39, 176.1, 78.29, 215.82), "passive": (32.56, 76.48, 31.68, 73.95),
             "lpv": (23.79, 76.41, 28.63, 72.41)}
_RMS_DRIFT = {"without": (0.0940, 0.3933, 0.2048, 0.5702), "passive": (0.0242, 0.1054, 0.0367, 0.1295),
              "lpv": (0.0337, 0.1250, 0.0466, 0.1377)}
PEAK_GROUND = (196.2, 590.5, 295.3, 688.7)
RMS_GROUND = (26.22, 78.68, 35.33, 82.67)

#: The damper the paper identified (section III, modified Bingham model eq. 1), SI units, and
#: how much lower its RMS force error is than the standard Bingham model's (%)
DAMPER_PARAMS = {"f_a": 0.35, "f_b": 0.05, "c_0": 26.7, "c_0v": 3.1, "v_0": 0.50}
RMS_IMPROVEMENT_PCT = 5.0

#: Fig. 3: the best constant voltage per El Centro intensity (0.2, 0.4, 0.6, 0.8 g)
BEST_PASSIVE_V = {0.2: 2.0, 0.4: 4.0, 0.6: 4.0, 0.8: 8.0}
PASSIVE_VOLTAGE_V = 4.0

METRICS = ("peak_acc2_cm_s2", "rms_acc2_cm_s2", "peak_drift_cm", "rms_drift_cm")
_TABLES = {"peak_acc2_cm_s2": _PEAK_ACC2, "peak_drift_cm": _PEAK_DRIFT, "rms_acc2_cm_s2": _RMS_ACC2,
           "rms_drift_cm": _RMS_DRIFT}


def case_index(record: str, pga_g: float) -> int | None:
    """The position of a case in the paper's tables, or ``None`` if the paper has no such case."""
    for i, (rec, g) in enumerate(CASES):
        if rec == record and abs(g - pga_g) < 1e-9:
            return i
    return None


def value(metric: str, record: str, pga_g: float, controller: str) -> float | None:
    """The published value, or ``None`` where the paper has none."""
    table = _TABLES.get(metric, {}).get(controller)
    i = case_index(record, pga_g)
    return None if table is None or i is None else table[i]


def as_dict() -> dict:
    """The ``paper`` block of results.json."""
    cases = []
    for i, (rec, g) in enumerate(CASES):
        for c in CONTROLLERS:
            row = {"record": rec, "pga_g": g, "controller": c}
            row.update({m: _TABLES[m][c][i] for m in METRICS})
            cases.append(row)
    return {
        "source": "Tables I-II and Fig. 3 of the paper (experimental)",
        "cases": cases,
        "ground": [{"record": r, "pga_g": g, "peak_cm_s2": PEAK_GROUND[i], "rms_cm_s2": RMS_GROUND[i]}
                   for i, (r, g) in enumerate(CASES)],
        "best_passive_v": {str(k): v for k, v in BEST_PASSIVE_V.items()},
        "passive_voltage_v": PASSIVE_VOLTAGE_V,
    }
