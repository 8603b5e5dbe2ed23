"""The runtime LPV controller: scheduled on the measured damper velocity, at 500 Hz.

From a synthesised design (:class:`studio.synthesis.LPVDesign`, continuous-time controller
matrices ``A_K(rho), B_K(rho), C_K(rho), D_K(rho)`` from ``y = -(absolute 2nd-floor
acceleration)`` in m/s^2 to the voltage in V) to a discrete controller:

* **Scheduling.** ``rho`` is the measured damper velocity (the paper's: filtered differentiation
  of the laser base displacement, :mod:`studio.models.sensors`), clipped to the design range.
  The controller reads two measurements (``inputs``): the top-floor acceleration and ``rho``;
  it is for one damper (several would need one scheduling velocity and one voltage each: a
  multi-parameter, multi-input LPV synthesis, see ``docs/synthesis.md``).
* **Discretisation.** Each grid point's controller is discretised with the bilinear (Tustin)
  transform at the sampling period, which maps stable to stable and keeps the frequency
  response within ``(omega T)^2 / 12`` below the Nyquist frequency (1.3 % at the third mode,
  9 Hz, at 500 Hz).
* **Interpolation.** The discrete matrices are tabulated on a grid dense near ``rho = 0``
  (:func:`scheduling_grid`) and interpolated linearly (one CasADi linear interpolant: a table
  look-up in the compiled simulator and in the generated C). With ``X`` constant and ``N = I`` the
  controller's state coordinates do not depend on ``rho``, so interpolating the matrices is
  meaningful; :func:`interpolation_error` measures the error on a 10x denser grid.
* **Anti-windup.** Observer-based back-calculation (Astrom and Rundqwist 1989): the state update
  is ``x+ = Ad x + Bd y + L (v_applied - u)`` with ``u`` the unsaturated command and ``v_applied``
  the command after the ``[0, v_max]`` saturation and the zero-velocity rule. ``L`` is the
  steady Kalman-type gain of the pair ``(Ad, Cd)`` (discrete Riccati equation with identity
  weights scaled by ``aw_weight``), so that ``Ad - L Cd`` is stable at every grid point: while the
  damper cannot deliver the command, the controller state tracks what was applied instead of
  winding up.
* **Zero-velocity rule.** The paper sets the control effort to zero when the velocity is about
  zero: ``v = 0`` while ``|rho| < zero_velocity_threshold`` (default 2 mm/s, about twice the
  RMS velocity-estimate noise at the problem's laser noise level).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np
import scipy.linalg

from studio.controllers.base import CasadiController
from studio.errors import StudioInputError
from studio.models.sensors import MEASUREMENT_NAMES
from studio.synthesis.sampled import tustin  # the runtime's discretisation, as the verification's sampled loop

ZERO_VELOCITY_THRESHOLD = 2.0e-3  # m/s
#: Points a side of the former fixed table grid (:func:`scheduling_grid`), for ``grid_points``
RUNTIME_GRID_POINTS = 41
#: the step's inputs, in order: the measured output (absolute top-floor acceleration) and the
#: scheduling parameter (the damper velocity)
ACC2, RHO = 0, 1
N_INPUTS = 2
#: the paper's names of those two measurements
PAPER_INPUTS = ("floor2_acc_m_s2", "base_vel_m_s")
#: a design that blends the damper's displacement into its measured output (``drift_gain``,
#: :class:`studio.settings.LPVSettings`) reads it as a third input; the paper's name of it
DISP = 2
PAPER_DISP = "base_disp_m"


def antiwindup_gain(Ad, Cd, weight: float = 1.0) -> np.ndarray:
    """``L`` with ``Ad - L Cd`` stable: steady Kalman gain of ``(Ad, Cd)`` with ``Q = I``, ``R = weight``."""
    n = Ad.shape[0]
    P = scipy.linalg.solve_discrete_are(Ad.T, Cd.T, np.eye(n), weight * np.eye(Cd.shape[0]))
    return Ad @ P @ Cd.T @ np.linalg.inv(Cd @ P @ Cd.T + weight * np.eye(Cd.shape[0]))


@dataclass(frozen=True)
class LPVRuntime:
    """Discrete controller tables on a rho grid (what the 500 Hz loop needs).

    ``mirror``: the state signs ``s`` of the design's mirror symmetry (``None``: none found, the
    grid covers both signs of rho). With it the tables hold ``rho > 0`` only and, for
    ``rho < 0``, ``Ad(-r) = S Ad(r) S``, ``Bd(-r) = S Bd(r)``, ``Cd(-r) = -Cd(r) S``,
    ``Dd(-r) = -Dd(r)``, ``L(-r) = -S L(r)`` with ``S = diag(s)``: the plant's symmetry
    ``A(-rho) = A(rho)``, ``B2(-rho) = -B2(rho)`` carried through synthesis, Tustin and the
    anti-windup Riccati equation. ``transform``: the constant state transformation ``T`` of the
    tables (``x_design = T x``), a balanced realisation for single-precision arithmetic.
    """

    rho_grid: np.ndarray   # (G,) m/s, increasing
    Ad: np.ndarray         # (G, n, n)
    Bd: np.ndarray         # (G, n, 1)
    Cd: np.ndarray         # (G, 1, n)
    Dd: np.ndarray         # (G, 1, 1)
    L: np.ndarray          # (G, n, 1) anti-windup gains (zeros: no anti-windup)
    dt: float
    v_max: float
    zero_velocity_threshold: float = ZERO_VELOCITY_THRESHOLD
    mirror: np.ndarray | None = None     # (n,) state signs +-1
    transform: np.ndarray | None = None  # (n, n)
    rate_bound: float = float("inf")     # m/s^2, the design's bound on |d rho/dt|
    #: (drift_gain, velocity_gain): the controller's input is ``y = -(a2 + kd x_b + kv v_b)``
    measurement: tuple = (0.0, 0.0)

    @property
    def n_inputs(self) -> int:
        """The step's inputs: ``[a_top, rho]``, and ``x_b`` if the design reads the displacement."""
        return N_INPUTS + (1 if self.measurement[0] != 0.0 else 0)

    @property
    def n_states(self) -> int:
        return self.Ad.shape[1]

    @property
    def table_entries(self) -> int:
        """Numbers in the tables (grid and matrices): what the generated C keeps in flash."""
        return int(self.rho_grid.size + sum(getattr(self, k).size for k in ("Ad", "Bd", "Cd", "Dd", "L")))

    def to_dict(self) -> dict:
        out = {k: (getattr(self, k).tolist() if isinstance(getattr(self, k), np.ndarray) else getattr(self, k))
               for k in ("rho_grid", "Ad", "Bd", "Cd", "Dd", "L", "dt", "v_max", "zero_velocity_threshold",
                         "mirror", "transform", "rate_bound")}
        out["measurement"] = list(self.measurement)
        return out

    @classmethod
    def from_dict(cls, d: dict) -> "LPVRuntime":
        arr = {k: np.asarray(d[k], dtype=float) for k in ("rho_grid", "Ad", "Bd", "Cd", "Dd", "L")}
        opt = {k: (np.asarray(d[k], dtype=float) if d.get(k) is not None else None) for k in ("mirror", "transform")}
        return cls(**arr, dt=float(d["dt"]), v_max=float(d["v_max"]),
                   zero_velocity_threshold=float(d["zero_velocity_threshold"]), **opt,
                   rate_bound=float(d.get("rate_bound", float("inf"))),
                   measurement=tuple(float(x) for x in d.get("measurement", (0.0, 0.0))))


