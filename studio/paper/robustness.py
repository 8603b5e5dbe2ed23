"""Robustness of the designed controllers to model mismatch.

Every controller is designed on the nominal problem and then run, unchanged, on perturbed
"truth" plants, for the paper's four earthquake cases:

* ``nominal``: the design model, no noise (the reference of every ratio);
* ``noise``: the problem's sensor noise levels, seeded;
* ``bouc_wen``: Spencer's modified Bouc-Wen damper (scaled to the paper's device) in place of the
  modified Bingham model;
* ``sample_k``: a seeded sample of damper parameters (each x U(0.8, 1.2)) and floor masses (each
  x U(0.9, 1.1)), with sensor noise on.

The degradation of a controller is the ratio of a metric under a scenario to its nominal value
in the same case; the table reports its median and worst over cases and samples.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from studio.problem import Problem
from studio.simulation.variants import PlantVariant

METRICS = ("peak_acc2_cm_s2", "rms_acc2_cm_s2", "peak_drift_cm")


@dataclass(frozen=True)
class Scenario:
    """A named plant variant with optional seeded sensor noise."""

    name: str
    variant: PlantVariant = PlantVariant()
    noise_seed: int | None = None

    def as_dict(self) -> dict:
        v = self.variant
        return {"name": self.name, "damper_model": v.damper_model,
                "damper_factors": dict(v.damper_factors) or None, "mass_factors": v.mass_factors or None,
                "noise_seed": self.noise_seed}


def scenarios(problem: Problem, n_samples: int, seed: int = 2024) -> list[Scenario]:
    rng = np.random.default_rng(seed)
    out = [Scenario("nominal"), Scenario("noise", noise_seed=seed),
           Scenario("bouc_wen", PlantVariant(damper_model="bouc-wen"))]
    names = list(problem.damper.params)
    n = problem.structure.mass.shape[0]
    for k in range(n_samples):
        damper = tuple((p, float(rng.uniform(0.8, 1.2))) for p in names)
        mass = tuple(float(x) for x in rng.uniform(0.9, 1.1, n))
        out.append(Scenario(f"sample_{k}", PlantVariant(mass_factors=mass, damper_factors=damper), seed + 1 + k))
    return out


def robustness_study(problem: Problem, specs: list[str], n_samples: int = 4, cases=None,
                     progress=None, design_problem: Problem | None = None, cache=None) -> dict:
    """Run every controller spec (designed on ``design_problem``, default ``problem``) under every
    scenario on ``cases`` (default the problem's); returns rows and a degradation table.

    ``cache`` (:class:`studio.paper.runs.RunCache`): the closed loops, so that the nominal and
    Bouc-Wen loops other sections run are run once; ``progress``: a
    :class:`~studio.report.progress.Progress` that gets a unit per closed loop.
    """
    from studio.paper.runs import RunCache

    cache = cache if cache is not None else RunCache(problem, design_problem)
    rows = []
    scs = scenarios(problem, n_samples)
    cases = cases if cases is not None else [(c.record, c.pga_g) for c in problem.cases]
    for spec in specs:
        kind = cache.controller(spec).kind
        for sc in scs:
            for record, g in cases:
                row = cache.case(record, g, spec, variant=sc.variant, noise_seed=sc.noise_seed).row
                rows.append({"controller": kind, "scenario": sc.name, "record": record, "pga_g": g,
                             **{m: row[m] for m in METRICS}})
                if progress is not None:
                    progress.advance()
    return {"scenarios": [s.as_dict() for s in scs], "rows": rows,
            "degradation": degradation_table(rows)}


def section_specs(out_dir) -> list[str]:
    """The controllers of the robustness section: the tables' without the structure alone and
    the LPV controller without anti-windup, and without IPOPT in the loop."""
    from studio.paper.controllers import table_controllers

    return [s for s in table_controllers(out_dir, quick=True) if s != "without" and not s.startswith("lpv_no_aw")]


def n_loops(problem: Problem, out_dir, quick: bool) -> int:
    """Closed loops of :func:`reproduce_section` (for the progress display)."""
    return len(section_specs(out_dir)) * len(scenarios(problem, 2 if quick else 8)) * len(problem.cases)


def degradation_table(rows: list[dict]) -> list[dict]:
    """Median and worst ratio to the nominal run, per controller and scenario family."""
    nominal = {(r["controller"], r["record"], r["pga_g"]): r for r in rows if r["scenario"] == "nominal"}
    families: dict[tuple[str, str], dict[str, list[float]]] = {}
    for r in rows:
        if r["scenario"] == "nominal":
            continue
        fam = "parameter_samples" if r["scenario"].startswith("sample_") else r["scenario"]
        ref = nominal[(r["controller"], r["record"], r["pga_g"])]
        acc = families.setdefault((r["controller"], fam), {m: [] for m in METRICS})
        for m in METRICS:
            acc[m].append(r[m] / ref[m] if ref[m] > 0 else float("nan"))
    table = []
    for (ctrl, fam), ratios in families.items():
        entry = {"controller": ctrl, "scenario": fam}
        for m in METRICS:
            entry[f"{m}_median_ratio"] = float(np.median(ratios[m]))
            entry[f"{m}_worst_ratio"] = float(np.max(ratios[m]))
        table.append(entry)
    return table


def reproduce_section(problem: Problem, out_dir, quick: bool, design_problem: Problem | None = None,
                      cache=None, progress=None) -> dict:
    from studio.paper import report

    res = robustness_study(problem, section_specs(out_dir), n_samples=2 if quick else 8, progress=progress,
                           design_problem=design_problem, cache=cache)
    cols = ["controller", "scenario"] + [f"{m}_{k}_ratio" for m in METRICS for k in ("median", "worst")]
    text = report.rows_table(res["degradation"], cols)
    (out_dir / "robustness.txt").write_text("Degradation under model mismatch (ratio to nominal)\n" + text + "\n")
    report.write_csv([cols] + [[r[c] for c in cols] for r in res["degradation"]], out_dir / "robustness.csv")
    return res
