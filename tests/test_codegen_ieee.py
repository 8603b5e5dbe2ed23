"""Generated C and IEEE floating point: the options that would remove the fault logic's NaN
checks are refused, each precision builds into its own folder, a program refuses a library of
the other precision, and no generated step divides by zero (checked with FP traps enabled)."""

import ctypes
import shutil
import subprocess

import numpy as np
import pytest

from studio.codegen import STRICT_CFLAGS, BuildError, GeneratedController, generate
from studio.controllers.base import RAW, PythonController
from studio.controllers.registry import resolve
from studio.simulation import run_case

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None or shutil.which("make") is None, reason="needs gcc, make")

#: a constructor that turns division by zero, invalid operations and overflow into SIGFPE
TRAP_C = """#define _GNU_SOURCE
#include <fenv.h>
__attribute__((constructor)) static void studio_trap_fp(void) { feenableexcept(FE_DIVBYZERO | FE_INVALID | FE_OVERFLOW); }
"""


@pytest.fixture(scope="module")
def generated(problem, tmp_path_factory):
    root = tmp_path_factory.mktemp("ieee")
    out = {}
    for spec in ("clipped_optimal", "lpv", "nmpc_rti"):
        code = generate(resolve(spec, problem), problem, root / spec)
        out[spec] = (code.directory, code.name)
    return out


class RawRecorder(PythonController):
    """Passive 4 V, keeping the raw channels the loop hands it (what generated C would read)."""

    name = "raw_recorder"
    reads = RAW

    def reset(self):
        self.rows = []

    def step(self, raw):
        self.rows.append(np.array(raw, dtype=float))
        return 4.0


@pytest.fixture(scope="module")
def raw_csv(problem):
    rec = RawRecorder()
    run_case(problem, "el-centro", 0.6, rec, noise_seed=3)
    raw = np.vstack([np.zeros((200, 4)), np.array(rec.rows)])  # a still start: QP steps of zero
    raw[700] = [np.nan, 0.0, 0.0, 0.0]  # and a faulty sample, through the fault path
    raw[701] = [0.0, 0.0, np.inf, 0.0]
    lines = ["base_disp_m,floor1_disp_m,base_acc_m_s2,floor2_acc_m_s2"]
    lines += [",".join(repr(float(x)) for x in row) for row in raw]
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("flag, message", [("-ffast-math", "-ffast-math"), ("-ffinite-math-only", "-ffinite-math-only"),
                                           ("-Ofast", "-ffast-math")])
def test_options_that_drop_nan_checks_are_refused(generated, flag, message, tmp_path):
    d, name = generated["clipped_optimal"]
    for cc in [c for c in ("gcc", "clang") if shutil.which(c)]:
        for src in (f"{name}.c", f"{name}_casadi.c", f"{name}_main.c"):
            proc = subprocess.run([cc, "-std=c99", flag, "-c", str(d / src), "-o", str(tmp_path / "x.o")],
                                  capture_output=True, text=True)
            assert proc.returncode != 0 and f"do not compile it with {message}" in proc.stderr, (cc, src, proc.stderr)
    # the strict flags alone compile
    subprocess.run(["gcc", *STRICT_CFLAGS, "-c", str(d / f"{name}.c"), "-o", str(tmp_path / "x.o")], check=True)


def _run(exe, csv: str):
    return subprocess.run([str(exe)], input=csv, capture_output=True, text=True)


def test_make_keeps_one_folder_per_precision_and_programs_check_it(generated, raw_csv, tmp_path):
    d, name = generated["clipped_optimal"]
    src = tmp_path / "src"
    shutil.copytree(d, src)
    subprocess.run(["make", "-s"], cwd=src, check=True, capture_output=True)
    double = src / "build" / "double"
    stamp = (double / f"lib{name}.a").stat().st_mtime_ns
    # the change of precision builds everything again, elsewhere ("Nothing to be done" before)
    proc = subprocess.run(["make", "REAL=float"], cwd=src, check=True, capture_output=True, text=True)
    assert "Nothing to be done" not in proc.stdout
    single = src / "build" / "float"
    assert (single / f"lib{name}.a").exists() and (single / f"{name}_main").exists()
    assert (double / f"lib{name}.a").stat().st_mtime_ns == stamp
    vd = np.loadtxt(_run(double / f"{name}_main", raw_csv).stdout.splitlines()[1:], delimiter=",")
    vf = np.loadtxt(_run(single / f"{name}_main", raw_csv).stdout.splitlines()[1:], delimiter=",")
    assert vd.shape == vf.shape and np.max(np.abs(vd[:, 0] - vf[:, 0])) < 0.5 and vd[:, 0].max() > 1.0
    # a float program linked with the double library refuses to start, and says why
    mixed = tmp_path / "mixed"
    subprocess.run(["gcc", *STRICT_CFLAGS, f"-D{name.upper()}_REAL=float", str(src / f"{name}_main.c"),
                    str(double / f"lib{name}.a"), "-lm", "-o", str(mixed)], cwd=src, check=True)
    proc = _run(mixed, raw_csv)
    assert proc.returncode == 3 and proc.stdout == ""
    assert "built with 4-byte reals, the library with 8-byte reals" in proc.stderr
    subprocess.run(["make", "-s", "clean"], cwd=src, check=True)
    assert not (src / "build").exists()


