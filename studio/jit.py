"""Compile CasADi Functions to native code once, and cache them.

The closed-loop sample function (plant substeps, sensors, controller) is generated to C by
CasADi, together with a small driver that rolls it over a whole record, compiled with the
system C compiler (``-O2``) into ``$STUDIO_CACHE`` (default ``~/.cache/studio``) and keyed by a
hash of the serialised Function, the flags and the CasADi version. The driver is called through
ctypes, so one compiled library serves records of any length. Where no compiler is found the
roll-out runs in CasADi's virtual machine with ``mapaccum``, with a warning (same numbers,
about 10x slower).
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
_loaded: dict[str, object] = {}

#: part of every cache key: bump when the emitted C changes without the Function changing
KERNEL_VERSION = "2"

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


_BATCH_DRIVER = r"""
#include <math.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>
/* Roll FN over many cases in one call. Case c starts from carry0[c*NC], reads the samples
   offsets[c] .. offsets[c+1]-1 of U (NU each) and its parameters P[c*NP]; per output channel j
   it keeps stats[c*3*NO + j] = max |out_j| (NaN once a NaN appears), [NO + j] = sum out_j,
   [2*NO + j] = sum out_j^2, and its final carry in carry_end[c*NC]. n_threads threads take the
   cases one at a time (each case is computed by one thread alone: the same numbers for any
   number of threads). */
typedef struct {
  long long n_cases;
  const long long* offsets;
  const casadi_real *carry0, *U, *P;
  casadi_real *stats, *carry_end;
  long long next;
  int flag;
} studio_job;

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
      arg[0] = cur; arg[1] = job->U + k * NU; arg[2] = job->P + c * NP;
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

int studio_batch_threads(long long n_cases, const long long* offsets, const casadi_real* carry0, const casadi_real* U,
                         const casadi_real* P, casadi_real* stats, casadi_real* carry_end, int n_threads) {
  studio_job job = {n_cases, offsets, carry0, U, P, stats, carry_end, 0, 0};
  pthread_t threads[STUDIO_MAX_THREADS];
  int started = 0;
  if (n_threads > n_cases) n_threads = (int) n_cases;
  if (n_threads > STUDIO_MAX_THREADS) n_threads = STUDIO_MAX_THREADS;
  for (int t = 1; t < n_threads; ++t)
    if (pthread_create(&threads[started], 0, studio_worker, &job) == 0) ++started;
  studio_worker(&job);  /* this thread works too; a thread that could not start leaves its share to the others */
  for (int t = 0; t < started; ++t) pthread_join(threads[t], 0);
  return job.flag;
}

