"""Closed-loop simulation speed: compiled roll-out vs a plain numpy RK4 loop, same run.

One 53.7 s El Centro record (0.2 g, recorded time scale) at 500 Hz with 4 RK4 substeps, passive
4 V. The numpy baseline integrates the same model (structure + modified Bingham with Karnopp
stiction, sensors omitted) with a Python loop over steps. Prints, last, a JSON object with
``seconds_per_run``, ``speedup_vs_numpy_loop``, ``numpy_loop_seconds``, ``first_run_seconds``
(includes code generation and compilation unless cached), the same run time with the LPV and
clipped-optimal controllers in the loop, the per-case wall and CPU time of those two in batches of
16 cases per compiled call (``lpv_batch_ms_per_case``, ``lpv_batch_cpu_ms_per_case``, ...), and
``peak_rss_mb``.

Issue 13 (many cases per compiled call) adds: the same batches with two threads inside the call
(``*_batch_threads2_ms_per_case``: wall per case, and ``*_batch_threads2_cpu_ms_per_case``: the
CPU time of both threads per case), the batch of 16 copies of the record each with its own input
rows (``*_batch_distinct_records_ms_per_case``; the other batches share one record's rows, as a
tuning's candidates do), passive 4 V and the structure without damper in batches
(``passive_batch_ms_per_case``, ``without_batch_ms_per_case``), the batched kernel as it was
before the issue (CasADi's C one case at a time, its helpers as emitted, ``-O3``) timed in the
same run with the ratio of the medians (``*_batch_baseline_ms_per_case``,
``*_batch_speedup_vs_baseline``), and deterministic figures: the operations of the LPV sample
function (``lpv_sample_operations``, SX operations without the input loads) and, where valgrind
is installed, the instructions the CPU executes per case and sample in the batched kernels
(``*_kernel_instructions_per_sample``, callgrind, 4 cases of 5000 samples, libm included).
Timings are medians; the machine may be shared.
"""

import ctypes
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import casadi as ca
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


def batch_timing(problem, motion, controller, threads: int = 1, n: int = 16, reps: int = 3,
                 distinct: bool = False) -> tuple[float, float]:
    """Median wall and CPU time per case (ms) of ``n`` copies of one case in one batched call
    (``distinct``: each case its own copy of the motion, so each builds its own input rows, as
    the cases of different records do; else they share them, as a tuning's candidates do)."""
    import dataclasses

    from studio.simulation.batch import BatchCase, simulate_batch

    cases = [BatchCase(dataclasses.replace(motion) if distinct else motion, controller) for _ in range(n)]
    simulate_batch(problem, cases[:1], threads=threads)
    walls, cpus = [], []
    for _ in range(reps):
        t0, c0 = time.perf_counter(), time.process_time()
        simulate_batch(problem, cases, threads=threads)
        walls.append((time.perf_counter() - t0) / n)
        cpus.append((time.process_time() - c0) / n)
    return round(1e3 * statistics.median(walls), 2), round(1e3 * statistics.median(cpus), 2)


def kernel_inputs(problem, motion, controller, n: int = 16, samples: int | None = None):
    """The summarised sample function of ``controller``'s closed loop and the arguments of its
    batched roll-out for ``n`` copies of ``motion`` (its first ``samples`` samples)."""
    from studio.controllers.parametric import parametric
    from studio.models.sensors import SensorModel
    from studio.simulation.batch import _inputs, _summarised
    from studio.simulation.simulate import _sample_function, build_plant

    c = parametric(controller)
    plant = build_plant(problem, damper=c.damper)
    sensors = SensorModel(problem.sensors)
    dt = problem.sensors.dt
    G = _summarised(_sample_function(plant, sensors, c, dt, problem.simulation.substeps, problem.v_max), plant,
                    problem)
    U = _inputs(motion, dt, sensors, None)[:samples]
    carry0 = np.tile(np.concatenate([plant.initial_state(), sensors.initial_state(), c.x0, np.zeros(plant.n_v)]),
                     (n, 1))
    P = np.tile(np.concatenate([plant.parameter_vector(), c.parameters]), (n, 1))
    return G, (np.arange(n + 1) * U.shape[0], carry0, np.concatenate([U] * n), P)


