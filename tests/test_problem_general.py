"""Problem files beyond the paper's testbed: storey-by-storey structures with Rayleigh or modal
damping, fixed-base or base-isolated; dampers as data (units, levels, several); sensors as data;
the checks that refuse what the sampled loop cannot simulate; the [reproduce] table."""

import copy
import tomllib

import numpy as np
import pytest

from studio.errors import StudioInputError
from studio.models.structure import ShearBuilding, chain_stiffness, rayleigh_damping
from studio.problem import default_problem_path, load_problem, problem_from_dict, problem_to_dict

PAPER = tomllib.loads(default_problem_path().read_text())

FIVE_STOREY = {
    "structure": {"kind": "fixed-base", "floor_masses_kg": [300.0, 300.0, 280.0, 280.0, 250.0],
                  "story_stiffnesses_n_m": [4.0e5, 3.6e5, 3.2e5, 2.8e5, 2.4e5],
                  "damping": "rayleigh", "damping_ratio": 0.02},
    "dampers": [
        {"name": "mr1", "model": "modified-bingham", "between": [0, 1], "f_a": 40.0, "f_b": 30.0, "c_0": 900.0,
         "c_0v": 400.0, "v_0": 0.3, "v_max": 5.0, "stroke_m": 0.03},
        {"name": "mr2", "model": "bouc-wen", "units": "N-cm", "between": ["floor1", "floor2"], "force_scale": 0.1,
         "voltage_scale": 0.45, "v_max": 5.0, "stroke_m": 0.03},
    ],
    "sensors": {"channels": [{"measure": "acceleration", "at": "floor1"}, {"measure": "acceleration", "at": 5},
                             {"measure": "displacement", "at": "floor1"},
                             {"measure": "displacement", "at": "floor2", "lowpass_hz": 0.0},
                             {"measure": "damper-force", "damper": "mr1", "noise": 0.5, "sample_rate_hz": 250.0}]},
    "cases": [{"record": "el-centro", "pga_g": 0.3}],
}


def five_storey(**changes):
    data = copy.deepcopy(FIVE_STOREY)
    for key, value in changes.items():
        data[key] = value
    return problem_from_dict(data, "five.toml")


def test_storeys_and_rayleigh_damping_build_the_matrices():
    p = five_storey()
    st = p.structure
    np.testing.assert_array_equal(st.mass, np.diag([300.0, 300.0, 280.0, 280.0, 250.0]))
    np.testing.assert_array_equal(st.stiffness, chain_stiffness([4.0e5, 3.6e5, 3.2e5, 2.8e5, 2.4e5]))
    np.testing.assert_allclose(st.damping, rayleigh_damping(st.mass, st.stiffness, 0.02), rtol=1e-14)
    zeta = ShearBuilding.from_spec(st).modal().damping_ratios
    assert zeta[0] == pytest.approx(0.02, rel=1e-6) and zeta[1] == pytest.approx(0.02, rel=1e-6)
    assert zeta[4] > 0.02  # Rayleigh: stiffness-proportional damping grows with frequency
    assert st.levels == ("floor1", "floor2", "floor3", "floor4", "floor5")
    assert st.stories == ("story1", "story2", "story3", "story4", "story5")


def test_modal_damping_gives_every_mode_its_ratio():
    data = copy.deepcopy(FIVE_STOREY)
    data["structure"].pop("damping_ratio")
    data["structure"].update(damping="modal", damping_ratios=[0.01, 0.02, 0.03, 0.04, 0.05])
    st = problem_from_dict(data, "five.toml").structure
    np.testing.assert_allclose(ShearBuilding.from_spec(st).modal().damping_ratios, [0.01, 0.02, 0.03, 0.04, 0.05],
                               rtol=1e-6)


def test_dampers_as_data_units_levels_and_names():
    p = five_storey()
    mr1, mr2 = p.dampers
    assert (mr1.between, mr2.between) == ((0, 1), (1, 2))
    # N-cm converted to SI: Spencer's defaults are in SI already, the given ones scale like them
    assert mr2.params["force_scale"] == 0.1 and mr2.params["c0a"] == 2100.0
    np.testing.assert_array_equal(p.structure.damper_location, [[-1, 1], [0, -1], [0, 0], [0, 0], [0, 0]])
    data = copy.deepcopy(FIVE_STOREY)
    data["dampers"][1].update(c0a=21.0, gamma=363.0, x0=14.3)
    mr2 = problem_from_dict(data, "five.toml").dampers[1]
    assert mr2.params["c0a"] == pytest.approx(2100.0) and mr2.params["gamma"] == pytest.approx(3.63e6)
    assert mr2.params["x0"] == pytest.approx(0.143)