int studio_batch(long long n_cases, const long long* offsets, const casadi_real* carry0, const casadi_real* U,
                 const casadi_real* P, casadi_real* stats, casadi_real* carry_end) {
  return studio_batch_threads(n_cases, offsets, carry0, U, P, stats, carry_end, 1);
}
"""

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


def _build(fun: ca.Function, extra_c: str, tag: str, flags: tuple[str, ...] = CFLAGS) -> Path | None:
    cc = c_compiler()
    if cc is None:
        return None
    key = hashlib.sha256((fun.serialize() + extra_c + " ".join(flags) + cc + ca.__version__
                          + KERNEL_VERSION).encode()).hexdigest()[:20]
    lib = cache_dir() / f"{fun.name()}_{tag}_{key}.so"
    if lib.exists():
        return lib
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / f"{fun.name()}.c"
        gen = ca.CodeGenerator(src.name, {"with_header": False})
        gen.add(fun)
        gen.generate(tmp + os.sep)
        src.write_text(_inlined_helpers(src.read_text()) + extra_c)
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


def rollout(fun: ca.Function) -> Callable[[np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """A fast ``(carry0, U[nu x N], p) -> (carries[nc x N], outs[no x N])`` for a sample function
    ``(carry, u, p) -> (carry_next, out)`` with ``p`` constant over the roll-out (the plant's
    parameters); compiled C driver, or ``mapaccum`` without a compiler."""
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
    key = str(lib)
    if key not in _loaded:
        dll = ctypes.CDLL(key)
        dll.studio_rollout.restype = ctypes.c_int
        ptr = ctypes.POINTER(ctypes.c_double)
        dll.studio_rollout.argtypes = [ptr, ptr, ptr, ctypes.c_longlong, ptr, ptr]
        _loaded[key] = dll
    dll = _loaded[key]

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


def batch_rollout(fun: ca.Function) -> Callable:
    """A fast roll-out of a sample function ``(carry, u, p) -> (carry_next, out)`` over many cases
    in one call: ``run(offsets, carry0[n x nc], U[N_total x nu], P[n x np]) -> (stats[n x 3 x no],
    carry_end[n x nc])`` with, per case and output channel, ``max |out|``, ``sum out`` and
    ``sum out^2`` over the case's samples ``offsets[c]:offsets[c+1]`` (no time histories are
    kept). Compiled C driver, ``run(..., threads=n)`` with ``n`` threads inside the call taking
    the cases one at a time (the same numbers for any ``n``); ``mapaccum`` per case without a
    compiler."""
    nc, nu, npar, no = fun.size1_in(0), fun.size1_in(1), fun.size1_in(2), fun.size1_out(1)
    name = fun.name()
    driver = (_BATCH_DRIVER.replace("FN", name).replace("NC", str(nc)).replace("NU", str(nu))
              .replace("NO", str(no)).replace("NP", str(npar)).replace("STUDIO_MAX_THREADS", str(MAX_THREADS)))
    lib = _build(fun, driver, "batch", BATCH_CFLAGS)

    if lib is None:
        warnings.warn("no C compiler found: the closed loop runs in CasADi's virtual machine (slower)",
                      RuntimeWarning, stacklevel=2)

        def vm(offsets, carry0, U, P, threads: int = 1):
            n = len(offsets) - 1
            stats, ends = np.empty((n, 3, no)), np.empty((n, nc))
            for c in range(n):
                k0, k1 = int(offsets[c]), int(offsets[c + 1])
                carries, outs = fun.mapaccum("rollout", k1 - k0)(carry0[c], U[k0:k1].T,
                                                                 np.repeat(np.reshape(P[c], (-1, 1)), k1 - k0, axis=1))
                outs = np.asarray(outs)
                stats[c] = [np.max(np.abs(outs), axis=1), outs.sum(axis=1), np.square(outs).sum(axis=1)]
                ends[c] = np.asarray(carries)[:, -1]
            return stats, ends

        return vm
    key = str(lib)
    if key not in _loaded:
        dll = ctypes.CDLL(key)
        dll.studio_batch_threads.restype = ctypes.c_int
        ptr = ctypes.POINTER(ctypes.c_double)
        dll.studio_batch_threads.argtypes = [ctypes.c_longlong, ctypes.POINTER(ctypes.c_longlong), ptr, ptr, ptr, ptr,
                                             ptr, ctypes.c_int]
        _loaded[key] = dll
    dll = _loaded[key]

    def run(offsets, carry0, U, P, threads: int = 1):
        off = np.ascontiguousarray(offsets, dtype=np.int64)
        n = off.size - 1
        c0 = np.ascontiguousarray(np.reshape(carry0, (n, nc)), dtype=float)
        Uc = np.ascontiguousarray(U, dtype=float)
        Pc = np.ascontiguousarray(np.reshape(P, (n, npar)), dtype=float)
        if Uc.shape != (int(off[-1]), nu):
            raise ValueError(f"{name}: U is {Uc.shape}, expected ({int(off[-1])}, {nu})")
        stats, ends = np.empty((n, 3, no)), np.empty((n, nc))
        ptr_ = lambda a: a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))  # noqa: E731
        if dll.studio_batch_threads(n, off.ctypes.data_as(ctypes.POINTER(ctypes.c_longlong)), ptr_(c0), ptr_(Uc),
                                    ptr_(Pc), ptr_(stats), ptr_(ends), int(max(1, min(threads, MAX_THREADS)))):
            raise RuntimeError(f"{name}: evaluation failed in the compiled batch roll-out")
        return stats, ends

    return run