#: Largest relative interpolation error of the tables (2-norm of the interpolated discrete
#: matrices against the exact discretisation, between grid points): 0.15 %, what the former
#: fixed grid of 41 points a side achieved
TABLE_TOLERANCE = 1.5e-3
#: the numbers the tables hold (float32 values, kept in float64 arrays)
TABLE_DTYPE = np.float32
#: relative tolerance of the numerical check of the mirror symmetry
MIRROR_TOLERANCE = 1e-9


def _discrete(design, rho: float, dt: float):
    return tustin(*(np.atleast_2d(np.asarray(m, float)) for m in design.controller_matrices(rho)), dt)


def relative_error(approx, exact) -> float:
    """The largest 2-norm error of the matrices ``approx`` over the largest norm of ``exact``."""
    num = max(np.linalg.norm(a - e, 2) for a, e in zip(approx, exact))
    return num / max(np.linalg.norm(e, 2) for e in exact)


def mirror_signs(design, dt: float, rho_max: float) -> np.ndarray | None:
    """The state signs ``s`` with ``K(-r) = (S Ad S, S Bd, -Cd S, -Dd)`` at every tested ``r``
    (the discrete controller at ``rho`` in terms of the one at ``-rho``), or ``None``."""
    tests = rho_max * np.array([1e-6, 0.013, 0.1, 0.37, 0.71, 1.0])
    Ad, Bd, Cd, Dd = _discrete(design, float(tests[2]), dt)
    Am, Bm, Cm, Dm = _discrete(design, -float(tests[2]), dt)
    k = int(np.argmax(np.abs(Bd[:, 0])))
    if Bd[k, 0] == 0.0:
        return None
    sk = np.sign(Bm[k, 0] / Bd[k, 0])
    col = Ad[k, :] * Am[k, :]
    if np.any(col == 0):
        return None
    s = sk * np.sign(col)
    S = np.diag(s)
    for r in tests:
        plus, minus = _discrete(design, float(r), dt), _discrete(design, -float(r), dt)
        mirrored = (S @ plus[0] @ S, S @ plus[1], -plus[2] @ S, -plus[3])
        if relative_error(mirrored, minus) > MIRROR_TOLERANCE:
            return None
    return s


