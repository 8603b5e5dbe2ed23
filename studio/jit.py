"""Compile CasADi Functions to native code once, and cache them.

The closed-loop sample function (plant substeps, sensors, controller) is generated to C by
CasADi, together with a small driver that rolls it over a whole record, compiled with the
system C compiler into ``$STUDIO_CACHE`` (default ``~/.cache/studio``) and keyed by a hash of
the serialised Function, the emitted driver, the flags and the CasADi version. The driver is
called through ctypes, so one compiled library serves records of any length. Where no compiler
is found the roll-out runs in CasADi's virtual machine with ``mapaccum``, with a warning (same
numbers, about 10x slower).

Many cases per call (:func:`batch_rollout`): the sample function's SX operations are emitted
again as a *lane kernel* over :data:`LANES` cases side by side (vector types, SIMD over cases),
each lane the same operations in the same order as CasADi's C, so the same numbers bit for bit;
threads inside the call take the cases one at a time.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import re
import shutil
import subprocess
import tempfile
import warnings
from pathlib import Path
from typing import Callable

import casadi as ca
import numpy as np

CFLAGS = ("-O2", "-fPIC", "-shared")
#: flags of the roll-outs: -O3 lets gcc vectorise the statistics and schedule the long
#: straight-line sample function; -fno-semantic-interposition lets it inline the sample function
#: into the driver; -fno-math-errno only drops errno (sqrt inline), the same numbers; no
#: -march=native, so that a shared cache serves any x86-64, and no -ffast-math
BATCH_CFLAGS = ("-O3", "-fPIC", "-shared", "-fno-semantic-interposition", "-fno-math-errno", "-pthread")


def _cpu_flags() -> set[str]:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("flags"):
                    return set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return set()


#: the lane kernels' vector width: 256-bit AVX2 where this CPU has it (the flag is part of the
#: cache key, so a shared cache never serves it to a CPU without); never -mfma, so no fused
#: multiply-add: each lane's operations round as the scalar code's do
LANE_CFLAGS = BATCH_CFLAGS + ("-ffp-contract=off",) + (("-mavx2",) if "avx2" in _cpu_flags() else ())
_loaded: dict[str, object] = {}

#: part of every cache key: bump when the emitted C changes without the Function changing
KERNEL_VERSION = "3"

#: CasADi's scalar helpers as it emits them (global functions, ``fmin``/``fmax`` calls into libm)
_HELPER = re.compile(r"^(casadi_real|casadi_int|void) (casadi_\w+)\(", re.M)


def _inlined_helpers(src: str) -> str:
    """CasADi's C with its helpers ``static inline`` (a global function in a shared library is
    called through the PLT and never inlined) and ``fmin``/``fmax`` written out with the same
    result as glibc's (``minsd``/``maxsd``, the other argument where one is NaN): the same
    numbers, bit for bit, without a call per operation."""
    src = _HELPER.sub(r"static inline \1 \2(", src)
    return (src.replace("return fmin(x, y);", "return (x < y || y != y) ? x : y;")
            .replace("return fmax(x, y);", "return (x > y || y != y) ? x : y;"))


#: the work buffers of one FN evaluation (host-side drivers: allocated once per call)
_WORK_BUFFERS = r"""  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  FN_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  const casadi_real** arg = (const casadi_real**) malloc(sizeof(casadi_real*) * (sz_arg > 3 ? sz_arg : 3));
  casadi_real** res = (casadi_real**) malloc(sizeof(casadi_real*) * (sz_res > 2 ? sz_res : 2));
  casadi_int* iw = (casadi_int*) malloc(sizeof(casadi_int) * (sz_iw > 0 ? sz_iw : 1));
  casadi_real* w = (casadi_real*) malloc(sizeof(casadi_real) * (sz_w > 0 ? sz_w : 1));
