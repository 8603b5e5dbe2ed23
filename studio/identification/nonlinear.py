"""Nonlinear least squares of a Bingham-type damper model with IPOPT, from many starts.

The residual of one sample is built from the model's own CasADi expression,
``model.force_expr(xd, 0, v, [], smooth=True, delta=delta, p=P) - F`` with ``P`` an SX vector of
the parameters in ``list(model.params)`` order (see :mod:`studio.models.dampers`). Where the
data carry a Coulomb regressor (force reconstructed from low-pass filtered signals, see
:mod:`studio.identification.reconstruct`), the sign is replaced by that regressor:
``model.coulomb_level(v, P) * s + model.viscous_force_expr(xd, v, P) - F``.

Speed (35,000 samples, 20 starts): the per-sample objective, its gradient and its exact Hessian
(``2 w (grad r grad r^T + r hess r)``, from CasADi's symbolic derivatives) are mapped over
chunks of :data:`CHUNK` samples with a summing reduction, generated to C and compiled once
(:mod:`studio.jit`, cached on disk). The data enter the NLP as its parameter vector, padded to
whole chunks with zero-weight samples, so one ``nlpsol`` serves every start; IPOPT receives the
gradient and Hessian through ``grad_f`` and ``hess_lag``.

Smoothing: ``sign(xd) -> tanh(xd / delta)`` with ``delta =`` :data:`FIT_DELTA` (10 um/s). In the
fit the sign acts on *measured* velocities only, not on parameters, so the objective is smooth
in the parameters for any delta; delta matters only for samples within a few delta of zero,
where the exact sign is itself ill-defined (and which :mod:`~studio.identification.selection`
leaves out: |xd| >= 1 mm/s). On the paper's experiment in the direct form (exact model force)
delta = 10 um/s and 0.1 mm/s both recover the parameters to 1e-6; the models' default
1 mm/s (:data:`studio.models.dampers.SMOOTH_DELTA`, chosen for NMPC) would bias ``f_a`` by
1.3 %, ``v_0`` by 0.8 %.

Multi-start: the starts are a scrambled Sobol sequence (seeded) mapped log-uniformly onto the
ranges of :func:`start_ranges`, which scale with the data (force, velocity and voltage levels),
so that one set of ranges serves devices of any size.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from scipy.stats import qmc

from studio import jit
from studio.errors import SolverError, StudioInputError
from studio.identification.signals import ForceData
from studio.identification.uncertainty import JacobianStatistics, jacobian_statistics, warn_if_unidentifiable
from studio.interrupts import interruptible
from studio.models.dampers import BinghamType, make_damper, parameter_names
from studio.settings import IdentificationSettings

FIT_DELTA = 1.0e-5
CHUNK = 512
#: the multi-start points when none are given: :class:`studio.settings.IdentificationSettings`
DEFAULT_STARTS = IdentificationSettings.starts
#: Multipliers of the data scales (F_s = 99th percentile of |force| [N], X_s = 99th percentile of
#: |velocity| [m/s], V_s = max voltage [V]) giving each parameter's start range (log-uniform).
RANGE_FACTORS = {
    "f_a": (0.01, 1.0, "F_s"),
    "f_b": (0.001, 0.3, "F_s/V_s"),
    "c_0": (0.03, 3.0, "F_s/X_s"),
    "c_0v": (0.003, 1.0, "F_s/(X_s V_s)"),
    "v_0": (0.3, 10.0, "X_s"),
}
#: v_0 divides the velocity in exp(-(xd/v_0)^2): its lower bound is this fraction of X_s.
V0_LOWER = 1.0e-3
ACCEPTED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


@dataclass(frozen=True)
class StartResult:
    """One start of the multi-start: initial and final parameters (SI), IPOPT's verdict."""

    index: int
    x0: dict[str, float]
    params: dict[str, float]
    rms_n: float
    status: str
    success: bool
    iterations: int

    def as_dict(self) -> dict:
        return {"index": self.index, "x0": self.x0, "params": self.params, "rms_n": self.rms_n,
                "status": self.status, "success": self.success, "iterations": self.iterations}


