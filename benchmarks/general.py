"""Beyond the paper's testbed: the compiled loop on Dyke et al. (1996)'s frame (Spencer's Bouc-Wen
damper at its 32 RK4 substeps per sample, a force sensor) and on a building with two dampers,
against the paper's passive case measured in the same run.

    python benchmarks/general.py

Last line: a JSON object with the seconds per run (medians of 5), the ratios to the paper's
passive run, the RK4 steps per run (deterministic) and ``peak_rss_mb``.
"""

import copy
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from _common import emit  # noqa: E402

import studio  # noqa: E402
from studio.controllers.registry import resolve  # noqa: E402
from studio.problem import problem_from_dict  # noqa: E402
from studio.simulation.case import prepare_motion  # noqa: E402
from studio.simulation.simulate import build_plant, simulate  # noqa: E402


def timed(problem, motion, spec, repeats=5):
    ctl = resolve(spec, problem)
    plant = build_plant(problem, damper=ctl.damper)
    r = simulate(problem, motion, ctl, plant=plant)  # compiles (cached on disk between runs)
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        simulate(problem, motion, ctl, plant=plant)
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts), r


def main():
    from test_multi_damper import TWO_DAMPERS

    paper = studio.load_problem()
    dyke = studio.load_problem(ROOT / "problems" / "dyke1996_three_story.toml")
    two = problem_from_dict(copy.deepcopy(TWO_DAMPERS), "two.toml")
    figures = {}
    base, r = timed(paper, prepare_motion(paper, "el-centro", 0.2), "passive:4")
    figures["paper_passive_seconds_per_run"] = round(base, 4)
    figures["paper_rk4_steps"] = int(r.time.size * r.info["substeps"])
    for label, problem, spec in (("dyke_passive", dyke, "passive:2.25"), ("dyke_clipped_optimal", dyke, "clipped_optimal"),
                                 ("two_dampers_passive", two, "passive:4,6"),
                                 ("two_dampers_clipped_optimal", two, "clipped_optimal")):
        t, r = timed(problem, prepare_motion(problem, "el-centro", problem.cases[0].pga_g), spec)
        steps = int(r.time.size * r.info["substeps"])
        figures[f"{label}_seconds_per_run"] = round(t, 4)
        figures[f"{label}_rk4_steps"] = steps
        figures[f"{label}_ratio_to_paper_passive"] = round(t / base, 2)
        figures[f"{label}_us_per_rk4_step"] = round(1e6 * t / steps, 4)
    emit(figures)


if __name__ == "__main__":
    main()