"""

_DRIVER = r"""
#include <stdlib.h>
#include <string.h>
/* Roll the sample function FN over N samples: carry_{k+1}, out_k = FN(carry_k, u_k, p). */
int studio_rollout(const casadi_real* carry0, const casadi_real* U, const casadi_real* P, long long N,
                   casadi_real* carries, casadi_real* outs) {
""" + _WORK_BUFFERS + r"""  casadi_real* cur = (casadi_real*) malloc(sizeof(casadi_real) * NC);
  memcpy(cur, carry0, sizeof(casadi_real) * NC);
  int flag = 0;
  for (long long k = 0; k < N; ++k) {
    arg[0] = cur; arg[1] = U + k * NU; arg[2] = P;
    res[0] = carries + k * NC; res[1] = outs + k * NO;
    if (FN(arg, res, iw, w, 0)) { flag = 1; break; }
    memcpy(cur, carries + k * NC, sizeof(casadi_real) * NC);
  }
  free(arg); free(res); free(iw); free(w); free(cur);
  return flag;
}
"""


#: the batch drivers' shared job: the cases, where the next one starts, the failure flag
_JOB = r"""typedef struct {
  long long n_cases;
  const long long* offsets;
  const casadi_real *carry0, *const *U, *P;
  casadi_real *stats, *carry_end;
  long long next;
  int flag;
} studio_job;
"""


def _threads_driver(units: str) -> str:
    """C of ``studio_batch_threads`` and ``studio_batch`` for a driver whose ``studio_worker``
    takes ``units`` (a C expression of ``n_cases``) pieces of work from the shared job: at most
    one thread a piece; this thread works too, and a thread that could not start leaves its
    share to the others."""
    return r"""int studio_batch_threads(long long n_cases, const long long* offsets, const casadi_real* carry0,
                         const casadi_real* const* U, const casadi_real* P, casadi_real* stats, casadi_real* carry_end,
                         int n_threads) {
  studio_job job = {n_cases, offsets, carry0, U, P, stats, carry_end, 0, 0};
  pthread_t threads[STUDIO_MAX_THREADS];
  int started = 0;
  long long units = """ + units + r""";
  if (n_threads > units) n_threads = (int) (units > 0 ? units : 1);
  if (n_threads > STUDIO_MAX_THREADS) n_threads = STUDIO_MAX_THREADS;
  for (int t = 1; t < n_threads; ++t)
    if (pthread_create(&threads[started], 0, studio_worker, &job) == 0) ++started;
  studio_worker(&job);
  for (int t = 0; t < started; ++t) pthread_join(threads[t], 0);
  return job.flag;
}

int studio_batch(long long n_cases, const long long* offsets, const casadi_real* carry0, const casadi_real* const* U,
                 const casadi_real* P, casadi_real* stats, casadi_real* carry_end) {
  return studio_batch_threads(n_cases, offsets, carry0, U, P, stats, carry_end, 1);
}
"""


_BATCH_DRIVER = r"""
#include <math.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>
/* Roll FN over many cases in one call. Case c starts from carry0[c*NC], reads its
   offsets[c+1] - offsets[c] samples from U[c] (NU each, one row a sample) and its parameters P[c*NP]; per output channel j
   it keeps stats[c*3*NO + j] = max |out_j| (NaN once a NaN appears), [NO + j] = sum out_j,
   [2*NO + j] = sum out_j^2, and its final carry in carry_end[c*NC]. n_threads threads take the
   cases one at a time (each case is computed by one thread alone: the same numbers for any
   number of threads). */
""" + _JOB + r"""
static void* studio_worker(void* job_) {
  studio_job* job = (studio_job*) job_;
""" + _WORK_BUFFERS + r"""  casadi_real* a = (casadi_real*) malloc(sizeof(casadi_real) * (NC > 0 ? NC : 1));
  casadi_real* b = (casadi_real*) malloc(sizeof(casadi_real) * (NC > 0 ? NC : 1));
  casadi_real out[NO > 0 ? NO : 1];
  for (;;) {
    long long c = __atomic_fetch_add(&job->next, 1, __ATOMIC_RELAXED);
    if (c >= job->n_cases || __atomic_load_n(&job->flag, __ATOMIC_RELAXED)) break;
    casadi_real *cur = a, *nxt = b, *tmp;
    casadi_real *pk = job->stats + c * 3 * NO, *sm = pk + NO, *sq = sm + NO;
    int failed = 0;
    memcpy(cur, job->carry0 + c * NC, sizeof(casadi_real) * NC);
    for (int j = 0; j < NO; ++j) { pk[j] = 0; sm[j] = 0; sq[j] = 0; }
    for (long long k = job->offsets[c]; k < job->offsets[c + 1]; ++k) {
      arg[0] = cur; arg[1] = job->U[c] + (k - job->offsets[c]) * NU; arg[2] = job->P + c * NP;
      res[0] = nxt; res[1] = out;
      if (FN(arg, res, iw, w, 0)) { failed = 1; break; }
      for (int j = 0; j < NO; ++j) {
        casadi_real v = out[j], m = fabs(v), p = pk[j];
        pk[j] = (m > p || m != m) ? m : p;   /* branch-free: vectorises */
        sm[j] += v; sq[j] += v * v;
      }
      tmp = cur; cur = nxt; nxt = tmp;
    }
    if (failed) { __atomic_store_n(&job->flag, 1, __ATOMIC_RELAXED); break; }
    memcpy(job->carry_end + c * NC, cur, sizeof(casadi_real) * NC);
  }
  free(arg); free(res); free(iw); free(w); free(a); free(b);
  return 0;
}

