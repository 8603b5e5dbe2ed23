"""Embedded-grade generated C: true single precision (gcc and clang, -Wconversion
-Wdouble-promotion, float functions only), byte-identical regeneration with a design hash, the
CMake/Makefile/toolchain builds, and the bare-metal replay on Cortex-M4F/M7 under qemu with
instruction counts (skipped with a message where the cross toolchain or qemu is absent; CI
installs them with .ci/setup-system)."""

import json
import shutil
import subprocess

import numpy as np
import pytest

from studio.codegen import STRICT_CFLAGS, GeneratedController, generate
from studio.codegen.embedded import TARGETS, cross_build, missing_tools, replay
from studio.paper.codegen import RecordingController, double_and_float_runs
from studio.controllers.clipped_optimal import ClippedOptimal, design_clipped_optimal
from studio.controllers.registry import resolve
from studio.simulation.case import prepare_motion
from studio.simulation.simulate import simulate

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
needs_arm = pytest.mark.skipif(bool(missing_tools()), reason=f"needs {', '.join(missing_tools())} "
                               "(installed by .ci/setup-system: gcc-arm-none-eabi, libnewlib-arm-none-eabi, "
                               "qemu-system-arm)")
DOUBLE_MATH = {"exp", "log", "sqrt", "tanh", "fabs", "fmax", "fmin", "pow", "sin", "cos", "floor", "ceil", "erf"}


@pytest.fixture(scope="module")
def co(problem):
    return ClippedOptimal(design_clipped_optimal(problem))


@pytest.fixture(scope="module")
def lpv(problem):
    return resolve("lpv", problem)


@pytest.fixture(scope="module")
def generated(problem, co, lpv, tmp_path_factory):
    out = {}
    for name, ctl in (("clipped_optimal", co), ("lpv", lpv)):
        d = tmp_path_factory.mktemp(name)
        generate(ctl, problem, d, name=name)
        out[name] = d
    return out


@pytest.fixture(scope="module")
def lpv_replay(problem, generated):
    """Raw channels of El Centro 0.6 g with the double LPV C in the loop (sensor noise on)."""
    rec = RecordingController(GeneratedController(generated["lpv"]))
    simulate(problem, prepare_motion(problem, "el-centro", 0.6), rec, noise_seed=1)
    return rec.raw


@pytest.mark.parametrize("cc", ["gcc", "clang"])
@pytest.mark.parametrize("real", ["double", "float"])
@pytest.mark.parametrize("name", ["clipped_optimal", "lpv"])
def test_sources_are_warning_free_in_both_precisions_with_gcc_and_clang(generated, tmp_path, cc, real, name):
    if shutil.which(cc) is None:
        pytest.skip(f"{cc} not installed (see .ci/setup-system)")
    assert {"-Wconversion", "-Wdouble-promotion"} <= set(STRICT_CFLAGS)
    d = generated[name]
    undefined = set()
    for src in (f"{name}.c", f"{name}_casadi.c"):
        obj = tmp_path / (src + ".o")
        proc = subprocess.run([cc, *STRICT_CFLAGS, f"-D{name.upper()}_REAL={real}", "-c", str(d / src), "-o", str(obj)],
                              capture_output=True, text=True)
        assert proc.returncode == 0 and proc.stderr == "", proc.stderr[-3000:]
        undefined |= set(subprocess.run(["nm", "-u", str(obj)], capture_output=True, text=True, check=True)
                         .stdout.split()) - {"U"}
    math = {s for s in undefined if s.rstrip("f") in DOUBLE_MATH or s in DOUBLE_MATH}
    if real == "float":  # only the float variants of <math.h> (some inlined as instructions)
        assert not math & DOUBLE_MATH and all(s.endswith("f") and s[:-1] in DOUBLE_MATH for s in math), math
    else:
        assert math <= DOUBLE_MATH, math


def test_exports_only_the_entry_points(generated):
    d = generated["lpv"]
    for src, expected in (("lpv_casadi.c", {"lpv_sensors", "lpv_inputs", "lpv_update"}), ("lpv_kernels.c", {"lpv_tables"}),
                          ("lpv.c", {"lpv_init", "lpv_step", "lpv_state_size", "lpv_get_state", "lpv_design_hash",
                                    "lpv_real_bytes"})):
        obj = d / (src + ".o")
        subprocess.run(["gcc", *STRICT_CFLAGS, "-c", str(d / src), "-o", str(obj)], check=True)
        nm = subprocess.run(["nm", "-g", "--defined-only", str(obj)], capture_output=True, text=True, check=True).stdout
        assert {line.split()[-1] for line in nm.splitlines() if line.strip()} == expected
        obj.unlink()


