"""Several dampers, each with its own voltage, between the ground and a floor or between two
floors: the plant's physics, passive, clipped-optimal and NMPC control, and the refusals."""

import copy

import numpy as np
import pytest

import studio
from studio.controllers.clipped_optimal import design_clipped_optimal
from studio.controllers.registry import resolve
from studio.errors import StudioInputError
from studio.excitation import load_record
from studio.problem import problem_from_dict
from studio.simulation.simulate import build_plant, simulate

TWO_DAMPERS = {
    "structure": {"kind": "fixed-base", "floor_masses_kg": [200.0, 200.0, 180.0],
                  "story_stiffnesses_n_m": [3.0e5, 2.6e5, 2.2e5], "damping": "rayleigh", "damping_ratio": 0.01},
    "dampers": [
        {"name": "low", "model": "modified-bingham", "between": ["ground", "floor1"], "f_a": 20.0, "f_b": 25.0,
         "c_0": 300.0, "c_0v": 200.0, "v_0": 0.3, "v_max": 4.0, "stroke_m": 0.03},
        {"name": "mid", "model": "bingham", "between": ["floor1", "floor2"], "f_a": 10.0, "f_b": 15.0,
         "c_0": 200.0, "c_0v": 100.0, "v_max": 6.0, "stroke_m": 0.03},
    ],
    "sensors": {"channels": [{"measure": "displacement", "at": 1}, {"measure": "displacement", "at": 2},
                             {"measure": "acceleration", "at": 1}, {"measure": "acceleration", "at": 3}]},
    "simulation": {"time_scale": 2.0},
    "cases": [{"record": "el-centro", "pga_g": 0.3}],
    "design": {"nmpc": {"horizon": 8, "acc_scale_m_s2": 3.0}},
}


@pytest.fixture(scope="module")
def two():
    return problem_from_dict(copy.deepcopy(TWO_DAMPERS), "two.toml")


@pytest.fixture(scope="module")
def motion(two):
    m = load_record("el-centro").scaled_to_pga(0.3).time_scaled(two.simulation.time_scale)
    return studio.GroundMotion(m.name, m.dt, m.acc[: int(8.0 / m.dt)], m.source)  # the strong part


@pytest.fixture(scope="module")
def without(two, motion):
    return simulate(two, motion, resolve("without", two), plant=build_plant(two, damper=False))


def _peak_top(r):
    return float(np.abs(r["acc_floor3"]).max())


def _rms_top(r):
    return float(np.sqrt(np.mean(r["acc_floor3"] ** 2)))


def test_a_damper_between_floors_is_an_internal_force(two, motion):
    """Its force acts on two floors, equal and opposite: the base shear (the sum of the inertial
    forces) is the ground storey's spring and dashpot alone, whatever that damper does."""
    r = simulate(two, motion, resolve("passive:0,6", two))
    st = two.structure
    q, qd = r.states[:3], r.states[3:6]
    acc = np.vstack([r[f"acc_{x}"] for x in st.levels])
    base_shear = (st.mass @ acc).sum(axis=0)
    ground_storey = -(st.stiffness @ q + st.damping @ qd).sum(axis=0) - r["low_force"]
    np.testing.assert_allclose(base_shear, ground_storey, atol=1e-9 * np.abs(base_shear).max())
    assert np.abs(r["mid_force"]).max() > 10.0  # the mid damper works, yet does not enter the base shear


def test_energy_balance_with_two_dampers(two, motion):
    plant = build_plant(two, with_energy=True)
    r = simulate(two, motion, resolve("passive:2,3", two), plant=plant)
    e = plant.energies(r.states)
    residual = e["input"] - e["kinetic"] - e["potential"] - e["dissipated"]
    assert np.abs(residual).max() < 1e-4 * np.abs(e["input"]).max()
    # both dampers dissipate: their force opposes their own velocity
    for name in ("low", "mid"):
        assert np.mean(r[f"{name}_force"] * r[f"{name}_velocity"]) > 0


