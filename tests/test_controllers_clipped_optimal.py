"""Clipped-optimal control: design checks, the estimator against the true state, the switching
law, and the closed loop on El Centro against the structure without damper."""

import dataclasses
import json

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

from studio.controllers import registry
from studio.controllers.clipped_optimal import (FORMAT, FORMAT_VERSION, ClippedOptimal, ClippedOptimalDesign,
                                                design_clipped_optimal)
from studio.synthesis.sampled import sampled_cost, van_loan_noise
from studio.controllers.passive import Passive
from studio.errors import StudioInputError
from studio.excitation import load_record
from studio.simulation.simulate import build_plant, simulate

SETTLE_S = 1.0  # transient of the estimator from rest, excluded from tracking errors


def _motion(problem, record, pga_g):
    return load_record(record).scaled_to_pga(pga_g).time_scaled(problem.simulation.time_scale)


def _rel_rms_error(estimate, truth):
    return float(np.sqrt(np.mean((estimate - truth) ** 2)) / np.sqrt(np.mean(truth**2)))


@pytest.fixture(scope="module")
def design(problem):
    return design_clipped_optimal(problem)


@pytest.fixture(scope="module")
def controller(design):
    return ClippedOptimal(design)


@pytest.fixture(scope="module")
def el_centro_06(problem, controller):
    """Noise-free closed loop on El Centro 0.6 g, with the controller replayed on its measurements."""
    result = simulate(problem, _motion(problem, "el-centro", 0.6), controller)
    return result, controller.replay(result.measurements)


def test_kalman_predictor_is_stable(design):
    rho = np.abs(design.estimator_eigenvalues())
    assert rho.max() < 0.999, rho.max()
    # the ground-acceleration and filter states make it faster than the structure's own modes
    structure_rho = np.abs(np.linalg.eigvals(design.A[:6, :6])).max()
    assert rho.max() < structure_rho


def test_lqr_closed_loop_is_stable(design):
    assert np.abs(design.lqr_eigenvalues()).max() < 1.0
    assert np.real(design.lqr_eigenvalues_continuous()).max() < 0.0
    # the regulator adds damping: every closed-loop mode decays faster than the open-loop slowest one
    open_loop = np.real(np.linalg.eigvals(design.A_struct)).max()
    assert np.real(design.lqr_eigenvalues_continuous()).max() < open_loop


def test_sampled_data_lqr_converges_to_continuous(problem, design):
    rel = lambda K: np.abs(K - design.K_continuous).max() / np.abs(design.K_continuous).max()  # noqa: E731
    fast = dataclasses.replace(problem, sensors=dataclasses.replace(problem.sensors, sample_rate_hz=10000.0))
    assert rel(design_clipped_optimal(fast).K) < 0.2 * rel(design.K)
    assert rel(design_clipped_optimal(fast).K) < 0.01


def test_van_loan_integrals_match_quadrature(design):
    A, Bw, BF = design.A_struct, design.B_ground_struct, design.B_force_struct
    dt = 0.002
    W = 3.0 * Bw @ Bw.T
    quad = scipy.integrate.quad_vec(lambda t: scipy.linalg.expm(A * t) @ W @ scipy.linalg.expm(A.T * t), 0, dt)[0]
    assert np.allclose(van_loan_noise(A, W, dt), quad, rtol=1e-9, atol=1e-14 * np.abs(quad).max())
    Q, N, R = np.diag([1.0, 2, 3, 0.1, 0.2, 0.3]), np.full((6, 1), 0.01), np.array([[0.5]])
    Ab = np.block([[A, BF], [np.zeros((1, 7))]])
    Wb = np.block([[Q, N], [N.T, R]])
    quad = scipy.integrate.quad_vec(lambda t: scipy.linalg.expm(Ab.T * t) @ Wb @ scipy.linalg.expm(Ab * t), 0, dt)[0]
    Qd, Nd, Rd, Ad, Bd = sampled_cost(A, BF, Q, N, R, dt)
    assert np.allclose(np.block([[Qd, Nd], [Nd.T, Rd]]), quad, rtol=1e-9, atol=1e-14)
    assert np.allclose(Ad, scipy.linalg.expm(A * dt))