""" + _threads_driver("n_cases")

#: the most threads one batched call starts
MAX_THREADS = 64


def cache_dir() -> Path:
    d = Path(os.environ.get("STUDIO_CACHE", Path.home() / ".cache" / "studio"))
    d.mkdir(parents=True, exist_ok=True)
    return d


def c_compiler() -> str | None:
    for cc in (os.environ.get("CC"), "gcc", "cc", "clang"):
        if cc and shutil.which(cc):
            return cc
    return None


def _build(fun: ca.Function, extra_c: str, tag: str, flags: tuple[str, ...] = CFLAGS, casadi_c: bool = True,
           inline_helpers: bool = True) -> Path | None:
    cc = c_compiler()
    if cc is None:
        return None
    key = hashlib.sha256((fun.serialize() + extra_c + " ".join(flags) + cc + ca.__version__ + KERNEL_VERSION
                          + ("" if inline_helpers else "as-emitted")).encode()).hexdigest()[:20]
    lib = cache_dir() / f"{fun.name()}_{tag}_{key}.so"
    if lib.exists():
        return lib
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / f"{fun.name()}.c"
        if casadi_c:
            gen = ca.CodeGenerator(src.name, {"with_header": False})
            gen.add(fun)
            gen.generate(tmp + os.sep)
            text = src.read_text()
            src.write_text((_inlined_helpers(text) if inline_helpers else text) + extra_c)
        else:
            src.write_text("#include <math.h>\n#define casadi_real double\n" + extra_c)
        tmp_lib = Path(tmp) / lib.name
        proc = subprocess.run([cc, *flags, str(src), "-o", str(tmp_lib), "-lm"], capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"compiling {fun.name()} failed:\n{proc.stderr[-2000:]}")
        shutil.move(str(tmp_lib), lib)  # atomic within one filesystem: safe for parallel workers
    return lib


def compiled(fun: ca.Function) -> ca.Function:
    """``fun`` compiled to native code (cached) and loaded with :func:`casadi.external`."""
    lib = _build(fun, "", "ext")
    if lib is None:
        warnings.warn("no C compiler found: running CasADi Functions in the virtual machine (slower)",
                      RuntimeWarning, stacklevel=2)
        return fun
    key = str(lib)
    if key not in _loaded:
        _loaded[key] = ca.external(fun.name(), key)
    return _loaded[key]


def shared_subexpressions(fun: ca.Function) -> ca.Function:
    """``fun`` with its common subexpressions computed once (:func:`casadi.cse`: structurally
    equal operations on equal operands merged, nothing reordered, so the same numbers bit for
    bit). The sample function builds some parts twice (the plant's outputs for the sensors and
    for the series, the first RK4 stage at the same state): about 15% fewer operations."""
    if not fun.is_a("SXFunction"):
        return fun
    ins = [ca.SX.sym(fun.name_in(i), fun.sparsity_in(i)) for i in range(fun.n_in())]
    outs = ca.cse(list(fun.call(ins)))
    return ca.Function(fun.name(), ins, outs, fun.name_in(), fun.name_out())


def _driver_library(lib: Path, entry: str, argtypes: list) -> ctypes.CDLL:
    """The compiled driver ``lib`` loaded once per process, its ``int entry(...)`` typed."""
    key = str(lib)
    if key not in _loaded:
        dll = ctypes.CDLL(key)
        getattr(dll, entry).restype = ctypes.c_int
        getattr(dll, entry).argtypes = argtypes
        _loaded[key] = dll
    return _loaded[key]


def rollout(fun: ca.Function) -> Callable[[np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """A fast ``(carry0, U[nu x N], p) -> (carries[nc x N], outs[no x N])`` for a sample function
    ``(carry, u, p) -> (carry_next, out)`` with ``p`` constant over the roll-out (the plant's
    parameters); compiled C driver, or ``mapaccum`` without a compiler."""
    fun = shared_subexpressions(fun)
    nc, nu, no = fun.size1_in(0), fun.size1_in(1), fun.size1_out(1)
    name = fun.name()
    driver = _DRIVER.replace("FN", name).replace("NC", str(nc)).replace("NU", str(nu)).replace("NO", str(no))
    lib = _build(fun, driver, "roll", BATCH_CFLAGS)
    if lib is None:
        warnings.warn("no C compiler found: the closed loop runs in CasADi's virtual machine (slower)",
                      RuntimeWarning, stacklevel=2)

        def vm(carry0, U, p):
            N = U.shape[1]
            carries, outs = fun.mapaccum("rollout", N)(carry0, U, np.repeat(np.reshape(p, (-1, 1)), N, axis=1))
            return np.asarray(carries), np.asarray(outs)

        return vm
    ptr = ctypes.POINTER(ctypes.c_double)
    dll = _driver_library(lib, "studio_rollout", [ptr, ptr, ptr, ctypes.c_longlong, ptr, ptr])

    def run(carry0, U, p):
        c0 = np.ascontiguousarray(carry0, dtype=float)
        pp = np.ascontiguousarray(p, dtype=float)
        if pp.size != fun.size1_in(2):
            raise ValueError(f"{name}: parameter vector has {pp.size} entries, expected {fun.size1_in(2)}")
        Ut = np.ascontiguousarray(np.asarray(U, dtype=float).T)
        N = Ut.shape[0]
        carries, outs = np.empty((N, nc)), np.empty((N, no))
        ptr_ = lambda a: a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))  # noqa: E731
        if dll.studio_rollout(ptr_(c0), ptr_(Ut), ptr_(pp), N, ptr_(carries), ptr_(outs)):
            raise RuntimeError(f"{name}: evaluation failed in the compiled roll-out")
        return carries.T, outs.T

    return run


def _case_inputs(name: str, offsets: np.ndarray, U, nu: int) -> list[np.ndarray]:
    """Each case's input rows as a C-contiguous float array: ``U`` is one array of all the
    cases' rows (``offsets`` cut it) or a list with one array per case (no copy then)."""
    n = offsets.size - 1
    if isinstance(U, (list, tuple)):
        if len(U) != n:
            raise ValueError(f"{name}: {len(U)} input arrays for {n} cases")
        parts = [np.ascontiguousarray(u, dtype=float) for u in U]
    else:
        Uc = np.ascontiguousarray(U, dtype=float)
        if Uc.shape != (int(offsets[-1]), nu):
            raise ValueError(f"{name}: U is {Uc.shape}, expected ({int(offsets[-1])}, {nu})")
        parts = [Uc[offsets[c]:offsets[c + 1]] for c in range(n)]
    for c, u in enumerate(parts):
        if u.shape != (int(offsets[c + 1] - offsets[c]), nu):
            raise ValueError(f"{name}: case {c} has inputs {u.shape}, expected ({int(offsets[c + 1] - offsets[c])}, {nu})")
    return parts