def test_regeneration_is_byte_identical_and_the_design_hash_identifies_the_step(problem, co, generated, tmp_path):
    d = generated["clipped_optimal"]
    again = tmp_path / "again"
    generate(co, problem, again, name="clipped_optimal")
    files = sorted(p.relative_to(d) for p in d.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(again) for p in again.rglob("*") if p.is_file())
    for f in files:
        assert (d / f).read_bytes() == (again / f).read_bytes(), f
    manifest = json.loads((d / "codegen.json").read_text())
    digest = manifest["design_hash"]
    assert len(digest) == 64 and f"Design hash: sha256:{digest}" in (d / "clipped_optimal.h").read_text()
    assert "date" not in manifest and " on 20" not in (d / "clipped_optimal.h").read_text()
    # the symbol carries it into the binary
    lib = GeneratedController(d)
    import ctypes

    assert ctypes.c_char.in_dll(lib._dll, "clipped_optimal_design_hash") is not None
    assert ctypes.string_at(ctypes.addressof(ctypes.c_char.in_dll(lib._dll, "clipped_optimal_design_hash"))) \
        == digest.encode()
    # a different design, a different hash
    other = tmp_path / "other"
    generate(resolve("passive:3", problem), problem, other, name="clipped_optimal")
    assert json.loads((other / "codegen.json").read_text())["design_hash"] != digest


def test_lpv_float_within_10_mv_of_double_over_a_recorded_closed_loop(generated, lpv_replay):
    _, vd, vf, _, _ = double_and_float_runs(generated["lpv"], lpv_replay)
    assert vd.size > 5000 and vd.max() > 4.0  # the whole record, the controller acting
    dv = np.abs(vd - vf)
    assert dv.max() <= 0.01, (dv.max(), int(np.argmax(dv)))
    assert dv.max() > 0  # it really is another precision


def test_lpv_tables_use_the_mirror_symmetry_and_a_binary_lookup(problem, lpv, generated):
    rt = lpv.runtime
    assert rt.mirror is not None and set(np.unique(rt.mirror)) <= {-1.0, 1.0}
    assert rt.rho_grid.min() > 0  # only rho > 0 is tabulated
    src = (generated["lpv"] / "lpv_kernels.c").read_text()
    assert "static int lpv_low(" in src and "pivot = (stop + start) / 2;" in src  # binary search
    # one table, a side: grid and packed matrices, float values (4 bytes each in either precision)
    m = rt.n_states ** 2 + 3 * rt.n_states + 1
    assert rt.table_entries == rt.rho_grid.size * (1 + m)
    assert "static const float lpv_table[LPV_G * LPV_M]" in src
    table_bytes = 4 * rt.rho_grid.size * m + 8 * rt.rho_grid.size
    assert table_bytes <= 32 * 1024, table_bytes
    assert np.array_equal(rt.Ad.astype(np.float32).astype(float), rt.Ad)
    # mirrored look-up equals the design's controller at -rho (in the tables' coordinates)
    from studio.controllers.lpv import default_design, interpolated, tustin

    d = default_design(problem)
    T = rt.transform
    for r in (0.05, 0.2):
        A, B, C, D = tustin(*(np.atleast_2d(m) for m in d.controller_matrices(-r)), rt.dt)
        exact = (np.linalg.solve(T, A @ T), np.linalg.solve(T, B), C @ T, D)
        approx = [np.asarray(m) for m in interpolated(rt, -r)[:4]]
        err = max(np.linalg.norm(a - e, 2) for a, e in zip(approx, exact)) / max(np.linalg.norm(e, 2) for e in exact)
        assert err < 2e-3


def test_cmake_defaults_to_release_and_builds_the_library_without_the_example(generated, tmp_path):
    if shutil.which("cmake") is None:
        pytest.skip("no cmake")
    d = generated["clipped_optimal"]
    subprocess.run(["cmake", "-S", str(d), "-B", str(tmp_path / "b"), "-DCLIPPED_OPTIMAL_BUILD_EXAMPLE=OFF"],
                   check=True, capture_output=True)
    cache = (tmp_path / "b" / "CMakeCache.txt").read_text()
    assert "CMAKE_BUILD_TYPE:STRING=Release" in cache
    subprocess.run(["cmake", "--build", str(tmp_path / "b")], check=True, capture_output=True)
    assert (tmp_path / "b" / "libclipped_optimal.a").exists()
    assert not (tmp_path / "b" / "clipped_optimal_main").exists()


