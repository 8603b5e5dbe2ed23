"""Solving for the bound: passive warm start, IPOPT, exact replay, verification.

1. **Drift limit** ``D``: given (cm), or the peak base drift of a named controller on the same
   case in the exact simulator (default: the passive damper at 4 V, the paper's).
2. **Warm start**: every constant voltage of the problem's passive sweep is simulated exactly;
   the best one whose drift is within ``D`` (lowest objective) starts the solver, its state
   trajectory rolled out in the solver's own (smoothed) plant so that the shooting defects are
   zero at the start. These runs are also the case's passive frontier.
3. **IPOPT** (MUMPS) on the multiple-shooting NLP of :mod:`studio.bound.transcription`; a
   progress line every few iterations. Any return status other than success is a
   :class:`~studio.errors.SolverError`, never a number.
4. **Replay**: the optimal voltage history in the studio's exact simulator (Karnopp stiction,
   the problem's RK4 substeps) through :class:`~studio.controllers.open_loop.VoltageSchedule`.
   The replayed figure is the bound; the solver's own figure and their difference are reported
   beside it. Should the replayed drift exceed ``D`` (the smoothing shifts the response a
   little), the limit handed to the solver is tightened by the excess and the NLP re-solved from
   the previous optimum, up to ``drift_attempts`` times; a replay still over ``D``, or a
   replay-to-solver gap beyond ``gap_tolerance_pct``, is a SolverError.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Callable

import casadi as ca
import numpy as np

from studio.bound.transcription import MultipleShooting, TranscriptionSettings
from studio.controllers.open_loop import VoltageSchedule
from studio.errors import SolverError, StudioInputError
from studio.excitation import GroundMotion
from studio.interrupts import interruptible
from studio.frontier import PassiveFrontier, efficiency, passive_frontier
from studio.metrics import CM, METRIC_NAMES, case_metrics
from studio.models.plant import CoupledPlant
from studio.models.structure import ShearBuilding
from studio.problem import Problem
from studio.simulation import prepare_motion, run_case
from studio.simulation import SimulationResult, build_plant, simulate
from studio.simulation.case import CHECKS
from studio.controllers.passive import Passive
from studio.models.dampers import make_damper

#: the drift reference when neither a drift nor a controller is named: the paper's passive damper
DEFAULT_DRIFT_OF = "passive:4"
#: IPOPT return statuses that count as converged
CONVERGED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
#: metric of each objective, in :func:`studio.metrics.case_metrics` keys
OBJECTIVE_METRIC = {"peak": "peak_acc2_cm_s2", "rms": "rms_acc2_cm_s2"}

Progress = Callable[[str], None]


@dataclass(frozen=True)
class BoundSettings:
    """Transcription and solver settings of the bound.

    Parameters
    ----------
    transcription : objective, RK4 substeps and smoothing of the solver's plant
    tol : IPOPT's convergence tolerance
    max_iter : IPOPT's iteration limit
    max_cpu_s : IPOPT's CPU-time limit per solve (s)
    drift_attempts : solves at most, tightening the solver's drift limit when the replay exceeds it
    drift_rtol : relative excess of the replayed drift over the limit that is tolerated
    gap_tolerance_pct : largest accepted difference between replayed and solver figures (%)
    progress_every : IPOPT iterations between progress lines
    """

    transcription: TranscriptionSettings = field(default_factory=TranscriptionSettings)
    tol: float = 1e-6
    max_iter: int = 1000
    max_cpu_s: float = 900.0
    drift_attempts: int = 4
    drift_rtol: float = 1e-4
    gap_tolerance_pct: float = 5.0
    progress_every: int = 10

    def __post_init__(self):
        for name in ("tol", "max_cpu_s", "drift_rtol", "gap_tolerance_pct"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise StudioInputError(f"bound setting {name} = {value!r}: must be a positive number")
        for name in ("max_iter", "drift_attempts", "progress_every"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise StudioInputError(f"bound setting {name} = {value!r}: must be an integer >= 1")

    @property
    def objective(self) -> str:
        return self.transcription.objective


@dataclass(frozen=True)
class BoundResult:
    """The clairvoyant semi-active bound of one case (SI inside, table units in the names).

    Attributes
    ----------
    record, pga_g, time_scale : the case
    objective : ``"peak"`` or ``"rms"`` (top-floor absolute acceleration)
    drift_limit_cm : the peak base drift allowed (cm)
    drift_reference : where the limit came from (``"passive:4"``, ``"lpv"``, ``"given"``)
    reference_metrics : that controller's metrics on the case (empty for a given drift)
    bound_cm_s2 : the bound: the replayed objective figure (peak or RMS acceleration, cm/s^2)
    solver_cm_s2 : the solver's own figure for the same objective (smoothed plant)
    replay_gap_pct : ``100 (bound - solver) / solver``
    metrics : every :func:`studio.metrics.case_metrics` key of the replay (peak and RMS
        acceleration, peak drift, voltages, ...)
    warm_start_voltage_v : the constant voltage the solver started from
    passive : the case's passive frontier (peak drift cm, the objective's figure cm/s^2)
    intervals : shooting intervals (samples of the record)
    ipopt_iterations : IPOPT iterations, summed over the solves
    ipopt_status : IPOPT's return status of the last solve
    v_max : the voltage limit (V)
    checks : the replay's :data:`studio.simulation.case.CHECKS` flags and ``warnings`` (stroke,
        shaker, the PGA the loop sees), as for any case
    solves : how many solves the drift verification took
    seconds : wall time of everything (s); ``timings`` splits it
    time, voltage : the optimal voltage history (s, V)
    replay : the exact simulation of that history
    """

    record: str
    pga_g: float
    time_scale: float
    objective: str
    drift_limit_cm: float
    drift_reference: str
    reference_metrics: dict
    bound_cm_s2: float
    solver_cm_s2: float
    replay_gap_pct: float
    metrics: dict
    warm_start_voltage_v: float
    passive: PassiveFrontier
    intervals: int
    ipopt_iterations: int
    ipopt_status: str
    solves: int
    seconds: float
    timings: dict
    settings: BoundSettings
    v_max: float
    checks: dict
    time: np.ndarray = field(repr=False)
    voltage: np.ndarray = field(repr=False)
    replay: SimulationResult = field(repr=False)

    @property
    def peak_acc2_cm_s2(self) -> float:
        return float(self.metrics["peak_acc2_cm_s2"])

    @property
    def peak_drift_cm(self) -> float:
        return float(self.metrics["peak_drift_cm"])

    @property
    def reference_efficiency(self) -> float:
        """The drift reference controller's share of the achievable gain,
        ``(frontier - controller) / (frontier - bound)`` at its own drift (``nan`` for a given drift)."""
        if not self.reference_metrics:
            return float("nan")
        value = self.reference_metrics[OBJECTIVE_METRIC[self.objective]]
        return efficiency(value, self.passive.at(self.reference_metrics["peak_drift_cm"]), self.bound_cm_s2)

    @property
    def decisive_until_s(self) -> float:
        """Time (s) of the last sample where a constraint of the optimum binds: the top-floor
        acceleration within 1 % of its peak, or the base drift within 1 % of the limit. With the
        peak objective the voltage after it cannot change the bound (the solver leaves it near
        its warm start); with the RMS objective every sample counts (the record's end)."""
        if self.objective != "peak":
            return float(self.time[-1])
        acc = np.abs(self.replay.outputs[_top_output(self.replay)]) * CM
        drift = np.abs(self.replay.outputs[_first_drift(self.replay)]) * CM
        binding = (acc >= 0.99 * acc.max()) | (drift >= 0.99 * self.drift_limit_cm)
        return float(self.time[np.flatnonzero(binding)[-1]])

    def voltage_summary(self) -> dict[str, float]:
        """What the optimal voltage does, over the record and over the decisive window (from the
        damper's first slide, base speed above the 1 mm/s stiction band, to ``decisive_until_s``):
        mean voltage (V), shares of samples at 0 V and at ``v_max`` (within 1 %; in the window,
        of the samples where the damper slides), switches between the two in the window, and the
        median base speed (cm/s) at switches on (to ``v_max``) and off."""
        v, v_max, t = self.voltage, self.v_max, self.time
        low, high = v <= 0.01 * v_max, v >= 0.99 * v_max
        speed = np.abs(self.replay.outputs[f"{self.replay.damper_names[0]}_velocity"]) * CM
        slides = speed > 0.1
        start = t[np.flatnonzero(slides)[0]] if slides.any() else t[-1]
        window = (t >= start) & (t <= self.decisive_until_s)
        moving = window & slides
        state = np.where(low, -1, np.where(high, 1, 0))
        idx = np.flatnonzero(window & (state != 0))
        changes = idx[1:][np.diff(state[idx]) != 0]
        on, off = changes[state[changes] == 1], changes[state[changes] == -1]

        def median(x):
            return float(np.median(x)) if x.size else float("nan")

        return {"mean_v": float(np.mean(v)), "share_at_0v": float(np.mean(low)), "share_at_vmax": float(np.mean(high)),
                "decisive_until_s": self.decisive_until_s,
                "window_share_at_a_limit": float(np.mean((low | high)[moving])) if moving.any() else float("nan"),
                "window_share_at_vmax": float(np.mean(high[moving])) if moving.any() else float("nan"),
                "window_switches": int(changes.size),
                "median_speed_at_switch_on_cm_s": median(speed[on]),
                "median_speed_at_switch_off_cm_s": median(speed[off])}

    def as_dict(self, with_voltage: bool = False) -> dict:
        """JSON-ready figures (the voltage history too with ``with_voltage``)."""
        out = {"record": self.record, "pga_g": self.pga_g, "time_scale": self.time_scale, "objective": self.objective,
               "drift_limit_cm": self.drift_limit_cm, "drift_reference": self.drift_reference,
               "bound_cm_s2": self.bound_cm_s2, "solver_cm_s2": self.solver_cm_s2,
               "replay_gap_pct": self.replay_gap_pct,
               "bound_peak_acc2_cm_s2": self.metrics["peak_acc2_cm_s2"],
               "bound_rms_acc2_cm_s2": self.metrics["rms_acc2_cm_s2"],
               "replay_peak_drift_cm": self.metrics["peak_drift_cm"],
               "warm_start_voltage_v": self.warm_start_voltage_v,
               "passive": {"voltages_v": self.passive.voltages_v.tolist(), "peak_drift_cm": self.passive.drifts.tolist(),
                           OBJECTIVE_METRIC[self.objective]: self.passive.values.tolist()},
               "passive_frontier_cm_s2": self.passive.at(self.drift_limit_cm),
               "reference": {"controller": self.drift_reference, **self.reference_metrics,
                             "efficiency": self.reference_efficiency} if self.reference_metrics else None,
               "voltage": self.voltage_summary(),
               "intervals": self.intervals, "ipopt_iterations": self.ipopt_iterations,
               "ipopt_status": self.ipopt_status, "solves": self.solves, "seconds": self.seconds,
               "timings_s": self.timings,
               "settings": {"substeps": self.settings.transcription.substeps, "delta_m_s": self.settings.transcription.delta,
                            "tol": self.settings.tol},
               "metrics": dict(self.metrics), "checks": dict(self.checks)}
        if with_voltage:
            out["voltage_v"] = self.voltage.tolist()
        return out


class _IterationReporter(ca.Callback):
    """IPOPT's iteration callback: a progress line every ``every`` iterations."""

    def __init__(self, n_w: int, n_g: int, n_p: int, every: int, report: Progress, describe):
        ca.Callback.__init__(self)
        self.n_w, self.n_g, self.n_p, self.every, self.report, self.describe = n_w, n_g, n_p, every, report, describe
        self.iteration = 0
        self.construct("bound_iteration", {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        n = ca.nlpsol_out(i)
        size = {"x": self.n_w, "lam_x": self.n_w, "g": self.n_g, "lam_g": self.n_g, "lam_p": self.n_p, "f": 1}[n]
        return ca.Sparsity.dense(size, 1)

    def eval(self, arg):
        if self.iteration % self.every == 0:
            named = {ca.nlpsol_out(i): a for i, a in enumerate(arg)}
            self.report(f"IPOPT iteration {self.iteration}: {self.describe(named)}")
        self.iteration += 1
        return [0]


def _top_output(result: SimulationResult) -> str:
    return [k for k in result.outputs if k.startswith("acc_")][-1]


def _first_drift(result: SimulationResult) -> str:
    """The output of the lowest drift (the base drift of a base-isolated building), the one the
    transcription limits."""
    return f"drift_{result.stories[0]}"


def _motion(problem: Problem, record: str | GroundMotion, pga_g: float, time_scale: float | None) -> GroundMotion:
    m = prepare_motion(problem, record, pga_g, time_scale)
    dt = problem.sensors.dt
    return m.resampled(dt) if abs(m.dt - dt) > 1e-12 else m


def _record_name(record: str | GroundMotion) -> str:
    return record.name if isinstance(record, GroundMotion) else str(record)


def drift_limit_of(problem: Problem, record: str | GroundMotion, pga_g: float, controller: str,
                   time_scale: float | None = None) -> float:
    """Peak base drift (cm) of ``controller`` on the case, in the exact simulator."""
    return _drift_limit(problem, record, pga_g, None, controller, time_scale)[0]


def _state_scale(X: np.ndarray, drift_limit_m: float) -> np.ndarray:
    scale = np.max(np.abs(X), axis=1)
    scale[0] = max(scale[0], drift_limit_m)
    floor = 1e-3 * np.max(scale[: X.shape[0]]) if np.any(scale > 0) else 1.0
    return np.maximum(scale, max(floor, 1e-9))


def semi_active_bound(problem: Problem, record: str | GroundMotion, pga_g: float, *, drift_cm: float | None = None,
                      drift_of: str | None = None, objective: str | None = None, time_scale: float | None = None,
                      settings: BoundSettings | None = None, passive_voltages=None,
                      progress: Progress | None = None) -> BoundResult:
    """The best any semi-active controller could do on a case, by clairvoyant optimal control.

    Parameters
    ----------
    problem : the design problem (plant, sampling, voltage limit, RK4 substeps of the replay)
    record : a packaged record name, an AT2 path or a :class:`~studio.excitation.GroundMotion`
    pga_g : peak table acceleration (g)
    drift_cm : the peak base drift allowed (cm)
    drift_of : or the controller spec whose drift on this case is the limit (default
        :data:`DEFAULT_DRIFT_OF`); give at most one of ``drift_cm`` and ``drift_of``
    objective : ``"peak"`` or ``"rms"`` top-floor absolute acceleration (default: the settings')
    time_scale : the record's time-scale factor (default: the problem's)
    settings : :class:`BoundSettings`
    passive_voltages : constant voltages (V) for the warm start and the frontier (default: the
        problem's passive sweep voltages, else 0 to ``v_max`` in 1 V steps)
    progress : called with one line of text per phase

    Returns
    -------
    BoundResult

    Raises
    ------
    StudioInputError
        Bad case, drift or settings.
    SolverError
        IPOPT did not converge, or the replay does not confirm the solver (drift over the limit,
        or a gap beyond the tolerance).
    """
    t_start = time.perf_counter()
    say = progress or (lambda _msg: None)
    settings = settings or BoundSettings()
    if objective is not None:
        settings = replace(settings, transcription=replace(settings.transcription, objective=objective))
    metric = OBJECTIVE_METRIC[settings.objective]
    problem.single_damper("the performance bound")
    if problem.damper.model not in ("modified-bingham", "bingham"):
        raise StudioInputError(f"the bound needs a Bingham-type damper (smoothed Coulomb term); "
                               f"the problem's is {problem.damper.model!r}")
    v_max = problem.damper.v_max
    voltages = list(passive_voltages if passive_voltages is not None else
                    problem.passive_sweep.voltages_v or np.arange(0.0, v_max + 1e-9, 1.0))
    if any(not 0 <= v <= v_max for v in voltages):
        raise StudioInputError(f"passive voltages {voltages}: must lie in [0, {v_max:g}] V")
    motion = _motion(problem, record, pga_g, time_scale)
    case = f"{_record_name(record)} {pga_g:g} g"
    timings: dict[str, float] = {}

    t0 = time.perf_counter()
    D_cm, reference, reference_metrics = _drift_limit(problem, record, pga_g, drift_cm, drift_of, time_scale)
    if reference_metrics:
        say(f"drift limit {D_cm:.4f} cm: the peak base drift of {reference} ({reference_metrics[metric]:.1f} cm/s^2 there)")
    timings["drift_s"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    plant = build_plant(problem)
    runs = [{"voltage_v": float(v), **case_metrics(simulate(problem, motion, Passive(float(v)), plant=plant))}
            for v in voltages]
    frontier = passive_frontier([r["voltage_v"] for r in runs], [r["peak_drift_cm"] for r in runs],
                                [r[metric] for r in runs])
    feasible = [r for r in runs if r["peak_drift_cm"] <= D_cm * (1 + settings.drift_rtol)]
    start = min(feasible, key=lambda r: r[metric]) if feasible else min(runs, key=lambda r: r["peak_drift_cm"])
    timings["passive_s"] = time.perf_counter() - t0
    say(f"warm start: passive {start['voltage_v']:g} V, {start[metric]:.1f} cm/s^2 at {start['peak_drift_cm']:.4f} cm"
        + ("" if feasible else f" (no constant voltage keeps the drift within {D_cm:.4f} cm)"))

    t0 = time.perf_counter()
    nlp = _BoundNLP(problem, motion, settings, start["voltage_v"], D_cm / CM)
    timings["transcription_s"] = time.perf_counter() - t0
    ms = nlp.ms
    say(f"NLP: {ms.N} intervals x {ms.substeps} RK4 substeps, {ms.n_w} variables, {nlp.n_g} constraints, "
        f"delta {settings.transcription.delta * 1e3:g} mm/s ({timings['transcription_s']:.1f} s)")

    # solve, replay exactly; while the replay overshoots the drift limit, tighten the solver's
    D_solver = D_cm / CM
    for solves in range(1, settings.drift_attempts + 1):
        status, n_iter, solver_value = nlp.solve(D_solver, settings, say)
        if status not in CONVERGED:
            raise SolverError(f"IPOPT did not converge on {case} (drift <= {D_cm:.4f} cm): {status} "
                              f"after {n_iter} iterations; no bound reported")
        say(f"IPOPT: {status} in {n_iter} iterations, solver's figure {solver_value:.2f} cm/s^2")
        t0 = time.perf_counter()
        V = np.clip(ms.unpack(nlp.w)[1], 0.0, v_max)
        run = run_case(problem, record, pga_g, VoltageSchedule(V, name="bound"), time_scale=time_scale, plant=plant)
        replay = run.result
        timings["replay_s"] = timings.get("replay_s", 0.0) + time.perf_counter() - t0
        metrics = dict(run.metrics)
        say(f"replay: {metrics[metric]:.2f} cm/s^2 at {metrics['peak_drift_cm']:.4f} cm peak drift "
            f"(limit {D_cm:.4f} cm)")
        if metrics["peak_drift_cm"] <= D_cm * (1 + settings.drift_rtol):
            break
        D_solver *= (D_cm / metrics["peak_drift_cm"]) * (1 - settings.drift_rtol)
        say(f"tightening the solver's drift limit to {D_solver * CM:.4f} cm and solving again")
    else:
        raise SolverError(f"the replayed optimum on {case} exceeds the drift limit: {metrics['peak_drift_cm']:.4f} cm "
                          f"> {D_cm:.4f} cm after {solves} solves; try a smaller smoothing delta or more substeps")

    bound_value = float(metrics[metric])
    gap = 100.0 * (bound_value - solver_value) / solver_value
    if abs(gap) > settings.gap_tolerance_pct:
        raise SolverError(f"the exact replay on {case} differs from the solver's figure by {gap:+.1f} % "
                          f"({bound_value:.1f} vs {solver_value:.1f} cm/s^2; tolerance {settings.gap_tolerance_pct:g} %): "
                          "the smoothed plant is too coarse; try a smaller delta or more substeps")
    timings.update(solver_setup_s=nlp.setup_s, ipopt_s=nlp.ipopt_s)
    seconds = time.perf_counter() - t_start
    timings["total_s"] = seconds
    return BoundResult(record=_record_name(record), pga_g=float(pga_g),
                       time_scale=float(problem.simulation.time_scale if time_scale is None else time_scale),
                       objective=settings.objective, drift_limit_cm=D_cm, drift_reference=reference,
                       reference_metrics=reference_metrics, bound_cm_s2=bound_value, solver_cm_s2=float(solver_value),
                       replay_gap_pct=float(gap), metrics=metrics, warm_start_voltage_v=float(start["voltage_v"]),
                       passive=frontier, intervals=ms.N, ipopt_iterations=nlp.iterations, ipopt_status=status,
                       solves=solves, seconds=seconds, timings={k: round(v, 3) for k, v in timings.items()},
                       settings=settings, v_max=float(v_max), checks={k: run.row[k] for k in CHECKS},
                       time=replay.time.copy(), voltage=V, replay=replay)


def _drift_limit(problem: Problem, record, pga_g: float, drift_cm: float | None, drift_of: str | None,
                 time_scale: float | None) -> tuple[float, str, dict]:
    """The drift limit (cm), where it came from, and that controller's metrics (empty if given)."""
    if drift_cm is not None and drift_of is not None:
        raise StudioInputError("give the drift limit either as drift_cm or as drift_of, not both")
    if drift_cm is not None:
        if not isinstance(drift_cm, (int, float)) or not math.isfinite(drift_cm) or drift_cm <= 0:
            raise StudioInputError(f"drift limit {drift_cm!r} cm: must be a positive number")
        return float(drift_cm), "given", {}
    reference = drift_of or DEFAULT_DRIFT_OF
    row = run_case(problem, record, pga_g, reference, time_scale=time_scale).row
    reference_metrics = {k: float(v) for k, v in row.items() if k in METRIC_NAMES}
    return reference_metrics["peak_drift_cm"], reference, reference_metrics


class _BoundNLP:
    """The transcription of one case with its warm start, and IPOPT solves of it that keep the
    last solution (and multipliers) as the start of the next."""

    def __init__(self, problem: Problem, motion: GroundMotion, settings: BoundSettings, start_voltage_v: float,
                 drift_limit_m: float):
        smooth = CoupledPlant(ShearBuilding.from_spec(problem.structure),
                              make_damper(problem.damper.model, problem.damper.params), smooth=True,
                              delta=settings.transcription.delta)
        ag = np.asarray(motion.acc, dtype=float)
        N = ag.size
        self.ag_nodes = np.append(ag, ag[-1])  # the simulator holds the last sample over the last interval
        self.x0 = smooth.initial_state()
        self.v_max = problem.damper.v_max
        V0 = np.full(N, start_voltage_v)
        dt = problem.sensors.dt
        X0, A0 = MultipleShooting(smooth, dt, N, settings.transcription, np.ones(smooth.nx)).rollout(
            self.x0, V0, self.ag_nodes)
        self.ms = MultipleShooting(smooth, dt, N, settings.transcription, _state_scale(X0, drift_limit_m))
        self.n_g = self.ms.nlp["g"].numel()
        self.w = self.ms.pack(X0, V0, float(np.max(np.abs(A0))) if self.ms.peak else None)
        self.lam_x = self.lam_g = None
        self.iterations, self.setup_s, self.ipopt_s = 0, 0.0, 0.0

    def _describe(self, arg) -> str:
        g = np.asarray(arg["g"]).ravel()
        defect = float(np.max(np.abs(g[:self.ms.nx * self.ms.N])))
        if self.ms.peak:
            return f"peak {float(np.asarray(arg['x'])[-1, 0]) * CM:.1f} cm/s^2, largest defect {defect:.1e}"
        return f"rms {math.sqrt(max(float(arg['f']), 0.0)) * CM:.2f} cm/s^2, largest defect {defect:.1e}"

    def solve(self, drift_limit_m: float, settings: BoundSettings, say: Progress) -> tuple[str, int, float]:
        """One IPOPT solve from the current point; returns the status, the iterations and the
        solver's own figure (cm/s^2, the peak level or the RMS)."""
        ms = self.ms
        reporter = _IterationReporter(ms.n_w, self.n_g, ms.N + 1, settings.progress_every, say, self._describe)
        opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.tol": settings.tol,
                "ipopt.max_iter": settings.max_iter, "ipopt.max_cpu_time": settings.max_cpu_s,
                "ipopt.mu_strategy": "adaptive", "iteration_callback": reporter, "calc_lam_p": False,
                **ms.derivatives}
        warm = {}
        if self.lam_x is not None:  # a re-solve from the previous optimum
            opts.update({"ipopt.warm_start_init_point": "yes", "ipopt.warm_start_bound_push": 1e-6,
                         "ipopt.warm_start_mult_bound_push": 1e-6, "ipopt.mu_init": 1e-6})
            warm = {"lam_x0": self.lam_x, "lam_g0": self.lam_g}
        t0 = time.perf_counter()
        solver = ca.nlpsol("semi_active_bound", "ipopt", ms.nlp, opts)
        t1 = time.perf_counter()
        with interruptible():  # IPOPT would swallow a first Ctrl-C
            sol = solver(x0=self.w, p=self.ag_nodes, **ms.bounds(self.x0, drift_limit_m, self.v_max), **warm)
        self.setup_s += t1 - t0
        self.ipopt_s += time.perf_counter() - t1
        stats = solver.stats()
        status, n_iter = str(stats.get("return_status", "unknown")), int(stats.get("iter_count", 0))
        self.iterations += n_iter
        if status in CONVERGED:
            self.w = np.asarray(sol["x"]).ravel()
            self.lam_x, self.lam_g = np.asarray(sol["lam_x"]).ravel(), np.asarray(sol["lam_g"]).ravel()
        level = ms.unpack(self.w)[2]
        value = level * CM if ms.peak else math.sqrt(max(float(sol["f"]), 0.0)) * CM
        return status, n_iter, value
