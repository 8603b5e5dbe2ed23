"""The RTI step generated to C by studio.codegen: static memory, no forbidden calls, and the same
voltages as CasADi on the same raw inputs.

The compile-and-compare test uses a short horizon (8 intervals) so that it builds in a few
seconds; the default controller (20 intervals) is generated here without building, and built,
timed and compared in ``benchmarks/nmpc.py`` and the ``nmpc`` section of ``studio reproduce``.
"""

import re

import numpy as np

from studio.codegen import GeneratedController, ReferenceController, build, generate, measure
from studio.controllers.nmpc import NMPCRTI, NMPCSettings
from studio.excitation import GroundMotion
from studio.simulation.case import prepare_motion
from studio.simulation.simulate import simulate


def test_default_rti_generates_static_code(problem, tmp_path):
    code = generate(NMPCRTI(problem), problem, tmp_path / "rti", name="nmpc_rti")
    src = (tmp_path / "rti" / "nmpc_rti_casadi.c").read_text()
    assert not re.search(r"\b(malloc|calloc|free|printf)\s*\(", re.sub(r"/\*.*?\*/", "", src, flags=re.DOTALL))
    # the interval and QP pieces are defined once and called, not unrolled
    ctl = NMPCRTI(problem)
    for fn, calls in (("nmpc_rti_interval", ctl.model.N), ("nmpc_qp_iteration", ctl.settings.qp_iterations)):
        assert len(re.findall(rf"^/\* {fn}:\(", src, flags=re.MULTILINE)) == 1, fn
        assert src.count(f"= {fn}(") == calls, fn
    assert len(src) < 1_000_000
    work = code.manifest["work"]
    state = code.manifest["n_states"] + work["sz_w"]
    assert 8 * state + 8 * sum(work["temporaries"].values()) < 64 * 1024  # doubles in the state struct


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
    from studio.paper.codegen import RecordingController

    rec = RecordingController(GeneratedController(out))
    simulate(problem, motion, rec, noise_seed=1)
    twin = ReferenceController(ctl, problem)
    v_twin = np.array([twin.step(rec.raw[:, k]) for k in range(rec.raw.shape[1])])
    assert np.max(np.abs(v_twin - res.voltage)) < 1e-9
    assert 0.5 < res.voltage.mean() < 7.5 and res.voltage.max() > 7.9  # the controller acts
