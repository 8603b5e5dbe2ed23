"""The closed-loop simulator: energy balance, accuracy, stiction, equality of its code paths."""

import numpy as np
import pytest

from studio.controllers.base import PythonController

from studio.controllers import Passive
from studio.controllers.base import CasadiController
from studio.excitation import GroundMotion
from studio.simulation.case import prepare_motion, run_case
from studio.simulation.simulate import build_plant, simulate


@pytest.fixture(scope="module")
def el_centro(problem):
    return prepare_motion(problem, "el-centro", 0.6)


@pytest.mark.parametrize("voltage", [0.0, 4.0, 8.0])
def test_energy_balance(problem, el_centro, voltage):
    """Input energy = kinetic + potential + dissipated (structure and damper) within 1 %."""
    plant = build_plant(problem, with_energy=True)
    r = simulate(problem, el_centro, Passive(voltage), plant=plant)
    e = plant.energies(r.states)
    stored_and_lost = e["kinetic"] + e["potential"] + e["dissipated"]
    assert e["input"][-1] > 0
    assert np.max(np.abs(stored_and_lost - e["input"])) < 0.01 * np.max(np.abs(e["input"]))
    # the damper dissipates: its share of the dissipated energy is positive
    assert e["dissipated"][-1] > 0


def test_energy_balance_bouc_wen(problem, el_centro):
    plant = build_plant(problem, damper_model="bouc-wen", with_energy=True)
    r = simulate(problem, el_centro, Passive(4.0), plant=plant)
    e = plant.energies(r.states)
    # the Bouc-Wen internal spring stores energy too: balance against the work done on the damper
    assert np.max(np.abs(e["kinetic"] + e["potential"] + e["dissipated"] - e["input"])) < 0.01 * e["input"].max()


@pytest.mark.parametrize("voltage", [0.0, 8.0])
def test_accuracy_against_ten_times_finer_step(problem, el_centro, voltage):
    coarse = simulate(problem, el_centro, Passive(voltage))
    fine = simulate(problem, el_centro, Passive(voltage), substeps=40)
    for name in ("acc_floor2", "drift_base"):
        err = np.max(np.abs(coarse[name] - fine[name])) / np.max(np.abs(fine[name]))
        assert err < 0.002, name
    # the force jumps at stick/slip transitions, whose timing moves by a substep: compare its
    # RMS error and its peak, not its worst sample
    df = coarse["damper_force"] - fine["damper_force"]
    assert np.sqrt(np.mean(df ** 2)) < 0.02 * np.sqrt(np.mean(fine["damper_force"] ** 2))
    assert np.max(np.abs(coarse["damper_force"])) == pytest.approx(np.max(np.abs(fine["damper_force"])), rel=1e-3)


def test_without_damper_at_recorded_time_scale(problem):
    """The issue's reference figures: about 755 cm/s^2 and 2.8 cm at El Centro 0.2 g, scale 1."""
    row = run_case(problem, "el-centro", 0.2, "without", time_scale=1.0).row
    assert row["peak_acc2_cm_s2"] == pytest.approx(755, rel=0.02)
    assert row["peak_drift_cm"] == pytest.approx(2.8, rel=0.03)


def test_compiled_vm_and_python_loop_agree(problem):
    motion = prepare_motion(problem, "northridge", 0.3)
    ctrl = Passive(3.0)
    a = simulate(problem, motion, ctrl)
    b = simulate(problem, motion, ctrl, compiled=False)

    class PyPassive(PythonController):
        name = "python passive"

        def step(self, meas):
            return 3.0

    c = simulate(problem, motion, PyPassive())
    for r in (b, c):
        np.testing.assert_allclose(r["acc_floor2"], a["acc_floor2"], rtol=0, atol=1e-9)
        np.testing.assert_allclose(r.measurements, a.measurements, rtol=0, atol=1e-9)


def test_voltage_saturated_at_plant_input(problem, el_centro):
    import casadi as ca

    xc, meas = ca.SX.sym("xc", 0), ca.SX.sym("m", 5)
    wild = CasadiController("wild", ca.Function("wild", [xc, meas], [xc, 100 * ca.sin(1e3 * meas[4]) + 4]), [])
    r = simulate(problem, el_centro, wild)
    assert r.voltage.min() >= 0.0 and r.voltage.max() <= 8.0
    assert r.voltage.max() == 8.0 and r.voltage.min() == 0.0


def test_stiction_holds_the_base_under_small_forces(problem):
    """A table acceleration too weak to overcome f_a: the base sticks (no creep)."""
    plant = build_plant(problem)
    # holding force m_total * a = 4.428 kg * 0.05 m/s^2 = 0.22 N < f_a = 0.35 N
    motion = GroundMotion("weak", 0.002, 0.05 * np.sin(2 * np.pi * 1.0 * np.arange(2500) * 0.002))
    r = simulate(problem, motion, Passive(0.0), plant=plant)
    assert np.max(np.abs(r["drift_base"])) < 1e-6
    # and a stronger one makes it slide
    strong = GroundMotion("strong", 0.002, 2.0 * np.sin(2 * np.pi * 1.0 * np.arange(2500) * 0.002))
    r2 = simulate(problem, strong, Passive(0.0), plant=plant)
    assert np.max(np.abs(r2["drift_base"])) > 1e-3


def test_sensor_filter_and_velocity_estimate(problem, el_centro):
    r = simulate(problem, el_centro, Passive(2.0))
    true_v = r["damper_velocity"]
    est = r.measurements[4]
    # filtered differentiation: close to the true base velocity, with a small delay
    assert np.corrcoef(true_v[:-10], est[10:])[0, 1] > 0.95 or np.corrcoef(true_v, est)[0, 1] > 0.95
    assert np.max(np.abs(est)) == pytest.approx(np.max(np.abs(true_v)), rel=0.15)


def test_noise_is_seeded(problem, el_centro):
    a = simulate(problem, el_centro, Passive(1.0), noise_seed=3)
    b = simulate(problem, el_centro, Passive(1.0), noise_seed=3)
    c = simulate(problem, el_centro, Passive(1.0), noise_seed=4)
    np.testing.assert_array_equal(a.measurements, b.measurements)
    assert np.abs(a.measurements - c.measurements).max() > 0