def batch_rollout(fun: ca.Function, lanes: bool = True) -> Callable:
    """A fast roll-out of a sample function ``(carry, u, p) -> (carry_next, out)`` over many cases
    in one call: ``run(offsets, carry0[n x nc], U[N_total x nu] (or a list of the cases' U), P[n x np])
    -> (stats[n x 3 x no],
    carry_end[n x nc])`` with, per case and output channel, ``max |out|``, ``sum out`` and
    ``sum out^2`` over the case's samples ``offsets[c]:offsets[c+1]`` (no time histories are
    kept). Compiled C driver, ``run(..., threads=n)`` with ``n`` threads inside the call taking
    the cases one at a time (the same numbers for any ``n``); ``mapaccum`` per case without a
    compiler.

    ``lanes``: the lane kernel (:data:`LANES` cases in lock-step, see :func:`_lane_kernel`) where
    the function allows it, else (or with ``lanes=False``) one case at a time through CasADi's own
    C; the same numbers bit for bit either way."""
    fun = shared_subexpressions(fun)
    nc, nu, npar, no = fun.size1_in(0), fun.size1_in(1), fun.size1_in(2), fun.size1_out(1)
    name = fun.name()
    lanes = _lane_kernel(fun) if lanes and LANES > 1 else None
    if lanes is not None:
        sizes = {"NC": nc, "NU": nu, "NO": no, "NP": npar, "NC1": max(nc, 1), "NU1": max(nu, 1), "NO1": max(no, 1),
                 "STUDIO_MAX_THREADS": MAX_THREADS}
        driver = re.sub(r"\b(" + "|".join(sizes) + r")\b", lambda mt: str(sizes[mt.group(1)]), _LANE_DRIVER)
        lib = _build(fun, lanes + driver, "lanes", LANE_CFLAGS, casadi_c=False)
    else:
        driver = (_BATCH_DRIVER.replace("FN", name).replace("NC", str(nc)).replace("NU", str(nu))
                  .replace("NO", str(no)).replace("NP", str(npar)).replace("STUDIO_MAX_THREADS", str(MAX_THREADS)))
        lib = _build(fun, driver, "batch", BATCH_CFLAGS)

    if lib is None:
        warnings.warn("no C compiler found: the closed loop runs in CasADi's virtual machine (slower)",
                      RuntimeWarning, stacklevel=2)

        def vm(offsets, carry0, U, P, threads: int = 1):
            off = np.asarray(offsets, dtype=np.int64)
            n = off.size - 1
            parts = _case_inputs(name, off, U, nu)
            stats, ends = np.empty((n, 3, no)), np.empty((n, nc))
            for c in range(n):
                k0, k1 = int(off[c]), int(off[c + 1])
                carries, outs = fun.mapaccum("rollout", k1 - k0)(carry0[c], parts[c].T,
                                                                 np.repeat(np.reshape(P[c], (-1, 1)), k1 - k0, axis=1))
                outs = np.asarray(outs)
                stats[c] = [np.max(np.abs(outs), axis=1), outs.sum(axis=1), np.square(outs).sum(axis=1)]
                ends[c] = np.asarray(carries)[:, -1]
            return stats, ends

        return vm
    ptr = ctypes.POINTER(ctypes.c_double)
    dll = _driver_library(lib, "studio_batch_threads", [ctypes.c_longlong, ctypes.POINTER(ctypes.c_longlong), ptr,
                                                        ctypes.POINTER(ctypes.c_void_p), ptr, ptr, ptr, ctypes.c_int])

    def run(offsets, carry0, U, P, threads: int = 1):
        off = np.ascontiguousarray(offsets, dtype=np.int64)
        n = off.size - 1
        c0 = np.ascontiguousarray(np.reshape(carry0, (n, nc)), dtype=float)
        Pc = np.ascontiguousarray(np.reshape(P, (n, npar)), dtype=float)
        parts = _case_inputs(name, off, U, nu)
        rows = (ctypes.c_void_p * max(n, 1))(*[a.ctypes.data for a in parts])
        stats, ends = np.empty((n, 3, no)), np.empty((n, nc))
        ptr_ = lambda a: a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))  # noqa: E731
        if dll.studio_batch_threads(n, off.ctypes.data_as(ctypes.POINTER(ctypes.c_longlong)), ptr_(c0), rows,
                                    ptr_(Pc), ptr_(stats), ptr_(ends), int(max(1, min(threads, MAX_THREADS)))):
            raise RuntimeError(f"{name}: evaluation failed in the compiled batch roll-out")
        return stats, ends

    run.library = str(lib)  # the shared library (for benchmarks that count its instructions)
    return run


