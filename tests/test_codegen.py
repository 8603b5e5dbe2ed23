"""Generated C: strict compilation, static memory, equality with Python in the closed loop,
single precision, the example program, Makefile/CMake, controller files, the CLI, the generic core."""

import json
import shutil
import subprocess
from dataclasses import replace

import casadi as ca
import numpy as np
import pytest

from studio.codegen import (STRICT_CFLAGS, Call, Channel, GeneratedController, Program, ReferenceController,
                            StateBlock, build_program, emit_program, generate, load_controller, measure,
                            save_controller)
from studio.codegen.build import compile_strict
from studio.codegen.core import forbidden_calls
from studio.paper.codegen import closed_loop_comparison, double_and_float_runs
from studio.controllers import Passive
from studio.controllers.clipped_optimal import ClippedOptimal, design_clipped_optimal
from studio.errors import StudioInputError
from studio.fileio import content_hash

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")

MATH_SYMBOLS = {"exp", "fabs", "sqrt", "tanh", "log", "sin", "cos", "pow", "fmin", "fmax", "floor", "ceil", "erf",
                "fmod", "atan2", "expf", "fabsf", "sqrtf", "tanhf", "logf", "powf", "__stack_chk_fail"}


@pytest.fixture(scope="module")
def co(problem):
    return ClippedOptimal(design_clipped_optimal(problem))


@pytest.fixture(scope="module")
def co_dir(problem, co, tmp_path_factory):
    d = tmp_path_factory.mktemp("c_co")
    generate(co, problem, d)
    return d


@pytest.fixture(scope="module")
def el_centro(problem, co, co_dir):
    """El Centro 0.6 g with sensor noise: Python controller in the compiled simulator vs the C in the loop."""
    return closed_loop_comparison(problem, co, co_dir, "el-centro", 0.6, noise_seed=7)


@pytest.mark.parametrize("real", ["double", "float"])
def test_sources_compile_with_the_strict_flags_and_call_no_malloc_or_io(co_dir, tmp_path, real):
    m = json.loads((co_dir / "codegen.json").read_text())
    assert STRICT_CFLAGS == ("-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-Wconversion", "-Wdouble-promotion",
                            "-O2")
    undefined, defined = set(), set()
    for src in m["files"]["sources"]:
        text = (co_dir / src).read_text()
        assert forbidden_calls(text) == []
        assert "<stdio.h>" not in text and "malloc" not in text
        obj = tmp_path / (src + ".o")
        proc = subprocess.run(["gcc", *STRICT_CFLAGS, f"-DCLIPPED_OPTIMAL_REAL={real}", "-c", str(co_dir / src), "-o",
                               str(obj)], capture_output=True, text=True)
        assert proc.returncode == 0 and proc.stderr == "", proc.stderr
        undefined |= set(subprocess.run(["nm", "-u", str(obj)], capture_output=True, text=True, check=True)
                         .stdout.split()) - {"U"}
        defined |= {line.split()[-1] for line in subprocess.run(["nm", "--defined-only", str(obj)], capture_output=True,
                                                                 text=True, check=True).stdout.splitlines()}
    assert undefined - defined <= MATH_SYMBOLS, undefined - defined  # the controller needs only libm
    # the example main and the timing harness compile with the same flags
    build_program(co_dir, "example", tmp_path / "main", real=real)
    build_program(co_dir, "bench", tmp_path / "bench", real=real)


def test_memory_is_static_and_small(co_dir, co):
    sizes = measure(co_dir)
    assert sizes.static_data_bytes == 0  # no mutable globals: everything lives in the state struct
    n = co.x0.size + 9  # controller + sensor-filter states
    assert sizes.state_bytes >= 8 * n
    assert sizes.static_ram_bytes == sizes.state_bytes < 8192
    assert 1000 < sizes.code_bytes < 100_000
    single = measure(co_dir, "float")
    assert single.state_bytes < sizes.state_bytes


