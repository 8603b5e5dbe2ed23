"""The RTI step generated to C by studio.codegen: static memory, no forbidden calls, and the same
voltages as CasADi on the same raw inputs.

The closed-loop compare test uses a short horizon (8 intervals); the default controller
(20 intervals: CasADi pieces plus the loop kernels for condensing and QP) is built and compared
with its CasADi twin on a short replay, and timed in ``benchmarks/nmpc.py`` and
``benchmarks/embedded.py``.
"""

import re

import casadi as ca

import numpy as np

from studio.codegen import GeneratedController, ReferenceController, build, generate, measure
from studio.paper.codegen import RecordingController
from studio.controllers.nmpc import NMPCRTI, NMPCSettings
from studio.excitation import GroundMotion
from studio.simulation.case import prepare_motion
from studio.simulation.simulate import simulate


def test_default_rti_generates_static_code(problem, tmp_path):
    code = generate(NMPCRTI(problem), problem, tmp_path / "rti", name="nmpc_rti")
    src = (tmp_path / "rti" / "nmpc_rti_casadi.c").read_text()
    kernels = (tmp_path / "rti" / "nmpc_rti_kernels.c").read_text()
    for text in (src, kernels):
        assert not re.search(r"\b(malloc|calloc|free|printf)\s*\(", re.sub(r"/\*.*?\*/", "", text, flags=re.DOTALL))
    # the interval function is defined once and called in a loop over the N intervals; condensing
    # and QP are loops
    ctl = NMPCRTI(problem)
    defs = re.findall(r"^/\* nmpc_rti_trajectory_linearise:\(.*\*/\nstatic int (casadi_f\d+)\(", src,
                      flags=re.MULTILINE)
    assert len(defs) == 1 and src.count(f"if ({defs[0]}(") == 0
    loop = kernels[kernels.index("int nmpc_rti_trajectory("):]
    loop = loop[loop.index(f"for (j = 0; j < {ctl.model.N}; ++j)"):]
    assert loop[:loop.index("return 0;")].count("nmpc_rti_trajectory_linearise(") == 1
    assert "nmpc_qp_iteration" not in src and "nmpc_rti_condense_step" not in src
    assert "int nmpc_rti_condense(" in kernels and "int nmpc_rti_qp(" in kernels
    assert kernels.count("for (") > 10
    assert len(src) + len(kernels) < 300_000  # was 551 kB of straight-line C
    work = code.manifest["work"]
    state = code.manifest["n_states"] + work["sz_w"]
    assert 8 * state + 8 * sum(work["temporaries"].values()) < 64 * 1024  # doubles in the state struct
    # the loop C equals the CasADi twin on the default controller too
    c = GeneratedController(tmp_path / "rti")
    twin = ReferenceController(ctl, problem)
    m = prepare_motion(problem, "el-centro", 0.6)
    rec = RecordingController(GeneratedController(tmp_path / "rti"))
    simulate(problem, GroundMotion(m.name, m.dt, m.acc[:600], m.source), rec, noise_seed=4)
    v_c = c.run(rec.raw)
    v_twin = np.array([twin.step(rec.raw[:, k]) for k in range(rec.raw.shape[1])])
    assert np.max(np.abs(v_c - v_twin)) < 1e-9 and v_c.max() > 4.0


def test_generated_rti_equals_python(problem, tmp_path):
    ctl = NMPCRTI(problem, NMPCSettings(horizon=8))
    out = tmp_path / "rti8"
    generate(ctl, problem, out, name="nmpc_rti8")
    build(out)
    sizes = measure(out)
    assert sizes.static_data_bytes == 0 and sizes.static_ram_bytes < 64 * 1024
    m = prepare_motion(problem, "el-centro", 0.6)
    motion = GroundMotion(m.name, m.dt, m.acc[:1000], m.source)
    c = GeneratedController(out)
    res = simulate(problem, motion, c, noise_seed=1)
    assert not c.fault
    # the same raw inputs through the CasADi twin (sensors + step + saturation)
    rec = RecordingController(GeneratedController(out))
    simulate(problem, motion, rec, noise_seed=1)
    twin = ReferenceController(ctl, problem)
    v_twin = np.array([twin.step(rec.raw[:, k]) for k in range(rec.raw.shape[1])])
    assert np.max(np.abs(v_twin - res.voltage)) < 1e-9
    assert 0.5 < res.voltage.mean() < 7.5 and res.voltage.max() > 7.9  # the controller acts


def _kernel_library(kernel: dict, tmp_path, name: str):
    """The loop C of ``kernel`` as a shared library (strict flags, double), callable as ``name``."""
    import ctypes

    from studio.controllers.generated import compile_strict

    src = (kernel["source"].replace("@fn@", name).replace("@real@", "double").replace("@MATH@", "KMATH")
           .replace("@LIT@", "KLIT").replace("@HUGE@", "HUGE_VAL"))
    pre = "#include <math.h>\n#define KLIT(x) x\n#define KMATH(fn) fn\n"
    post = f"""
int run_{name}(const double** arg, double** res) {{
  static double w[{kernel['sz_w']}];
  static int iw[{max(kernel['sz_iw'], 1)}];
  return {name}(arg, res, iw, w, 0);
}}
"""
    c = tmp_path / f"{name}.c"
    c.write_text(pre + src + post)
    lib = tmp_path / f"lib{name}.so"
    compile_strict([c], lib, ["-shared", "-fPIC"], cwd=tmp_path)
    return getattr(ctypes.CDLL(str(lib)), f"run_{name}")