# -- many cases in lock-step: the sample function over "lanes" --------------------------------
#
# The batched roll-out above evaluates the sample function one case at a time: straight-line
# scalar code, one double per operation. Below, the same operations are emitted once per lane
# over LANES cases side by side (``w[l] = a[l] * b[l]`` for l < LANES, every operand a small
# array), which the compiler turns into SIMD instructions and independent chains: the
# arithmetic of several cases for the price of one. Each lane performs exactly the operations of
# CasADi's own C for its case, in the same order (no reassociation, no FMA: the flags have no
# -march and no -ffast-math), so the numbers are the same bit for bit; a lane whose case ends
# takes the next case at once. Functions with an operation this emitter does not know fall back
# to the one-case-at-a-time driver.

#: cases side by side in one lane kernel (two SSE2 vectors of doubles per operation)
LANES = 4

#: each operation on whole vectors of LANES doubles (GCC/clang vector extensions): comparisons
#: give all-ones masks, turned into CasADi's 1.0/0.0 or used to select bit for bit
_BINARY = {ca.OP_ADD: "{0} + {1}", ca.OP_SUB: "{0} - {1}", ca.OP_MUL: "{0} * {1}", ca.OP_DIV: "{0} / {1}",
           ca.OP_LT: "SV_BOOL({0} < {1})", ca.OP_LE: "SV_BOOL({0} <= {1})", ca.OP_EQ: "SV_BOOL({0} == {1})",
           ca.OP_NE: "SV_BOOL({0} != {1})", ca.OP_AND: "SV_BOOL(({0} != SV_ZERO) & ({1} != SV_ZERO))",
           ca.OP_OR: "SV_BOOL(({0} != SV_ZERO) | ({1} != SV_ZERO))",
           ca.OP_IF_ELSE_ZERO: "SV_AND({0} != SV_ZERO, {1})",  # a ? b : 0 (NaN is true, as in C)
           ca.OP_FMIN: "SV_SEL(({0} < {1}) | ({1} != {1}), {0}, {1})",  # glibc's fmin: minsd, NaN-aware
           ca.OP_FMAX: "SV_SEL(({0} > {1}) | ({1} != {1}), {0}, {1})",
           ca.OP_POW: "sv2_pow({0}, {1})", ca.OP_CONSTPOW: "sv2_pow({0}, {1})", ca.OP_ATAN2: "sv2_atan2({0}, {1})",
           ca.OP_COPYSIGN: "sv2_copysign({0}, {1})", ca.OP_FMOD: "sv2_fmod({0}, {1})",
           ca.OP_HYPOT: "sv2_hypot({0}, {1})"}
_UNARY = {ca.OP_ASSIGN: "{0}", ca.OP_NEG: "-{0}", ca.OP_TWICE: "SV_TWO * {0}", ca.OP_SQ: "{0} * {0}",
          ca.OP_INV: "SV_ONE / {0}", ca.OP_NOT: "SV_BOOL({0} == SV_ZERO)",
          ca.OP_FABS: "((studio_v) ((studio_m) {0} & SV_ABSMASK))",
          ca.OP_SIGN: "SV_SEL({0} < SV_ZERO, -SV_ONE, SV_SEL({0} > SV_ZERO, SV_ONE, {0}))",
          **{op: f"sv1_{fn}({{0}})" for op, fn in (
              (ca.OP_SQRT, "sqrt"), (ca.OP_EXP, "exp"), (ca.OP_LOG, "log"), (ca.OP_SIN, "sin"), (ca.OP_COS, "cos"),
              (ca.OP_TAN, "tan"), (ca.OP_TANH, "tanh"), (ca.OP_SINH, "sinh"), (ca.OP_COSH, "cosh"),
              (ca.OP_ATAN, "atan"), (ca.OP_ASIN, "asin"), (ca.OP_ACOS, "acos"), (ca.OP_FLOOR, "floor"),
              (ca.OP_CEIL, "ceil"), (ca.OP_ERF, "erf"), (ca.OP_EXPM1, "expm1"), (ca.OP_LOG1P, "log1p"))}}