@dataclass
class FitResult:
    """An identified damper model and how well the data determine it.

    Attributes
    ----------
    model : damper model name (``modified-bingham`` or ``bingham``)
    params : identified parameters (SI: N, N/V, N s/m, N s/(m V), m/s)
    rms_n : RMS force error (N) over the fitted samples
    nrms : ``rms_n`` divided by the RMS of the measured force (-)
    std_errors : one standard error per parameter (SI), corrected for correlated residuals
    correlation : parameter correlation matrix (order of ``names``)
    fitted : model force on the data as fitted (N)
    starts : every start of the multi-start (empty for linear least squares)
    """

    model: str
    method: str
    names: list[str]
    params: dict[str, float]
    rms_n: float
    nrms: float
    n_samples: int
    stats: JacobianStatistics
    fitted: np.ndarray
    starts: list[StartResult] = field(default_factory=list)
    best_start: int | None = None
    seconds: float = 0.0
    settings: dict = field(default_factory=dict)

    @property
    def std_errors(self) -> dict[str, float]:
        return {k: float(v) for k, v in zip(self.names, self.stats.std_errors)}

    @property
    def correlation(self) -> np.ndarray:
        return self.stats.correlation

    @property
    def identifiable(self) -> bool:
        return self.stats.identifiable

    @property
    def warnings(self) -> list[str]:
        return list(self.stats.messages)

    def damper(self):
        """The identified model as a :class:`~studio.models.dampers.DamperModel`."""
        return make_damper(self.model, self.params)

    def into(self, problem):
        """``problem`` with its damper replaced by the identified one (model and parameters;
        limits kept), so that every design made from it uses the identified damper.

        Examples
        --------
        >>> problem = fit.into(problem)          # doctest: +SKIP
        >>> design = studio.design_lpv(problem)  # designed on the identified damper  # doctest: +SKIP
        """
        return problem.with_damper(self.model, **self.params)

    def predict(self, velocity, voltage) -> np.ndarray:
        """Force (N) of the identified model (exact sign) at velocity (m/s) and voltage (V)."""
        return self.damper().force(velocity, voltage)

    def as_dict(self) -> dict:
        """JSON-ready summary (SI units)."""
        return {
            "model": self.model, "method": self.method, "params": dict(self.params), "rms_n": self.rms_n,
            "nrms": self.nrms, "n_samples": self.n_samples, "std_errors": self.std_errors,
            "correlation": [[None if not np.isfinite(x) else float(x) for x in row] for row in self.correlation],
            "condition_number": self.stats.condition_number, "rank": self.stats.rank,
            "residual_correlation_time_samples": self.stats.correlation_time,
            "identifiable": self.identifiable, "warnings": self.warnings,
            "starts": [s.as_dict() for s in self.starts], "best_start": self.best_start,
            "seconds": self.seconds, "settings": self.settings,
        }


#: levels of force (N), velocity (m/s) and voltage (V) beyond which data are not a damper test but
#: an error (the fit squares them: beyond about 1e150 the squares overflow)
PLAUSIBLE = (1e-30, 1e30)


def data_scales(data: ForceData) -> dict[str, float]:
    """Force, velocity and voltage levels of the fitted samples: F_s (N), X_s (m/s), V_s (V)."""
    m = data.used
    fs = float(np.percentile(np.abs(data.force[m]), 99))
    xs = float(np.percentile(np.abs(data.velocity[m]), 99))
    vs = float(np.max(np.abs(data.voltage[m])))
    if not fs > 0:
        raise StudioInputError(f"{data.source or 'data'}: the force is zero: nothing to identify")
    if not xs > 0:
        raise StudioInputError(f"{data.source or 'data'}: the velocity is zero: the damper never moved")
    for what, level, unit in (("force", fs, "N"), ("velocity", xs, "m/s"), ("voltage", vs, "V")):
        if level > 0 and not PLAUSIBLE[0] <= level <= PLAUSIBLE[1]:
            raise StudioInputError(f"{data.source or 'data'}: the {what} level {level:.3g} {unit} is out of any "
                                   "physical range (check the units and the file)")
    return {"F_s": fs, "X_s": xs, "V_s": vs if vs > 0 else 1.0}


