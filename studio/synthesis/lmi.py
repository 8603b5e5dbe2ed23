"""The eliminated (projection-lemma) H-infinity LMIs over a parameter grid.

Decision variables: ``X`` (constant), ``Y(rho) = sum_k f_k(rho) Y_k`` and the bounds. For each
grid point ``rho_i`` and each rate vertex ``rho' = +-nu`` (only one when ``Y`` is constant):

    N_Y^T [ A Y + Y A^T - Y'   B1     Y C1^T ] N_Y < 0,     N_Y = null [B2^T  0  D12^T]
          [ B1^T             -Gw     D11^T  ]
          [ C1 Y             D11     -Gz    ]

    N_X^T [ X A + A^T X   X B1    C1^T  ] N_X < 0,          N_X = blockdiag(null [C2  D21], I)
          [ B1^T X        -Gw     D11^T ]
          [ C1            D11     -Gz   ]

    [ X  I ; I  Y(rho_i) ] > 0,

with ``Y' = rho' sum_k f_k'(rho) Y_k``. ``Gw = gamma I, Gz = gamma I`` for minimising the
H-infinity bound ``gamma``; for the second objective ``Gw = I`` and ``Gz`` is block diagonal
with one variable ``g_j`` per output group: then the LMIs state
``|| diag(g_j^-1/2) T_zw || < 1``, i.e. the bound ``sqrt(g_j)`` on each group at once, and they
stay affine in every ``g_j``. The controller variables ``A^, B^, C^, DK`` are eliminated; they
are rebuilt explicitly afterwards (:mod:`studio.synthesis.reconstruct`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import null_space

from studio.errors import StudioInputError
from studio.synthesis.sdp import (
    Affine,
    LMIProblem,
    ScalarVar,
    SymVar,
    sym_plain,
    sym_term,
)


@dataclass(frozen=True)
class Basis:
    """Basis functions of ``Y(rho)``: values ``f(rho) -> (K,)`` and derivatives ``df(rho) -> (K,)``.

    ``kinks`` lists parameter values where a basis function is not differentiable (``|rho|`` at
    0); there :meth:`derivatives` returns both one-sided derivatives, and the rate LMIs are
    imposed for each. ``pieces`` are the intervals on which every basis function is affine
    (``None`` if not piecewise affine): the coupling ``[X I; I Y] > 0`` then needs checking only
    at their ends.
    """

    name: str
    f: Callable[[float], np.ndarray]
    df: Callable[[float], np.ndarray]
    kinks: tuple = ()
    piecewise_affine: bool = True

    @property
    def size(self) -> int:
        return int(np.size(self.f(0.0)))

    def derivatives(self, rho: float) -> list[np.ndarray]:
        if any(abs(rho - k) < 1e-12 for k in self.kinks):
            h = 1e-7
            return [self.df(rho - h), self.df(rho + h)]
        return [self.df(rho)]


def basis(name: str, rho_max: float = 1.0) -> Basis:
    """Basis of ``Y(rho)`` by name (``rho`` normalised by ``rho_max``, which keeps the ``Y_k`` of
    comparable size):

    * ``constant``: ``Y`` constant;
    * ``affine``: the paper's ``Y0 + rho Y1``;
    * ``abs``: ``Y0 + rho Y1 + |rho| Y2``, piecewise affine with a kink at 0;
    * ``quadratic``: ``Y0 + rho Y1 + rho^2 Y2``.
    """
    s = float(rho_max)
    if name == "constant":
        return Basis(name, lambda r: np.array([1.0]), lambda r: np.array([0.0]))
    if name == "affine":
        return Basis(name, lambda r: np.array([1.0, r / s]), lambda r: np.array([0.0, 1.0 / s]))
    if name == "abs":
        return Basis(name, lambda r: np.array([1.0, r / s, abs(r) / s]),
                     lambda r: np.array([0.0, 1.0 / s, np.sign(r) / s]), kinks=(0.0,))
    if name == "quadratic":
        return Basis(name, lambda r: np.array([1.0, r / s, (r / s) ** 2]),
                     lambda r: np.array([0.0, 1.0 / s, 2 * r / s ** 2]), piecewise_affine=False)
    raise StudioInputError(f"unknown Y(rho) basis {name!r}; known: {', '.join(BASES)}")


BASES = ("affine", "abs", "constant", "quadratic")


@dataclass
class Handles:
    """Variables of an eliminated problem.

    ``gains[j]`` holds the bound variables of output group ``j`` (mode ``"groups"``): one
    variable common to the grid, or one per grid point for a point-wise group. In mode
    ``"gamma"`` there is a single group with the single variable ``gamma``.
    """

    X: SymVar
    Y: list[SymVar]
    gains: list[list[ScalarVar]]
    mode: str
    basis: Basis
    rhos: np.ndarray
    rate_bound: float
    level: ScalarVar | None = None
    lmi_kinds: list = field(default_factory=list)

    def Y_at(self, x: np.ndarray, rho: float) -> np.ndarray:
        f = self.basis.f(rho)
        return sum(fk * Yk.value(x) for fk, Yk in zip(f, self.Y))

    def dY_at(self, x: np.ndarray, rho: float) -> np.ndarray:
        df = self.basis.df(rho)
        return sum(dk * Yk.value(x) for dk, Yk in zip(df, self.Y))

    def gain_values(self, x: np.ndarray, i: int) -> list[float]:
        """Bound variables of each group at grid point ``i``."""
        return [g[i].value(x) if len(g) > 1 else g[0].value(x) for g in self.gains]


def bound_matrices(gp, mode: str, values) -> tuple[np.ndarray, np.ndarray]:
    """``(Gw, Gz)`` from the bound values: ``[gamma]`` (mode ``"gamma"``) or one ``g`` per group."""
    if mode == "gamma":
        return values[0] * np.eye(gp.nw), values[0] * np.eye(gp.nz)
    gz = np.zeros(gp.nz)
    for g, rows in zip(values, gp.z_groups):
        gz[rows] = g
    return np.eye(gp.nw), np.diag(gz)


def _gain_affine(gp, mode, gvars, Ew, Ez, m) -> Affine:
    """``-blockdiag(0, Gw, Gz)`` as an affine expression of the bound variables ``gvars``."""
    F = Affine(np.zeros((m, m)))
    if mode == "gamma":
        F.add(gvars[0], -(Ew.T @ Ew + Ez.T @ Ez)[None])
    else:
        F.const -= Ew.T @ Ew
        for g, rows in zip(gvars, gp.z_groups):
            Eg = Ez[rows]
            F.add(g, -(Eg.T @ Eg)[None])
    return F


def _plus(F: Affine, G: Affine) -> Affine:
    F.const = F.const + G.const
    for v, c in G.coef.items():
        F.add(v, c)
    return F


def default_coupling_points(bas: Basis, rhos) -> set:
    """Grid indices where ``[X I; I Y] > 0`` and the bound on ``Y`` are imposed: the ends of
    the affine pieces of ``Y(rho)`` if it is piecewise affine (then these constraints are affine
    on each piece and hold everywhere once they hold at its ends), every point otherwise."""
    rhos = np.asarray(rhos, dtype=float)
    if not bas.piecewise_affine:
        return set(range(rhos.size))
    pts = {int(np.argmin(rhos)), int(np.argmax(rhos))}
    for k in bas.kinks:
        if rhos.min() < k < rhos.max():
            j = int(np.argmin(np.abs(rhos - k)))
            if abs(rhos[j] - k) > 1e-12:
                raise StudioInputError(f"the design grid must contain the kink rho = {k} of the {bas.name!r} basis")
            pts.add(j)
    return pts


def build(plants, rhos, bas: Basis, rate_bound: float, mode: str = "gamma", margin: float = 1e-7,
          coupling_margin: float = 1e-7, bound: float = 1e4, normalise: bool = True,
          masks: dict | None = None, coupling_points=None, pointwise=(), coupling_alpha: float = 1.0,
          ) -> tuple[LMIProblem, Handles]:
    """Assemble the eliminated LMIs for generalised plants ``plants[i]`` at ``rhos[i]``.

    Parameters
    ----------
    plants, rhos : sequences
        Generalised plants (scaled) and their parameter values.
    bas : Basis
        Basis of ``Y(rho)``.
    rate_bound : float
        ``|rho'| <= rate_bound``; the Y-side LMI is imposed at both rate vertices.
    mode : {"gamma", "groups"}
        One bound for all outputs, or one bound variable per output group (``Gw = I``).
    margin, coupling_margin : float
        Strictness margins (relative, after normalisation).
    bound : float, "variable" or None
        ``X <= bound I`` and ``Y(rho) <= bound I``; ``"variable"`` makes the bound a decision
        variable (``Handles.level``), the objective of the conditioning stage.
    masks : dict, optional
        ``{"X": mask, "Y": [mask_k, ...]}`` structure of the variables (see :mod:`studio.synthesis.lpv`).
    coupling_points : sequence of int, optional
        Grid indices at which ``[X I; I Y] > 0`` and ``Y <= bound I`` are imposed. Default: the
        two ends for an affine or constant basis (these constraints are then affine in ``rho``
        and hold on the whole interval once they hold at its ends), every point otherwise.
    pointwise : sequence of int
        Output groups (mode ``"groups"``) that get one bound variable per grid point.
    coupling_alpha : float
        ``[X, alpha I; alpha I, Y] > 0`` instead of ``[X I; I Y] > 0``: with ``alpha > 1`` the
        eigenvalues of ``X Y`` stay above ``alpha^2``, so ``I - X Y`` (the reconstruction's
        ``M^T``) stays away from singular.
    """
    gp0 = plants[0]
    n, nw, nz = gp0.n, gp0.nw, gp0.nz
    masks = masks or {}
    prob = LMIProblem()
    X = prob.symmetric(n, "X", masks.get("X"))
    ymasks = masks.get("Y") or [None] * bas.size
    Ys = [prob.symmetric(n, f"Y{k}", ymasks[k]) for k in range(bas.size)]
    npts = len(rhos)
    level = prob.scalar("level") if isinstance(bound, str) else None
    if isinstance(bound, str) and bound != "variable":
        raise StudioInputError(f"unknown variable bound {bound!r}")
    if mode == "gamma":
        gains = [[prob.scalar("gamma")]]
    elif mode == "groups":
        gains = []
        for j in range(len(gp0.z_groups)):
            if j in pointwise:
                gains.append([prob.scalar(f"g{j}_{i}") for i in range(npts)])
            else:
                gains.append([prob.scalar(f"g{j}")])
    else:
        raise StudioInputError(f"unknown LMI bound mode {mode!r}")
    m = n + nw + nz
    Ex = np.zeros((n, m)); Ex[:, :n] = np.eye(n)
    Ew = np.zeros((nw, m)); Ew[:, n:n + nw] = np.eye(nw)
    Ez = np.zeros((nz, m)); Ez[:, n + nw:] = np.eye(nz)
    varying_Y = bas.size > 1 and rate_bound > 0
    I_n = np.eye(n)
    rhos = np.asarray(rhos, dtype=float)
    if coupling_points is None:
        coupling_points = default_coupling_points(bas, rhos)
    coupling_points = {int(i) for i in coupling_points}
    kinds: list[tuple[str, int]] = []  # (kind, grid index) of every LMI, in order

    def add(F, mg):
        F.coef = {v: c for v, c in F.coef.items() if c.size}  # variables with no free entries
        if normalise:
            sc = max(np.abs(F.const).max(), max(np.abs(c).max() for c in F.coef.values()))
            F.const = F.const / sc
            F.coef = {v: c / sc for v, c in F.coef.items()}
        prob.add_lmi(F, mg)

    for i, (gp, rho) in enumerate(zip(plants, rhos)):
        A, B1, B2, C1, D11, D12, C2, D21, _ = gp.matrices()
        gvars = [g[i] if len(g) > 1 else g[0] for g in gains]
        gain_aff = _gain_affine(gp, mode, gvars, Ew, Ez, m)
        # X side
        Nc = null_space(np.hstack([C2, D21]))
        NX = np.zeros((m, Nc.shape[1] + nz))
        NX[:n + nw, :Nc.shape[1]] = Nc
        NX[n + nw:, Nc.shape[1]:] = np.eye(nz)
        const = np.zeros((m, m))
        const[n + nw:, :n] = C1; const[:n, n + nw:] = C1.T
        const[n + nw:, n:n + nw] = D11; const[n:n + nw, n + nw:] = D11.T
        F = Affine(NX.T @ const @ NX)
        F.add(X, sym_term(X, NX.T @ Ex.T, np.hstack([A, B1, np.zeros((n, nz))]) @ NX))
        kinds.append(("x", i))
        add(_plus(F, gain_aff.congruence(NX)), margin)
        # Y side, at each rate vertex
        NY = null_space(np.hstack([B2.T, np.zeros((B2.shape[1], nw)), D12.T]))
        constY = np.zeros((m, m))
        constY[:n, n:n + nw] = B1; constY[n:n + nw, :n] = B1.T
        constY[n + nw:, n:n + nw] = D11; constY[n:n + nw, n + nw:] = D11.T
        Lbase = np.vstack([A, np.zeros((nw, n)), C1])
        fk = bas.f(rho)
        gY = gain_aff.congruence(NY)
        rate_cases = [(rd, dfk) for dfk in bas.derivatives(rho) for rd in (-rate_bound, rate_bound)] \
            if varying_Y else [(0.0, np.zeros(bas.size))]
        for rd, dfk in rate_cases:
            F = Affine(NY.T @ constY @ NY)
            for Yk, f, df in zip(Ys, fk, dfk):
                L = f * Lbase - 0.5 * rd * df * Ex.T
                if np.any(L):
                    F.add(Yk, sym_term(Yk, NY.T @ L, Ex @ NY))
            kinds.append(("y", i))
            add(_plus(F, Affine(gY.const.copy(), dict(gY.coef))), margin)
        if i not in coupling_points:
            continue
        # coupling [X I; I Y] > coupling_margin I, written as -[X I; I Y] <= -margin I
        E1 = np.vstack([I_n, np.zeros((n, n))])
        E2 = np.vstack([np.zeros((n, n)), I_n])
        Fc = Affine(-coupling_alpha * np.block([[np.zeros((n, n)), I_n], [I_n, np.zeros((n, n))]]))
        Fc.add(X, -sym_plain(X, E1))
        for Yk, f in zip(Ys, fk):
            if f != 0:
                Fc.add(Yk, -f * sym_plain(Yk, E2))
        kinds.append(("coupling", i))
        prob.add_lmi(Fc, coupling_margin)
        if bound is not None:
            Fb = _upper_bound(bound, level, n)
            for Yk, f in zip(Ys, fk):
                if f != 0:
                    Fb.add(Yk, f * sym_plain(Yk, I_n))
            kinds.append(("bound", i))
            prob.add_lmi(Fb, 0.0)
    if bound is not None:
        Fb = _upper_bound(bound, level, n)
        Fb.add(X, sym_plain(X, I_n))
        kinds.append(("bound", -1))
        prob.add_lmi(Fb, 0.0)
    return prob, Handles(X, Ys, gains, mode, bas, rhos, float(rate_bound), level, kinds)


def _upper_bound(bound, level, n) -> Affine:
    """``-bound I`` (constant) or ``-level I`` (variable), to which ``X`` or ``Y`` is added."""
    if level is None:
        return Affine(-float(bound) * np.eye(n))
    return Affine(np.zeros((n, n)), {level: -np.eye(n)[None]})