_VECTOR_PRELUDE = r"""
#include <math.h>
#include <string.h>
#define LANES @LANES@
typedef casadi_real studio_v __attribute__((vector_size(LANES * sizeof(casadi_real))));
typedef long long studio_m __attribute__((vector_size(LANES * sizeof(casadi_real))));
static inline studio_v sv_c(casadi_real c) { studio_v r; int l; for (l = 0; l < LANES; ++l) r[l] = c; return r; }
static inline studio_v sv_load(const casadi_real* p) { studio_v v; memcpy(&v, p, sizeof v); return v; }
static inline void sv_store(casadi_real* p, studio_v v) { memcpy(p, &v, sizeof v); }
#define SV_ZERO sv_c(0.)
#define SV_ONE sv_c(1.)
#define SV_TWO sv_c(2.)
#define SV_ABSMASK ((studio_m) sv_c(0.) | 0x7fffffffffffffffLL)
#define SV_BOOL(m) ((studio_v) ((m) & (studio_m) SV_ONE))
#define SV_AND(m, a) ((studio_v) ((m) & (studio_m) (a)))
#define SV_SEL(m, a, b) ((studio_v) (((m) & (studio_m) (a)) | (~(m) & (studio_m) (b))))
#if defined(__clang__)
#define SV_SHUF(a, b, i, j, k, l) __builtin_shufflevector(a, b, i, j, k, l)
#else
#define SV_SHUF(a, b, i, j, k, l) __builtin_shuffle(a, b, (studio_m) {i, j, k, l})
#endif
#define SV1(f) static inline studio_v sv1_##f(studio_v a) { \
    studio_v r; int l; for (l = 0; l < LANES; ++l) r[l] = f(a[l]); return r; }
#define SV2(f) static inline studio_v sv2_##f(studio_v a, studio_v b) { \
    studio_v r; int l; for (l = 0; l < LANES; ++l) r[l] = f(a[l], b[l]); return r; }
"""


def _literal(v: float) -> str:
    if np.isnan(v):
        return "NAN"
    if np.isinf(v):
        return "INFINITY" if v > 0 else "-INFINITY"
    return float(v).hex()  # exact


def _interpolant_m(fun: ca.Function, call: ca.Function) -> int | None:
    """The number of values of a 1-D linear interpolant with the grid and the values as inputs
    whose look-up finds the same interval as the lane kernel's (``binary`` or ``linear``);
    ``None`` for any other called function."""
    if call.class_name() != "LinearInterpolant" or call.n_in() != 3 or call.size1_in(0) != 1 or call.n_out() != 1:
        return None
    g, m = call.size1_in(1), call.size1_out(0)
    if g < 2 or call.size1_in(2) != g * m:
        return None
    for mode in ("binary", "linear"):
        if ca.interpolant(call.name(), "linear", [g], m, {"lookup_mode": [mode]}).serialize() == call.serialize():
            return m
    return None