def start_ranges(data: ForceData, names: list[str]) -> dict[str, tuple[float, float]]:
    """Log-uniform start ranges (SI) of each parameter, from :data:`RANGE_FACTORS` and the data."""
    s = data_scales(data)
    unit = {"F_s": s["F_s"], "F_s/V_s": s["F_s"] / s["V_s"], "F_s/X_s": s["F_s"] / s["X_s"],
            "F_s/(X_s V_s)": s["F_s"] / (s["X_s"] * s["V_s"]), "X_s": s["X_s"]}
    out = {}
    for k in names:
        lo, hi, u = RANGE_FACTORS[k]
        out[k] = (lo * unit[u], hi * unit[u])
    return out


def _bingham_model(model: str) -> BinghamType:
    """The model's symbolic structure (its parameters are free symbols in every use here)."""
    dm = make_damper(model, dict.fromkeys(parameter_names(model), 1.0))
    if not isinstance(dm, BinghamType):
        raise StudioInputError(f"identification fits Bingham-type models (modified-bingham, bingham), not {model!r}")
    return dm


# -- compiled per-chunk functions ------------------------------------------------------------
_CACHE: dict[tuple, tuple] = {}


def _chunk_functions(model: str, delta: float, regressor: bool):
    """Compiled ``(p, D[nd x CHUNK]) -> sum f``, ``-> (sum f, sum grad)``, ``-> sum triu(H)`` and the
    per-sample residual/Jacobian function, for the model's parameter vector ``p`` (SI)."""
    key = (model, float(delta), bool(regressor))
    if key in _CACHE:
        return _CACHE[key]
    dm = _bingham_model(model)
    names = list(dm.params)
    n = len(names)
    p = ca.SX.sym("p", n)
    nd = 5 if regressor else 4
    d = ca.SX.sym("d", nd)
    xd, v, force, w = d[0], d[1], d[2], d[3]
    if regressor:
        model_force = dm.coulomb_level(v, p) * d[4] + dm.viscous_force_expr(xd, v, p)
    else:
        model_force = dm.force_expr(xd, 0.0, v, ca.SX(0, 1), smooth=True, delta=delta, p=p)
    r = model_force - force
    g = ca.gradient(r, p)
    h = ca.hessian(r, p)[0]
    tag = f"{model.replace('-', '_')}_{'reg' if regressor else 'tanh'}"
    f_s = ca.Function(f"idf_{tag}_f", [p, d], [w * r ** 2])
    g_s = ca.Function(f"idf_{tag}_g", [p, d], [w * r ** 2, 2 * w * r * g])
    h_s = ca.Function(f"idf_{tag}_h", [p, d], [ca.triu(2 * w * (ca.mtimes(g, g.T) + r * h))])
    rj = ca.Function(f"idf_{tag}_rj", [p, d], [model_force, r, g])

    def chunked(fun):
        ps, ds = ca.MX.sym("p", n), ca.MX.sym("D", nd, CHUNK)
        outs = fun.map(f"{fun.name()}_map", "serial", CHUNK, [0], list(range(fun.n_out())))(ps, ds)
        outs = list(outs) if isinstance(outs, (list, tuple)) else [outs]
        return jit.compiled(ca.Function(f"{fun.name()}_c{CHUNK}", [ps, ds], outs))

    out = (names, nd, chunked(f_s), chunked(g_s), chunked(h_s), rj)
    _CACHE[key] = out
    return out