def test_the_library_carries_its_precision(generated, monkeypatch):
    import sys

    build_module = sys.modules["studio.controllers.generated"]  # the runtime's build step
    d, name = generated["clipped_optimal"]
    for real, size in (("double", 8), ("float", 4)):
        ctl = GeneratedController(d, real=real)
        assert ctypes.c_uint.in_dll(ctl._dll, f"{name}_real_bytes").value == size
    double_lib = build_module.build(d, "double")
    monkeypatch.setattr(build_module, "build", lambda directory, real=None: double_lib)
    with pytest.raises(BuildError, match="built with 8-byte reals, loaded as float"):
        GeneratedController(d, real="float")


@pytest.mark.parametrize("spec", ["clipped_optimal", "lpv", "nmpc_rti"])
@pytest.mark.parametrize("real", ["double", "float"])
def test_no_floating_point_exception_in_the_generated_step(generated, raw_csv, spec, real, tmp_path):
    """Division by zero, invalid operations and overflow trap (SIGFPE) in this build: the step
    runs a whole El Centro record, a still start and two faulty samples without one."""
    d, name = generated[spec]
    (tmp_path / "trap.c").write_text(TRAP_C)
    sources = [str(p) for p in sorted(d.glob(f"{name}*.c")) if not p.name.endswith(("_bench.c", "_target.c"))]
    exe = tmp_path / "main"
    # -O0: every operation as written (an optimiser may drop a division whose result is unused)
    subprocess.run(["gcc", "-std=c99", "-O0", f"-D{name.upper()}_REAL={real}", *sources, str(tmp_path / "trap.c"),
                    "-lm", "-o", str(exe)], check=True, capture_output=True)
    proc = _run(exe, raw_csv)
    assert proc.returncode == 0, f"{spec} ({real}): exit {proc.returncode} {proc.stderr[-300:]}"
    out = np.loadtxt(proc.stdout.splitlines()[1:], delimiter=",")
    assert np.all(np.isfinite(out)) and out[700, 1] != 0 and out[701, 1] != 0 and out[702:, 1].sum() == 0


def test_the_qp_line_search_twin_never_divides_by_zero(tmp_path):
    """The CasADi twin of the NMPC's box QP (compiled in the simulator): at the optimum the step
    is zero and so is its curvature; the line search must not compute 0/0 (both branches of an
    SX if_else are evaluated)."""
    import casadi as ca

    from studio.controllers.nmpc.qp import BoxQP

    fun = BoxQP(3, 2, inline=True).iteration
    gen = ca.CodeGenerator("qp.c", {"with_header": True})
    gen.add(fun)
    gen.generate(str(tmp_path) + "/")
    (tmp_path / "harness.c").write_text(TRAP_C + """
#include <stdio.h>
#include "qp.h"
int main(void) {
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  double H[9] = {2, 0, 0, 0, 2, 0, 0, 0, 2}, g[3] = {0, 0, 0}, lb[3] = {-1, -1, -1}, ub[3] = {1, 1, 1};
  double d[3] = {0, 0, 0}, out[3], w[4096];
  casadi_int iw[256];
  const double* arg[8] = {H, g, lb, ub, d};
  double* res[4] = {out};
  nmpc_qp_iteration_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  if (sz_w > 4096 || sz_iw > 256 || sz_arg > 8 || sz_res > 4) return 4;
  nmpc_qp_iteration(arg, res, iw, w, 0);
  printf("%g %g %g\\n", out[0], out[1], out[2]);
  return 0;
}
""")
    exe = tmp_path / "harness"
    subprocess.run(["gcc", "-std=c99", "-O0", str(tmp_path / "harness.c"), str(tmp_path / "qp.c"), "-I", str(tmp_path),
                    "-lm", "-o", str(exe)], check=True, capture_output=True)
    proc = subprocess.run([str(exe)], capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stdout.split() == ["0", "0", "0"], (proc.returncode, proc.stderr)