def _lane_kernel(fun: ca.Function) -> str | None:
    """C of ``studio_lanes(x[nc][LANES], u[nu][LANES], PT[np][LANES], par[LANES], xn, y)``: the
    SX Function ``fun(carry, u, theta) -> (carry_next, out)`` over LANES cases (``PT`` the
    parameters lane by lane, ``par`` each lane's own parameter vector for the tables a call
    reads), or ``None`` if ``fun`` has an operation it cannot emit."""
    if not fun.is_a("SXFunction") or fun.n_in() != 3 or fun.n_out() != 2:
        return None
    if any(not fun.sparsity_in(i).is_dense() or fun.size2_in(i) != 1 for i in range(3)) or \
            any(not fun.sparsity_out(i).is_dense() or fun.size2_out(i) != 1 for i in range(2)):
        return None
    calls = fun.find_functions()
    n = fun.n_instructions()
    ops = [fun.instruction_id(k) for k in range(n)]
    ins = [fun.instruction_input(k) for k in range(n)]
    outs = [fun.instruction_output(k) for k in range(n)]
    if ops.count(ca.OP_CALL) > 0 and (len(calls) != 1 or _interpolant_m(fun, calls[0]) is None):
        return None
    # an input element whose slot only a call reads is not loaded: the call reads the table in
    # place (backwards liveness: is the value read by anything else before its slot is rewritten?)
    needed = [True] * n
    pending: dict[int, bool] = {}
    for k in range(n - 1, -1, -1):
        op = ops[k]
        if op == ca.OP_INPUT:
            needed[k] = pending.get(outs[k][0], False)
        if op not in (ca.OP_OUTPUT,):
            for slot in outs[k]:
                pending[slot] = False
        reads = [] if op in (ca.OP_INPUT, ca.OP_CONST) else ins[k][:1] if op == ca.OP_CALL else ins[k]
        for slot in reads:
            pending[slot] = True
    origin: dict[int, tuple[int, int]] = {}
    lines, slots = [], set()
    for k in range(n):
        op, i, o = ops[k], ins[k], outs[k]
        if op == ca.OP_INPUT:
            origin[o[0]] = (i[0], i[1])
            if not needed[k]:
                continue
            slots.add(o[0])
            lines.append(f"w{o[0]} = sv_load({('x', 'u', 'PT')[i[0]]}[{i[1]}]);")
            continue
        if op == ca.OP_OUTPUT:
            lines.append(f"sv_store({('xn', 'y')[o[0]]}[{o[1]}], w{i[0]});")
        elif op == ca.OP_CONST:
            slots.add(o[0])
            lines.append(f"w{o[0]} = sv_c({_literal(fun.instruction_constant(k))});")
        elif op in _BINARY:
            slots.add(o[0])
            lines.append(f"w{o[0]} = " + _BINARY[op].format(f"w{i[0]}", f"w{i[1]}") + ";")
        elif op in _UNARY:
            slots.add(o[0])
            lines.append(f"w{o[0]} = " + _UNARY[op].format(f"w{i[0]}") + ";")
        elif op == ca.OP_CALL:
            call = calls[0]
            g, m = call.size1_in(1), call.size1_out(0)
            src = [None] * (g + g * m)
            # the grid and the values must be contiguous elements of the parameter input
            for e, s in enumerate(i[1:]):
                src[e] = origin.get(s)
            if any(s is None or s[0] != 2 for s in src) or any(src[e][1] != src[0][1] + e for e in range(len(src))):
                return None
            slots.update(o)
            first = src[0][1]
            # CasADi's look-up, the interval: the last grid point <= x, at most the last but one,
            # else the first (found here by counting the interior grid points <= x, all lanes at
            # once from the lane-by-lane parameters), then its weights and sums in its order
            lines.append(f"jm = zm;\n"
                         f"  for (q = 1; q < {g - 1}; ++q) jm -= sv_load(PT[{first} + q]) <= w{i[0]};\n"
                         f"  for (l = 0; l < LANES; ++l) {{\n"
                         f"    const casadi_real* grid = par[l] + {first};\n"
                         f"    casadi_real xq = w{i[0]}[l], alpha;\n"
                         f"    int j = (int) jm[l];\n"
                         f"    alpha = (xq - grid[j]) / (grid[j + 1] - grid[j]);\n"
                         f"    ta[l] = 1 - alpha;\n"
                         f"    tb[l] = alpha;\n"
                         f"    t0[l] = grid + {g} + j * {m};\n"
                         f"    t1[l] = t0[l] + {m};\n"
                         f"  }}")
            # the sums (0 + (1 - alpha) v0) + alpha v1, each lane its own rows: blocks of 4 entries
            # of 4 lanes, vectors along the rows, transposed into the entries' vectors (LANES 4)
            done = 0
            if LANES == 4:
                lines.append("for (l = 0; l < LANES; ++l) { ca_[l] = sv_c(ta[l]); cb_[l] = sv_c(tb[l]); }")
                for e in range(0, m - 3, 4):
                    rows = [f"r{q}" for q in range(4)]
                    for q in range(4):
                        lines.append(f"{rows[q]} = (SV_ZERO + ca_[{q}] * sv_load(t0[{q}] + {e})) + cb_[{q}] * sv_load(t1[{q}] + {e});")
                    lines.append("p0 = SV_SHUF(r0, r1, 0, 4, 2, 6); p1 = SV_SHUF(r0, r1, 1, 5, 3, 7);")
                    lines.append("p2 = SV_SHUF(r2, r3, 0, 4, 2, 6); p3 = SV_SHUF(r2, r3, 1, 5, 3, 7);")
                    lines.append(f"w{o[e]} = SV_SHUF(p0, p2, 0, 1, 4, 5); w{o[e + 1]} = SV_SHUF(p1, p3, 0, 1, 4, 5);")
                    lines.append(f"w{o[e + 2]} = SV_SHUF(p0, p2, 2, 3, 6, 7); w{o[e + 3]} = SV_SHUF(p1, p3, 2, 3, 6, 7);")
                    done = e + 4
            for e in range(done, m):
                lines.append(f"for (l = 0; l < LANES; ++l) w{o[e]}[l] = (0. + ta[l] * t0[l][{e}]) + tb[l] * t1[l][{e}];")
        else:
            return None
        for s in o if op != ca.OP_OUTPUT else []:  # written: no longer an input element
            origin.pop(s, None)
    body = "\n".join("  " + ln for ln in lines)
    maps = "".join(f"SV1({fn})\n" for fn in sorted(set(re.findall(r"sv1_(\w+)\(", body))))
    maps += "".join(f"SV2({fn})\n" for fn in sorted(set(re.findall(r"sv2_(\w+)\(", body))))
    decl = "".join(f"  studio_v w{s};\n" for s in sorted(slots))
    return (_VECTOR_PRELUDE.replace("@LANES@", str(LANES)) + maps +
            "static void studio_lanes(const casadi_real (*x)[LANES], const casadi_real (*u)[LANES],\n"
            "                         const casadi_real (*PT)[LANES], const casadi_real* const* par,\n"
            "                         casadi_real (*xn)[LANES], casadi_real (*y)[LANES]) {\n"
            "  int l, q;\n  studio_m jm, zm = {0};\n  casadi_real ta[LANES], tb[LANES];\n"
            "  const casadi_real *t0[LANES], *t1[LANES];\n  studio_v ca_[LANES], cb_[LANES], r0, r1, r2, r3, p0, p1, p2, p3;\n"
            "  (void) par; (void) l; (void) q; (void) jm; (void) zm; (void) ta; (void) tb; (void) t0; (void) t1;\n"
            "  (void) ca_; (void) cb_; (void) r0; (void) r1; (void) r2; (void) r3; (void) p0; (void) p1; (void) p2;\n"
            "  (void) p3;\n"
            f"{decl}{body}\n}}\n")


