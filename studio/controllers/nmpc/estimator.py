"""State estimation for the NMPC: a constant-gain extended Kalman filter on the paper's sensors.

Estimator state ``z = [q (n), q' (n), ag, dF (n_d), filter states]``: the structure relative
to the table (m, m/s), the ground acceleration ``ag`` (m/s^2, a first-order Gauss-Markov
process), an additive error ``dF`` (N) of each damper's force model (a random walk: stiction, the
smoothing of ``sign``, a different truth damper), and the states of the sensors' discrete
low-pass filters (the paper's: 18 Hz, two states per channel), so that the estimate is not
delayed by them.

It is *extended* in the model: prediction and measurement use the nonlinear smoothed plant of
:class:`~studio.controllers.nmpc.model.PredictionModel` (one RK4 step per 2 ms sample, the
new voltage held; the sensors see the accelerations at ``t_k`` with the previous voltage, as in
:mod:`studio.simulation.simulate`). The gain is *constant*: the steady-state Kalman gain of the linear
structure with the damper force as a known input (ZOH, process noise by Van Loan, discrete
Riccati equation), computed once at design time. That keeps the 500 Hz step free of
covariance updates (a 16-state EKF covariance update would cost more than the QP), and the
force law's nonlinearity stays in the prediction, where the NMPC needs it.

Measurements: the problem's displacement, acceleration and damper-displacement channels
(:mod:`studio.controllers.estimation`; the paper's four filtered channels: base and first-floor
displacement, base and top-floor absolute acceleration). The velocities are backward differences
of filtered displacements and carry nothing new; a damper-force channel is not used.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.linalg

from studio.controllers.estimation import MIN_NOISE, channel_model, not_detectable
from studio.controllers.nmpc.model import PredictionModel
from studio.errors import SolverError
from studio.synthesis.sampled import van_loan_noise, zoh

#: lower bounds of the noise levels (1 um, 1e-4 m/s^2): the filter needs R > 0 when a
#: problem switches the sensor noise off
MIN_NOISE_DISP_M = MIN_NOISE["displacement"]
MIN_NOISE_ACC_M_S2 = MIN_NOISE["acceleration"]


@dataclass(frozen=True)
class EstimatorDesign:
    """The linear design model and the constant gain of the estimator (SI units).

    ``A, H`` the discrete linear model used for the gain; ``M`` the measurement-update gain
    (``z_filt = z_pred + M (y - y_pred)``), ``Q, R`` the noise covariances behind it,
    ``ground_decay = exp(-w_g dt)``, ``force_capacity_n`` the force range used for ``dF``.
    """

    dt: float
    A: np.ndarray
    H: np.ndarray
    M: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    ground_decay: float
    force_capacity_n: float
    state_names: tuple[str, ...]
    inputs: tuple[str, ...] = ("base_disp_m", "floor1_disp_m", "base_acc_m_s2", "floor2_acc_m_s2")

    @property
    def nz(self) -> int:
        return self.A.shape[0]

    def predictor_spectral_radius(self) -> float:
        """Spectral radius of the linear one-step predictor error dynamics ``A (I - M H)``."""
        return float(np.max(np.abs(np.linalg.eigvals(self.A @ (np.eye(self.nz) - self.M @ self.H)))))


def force_capacity(model: PredictionModel) -> float:
    """Largest model force (N) of the first damper at ``v_max`` for velocities up to 2 m/s."""
    return force_capacities(model)[0]


def force_capacities(model: PredictionModel) -> np.ndarray:
    """Largest model force (N) of each damper at its ``v_max`` for velocities up to 2 m/s."""
    xd = np.linspace(0.0, 2.0, 2001)[1:]
    return np.array([float(np.max(np.abs(dm.force(xd, np.full_like(xd, vm)))))
                     for dm, vm in zip(model.dampers, model.v_maxes)])


def design_estimator(model: PredictionModel) -> EstimatorDesign:
    """Constant gain of the estimator for ``model`` (its problem's sensors and noise levels)."""
    from studio.excitation import G_ACC

    s, st, problem = model.settings, model.structure, model.problem
    n, nd = st.n_dof, model.nd
    A, BF, Bw = st.state_space()
    dt = model.dt
    channels = channel_model(st, problem.sensors, f"{problem.source or 'problem'}: the NMPC estimator")

    sigma_ag = G_ACC * s.design_pga_g / s.peak_factor
    w_g = 2.0 * np.pi * s.ground_band_hz
    f_caps = force_capacities(model)
    q_g, q_f = 2.0 * w_g * sigma_ag**2, f_caps**2 / s.force_error_time_s
    ns, na = 2 * n, 2 * n + 1 + nd
    Aa = np.zeros((na, na))
    Aa[:ns, :ns], Aa[:ns, ns], Aa[:ns, ns + 1:] = A, Bw[:, 0], BF
    Aa[ns, ns] = -w_g
    Ga = np.zeros((na, 1 + nd))
    Ga[ns, 0] = 1.0
    Ga[ns + 1:, 1:] = np.eye(nd)
    Ad, _ = zoh(Aa, np.vstack([BF, np.zeros((1 + nd, nd))]), dt)
    Qa = van_loan_noise(Aa, Ga @ np.diag([q_g, *q_f]) @ Ga.T, dt)
    m = channels.m
    C_raw_a = np.hstack([channels.C, np.zeros((m, 1)), channels.D])

    Afb, Bfb, Cfb, Dfb = channels.filter_blocks()
    nfb = Afb.shape[0]
    Az = np.block([[Ad, np.zeros((na, nfb))], [Bfb @ C_raw_a, Afb]])
    H = np.hstack([Dfb @ C_raw_a, Cfb])
    # raw white noise seen through the filter, taken as white on the filtered channels with the
    # filtered variance (exact modelling puts the filter's zeros at z = -1 into the Riccati pencil)
    R = channels.covariance()
    Q = scipy.linalg.block_diag(Qa, np.zeros((nfb, nfb)))
    try:
        P = scipy.linalg.solve_discrete_are(Az.T, H.T, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise SolverError(f"NMPC estimator: the Kalman Riccati equation failed: {exc}") from None
    if not np.all(np.isfinite(P)):
        raise SolverError("NMPC estimator: the Kalman Riccati solution is not finite")
    M = np.linalg.solve(H @ P @ H.T + R, H @ P).T
    filter_names = [f"filter_{ch}_{j}" for ch, f in zip(channels.names, channels.filters)
                    for j in range(f[0].shape[0] if f is not None else 0)]
    force_names = ["force_error"] if nd == 1 else [f"force_error_{d.name}" for d in problem.dampers]
    names = tuple([f"q{i}" for i in range(n)] + [f"qd{i}" for i in range(n)] + ["ground_acc"] + force_names
                  + filter_names)
    design = EstimatorDesign(dt, Az, H, M, Q, R, float(np.exp(-w_g * dt)), float(f_caps[0]), names,
                             channels.names)
    rho = design.predictor_spectral_radius()
    if not rho < 1:
        raise SolverError(not_detectable("NMPC estimator", rho, Az @ (np.eye(Az.shape[0]) - M @ H), names))
    return design


class Estimator:
    """The estimator's two half-steps as CasADi functions of one sample.

    ``update(z_pred, y, v_prev) -> z_filt`` (``y`` the estimator's channels,
    :attr:`EstimatorDesign.inputs`) and ``predict(z_filt, v, v_prev) -> z_pred`` (``v`` the
    voltages applied over the coming sample, ``v_prev`` the ones the sensors saw).
    """

    def __init__(self, model: PredictionModel, design: EstimatorDesign | None = None):
        self.model = model
        self.design = design or design_estimator(model)
        nx, nd = model.nx, model.nd
        d = self.design
        channels = channel_model(model.structure, model.problem.sensors, "the NMPC estimator")
        Afb, Bfb, Cfb, Dfb = (ca.DM(a) for a in channels.filter_blocks())
        nz = d.nz
        self.nz = nz
        self.i_ag, self.i_dF = nx, nx + 1
        m = channels.m
        z = ca.SX.sym("z", nz)
        y = ca.SX.sym("y", m)
        v, v_prev = ca.SX.sym("v", nd), ca.SX.sym("v_prev", nd)
        step = model.rk4(model.dt, 1, "nmpc_estimator_rk4")
        plant_y = model.plant.outputs

        def raw(zz):
            x, ag, dF = zz[:nx], zz[nx], zz[nx + 1:nx + 1 + nd]
            dF = dF[0] if nd == 1 else dF
            acc = model.accelerations(x, v_prev, ag, dF)
            disp = None
            out = []
            for q, c in zip(channels.quantities, model.problem.sensors.layout.channels_for(channels.names)):
                if q == "displacement":
                    out.append(x[c.index])
                elif q == "acceleration":
                    out.append(acc[c.index])
                else:
                    disp = disp if disp is not None else model.damper_displacements(x, plant_y(x, v_prev, ag))
                    out.append(disp[c.index])
            return ca.vertcat(*out)

        fz = z[nx + 1 + nd:]
        y_pred = ca.mtimes(Cfb, fz) + ca.mtimes(Dfb, raw(z))
        z_filt = z + ca.mtimes(ca.DM(d.M), y - y_pred)
        self.update = ca.Function("nmpc_ekf_update", [z, y, v_prev], [z_filt], ["z_pred", "meas", "v_prev"],
                                  ["z_filt"])
        x, ag, dF = z[:nx], z[nx], z[nx + 1:nx + 1 + nd]
        dF = dF[0] if nd == 1 else dF
        ag_next = d.ground_decay * ag
        z_next = ca.vertcat(step(x, v, ag, ag_next, dF), ag_next, dF, ca.mtimes(Afb, fz) + ca.mtimes(Bfb, raw(z)))
        self.predict = ca.Function("nmpc_ekf_predict", [z, v, v_prev], [z_next], ["z_filt", "v", "v_prev"],
                                   ["z_pred"])
        self.measurement = ca.Function("nmpc_ekf_output", [z, v_prev], [y_pred], ["z_pred", "v_prev"], ["y"])

    @property
    def inputs(self) -> tuple[str, ...]:
        """The measurement names of :meth:`update`'s ``y`` (the estimator's channels)."""
        return self.design.inputs

    def initial_state(self) -> np.ndarray:
        return np.zeros(self.nz)

    def _channels(self, measurements: np.ndarray) -> np.ndarray:
        """The estimator's channel rows out of the problem's measurement rows (or the rows themselves)."""
        names = list(self.model.problem.sensors.measurement_names)
        if measurements.shape[0] == len(self.inputs) and len(names) != len(self.inputs):
            return measurements
        if measurements.shape[0] != len(names):
            raise ValueError(f"{measurements.shape[0]} measurement rows, expected {len(names)} ({', '.join(names)})")
        return measurements[[names.index(x) for x in self.inputs]]

    def run(self, measurements: np.ndarray, voltages: np.ndarray) -> np.ndarray:
        """Filtered estimates (nz x N) from rest over recorded measurements (the problem's
        measurement rows x N) and the voltages applied at the same samples (V, one row per
        damper; the sensors at sample k saw voltage k-1)."""
        meas = self._channels(np.asarray(measurements, dtype=float))
        v = np.atleast_2d(np.asarray(voltages, dtype=float))
        nd, m = self.model.nd, meas.shape[0]
        z, u = ca.SX.sym("z", self.nz), ca.SX.sym("u", m + 2 * nd)
        zf = self.update(z, u[:m], u[m:m + nd])
        step = ca.Function("nmpc_ekf_sample", [z, u], [self.predict(zf, u[m + nd:], u[m:m + nd]), zf])
        U = np.vstack([meas, np.hstack([np.zeros((nd, 1)), v[:, :-1]]), v])
        _, Z = step.mapaccum("nmpc_ekf_run", U.shape[1])(self.initial_state(), U)
        return np.asarray(Z)
