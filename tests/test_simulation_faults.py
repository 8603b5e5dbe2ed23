"""Controller faults are counted, never hidden: a NaN or infinite command is applied as the safe
voltage (0 V) and counted per case, the same in the compiled loop and in the Python loop; the
case flags (stroke, shaker, record resolution, rate bound) and a refused unresolvable structure."""

import json

import casadi as ca
import numpy as np
import pytest

from studio.cli import main
from studio.controllers.base import CasadiController, PythonController
from studio.controllers.loop import SAFE_VOLTAGE
from studio.errors import StudioInputError
from studio.problem import problem_from_dict, problem_to_dict
from studio.simulation import run_case


def faulty_step() -> ca.Function:
    """NaN where rho < -0.05 m/s or rho > 0.05, +inf for 0.02 < rho <= 0.05, else 4 V."""
    xc, m = ca.SX.sym("xc", 1), ca.SX.sym("m", 5)
    rho = m[4]
    v = ca.if_else(ca.fabs(rho) > 0.05, ca.sqrt(-1 - ca.fabs(m[0])),
                   ca.if_else(rho > 0.02, 1e300 * 1e300 / (rho - 0.02), 4.0))
    return ca.Function("faulty_step", [xc, m], [xc + 1, v])


class PythonTwin(PythonController):
    """The same step, run in the simulator's Python loop."""

    name = "faulty_python"

    def reset(self):
        self.inner = CasadiController("inner", faulty_step(), [0.0])

    def step(self, measurements):
        return self.inner.step(measurements)


@pytest.fixture(scope="module")
def compiled_run(problem):
    return run_case(problem, "el-centro", 0.6, CasadiController("faulty", faulty_step(), [0.0]))


def expected_faults(rho):
    return (np.abs(rho) > 0.05) | ((rho > 0.02) & (rho <= 0.05))


def test_compiled_loop_counts_nonfinite_commands_and_applies_0v(compiled_run):
    r = compiled_run
    rho = r.result.measurements[4]
    faults = r.result.info["fault_samples"]
    np.testing.assert_array_equal(faults, expected_faults(rho))
    assert r.row["controller_faults"] == int(faults.sum()) > 100
    # the safe voltage where the command was NaN or +inf (fmin/fmax alone would give v_max for +inf)
    assert SAFE_VOLTAGE == 0.0 and np.all(r.result.voltage[faults] == 0.0) and np.all(r.result.voltage[~faults] == 4.0)
    assert any("NaN or infinite" in w and str(r.row["controller_faults"]) in w for w in r.warnings)


def test_python_loop_counts_the_same_faults(problem, compiled_run):
    r = run_case(problem, "el-centro", 0.6, PythonTwin())
    np.testing.assert_array_equal(r.result.info["fault_samples"], compiled_run.result.info["fault_samples"])
    np.testing.assert_array_equal(r.result.voltage, compiled_run.result.voltage)
    assert r.row["controller_faults"] == compiled_run.row["controller_faults"]


def test_a_healthy_controller_has_no_faults(problem):
    r = run_case(problem, "el-centro", 0.2, "passive:4")
    assert r.row["controller_faults"] == 0 and not r.row["stroke_exceeded"] and not r.row["pga_shortfall"]
    assert r.row["rate_bound_exceeded"] is None and r.warnings == []


def test_a_controller_returning_no_number_is_named(problem):
    class Broken(PythonController):
        name = "broken"

        def step(self, measurements):
            return "four volts"

    with pytest.raises(StudioInputError, match="controller 'broken': step.. returned 'four volts'"):
        run_case(problem, "el-centro", 0.2, Broken())


def test_simulate_json_carries_the_flags_and_warns(capsys):
    assert main(["simulate", "--record", "el-centro", "--pga", "5", "--controller", "passive:8", "--json"]) == 0
    cap = capsys.readouterr()
    row = json.loads(cap.out)
    assert row["peak_drift_cm"] > 10 and row["stroke_exceeded"] is True and row["controller_faults"] == 0
    assert "exceeds the damper's stroke +-2 cm" in cap.err and "shaker limits" in cap.err
    assert row["shaker_exceeded"] == ["vel", "acc"]


