"""Summary tables of a study: per controller (and per intensity), each metric's median and
maximum, the median and worst ratio to the passive reference and to the structure without
damper, and, with two passive voltages or more, the peak acceleration's ratio to the passive
frontier at equal drift (``median_vs_frontier``, ``better_than_frontier``).

With bound tasks (``[bound]`` in the spec), :func:`with_efficiency` adds each controller's share
of the achievable gain over the passive frontier as a further metric, ``efficiency``.

Ratios are paired: a controller's case is divided by the reference's case with the same record,
PGA, time scale and uncertainty sample (the same plant and the same noise). All metrics are
"lower is better", so the worst ratio is the largest one. Cases that failed, and pairs whose
reference value is zero (e.g. the damper force of the structure without damper), give no ratio.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from studio.metrics import BENCHMARK_INDICES, benchmark_index_columns
from studio.frontier import efficiency_at_drift, frontier_from_rows, passive_frontier, passive_voltage

PAIR_COLUMNS = ["record", "pga_g", "time_scale", "sample"]


def with_benchmark_indices(rows: pd.DataFrame, without: str | None) -> pd.DataFrame:
    """``rows`` with the benchmark indices J1-J9 (:func:`studio.metrics.benchmark_index_columns`)
    as columns, each case paired with the structure without damper (the ``without`` controller)
    on the same record, PGA, time scale and uncertainty sample; NaN where there is no such case."""
    out = rows.copy()
    for name in BENCHMARK_INDICES:
        out[name] = np.nan
    if without is None or "controller" not in rows or not (rows["controller"] == without).any():
        return out
    needed = [m for m, _ in BENCHMARK_INDICES.values() if m is not None]
    if not all(m in rows for m in needed):
        return out
    ref = rows[(rows["controller"] == without) & (rows["status"] == "ok")]
    ref = ref.drop_duplicates(PAIR_COLUMNS, keep="last")[PAIR_COLUMNS + needed].assign(_paired=True)
    paired = rows[PAIR_COLUMNS].merge(ref, on=PAIR_COLUMNS, how="left")  # keeps the order of rows
    use = paired["_paired"].eq(True).to_numpy() & (rows["status"] == "ok").to_numpy()
    own = {c: rows[c].to_numpy() for c in (*needed, "damper_force_ratio", "damper_energy_ratio")}
    indices = benchmark_index_columns(own, {m: paired[m].to_numpy() for m in needed})
    for name, values in indices.items():
        out[name] = np.where(use, values, np.nan)
    return out


def with_efficiency(rows: pd.DataFrame, bound_tasks: dict, metric: str) -> pd.DataFrame:
    """``rows`` with an ``efficiency`` column: for each controller that a bound task takes its
    drift from, ``(frontier - controller) / (frontier - bound)`` in ``metric``, the frontier
    interpolated from the study's ``passive:V`` rows of the same record, PGA, time scale and
    sample at the controller's drift (see :mod:`studio.frontier`); ``nan`` elsewhere, and where
    fewer than two passive voltages or no bracketing pair exist."""
    out = rows.copy()
    out["efficiency"] = np.nan
    ok = out[out["status"] == "ok"]
    for _, group in ok.groupby(PAIR_COLUMNS, sort=False):
        frontier = frontier_from_rows(group.to_dict("records"), metric=metric, label="controller")
        if frontier is None:
            continue
        for label, task in bound_tasks.items():
            bound = group.loc[group["controller"] == label, metric]
            for i, r in group[group["controller"] == task.drift_of].iterrows():
                if len(bound):
                    out.at[i, "efficiency"] = efficiency_at_drift(r[metric], r["peak_drift_cm"], frontier,
                                                                  float(bound.iloc[0]))
    return out


def _ratios(ok: pd.DataFrame, metrics: list[str], reference: str | None, suffix: str) -> pd.DataFrame:
    cols = {m: f"{m}/{suffix}" for m in metrics}
    if reference is None or not (ok["controller"] == reference).any():
        return pd.DataFrame({c: np.full(len(ok), np.nan) for c in cols.values()}, index=ok.index)
    ref = ok.loc[ok["controller"] == reference, PAIR_COLUMNS + metrics]
    merged = ok[PAIR_COLUMNS].merge(ref, on=PAIR_COLUMNS, how="left")
    merged.index = ok.index
    out = {}
    for m, c in cols.items():
        den = merged[m].to_numpy(dtype=float)
        num = ok[m].to_numpy(dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            out[c] = np.where(den > 0, num / den, np.nan)
    return pd.DataFrame(out, index=ok.index)


def _frontier_ratios(ok: pd.DataFrame) -> pd.Series:
    """``peak_acc2_cm_s2/frontier``: each row's peak 2nd-floor acceleration over the passive
    frontier at its own peak drift (the study's ``passive:V`` controllers of the same record, PGA,
    time scale and sample, interpolated in drift; :mod:`studio.frontier`); ``nan`` with fewer than
    two passive voltages or a drift outside their range."""
    out = pd.Series(np.nan, index=ok.index, name="peak_acc2_cm_s2/frontier")
    if ok.empty or not {"peak_acc2_cm_s2", "peak_drift_cm", "controller"} <= set(ok.columns):
        return out
    acc = ok["peak_acc2_cm_s2"].to_numpy(dtype=float)
    drift = ok["peak_drift_cm"].to_numpy(dtype=float)
    volts = np.array([np.nan if (v := passive_voltage(c)) is None else v for c in ok["controller"]])
    usable = np.isfinite(volts) & np.isfinite(acc) & np.isfinite(drift)
    codes = ok.groupby(PAIR_COLUMNS, sort=False).ngroup().to_numpy()
    ratios = np.full(acc.size, np.nan)
    order = np.argsort(codes, kind="stable")
    for rows in np.split(order, np.flatnonzero(np.diff(codes[order])) + 1):
        points = {volts[i]: (drift[i], acc[i]) for i in rows if usable[i]}  # one point per voltage
        if len(points) < 2:
            continue
        vs = sorted(points)
        f = passive_frontier(vs, [points[v][0] for v in vs], [points[v][1] for v in vs])
        for i in rows:
            value = f.at(drift[i])
            ratios[i] = acc[i] / value if np.isfinite(value) and value > 0 else np.nan
    out[:] = ratios
    return out


def with_ratios(rows: pd.DataFrame, metrics: list[str], passive: str | None, without: str | None) -> pd.DataFrame:
    """The successful rows with columns ``<metric>/passive``, ``<metric>/without`` and
    ``peak_acc2_cm_s2/frontier`` added."""
    ok = rows[rows["status"] == "ok"].copy()
    return pd.concat([ok, _ratios(ok, metrics, passive, "passive"), _ratios(ok, metrics, without, "without"),
                      _frontier_ratios(ok)], axis=1)


def summarise(rows: pd.DataFrame, metrics: list[str], controllers: list[str], passive: str | None,
              without: str | None, by: tuple[str, ...] = ()) -> pd.DataFrame:
    """One row per (controller, *by, metric).

    Columns: ``n`` (successful cases), ``failed``, ``median`` and ``max`` of the metric,
    ``median_vs_passive``, ``worst_vs_passive``, ``median_vs_without``, ``worst_vs_without``, and
    for ``peak_acc2_cm_s2`` ``median_vs_frontier`` and ``better_than_frontier`` (share of cases
    below the passive frontier at equal drift; the study needs two passive voltages or more).
    """
    ratios = with_ratios(rows, metrics, passive, without)
    columns = {c: ratios[c].to_numpy(dtype=float) for c in
               dict.fromkeys([*metrics, *(f"{m}/passive" for m in metrics), *(f"{m}/without" for m in metrics),
                              "peak_acc2_cm_s2/frontier"])}
    status_ok = (rows["status"] == "ok").to_numpy()
    out = []
    for keys, where in rows.groupby(["controller", *by], sort=False).indices.items():
        keys = keys if isinstance(keys, tuple) else (keys,)
        at = ratios.index.get_indexer(rows.index[where])
        at = at[at >= 0]  # the group's successful rows, in ``ratios``
        base = dict(zip(["controller", *by], keys))
        n_failed = int((~status_ok[where]).sum())
        for m in metrics:
            v = _present(columns[m][at])
            vp, vw = _present(columns[f"{m}/passive"][at]), _present(columns[f"{m}/without"][at])
            vf = _present(columns["peak_acc2_cm_s2/frontier"][at]) if m == "peak_acc2_cm_s2" else v[:0]
            out.append({**base, "metric": m, "n": int(v.size), "failed": n_failed,
                        "median": _median(v), "max": _max(v),
                        "median_vs_passive": _median(vp), "worst_vs_passive": _max(vp),
                        "median_vs_without": _median(vw), "worst_vs_without": _max(vw),
                        "median_vs_frontier": _median(vf),
                        "better_than_frontier": float((vf < 1.0).mean()) if vf.size else np.nan})
    table = pd.DataFrame(out)
    if table.empty:
        return table
    order = {c: i for i, c in enumerate(controllers)}
    morder = {m: i for i, m in enumerate(metrics)}
    table["_c"], table["_m"] = table["controller"].map(order), table["metric"].map(morder)
    return table.sort_values(["_m", "_c", *by]).drop(columns=["_c", "_m"]).reset_index(drop=True)


def _present(values: np.ndarray) -> np.ndarray:
    """``values`` without their NaNs (what pandas' reductions skip)."""
    return values[~np.isnan(values)]


def _median(values: np.ndarray) -> float:
    return float(np.median(values)) if values.size else np.nan


def _max(values: np.ndarray) -> float:
    return float(np.max(values)) if values.size else np.nan


def format_summary(table: pd.DataFrame, title: str, passive: str | None, without: str | None) -> str:
    """The summary as fixed-width text."""
    head = [title, f"ratios paired per record, PGA, time scale and uncertainty sample; "
                   f"passive reference: {passive or 'none'}; without damper: {without or 'none'}; "
                   "worst = largest ratio", ""]
    if table.empty:
        return "\n".join(head + ["(no successful cases)"]) + "\n"
    blocks = []
    for metric, group in table.groupby("metric", sort=False):
        blocks.append(f"{metric}\n" + group.drop(columns=["metric"]).to_string(
            index=False, float_format=lambda x: f"{x:.4g}", na_rep="-"))
    return "\n".join(head) + "\n\n".join(blocks) + "\n"