def test_el_centro_closed_loop_voltage_equals_python(el_centro):
    r = el_centro
    v_py, v_c = r["voltage_python"], r["voltage_c"]
    assert r["samples"] == v_c.size == v_py.size > 5000  # the whole record at 500 Hz
    # the clipped-optimal law switches: both levels occur, so equality is not trivial
    assert 0.05 < np.mean(v_c == 8.0) < 0.95 and np.all((v_c == 0) | (v_c == 8))
    assert r["max_abs_dv_loop_v"] <= 1e-9
    assert r["max_abs_dv_replay_v"] <= 1e-9
    assert not r["c_fault"] and not r["twin_fault"]
    # same closed loop: same structural response
    np.testing.assert_allclose(r["result_c"]["acc_floor2"], r["result_python"]["acc_floor2"], rtol=0, atol=1e-9)


def test_c_state_follows_the_python_step_on_the_same_raw_inputs(problem, co, co_dir, el_centro):
    raw = el_centro["raw"][:, :2000]
    c, twin = GeneratedController(co_dir), ReferenceController(co, problem)
    err = 0.0
    for k in range(raw.shape[1]):
        assert c.step(raw[:, k]) == twin.step(raw[:, k])
        err = max(err, float(np.max(np.abs(c.state - twin.state))))
    assert err <= 1e-12


def test_single_precision_error_is_measured_and_small(problem, co_dir, el_centro):
    raw = el_centro["raw"]
    _, vd, vf, X, Y = double_and_float_runs(co_dir, raw)
    rel = np.abs(X - Y).max(axis=0) / np.maximum(np.abs(X).max(axis=0), 1e-300)
    # the float build really is single precision (errors well above double rounding) ...
    assert rel[:9].max() > 1e-8
    # ... the sensor filters keep about 6 digits, the estimator about 3 (measured: ~1e-6 and ~1.5e-4)
    assert rel[:9].max() < 1e-5
    assert rel.max() < 1e-2
    # and the switched voltage is the double build's at all but a few samples
    assert np.mean(np.array(vd) != np.array(vf)) < 0.01


def test_passive_controller_generates_too(problem, tmp_path):
    generate(Passive(4.0), problem, tmp_path)
    c = GeneratedController(tmp_path)
    assert c.name == "c_passive_4"
    assert [c.step([0.001, 0.002, 0.3, -0.4]) for _ in range(3)] == [4.0, 4.0, 4.0]
    assert c.state.size == 9  # the sensor filters only


def test_example_main_reads_csv_and_matches_the_library(co_dir, el_centro, tmp_path):
    exe = build_program(co_dir, "example", tmp_path / "main")
    raw = el_centro["raw"][:, :1500].copy()
    raw[2, 700] = np.nan  # a fault in the middle
    lines = ["base_disp_m,floor1_disp_m,base_acc_m_s2,floor2_acc_m_s2"]
    lines += [",".join(repr(float(x)) for x in raw[:, k]) for k in range(raw.shape[1])]
    proc = subprocess.run([str(exe)], input="\n".join(lines) + "\n", capture_output=True, text=True, check=True)
    out = np.loadtxt(proc.stdout.splitlines()[1:], delimiter=",")
    lib = GeneratedController(co_dir)
    v = np.array([lib.step(raw[:, k]) for k in range(raw.shape[1])])
    np.testing.assert_array_equal(out[:, 0], v)
    assert out[700, 1] == 1 and out[700, 0] == 0 and np.all(out[np.arange(1500) != 700, 1] == 0)
    bad = subprocess.run([str(exe)], input="1,2,3\n0.1,0.2,x,4\n", capture_output=True, text=True)
    assert bad.returncode == 2 and "line 2" in bad.stderr