def balancing_transform(Ad: np.ndarray, Bd: np.ndarray, Cd: np.ndarray, mirror: np.ndarray | None) -> np.ndarray:
    """A constant ``T`` (``x_old = T x_new``) that balances the tabulated controllers: the
    controllability and observability Gramians, averaged over the grid, become equal and
    diagonal. Synthesised realisations can be very unbalanced (entries from 1e-3 to 1e6,
    condition numbers of 1e12): in single precision their rounding errors then grow to volts,
    in a balanced realisation they stay near float resolution. With a mirror symmetry ``T`` is
    block-diagonal in the states of equal sign, so that it commutes with ``S``. The identity if
    a Gramian is not positive definite (an unstable grid point)."""
    n = Ad.shape[1]
    Wc, Wo = np.zeros((n, n)), np.zeros((n, n))
    try:
        for A, B, C in zip(Ad, Bd, Cd):
            wc = scipy.linalg.solve_discrete_lyapunov(A, B @ B.T)
            wo = scipy.linalg.solve_discrete_lyapunov(A.T, C.T @ C)
            Wc += wc / np.trace(wc)
            Wo += wo / np.trace(wo)
    except (np.linalg.LinAlgError, ValueError):
        return np.eye(n)
    blocks = [np.arange(n)] if mirror is None else [np.flatnonzero(mirror > 0), np.flatnonzero(mirror < 0)]
    T = np.zeros((n, n))
    for idx in blocks:
        if idx.size == 0:
            continue
        wc, wo = Wc[np.ix_(idx, idx)], Wo[np.ix_(idx, idx)]
        wc, wo = (wc + wc.T) / 2, (wo + wo.T) / 2
        try:
            Lc = np.linalg.cholesky(wc)
            U, sv, _ = np.linalg.svd(Lc.T @ wo @ Lc)
        except np.linalg.LinAlgError:
            return np.eye(n)
        if not np.all(sv > 1e-300):
            return np.eye(n)
        T[np.ix_(idx, idx)] = Lc @ U @ np.diag(sv ** -0.25)
    if not np.all(np.isfinite(T)) or np.linalg.cond(T) > 1e14:
        return np.eye(n)
    return T


def error_bounded_grid(design, dt: float, lo: float, hi: float, tolerance: float = TABLE_TOLERANCE,
                       checks: int = 9, transform: np.ndarray | None = None, breaks=()) -> np.ndarray:
    """Grid points over ``[lo, hi]`` (same sign) between which linear interpolation of the
    discrete matrices has relative error at most ``tolerance`` (checked at ``checks`` interior
    points of every interval): intervals are halved in ``sqrt(|rho|)`` (the controller varies
    fastest near zero) until they pass, then a greedy pass merges neighbours that still pass.
    ``transform``: measure the error in the coordinates ``x_design = T x``; ``breaks``: points
    kept in any case (the synthesis grid, where the design's matrices have kinks)."""
    cache: dict[float, tuple] = {}
    T = np.eye(design.n_states) if transform is None else transform
    Ti = np.linalg.inv(T)

    def exact(r):
        if r not in cache:
            Ad, Bd, Cd, Dd = _discrete(design, r, dt)
            cache[r] = (Ti @ Ad @ T, Ti @ Bd, Cd @ T, Dd)
        return cache[r]

    def passes(a, b):
        Ma, Mb = exact(a), exact(b)
        for t in np.arange(1, checks + 1) / (checks + 1):
            r = a + t * (b - a)
            approx = [(1 - t) * x + t * y for x, y in zip(Ma, Mb)]
            if relative_error(approx, exact(float(r))) > tolerance:
                return False
        return True

    sign = 1.0 if hi > 0 else -1.0
    u_lo, u_hi = np.sqrt(abs(lo)), np.sqrt(abs(hi))
    to_rho = lambda u: float(sign * u * u)  # noqa: E731
    inner = sorted({float(np.sqrt(abs(b))) for b in breaks if u_lo < np.sqrt(abs(b)) < u_hi and np.sign(b) == sign})
    points = [u_lo, *inner, u_hi]
    fixed = set(points)
    i = 0
    while i < len(points) - 1:
        a, b = points[i], points[i + 1]
        if passes(to_rho(a), to_rho(b)) or b - a < 1e-9:
            i += 1
        else:
            points.insert(i + 1, 0.5 * (a + b))
    kept = [points[0]]
    j = 0
    while j < len(points) - 1:
        k = j + 1
        while k + 1 < len(points) and points[k] not in fixed and passes(to_rho(points[j]), to_rho(points[k + 1])):
            k += 1
        kept.append(points[k])
        j = k
    rho = np.array([to_rho(u) for u in kept])
    return np.sort(rho)


