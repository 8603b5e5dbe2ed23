"""The SDP layer says which solver answered, at what tolerance, and whether it was a fallback;
the design's verification status carries it; a Ctrl-C is never turned into a solver failure."""

import numpy as np
import pytest

from studio.synthesis.sdp import SCS_TOL_FACTOR, Affine, LMIProblem, sym_plain, sym_term
from studio.synthesis.verify import solver_provenance


def small_problem():
    """min t  s.t.  I <= X <= 10 I,  A^T X + X A <= t I  for a stable A (a bounded Lyapunov LMI)."""
    prob = LMIProblem()
    X = prob.symmetric(2, "X")
    t = prob.scalar("t")
    A, eye = np.array([[-1.0, 2.0], [0.0, -3.0]]), np.eye(2)
    prob.add_lmi(Affine(eye.copy()).add(X, -sym_plain(X, eye)))          # I - X <= 0
    prob.add_lmi(Affine(-10 * eye).add(X, sym_plain(X, eye)))            # X - 10 I <= 0
    prob.add_lmi(Affine(np.zeros((2, 2))).add(X, sym_term(X, A.T, eye)).add(t, -eye[None]))
    return prob, X, t


def test_clarabel_answers_at_the_requested_tolerance():
    prob, X, t = small_problem()
    res = prob.solve({t: 1.0}, tol=1e-8)
    st = res.stats()
    assert res.optimal and st["solver"] == "CLARABEL" and st["tol"] == 1e-8 and st["fallback_from"] is None
    assert solver_provenance({"phase1": st}) == ({"phase1": {"solver": "CLARABEL", "tol": 1e-8, "status": "optimal",
                                                             "fallback_from": None}}, [])


def test_a_failed_clarabel_solve_falls_back_to_scs_and_says_so():
    prob, X, t = small_problem()
    res = prob.solve({t: 1.0}, tol=1e-8, max_iter=1)  # Clarabel stops at its iteration limit
    st = res.stats()
    assert res.optimal and st["solver"] == "SCS"
    assert st["fallback_from"] == "CLARABEL: max_iterations" and st["tol"] == pytest.approx(1e-8 * SCS_TOL_FACTOR)
    solvers, notes = solver_provenance({"phase1": st})
    assert solvers["phase1"]["solver"] == "SCS" and notes == [
        "phase1: solved by SCS at tolerance 1e-07 after CLARABEL: max_iterations"]
    with pytest.raises(Exception, match="max_iterations"):
        prob.solve({t: 1.0}, tol=1e-8, max_iter=1, fallback=False)


def test_a_ctrl_c_inside_clarabel_is_not_a_solver_failure(monkeypatch):
    import clarabel

    class Interrupted:
        def __init__(self, *args):
            pass

        def solve(self):
            raise KeyboardInterrupt

    monkeypatch.setattr(clarabel, "DefaultSolver", Interrupted)
    prob, X, t = small_problem()
    with pytest.raises(KeyboardInterrupt):  # not caught, not retried with SCS
        prob.solve({t: 1.0})


def test_a_rust_panic_inside_clarabel_is_a_solver_failure(monkeypatch):
    import clarabel

    from studio.errors import SolverError
    from studio.synthesis.sdp import _rust_panics

    panic = _rust_panics()[0]  # (each pyo3 extension loaded has its own PanicException class)

    class Panics:
        def __init__(self, *args):
            pass

        def solve(self):
            raise panic("numerical breakdown")

    monkeypatch.setattr(clarabel, "DefaultSolver", Panics)
    prob, X, t = small_problem()
    with pytest.raises(SolverError, match="Clarabel failed: PanicException: numerical breakdown"):
        prob.solve({t: 1.0}, fallback=False)
    res = prob.solve({t: 1.0})
    assert res.solver == "SCS" and res.fallback_from.startswith("CLARABEL: failed (Clarabel failed: PanicException")


def test_the_design_verification_names_its_solvers():
    from studio.controllers.lpv import default_design
    from studio.problem import default_problem

    from studio.synthesis.lpv import STAGE_TOL

    design = default_design(default_problem())
    v = design.verification
    assert set(v.solvers) == {"stage1", "stage2", "stage3"} and v.solver_notes == []
    assert all(s["solver"] == "CLARABEL" and s["tol"] == STAGE_TOL[k] and s["fallback_from"] is None
               for k, s in v.solvers.items())
    summary = design.summary()
    assert summary["solvers"] == v.solvers and summary["solver_notes"] == []
    # and the status travels with the design file
    from studio.synthesis.storage import design_to_dict

    assert design_to_dict(design)["verification"]["solvers"] == v.solvers