def test_makefile_and_cmake_build_the_example(co_dir, tmp_path):
    src = tmp_path / "src"
    shutil.copytree(co_dir, src)
    subprocess.run(["make", "-s", "all", "REAL=float"], cwd=src, check=True, capture_output=True)
    out = src / "build" / "float"
    assert (out / "clipped_optimal_main").exists() and (out / "libclipped_optimal.a").exists()
    if shutil.which("cmake") is None:
        pytest.skip("no cmake")
    subprocess.run(["cmake", "-S", str(src), "-B", str(tmp_path / "b")], check=True, capture_output=True)
    subprocess.run(["cmake", "--build", str(tmp_path / "b")], check=True, capture_output=True)
    proc = subprocess.run([str(tmp_path / "b" / "clipped_optimal_main")], input="0,0,0,0\n", capture_output=True,
                          text=True, check=True)
    assert proc.stdout.splitlines() == ["voltage_v,fault", "0,0"]


def test_controller_file_round_trip_and_errors(problem, co, tmp_path):
    path = save_controller(co, tmp_path / "co.json", problem)
    loaded = load_controller(path, problem)
    rng = np.random.default_rng(0)
    co.reset()
    for _ in range(50):
        m = rng.normal(size=5) * [1e-3, 2e-3, 0.5, 0.5, 0.02]
        assert loaded.step(m) == co.step(m)
    data = json.loads(path.read_text())
    assert data["format"] == "studio.controller" and data["version"] == 2 and data["studio_version"]
    (tmp_path / "edited.json").write_text(json.dumps(dict(data, x0=[1e-3] * len(data["x0"]))))
    with pytest.raises(StudioInputError, match="'content_sha256'"):
        load_controller(tmp_path / "edited.json")
    # a file edited and re-hashed (or written by another tool) still has each field checked
    for field, value, needle in (("format", "other", "'format'"), ("x0", [0.0, 1.0], "'x0'"),
                                 ("step_function", "garbage", "'step_function'"), ("x0", [float("nan")] * 17, "'x0'")):
        bad = dict(data, **{field: value})
        bad["content_sha256"] = content_hash(bad)
        (tmp_path / "bad.json").write_text(json.dumps(bad))
        with pytest.raises(StudioInputError, match=needle):
            load_controller(tmp_path / "bad.json")
    # a file from before the common header (format_version 1, no content hash) still loads
    legacy = {k: v for k, v in data.items() if k not in ("format", "version", "studio_version", "content_sha256")}
    (tmp_path / "v1.json").write_text(json.dumps({"format": "studio-controller", "format_version": 1, **legacy}))
    old = load_controller(tmp_path / "v1.json", problem)
    co.reset()
    assert old.step(np.full(5, 0.01)) == co.step(np.full(5, 0.01))
    other = replace(problem, sensors=replace(problem.sensors, sample_rate_hz=1000.0))
    with pytest.raises(StudioInputError, match="sample_rate_hz"):
        load_controller(path, other)


def test_cli_codegen_then_simulate_with_c_in_the_loop(problem, co, tmp_path, capsys):
    from studio.cli import main
    from studio.controllers.registry import resolve
    from studio.simulation.case import run_case

    path = save_controller(co, tmp_path / "co.json", problem)
    out = tmp_path / "gen"
    assert main(["codegen", str(path), "--out", str(out), "--name", "co500", "--json"]) == 0
    info = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert info["name"] == "co500" and info["sizes"]["static_ram_bytes"] < 8192
    assert {"co500.h", "co500.c", "co500_casadi.c", "co500_main.c", "Makefile", "CMakeLists.txt"} <= set(info["files"])
    setup = resolve(f"c:{out}", problem)
    c_run = run_case(problem, "el-centro", 0.2, setup)
    py_run = run_case(problem, "el-centro", 0.2, "clipped_optimal")
    assert np.max(np.abs(c_run.result.voltage - py_run.result.voltage)) <= 1e-9
    assert c_run.row["peak_acc2_cm_s2"] == pytest.approx(py_run.row["peak_acc2_cm_s2"], abs=1e-9)
    assert main(["codegen", str(tmp_path / "missing.json"), "--out", str(out)]) == 2
    assert main(["simulate", "--controller", f"c:{tmp_path / 'nothing'}", "--record", "el-centro", "--pga", "0.2"]) == 2
    assert "not found" in capsys.readouterr().err