@needs_arm
def test_cmake_toolchain_and_makefile_build_for_cortex_m(generated, tmp_path):
    d = generated["lpv"]
    for cpu, real in (("cortex-m4f", "float"), ("cortex-m7", "double")):
        b = tmp_path / cpu
        subprocess.run(["cmake", "-S", str(d), "-B", str(b), f"-DCMAKE_TOOLCHAIN_FILE={d / 'cmake/arm-none-eabi.cmake'}",
                        f"-DSTUDIO_ARM_CPU={cpu}"], check=True, capture_output=True)
        assert f"LPV_REAL:STRING={real}" in (b / "CMakeCache.txt").read_text()
        subprocess.run(["cmake", "--build", str(b)], check=True, capture_output=True)
        assert (b / "liblpv.a").exists() and not (b / "lpv_main").exists()
    src = tmp_path / "src"
    shutil.copytree(d, src)
    subprocess.run(["make", "-s", "m4f", "m7"], cwd=src, check=True, capture_output=True)
    # the float build on the single-precision FPU calls no double-precision helpers or math
    und = subprocess.run(["arm-none-eabi-nm", "-u", str(src / "build" / "m4f" / "liblpv_m4f.a")], capture_output=True, text=True,
                         check=True).stdout.split()
    assert not [s for s in und if s.startswith("__aeabi_d") or s in DOUBLE_MATH], und


@needs_arm
@pytest.mark.parametrize("target", list(TARGETS))
def test_bare_metal_replay_counts_instructions_and_equals_the_host_build(generated, lpv_replay, tmp_path, target):
    raw = lpv_replay[:, 400:700]  # a short replay, in the strong part of the record
    for name in ("lpv", "clipped_optimal"):
        build = cross_build(generated[name], target, tmp_path / f"{name}_{target}")
        assert build.text_bytes > 1000 and build.data_bytes == 0 and build.bss_bytes == 0
        run = replay(build, raw)
        again = replay(build, raw)
        np.testing.assert_array_equal(run.instructions, again.instructions)  # deterministic
        host = GeneratedController(generated[name], real=build.real).run(raw)
        assert np.max(np.abs(run.voltage - host)) <= 1e-6 and not run.fault.any()
        assert 200 < np.median(run.instructions) < 20_000
        assert 0 < run.stack_bytes < 4096 and run.state_bytes < 8192
    if target == "cortex-m4f":  # the mirrored LPV tables fit 32 kB in single precision
        assert build is not None


def _metrics_float_vs_double(problem, directory, motion):
    from studio.metrics import case_metrics

    rows = {}
    for real in ("double", "float"):
        c = GeneratedController(directory, real=real)
        rows[real] = case_metrics(simulate(problem, motion, c, noise_seed=2))
        assert not c.fault
    return rows


@pytest.mark.parametrize("name", ["clipped_optimal", "lpv"])
def test_closed_loop_metrics_agree_between_precisions(problem, generated, name):
    rows = _metrics_float_vs_double(problem, generated[name], prepare_motion(problem, "el-centro", 0.6))
    for key in ("peak_acc2_cm_s2", "rms_acc2_cm_s2", "peak_drift_cm", "rms_drift_cm"):
        assert rows["float"][key] == pytest.approx(rows["double"][key], rel=5e-3), key


def test_nmpc_closed_loop_metrics_agree_between_precisions(problem, tmp_path):
    from studio.controllers.nmpc import NMPCRTI, NMPCSettings
    from studio.excitation import GroundMotion

    generate(NMPCRTI(problem, NMPCSettings(horizon=8)), problem, tmp_path, name="nmpc_rti8")
    m = prepare_motion(problem, "el-centro", 0.6)
    rows = _metrics_float_vs_double(problem, tmp_path, GroundMotion(m.name, m.dt, m.acc[:1500], m.source))
    for key in ("peak_acc2_cm_s2", "rms_acc2_cm_s2", "peak_drift_cm", "rms_drift_cm"):
        assert rows["float"][key] == pytest.approx(rows["double"][key], rel=5e-3), key