def runtime_from_design(design, dt: float, v_max: float, grid_points: int | None = None, antiwindup: bool = True,
                        aw_weight: float = 1.0, zero_velocity_threshold: float = ZERO_VELOCITY_THRESHOLD,
                        tolerance: float = TABLE_TOLERANCE, balance: bool = True) -> LPVRuntime:
    """Discretise a synthesised design over its scheduling range.

    The grid: ``grid_points`` per side on :func:`scheduling_grid`, or (default) the
    :func:`error_bounded_grid` for ``tolerance``. Where the design has the mirror symmetry
    (:func:`mirror_signs`) only ``rho > 0`` is tabulated. ``balance``: tables in the balanced
    coordinates of :func:`balancing_transform` (same input-output behaviour)."""
    rho_max = float(np.max(np.abs(design.grid)))
    mirror = mirror_signs(design, dt, rho_max)
    # the balancing transformation, from the controllers at the synthesis grid points
    ref = np.unique(np.clip(np.abs(np.asarray(design.grid, dtype=float)), ZERO_SPLIT, rho_max))
    ref = ref if mirror is not None else np.concatenate([-ref[::-1], ref])
    mats = [_discrete(design, float(r), dt) for r in ref]
    T = balancing_transform(*(np.stack([m[i] for m in mats]) for i in range(3)), mirror) if balance \
        else np.eye(design.n_states)
    if grid_points:
        rho = scheduling_grid(rho_max, grid_points)
        if mirror is not None:
            rho = rho[rho > 0]
    else:
        kw = dict(tolerance=tolerance, transform=T, breaks=np.asarray(design.grid, dtype=float))
        rho = error_bounded_grid(design, dt, ZERO_SPLIT, rho_max, **kw)
        if mirror is None:
            rho = np.concatenate([error_bounded_grid(design, dt, -rho_max, -ZERO_SPLIT, **kw), rho])
    mats = [_discrete(design, float(r), dt) for r in rho]
    Ad, Bd, Cd, Dd = (np.stack([m[i] for m in mats]) for i in range(4))
    if antiwindup:  # in the design's coordinates (the Riccati weights are not invariant under T)
        L = np.stack([antiwindup_gain(Ad[i], Cd[i], aw_weight) for i in range(rho.size)])
    else:
        L = np.zeros_like(Bd)
    Ti = np.linalg.inv(T)
    # the tables hold float32 values (exact in double): 4 bytes an entry in flash in either build,
    # a relative change of 6e-8, far below the interpolation error
    Ad, Bd, Cd, Dd, L = (np.asarray(a, dtype=TABLE_DTYPE).astype(float) for a in (
        np.einsum("ij,gjk,kl->gil", Ti, Ad, T), np.einsum("ij,gjk->gik", Ti, Bd), np.einsum("gij,jk->gik", Cd, T),
        Dd, np.einsum("ij,gjk->gik", Ti, L)))
    return LPVRuntime(rho, Ad, Bd, Cd, Dd, L, dt, v_max, zero_velocity_threshold, mirror, T,
                      float(getattr(design, "rate_bound", float("inf"))),
                      tuple(getattr(design, "measurement", (0.0, 0.0))))


#: Half-width (m/s) of the grid interval that straddles rho = 0: the input matrix has the Coulomb
#: term ``f_b sign(rho)``, so the controller jumps there and the table holds both one-sided limits
#: (with the mirror symmetry, the table starts at ``+ZERO_SPLIT``).
ZERO_SPLIT = 1.0e-9