def test_generic_core_emits_an_mx_qp_step(tmp_path):
    """The core takes any code-generatable CasADi Function, here one calling the qrqp QP solver."""
    x, p = ca.MX.sym("x", 2), ca.MX.sym("p", 2)
    solver = ca.qpsol("S", "qrqp", {"x": x, "p": p, "f": ca.sumsqr(x - p), "g": x[0] + x[1]},
                      {"print_iter": False, "print_header": False, "print_info": False, "error_on_fail": False})
    k, raw = ca.MX.sym("k"), ca.MX.sym("raw", 2)
    sol = solver(x0=0, p=raw, lbg=-1, ubg=1, lbx=0, ubx=8)
    f = ca.Function("qp_step", [k, raw], [k + 1, sol["x"][0]])
    prog = Program("qpdemo", (Channel("a", 50.0), Channel("b", 50.0)), (StateBlock("k", np.zeros(1)),),
                   (Call(f, ("k", "raw"), ("k_next", "v")),), output_range=(0.0, 8.0))
    code = emit_program(prog, tmp_path)
    assert code.manifest["work"]["sz_iw"] > 1 and code.manifest["work"]["sz_w"] > 1
    c = GeneratedController(tmp_path)
    for r in ([1.0, 2.0], [0.2, 0.3], [3.0, -1.0], [30.0, 1.0]):
        assert c.step(r) == pytest.approx(min(max(float(f(0, r)[1]), 0), 8), abs=1e-12)
    assert c.state[0] == 4
    assert c.step([60.0, 0.0]) == 0.0 and c.fault_code == 2 and c.state[0] == 4


def test_generic_core_rejects_inconsistent_programs(tmp_path):
    s, u = ca.SX.sym("s", 2), ca.SX.sym("u", 1)
    f = ca.Function("f", [s, u], [s + u, s[0]])
    ok = dict(name="demo", inputs=(Channel("u", 1.0),), states=(StateBlock("s", np.zeros(2)),), output="v")
    with pytest.raises(StudioInputError, match="s_next"):
        emit_program(Program(**ok, calls=(Call(f, ("s", "raw"), ("t", "v")),)), tmp_path)
    with pytest.raises(StudioInputError, match="nothing has written"):
        emit_program(Program(**ok, calls=(Call(f, ("s", "meas"), ("s_next", "v")),)), tmp_path)
    with pytest.raises(StudioInputError, match="C identifier"):
        emit_program(Program(**{**ok, "name": "bad name"}, calls=(Call(f, ("s", "raw"), ("s_next", "v")),)), tmp_path)
    with pytest.raises(StudioInputError, match="contain 0"):
        emit_program(Program(**ok, calls=(Call(f, ("s", "raw"), ("s_next", "v")),), output_range=(1.0, 8.0)), tmp_path)
    code = emit_program(Program(**ok, calls=(Call(f, ("s", "raw"), ("s_next", "v")),)), tmp_path)
    for src in code.sources:
        compile_strict([src], tmp_path / (src.name + ".o"), ["-c"])
    c = GeneratedController(tmp_path)
    assert [c.step([0.5]) for _ in range(3)] == [0.0, 0.5, 1.0]



