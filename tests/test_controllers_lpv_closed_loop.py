"""The synthesised LPV design in the loop: discrete closed-loop stability, the paper's cases,
anti-windup, the zero-velocity rule (numbers from the real pipeline)."""

import numpy as np
import pytest
from scipy import signal

from studio.controllers import lpv
from studio.controllers.registry import resolve
from studio.models.plant import CoupledPlant
from studio.simulation.case import run_case


@pytest.fixture(scope="module")
def design(problem):
    return lpv.default_design(problem)


@pytest.fixture(scope="module")
def runtime(problem, design):
    return lpv.runtime_from_design(design, problem.sensors.dt, problem.damper.v_max)


def test_design_is_verified_and_runtime_fits(design, runtime):
    assert design.verification.verified
    assert runtime.n_states <= 16
    assert lpv.interpolation_error(design, runtime)["max_relative_error"] < 0.01


def test_discrete_closed_loop_stable_on_dense_grid(problem, design, runtime):
    """Plant (quasi-LPV, frozen rho, ZOH at 500 Hz) with the Tustin controller from the table."""
    q = CoupledPlant.from_problem(problem).quasi_lpv(design_eps(design))
    dt = problem.sensors.dt
    worst = 0.0
    for rho in np.linspace(-0.3, 0.3, 61):
        A, B2 = q.A(rho), q.B2(rho)
        Ap, Bp, Cp, Dp, _ = signal.cont2discrete((A, B2, q.C2, np.zeros((1, 1))), dt, method="zoh")
        Ad, Bd, Cd, Dd, _ = (np.asarray(m) for m in lpv.interpolated(runtime, float(rho)))
        # u = Cd xk + Dd y, y = Cp xp (no feedthrough from u): closed loop on [xp, xk]
        top = np.hstack([Ap + Bp @ Dd @ Cp, Bp @ Cd])
        bottom = np.hstack([Bd @ Cp, Ad])
        worst = max(worst, np.max(np.abs(np.linalg.eigvals(np.vstack([top, bottom])))))
    assert worst < 1.0


def design_eps(design):
    return getattr(design, "eps", 0.01)


@pytest.fixture(scope="module")
def rows(problem):
    """The studio's default LPV design (the paper's weights, the accelerometer alone); the
    testbed's tuned [design.lpv] is judged in tests/test_tuning.py and docs/tuning.md."""
    import dataclasses

    from studio.settings import LPVSettings

    problem = dataclasses.replace(problem, design=dataclasses.replace(problem.design, lpv=LPVSettings()))
    out = {}
    for record, g in (("el-centro", 0.2), ("el-centro", 0.6), ("northridge", 0.7)):
        for spec in ("without", "passive:4", "lpv", "lpv_no_aw"):
            out[(record, g, spec)] = run_case(problem, record, g, spec)
    return out


def test_lpv_beats_passive_where_the_damper_moves(rows):
    """The certified, sampled-loop design (poles below Nyquist/5) beats passive 4 V at El Centro
    0.6 g and Northridge 0.7 g, and ties it at El Centro 0.2 g, where the base velocity stays
    below 0.04 m/s and the voltage has the least authority (docs/synthesis.md has the numbers)."""
    for case in (("el-centro", 0.6), ("northridge", 0.7)):
        lpv_row, passive = rows[(*case, "lpv")].row, rows[(*case, "passive:4")].row
        assert lpv_row["peak_acc2_cm_s2"] < 0.98 * passive["peak_acc2_cm_s2"]
        assert lpv_row["rms_acc2_cm_s2"] < passive["rms_acc2_cm_s2"]
        assert lpv_row["peak_acc2_cm_s2"] < 0.7 * rows[(*case, "without")].row["peak_acc2_cm_s2"]
    weak = rows[("el-centro", 0.2, "lpv")].row["peak_acc2_cm_s2"]
    assert weak < 1.02 * rows[("el-centro", 0.2, "passive:4")].row["peak_acc2_cm_s2"]
    assert weak < 0.7 * rows[("el-centro", 0.2, "without")].row["peak_acc2_cm_s2"]


def test_rate_assumption_is_reported_and_exceeded_at_strong_shaking(rows):
    """Every LPV case row says how fast rho moved: at El Centro 0.6 g the base acceleration
    exceeds the design's 5 m/s^2 on a few samples, at 0.2 g never; passive rows have no such keys."""
    strong, weak = rows[("el-centro", 0.6, "lpv")].row, rows[("el-centro", 0.2, "lpv")].row
    assert strong["max_rho_dot"] > 5.0 and 0 < strong["rho_dot_beyond_bound_fraction"] < 0.05
    assert weak["max_rho_dot"] < 5.0 and weak["rho_dot_beyond_bound_fraction"] == 0.0
    assert strong["design_verified"] is True
    assert "max_rho_dot" not in rows[("el-centro", 0.6, "passive:4")].row


def test_antiwindup_helps_on_the_weak_record(rows):
    assert rows[("el-centro", 0.2, "lpv")].row["peak_acc2_cm_s2"] < rows[("el-centro", 0.2, "lpv_no_aw")].row[
        "peak_acc2_cm_s2"]


def test_voltage_bounds_and_zero_velocity_rule(rows, runtime):
    r = rows[("el-centro", 0.6, "lpv")].result
    assert r.voltage.min() >= 0.0 and r.voltage.max() <= 8.0
    slow = np.abs(r.measurements[4]) < runtime.zero_velocity_threshold
    assert slow.any() and np.all(r.voltage[slow] == 0.0)
    assert r.voltage.max() > 4.0  # it does use the damper


def test_saved_design_round_trip(problem, design, tmp_path):
    path = tmp_path / "lpv.json"
    design.save(path)
    setup = resolve(f"lpv:{path}", problem)
    a = run_case(problem, "northridge", 0.3, setup).row
    b = run_case(problem, "northridge", 0.3, lpv.controller_for(problem, design)).row
    assert a["peak_acc2_cm_s2"] == pytest.approx(b["peak_acc2_cm_s2"], rel=1e-12)


def test_codegen_cli_takes_an_lpv_design_file(problem, design, tmp_path, capsys):
    import json

    from studio.cli import main

    path = tmp_path / "design.json"
    design.save(path)
    assert main(["codegen", str(path), "--out", str(tmp_path / "c"), "--json"]) == 0
    info = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert info["sizes"]["static_ram_bytes"] <= 8192
    assert main(["simulate", "--record", "el-centro", "--pga", "0.6", "--controller", f"c:{tmp_path / 'c'}",
                 "--json"]) == 0
    c_row = json.loads(capsys.readouterr().out)
    py_row = run_case(problem, "el-centro", 0.6, resolve(f"lpv:{path}", problem)).row
    assert c_row["peak_acc2_cm_s2"] == pytest.approx(py_row["peak_acc2_cm_s2"], rel=1e-9)