def scheduling_grid(rho_max: float, points: int, power: float = 2.0) -> np.ndarray:
    """A grid over ``[-rho_max, rho_max]`` dense near zero, ``points`` per side:
    ``rho_max s^power`` for ``s`` uniform in ``(0, 1]``, mirrored, plus ``+-ZERO_SPLIT``. The
    controller changes fastest near ``rho = 0`` (the Coulomb secant ``f_a / (|rho| + eps)``) and
    jumps at zero (``f_b sign(rho)``), whose one-sided limits the points ``+-ZERO_SPLIT`` hold."""
    s = np.linspace(0.0, 1.0, points)[1:]
    pos = np.concatenate([[ZERO_SPLIT], rho_max * s ** power])
    return np.concatenate([-pos[::-1], pos])


def packed_tables(tables) -> np.ndarray:
    """``(G, m)``: per grid point the matrices of ``tables`` (each ``(G, rows, cols)``), each
    vectorised column-major, one after the other (what :func:`unpacked` takes apart)."""
    return np.stack([np.concatenate([t[i].ravel(order="F") for t in tables]) for i in range(len(tables[0]))])


def unpacked(flat, shapes) -> list:
    """The matrices of ``shapes`` (``(rows, cols)`` each) from one packed vector ``flat``
    (CasADi, column-major, as :func:`packed_tables` lays them out)."""
    out, k = [], 0
    for rows, cols in shapes:
        out.append(ca.reshape(flat[k:k + rows * cols], rows, cols))
        k += rows * cols
    return out


def table_shapes(n: int, n_inputs: int = 1, n_outputs: int = 1) -> list[tuple[int, int]]:
    """The shapes of ``Ad, Bd, Cd, Dd`` and the anti-windup gain of an ``n``-state controller
    with ``n_inputs`` measured outputs and one command (``n_outputs`` rows of ``Cd``, ``Dd``:
    the command, then any estimates the step reads)."""
    return [(n, n), (n, n_inputs), (n_outputs, n), (n_outputs, n_inputs), (n, 1)]


def _packed(runtime: LPVRuntime) -> np.ndarray:
    """Per grid point one vector ``[vec Ad, vec Bd, vec Cd, vec Dd, vec L]`` (column-major)."""
    return packed_tables((runtime.Ad, runtime.Bd, runtime.Cd, runtime.Dd, runtime.L))


def _mirror_pattern(runtime: LPVRuntime) -> np.ndarray:
    """Per packed entry the factor (+-1) that maps the table at ``|rho|`` to ``-|rho|``."""
    s = runtime.mirror
    n = runtime.n_states
    return np.concatenate([np.outer(s, s).ravel(order="F"), s, -s, [-1.0], -s]) if n else np.array([-1.0])


def _lookup(runtime: LPVRuntime, rho):
    """The packed matrices at ``rho``: one CasADi linear interpolant with a binary-search look-up
    (at ``|rho|`` and with the signs of :func:`_mirror_pattern` for ``rho < 0`` if mirrored)."""
    table = _packed(runtime)
    lut = ca.interpolant("lpv_tables", "linear", [runtime.rho_grid.tolist()], table.T.ravel(order="F").tolist(),
                         {"lookup_mode": ["binary"]})
    if runtime.mirror is not None:
        r = ca.fmin(ca.fmax(ca.fabs(rho), float(runtime.rho_grid[0])), float(runtime.rho_grid[-1]))
        flat = lut(r)
        sgn = 1 - 2 * (rho < 0)
        pattern = _mirror_pattern(runtime)
        return ca.vertcat(*[flat[i] * sgn if pattern[i] < 0 else flat[i] for i in range(pattern.size)])
    r = ca.fmin(ca.fmax(rho, float(runtime.rho_grid[0])), float(runtime.rho_grid[-1]))
    return lut(r)


def _unpack(runtime: LPVRuntime, flat):
    return unpacked(flat, table_shapes(runtime.n_states))


def interpolated(runtime: LPVRuntime, rho):
    """``(Ad, Bd, Cd, Dd, L)`` at ``rho`` (symbolic or numeric), linear between grid points.

    One CasADi linear interpolant over the packed tables with a binary-search look-up, both in
    the compiled simulator and in the generated C; with a mirror symmetry, the look-up at
    ``|rho|`` and the signs of :func:`_mirror_pattern` for ``rho < 0``.
    """
    return _unpack(runtime, _lookup(runtime, rho))


def table_function(runtime: LPVRuntime, name: str = "lpv_tables_at") -> ca.Function:
    """``meas -> tables``: the packed ``[vec Ad, vec Bd, vec Cd, vec Dd, vec L]`` at the measured
    rho (``meas = [a_top, rho]``, the controller's two inputs)."""
    meas = ca.SX.sym("meas", runtime.n_inputs)
    return ca.Function(name, [meas], [_lookup(runtime, meas[RHO])], ["meas"], ["tables"])