class _Problem:
    """One IPOPT solver for a data set: variables ``z = p / scale``, data as the NLP parameter."""

    def __init__(self, model: str, delta: float, regressor: bool, n_samples: int, scale: np.ndarray,
                 ipopt_options: dict | None):
        names, nd, f_c, g_c, h_c, self.rj = _chunk_functions(model, delta, regressor)
        self.names, self.nd = names, nd
        n = len(names)
        self.n_chunks = max(1, math.ceil(n_samples / CHUNK))
        self.n_padded = self.n_chunks * CHUNK
        z = ca.MX.sym("z", n)
        P = ca.MX.sym("data", nd * self.n_padded)
        D = ca.reshape(P, nd, self.n_padded)
        sc = ca.DM(scale)
        p = z * sc
        red = lambda fun, outs: fun.map("chunks", "serial", self.n_chunks, [0], outs)  # noqa: E731
        f = red(f_c, [0])(p, D)
        f2, g = red(g_c, [0, 1])(p, D)
        H = red(h_c, [0])(p, D)
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", 0)
        Hz = ca.triu(ca.mtimes(ca.mtimes(ca.diag(sc), H + H.T - ca.diag(ca.diag(H))), ca.diag(sc)))
        grad_f = ca.Function("grad_f", [z, P], [f2, g * sc])
        hess_lag = ca.Function("hess_lag", [z, P, lam_f, lam_g], [lam_f * Hz])
        # show_eval_warnings off: IPOPT meets NaN trial points in its line search and backs off;
        # CasADi's warning about each is noise on the command line
        opts = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False, "show_eval_warnings": False,
                "grad_f": grad_f,
                "hess_lag": hess_lag, "calc_lam_p": False, "calc_lam_x": False, "no_nlp_grad": True,
                "ipopt.tol": 1e-10, "ipopt.max_iter": 200}
        for k, val in (ipopt_options or {}).items():
            opts[k if k.startswith("ipopt.") or k in opts else f"ipopt.{k}"] = val
        self.solver = ca.nlpsol("damper_fit", "ipopt", {"x": z, "p": P, "f": f}, opts)

    def pack(self, data: ForceData, weights: np.ndarray, regressor: np.ndarray | None) -> np.ndarray:
        Dm = np.zeros((self.nd, self.n_padded))
        k = data.n
        Dm[0, :k], Dm[1, :k], Dm[2, :k], Dm[3, :k] = data.velocity, data.voltage, data.force, weights
        if regressor is not None:
            Dm[4, :k] = regressor
        return Dm.ravel(order="F")


def residual_jacobian(rj: ca.Function, params: np.ndarray, data: ForceData, regressor: np.ndarray | None):
    """Model force, residual and Jacobian (N x n, SI) at ``params`` for every sample."""
    cols = [data.velocity, data.voltage, data.force, np.ones(data.n)]
    if regressor is not None:
        cols.append(regressor)
    out = rj.map(data.n)(params, np.vstack(cols))
    fm, r, J = (np.asarray(a) for a in out)
    return fm.ravel(), r.ravel(), J.T


def summarise(model: str, method: str, names: list[str], p: np.ndarray, data: ForceData, fm: np.ndarray,
              r: np.ndarray, J: np.ndarray, **extra) -> FitResult:
    """RMS error, normalised RMS and Jacobian statistics of a fit (weighted samples)."""
    w = data.weight
    m = w > 0
    sw = np.sqrt(w[m])
    rms = float(np.sqrt(np.sum(w * r ** 2) / np.sum(w)))
    frms = float(np.sqrt(np.sum(w * data.force ** 2) / np.sum(w)))
    stats = jacobian_statistics(J[m] * sw[:, None], r[m] * sw, names, p)
    warn_if_unidentifiable(stats, model)
    return FitResult(model, method, names, {k: float(x) for k, x in zip(names, p)}, rms, rms / frms if frms > 0
                     else float("inf"), int(m.sum()), stats, fm, **extra)