def test_estimator_tracks_true_state_noise_free(problem, el_centro_06):
    result, rep = el_centro_06
    assert np.array_equal(rep["voltage"], result.voltage)  # the replay is the same controller
    k0 = int(SETTLE_S / result.dt)
    X, Z = result.states[:6, k0:], rep["z_filt"][:6, k0:]
    disp = [_rel_rms_error(Z[i], X[i]) for i in range(3)]
    vel = [_rel_rms_error(Z[i], X[i]) for i in range(3, 6)]
    assert max(disp) < 0.03, disp            # measured: 1.4 %, 0.9 %, 0.7 %
    assert max(vel) < 0.35, vel              # measured: 23 %, 14 %, 12 % (limited by the design noise)
    # the estimate compensates the 18 Hz filter's delay: better than the sensor's own base velocity
    meas_vel = _rel_rms_error(result.measurements[4, k0:], X[0 + 3])
    assert vel[0] < 0.7 * meas_vel, (vel[0], meas_vel)
    # the Kalman-corrected damper force tracks the plant's force (at the voltage it saw) better
    # than the force model on the measured velocity
    plant = build_plant(problem)
    v_prev = np.r_[0.0, result.voltage[:-1]]
    Y = np.asarray(plant.outputs.map(result.time.size)(result.states, v_prev[None, :], result.ground_acc[None, :]))
    F = Y[plant.output_names.index("damper_force")]
    err_model = np.sqrt(np.mean((rep["f_model"] - F) ** 2))
    err_corr = np.sqrt(np.mean((rep["f_corrected"] - F) ** 2))
    assert err_corr < 0.5 * err_model, (err_corr, err_model)


def test_estimator_error_shrinks_with_the_design_noise(problem, el_centro_06):
    """Lower design noise -> higher gain -> smaller error: the estimator model matches the plant."""
    result, rep = el_centro_06
    s = problem.sensors
    quiet = dataclasses.replace(problem, sensors=dataclasses.replace(s, noise_disp_m=0.05 * s.noise_disp_m,
                                                                      noise_acc_m_s2=0.05 * s.noise_acc_m_s2))
    c = ClippedOptimal(design_clipped_optimal(quiet))
    r2 = simulate(quiet, _motion(quiet, "el-centro", 0.6), c)
    rep2 = c.replay(r2.measurements)
    k0 = int(SETTLE_S / result.dt)
    for i in (0, 3):
        nominal = _rel_rms_error(rep["z_filt"][i, k0:], result.states[i, k0:])
        low = _rel_rms_error(rep2["z_filt"][i, k0:], r2.states[i, k0:])
        assert low < 0.5 * nominal, (i, low, nominal)
    assert _rel_rms_error(rep2["z_filt"][0, k0:], r2.states[0, k0:]) < 0.005


def test_switching_law_gives_only_zero_or_vmax(design, el_centro_06):
    result, rep = el_centro_06
    v = result.voltage
    assert set(np.unique(v)) == {0.0, design.v_max[0]}
    on = (rep["f_c"] - rep["f"]) * rep["f"] > 0
    assert np.array_equal(v == design.v_max[0], on)
    assert 0.02 < on.mean() < 0.9


@pytest.mark.parametrize("pga_g", [0.2, 0.6])
def test_closed_loop_reduces_peak_floor2_acceleration(problem, controller, pga_g):
    m = _motion(problem, "el-centro", pga_g)
    co = simulate(problem, m, controller)
    without = simulate(problem, m, Passive(0.0), plant=build_plant(problem, damper=False))
    passive = simulate(problem, m, Passive(4.0))
    peak = {k: float(np.abs(r["acc_floor2"]).max()) for k, r in
            (("clipped_optimal", co), ("without", without), ("passive_4V", passive))}
    drift = {k: float(np.abs(r["drift_base"]).max()) for k, r in
             (("clipped_optimal", co), ("without", without), ("passive_4V", passive))}
    print(f"El Centro {pga_g} g peak acc_floor2 (m/s^2) {peak}; peak base drift (m) {drift}")
    assert np.all(np.isfinite(co.states))
    assert peak["clipped_optimal"] < 0.75 * peak["without"]  # measured: 0.58 (0.2 g), 0.62 (0.6 g)
    assert drift["clipped_optimal"] < drift["without"]


def test_closed_loop_lowers_its_own_objective_below_any_constant_voltage(problem, design, el_centro_06):
    """The LQR objective (weighted mean square of top-floor acceleration and base drift) is what
    the switching serves: it must come out below every passive voltage of the same device."""
    result, _ = el_centro_06
    w = design.weights
    J = lambda r: float(np.mean(w["q_acc"] * r["acc_floor2"] ** 2 + w["q_drift"] * r["drift_base"] ** 2))  # noqa: E731
    m = _motion(problem, "el-centro", 0.6)
    passive = {v: J(simulate(problem, m, Passive(v))) for v in (0.0, 4.0, 8.0)}
    print(f"El Centro 0.6 g objective: clipped-optimal {J(result):.4f}, passive {passive}")
    assert J(result) < 0.98 * min(passive.values())  # measured: 0.0289 vs 0.0311 (4 V)