def measured_output(meas, drift_gain, velocity_gain):
    """The design's measured output from the step's inputs ``[a_top, rho, (x_b)]``:
    ``-(a_top + drift_gain x_b + velocity_gain rho)`` (numbers or CasADi symbols; the gains'
    terms are left out where they are the number 0, so the paper's design is ``-a_top`` itself)."""
    y = -meas[ACC2]
    if not (isinstance(drift_gain, (int, float)) and drift_gain == 0.0):
        y = y - drift_gain * meas[DISP]
    if not (isinstance(velocity_gain, (int, float)) and velocity_gain == 0.0):
        y = y - velocity_gain * meas[RHO]
    return y


def update_function(runtime: LPVRuntime, name: str = "lpv_update") -> ca.Function:
    """``(xc, meas, tables) -> (xc_next, v)``: output, saturation, zero-velocity rule, anti-windup."""
    n = runtime.n_states
    xc = ca.SX.sym("xc", n)
    meas = ca.SX.sym("meas", runtime.n_inputs)
    flat = ca.SX.sym("tables", n * n + 3 * n + 1)
    rho = meas[RHO]
    kd, kv = runtime.measurement
    # the design's measured output: minus the absolute 2nd-floor acceleration (plus, if the design
    # reads them, the base drift and velocity)
    y = measured_output(meas, kd, kv)
    Ad, Bd, Cd, Dd, L = _unpack(runtime, flat)
    u = ca.mtimes(Cd, xc) + Dd * y
    v = ca.if_else(ca.fabs(rho) < runtime.zero_velocity_threshold, 0.0, ca.fmin(ca.fmax(u, 0.0), runtime.v_max))
    x_next = ca.mtimes(Ad, xc) + Bd * y + L * (v - u)
    return ca.Function(name, [xc, meas, flat], [x_next, v], ["xc", "meas", "tables"], ["xc_next", "v"])


def table_kernel(runtime: LPVRuntime) -> dict:
    """Loop C for :func:`table_function` (see :mod:`studio.codegen.core` ``Call.kernel``): the
    same binary search, weights and sums as CasADi's ``casadi_interpn``, with the tables stored
    as ``float`` in both precisions (they hold float values, :data:`TABLE_DTYPE`)."""
    G, m = runtime.rho_grid.size, _packed(runtime).shape[1]
    values = _packed(runtime).ravel()
    if not np.array_equal(values.astype(TABLE_DTYPE).astype(float), values):
        raise ValueError("LPV tables must hold float32 values for the table kernel")
    grid = ", ".join(f"@LIT@({float(g)!r})" for g in runtime.rho_grid)
    rows = ",\n  ".join(", ".join(_float_literal(v) for v in values[i:i + 6]) for i in range(0, values.size, 6))
    if runtime.mirror is not None:
        pattern = _mirror_pattern(runtime)
        flips = [i for i in range(m) if pattern[i] < 0]
        flip_list = ", ".join(str(i) for i in flips)
        schedule = "x = @MATH@(fmin)(@MATH@(fmax)(@MATH@(fabs)(rho), lpv_grid[0]), lpv_grid[LPV_G - 1]);"
        mirror = f"""  {{
    static const int flips[{len(flips)}] = {{{flip_list}}};
    @real@ sgn = @LIT@(1.0) - @LIT@(2.0) * (rho < @LIT@(0.0) ? @LIT@(1.0) : @LIT@(0.0));
    for (i = 0; i < {len(flips)}; ++i) out[flips[i]] = out[flips[i]] * sgn;
  }}"""
    else:
        schedule = "x = @MATH@(fmin)(@MATH@(fmax)(rho, lpv_grid[0]), lpv_grid[LPV_G - 1]);"
        mirror = ""
    src = f"""
/* LPV table look-up (studio.controllers.lpv.table_function): {G} grid points, {m} entries each. */
#define LPV_G {G}
#define LPV_M {m}
static const @real@ lpv_grid[LPV_G] = {{{grid}}};
static const float lpv_table[LPV_G * LPV_M] = {{
  {rows}}};

/* casadi_low, binary search */
static int lpv_low(@real@ x) {{
  int start, stop, pivot;
  if (LPV_G < 2 || x < lpv_grid[1]) return 0;
  if (x > lpv_grid[LPV_G - 1]) return LPV_G - 2;
  start = 0;
  stop = LPV_G - 1;
  while (1) {{
    pivot = (stop + start) / 2;
    if (x < lpv_grid[pivot]) {{
      if (pivot == stop) return pivot;
      stop = pivot;
    }} else {{
      if (pivot == start) return pivot;
      start = pivot;
    }}
  }}
}}

int @fn@(const @real@** arg, @real@** res, int* iw, @real@* w, int mem) {{
  @real@* out = res[0];
  @real@ rho, x, alpha, c0;
  const float* v0;
  const float* v1;
  int j, i;
  (void)iw;
  (void)w;
  (void)mem;
  if (out == 0) return 0;
  rho = arg[0] ? arg[0][{RHO}] : @LIT@(0.0);
  {schedule}
  j = lpv_low(x);
  alpha = (x - lpv_grid[j]) / (lpv_grid[j + 1] - lpv_grid[j]);
  c0 = @LIT@(1.0) - alpha;
  v0 = lpv_table + j * LPV_M;
  v1 = v0 + LPV_M;
  for (i = 0; i < LPV_M; ++i) out[i] = c0 * (@real@)v0[i] + alpha * (@real@)v1[i];
{mirror}
  return 0;
}}
#undef LPV_G
#undef LPV_M
"""
    return {"source": src, "sz_iw": 0, "sz_w": 0}


