"""Verification of a designed LPV controller that its scaling cannot fool.

On a check grid of ``density`` points per design-grid interval, refined geometrically on both
sides of the kink at ``rho = 0`` (down to a thousandth of the first interval, and the one-sided
limits ``+-1e-9``), :func:`verify_design` checks

1. **the closed-loop parameter-dependent bounded-real inequality** with the synthesised Lyapunov
   matrix ``P(rho) = [[X, I], [I, (X - Y(rho)^-1)^-1]]`` (both rate vertices, both sides of the
   kink), after the congruence ``diag(P^-1/2, Gw^-1/2, Gz^-1/2)`` that normalises ``P`` and the
   bounds: the test ``lambda_max(L) <= -lmi_tol ||L||`` is then independent of the state
   coordinates and of the sizes of ``X`` and ``Y``; ``P`` itself must be positive definite
   relative to its size;
2. **the synthesis LMIs in their own variables** (the projected ``X``- and ``Y``-side LMIs at the
   bounds the controller is rebuilt at, and ``[X I; I Y] > 0``), each as ``lambda_max / ||.||``;
3. **the certified rate bound**: the largest ``nu`` with 1. holding for ``|rho'| <= nu`` at every
   check point (bisection; ``L`` is affine in ``rho'``), and the same for the ``Y``-side LMI;
4. **frozen norms**: closed-loop stability and the H-infinity norm of the paper's channel (its own
   ``W_u``) with the design's loop model, which must not exceed ``gamma``, and of the modal group,
   which must not exceed its point-wise bound;
5. **the sampled loop**: the frozen plant under zero-order hold, the runtime's discrete sensor
   filter and the Tustin-discretised controller at 1/dt (:mod:`studio.synthesis.sampled`),
   stability and the norm of the paper's channel, reported beside the continuous one;
6. **the controller's fastest pole** against the design's limit (a fraction of Nyquist).

The design is *verified* when the certified rate bound reaches the requested one, every frozen
norm is at most its bound, ``P > 0``, and both the continuous and the sampled frozen loops are
stable. Otherwise the messages say what failed and the figures what is certified. The status
also records which SDP solver produced each stage of the design, at what tolerance, and whether
it was a fallback (SCS at a looser tolerance after a failed Clarabel solve): ``solvers`` and
``solver_notes``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import null_space

from studio.parallel import fork_map
from studio.synthesis import reconstruct as rc
from studio.synthesis.sampled import hinf_norm, sampled_closed_loop

#: Relative margin every LMI must show: ``lambda_max(L) <= -LMI_TOL ||L||``.
LMI_TOL = 1e-9
#: Relative tolerance of the frozen-norm comparisons (the norm computation is accurate to 1e-10).
NORM_TOL = 1e-6
#: Smallest ``lambda_min(P) / lambda_max(P)`` accepted as positive definite.
P_TOL = 1e-13
#: Kink refinement: points ``h 2^-k`` (k = 1..KINK_LEVELS) next to rho = 0, ``h`` the first interval.
KINK_LEVELS = 10
ONE_SIDED = 1e-9


@dataclass
class Verification:
    """Outcome of :func:`verify_design`; arrays are per check point ``rho``."""

    verified: bool
    rho: np.ndarray
    stable: np.ndarray
    max_real_pole: np.ndarray
    frozen_norms: np.ndarray
    modal_norms: np.ndarray | None
    modal_bounds: np.ndarray | None
    brl_max_eig: np.ndarray
    gamma: float
    worst_rho: float
    worst_frozen_norm: float
    worst_brl_eig: float
    design_grid_points: int
    density: int
    norm_tol: float
    lmi_tol: float
    messages: list[str] = field(default_factory=list)
    seconds: float = 0.0
    mirrored: bool = False
    sampled_stable: np.ndarray | None = None
    sampled_norms: np.ndarray | None = None
    sampled_worst_norm: float = float("nan")
    synthesis_max_eig: np.ndarray | None = None
    lyapunov_min_ratio: np.ndarray | None = None
    controller_max_pole: np.ndarray | None = None
    controller_max_pole_rad_s: float = float("nan")
    pole_limit_rad_s: float = float("nan")
    requested_rate_bound: float = 0.0
    certified_rate_bound: float = 0.0
    synthesis_rate_bound: float = 0.0
    rate_bound_cap: float = 0.0
    notes: list[str] = field(default_factory=list)
    #: per design stage: ``{"solver", "tol", "status", "fallback_from"}`` (see :func:`solver_provenance`)
    solvers: dict = field(default_factory=dict)
    solver_notes: list[str] = field(default_factory=list)

    @property
    def points(self) -> int:
        return int(self.rho.size)

    @property
    def frozen_ok(self) -> bool:
        """Every frozen loop (continuous and sampled) stable with its norm within ``gamma``: what
        is left of the guarantee when the rate-bounded certificate fails."""
        sampled = self.sampled_stable is None or bool(np.all(self.sampled_stable))
        return bool(np.all(self.stable) and sampled and self.worst_frozen_norm <= self.gamma * (1 + self.norm_tol))

    @property
    def meets_pole_limit(self) -> bool:
        return bool(self.controller_max_pole_rad_s <= self.pole_limit_rad_s)

    def summary(self) -> dict:
        """The scalar figures (the ``studio design lpv --json`` keys)."""
        return {"verified": self.verified, "worst_frozen_norm": self.worst_frozen_norm,
                "worst_rho": self.worst_rho, "sampled_worst_norm": self.sampled_worst_norm,
                "requested_rate_bound": self.requested_rate_bound,
                "certified_rate_bound": self.certified_rate_bound,
                "synthesis_rate_bound": self.synthesis_rate_bound,
                "controller_max_pole_rad_s": self.controller_max_pole_rad_s,
                "pole_limit_rad_s": self.pole_limit_rad_s, "meets_pole_limit": self.meets_pole_limit,
                "worst_brl_eig": self.worst_brl_eig, "verification_points": self.points,
                "verification_seconds": self.seconds, "verification_messages": list(self.messages),
                "verification_notes": list(self.notes), "solvers": dict(self.solvers),
                "solver_notes": list(self.solver_notes)}

    def to_dict(self) -> dict:
        return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in self.__dict__.items()}

    @classmethod
    def from_dict(cls, d: dict) -> Verification:
        arrays = ("rho", "stable", "max_real_pole", "frozen_norms", "modal_norms", "modal_bounds", "brl_max_eig",
                  "sampled_stable", "sampled_norms", "synthesis_max_eig", "lyapunov_min_ratio", "controller_max_pole")
        known = set(cls.__dataclass_fields__)
        kw = {k: v for k, v in d.items() if k in known}
        for k in arrays:
            if kw.get(k) is not None:
                kw[k] = np.asarray(kw[k], dtype=bool if k in ("stable", "sampled_stable") else float)
        return cls(**kw)


def solver_provenance(solver_stats: dict) -> tuple[dict, list[str]]:
    """Which solver answered each stage (``solver_stats`` of a design), at what tolerance, and a
    note for every stage that SCS answered after Clarabel failed."""
    solvers, notes = {}, []
    for phase, st in solver_stats.items():
        solvers[phase] = {k: st.get(k) for k in ("solver", "tol", "status", "fallback_from")}
        if st.get("fallback_from"):
            notes.append(f"{phase}: solved by {st.get('solver')} at tolerance {st.get('tol'):.3g} after "
                         f"{st['fallback_from']}")
    return solvers, notes


def check_grid(grid: np.ndarray, density: int) -> np.ndarray:
    """``density`` points per interval of ``grid`` plus the kink refinement at 0 (sorted, unique)."""
    grid = np.sort(np.asarray(grid, dtype=float))
    pts = [np.linspace(a, b, density, endpoint=False) for a, b in zip(grid[:-1], grid[1:])] + [grid[-1:]]
    rho = np.concatenate(pts)
    if grid.min() < 0 < grid.max() or np.any(grid == 0):
        h = np.abs(grid[grid != 0]).min()
        k = h * 2.0 ** -np.arange(1, KINK_LEVELS + 1)
        extra = np.concatenate([k, -k, [ONE_SIDED, -ONE_SIDED]])
        rho = np.concatenate([rho, extra[(extra >= grid.min()) & (extra <= grid.max())]])
    return np.unique(np.round(rho, 15))


def _normalised_brl(design, rho: float, K_scaled=None):
    """``(L0, L1)`` with the normalised bounded-real matrix ``L0 + rho' L1`` per side of a kink,
    and ``lambda_min(P) / lambda_max(P)``."""
    gps = design.scaled_at(rho)
    X, Y = design.X, design.Y_at(rho)
    AK, BK, CK, DK = K_scaled if K_scaled is not None else design.controller_matrices_scaled(rho)
    Acl, Bcl, Ccl, Dcl = gps.closed_loop(AK, BK, CK, DK)
    Gw, Gz = design.bounds_at(rho)
    out = []
    ratio = np.inf
    for dY in design.dY_sides(rho):
        P, dP = rc.closed_loop_lyapunov(X, Y, dY)
        lam, V = np.linalg.eigh(P)
        ratio = min(ratio, lam.min() / lam.max())
        if lam.min() <= 0:
            return None, ratio
        Pi = (V / np.sqrt(lam)) @ V.T  # P^-1/2
        gi = 1.0 / np.sqrt(np.concatenate([np.diag(Gw), np.diag(Gz)]))
        m, k = P.shape[0], gi.size
        T = np.zeros((m + k, m + k))
        T[:m, :m], T[m:, m:] = Pi, np.diag(gi)
        M0 = np.block([[Acl.T @ P + P @ Acl, P @ Bcl, Ccl.T], [Bcl.T @ P, -Gw, Dcl.T], [Ccl, Dcl, -Gz]])
        M1 = np.zeros_like(M0)
        M1[:m, :m] = dP
        L0, L1 = T @ M0 @ T, T @ M1 @ T
        out.append((0.5 * (L0 + L0.T), 0.5 * (L1 + L1.T)))
    return out, ratio


def _synthesis_lmis(design, rho: float):
    """The projected synthesis LMIs at ``rho`` in the solver's variables: the X-side matrix, the
    Y-side ``(L0, L1)`` per kink side (``L0 + rho' L1``) and ``[X I; I Y]``."""
    gp = design.scaled_at(rho)
    A, B1, B2, C1, D11, D12, C2, D21, _ = gp.matrices()
    n, nw, nz = gp.n, gp.nw, gp.nz
    X, Y = design.X, design.Y_at(rho)
    Gw, Gz = design.bounds_at(rho)
    Nc = null_space(np.hstack([C2, D21]))
    NX = np.zeros((n + nw + nz, Nc.shape[1] + nz))
    NX[:n + nw, :Nc.shape[1]] = Nc
    NX[n + nw:, Nc.shape[1]:] = np.eye(nz)
    Mx = np.block([[X @ A + A.T @ X, X @ B1, C1.T], [B1.T @ X, -Gw, D11.T], [C1, D11, -Gz]])
    LX = NX.T @ Mx @ NX
    NY = null_space(np.hstack([B2.T, np.zeros((B2.shape[1], nw)), D12.T]))
    My = np.block([[A @ Y + Y @ A.T, B1, Y @ C1.T], [B1.T, -Gw, D11.T], [C1 @ Y, D11, -Gz]])
    sides = []
    for dY in design.dY_sides(rho):
        M1 = np.zeros_like(My)
        M1[:n, :n] = -dY
        sides.append((NY.T @ My @ NY, NY.T @ M1 @ NY))
    coupling = np.block([[X, np.eye(n)], [np.eye(n), Y]])
    return 0.5 * (LX + LX.T), [(0.5 * (a + a.T), 0.5 * (b + b.T)) for a, b in sides], coupling


def _worst_relative(stack: np.ndarray) -> float:
    """``max lambda_max(L) / ||L||`` over a stack of symmetric matrices."""
    lam = np.linalg.eigvalsh(stack)
    return float(np.max(lam[:, -1] / np.max(np.abs(lam), axis=1)))


def _worst_over_sides(sides, nu: float) -> float:
    """:func:`_worst_relative` of ``L0 +- nu L1`` over the ``(L0, L1)`` pairs ``sides`` (the
    inequality at both rate vertices, on every kink side; ``-inf`` for no pair)."""
    return max((_worst_relative(np.stack([a + nu * b, a - nu * b])) for a, b in sides), default=-np.inf)


def _certified_rate(L0: np.ndarray, L1: np.ndarray, requested: float, cap: float, tol: float) -> float:
    """Largest ``nu`` in ``[0, cap]`` with ``L0 +- nu L1`` negative (relative ``tol``) for every
    matrix of the stacks, by bisection (the set of such ``nu`` is an interval containing 0 when
    it is not empty: ``L`` is affine in ``nu``)."""
    def ok(nu):
        return _worst_relative(np.concatenate([L0 + nu * L1, L0 - nu * L1])) <= -tol

    if L0.shape[0] == 0 or not ok(0.0):
        return 0.0
    if ok(cap):
        return float(cap)
    lo, hi = 0.0, cap
    if ok(requested):
        lo = requested
    else:
        hi = requested
    while hi - lo > 1e-4 * max(hi, 1e-3):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return float(lo)


@dataclass(frozen=True)
class _PointContext:
    """What every check point needs besides the design."""

    raw: object  # PlantFamily of the raw plant (for the sampled loop)
    dt: float
    filt: tuple
    paper_rows: list
    modal_rows: list
    has_modal: bool
    sampled: bool
    requested: float


@dataclass
class _PointCheck:
    """The checks at one frozen ``rho`` (see :func:`_check_point`)."""

    kpole: float = 0.0
    max_re: float = np.inf
    stable: bool = False
    norm: float = np.inf
    modal: float = np.inf
    mbound: float = np.nan
    s_stable: bool = False
    s_norm: float = np.inf
    pratio: float = 0.0
    brl: float = np.inf
    synth: float = np.inf
    #: ``(L0, L1)`` of the normalised bounded-real inequality per kink side (empty: P not > 0)
    brl_sides: list = field(default_factory=list)
    #: ``(L0, L1)`` of the Y-side synthesis LMI per kink side
    y_sides: list = field(default_factory=list)


def _check_point(design, r: float, ctx: _PointContext) -> _PointCheck:
    """Items 1, 2, 4, 5 and 6 of the module docstring at one frozen ``rho = r``."""
    pc = _PointCheck()
    Ks = design.controller_matrices_scaled(r)
    K = design.scaling.controller_to_physical(*Ks)
    pc.kpole = float(np.abs(np.linalg.eigvals(K[0])).max()) if K[0].size else 0.0
    Acl, Bcl, Ccl, Dcl = design.analysis_family.at(r).closed_loop(*K)
    pc.max_re = float(np.linalg.eigvals(Acl).real.max())
    pc.stable = pc.max_re < 0
    rows = ctx.paper_rows
    if pc.stable:
        pc.norm = hinf_norm(Acl, Bcl[:, [0]], Ccl[rows], Dcl[np.ix_(rows, [0])])
    if ctx.has_modal:
        A2, B2_, C2_, D2_ = design.plant_at(r).closed_loop(*K)
        pc.modal = hinf_norm(A2, B2_, C2_[ctx.modal_rows], D2_[ctx.modal_rows])
        Gw, Gz = design.bounds_at(r)
        pc.mbound = float(np.sqrt(Gz[ctx.modal_rows[0], ctx.modal_rows[0]] * Gw[0, 0]))
    if ctx.sampled:
        Ad, Bd, Cd, Dd = sampled_closed_loop(ctx.raw.at(r), K, ctx.dt, ctx.filt)
        pc.s_stable = bool(np.abs(np.linalg.eigvals(Ad)).max() < 1.0)
        if pc.s_stable:
            pc.s_norm = hinf_norm(Ad, Bd, Cd[rows], Dd[rows], discrete=True)
    cases, pc.pratio = _normalised_brl(design, r, Ks)
    LX, ysides, coupling = _synthesis_lmis(design, r)
    lc = np.linalg.eigvalsh(coupling)
    nu = ctx.requested
    worst_s = max(_worst_relative(LX[None]), -lc.min() / np.abs(lc).max(), _worst_over_sides(ysides, nu))
    pc.synth, pc.y_sides = float(worst_s), list(ysides)
    if cases is not None:
        pc.brl = _worst_over_sides(cases, nu)
        pc.brl_sides = list(cases)
    return pc


def verify_design(design, density: int = 10, norm_tol: float = NORM_TOL, lmi_tol: float = LMI_TOL,
                  use_symmetry: bool | None = None, sampled: bool = True,
                  workers: int | None = None) -> Verification:
    """Verify ``design`` (an :class:`studio.synthesis.lpv.LPVDesign`) as the module docstring says.

    ``use_symmetry`` (default: ``design.symmetric``) evaluates only ``rho >= 0`` and mirrors:
    for a mirror-symmetric design the frozen closed loop at ``-rho`` is a state-space
    transformation of the one at ``rho``, and the LMI at ``(-rho, rho')`` that at ``(rho, -rho')``
    (``tests/test_synthesis_lpv.py`` checks the equality).

    The check points are independent: ``workers`` (default :func:`studio.parallel.usable_workers`)
    splits them over forked copies of this process, with results equal to one worker's.
    """
    with single_threaded_blas():
        return _verify(design, density, norm_tol, lmi_tol, use_symmetry, sampled, workers)


def single_threaded_blas():
    """BLAS limited to one thread: these are thousands of small matrices, and on a shared machine
    OpenBLAS's threads cost up to 20x on them (``expm`` of a 12 x 12 matrix: 0.09 ms against 1.9 ms)."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(1, user_api="blas")


def _verify(design, density, norm_tol, lmi_tol, use_symmetry, sampled, workers) -> Verification:
    from studio.models.sensors import lowpass_ss
    from studio.synthesis.lpv import PlantFamily, analysis_weights

    t0 = time.perf_counter()
    density = max(int(density), 2)
    grid = np.asarray(design.grid, dtype=float)
    rho = check_grid(grid, density)
    n = rho.size
    if use_symmetry is None:
        use_symmetry = bool(getattr(design, "symmetric", False))
    mirror = {i: int(np.argmin(np.abs(rho + r))) for i, r in enumerate(rho) if r < 0} if use_symmetry else {}
    requested = float(design.rate_bound) if len(design.Y) > 1 else 0.0
    cap = max(4.0 * float(design.rate_bound), 20.0)
    dt = float(design.problem.sensors.dt)
    filt = lowpass_ss(design.problem.sensors.lowpass_hz, design.problem.sensors.sample_rate_hz)
    raw = PlantFamily(design.problem, analysis_weights(design.weights, design.base_weights), design.eps, None)
    gp_a = design.analysis_family.at(float(rho[0]))
    paper_rows = list(gp_a.z_groups[0])
    has_modal = design.modal_bounds is not None
    gp_d = design.plant_at(float(rho[0]))
    modal_rows = list(gp_d.z_groups[1]) if has_modal else []

    ctx = _PointContext(raw=raw, dt=dt, filt=filt, paper_rows=paper_rows, modal_rows=modal_rows,
                        has_modal=has_modal, sampled=sampled, requested=requested)
    own = [i for i in range(n) if i not in mirror]
    checks = dict(zip(own, fork_map(lambda i: _check_point(design, float(rho[i]), ctx), own, workers)))
    for i, j in mirror.items():
        checks[i] = checks[j]
    pts = [checks[i] for i in range(n)]
    stable = np.array([p.stable for p in pts], dtype=bool)
    max_re, norms, kpole = (np.array([getattr(p, k) for p in pts]) for k in ("max_re", "norm", "kpole"))
    brl, synth, pratio = (np.array([getattr(p, k) for p in pts]) for k in ("brl", "synth", "pratio"))
    s_stable = np.array([p.s_stable for p in pts], dtype=bool)
    s_norms = np.array([p.s_norm for p in pts])
    modal = np.array([p.modal for p in pts]) if has_modal else None
    mbounds = np.array([p.mbound for p in pts]) if has_modal else None
    L0s = [a for i in own for a, _ in checks[i].brl_sides]
    L1s = [b for i in own for _, b in checks[i].brl_sides]
    Y0s = [a for i in own for a, _ in checks[i].y_sides]
    Y1s = [b for i in own for _, b in checks[i].y_sides]

    positive = bool(np.all(pratio > P_TOL))
    if positive and L0s:
        certified = _certified_rate(np.stack(L0s), np.stack(L1s), requested, cap, lmi_tol)
    else:
        certified = 0.0
    synthesis_rate = _certified_rate(np.stack(Y0s), np.stack(Y1s), requested, cap, lmi_tol) if Y0s else 0.0
    if len(design.Y) <= 1 and certified > 0:
        certified = synthesis_rate = cap  # Y constant: no rate enters, any rate is certified

    gamma = float(design.gamma)
    messages, notes = [], []
    if not stable.all():
        bad = rho[~stable]
        messages.append(f"closed loop unstable at {bad.size} frozen points (e.g. rho = {bad[0]:+.4f} m/s)")
    if sampled and not s_stable.all():
        bad = rho[~s_stable]
        messages.append(f"sampled closed loop unstable at {bad.size} frozen points (e.g. rho = {bad[0]:+.4f} m/s)")
    over = norms > gamma * (1 + norm_tol)
    if over.any():
        messages.append(f"frozen H-inf norm above gamma = {gamma:.6g} at {over.sum()} points "
                        f"(max {norms.max():.6g} at rho = {rho[np.argmax(norms)]:+.4f} m/s)")
    if has_modal:
        mover = modal > mbounds * (1 + norm_tol)
        if mover.any():
            k = int(np.argmax(modal / mbounds))
            messages.append(f"modal-group norm above its bound at {mover.sum()} points "
                            f"(worst {modal[k]:.6g} > {mbounds[k]:.6g} at rho = {rho[k]:+.4f} m/s)")
    if not positive:
        k = int(np.argmin(pratio))
        messages.append(f"the Lyapunov matrix P is not positive definite relative to its size at rho = {rho[k]:+.4f} m/s "
                        f"(lambda_min/lambda_max = {pratio[k]:.3g})")
    if certified < requested:
        k = int(np.argmax(brl))
        messages.append(f"the bounded-real inequality certifies |rho'| <= {certified:.4g} m/s^2 only, not the requested "
                        f"{requested:g} (largest normalised eigenvalue {brl[k]:.3g} at rho = {rho[k]:+.4f} m/s)")
    if synth.max() > -lmi_tol:
        k = int(np.argmax(synth))
        notes.append(f"synthesis LMIs not strictly negative at {int((synth > -lmi_tol).sum())} points "
                     f"(worst normalised eigenvalue {synth[k]:.3g} at rho = {rho[k]:+.4f} m/s; "
                     f"they hold up to |rho'| <= {synthesis_rate:.4g} m/s^2)")
    s_worst = float(np.max(s_norms)) if sampled else float("nan")
    if sampled and s_worst > gamma * (1 + norm_tol):
        notes.append(f"the sampled loop's worst norm {s_worst:.6g} exceeds gamma = {gamma:.6g} "
                     f"(at rho = {rho[int(np.argmax(s_norms))]:+.4f} m/s)")
    max_pole = float(kpole.max())
    limit = float(getattr(design, "pole_limit_rad_s", np.inf))
    if max_pole > limit:
        notes.append(f"the controller's fastest pole, {max_pole:.4g} rad/s at rho = {rho[int(np.argmax(kpole))]:+.4f} "
                     f"m/s, exceeds the limit {limit:.4g} rad/s")
    k = int(np.argmax(norms))
    solvers, solver_notes = solver_provenance(getattr(design, "solver_stats", {}) or {})
    return Verification(verified=not messages, rho=rho, stable=stable, max_real_pole=max_re, frozen_norms=norms,
                        modal_norms=modal, modal_bounds=mbounds, brl_max_eig=brl, gamma=gamma,
                        worst_rho=float(rho[k]), worst_frozen_norm=float(norms[k]), worst_brl_eig=float(brl.max()),
                        design_grid_points=int(grid.size), density=density, norm_tol=norm_tol, lmi_tol=lmi_tol,
                        messages=messages, seconds=time.perf_counter() - t0, mirrored=bool(mirror),
                        sampled_stable=s_stable if sampled else None, sampled_norms=s_norms if sampled else None,
                        sampled_worst_norm=s_worst, synthesis_max_eig=synth, lyapunov_min_ratio=pratio,
                        controller_max_pole=kpole, controller_max_pole_rad_s=max_pole, pole_limit_rad_s=limit,
                        requested_rate_bound=float(design.rate_bound), certified_rate_bound=float(certified),
                        synthesis_rate_bound=float(synthesis_rate), rate_bound_cap=cap, notes=notes,
                        solvers=solvers, solver_notes=solver_notes)


def brl_eig(design, rho: float) -> float:
    """Largest normalised eigenvalue of the bounded-real inequality at ``rho`` (both rate
    vertices and kink sides); negative means the synthesised Lyapunov matrix certifies the bound."""
    cases, ratio = _normalised_brl(design, float(rho))
    if cases is None:
        return float("inf")
    return _worst_over_sides(cases, float(design.rate_bound))