def test_design_json_roundtrip_and_registry(problem, design, tmp_path):
    path = design.save(tmp_path / "co.json")
    back = ClippedOptimalDesign.load(path)
    for name in ("K", "K_continuous", "A", "B_interval", "B_measured", "H", "D_measured", "M"):
        assert np.array_equal(getattr(back, name), getattr(design, name)), name
    assert back.weights == design.weights and back.state_names == design.state_names
    setup = registry.resolve(f"clipped_optimal:{path}", problem)
    assert setup.name == "clipped_optimal" and setup.damper
    assert np.array_equal(setup.design.M, design.M)
    assert "clipped_optimal" in registry.known_kinds()
    meas = np.array([1e-3, 2e-3, 0.5, -0.3, 0.02])
    a, b = ClippedOptimal(back), ClippedOptimal(design)
    assert [a.step(meas) for _ in range(5)] == [b.step(meas) for _ in range(5)]


def test_bad_design_file_names_the_field(problem, design, tmp_path):
    from studio.fileio import write_artifact

    data = design.to_dict()
    data["M"] = data["M"][:-1]
    bad = write_artifact(tmp_path / "bad.json", FORMAT, FORMAT_VERSION, data)
    with pytest.raises(StudioInputError, match="'M'"):
        ClippedOptimalDesign.load(bad)
    # a file edited after it was written is refused: its content hash no longer matches
    good = design.save(tmp_path / "good.json")
    import re

    text = re.sub(r'"acc_weight": [-+0-9.eE]+', '"acc_weight": 1234.5', good.read_text(), count=1)
    assert '"acc_weight": 1234.5' in text
    good.write_text(text)
    with pytest.raises(StudioInputError, match="content_sha256"):
        ClippedOptimalDesign.load(good)
    bad.write_text(json.dumps(design.to_dict()))
    with pytest.raises(StudioInputError, match="field 'format' is None"):
        ClippedOptimalDesign.load(bad)
    with pytest.raises(StudioInputError, match="not found"):
        registry.resolve(f"clipped_optimal:{tmp_path / 'missing.json'}", problem)
    (tmp_path / "junk.json").write_text("{not json")
    with pytest.raises(StudioInputError, match="not valid JSON"):
        ClippedOptimalDesign.load(tmp_path / "junk.json")


def test_bad_design_input(problem):
    with pytest.raises(StudioInputError, match="force_weight"):
        design_clipped_optimal(problem, force_weight=-1.0)
    with pytest.raises(StudioInputError, match="velocity_source"):
        design_clipped_optimal(problem, velocity_source="guessed")
    # no velocity channel for a model-based force: refused with a message naming the damper and the way out
    no_velocity = dataclasses.replace(problem, sensors=dataclasses.replace(problem.sensors, velocities=()))
    with pytest.raises(StudioInputError, match="velocity of damper 'damper'.*velocity_source"):
        design_clipped_optimal(no_velocity)
    assert design_clipped_optimal(no_velocity, velocity_source="estimated").velocity_inputs == ("",)


# -- the continuous voltage law and the estimator's channels -----------------------------------
@pytest.fixture(scope="module")
def continuous(problem):
    """The continuous law on El Centro 0.6 g, replayed on its own measurements."""
    ctl = ClippedOptimal(design_clipped_optimal(problem, voltage_law="continuous"))
    result = simulate(problem, _motion(problem, "el-centro", 0.6), ctl)
    return ctl, result, ctl.replay(result.measurements)


def test_continuous_law_sets_the_voltage_whose_model_force_is_the_desired_one(problem, continuous):
    ctl, result, rep = continuous
    design = ctl.design
    assert design.voltage_law == "continuous"
    v = result.voltage
    np.testing.assert_array_equal(rep["voltage"], v)
    # the damper model at the measured base velocity (velocity_source = "measured")
    vel = result.measurements[list(result.measurement_names).index(design.velocity_inputs[0])]
    damper = design.damper()
    f0, f1 = damper.force(vel, 0.0), damper.force(vel, 1.0)
    expected = np.where(f1 == f0, 0.0, np.clip((rep["f_c"] - f0) / np.where(f1 == f0, 1.0, f1 - f0), 0.0, 8.0))
    np.testing.assert_allclose(v, expected, rtol=1e-9, atol=1e-9)
    # a law of many levels, not a switch: most of the voltages lie strictly between 0 and 8 V
    middle = (v > 1e-6) & (v < 8.0 - 1e-6)
    assert 0.05 < middle.mean() and 0.05 < (v < 1e-6).mean() < 0.95, (middle.mean(), (v < 1e-6).mean())
    # where it sets a voltage inside the range, the model force is the desired force
    k = np.flatnonzero(middle)
    np.testing.assert_allclose(damper.force(vel[k], v[k]), rep["f_c"][k], rtol=1e-7, atol=1e-6)