def _float_literal(v: float) -> str:
    text = str(TABLE_DTYPE(v))
    if "e" not in text and "." not in text and "n" not in text:
        text += ".0"
    return text + "f"


def step_function(runtime: LPVRuntime, name: str = "lpv_step") -> ca.Function:
    """``(xc, [a_top, rho]) -> (xc_next, v)``: schedule, output, saturation, zero-velocity rule,
    anti-windup (:func:`update_function` of :func:`table_function`, inlined); its inputs are the
    absolute top-floor acceleration (m/s^2) and the measured damper velocity (m/s)."""
    xc = ca.SX.sym("xc", runtime.n_states)
    meas = ca.SX.sym("meas", runtime.n_inputs)
    x_next, v = update_function(runtime)(xc, meas, table_function(runtime)(meas))
    return ca.Function(name, [xc, meas], [x_next, v], ["xc", "meas"], ["xc_next", "v"])


class LPVController(CasadiController):
    """The gain-scheduled LPV controller as a compiled-simulator controller.

    ``inputs``: the names of its two measurements, the absolute top-floor acceleration and the
    damper velocity (default: the paper's); ``measurements``: the problem's measurement names;
    ``design_verified``: whether its design earned the rate-bounded certificate (``lpv_paper``
    runs without it, for comparison; the case rows say so)."""

    def __init__(self, runtime: LPVRuntime, name: str = "lpv", inputs=None, measurements=None,
                 design_verified: bool = True):
        if inputs is None:
            inputs = PAPER_INPUTS + ((PAPER_DISP,) if runtime.n_inputs > N_INPUTS else ())
        self.runtime = runtime
        self.design_verified = bool(design_verified)
        super().__init__(name, step_function(runtime, f"{name}_step"), np.zeros(runtime.n_states), inputs=inputs,
                         measurements=measurements if measurements is not None else MEASUREMENT_NAMES)
        values = _packed(runtime)
        kernel = table_kernel(runtime) if np.array_equal(values.astype(TABLE_DTYPE).astype(float), values) else None
        #: the step for studio.codegen: the table look-up (loop C with float tables), then the update
        self.codegen_pieces = (
            (table_function(runtime), ("meas",), ("tables",), "tables", kernel),
            (update_function(runtime), ("controller", "meas", "tables"), ("controller_next", "v"), "update", None))

    @property
    def scheduling(self) -> dict:
        """What the design assumed of its scheduling parameter: the measurement it is
        (``channel``, an index into the problem's measurements ``self.measurements``, and its
        name ``channel_name``), its range ``rho_max`` (m/s) and ``rate_bound`` (m/s^2); the case
        runner checks a run against them."""
        name = self.inputs[RHO] if self.inputs is not None else MEASUREMENT_NAMES[-1]
        return {"channel": list(self.measurements).index(name), "channel_name": name,
                "rho_max": float(np.max(np.abs(self.runtime.rho_grid))), "rate_bound": self.runtime.rate_bound}