def test_time_scale_beyond_the_record_resolution_is_flagged(capsys):
    """Played 1000x faster, El Centro (dt 0.01 s) has 1e-5 s samples: the 500 Hz loop sees about
    half the requested peak."""
    assert main(["simulate", "--record", "el-centro", "--pga", "0.6", "--time-scale", "1000", "--json"]) == 0
    cap = capsys.readouterr()
    row = json.loads(cap.out)
    assert row["pga_shortfall"] is True and 0.4 < row["pga_played_ratio"] < 0.7
    assert row["peak_ground_acc_cm_s2"] == pytest.approx(row["pga_played_ratio"] * 0.6 * 981, rel=1e-3)
    assert "of the requested 588.6 cm/s^2" in cap.err
    assert main(["simulate", "--record", "el-centro", "--pga", "0.6", "--json"]) == 0
    row = json.loads(capsys.readouterr().out)
    assert row["pga_shortfall"] is False and row["pga_played_ratio"] > 0.99


def test_lpv_rate_bound_is_checked(studio_default_problem):
    """The studio's default design (rate bound 5 m/s^2; the testbed's tuned one asks for 13.5,
    which Northridge at 1.5 g does not reach): a calm case stays within it, a hard one does not."""
    problem = studio_default_problem
    calm = run_case(problem, "el-centro", 0.2, "lpv")
    assert calm.row["rate_bound_exceeded"] is False
    hard = run_case(problem, "northridge", 1.5, "lpv")
    assert hard.row["rate_bound_exceeded"] is True
    assert any(f"rate bound {problem.design.lpv.rate_bound:g} m/s^2" in w for w in hard.warnings)


@pytest.mark.parametrize("argv, message", [
    (["--time-scale", "1e-9"], "at most 1,800,000"),
    (["--time-scale", "1e5"], "less than two samples"),
])
def test_time_scales_giving_unusable_records_exit_2(argv, message, capsys):
    assert main(["simulate", "--record", "el-centro", "--pga", "0.6", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def _stiff(problem, factor, substeps=4):
    d = problem_to_dict(problem)
    d["structure"]["stiffness_n_m"] = (np.asarray(d["structure"]["stiffness_n_m"]) * factor).tolist()
    d["simulation"]["substeps"] = substeps
    return problem_from_dict(d, source="stiff.toml")


def test_structures_the_loop_cannot_resolve_are_refused(problem, tmp_path, capsys):
    """Stiffness x1e6 puts the modes in the kHz: a clear refusal, never nan with exit 0."""
    from studio.problem import default_problem_path

    text = default_problem_path().read_text()
    k = "stiffness_n_m = [[2275.6, -1218.6, 0.0], [-1218.6, 2716.3, -1497.7], [0.0, -1497.7, 1497.7]]"
    assert k in text
    stiff = tmp_path / "stiff.toml"
    stiff.write_text(text.replace(k, "stiffness_n_m = [[2275.6e6, -1218.6e6, 0.0], [-1218.6e6, 2716.3e6, -1497.7e6], "
                                     "[0.0, -1497.7e6, 1497.7e6]]"))
    assert main(["simulate", "--problem", str(stiff), "--record", "el-centro", "--pga", "0.6", "--json"]) == 2
    cap = capsys.readouterr()
    assert cap.out == "" and cap.err.count("\n") == 1 and "cannot resolve it" in cap.err and str(stiff) in cap.err
    with pytest.raises(StudioInputError, match=r"stiff.toml \[structure\]: the highest natural frequency, 9007 Hz, "
                                               r"is above the Nyquist frequency 250 Hz"):
        run_case(_stiff(problem, 1e6), "el-centro", 0.6, "passive:4")
    # below Nyquist but too fast for one RK4 step per sample (|lambda| h <= 0.8 resolves it)
    with pytest.raises(StudioInputError, match=r"substeps >= 4"):
        run_case(_stiff(problem, 600.0, substeps=1), "el-centro", 0.2, "passive:4")
    ok = run_case(_stiff(problem, 600.0, substeps=4), "el-centro", 0.2, "passive:4")
    assert np.isfinite(ok.row["peak_acc2_cm_s2"])


def test_generated_c_with_a_deleted_source_is_refused(tmp_path, capsys):
    assert main(["codegen", "passive:4", "--out", str(tmp_path / "c"), "--no-build", "--json"]) == 0
    name = json.loads(capsys.readouterr().out)["name"]
    (tmp_path / "c" / f"{name}.c").unlink()
    assert main(["simulate", "--controller", f"c:{tmp_path / 'c'}", "--record", "el-centro", "--pga", "0.2"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"the generated file {name}.c listed in codegen.json is missing" in err
