"""Closed-loop simulation speed: compiled roll-out vs a plain numpy RK4 loop, same run.

One 53.7 s El Centro record (0.2 g, recorded time scale) at 500 Hz with 4 RK4 substeps, passive
4 V. The numpy baseline integrates the same model (structure + modified Bingham with Karnopp
stiction, sensors omitted) with a Python loop over steps. Prints, last, a JSON object with
``seconds_per_run``, ``speedup_vs_numpy_loop``, ``numpy_loop_seconds``, ``first_run_seconds``
(includes code generation and compilation unless cached), the same run time with the LPV and
clipped-optimal controllers in the loop, the per-case wall and CPU time of those two in batches of
16 cases per compiled call (``lpv_batch_ms_per_case``, ``lpv_batch_cpu_ms_per_case``, ...), and
``peak_rss_mb``.
"""

import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import emit  # noqa: E402  (prints the figures with json.dumps as the last line)

from studio.controllers import Passive  # noqa: E402
from studio.models.plant import STICK_TAU, STICTION_BAND  # noqa: E402
from studio.models.structure import ShearBuilding  # noqa: E402
from studio.problem import default_problem  # noqa: E402
from studio.simulation.case import prepare_motion  # noqa: E402
from studio.simulation.simulate import simulate  # noqa: E402


def numpy_loop(problem, ag: np.ndarray, dt: float, substeps: int, v: float) -> np.ndarray:
    st = ShearBuilding.from_spec(problem.structure)
    Minv = np.linalg.inv(st.M)
    p = problem.damper.params
    mob = Minv[0, 0]

    def rhs(x, a):
        q, qd = x[:3], x[3:]
        f_rest = -st.C @ qd - st.K @ q - st.M @ st.Lambda * a
        xd = qd[0]
        fc = p["f_a"] + p["f_b"] * v
        visc = (p["c_0"] + p["c_0v"] * v) * np.exp(-(xd / p["v_0"]) ** 2) * xd
        if abs(xd) < STICTION_BAND:
            hold = ((Minv @ f_rest)[0] + xd / STICK_TAU) / mob
            fr = min(max(hold - visc, -fc), fc)
        else:
            fr = fc * np.sign(xd)
        F = fr + visc
        return np.concatenate([qd, Minv @ (f_rest + st.Gamma[:, 0] * F)])

    x = np.zeros(6)
    h = dt / substeps
    out = np.empty(ag.size)
    for k in range(ag.size):
        a0, a1 = ag[k], ag[min(k + 1, ag.size - 1)]
        for i in range(substeps):
            t0 = i * h
            a = lambda tau: a0 + (a1 - a0) * (t0 + tau) / dt  # noqa: E731
            k1 = rhs(x, a(0))
            k2 = rhs(x + h / 2 * k1, a(h / 2))
            k3 = rhs(x + h / 2 * k2, a(h / 2))
            k4 = rhs(x + h * k3, a(h))
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out[k] = x[0]
    return out


def main():
    problem = default_problem()
    motion = prepare_motion(problem, "el-centro", 0.2, time_scale=1.0).resampled(problem.sensors.dt)
    ctrl = Passive(4.0)
    t0 = time.perf_counter()
    r = simulate(problem, motion, ctrl)
    first = time.perf_counter() - t0
    times = []
    for _ in range(7):
        t0 = time.perf_counter()
        simulate(problem, motion, ctrl)
        times.append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    drift_np = numpy_loop(problem, motion.acc, problem.sensors.dt, 4, 4.0)
    t_np = time.perf_counter() - t0
    # the same model: the two drifts agree (the compiled result lags the state by one sample)
    dev = float(np.max(np.abs(np.append(r["drift_base"][1:], drift_np[-1]) - drift_np)) / np.max(np.abs(drift_np)))
    med = statistics.median(times)
    # the linear controllers of the later issues, timed the same way (compiled into the loop)
    from studio.controllers.registry import resolve

    others = {}
    for spec in ("lpv", "clipped_optimal"):
        c = resolve(spec, problem)
        simulate(problem, motion, c)
        ts = []
        for _ in range(5):
            t0 = time.perf_counter()
            simulate(problem, motion, c)
            ts.append(time.perf_counter() - t0)
        others[f"{spec}_seconds_per_run"] = round(statistics.median(ts), 4)
        # the same record, 16 cases per compiled call (studio.simulation.batch): per-case time
        # beside the single run above; CPU time too, the machine may be shared
        from studio.simulation.batch import BatchCase, simulate_batch

        cases = [BatchCase(motion, c) for _ in range(16)]
        simulate_batch(problem, cases[:1])
        walls, cpus = [], []
        for _ in range(3):
            t0, c0 = time.perf_counter(), time.process_time()
            simulate_batch(problem, cases)
            walls.append((time.perf_counter() - t0) / len(cases))
            cpus.append((time.process_time() - c0) / len(cases))
        others[f"{spec}_batch_ms_per_case"] = round(1e3 * statistics.median(walls), 2)
        others[f"{spec}_batch_cpu_ms_per_case"] = round(1e3 * statistics.median(cpus), 2)
    emit({**others, "seconds_per_run": round(med, 4), "min_seconds_per_run": round(min(times), 4),
          "first_run_seconds": round(first, 3), "numpy_loop_seconds": round(t_np, 3),
          "speedup_vs_numpy_loop": round(t_np / med, 1), "samples": int(motion.n), "substeps": 4,
          "max_rel_deviation_vs_numpy": dev, "record_seconds": round(motion.duration, 2)})


if __name__ == "__main__":
    main()
