"""The RTI step generated to C by studio.codegen: static memory, no forbidden calls, and the same
voltages as CasADi on the same raw inputs.

The closed-loop compare test uses a short horizon (8 intervals); the default controller
(20 intervals: CasADi pieces plus the loop kernels for condensing and QP) is built and compared
with its CasADi twin on a short replay, and timed in ``benchmarks/nmpc.py`` and
``benchmarks/embedded.py``.
"""

import re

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
