"""The measured channels as a state estimator sees them: linear in the structure's state and the
damper forces, then through each channel's discrete sensor filter.

Clipped-optimal control and the NMPC estimate the structure's state with a Kalman filter from the
problem's displacement, acceleration and damper-displacement channels (:data:`ESTIMATOR_QUANTITIES`;
a measured damper force enters as a known input instead). For the paper's testbed these are the
four raw channels, each through the same 18 Hz filter.

Each raw channel is ``y_i = C_i xi + D_i F`` with ``xi = [q, q']`` and ``F`` the damper forces:
a displacement of level ``i`` is ``q_i``; an absolute acceleration ``q_i'' + x_g''``, which does
not see ``x_g''`` directly (``Lambda`` cancels it) but sees the damper forces; a damper
displacement is ``E_j q``. A channel sampled slower than the loop is modelled at the loop rate
(its hold is left out of the estimator's model).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from studio.errors import StudioInputError
from studio.models.sensors import SensorModel, SensorSpec
from studio.models.structure import ShearBuilding

ESTIMATOR_QUANTITIES = ("displacement", "acceleration", "damper-displacement")
#: lower bounds of the noise levels in the estimator (the filter needs a positive-definite
#: measurement covariance when a problem sets a level to zero): 1 um, 1e-4 m/s^2
MIN_NOISE = {"displacement": 1.0e-6, "damper-displacement": 1.0e-6, "acceleration": 1.0e-4}


def filter_noise_gain(A, B, C, D) -> float:
    """Output variance of a discrete SISO filter per unit white-noise input variance (sum h_k^2)."""
    P = scipy.linalg.solve_discrete_lyapunov(A, B @ B.T)
    return float((C @ P @ C.T + D @ D.T)[0, 0])


@dataclass(frozen=True)
class ChannelModel:
    """The estimator's channels: names, ``y_raw = C xi + D F`` (``C``: m x 2n, ``D``: m x n_d),
    each channel's filter ``(A, B, C, D)`` or ``None``, and its noise level (1 sigma, bounded
    below by :data:`MIN_NOISE`)."""

    names: tuple[str, ...]
    quantities: tuple[str, ...]
    C: np.ndarray
    D: np.ndarray
    filters: tuple
    noise: np.ndarray

    @property
    def m(self) -> int:
        return len(self.names)

    def filter_blocks(self):
        """``(A, B, C, D)`` of all channel filters side by side (block diagonal)."""
        same = all(f is not None for f in self.filters) and all(
            all(np.array_equal(a, b) for a, b in zip(f, self.filters[0])) for f in self.filters)
        if same:  # one filter on every channel (the paper's): kron keeps the paper's numbers bit for bit
            I = np.eye(self.m)
            return tuple(np.kron(I, x) for x in self.filters[0])
        parts = [f if f is not None else (np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.ones((1, 1)))
                 for f in self.filters]
        return tuple(scipy.linalg.block_diag(*[p[k] for p in parts]) for k in range(4))

    def noise_gains(self) -> np.ndarray:
        """The variance of each filtered channel's noise per unit raw-noise variance."""
        return np.array([filter_noise_gain(*f) if f is not None else 1.0 for f in self.filters])

    def covariance(self) -> np.ndarray:
        """Measurement covariance of the filtered channels: the raw white noise, once through its
        filter, taken as white noise with the filtered variance. (Modelling it exactly puts the
        filters' zeros at z = -1 into the Riccati pencil: there is then no stabilising solution.)"""
        gains = self.noise_gains()
        if np.all(gains == gains[0]):
            return np.diag(self.noise ** 2) * gains[0]
        return np.diag(self.noise ** 2 * gains)


def channel_model(structure: ShearBuilding, sensors: SensorSpec, who: str) -> ChannelModel:
    """The :data:`ESTIMATOR_QUANTITIES` channels of ``sensors`` on ``structure``; a clear error
    naming ``who`` when there is none."""
    A, BF, Bw = structure.state_space()
    n = structure.n_dof
    acc_rows = A[n:, :]
    E = structure.damper_selector + 0.0  # + 0.0: no negative zeros in the rows
    model = SensorModel(sensors)
    names, quantities, rows, drows, filters, noise = [], [], [], [], [], []
    for c in model.channels:
        if c.quantity not in ESTIMATOR_QUANTITIES:
            continue
        if c.quantity == "displacement":
            rows.append(np.eye(2 * n)[c.index])
            drows.append(np.zeros(structure.n_dampers))
        elif c.quantity == "acceleration":
            if abs(Bw[n + c.index, 0] + structure.Lambda[c.index]) > 1e-12:
                raise StudioInputError(f"{who}: the absolute acceleration of {c.name} depends directly on the ground "
                                       "acceleration; check the structure's ground_influence")
            rows.append(acc_rows[c.index])
            drows.append(BF[n + c.index, :])
        else:
            rows.append(np.concatenate([E[c.index], np.zeros(n)]))
            drows.append(np.zeros(structure.n_dampers))
        names.append(c.name)
        quantities.append(c.quantity)
        filters.append(model.channel_filter(c))
        noise.append(max(sensors.noise_level(c), MIN_NOISE[c.quantity]))
    if not names:
        raise StudioInputError(f"{who} estimates the structure's state from displacement, acceleration or damper-"
                               "displacement channels; the problem's sensors have none (add [[sensors.channels]])")
    return ChannelModel(tuple(names), tuple(quantities), np.vstack(rows), np.vstack(drows), tuple(filters),
                        np.array(noise))


def slowest_state(A_error: np.ndarray, names) -> str:
    """The state that dominates the slowest mode of an estimator's error dynamics: what the
    channels cannot see when that mode does not decay."""
    ev, V = np.linalg.eig(A_error)
    k = int(np.argmax(np.abs(ev)))
    return str(names[int(np.argmax(np.abs(V[:, k])))])


def not_detectable(who: str, rho: float, A_error: np.ndarray, names) -> str:
    """The message of a Kalman predictor that does not converge."""
    return (f"{who}: the Kalman predictor is not stable (spectral radius {rho:.6f}): the problem's channels do not "
            f"show {slowest_state(A_error, names)!r}; measure more (a displacement or damper-displacement channel at "
            "a damper's ends, or its force)")