def test_each_damper_has_its_own_voltage(two, motion):
    r = simulate(two, motion, resolve("passive:0,6", two))
    assert r.voltage.shape == (2, r.time.size) and set(r.voltage[0]) == {0.0} and set(r.voltage[1]) == {6.0}
    r2 = simulate(two, motion, resolve("passive:4,0", two))
    assert np.abs(r2["low_force"]).max() > np.abs(r["low_force"]).max()
    with pytest.raises(StudioInputError, match="voltage must be in \\[0, 4\\] V for damper 'low'"):
        resolve("passive:5,5", two)
    with pytest.raises(StudioInputError, match="3 voltages for 2 dampers"):
        resolve("passive:1,2,3", two)
    with pytest.raises(StudioInputError, match="commands 1 damper\\(s\\), the problem has 2"):
        simulate(two, motion, studio.controllers.Passive(1.0))


def test_clipped_optimal_switches_each_damper_and_reduces_the_response(two, motion, without):
    design = design_clipped_optimal(two)
    assert design.K.shape == (2, 6) and design.velocity_inputs == ("floor1_vel_m_s", "mid_vel_m_s")
    r = simulate(two, motion, resolve("clipped_optimal", two))
    for j, vmax in enumerate((4.0, 6.0)):
        assert set(np.unique(r.voltage[j])) == {0.0, vmax}
    assert not np.array_equal(r.voltage[0] > 0, r.voltage[1] > 0)  # switched independently
    assert _peak_top(r) < 0.8 * _peak_top(without)  # measured: 0.77


def test_nmpc_with_two_dampers_runs_compiled_and_reduces_the_response(two, motion, without):
    ctl = resolve("nmpc_rti", two)
    assert ctl.n_outputs == 2 and ctl.model.n_u == 16
    r = simulate(two, motion, ctl)
    assert np.all(np.isfinite(r.voltage)) and r.voltage.shape == (2, r.time.size)
    assert 0.0 <= r.voltage.min() and np.all(r.voltage.max(axis=1) <= [4.0, 6.0])
    rep = ctl.replay(r.measurements)
    np.testing.assert_array_equal(rep["voltage"], r.voltage)
    assert np.mean(rep["status"] == 0) > 0.9
    # measured: peak 0.87, RMS 0.82 of the structure without dampers (passive at full voltage: 0.70, 0.63)
    assert _peak_top(r) < 0.92 * _peak_top(without)
    assert _rms_top(r) < 0.87 * _rms_top(without)


def test_lpv_refuses_several_dampers_with_the_reason(two):
    with pytest.raises(StudioInputError, match="handles one damper; the problem has 2 \\(low, mid\\)"):
        resolve("lpv", two)
    with pytest.raises(StudioInputError, match="LPV synthesis"):
        studio.design_lpv(two)


def test_the_structure_without_dampers(two, without):
    assert np.all(without["low_force"] == 0) and np.all(without["mid_force"] == 0)
    assert without.voltage.shape[0] == 2


def test_generated_c_commands_every_damper(two, motion, tmp_path):
    """Code generation: the problem's raw channels in, one voltage per damper out, equal to the
    Python twin and to the controller in the compiled simulator."""
    from studio.codegen import GeneratedController, ReferenceController, generate

    ctl = resolve("clipped_optimal", two)
    code = generate(ctl, two, tmp_path / "c")
    assert [ch["name"] for ch in code.manifest["inputs"]] == list(two.sensors.raw_names)
    assert code.manifest["n_outputs"] == 2 and code.manifest["output_range"] == [0.0, [4.0, 6.0]]
    c = GeneratedController(tmp_path / "c")
    loop_c = simulate(two, motion, c)
    loop_py = simulate(two, motion, ctl)
    np.testing.assert_allclose(loop_c.voltage, loop_py.voltage, atol=1e-9)
    twin = ReferenceController(ctl, two)
    c.reset()
    raw = np.array([[1e-3, 2e-3, 0.3, -0.4], [1.5e-3, 2.5e-3, 0.2, -0.1]]).T
    for k in range(raw.shape[1]):
        np.testing.assert_array_equal(c.step(raw[:, k]), twin.step(raw[:, k]))