def test_lpv_controller_generates_fits_8kb_and_equals_python(problem, tmp_path):
    """Runs once the LPV runtime and its synthesis are installed (issue 5)."""
    pytest.importorskip("studio.controllers.lpv")
    from studio.controllers.registry import resolve

    try:
        lpv = resolve("lpv", problem)
    except ImportError as exc:
        pytest.skip(f"LPV synthesis not available yet: {exc}")
    generate(lpv, problem, tmp_path, name="lpv")
    sizes = measure(tmp_path)
    assert sizes.static_ram_bytes <= 8192 and sizes.static_data_bytes == 0
    r = closed_loop_comparison(problem, lpv, tmp_path, "el-centro", 0.6, noise_seed=3)
    assert r["max_abs_dv_loop_v"] <= 1e-9 and r["max_abs_dv_replay_v"] <= 1e-9
    assert np.max(r["voltage_c"]) > 0 and not r["c_fault"]


def test_the_continuous_voltage_law_in_c_equals_python(problem, tmp_path):
    """The clipped-optimal step with the continuous law (the model's inverse, a division and
    two clips) in generated C: the closed-loop voltages equal Python's on El Centro."""
    ctl = ClippedOptimal(design_clipped_optimal(problem, voltage_law="continuous"))
    generate(ctl, problem, tmp_path / "c")
    r = closed_loop_comparison(problem, ctl, tmp_path / "c", "el-centro", 0.6, noise_seed=7)
    v_c = r["voltage_c"]
    assert r["samples"] == v_c.size > 5000
    assert np.mean((v_c > 0) & (v_c < 8.0)) > 0.05  # many levels, not a switch
    assert r["max_abs_dv_loop_v"] <= 1e-9 and r["max_abs_dv_replay_v"] <= 1e-9
    assert not r["c_fault"] and not r["twin_fault"]


def test_the_lpv_h2_controller_in_c_equals_python(problem, tmp_path):
    """The observer-based LPV H2 step (tables, the damper model's inverse, the observer update
    with the applied force) in generated C: the closed-loop voltages equal Python's on El Centro."""
    from studio.controllers.lpv_h2 import controller_for
    from studio.synthesis.h2 import design_lpv_h2

    ctl = controller_for(problem, design_lpv_h2(problem, passive="scheduled", eps=0.05, voltage_law="continuous",
                                                discretisation="tustin", extra_channels=(), acc_noise=0.02,
                                                drift_noise=2e-3))
    assert ctl.runtime.t_grid.size > 2  # interpolated tables
    generate(ctl, problem, tmp_path / "c")
    r = closed_loop_comparison(problem, ctl, tmp_path / "c", "el-centro", 0.6, noise_seed=7)
    v_c = r["voltage_c"]
    assert r["samples"] == v_c.size > 5000
    assert np.mean((v_c > 0) & (v_c < 8.0)) > 0.05
    assert r["max_abs_dv_loop_v"] <= 1e-9 and r["max_abs_dv_replay_v"] <= 1e-9
    assert not r["c_fault"] and not r["twin_fault"]


def test_the_sampled_lpv_h2_controller_on_four_channels_in_c_equals_python(problem, tmp_path):
    """The sampled-data LPV H2 design reading all four channels (its step has five inputs) with
    Dyke's switch in generated C: the closed-loop voltages equal Python's on El Centro."""
    from studio.controllers.lpv_h2 import controller_for
    from studio.synthesis.h2 import design_lpv_h2

    ctl = controller_for(problem, design_lpv_h2(problem, discretisation="sampled", voltage_law="switched",
                                                extra_channels=("floor1_disp_m", "base_acc_m_s2")))
    assert ctl.step_function.size1_in(1) == 5
    generate(ctl, problem, tmp_path / "c")
    r = closed_loop_comparison(problem, ctl, tmp_path / "c", "el-centro", 0.6, noise_seed=7)
    v_c = r["voltage_c"]
    assert r["samples"] == v_c.size > 5000 and set(np.unique(v_c)) == {0.0, 8.0}
    assert r["max_abs_dv_loop_v"] <= 1e-9 and r["max_abs_dv_replay_v"] <= 1e-9
    assert not r["c_fault"] and not r["twin_fault"]