def baseline_kernel(G):
    """The batched kernel as it was before issue 13: CasADi's C of the sample function (its
    helpers global, fmin/fmax through libm, no shared subexpressions), one case at a time, -O3;
    its library and ``run(args)``."""
    from studio import jit

    nc, nu, npar, no = G.size1_in(0), G.size1_in(1), G.size1_in(2), G.size1_out(1)
    driver = (jit._BATCH_DRIVER.replace("FN", G.name()).replace("NC", str(nc)).replace("NU", str(nu))
              .replace("NO", str(no)).replace("NP", str(npar)).replace("STUDIO_MAX_THREADS", "1"))
    lib = jit._build(G, driver, "batch_baseline", ("-O3", "-fPIC", "-shared", "-pthread"), inline_helpers=False)
    dll = ctypes.CDLL(str(lib))
    ptr = lambda a: a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))  # noqa: E731

    def run(args):
        off, carry0, U, P = args
        n = off.size - 1
        rows = (ctypes.c_void_p * n)(*[U[off[c]:].ctypes.data for c in range(n)])
        stats, ends = np.empty((n, 3, no)), np.empty((n, nc))
        off64 = np.ascontiguousarray(off, dtype=np.int64)
        if dll.studio_batch_threads(ctypes.c_longlong(n), off64.ctypes.data_as(ctypes.POINTER(ctypes.c_longlong)),
                                    ptr(carry0), rows, ptr(P), ptr(stats), ptr(ends), ctypes.c_int(1)):
            raise RuntimeError("baseline kernel failed")
        return stats

    return lib, run


_COUNTER = r"""
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
typedef int (*batch_t)(long long, const long long*, const double*, const double* const*, const double*, double*,
                       double*, int);
static void* slurp(const char* dir, const char* nm) {
  char p[4096]; long n; void* b; FILE* f;
  snprintf(p, sizeof p, "%s/%s.bin", dir, nm);
  f = fopen(p, "rb"); fseek(f, 0, SEEK_END); n = ftell(f); fseek(f, 0, SEEK_SET);
  b = malloc(n > 0 ? n : 1); if (fread(b, 1, n, f) != (size_t) n) return 0; fclose(f); return b;
}
int main(int argc, char** argv) {
  void* h = dlopen(argv[1], RTLD_NOW);
  batch_t fn = (batch_t) dlsym(h, "studio_batch_threads");
  long long n = atoll(argv[3]), nc = atoll(argv[4]), no = atoll(argv[5]), nu = atoll(argv[6]);
  long long* off = slurp(argv[2], "off"); double* c0 = slurp(argv[2], "c0");
  double* U = slurp(argv[2], "U"); double* P = slurp(argv[2], "P");
  const double** rows = malloc(sizeof(double*) * (n > 0 ? n : 1));
  for (long long c = 0; c < n; ++c) rows[c] = U + off[c] * nu;
  double* st = malloc(8 * (n * 3 * no + 1)); double* e = malloc(8 * (n * nc + 1));
  return n > 0 ? fn(n, off, c0, rows, P, st, e, 1) : 0;
}
"""