def _call(fun, inputs, sizes):
    import ctypes

    ins = [np.ascontiguousarray(np.asarray(a, dtype=float).ravel()) for a in inputs]
    outs = [np.zeros(n) for n in sizes]
    arg = (ctypes.c_void_p * len(ins))(*[a.ctypes.data for a in ins])
    res = (ctypes.c_void_p * len(outs))(*[o.ctypes.data for o in outs])
    assert fun(arg, res) == 0
    return outs


def test_qp_and_condensing_kernels_equal_their_casadi_twins_bit_for_bit(problem, tmp_path):
    """The loop C of the box QP and of the condensing against the CasADi Functions they replace,
    on the QPs and linearisations of 300 closed-loop samples (El Centro 0.6 g, noise): the same
    numbers bit for bit (the same operations in the same order), including samples where the QP
    stops at its iteration cap and nodes where the drift's soft stroke limit is active."""
    from studio.controllers.nmpc import STATUS_UNCONVERGED, kernels

    ctl = NMPCRTI(problem)
    fn, m, nu = ctl.functions, ctl.model, ctl.model.n_u
    qp_lib = _kernel_library(kernels.box_qp_kernel(nu, ctl.settings.qp_iterations, ctl.settings.qp_tolerance),
                             tmp_path, "qp")
    cond_lib = _kernel_library(kernels.condense_kernel(m.N, m.nx, 3, fn.rx_pattern, fn.ru_pattern), tmp_path, "cond")
    motion = prepare_motion(problem, "el-centro", 0.6)
    run = simulate(problem, GroundMotion(motion.name, motion.dt, motion.acc[:300], motion.source), ctl, noise_seed=1)
    meas = ctl.select(run.measurements)
    rep = ctl.replay(run.measurements)
    states = np.asarray(ctl.diagnostics_function.mapaccum("r", meas.shape[1])(ctl.x0, meas)[0])
    xs = np.hstack([ctl.x0[:, None], states[:, :-1]])
    for k in range(meas.shape[1]):
        H, g, lb, ub = (np.asarray(a) for a in ctl.qp_data_function(xs[:, k], meas[:, k])[:4])
        Hv = H.ravel(order="F")
        d_ref, pg_ref = fn.qp.solve_from_zero(Hv, g, lb, ub)
        d, pg = _call(qp_lib, [Hv, g, lb, ub], [nu, 1])
        assert np.array_equal(d, np.asarray(d_ref).ravel()) and pg[0] == float(pg_ref), k
    assert np.any(rep["status"] == STATUS_UNCONVERGED)
    # the condensing, on the twin's linearisations (some with the drift beyond its stroke limit)
    rng = np.random.default_rng(0)
    live = 0
    for t in range(30):
        x0 = np.concatenate([rng.normal(0, 0.004, 3), rng.normal(0, 0.08, 3)])
        x0[0] = 0.021 if t % 3 == 0 else x0[0]
        u = np.clip(rng.uniform(-2, 10, m.N), 0, m.v_max)
        _, A, B, r, Rx, Ru, _ = (np.asarray(a).ravel() for a in fn.trajectory(ca.DM(x0), rng.normal(0, 2), 0.0, u))
        live += int(np.count_nonzero(Rx.reshape(m.N, -1)[:, 2]))  # the stroke row of dr/dx (column-major 3x6)
        ref = [np.asarray(a).ravel() for a in fn.condense_all(A, B, r, Rx, Ru)]
        out = _call(cond_lib, [A, B, r, Rx, Ru], [m.N * m.N, m.N, m.nx * m.N])
        for a, b in zip(out, ref):
            assert np.array_equal(a, b), t
    assert live > 0


def test_generated_rti_reports_the_qp_status_like_python(problem, tmp_path):
    """With one QP iteration and a tolerance few QPs meet, the C and its CasADi twin apply the
    same last iterates and report the same status sample by sample (3: the QP at its iteration
    cap, 0: solved)."""
    from studio.controllers.nmpc import STATUS_OK, STATUS_UNCONVERGED

    ctl = NMPCRTI(problem, NMPCSettings(horizon=8, qp_iterations=1, qp_tolerance=1e-12))
    generate(ctl, problem, tmp_path / "capped", name="nmpc_capped")
    c = GeneratedController(tmp_path / "capped")
    m = prepare_motion(problem, "el-centro", 0.6)
    rec = RecordingController(GeneratedController(tmp_path / "capped"))
    simulate(problem, GroundMotion(m.name, m.dt, m.acc[:500], m.source), rec, noise_seed=2)
    twin = ReferenceController(ctl, problem)
    status_c, status_twin = [], []
    for k in range(rec.raw.shape[1]):
        v_c, v_twin = c.step(rec.raw[:, k]), twin.step(rec.raw[:, k])
        assert abs(v_c - v_twin) < 1e-9, k
        status_c.append(c.state[-1])
        status_twin.append(twin.state[-1])
    assert status_c == status_twin and not c.fault
    assert {STATUS_OK, STATUS_UNCONVERGED} <= set(status_c)
