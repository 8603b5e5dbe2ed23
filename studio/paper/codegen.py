"""Evidence for generated controllers: equality with Python in the closed loop, the single-
precision error, sizes and timings; the ``codegen`` section of ``results.json``.

:func:`closed_loop_comparison` runs one case twice: the Python controller in the compiled
simulator, and the generated C (through ctypes, raw channels in) in the simulator's Python loop;
it also replays the raw channels the C saw through :class:`ReferenceController` (the same step in
CasADi's virtual machine), sample by sample. :func:`codegen_report` does that for the double
and the float build and adds sizes and C timings.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from studio.codegen import GeneratedController, measure, time_step
from studio.codegen.controller import ReferenceController, generate
from studio.controllers.base import RAW, CasadiController
from studio.errors import StudioError
from studio.metrics import case_metrics
from studio.problem import Problem
from studio.simulation.simulate import simulate

BUDGET_NS = 2_000_000  # one sample at 500 Hz
EQUALITY_TOL_V = 1e-9


class RecordingController:
    """Wraps a raw-input controller and keeps every raw sample it was given (``raw``: 4 x N)."""

    reads = RAW
    damper = True

    def __init__(self, inner):
        self.inner = inner
        self.name, self.kind = inner.name, inner.kind
        self._raw: list[np.ndarray] = []

    def reset(self) -> None:
        self.inner.reset()
        self._raw = []

    def step(self, raw) -> float:
        self._raw.append(np.array(raw, dtype=float))
        return self.inner.step(raw)

    @property
    def raw(self) -> np.ndarray:
        return np.array(self._raw).T

    @property
    def fault(self) -> bool:
        return bool(getattr(self.inner, "fault", False))


def closed_loop_comparison(problem: Problem, controller, directory: str | Path, record: str = "el-centro",
                           pga_g: float = 0.6, noise_seed: int | None = None, real: str | None = None,
                           python_run=None, python_seconds: float | None = None) -> dict:
    """Run ``record`` at ``pga_g`` with the Python ``controller`` (compiled simulator) and with the
    generated C in ``directory`` in the loop; replay the C's raw inputs through the Python twin.
    ``python_run``: the Python controller's loop of the same case when it has already run (it
    took ``python_seconds``).

    Returns ``voltage_python``, ``voltage_c``, ``voltage_replay`` (V, per sample), ``raw`` (4 x N),
    the two ``SimulationResult`` s, the ``motion``, ``max_abs_dv_loop_v`` (C vs Python, closed loop),
    ``max_abs_dv_replay_v`` (C vs twin, same raw inputs), ``c_fault`` and the seconds per run.
    """
    from studio.simulation.case import prepare_motion

    motion = prepare_motion(problem, record, pga_g)
    t0 = time.perf_counter()
    py = python_run if python_run is not None else simulate(problem, motion, controller, noise_seed=noise_seed,
                                                            pga_g=pga_g)
    t_py = time.perf_counter() - t0 if python_run is None else python_seconds
    rec = RecordingController(GeneratedController(directory, real=real))
    t0 = time.perf_counter()
    c = simulate(problem, motion, rec, noise_seed=noise_seed, pga_g=pga_g)
    t_c = time.perf_counter() - t0
    raw = rec.raw
    twin = ReferenceController(controller, problem)
    v_replay = np.array([twin.step(raw[:, k]) for k in range(raw.shape[1])])
    return {"record": record, "pga_g": pga_g, "noise_seed": noise_seed, "samples": int(raw.shape[1]),
            "voltage_python": py.voltage, "voltage_c": c.voltage, "voltage_replay": v_replay, "raw": raw,
            "result_python": py, "result_c": c, "motion": motion,
            "max_abs_dv_loop_v": float(np.max(np.abs(c.voltage - py.voltage))),
            "max_abs_dv_replay_v": float(np.max(np.abs(c.voltage - v_replay))),
            "c_fault": rec.fault, "twin_fault": twin.fault, "seconds_python": t_py, "seconds_c_loop": t_c}


def _deviation(v: np.ndarray, ref: np.ndarray) -> dict:
    d = np.abs(np.asarray(v) - np.asarray(ref))
    return {"max_abs_v": float(d.max()), "rms_v": float(np.sqrt(np.mean(d**2))),
            "samples_over_1mv": int(np.sum(d > 1e-3)), "samples": int(d.size)}


def double_and_float_runs(directory: str | Path, raw: np.ndarray):
    """Run the double and the float build on the same raw inputs (n_inputs x N): returns the
    double controller, both voltage sequences (N,) and both state trajectories (N x n)."""
    d, f = GeneratedController(directory), GeneratedController(directory, real="float")
    X, Y, vd, vf = [], [], [], []
    for k in range(raw.shape[1]):
        vd.append(d.step(raw[:, k]))
        vf.append(f.step(raw[:, k]))
        X.append(d.state)
        Y.append(f.state)
    n = len(vd)
    return d, np.array(vd), np.array(vf), np.array(X).reshape(n, -1), np.array(Y).reshape(n, -1)


def single_precision_error(directory: str | Path, raw: np.ndarray) -> dict:
    """The float build against the double build on the same raw inputs (n_inputs x N).

    Voltage deviation (:func:`_deviation` keys) and, per state block, the largest state error
    divided by the state's range over the record (``state_error_rel``; states that stay 0 are
    left out)."""
    d, vd, vf, X, Y = double_and_float_runs(directory, raw)
    out = _deviation(vf, vd)
    rel = {}
    for block in d.manifest["states"]:
        lo, hi = block["slice"]
        if hi > lo:
            scale = np.abs(X[:, lo:hi]).max(axis=0)
            keep = scale > 0
            if np.any(keep):
                rel[block["name"]] = float((np.abs(X[:, lo:hi] - Y[:, lo:hi]).max(axis=0)[keep] / scale[keep]).max())
    out["state_error_rel"] = rel
    return out


def codegen_report(problem: Problem, controller, out_dir: str | Path, name: str | None = None,
                   quick: bool = False, log=None, python_run=None, python_seconds: float | None = None) -> dict:
    """Generate, build, measure and verify the C of ``controller``; returns a JSON-ready dict.

    Keys: ``directory``, ``files`` (name -> bytes), ``sizes`` (double and float builds: code,
    static RAM, state, stack bound), ``equality`` (El Centro 0.6 g with sensor noise, seed 1:
    closed-loop and replay maximum |V_C - V_Python|, tolerance, pass), ``single_precision``
    (float build vs double: replay on the same raw inputs with the relative state error, and the
    closed loop with the peak-response change), ``timing`` and ``timing_float`` (C harness,
    per-call ns over the record, budget) and ``python_loop_s``. ``python_run``: the Python
    controller's loop on El Centro 0.6 g with sensor noise seed 1, when it has already run
    (``python_seconds`` long).
    """
    say = log or (lambda msg: print(f"[studio] codegen: {msg}", file=sys.stderr, flush=True))
    out = Path(out_dir)
    code = generate(controller, problem, out, name=name)
    say(f"{code.name}: generated {len(code.sources)} sources in {out}")
    files = {p.name: p.stat().st_size for p in sorted(out.iterdir()) if p.is_file()}
    sizes = {real: measure(out, real).as_dict() for real in ("double", "float")}

    cmp = closed_loop_comparison(problem, controller, out, noise_seed=1, python_run=python_run,
                                 python_seconds=python_seconds)
    equality = {"record": cmp["record"], "pga_g": cmp["pga_g"], "samples": cmp["samples"],
                "max_abs_dv_loop_v": cmp["max_abs_dv_loop_v"], "max_abs_dv_replay_v": cmp["max_abs_dv_replay_v"],
                "tolerance_v": EQUALITY_TOL_V,
                "pass": bool(max(cmp["max_abs_dv_loop_v"], cmp["max_abs_dv_replay_v"]) <= EQUALITY_TOL_V),
                "fault": bool(cmp["c_fault"])}
    say(f"{code.name}: |V_C - V_Python| <= {equality['max_abs_dv_loop_v']:.3g} V in the loop, "
        f"{equality['max_abs_dv_replay_v']:.3g} V on the same raw inputs")

    single = GeneratedController(out, real="float")
    float_loop = simulate(problem, cmp["motion"], single, noise_seed=cmp["noise_seed"], pga_g=cmp["pga_g"])
    m_double, m_float = case_metrics(cmp["result_c"]), case_metrics(float_loop)
    single_precision = {
        "replay": single_precision_error(out, cmp["raw"]),
        "closed_loop": _deviation(float_loop.voltage, cmp["voltage_c"]),
        "peak_acc2_cm_s2": {"double": m_double["peak_acc2_cm_s2"], "float": m_float["peak_acc2_cm_s2"]},
        "peak_drift_cm": {"double": m_double["peak_drift_cm"], "float": m_float["peak_drift_cm"]},
        "fault": bool(single.fault)}
    say(f"{code.name}: float build: max |dV| {single_precision['replay']['max_abs_v']:.3g} V on the same inputs, "
        f"peak acc2 {m_float['peak_acc2_cm_s2']:.2f} vs {m_double['peak_acc2_cm_s2']:.2f} cm/s^2")

    repeats = 3 if quick else 20
    timing = time_step(out, cmp["raw"], repeats=repeats)
    timing["budget_ns"] = BUDGET_NS
    timing["within_budget"] = bool(timing["max_ns"] <= BUDGET_NS)
    timing_float = time_step(out, cmp["raw"], repeats=repeats, real="float")
    say(f"{code.name}: C step median {timing['median_ns']} ns, max {timing['max_ns']} ns "
        f"(float median {timing_float['median_ns']} ns)")
    return {"name": code.name, "controller": controller.name, "directory": str(out), "files": files,
            "n_states": code.manifest["n_states"], "sizes": sizes, "equality": equality,
            "single_precision": single_precision, "timing": timing, "timing_float": timing_float,
            "python_loop_s": {"python_compiled": cmp["seconds_python"], "c_via_ctypes": cmp["seconds_c_loop"]}}


#: controllers of the ``codegen`` section: (registry spec, design file needed in out_dir or None)
SECTION_CONTROLLERS = (("clipped_optimal", None), ("lpv", "lpv_design.json"), ("lpv_h2", None))


def section_specs(out_dir: Path) -> list[str]:
    """Registry specs of the controllers to generate: clipped-optimal, the LPV controller when
    ``studio.controllers.lpv`` is installed and ``out_dir/lpv_design.json`` exists, and the LPV H2
    controller (the problem's ``[design.lpv_h2]``)."""
    from studio.controllers.registry import known_kinds

    kinds = set(known_kinds())
    specs = []
    for kind, design in SECTION_CONTROLLERS:
        if kind not in kinds:
            continue
        if design is None:
            specs.append(kind)
        elif (out_dir / design).exists():
            specs.append(f"{kind}:{out_dir / design}")
    return specs


def reproduce_section(problem: Problem, out_dir: Path, quick: bool, design_problem: Problem | None = None,
                      cache=None, progress=None) -> dict:
    """The ``codegen`` section of results.json: one :func:`codegen_report` per available
    controller (designed on ``design_problem``, default ``problem``; sources in ``out_dir/c/<name>``).

    ``cache`` (:class:`studio.paper.runs.RunCache`) gives the controllers and their Python loops
    on El Centro 0.6 g with sensor noise (seed 1); ``progress`` gets a note per step and a unit
    per controller."""
    from studio.paper.runs import RunCache

    out_dir = Path(out_dir)
    cache = cache if cache is not None else RunCache(problem, design_problem)
    say = (lambda msg: progress.note(f"codegen: {msg}")) if progress is not None else None
    section = {"budget_ns": BUDGET_NS, "equality_tolerance_v": EQUALITY_TOL_V, "controllers": {}}
    for spec in section_specs(out_dir):
        kind = spec.split(":")[0]
        try:
            setup = cache.controller(spec)
        except StudioError as exc:  # e.g. an LPV design that failed verification: say so, go on
            (say or print)(f"{spec}: not generated ({exc})")
            section["controllers"][kind] = {"spec": spec, "error": str(exc)}
            continue
        if not isinstance(setup, CasadiController):
            section["controllers"][setup.kind] = {"spec": spec, "error": "no CasADi step function"}
            continue
        run = cache.case("el-centro", 0.6, spec, noise_seed=1)
        rep = codegen_report(problem, setup, out_dir / "c" / setup.kind, name=setup.kind, quick=quick, log=say,
                             python_run=run.result, python_seconds=cache.seconds("el-centro", 0.6, spec, noise_seed=1))
        section["controllers"][setup.kind] = {"spec": spec, **rep}
        if progress is not None:
            progress.advance()
    return section
