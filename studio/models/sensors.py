"""The paper's sensors as a discrete-time CasADi model at the sampling rate.

Raw channels (in this order): laser displacement of the base and of the first floor relative to
the table (m), accelerometers on the base and on the second (top) floor, absolute (m/s^2).
Each goes through the same second-order Butterworth low-pass (18 Hz, bilinear transform with
pre-warping, at 500 Hz); the base velocity is the backward difference of the filtered base
displacement (filtered differentiation, a half-sample delay). The controller sees
:data:`MEASUREMENT_NAMES`.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

RAW_NAMES = ("base_disp_m", "floor1_disp_m", "base_acc_m_s2", "floor2_acc_m_s2")
MEASUREMENT_NAMES = RAW_NAMES + ("base_vel_m_s",)
N_RAW = len(RAW_NAMES)
N_MEAS = len(MEASUREMENT_NAMES)


@dataclass(frozen=True)
class SensorSpec:
    """Sampling and filtering of the paper's sensors, and optional noise levels (1 sigma)."""

    sample_rate_hz: float = 500.0
    lowpass_hz: float = 18.0
    noise_disp_m: float = 2.0e-5
    noise_acc_m_s2: float = 0.01

    @property
    def dt(self) -> float:
        """Sample interval (s)."""
        return 1.0 / self.sample_rate_hz


def lowpass_ss(cutoff_hz: float, fs_hz: float, order: int = 2):
    """Discrete state space (A, B, C, D) of a Butterworth low-pass (bilinear, pre-warped)."""
    from scipy import signal  # imported here: scipy.signal costs about a second at start-up

    b, a = signal.butter(order, cutoff_hz, fs=fs_hz)
    return signal.tf2ss(b, a)


@dataclass(frozen=True)
class SensorModel:
    """Low-pass filters on the four raw channels and the velocity estimator.

    State layout: ``[filter states of channel 0, ..., channel 3, previous filtered x_b]``.
    """

    spec: SensorSpec

    @property
    def filter(self):
        return lowpass_ss(self.spec.lowpass_hz, self.spec.sample_rate_hz)

    @property
    def n_filter(self) -> int:
        return self.filter[0].shape[0]

    @property
    def n_states(self) -> int:
        return N_RAW * self.n_filter + 1

    def initial_state(self) -> np.ndarray:
        return np.zeros(self.n_states)

    def noise_std(self) -> np.ndarray:
        s = self.spec
        return np.array([s.noise_disp_m, s.noise_disp_m, s.noise_acc_m_s2, s.noise_acc_m_s2])

    def step_function(self) -> ca.Function:
        """``(state, raw[4]) -> (state_next, measurements[5])``."""
        A, B, C, D = (ca.DM(m) for m in self.filter)
        nf = self.n_filter
        s = ca.SX.sym("s", self.n_states)
        raw = ca.SX.sym("raw", N_RAW)
        nxt, out = [], []
        for i in range(N_RAW):
            xi = s[i * nf:(i + 1) * nf]
            nxt.append(ca.mtimes(A, xi) + B * raw[i])
            out.append(ca.mtimes(C, xi) + D * raw[i])
        xb_prev = s[-1]
        vel = (out[0] - xb_prev) * self.spec.sample_rate_hz
        nxt.append(out[0])
        return ca.Function("sensors", [s, raw], [ca.vertcat(*nxt), ca.vertcat(*out, vel)],
                           ["s", "raw"], ["s_next", "meas"])
