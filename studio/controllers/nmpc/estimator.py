"""State estimation for the NMPC: a constant-gain extended Kalman filter on the paper's sensors.

Estimator state ``z = [q (n), q' (n), ag, dF, filter states (4 x 2)]``: the structure relative
to the table (m, m/s), the ground acceleration ``ag`` (m/s^2, a first-order Gauss-Markov
process), an additive error ``dF`` (N) of the damper-force model (a random walk: stiction, the
smoothing of ``sign``, a different truth damper), and the states of the sensors' discrete 18 Hz
low-pass filters, so that the estimate is not delayed by them.

It is *extended* in the model: prediction and measurement use the nonlinear smoothed plant of
:class:`~studio.controllers.nmpc.model.PredictionModel` (one RK4 step per 2 ms sample, the
new voltage held; the sensors see the accelerations at ``t_k`` with the previous voltage, as in
:mod:`studio.simulation.simulate`). The gain is *constant*: the steady-state Kalman gain of the linear
structure with the damper force as a known input (ZOH, process noise by Van Loan, discrete
Riccati equation), computed once at design time. That keeps the 500 Hz step free of
covariance updates (a 16-state EKF covariance update would cost more than the QP), and the
force law's nonlinearity stays in the prediction, where the NMPC needs it.

Measurements: the four filtered channels (base and first-floor displacement, base and top-floor
absolute acceleration). The fifth channel, the base velocity, is the backward difference of the
filtered base displacement and carries nothing new.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.linalg

from studio.controllers.nmpc.model import PredictionModel
from studio.errors import SolverError
from studio.models.sensors import MEASUREMENT_NAMES, N_MEAS, N_RAW, SensorModel

#: lower bounds of the noise levels (1 um, 1e-4 m/s^2): the filter needs R > 0 when a
#: problem switches the sensor noise off
MIN_NOISE_DISP_M = 1.0e-6
MIN_NOISE_ACC_M_S2 = 1.0e-4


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

    @property
    def nz(self) -> int:
        return self.A.shape[0]

    def predictor_spectral_radius(self) -> float:
        """Spectral radius of the linear one-step predictor error dynamics ``A (I - M H)``."""
        return float(np.max(np.abs(np.linalg.eigvals(self.A @ (np.eye(self.nz) - self.M @ self.H)))))


def _zoh(A, B, dt):
    n, m = B.shape
    E = scipy.linalg.expm(np.block([[A, B], [np.zeros((m, n + m))]]) * dt)
    return E[:n, :n], E[:n, n:]


def _van_loan(A, W, dt):
    n = A.shape[0]
    E = scipy.linalg.expm(np.block([[-A, W], [np.zeros((n, n)), A.T]]) * dt)
    Qd = E[n:, n:].T @ E[:n, n:]
    return 0.5 * (Qd + Qd.T)


def force_capacity(model: PredictionModel) -> float:
    """Largest model force (N) at ``v_max`` for damper velocities up to 2 m/s."""
    xd = np.linspace(0.0, 2.0, 2001)[1:]
    return float(np.max(np.abs(model.damper.force(xd, np.full_like(xd, model.v_max)))))


def design_estimator(model: PredictionModel) -> EstimatorDesign:
    """Constant gain of the estimator for ``model`` (its problem's sensors and noise levels)."""
    from studio.excitation import G_ACC

    s, st, problem = model.settings, model.structure, model.problem
    n = st.n_dof
    A, BF, Bw = st.state_space()
    dt = model.dt
    top = n - 1
    acc_rows = A[n:, :]
    C_raw = np.vstack([np.eye(2 * n)[0], np.eye(2 * n)[1], acc_rows[0], acc_rows[top]])
    D_raw = np.array([[0.0], [0.0], [BF[n, 0]], [BF[n + top, 0]]])

    sigma_ag = G_ACC * s.design_pga_g / s.peak_factor
    w_g = 2.0 * np.pi * s.ground_band_hz
    f_cap = force_capacity(model)
    q_g, q_f = 2.0 * w_g * sigma_ag**2, f_cap**2 / s.force_error_time_s
    ns, na = 2 * n, 2 * n + 2
    Aa = np.zeros((na, na))
    Aa[:ns, :ns], Aa[:ns, ns], Aa[:ns, ns + 1] = A, Bw[:, 0], BF[:, 0]
    Aa[ns, ns] = -w_g
    Ga = np.zeros((na, 2))
    Ga[ns, 0] = Ga[ns + 1, 1] = 1.0
    Ad, _ = _zoh(Aa, np.vstack([BF, [[0.0], [0.0]]]), dt)
    Qa = _van_loan(Aa, Ga @ np.diag([q_g, q_f]) @ Ga.T, dt)
    C_raw_a = np.hstack([C_raw, np.zeros((N_RAW, 1)), D_raw])

    Af, Bf, Cf, Df = SensorModel(problem.sensors).filter
    nf = Af.shape[0]
    I4 = np.eye(N_RAW)
    Afb, Bfb, Cfb, Dfb = np.kron(I4, Af), np.kron(I4, Bf), np.kron(I4, Cf), np.kron(I4, Df)
    Az = np.block([[Ad, np.zeros((na, N_RAW * nf))], [Bfb @ C_raw_a, Afb]])
    H = np.hstack([Dfb @ C_raw_a, Cfb])
    # raw white noise seen through the filter, taken as white on the filtered channels with the
    # filtered variance (exact modelling puts the filter's zeros at z = -1 into the Riccati pencil)
    Pn = scipy.linalg.solve_discrete_lyapunov(Af, Bf @ Bf.T)
    gain = float((Cf @ Pn @ Cf.T + Df @ Df.T)[0, 0])
    sd = max(problem.sensors.noise_disp_m, MIN_NOISE_DISP_M)
    sa = max(problem.sensors.noise_acc_m_s2, MIN_NOISE_ACC_M_S2)
    R = np.diag([sd**2, sd**2, sa**2, sa**2]) * gain
    Q = scipy.linalg.block_diag(Qa, np.zeros((N_RAW * nf, N_RAW * nf)))
    try:
        P = scipy.linalg.solve_discrete_are(Az.T, H.T, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise SolverError(f"NMPC estimator: the Kalman Riccati equation failed: {exc}") from None
    if not np.all(np.isfinite(P)):
        raise SolverError("NMPC estimator: the Kalman Riccati solution is not finite")
    M = np.linalg.solve(H @ P @ H.T + R, H @ P).T
    names = tuple([f"q{i}" for i in range(n)] + [f"qd{i}" for i in range(n)] + ["ground_acc", "force_error"]
                  + [f"filter_{ch}_{j}" for ch in MEASUREMENT_NAMES[:N_RAW] for j in range(nf)])
    design = EstimatorDesign(dt, Az, H, M, Q, R, float(np.exp(-w_g * dt)), f_cap, names)
    rho = design.predictor_spectral_radius()
    if not rho < 1:
        raise SolverError(f"NMPC estimator: the Kalman predictor is not stable (spectral radius {rho:.6f})")
    return design


class Estimator:
    """The estimator's two half-steps as CasADi functions of one sample.

    ``update(z_pred, meas[5], v_prev) -> z_filt`` and ``predict(z_filt, v, v_prev) -> z_pred``
    (``v`` the voltage applied over the coming sample, ``v_prev`` the one the sensors saw).
    """

    def __init__(self, model: PredictionModel, design: EstimatorDesign | None = None):
        self.model = model
        self.design = design or design_estimator(model)
        n, nx = model.n_dof, model.nx
        d = self.design
        Af, Bf, Cf, Df = SensorModel(model.problem.sensors).filter
        I4 = np.eye(N_RAW)
        Afb, Bfb, Cfb, Dfb = (ca.DM(np.kron(I4, a)) for a in (Af, Bf, Cf, Df))
        nz = d.nz
        self.nz = nz
        self.i_ag, self.i_dF = nx, nx + 1
        z = ca.SX.sym("z", nz)
        meas = ca.SX.sym("meas", N_MEAS)
        v, v_prev = ca.SX.sym("v"), ca.SX.sym("v_prev")
        step = model.rk4(model.dt, 1, "nmpc_estimator_rk4")

        def raw(zz):
            x, ag, dF = zz[:nx], zz[nx], zz[nx + 1]
            acc = model.accelerations(x, v_prev, ag, dF)
            return ca.vertcat(x[0], x[1], acc[0], acc[n - 1])

        fz = z[nx + 2:]
        y_pred = ca.mtimes(Cfb, fz) + ca.mtimes(Dfb, raw(z))
        z_filt = z + ca.mtimes(ca.DM(d.M), meas[:N_RAW] - y_pred)
        self.update = ca.Function("nmpc_ekf_update", [z, meas, v_prev], [z_filt], ["z_pred", "meas", "v_prev"],
                                  ["z_filt"])
        x, ag, dF = z[:nx], z[nx], z[nx + 1]
        ag_next = d.ground_decay * ag
        z_next = ca.vertcat(step(x, v, ag, ag_next, dF), ag_next, dF, ca.mtimes(Afb, fz) + ca.mtimes(Bfb, raw(z)))
        self.predict = ca.Function("nmpc_ekf_predict", [z, v, v_prev], [z_next], ["z_filt", "v", "v_prev"],
                                   ["z_pred"])
        self.measurement = ca.Function("nmpc_ekf_output", [z, v_prev], [y_pred], ["z_pred", "v_prev"], ["y"])

    def initial_state(self) -> np.ndarray:
        return np.zeros(self.nz)

    def run(self, measurements: np.ndarray, voltages: np.ndarray) -> np.ndarray:
        """Filtered estimates (nz x N) from rest over recorded measurements (5 x N) and the
        voltages applied at the same samples (V; the sensors at sample k saw voltage k-1)."""
        meas = np.asarray(measurements, dtype=float)
        v = np.asarray(voltages, dtype=float).ravel()
        z, u = ca.SX.sym("z", self.nz), ca.SX.sym("u", N_MEAS + 2)
        zf = self.update(z, u[:N_MEAS], u[N_MEAS])
        step = ca.Function("nmpc_ekf_sample", [z, u], [self.predict(zf, u[N_MEAS + 1], u[N_MEAS]), zf])
        U = np.vstack([meas, np.concatenate([[0.0], v[:-1]]), v])
        _, Z = step.mapaccum("nmpc_ekf_run", U.shape[1])(self.initial_state(), U)
        return np.asarray(Z)
