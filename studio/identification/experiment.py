"""The paper's identification experiment, simulated (paper section III).

The testbed stands on the shaker with the damper connected; the table plays a 1-10 Hz chirp of
varying amplitude for 70 s while the damper voltage is a 2 Hz sine between 0 and 5 V; the
channels are sampled at 500 Hz. The "truth" damper inside the simulated plant is selectable:
the modified Bingham model (the paper's values by default) or Spencer's Bouc-Wen model (model
mismatch).

The experiment is the problem's ``[design.identification]`` settings. Chirp amplitude:
``peak_table_acc_m_s2 = 2.0`` m/s^2 (the default) puts the base (damper) velocity in the paper's
range -- peak about 0.25 m/s, 99th percentile about 0.21 m/s with the modified Bingham truth --
and keeps every limit: table stroke 61 mm (limit 75 mm), table velocity 0.22 m/s (0.838 m/s),
acceleration 2 m/s^2 (24.5 m/s^2), base drift 18 mm (damper stroke 20 mm). 3 m/s^2 would
exceed the table stroke (92 mm) and the damper stroke. ``tests/test_identification_experiment.py``
checks these figures.

Measured signals are the *raw* plant outputs at the samples (the simulator's causal sensor
filters are bypassed: identification filters offline, zero-phase), plus seeded white noise:
``voltage_noise_v`` on the voltage and the problem's sensor levels on displacements
(laser, 2e-5 m) and accelerations (1 mg = 0.01 m/s^2). The table acceleration written beside
them is the commanded chirp (noise-free, as a shaker controller knows it).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from studio.controllers.open_loop import SineVoltage
from studio.errors import StudioInputError
from studio.identification.signals import ForceData, MeasuredSignals
from studio.problem import Problem

TRUTH_MODELS = ("modified-bingham", "bouc-wen", "bingham")


@dataclass(frozen=True)
class NoiseLevels:
    """Standard deviations of the white sensor noise (SI units); zeros for noise-free data."""

    disp_m: float = 0.0
    acc_m_s2: float = 0.0
    voltage_v: float = 0.0

    @classmethod
    def realistic(cls, problem: Problem) -> "NoiseLevels":
        """The problem's sensor levels (laser, accelerometer) and the voltage noise of its
        ``[design.identification]`` settings."""
        return cls(problem.sensors.noise_disp_m, problem.sensors.noise_acc_m_s2,
                   problem.design.identification.voltage_noise_v)

    def as_dict(self) -> dict:
        return {"disp_m": self.disp_m, "acc_m_s2": self.acc_m_s2, "voltage_v": self.voltage_v}


@dataclass(frozen=True)
class Experiment:
    """A simulated identification experiment.

    ``signals`` is what a lab would record; ``truth`` the plant's own damper velocity, voltage
    and force at the samples (unfiltered, noise-free), for checking the reconstruction.
    """

    signals: MeasuredSignals
    truth: ForceData
    truth_model: str
    truth_params: dict
    noise: NoiseLevels
    noise_seed: int | None
    peak_acc_m_s2: float
    info: dict = field(default_factory=dict)


def simulate_experiment(problem: Problem, truth: str = "modified-bingham", truth_params: dict | None = None,
                        noise: NoiseLevels | None = None, noise_seed: int | None = 0,
                        peak_acc_m_s2: float | None = None, duration_s: float | None = None,
                        chirp_seed: int | None = None) -> Experiment:
    """Simulate the paper's chirp experiment and record the testbed's channels.

    Parameters
    ----------
    problem : the testbed (structure, sensors; its damper parameters are the truth's defaults
        when ``truth`` is the problem's damper model)
    truth : damper model inside the plant: ``modified-bingham``, ``bouc-wen`` or ``bingham``
    truth_params : parameters overriding the truth model's
    noise : sensor noise levels; default :meth:`NoiseLevels.realistic`
    noise_seed : seed of the noise generator
    peak_acc_m_s2 : chirp peak table acceleration (m/s^2); default the problem's
        ``[design.identification] peak_table_acc_m_s2``
    duration_s : chirp length (s); default the problem's ``duration_s`` (70 s in the paper)
    chirp_seed : random start phase of the chirp (None: phase 0)
    """
    from studio.excitation import chirp, check_shaker
    from studio.simulation.simulate import build_plant, simulate

    if truth not in TRUTH_MODELS:
        raise StudioInputError(f"unknown truth damper model {truth!r}; known: {', '.join(TRUTH_MODELS)}")
    damper = problem.single_damper("the identification experiment")
    if damper.between != (0, 1):
        raise StudioInputError(f"{problem.source or 'problem'}: the identification experiment records the lowest "
                               "level (the damper's) and the one above: the damper must connect the ground and level 1, "
                               f"not {damper.between}")
    dt = problem.sensors.dt
    noise = NoiseLevels.realistic(problem) if noise is None else noise
    ex = problem.design.identification
    peak_acc_m_s2 = ex.peak_table_acc_m_s2 if peak_acc_m_s2 is None else peak_acc_m_s2
    duration_s = ex.duration_s if duration_s is None else duration_s
    motion = chirp(ex.chirp_f0_hz, ex.chirp_f1_hz, duration_s, dt, peak_acc_m_s2, seed=chirp_seed)
    plant = build_plant(problem, damper_model=truth, damper_params=truth_params)
    voltage = SineVoltage(ex.voltage_freq_hz, ex.voltage_offset_v, ex.voltage_amplitude_v, dt)
    # noise_seed=None: the simulator's own noise feeds only the controller's (causal) sensor
    # model, which the open-loop voltage ignores; the recorded channels get noise below
    res = simulate(problem, motion, voltage, plant=plant, noise_seed=None)
    q = res.states
    n = res.time.size
    rng = np.random.default_rng(noise_seed)
    std = np.array([noise.disp_m, noise.disp_m, noise.acc_m_s2, noise.voltage_v])
    raw = np.vstack([q[0], q[1], res["acc_base"], res.voltage])
    noisy = raw + rng.standard_normal((4, n)) * std[:, None]
    signals = MeasuredSignals(res.time, noisy[0], noisy[1], noisy[2], noisy[3], table_acc=res.ground_acc,
                              source=f"simulated chirp experiment (truth {truth}, noise seed {noise_seed})")
    true = ForceData(res.time, res["damper_velocity"], res.voltage, res["damper_force"],
                     source=f"simulated truth ({truth})")
    shaker = check_shaker(motion)
    info = {"shaker": shaker.message(), "shaker_ok": shaker.ok,
            "peak_base_velocity_m_s": float(np.max(np.abs(res["damper_velocity"]))),
            "p99_base_velocity_m_s": float(np.percentile(np.abs(res["damper_velocity"]), 99)),
            "peak_base_drift_m": float(np.max(np.abs(res[f"drift_{problem.structure.stories[0]}"]))),
            "damper_stroke_m": problem.damper.stroke_m, "substeps": res.info.get("substeps"),
            "motion": motion.source}
    return Experiment(signals, true, truth, dict(plant.damper.params), noise, noise_seed, float(peak_acc_m_s2), info)