@pytest.mark.parametrize("change, message", [
    (lambda d: d["dampers"][1].update(between=[0, 2]), "upper = lower \\+ 1"),
    (lambda d: d["dampers"][1].update(between=["floor1", "roof"]), "names level 'roof'"),
    (lambda d: d["dampers"][1].update(units="furlongs"), "field 'units' is 'furlongs'"),
    (lambda d: d["dampers"][1].update(name="mr1"), "damper name 'mr1' used twice"),
    (lambda d: d["dampers"][1].update(name="floor2"), "is a level's name"),
    (lambda d: d["dampers"][1].pop("between"), "need 'between'"),
    (lambda d: d["structure"].update(floor_masses_kg=[1.0, 2.0]), "story_stiffnesses_n_m' must be 2"),
    (lambda d: d["structure"].update(damping="viscous"), "field 'damping' is 'viscous'"),
    (lambda d: d["structure"].update(mass_kg=np.eye(5).tolist()), "give one of the fields 'mass_kg' and"),
    (lambda d: d["sensors"]["channels"].append({"measure": "acceleration", "at": "floor9"}), "names level 'floor9'"),
    (lambda d: d["sensors"]["channels"].append({"measure": "strain", "at": 1}), "field 'measure' is 'strain'"),
    (lambda d: d["sensors"]["channels"].append({"measure": "damper-force", "damper": "mr7"}), "must name a damper"),
    (lambda d: d["sensors"]["channels"].append({"measure": "acceleration", "at": 5}), "measured twice"),
    (lambda d: d["sensors"]["channels"][0].update(sample_rate_hz=300.0), "must divide the loop rate"),
    (lambda d: d["sensors"]["channels"][0].update(lowpass_hz=400.0), "below the Nyquist"),
    (lambda d: d["sensors"]["channels"][0].update(gain=2.0), "unknown field 'gain'"),
])
def test_bad_general_fields_are_named(change, message):
    data = copy.deepcopy(FIVE_STOREY)
    change(data)
    with pytest.raises(StudioInputError, match=message):
        problem_from_dict(data, "five.toml")


def test_the_loop_refuses_what_it_cannot_resolve():
    stiff = copy.deepcopy(FIVE_STOREY)
    stiff["structure"]["story_stiffnesses_n_m"] = [4.0e9] * 5   # modes far above the 250 Hz Nyquist frequency
    with pytest.raises(StudioInputError, match="above the Nyquist frequency 250 Hz.*raise \\[sensors\\] "
                                               "sample_rate_hz above"):
        problem_from_dict(stiff, "five.toml")
    # a mode below Nyquist but too fast for one RK4 step per sample: the message names the substeps needed
    fast = copy.deepcopy(FIVE_STOREY)
    fast["structure"]["story_stiffnesses_n_m"] = [7.0e7] * 5   # about 150 Hz: below Nyquist
    fast["simulation"] = {"substeps": 1}
    with pytest.raises(StudioInputError, match="set \\[simulation\\] substeps >= (\\d+)") as exc:
        problem_from_dict(fast, "five.toml")
    needed = int(str(exc.value).rsplit(" ", 1)[-1])
    fast["simulation"] = {"substeps": needed}
    r = ShearBuilding.from_spec(problem_from_dict(fast, "five.toml").structure).loop_resolution(500.0, needed)
    assert r.ok and r.lambda_h <= 0.8


def test_sensors_as_data_layout_and_velocities():
    p = five_storey()
    s = p.sensors
    assert s.raw_names == ("floor1_acc_m_s2", "floor5_acc_m_s2", "floor1_disp_m", "floor2_disp_m", "mr1_force_n")
    # mr1 (ground-floor1) from the floor1 laser; mr2 (floor1-floor2) from the difference of two lasers
    assert s.measurement_names[5:] == ("floor1_vel_m_s", "mr2_vel_m_s")
    assert s.velocity_of(0) == "floor1_vel_m_s" and s.velocity_of(1) == "mr2_vel_m_s"
    assert [c.noise for c in s.channels] == [None, None, None, None, 0.5]


def test_the_paper_problem_in_the_new_schema_is_the_same_problem(tmp_path):
    """The legacy single-damper schema is the special case of the general one."""
    old = load_problem()
    data = copy.deepcopy(PAPER)
    damper = data.pop("damper")
    data["structure"].pop("damper_location")
    data["dampers"] = [{**damper, "between": ["ground", "base"]}]
    data["sensors"]["channels"] = [{"measure": "displacement", "at": "base"}, {"measure": "displacement", "at": 2},
                                   {"measure": "acceleration", "at": "base"}, {"measure": "acceleration", "at": 3}]
    new = problem_from_dict(data, str(tmp_path / "p.toml"))
    assert new.fingerprint() == old.fingerprint()
    back = problem_from_dict(problem_to_dict(new), "round-trip")
    assert back.fingerprint() == old.fingerprint()
    for key in ("mass", "damping", "stiffness", "damper_location", "ground_influence"):
        np.testing.assert_array_equal(getattr(back.structure, key), getattr(old.structure, key))


def test_round_trip_of_a_general_problem():
    p = five_storey()
    back = problem_from_dict(problem_to_dict(p), "round-trip")
    assert back.fingerprint() == p.fingerprint()
    assert back.sensors.measurement_names == p.sensors.measurement_names


def test_reproduce_table_is_parsed_and_checked():
    data = copy.deepcopy(FIVE_STOREY)
    data["reproduce"] = {"controllers": ["without", {"label": "half", "spec": "passive:2.5"}], "sections": ["cases"],
                         "published": [{"label": "half", "record": "el-centro", "pga_g": 0.3,
                                        "peak_disp_cm": [1, 2, 3, 4, 5]}]}
    rp = problem_from_dict(data, "five.toml").reproduce
    assert rp.controllers == (("without", "without"), ("half", "passive:2.5")) and rp.sections == ("cases",)
    assert rp.published[0].values == {"peak_disp_cm": [1.0, 2.0, 3.0, 4.0, 5.0]}
    data["reproduce"]["sections"] = ["casse"]
    with pytest.raises(StudioInputError, match="unknown section 'casse' .did you mean 'cases'"):
        problem_from_dict(data, "five.toml")
    data["reproduce"]["sections"] = ["cases"]
    data["reproduce"]["published"][0]["label"] = "full"
    with pytest.raises(StudioInputError, match="label 'full' is none of the controllers"):
        problem_from_dict(data, "five.toml")
