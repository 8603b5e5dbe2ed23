"""Controllers judged on fair ground: every one on the same suite, against the passive frontier.

:func:`compare` runs controllers over a suite (one batch each) and gives, per controller and per
intensity, the medians of peak 2nd-floor acceleration and peak base drift, the ratio to passive
4 V (the paper's baseline) and to the passive frontier at the controller's own drift, the share
of cases better than the frontier and the worst case. :func:`table_markdown` prints it;
:func:`pareto_groups` feeds :func:`studio.tuning.figures.pareto_figure`.
"""

from __future__ import annotations

import numpy as np

from studio.problem import Problem
from studio.simulation.batch import simulate_batch
from studio.tuning.evaluate import score_metrics
from studio.tuning.suite import Suite


def _reference_voltage(s: Suite, v: float) -> float:
    return min(s.passive, key=lambda x: abs(x - v))


def compare(problem: Problem, s: Suite, controllers: dict, statistic: str = "median+q80") -> dict:
    """``{name: {"all": figures, pga: figures, ...}}`` for every controller (a
    :class:`~studio.controllers.base.Controller` or a spec string), plus ``"passive 4 V"``.

    Figures: ``median_acc2_cm_s2``, ``median_drift_cm``, ``median_vs_passive4`` (median of the
    per-case acceleration ratio to passive 4 V), ``median_ratio`` (to the frontier at equal
    drift), ``share_better``, ``worst_ratio``, ``q80_ratio``, ``n``, and what the controller does with
    the damper: ``median_mean_voltage_v`` and ``median_peak_voltage_v`` (V, medians over the cases
    of each case's mean and peak applied voltage).
    """
    from studio.controllers.registry import resolve

    v4 = _reference_voltage(s, 4.0 if problem.damper.v_max >= 4.0 else 0.5 * problem.damper.v_max)
    p4 = s.passive[v4]
    p4_acc = np.array([m["peak_acc2_cm_s2"] for m in p4])
    p4_drift = [m["peak_drift_cm"] for m in p4]
    stroke_cm = 100.0 * float(problem.damper.stroke_m)
    results = {f"passive {v4:g} V": p4}
    for name, ctl in controllers.items():
        c = resolve(ctl, problem) if isinstance(ctl, str) else ctl
        results[name] = simulate_batch(problem, s.controller_cases(c))
    out = {}
    pgas = np.asarray(s.pga_g)
    for name, metrics in results.items():
        sc = score_metrics(metrics, s.frontiers, p4_drift, statistic, stroke_cm)
        r = np.asarray(sc["ratios"])
        acc = np.asarray(sc["acc2_cm_s2"])
        drift = np.asarray(sc["drift_cm"])
        mean_v = np.array([m.get("mean_voltage_v", np.nan) for m in metrics], dtype=float)
        peak_v = np.array([m.get("peak_voltage_v", np.nan) for m in metrics], dtype=float)
        groups = {"all": np.ones(len(r), bool)}
        groups.update({float(p): pgas == p for p in s.intensities()})
        out[name] = {}
        for key, mask in groups.items():
            rr = r[mask]
            out[name][key] = {
                "n": int(mask.sum()),
                "median_acc2_cm_s2": float(np.median(acc[mask])),
                "median_drift_cm": float(np.median(drift[mask])),
                "median_vs_passive4": float(np.median(acc[mask] / p4_acc[mask])),
                "median_ratio": float(np.nanmedian(rr)),
                "q80_ratio": float(np.nanquantile(rr, 0.8)),
                "worst_ratio": float(np.nanmax(rr)),
                "share_better": float(np.mean(rr < 1.0)),
                "median_mean_voltage_v": float(np.median(mean_v[mask])),
                "median_peak_voltage_v": float(np.median(peak_v[mask])),
            }
        out[name]["objective"] = sc["objective"]
    return out


