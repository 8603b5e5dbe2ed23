"""LTI H-infinity output-feedback synthesis by LMIs (Gahinet-Apkarian, eliminated form).

``hinf_lmi(gp)`` minimises ``gamma`` subject to the two projected Riccati-type LMIs and the
coupling ``[X I; I Y] > 0`` (:mod:`studio.synthesis.lmi` with a constant ``Y``), solved by
Clarabel (SCS as fallback), then rebuilds the controller explicitly
(:mod:`studio.synthesis.reconstruct`). Unlike the Riccati solution (``control.hinfsyn``) it
needs no regularity assumptions: ``D21 = 0`` or invariant zeros on the imaginary axis are
fine. On regular plants both give the same optimal ``gamma`` (``tests/test_synthesis_lti.py``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from studio.errors import SolverError, StudioInputError
from studio.synthesis import lmi
from studio.synthesis import reconstruct as rc
from studio.synthesis.scaling import Scaling, system_balancing
from studio.synthesis.weights import GeneralizedPlant

#: Relative back-off of the conditioning stage: ``gamma <= (1 + LTI_BACKOFF) gamma_min``.
LTI_BACKOFF = 2e-3
#: The conditioning stage keeps X, Y below this many times the size of the minimum's X, Y.
LTI_LEVEL = 10.0
#: Relative increase of the bound at which the controller is rebuilt from that stage's X, Y.
RECONSTRUCTION_SLACK = 1e-4
#: A rebuilt controller whose closed-loop norm differs from the reported gamma by more than this
#: (relative) is an error, never a result.
MATCH_TOL = 1e-2
#: Kept for callers of the first version (the minimum is no longer backed off on inaccuracy).
INACCURATE_BACKOFF = LTI_BACKOFF


@dataclass
class LTIDesign:
    """An H-infinity controller ``xK' = AK xK + BK y``, ``u = CK xK + DK y`` (physical units)."""

    gamma: float
    AK: np.ndarray
    BK: np.ndarray
    CK: np.ndarray
    DK: np.ndarray
    X: np.ndarray
    Y: np.ndarray
    plant: GeneralizedPlant
    scaling: Scaling
    solver_stats: dict = field(default_factory=dict)
    solve_seconds: float = 0.0
    accurate: bool = True  # False: the minimum was only found inaccurately and gamma is backed off

    def closed_loop(self):
        return self.plant.closed_loop(self.AK, self.BK, self.CK, self.DK)

    def closed_loop_norm(self) -> float:
        """H-infinity norm of the closed loop ``w -> z`` (python-control)."""
        import control

        Acl, Bcl, Ccl, Dcl = self.closed_loop()
        if np.linalg.eigvals(Acl).real.max() >= 0:
            return float("inf")
        return float(control.norm(control.ss(Acl, Bcl, Ccl, Dcl), p="inf"))


def check_stabilisable_detectable(gp: GeneralizedPlant, tol: float = 1e-9, where: str = "plant") -> None:
    """Raise :class:`StudioInputError` if ``(A, B2)`` is not stabilisable or ``(C2, A)`` not
    detectable (PBH test on the eigenvalues with ``Re >= 0``)."""
    A, B2, C2 = gp.A, gp.B2, gp.C2
    n = A.shape[0]
    eig = np.linalg.eigvals(A)
    scale = max(1.0, np.abs(A).max())
    for lam in eig[eig.real >= -tol * scale]:
        M = A - lam * np.eye(n)
        sv_b = np.linalg.svd(np.hstack([M, B2]), compute_uv=False)
        if sv_b[-1] < 1e-9 * max(scale, np.abs(B2).max()):
            raise StudioInputError(f"{where}: not stabilisable: the mode at s = {lam:.6g} cannot be moved by the "
                                   f"control input (unstable or marginal and uncontrollable)")
        sv_c = np.linalg.svd(np.vstack([M, C2]), compute_uv=False)
        if sv_c[-1] < 1e-9 * max(scale, np.abs(C2).max()):
            raise StudioInputError(f"{where}: not detectable: the mode at s = {lam:.6g} is not seen by the "
                                   f"measured output (unstable or marginal and unobservable)")


def check_d12(gp: GeneralizedPlant, where: str = "plant") -> None:
    if np.linalg.matrix_rank(gp.D12) < gp.nu:
        raise StudioInputError(f"{where}: D12 must have full column rank (a control weight with a non-zero "
                               f"high-frequency gain); D12 = {gp.D12.ravel().tolist()}")