_LANE_DRIVER = r"""
#include <math.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>
/* The batched roll-out (the same contract as the one-case-at-a-time driver) with LANES cases in
   lock-step through studio_lanes: a lane whose case ends writes its statistics and final carry
   and takes the next case; a lane without a case left computes a copy of a working lane. */
""" + _JOB + r"""
typedef struct {
  casadi_real x[NC1][LANES], xn[NC1][LANES], u[NU1][LANES], y[NO1][LANES];
  casadi_real pk[NO1][LANES], sm[NO1][LANES], sq[NO1][LANES];
  casadi_real (*pt)[LANES];
  const casadi_real* par[LANES];
  long long c[LANES], k[LANES], end[LANES];
  int live[LANES], copy_of[LANES];
} studio_lanes_state;

static void studio_finish(studio_job* job, studio_lanes_state* s, int l) {
  casadi_real *pk = job->stats + s->c[l] * 3 * NO, *sm = pk + NO, *sq = sm + NO;
  for (int j = 0; j < NO; ++j) { pk[j] = s->pk[j][l]; sm[j] = s->sm[j][l]; sq[j] = s->sq[j][l]; }
  for (int j = 0; j < NC; ++j) job->carry_end[s->c[l] * NC + j] = s->x[j][l];
}

/* lane l takes the next case (finishing at once the cases without samples); 0: none left */
static int studio_take(studio_job* job, studio_lanes_state* s, int l) {
  for (;;) {
    long long c = __atomic_fetch_add(&job->next, 1, __ATOMIC_RELAXED);
    if (c >= job->n_cases) { s->live[l] = 0; s->copy_of[l] = -1; return 0; }
    s->c[l] = c; s->k[l] = job->offsets[c]; s->end[l] = job->offsets[c + 1];
    for (int j = 0; j < NC; ++j) s->x[j][l] = job->carry0[c * NC + j];
    for (int j = 0; j < NP; ++j) s->pt[j][l] = job->P[c * NP + j];
    s->par[l] = job->P + c * NP;
    for (int j = 0; j < NO; ++j) { s->pk[j][l] = 0; s->sm[j][l] = 0; s->sq[j][l] = 0; }
    s->live[l] = 1;
    if (s->k[l] < s->end[l]) return 1;
    studio_finish(job, s, l);
  }
}

static void* studio_worker(void* job_) {
  studio_job* job = (studio_job*) job_;
  studio_lanes_state* s = (studio_lanes_state*) calloc(1, sizeof(studio_lanes_state));
  if (!s) { __atomic_store_n(&job->flag, 1, __ATOMIC_RELAXED); return 0; }
  s->pt = (casadi_real (*)[LANES]) calloc((NP > 0 ? NP : 1), sizeof(casadi_real) * LANES);
  if (!s->pt) { free(s); __atomic_store_n(&job->flag, 1, __ATOMIC_RELAXED); return 0; }
  int n_live = 0;
  for (int l = 0; l < LANES; ++l) n_live += studio_take(job, s, l);
  while (n_live > 0) {
    int donor = 0;
    while (!s->live[donor]) ++donor;
    for (int l = 0; l < LANES; ++l) {
      if (!s->live[l]) {  /* a copy of the donor: finite numbers, never read */
        for (int j = 0; j < NC; ++j) s->x[j][l] = s->x[j][donor];
        if (s->copy_of[l] != donor) {
          for (int j = 0; j < NP; ++j) s->pt[j][l] = s->pt[j][donor];
          s->par[l] = s->par[donor];
          s->copy_of[l] = donor;
        }
      }
      int from = s->live[l] ? l : donor;
      const casadi_real* row = job->U[s->c[from]] + (s->k[from] - job->offsets[s->c[from]]) * NU;
      for (int j = 0; j < NU; ++j) s->u[j][l] = row[j];
    }
    studio_lanes((const casadi_real (*)[LANES]) s->x, (const casadi_real (*)[LANES]) s->u,
                 (const casadi_real (*)[LANES]) s->pt, s->par, s->xn, s->y);
    for (int j = 0; j < NO; ++j)
      for (int l = 0; l < LANES; ++l) {
        casadi_real v = s->y[j][l], m = fabs(v), p = s->pk[j][l];
        s->pk[j][l] = (m > p || m != m) ? m : p;
        s->sm[j][l] += v; s->sq[j][l] += v * v;
      }
    memcpy(s->x, s->xn, sizeof(s->x));
    for (int l = 0; l < LANES; ++l) {
      if (s->live[l] && ++s->k[l] == s->end[l]) {
        studio_finish(job, s, l);
        n_live -= 1 - studio_take(job, s, l);
      }
    }
  }
  free(s->pt); free(s);
  return 0;
}

""" + _threads_driver("(n_cases + LANES - 1) / LANES")