def fit_nonlinear(data: ForceData, model: str = "modified-bingham", starts: int = DEFAULT_STARTS, seed: int = 0,
                  ranges: dict[str, tuple[float, float]] | None = None, delta: float = FIT_DELTA,
                  use_regressor: bool = True, ipopt_options: dict | None = None) -> FitResult:
    """Fit a Bingham-type model to (velocity, voltage, force) by IPOPT from ``starts`` starts.

    Parameters
    ----------
    data : the samples; ``data.weight`` selects/weights them; ``data.info["coulomb_regressor"]``
        (if present and ``use_regressor``) replaces ``tanh(xd/delta)`` in the fit
    model : ``modified-bingham`` (5 parameters) or ``bingham`` (4)
    starts : number of starts (>= 1)
    seed : seed of the scrambled Sobol sequence of starts
    ranges : start ranges per parameter (SI, lo < hi, lo > 0); default :func:`start_ranges`
    delta : smoothing velocity of the sign (m/s)
    ipopt_options : extra IPOPT options (e.g. ``{"max_iter": 50}``)

    Returns
    -------
    FitResult; every start is in ``starts``, the best successful one is kept.

    Raises
    ------
    SolverError when no start converges (the IPOPT statuses are listed).
    """
    t0 = time.perf_counter()
    if not isinstance(data, ForceData):
        raise StudioInputError(f"fit_nonlinear needs ForceData, got {type(data).__name__}")
    if int(starts) < 1:
        raise StudioInputError(f"starts must be >= 1, got {starts}")
    if not (np.isfinite(delta) and delta > 0):
        raise StudioInputError(f"smoothing delta must be a positive velocity (m/s), got {delta}")
    dm = _bingham_model(model)
    names = list(dm.params)
    default = start_ranges(data, names)
    ranges = {**default, **(ranges or {})}
    for k, (lo, hi) in ranges.items():
        if k not in names:
            raise StudioInputError(f"start range for unknown parameter {k!r} of {model}; known: {', '.join(names)}")
        if not (0 < lo < hi < np.inf):
            raise StudioInputError(f"start range of {k} must satisfy 0 < lo < hi, got ({lo}, {hi})")
    lo = np.array([ranges[k][0] for k in names])
    hi = np.array([ranges[k][1] for k in names])
    scale = np.sqrt(lo * hi)
    regressor = data.info.get("coulomb_regressor") if use_regressor else None
    if regressor is not None:
        regressor = np.asarray(regressor, float).reshape(-1)
        if regressor.size != data.n or not np.all(np.isfinite(regressor)):
            raise StudioInputError("coulomb_regressor must be finite with one value per sample")
    prob = _Problem(model, delta, regressor is not None, data.n, scale, ipopt_options)
    w = data.weight / (np.sum(data.weight) * max(np.sum(data.weight * data.force ** 2) / np.sum(data.weight), 1e-300))
    P = prob.pack(data, w, regressor)
    lb = np.zeros(len(names))
    if "v_0" in names:
        lb[names.index("v_0")] = V0_LOWER * data_scales(data)["X_s"]
    m_exp = max(0, math.ceil(math.log2(int(starts))))
    u = qmc.Sobol(len(names), scramble=True, seed=seed).random_base2(m_exp)[: int(starts)]
    x0s = lo * (hi / lo) ** u
    frms = float(np.sqrt(np.sum(data.weight * data.force ** 2) / np.sum(data.weight)))
    results = []
    for i, x0 in enumerate(x0s):
        try:
            with interruptible():
                sol = prob.solver(x0=x0 / scale, p=P, lbx=lb / scale, ubx=np.inf)
        except RuntimeError as exc:  # CasADi: the problem could not even be set up or evaluated
            raise SolverError(f"IPOPT failed fitting {model} (start {i + 1}): "
                              f"{str(exc).strip().splitlines()[-1][:300]}") from None
        st = prob.solver.stats()
        pz = np.asarray(sol["x"]).ravel() * scale
        fval = float(sol["f"])
        rms = frms * math.sqrt(max(fval, 0.0)) if np.isfinite(fval) else float("nan")
        status = str(st.get("return_status", "unknown"))
        ok = bool(st.get("success", False) and status in ACCEPTED and np.all(np.isfinite(pz)) and np.isfinite(rms))
        results.append(StartResult(i, dict(zip(names, map(float, x0))), dict(zip(names, map(float, pz))), rms,
                                   status, ok, int(st.get("iter_count", -1))))
    good = [s for s in results if s.success]
    if not good:
        statuses = sorted({s.status for s in results})
        raise SolverError(f"IPOPT did not converge from any of {len(results)} start(s) fitting {model}: "
                          f"status {', '.join(statuses)}")
    best = min(good, key=lambda s: s.rms_n)
    p_best = np.array([best.params[k] for k in names])
    fm, r, J = residual_jacobian(prob.rj, p_best, data, regressor)
    settings = {"delta_m_s": delta, "starts": int(starts), "seed": seed, "sampler": "scrambled Sobol, log-uniform",
                "ranges": {k: list(v) for k, v in ranges.items()}, "lower_bounds": dict(zip(names, map(float, lb))),
                "coulomb_regressor": regressor is not None, "chunk": CHUNK}
    res = summarise(model, "ipopt multi-start", names, p_best, data, fm, r, J, starts=results,
                    best_start=best.index, settings=settings)
    res.seconds = time.perf_counter() - t0
    return res