def interpolation_error(design, runtime: LPVRuntime, factor: int = 10) -> dict:
    """Largest relative error of the interpolated discrete matrices against the exact
    discretisation (in the tables' coordinates), on a grid ``factor`` times denser than the
    runtime's; with a mirror symmetry on both signs of rho."""
    g = runtime.rho_grid
    # every interval but the one straddling the jump at rho = 0 (it holds both one-sided limits)
    rho = np.concatenate([np.linspace(a, b, factor, endpoint=False) for a, b in zip(g[:-1], g[1:])
                          if not (a < 0 < b)] + [g[-1:]])
    if runtime.mirror is not None:
        rho = np.concatenate([-rho[::-1], rho])
    T = runtime.transform if runtime.transform is not None else np.eye(runtime.n_states)
    Ti = np.linalg.inv(T)
    worst, where = 0.0, float(rho[0])
    for r in rho:
        Ad, Bd, Cd, Dd = _discrete(design, float(r), runtime.dt)
        exact = (Ti @ Ad @ T, Ti @ Bd, Cd @ T, Dd)
        approx = [np.asarray(m) for m in interpolated(runtime, float(r))[:4]]
        err = relative_error(approx, exact)
        if err > worst:
            worst, where = err, float(r)
    return {"max_relative_error": worst, "at_rho": where, "check_points": int(rho.size)}


# -- design cache and registry ------------------------------------------------------------------
_DESIGNS: dict[str, object] = {}


def load_design(path: str | Path):
    from studio.synthesis import LPVDesign

    return LPVDesign.load(Path(path))  # a missing or malformed file raises StudioInputError


def default_design(problem, name: str = "lpv"):
    """The problem's named LPV design (``lpv``: its ``[design.lpv]``, the studio's procedure;
    ``lpv_paper``: the paper's literal procedure, :meth:`studio.settings.LPVSettings.paper`),
    cached per problem in memory and on disk (:mod:`studio.controllers.design_cache`; only
    verified designs are stored on disk)."""
    from studio.controllers.design_cache import lpv_design

    key = (name, problem.fingerprint())
    if key not in _DESIGNS:
        own = problem.design.lpv
        named = own.named(name)
        changed = {f: getattr(named, f) for f in own.__dataclass_fields__ if getattr(named, f) != getattr(own, f)}
        _DESIGNS[key] = lpv_design(problem, **changed)[0]
    return _DESIGNS[key]


def required_inputs(problem, who: str = "lpv", displacement: bool = False) -> tuple[str, ...]:
    """The names of the LPV controller's measurements in ``problem``
    (:meth:`studio.problem.Problem.lpv_inputs`)."""
    return problem.lpv_inputs(who, displacement)


_RUNTIMES: dict[tuple, tuple] = {}


def controller_for(problem, design=None, antiwindup: bool = True, name: str = "lpv", design_name: str = "lpv",
                   allow_uncertified: bool = False) -> LPVController:
    """The runtime controller of ``design`` (default: the problem's named design ``design_name``).

    A design must be verified; ``allow_uncertified`` (the paper's literal design, run for
    comparison) accepts one whose rate-bounded certificate fails as long as every frozen loop
    (continuous and sampled) is stable within ``gamma``, and says so on stderr.
    """
    import sys

    design = design if design is not None else default_design(problem, design_name)
    inputs = required_inputs(problem, name, displacement=getattr(design, "measurement", (0.0, 0.0))[0] != 0.0)
    v = design.verification
    verified = bool(getattr(v, "verified", False))
    if not verified:
        if not (allow_uncertified and getattr(v, "frozen_ok", False)):
            raise StudioInputError("the LPV design is not verified: refusing to run it")
        print(f"{name}: running an uncertified design for comparison ({'; '.join(v.messages)})", file=sys.stderr)
    key = (id(design), problem.sensors.dt, problem.damper.v_max, antiwindup)
    if key not in _RUNTIMES or _RUNTIMES[key][0] is not design:  # building the error-bounded grid takes seconds
        _RUNTIMES[key] = (design, runtime_from_design(design, problem.sensors.dt, problem.damper.v_max,
                                                      antiwindup=antiwindup))
    return LPVController(_RUNTIMES[key][1], name, inputs=inputs, measurements=problem.sensors.measurement_names,
                         design_verified=verified)


def from_spec(problem, arg: str | None) -> LPVController:
    """``lpv[:FILE]``: the problem's default design, or the design saved in ``FILE``."""
    return controller_for(problem, load_design(arg) if arg else None)


def from_spec_no_aw(problem, arg: str | None) -> LPVController:
    """``lpv_no_aw[:FILE]``: the same without anti-windup."""
    return controller_for(problem, load_design(arg) if arg else None, antiwindup=False, name="lpv_no_aw")


def from_spec_paper(problem, arg: str | None) -> LPVController:
    """``lpv_paper``: the paper's literal procedure (uncertified: run for comparison only)."""
    if arg:
        raise StudioInputError(f"controller 'lpv_paper' takes no argument, got {arg!r} (its designs cannot be saved: "
                               "they do not earn the certificate)")
    return controller_for(problem, name="lpv_paper", design_name="lpv_paper", allow_uncertified=True)