def table_markdown(figures: dict, title: str = "") -> str:
    """A markdown table of :func:`compare`'s ``"all"`` figures, one row per controller."""
    head = ("| controller | median peak acc2 (cm/s^2) | median peak drift (cm) | vs passive 4 V | "
            "vs frontier at equal drift (median) | better than frontier | worst | mean / peak voltage (V) |")
    lines = ([f"**{title}**", ""] if title else []) + [head, "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for name, f in figures.items():
        a = f["all"]
        lines.append(f"| {name} | {a['median_acc2_cm_s2']:.1f} | {a['median_drift_cm']:.3f} | "
                     f"{a['median_vs_passive4']:.3f} | {a['median_ratio']:.3f} | {100 * a['share_better']:.0f} % | "
                     f"{a['worst_ratio']:.2f} | {a['median_mean_voltage_v']:.2f} / {a['median_peak_voltage_v']:.2f} |")
    return "\n".join(lines) + "\n"


def pareto_groups(s: Suite, figures: dict, label: str) -> dict:
    """Per intensity of ``s``: the passive voltages' median drift and acceleration (the curve) and
    each controller's medians (a point), for :func:`~studio.tuning.figures.pareto_figure`."""
    groups = {}
    pgas = np.asarray(s.pga_g)
    for p in s.intensities():
        mask = pgas == p
        volts = sorted(s.passive)
        drifts = [float(np.median(np.asarray([m["peak_drift_cm"] for m in s.passive[v]])[mask])) for v in volts]
        accs = [float(np.median(np.asarray([m["peak_acc2_cm_s2"] for m in s.passive[v]])[mask])) for v in volts]
        pts = {name: (f[p]["median_drift_cm"], f[p]["median_acc2_cm_s2"]) for name, f in figures.items()
               if not name.startswith("passive")}
        groups[f"{label}, {p:g} g ({int(mask.sum())} records)"] = {"passive": (volts, drifts, accs), "controllers": pts}
    return groups


def validate_result(result, problem: Problem | None = None, validation=None, statistic: str = "median+q80",
                    others: dict | None = None) -> dict:
    """Judge a tuning's best candidate on the validation suite (records it never saw) and on its
    training suite, beside its start point and passive 4 V; write ``validation.md`` and
    ``pareto.png`` next to the tuning's files and the figures into ``tuning.json``.

    ``others``: further controllers to put on the same ground (name -> controller or spec).
    Returns ``result.validation``: ``train`` and ``validation`` figures (:func:`compare`), the
    markdown ``table``.
    """
    import json

    from studio.problem import default_problem
    from studio.tuning.figures import pareto_figure
    from studio.tuning.suite import VALIDATION_SPEC, build_suite
    from studio.tuning.tunables import build_candidate, tunable

    problem = problem if problem is not None else default_problem()
    t = tunable(result.kind)
    controllers = {}
    for label, rec in ((f"{t.kind} (start)", result.start), (f"{t.kind} (tuned)", result.best)):
        ctl, _, status, message = build_candidate(t, problem, rec["values"])
        if ctl is not None:
            controllers[label] = ctl
    controllers.update(others or {})
    val = validation if isinstance(validation, Suite) else build_suite(problem, validation or VALIDATION_SPEC,
                                                                       "--validation")
    train_fig = compare(problem, result.train, controllers, statistic)
    val_fig = compare(problem, val, controllers, statistic)
    text = (table_markdown(train_fig, f"training suite ({result.train.spec.text}, {result.train.n_cases} cases)")
            + "\n" + table_markdown(val_fig, f"validation suite ({val.spec.text}, {val.n_cases} cases)"))
    out = result.files["tuning_json"].parent
    (out / "validation.md").write_text(text)
    groups = {**pareto_groups(result.train, train_fig, "training"), **pareto_groups(val, val_fig, "validation")}
    pareto_figure(groups, out / "pareto.png", title=f"tune {t.kind}: medians per suite and intensity")
    result.validation = {"train": train_fig, "validation": val_fig, "table": text, "validation_suite": val.spec.text,
                         "validation_cases": val.n_cases}
    result.files.update(validation_md=out / "validation.md", pareto_png=out / "pareto.png")
    summary = json.loads(result.files["tuning_json"].read_text())
    summary["validation"] = _str_keys({k: v for k, v in result.validation.items() if k != "table"})
    result.files["tuning_json"].write_text(json.dumps(summary, indent=2, sort_keys=True, default=str))
    return result.validation


def _str_keys(x):
    if isinstance(x, dict):
        return {(f"{k:g} g" if isinstance(k, float) else str(k)): _str_keys(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_str_keys(v) for v in x]
    return x


def fair_comparison(problem: Problem, controllers: dict, suites: dict, out_dir, statistic: str = "median+q80") -> dict:
    """Every controller on every suite (name -> spec or :class:`Suite`), against passive 4 V and
    the passive frontier at equal drift; writes ``fair.md`` and ``pareto.png`` into ``out_dir``.
    Returns ``{suite name: figures}`` (:func:`compare`) and the markdown under ``"table"``."""
    from pathlib import Path

    from studio.tuning.figures import pareto_figure
    from studio.tuning.suite import build_suite

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    result, text, groups = {}, "", {}
    for name, spec in suites.items():
        s = spec if isinstance(spec, Suite) else build_suite(problem, spec, name)
        figs = compare(problem, s, controllers, statistic)
        result[name] = figs
        text += table_markdown(figs, f"{name} ({s.spec.text}, {s.n_cases} cases)") + "\n"
        groups.update(pareto_groups(s, figs, name))
    (out / "fair.md").write_text(text)
    pareto_figure(groups, out / "pareto.png", "peak 2nd-floor acceleration vs peak base drift (medians): "
                                              "passive 0-8 V (curve), controllers (points)")
    result["table"] = text
    return result