def hinf_lmi(gp: GeneralizedPlant, solver: str = "CLARABEL", scaling: Scaling | None = None,
             margin: float = 1e-9, tol: float = 1e-8) -> LTIDesign:
    """Optimal H-infinity output feedback for the generalised plant ``gp`` (``D22 = 0``).

    Two stages: the minimum ``gamma_min`` (no bound on ``X``, ``Y``), then the analytic centre of
    the solutions with ``gamma <= (1 + LTI_BACKOFF) gamma_min`` and ``X, Y`` at most
    :data:`LTI_LEVEL` times the minimum's (near the optimum ``[X I; I Y]`` turns singular and the
    explicit reconstruction with it; the centre keeps ``I - X Y`` well away from singular). The controller is rebuilt there,
    and its closed-loop norm must agree with the reported ``gamma`` to :data:`MATCH_TOL`.

    Parameters
    ----------
    gp : GeneralizedPlant
    solver : {"CLARABEL", "SCS"}
    scaling : Scaling, optional
        Default: :func:`studio.synthesis.scaling.system_balancing`, unit input/output scaling.
    margin : float
        Strictness margin of the LMIs (scaled units).

    Returns
    -------
    LTIDesign
        ``gamma`` is the bound the controller was rebuilt at (within 0.2 % of the minimum).

    Raises
    ------
    SolverError
        A failed or infeasible solve, an unstable rebuilt loop, or a rebuilt controller that does
        not attain the reported ``gamma`` to 1 %.
    """
    import control

    if np.any(gp.D22 != 0):
        raise StudioInputError("D22 must be zero for the LMI synthesis")
    check_stabilisable_detectable(gp)
    check_d12(gp)
    t0 = time.perf_counter()
    if scaling is None:
        scaling = Scaling(system_balancing([gp]), np.ones(gp.nw), np.ones(gp.nu), np.ones(gp.nz), np.ones(gp.ny))
    sc = scaling
    gps = sc.apply(gp)
    prob, h = lmi.build([gps], [0.0], lmi.basis("constant"), 0.0, mode="gamma", margin=margin,
                        coupling_margin=margin, bound=None)
    res = prob.solve({h.gains[0][0]: 1.0}, solver=solver, tol=tol, check=False, fallback=False)
    stats = {"stage1": res.stats()}
    if res.status not in ("optimal", "optimal_inaccurate"):
        raise SolverError(f"LTI H-infinity LMI: solver status '{res.status}' ({res.solver}, {res.iterations} iterations)")
    accurate = res.status == "optimal"
    gamma_min = h.gains[0][0].value(res.x)
    level = LTI_LEVEL * max(np.linalg.eigvalsh(h.X.value(res.x)).max(), np.linalg.eigvalsh(h.Y[0].value(res.x)).max())
    prob2, h2 = lmi.build([gps], [0.0], lmi.basis("constant"), 0.0, mode="gamma", margin=margin,
                          coupling_margin=margin, bound="variable")
    prob2.add_linear_le({h2.gains[0][0]: 1.0}, gamma_min * (1.0 + LTI_BACKOFF))
    prob2.add_linear_le({h2.level: 1.0}, level)
    # the analytic centre of that set (zero objective): slack in every LMI and in [X I; I Y] > 0
    res2 = prob2.solve({}, solver=solver, tol=tol, check=False, fallback=False)
    stats["stage2"] = res2.stats()
    if res2.status not in ("optimal", "optimal_inaccurate"):
        raise SolverError(f"LTI H-infinity LMI (conditioning stage at gamma <= {gamma_min * (1 + LTI_BACKOFF):.6g}): "
                          f"solver status '{res2.status}' ({res2.solver}, {res2.iterations} iterations)")
    x = res2.x
    X, Y = h2.X.value(x), h2.Y[0].value(x)
    gamma = h2.gains[0][0].value(x) * (1.0 + RECONSTRUCTION_SLACK)
    # the controller is rebuilt at a bound a hair above the solved one, where the same X, Y
    # satisfy every LMI strictly
    Gw, Gz = lmi.bound_matrices(gps, "gamma", [gamma])
    Dk = rc.feedthrough(gps)
    q = rc.side_quadratics(gps, X, Y, [np.zeros_like(Y)], Dk, Gw, Gz)
    tau_y, _ = rc.choose_tau(rc.lam_y, q, "y")
    tau_x, _ = rc.choose_tau(rc.lam_x, q, "x")
    tau_y, tau_x = (1.0 if not np.isfinite(t) else t for t in (tau_y, tau_x))
    t = rc.transformed_variables(gps, X, Y, Dk, Gw, Gz, tau_y, tau_x)
    AK, BK, CK, DK = sc.controller_to_physical(*rc.controller_from_transformed(gps, X, Y, t))
    Acl, Bcl, Ccl, Dcl = gp.closed_loop(AK, BK, CK, DK)
    if np.linalg.eigvals(Acl).real.max() >= 0:
        raise SolverError("LTI synthesis: the reconstructed controller does not stabilise the plant "
                          "(numerically inaccurate LMI solution)")
    attained = float(control.norm(control.ss(Acl, Bcl, Ccl, Dcl), p="inf"))
    if abs(attained - gamma) > MATCH_TOL * gamma:
        raise SolverError(f"LTI synthesis: the rebuilt controller attains a closed-loop norm of {attained:.6g}, "
                          f"not the reported gamma = {gamma:.6g} (more than {MATCH_TOL:.0%} apart): the LMI "
                          f"solution is not accurate enough to use")
    stats |= {"tau_y": tau_y, "tau_x": tau_x, "accurate": accurate, "gamma_min": gamma_min,
              "attained_norm": attained}
    return LTIDesign(gamma, AK, BK, CK, DK, X, Y, gp, sc, stats, time.perf_counter() - t0, accurate)
