"""A-posteriori verification of a designed LPV controller.

On a grid at least ten times denser than the design grid (``density * (N - 1) + 1`` points over
``[-rho_max, rho_max]``, so every design point is on it and nine new points lie between each
pair):

1. frozen-rho closed-loop stability (eigenvalues of the physical closed loop);
2. frozen-rho H-infinity norm (python-control, ``control.norm(..., p="inf")``) of the paper's
   channel ``w -> [W_s y, -W_u u]`` (``w`` in m/s^2), which must not exceed ``gamma``, and of the
   modal-band channel, which must not exceed its (interpolated) point-wise bound;
3. the parameter-dependent bounded-real LMI with the synthesised closed-loop Lyapunov matrix
   ``P(rho) = [[X, I], [I, (X - Y(rho)^-1)^-1]]`` at both rate vertices,

    [ P' + Acl^T P + P Acl   P Bcl   Ccl^T ]
    [ Bcl^T P               -Gw      Dcl^T ]  < 0,   P' = (dP/drho) rho',   P > 0,
    [ Ccl                    Dcl    -Gz    ]

evaluated (not solved) in the solver's scaled coordinates, normalised by the norm of its data.
The design is *verified* when all three hold at every point of the dense grid (norms within
``norm_tol`` relative, the LMI's largest normalised eigenvalue below ``lmi_tol``). The status
also records which SDP solver produced each phase of the design, at what tolerance, and whether
it was a fallback (SCS at a looser tolerance after a failed Clarabel solve): ``solvers`` and
``solver_notes``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import control  # imported here, not per call: its import (matplotlib) takes most of a second
import numpy as np

from studio.synthesis import reconstruct as rc


@dataclass
class Verification:
    """Outcome of :func:`verify_design`; arrays are per point of the dense grid ``rho``."""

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
    #: per design phase: ``{"solver", "tol", "status", "fallback_from"}`` (see :func:`solver_provenance`)
    solvers: dict = field(default_factory=dict)
    solver_notes: list[str] = field(default_factory=list)

    @property
    def points(self) -> int:
        return int(self.rho.size)

    def to_dict(self) -> dict:
        out = {}
        for k, v in self.__dict__.items():
            out[k] = v.tolist() if isinstance(v, np.ndarray) else v
        return out

    @classmethod
    def from_dict(cls, d: dict) -> Verification:
        arrays = ("rho", "stable", "max_real_pole", "frozen_norms", "modal_norms", "modal_bounds", "brl_max_eig")
        kw = dict(d)
        for k in arrays:
            if kw.get(k) is not None:
                kw[k] = np.asarray(kw[k], dtype=bool if k == "stable" else float)
        return cls(**kw)


def solver_provenance(solver_stats: dict) -> tuple[dict, list[str]]:
    """Which solver answered each phase (``solver_stats`` of a design), at what tolerance, and a
    note for every phase that SCS answered after Clarabel failed."""
    solvers, notes = {}, []
    for phase, st in solver_stats.items():
        solvers[phase] = {k: st.get(k) for k in ("solver", "tol", "status", "fallback_from")}
        if st.get("fallback_from"):
            notes.append(f"{phase}: solved by {st.get('solver')} at tolerance {st.get('tol'):.3g} after "
                         f"{st['fallback_from']}")
    return solvers, notes


def _hinf(A, B, C, D) -> float:
    return float(control.norm(control.ss(A, B, C, D), p="inf", tol=1e-6))


def brl_eig(design, rho: float) -> float:
    """Largest normalised eigenvalue of the bounded-real LMI at ``rho`` over both rate vertices
    (and of ``-P``); negative means the synthesised Lyapunov matrix certifies the bound there."""
    gps = design.scaled_at(rho)
    X, Y = design.X, design.Y_at(rho)
    AK, BK, CK, DK = design.controller_matrices_scaled(rho)
    Acl, Bcl, Ccl, Dcl = gps.closed_loop(AK, BK, CK, DK)
    Gw, Gz = design.bounds_at(rho)
    nu = design.rate_bound if len(design.Y) > 1 else 0.0
    worst = -np.inf
    cases = []
    for dfk in design._basis.derivatives(rho):
        dY = sum(d * Yk for d, Yk in zip(dfk, design.Y))
        P, dP = rc.closed_loop_lyapunov(X, Y, dY)
        cases += [(P, rd * dP) for rd in ((-nu, nu) if nu > 0 else (0.0,))]
    scale = max(np.abs(P).max(), 1.0)
    lam_P = np.linalg.eigvalsh(P).min() / scale
    for P, Pdot in cases:
        H = Acl.T @ P + P @ Acl + Pdot
        M = np.block([[H, P @ Bcl, Ccl.T], [Bcl.T @ P, -Gw, Dcl.T], [Ccl, Dcl, -Gz]])
        M = 0.5 * (M + M.T)
        s = max(np.abs(np.block([[Acl.T @ P, P @ Bcl], [Ccl, Dcl]])).max(), np.abs(Gz).max(), 1e-300)
        worst = max(worst, np.linalg.eigvalsh(M).max() / s)
    return float(max(worst, -lam_P))


def verify_design(design, density: int = 10, norm_tol: float = 1e-3, lmi_tol: float = 1e-9,
                  use_symmetry: bool | None = None) -> Verification:
    """Verify ``design`` (an :class:`studio.synthesis.lpv.LPVDesign`) on a ``density``-times denser grid.

    ``use_symmetry`` (default: ``design.symmetric``) evaluates only ``rho >= 0`` and mirrors:
    for a mirror-symmetric design the frozen closed loop at ``-rho`` is a state-space
    transformation of the one at ``rho`` (same poles, norms and LMI eigenvalues; checked by
    ``tests/test_synthesis_lpv.py``).
    """
    t0 = time.perf_counter()
    density = max(int(density), 10)
    grid = np.asarray(design.grid, dtype=float)
    rho = np.linspace(grid.min(), grid.max(), density * (grid.size - 1) + 1)
    n = rho.size
    stable = np.zeros(n, dtype=bool)
    max_re = np.zeros(n)
    norms = np.full(n, np.inf)
    modal = np.full(n, np.inf) if design.modal_bounds is not None else None
    mbounds = np.interp(rho, grid, design.modal_bounds) if design.modal_bounds is not None else None
    brl = np.zeros(n)
    gp0 = design.plant_at(float(rho[0]))
    paper_rows = list(gp0.z_groups[0])
    modal_rows = list(gp0.z_groups[1]) if modal is not None else []
    if use_symmetry is None:
        use_symmetry = bool(getattr(design, "symmetric", False))
    mirror = {}
    if use_symmetry:
        for i, r in enumerate(rho):
            if r < 0:
                mirror[i] = int(np.argmin(np.abs(rho + r)))
    for i, r in enumerate(rho):
        if i in mirror:
            continue
        r = float(r)
        Acl, Bcl, Ccl, Dcl = design.closed_loop(r)
        max_re[i] = np.linalg.eigvals(Acl).real.max()
        stable[i] = max_re[i] < 0
        if stable[i]:
            w_rows = [0]  # the ground acceleration input
            norms[i] = _hinf(Acl, Bcl[:, w_rows], Ccl[paper_rows], Dcl[np.ix_(paper_rows, w_rows)])
            if modal is not None:
                modal[i] = _hinf(Acl, Bcl[:, w_rows], Ccl[modal_rows], Dcl[np.ix_(modal_rows, w_rows)])
        brl[i] = brl_eig(design, r)
    for i, j in mirror.items():
        stable[i], max_re[i], norms[i], brl[i] = stable[j], max_re[j], norms[j], brl[j]
        if modal is not None:
            modal[i] = modal[j]
    messages = []
    if not stable.all():
        bad = rho[~stable]
        messages.append(f"closed loop unstable at {bad.size} frozen points (e.g. rho = {bad[0]:+.4f} m/s)")
    over = norms > design.gamma * (1 + norm_tol)
    if over.any():
        messages.append(f"frozen H-inf norm above gamma = {design.gamma:.6g} at {over.sum()} points "
                        f"(max {norms.max():.6g} at rho = {rho[np.argmax(norms)]:+.4f} m/s)")
    if modal is not None:
        mover = modal > mbounds * (1 + norm_tol)
        if mover.any():
            k = int(np.argmax(modal / mbounds))
            messages.append(f"modal-band norm above its bound at {mover.sum()} points "
                            f"(worst {modal[k]:.6g} > {mbounds[k]:.6g} at rho = {rho[k]:+.4f} m/s)")
    if brl.max() > lmi_tol:
        k = int(np.argmax(brl))
        messages.append(f"bounded-real LMI with the synthesised Lyapunov matrix not negative at "
                        f"{int((brl > lmi_tol).sum())} points (max normalised eigenvalue {brl[k]:.3g} at rho = {rho[k]:+.4f} m/s)")
    k = int(np.argmax(norms))
    solvers, notes = solver_provenance(getattr(design, "solver_stats", {}) or {})
    return Verification(verified=not messages, rho=rho, stable=stable, max_real_pole=max_re,
                        frozen_norms=norms, modal_norms=modal, modal_bounds=mbounds, brl_max_eig=brl,
                        gamma=float(design.gamma), worst_rho=float(rho[k]), worst_frozen_norm=float(norms[k]),
                        worst_brl_eig=float(brl.max()), design_grid_points=int(grid.size), density=density,
                        norm_tol=norm_tol, lmi_tol=lmi_tol, messages=messages,
                        seconds=time.perf_counter() - t0, mirrored=bool(mirror), solvers=solvers,
                        solver_notes=notes)