def instructions_per_sample(lib, G, args) -> int | None:
    """Instructions per case and sample of the batched kernel in ``lib`` (callgrind: a run of
    the cases minus a run without cases), or None without valgrind or a C compiler."""
    from studio import jit

    cc = jit.c_compiler()
    if shutil.which("valgrind") is None or shutil.which("callgrind_annotate") is None or cc is None:
        return None
    off, carry0, U, P = args
    with tempfile.TemporaryDirectory() as d:
        for nm, a in (("off", np.asarray(off, dtype=np.int64)), ("c0", carry0), ("U", U), ("P", P)):
            np.ascontiguousarray(a).tofile(os.path.join(d, f"{nm}.bin"))
        Path(d, "count.c").write_text(_COUNTER)
        subprocess.run([cc, "-O2", os.path.join(d, "count.c"), "-o", os.path.join(d, "count"), "-ldl"], check=True)

        def total(n):
            out = os.path.join(d, f"cg{n}.out")
            subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", os.path.join(d, "count"),
                            str(lib), d, str(n), str(G.size1_in(0)), str(G.size1_out(1)), str(G.size1_in(1))],
                           check=True, capture_output=True)
            ann = subprocess.run(["callgrind_annotate", out], capture_output=True, text=True, check=True).stdout
            return int([ln for ln in ann.splitlines() if "PROGRAM TOTALS" in ln][0].split()[0].replace(",", ""))

        n = off.size - 1
        return int(round((total(n) - total(0)) / int(off[-1])))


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
        wall, cpu = batch_timing(problem, motion, c, threads=1)
        others[f"{spec}_batch_ms_per_case"], others[f"{spec}_batch_cpu_ms_per_case"] = wall, cpu
        wall, cpu = batch_timing(problem, motion, c, threads=2)
        others[f"{spec}_batch_threads2_ms_per_case"], others[f"{spec}_batch_threads2_cpu_ms_per_case"] = wall, cpu
        wall, cpu = batch_timing(problem, motion, c, threads=1, distinct=True)
        others[f"{spec}_batch_distinct_records_ms_per_case"] = wall
    # studies' passive and no-damper cases, batched
    from studio.controllers.passive import Without

    for name, c in (("passive", ctrl), ("without", Without())):
        wall, cpu = batch_timing(problem, motion, c, threads=1)
        others[f"{name}_batch_ms_per_case"], others[f"{name}_batch_cpu_ms_per_case"] = wall, cpu
    # the kernel before issue 13, same run: the compiled call alone, 16 cases, medians of 3
    from studio import jit

    for name, c in (("lpv", resolve("lpv", problem)), ("passive", ctrl)):
        G, args = kernel_inputs(problem, motion, c)
        (_, old_run), new_run = baseline_kernel(G), jit.batch_rollout(G)
        if not np.array_equal(old_run(args), new_run(*args)[0], equal_nan=True):
            raise SystemExit(f"{name}: the batched kernel differs from the baseline kernel")
        t_old, t_new = [], []
        for _ in range(3):
            t0 = time.perf_counter()
            old_run(args)
            t_old.append((time.perf_counter() - t0) / 16)
            t0 = time.perf_counter()
            new_run(*args)
            t_new.append((time.perf_counter() - t0) / 16)
        others[f"{name}_batch_baseline_ms_per_case"] = round(1e3 * statistics.median(t_old), 2)
        others[f"{name}_batch_kernel_ms_per_case"] = round(1e3 * statistics.median(t_new), 2)
        others[f"{name}_batch_speedup_vs_baseline"] = round(statistics.median(t_old) / statistics.median(t_new), 2)
        if name == "lpv":
            fun = jit.shared_subexpressions(G)
            loads = sum(fun.instruction_id(k) == ca.OP_INPUT for k in range(fun.n_instructions()))
            others["lpv_sample_operations"] = fun.n_instructions() - loads
        G4, args4 = kernel_inputs(problem, motion, c, n=4, samples=5000)
        for tag, lib in (("", jit.batch_rollout(G4).library), ("_baseline", baseline_kernel(G4)[0])):
            count = instructions_per_sample(lib, G4, args4)
            if count is not None:
                others[f"{name}_kernel_instructions_per_sample{tag}"] = count
    others["batch_lanes"] = jit.LANES
    others["lane_cflags"] = " ".join(jit.LANE_CFLAGS)
    emit({**others, "seconds_per_run": round(med, 4), "min_seconds_per_run": round(min(times), 4),
          "first_run_seconds": round(first, 3), "numpy_loop_seconds": round(t_np, 3),
          "speedup_vs_numpy_loop": round(t_np / med, 1), "samples": int(motion.n), "substeps": 4,
          "max_rel_deviation_vs_numpy": dev, "record_seconds": round(motion.duration, 2)})


if __name__ == "__main__":
    main()