def test_continuous_law_lowers_its_own_objective_below_any_constant_voltage(problem, continuous):
    ctl, result, _ = continuous
    w = ctl.design.weights
    J = lambda r: float(np.mean(w["q_acc"] * r["acc_floor2"] ** 2 + w["q_drift"] * r["drift_base"] ** 2))  # noqa: E731
    m = _motion(problem, "el-centro", 0.6)
    passive = {v: J(simulate(problem, m, Passive(v))) for v in (0.0, 2.0, 4.0, 8.0)}
    print(f"El Centro 0.6 g objective: continuous law {J(result):.4f}, passive {passive}")
    assert J(result) < min(passive.values())


def test_continuous_law_design_file_and_batched_twin(problem, continuous, tmp_path):
    from studio.simulation.batch import BatchCase, simulate_batch

    ctl, result, _ = continuous
    back = ClippedOptimalDesign.load(ctl.design.save(tmp_path / "co.json"))
    assert back.voltage_law == "continuous"
    resolved = registry.resolve(f"clipped_optimal:{tmp_path / 'co.json'}", problem)
    m = _motion(problem, "el-centro", 0.6)
    again = simulate(problem, m, resolved)
    np.testing.assert_array_equal(again.voltage, result.voltage)
    # the batched roll-out (the parametric twin, its own family) gives the same peaks
    switched = ClippedOptimal(design_clipped_optimal(problem))
    batched = simulate_batch(problem, [BatchCase(m, resolved), BatchCase(m, switched)])
    peak = float(np.abs(result["acc_floor2"]).max()) * 100.0
    assert batched[0]["peak_acc2_cm_s2"] == pytest.approx(peak, rel=1e-9)
    assert batched[1]["peak_acc2_cm_s2"] != pytest.approx(peak, rel=1e-3)  # the switched law is another family
    # a design file from before the option loads as the switched law
    data = ctl.design.to_dict()
    del data["voltage_law"]
    assert ClippedOptimalDesign.from_dict(data).voltage_law == "switched"
    data["voltage_law"] = "smooth"
    with pytest.raises(StudioInputError, match="'voltage_law' is 'smooth'"):
        ClippedOptimalDesign.from_dict(data)


def test_estimator_channels_choose_what_the_filter_reads(problem):
    d = design_clipped_optimal(problem, estimator_channels=("floor2_acc_m_s2", "base_disp_m"))
    assert d.estimator_inputs == ("base_disp_m", "floor2_acc_m_s2")  # in the problem's order
    assert d.H.shape[0] == 2 and d.inputs == ("base_disp_m", "floor2_acc_m_s2", "base_vel_m_s")
    assert np.max(np.abs(d.estimator_eigenvalues())) < 1
    ctl = ClippedOptimal(d, measurements=problem.sensors.measurement_names)
    motion = _motion(problem, "el-centro", 0.4)
    r = simulate(problem, motion, ctl)
    without = simulate(problem, motion, Passive(0.0), plant=build_plant(problem, damper=False))
    assert np.abs(r["acc_floor2"]).max() < 0.8 * np.abs(without["acc_floor2"]).max()
    with pytest.raises(StudioInputError, match="estimator_channels names 'floor3_acc_m_s2'.*base_disp_m"):
        design_clipped_optimal(problem, estimator_channels=("floor3_acc_m_s2",))
    assert design_clipped_optimal(problem, estimator_channels=["floor2_acc_m_s2", "base_disp_m"]).H.shape[0] == 2
    with pytest.raises(StudioInputError, match="names a channel twice"):
        design_clipped_optimal(problem, estimator_channels=("base_disp_m", "base_disp_m"))
    # accelerations alone do not fix the drift: the filter has no stabilising solution, and says so
    from studio.errors import SolverError

    with pytest.raises(SolverError, match="Kalman filter"):
        design_clipped_optimal(problem, estimator_channels=("base_acc_m_s2", "floor2_acc_m_s2"))


def test_new_settings_parse_strictly_and_refuse_a_dynamic_damper_model(problem):
    from studio.settings import ClippedOptimalSettings, settings_from_table

    table = {"voltage_law": "continuous", "estimator_channels": ["base_disp_m"]}
    s = settings_from_table(ClippedOptimalSettings, table, "p.toml [design.clipped_optimal]")
    assert s.voltage_law == "continuous" and s.estimator_channels == ("base_disp_m",)
    with pytest.raises(StudioInputError, match=r"estimator_channels\[1\]' must be a string, got 3"):
        settings_from_table(ClippedOptimalSettings, {"estimator_channels": ["base_disp_m", 3]}, "p.toml")
    with pytest.raises(StudioInputError, match="'voltage_law' is 'linear'; known: switched, continuous"):
        settings_from_table(ClippedOptimalSettings, {"voltage_law": "linear"}, "p.toml")
    with pytest.raises(StudioInputError, match="internal states.*voltage_law = 'switched'"):
        design_clipped_optimal(problem.with_damper("bouc-wen"), voltage_law="continuous")
