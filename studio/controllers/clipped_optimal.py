"""Clipped-optimal control (Dyke, Spencer, Sain and Carlson 1996), the semi-active baseline.

An LQG regulator computes the force ``f_c`` (N) a fully active device would apply, and the
voltage is switched between 0 and ``v_max``::

    v = v_max * H((f_c - f) f)

with ``f`` the damper force now (``H`` the unit step, ``H(0) = 0``). The paper's setup does not
measure the force, so ``f`` is the design damper model (the problem's Bingham-type model,
through the same ``force_expr``) at the measured base velocity and the previously applied
voltage; optionally corrected by the Kalman filter's force-error state (``force_estimate``).

Design (formulas, reasons and measured figures in ``docs/clipped-optimal.md``):

* LQR on the linear structure (:meth:`ShearBuilding.state_space`, damper force F as the input),
  cost ``int q_acc a2^2 + q_drift x_b^2 + r F^2 dt`` with ``a2`` the absolute top-floor
  acceleration and ``x_b`` the base drift; Bryson's-rule weights (design PGA, damper stroke,
  the damper's largest force) times dimensionless factors. Designed in continuous time and,
  for the 500 Hz loop, as the exact sampled-data LQR (cost integrated over the ZOH sample).
* Kalman filter on the structure augmented with the ground acceleration (a first-order
  Gauss-Markov process, the process noise), a random-walk correction of the damper-force model,
  and the sensors' discrete 18 Hz low-pass filters (so the estimate is not delayed by them);
  ZOH-discretised with exact noise covariances (Van Loan), steady-state gain from the discrete
  Riccati equation. Its measurements are the four filtered raw channels (base and first-floor
  displacement, base and top-floor absolute acceleration); the base-velocity channel is a
  backward difference of the filtered base displacement, carries nothing new, and feeds the
  damper-force model instead.

:func:`design_clipped_optimal` returns a :class:`ClippedOptimalDesign` (every matrix, JSON
``save``/``load``, for the C code generator); :class:`ClippedOptimal` is its
:class:`CasadiController`. Registered as the controller kind ``clipped_optimal[:FILE]``
(FILE: a saved design; without it the problem's default design).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import casadi as ca
import numpy as np
import scipy.linalg

from studio.controllers.base import CasadiController
from studio.fileio import read_artifact, write_artifact
from studio.errors import SolverError, StudioInputError
from studio.models.dampers import BinghamType, make_damper
from studio.models.structure import ShearBuilding
from studio.models.sensors import MEASUREMENT_NAMES, N_MEAS, N_RAW, SensorModel
from studio.settings import CLIPPED_FORCE_ESTIMATES as FORCE_ESTIMATES
from studio.settings import CLIPPED_VELOCITY_SOURCES as VELOCITY_SOURCES
from studio.settings import ClippedOptimalSettings, unknown_key_message

#: Peak factor of the design ground motion: RMS = PGA / peak factor (a usual value for
#: earthquake records and for Gaussian processes of a few hundred cycles).
PEAK_FACTOR = 3.0
#: Default design PGA (g) when the problem lists no cases.
DEFAULT_DESIGN_PGA_G = 0.4
#: Lower bounds of the sensor noise levels used in the Kalman filter when the problem sets a
#: level to zero (the filter needs a positive-definite measurement covariance): 1 um, 1e-4 m/s^2.
MIN_NOISE_DISP_M = 1.0e-6
MIN_NOISE_ACC_M_S2 = 1.0e-4
#: The force-model correction dF is a random walk that may move by the damper's whole force
#: range in this time (s): the true force sticks (Karnopp) or flips sign at a velocity reversal
#: within a sample or two, which the delayed measured velocity sees late.
FORCE_ERROR_TIME_S = 0.01
FORMAT, FORMAT_VERSION = "studio.clipped-optimal-design", 2

_ARRAYS = ("A_struct", "B_force_struct", "B_ground_struct", "K_continuous", "K", "A", "B_interval",
           "B_measured", "H", "D_measured", "M", "Q_process", "R_measurement")


@dataclass(frozen=True)
class ClippedOptimalDesign:
    """A clipped-optimal design: everything the 500 Hz step needs, SI units.

    Estimator state ``z = [q (n), q' (n), ag, dF, sensor-filter states (4 x 2)]``: ``n`` DOF
    relative to the table (m, m/s), the ground acceleration ``ag`` (m/s^2), the force-model
    error ``dF`` (N), the filter states in :class:`studio.models.sensors.SensorModel` order.

    Discrete model (sample ``k``, interval ``dt``)::

        z[k+1] = A z[k] + B_interval F_int[k] + B_measured F_meas[k] + process noise
        y[k]   = H z[k] + D_measured F_meas[k] + measurement noise   (4 filtered raw channels)

    ``F_meas`` is the model force at ``t_k`` with the previous voltage (in the accelerations the
    sensors see at ``t_k``), ``F_int`` the model force held over the sample with the new one; the
    true force is the model force plus ``dF``. Per step, with ``e = y - H z_pred - D_measured
    F_meas``::

        z_filt  = z_pred + M e
        f_c     = -K z_filt[:2n]                              desired force (N)
        f       = F_meas            ("model")  or  F_meas + z_filt[dF]  ("corrected")
        v       = v_max if (f_c - f) f > 0 else 0             (V)
        z_pred' = A z_filt + B_interval F_int + B_measured F_meas

    Attributes
    ----------
    dt : sample interval (s)
    v_max : switched voltage (V)
    damper_model, damper_params : the force model ``F(xd, v)`` (Bingham-type, N)
    velocity_source : base velocity in the force model, ``"measured"`` (the base-velocity
        channel) or ``"estimated"`` (the Kalman estimate)
    force_estimate : ``"model"`` or ``"corrected"`` force ``f`` in the switching law
    weights : the LQR weights and noise intensities as designed, with their scales
    A_struct, B_force_struct, B_ground_struct : continuous structure model (2n states)
    K_continuous : continuous-time LQR gain (N per state unit), for reference
    K : sampled-data LQR gain used by the step (1 x 2n)
    A, B_interval, B_measured, H, D_measured : the discrete estimator model above
    M : filter (measurement-update) gain (nz x 4)
    Q_process, R_measurement : the discrete noise covariances behind ``M``
    state_names : names of the estimator states
    """

    dt: float
    v_max: float
    damper_model: str
    damper_params: dict[str, float]
    velocity_source: str
    force_estimate: str
    weights: dict[str, float]
    A_struct: np.ndarray
    B_force_struct: np.ndarray
    B_ground_struct: np.ndarray
    K_continuous: np.ndarray
    K: np.ndarray
    A: np.ndarray
    B_interval: np.ndarray
    B_measured: np.ndarray
    H: np.ndarray
    D_measured: np.ndarray
    M: np.ndarray
    Q_process: np.ndarray
    R_measurement: np.ndarray
    state_names: tuple[str, ...] = field(default_factory=tuple)

    # -- derived quantities ---------------------------------------------------------------
    @property
    def n_structure(self) -> int:
        """Number of structural states (2 n_dof)."""
        return self.A_struct.shape[0]

    @property
    def n_estimator(self) -> int:
        return self.A.shape[0]

    @property
    def ground_index(self) -> int:
        """Index of the ground-acceleration state in ``z``."""
        return self.n_structure

    @property
    def force_error_index(self) -> int:
        """Index of the force-model error state ``dF`` in ``z``."""
        return self.n_structure + 1

    @property
    def L_predictor(self) -> np.ndarray:
        """One-step predictor gain ``A M`` (error dynamics ``A - L_predictor H``)."""
        return self.A @ self.M

    def estimator_eigenvalues(self) -> np.ndarray:
        """Eigenvalues of the predictor error dynamics ``A - L_predictor H`` (discrete)."""
        return np.linalg.eigvals(self.A - self.L_predictor @ self.H)

    def lqr_eigenvalues(self) -> np.ndarray:
        """Eigenvalues of the sampled structure under ``F = -K xi`` (discrete)."""
        n = self.n_structure
        return np.linalg.eigvals(self.A[:n, :n] - self.B_interval[:n] @ self.K)

    def lqr_eigenvalues_continuous(self) -> np.ndarray:
        """Eigenvalues of ``A_struct - B_force_struct K_continuous`` (1/s)."""
        return np.linalg.eigvals(self.A_struct - self.B_force_struct @ self.K_continuous)

    def damper(self) -> BinghamType:
        return make_damper(self.damper_model, self.damper_params)

    # -- persistence ------------------------------------------------------------------------
    def to_dict(self) -> dict:
        d = asdict(self)
        for k in _ARRAYS:
            d[k] = np.asarray(getattr(self, k)).tolist()
        d["state_names"] = list(self.state_names)
        return d

    def save(self, path: str | Path) -> Path:
        """Write the design as a studio design file (:data:`FORMAT`; arrays as nested lists, SI)."""
        return write_artifact(path, FORMAT, FORMAT_VERSION, self.to_dict())

    @classmethod
    def from_dict(cls, data: dict, source: str = "<dict>") -> "ClippedOptimalDesign":
        kw = {}
        for f in fields(cls):
            if f.name not in data:
                raise StudioInputError(f"{source}: missing field '{f.name}'")
            value = data[f.name]
            if f.name in _ARRAYS:
                try:
                    value = np.asarray(value, dtype=float)
                except (TypeError, ValueError):
                    raise StudioInputError(f"{source}: field '{f.name}' is not a numeric array") from None
                if value.ndim != 2 or not np.all(np.isfinite(value)):
                    raise StudioInputError(f"{source}: field '{f.name}' must be a finite 2-D array, "
                                           f"got shape {value.shape}")
            elif f.name == "state_names":
                if not isinstance(value, list):
                    raise StudioInputError(f"{source}: field 'state_names' must be a list of names")
                value = tuple(str(s) for s in value)
            elif f.name in ("dt", "v_max"):
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise StudioInputError(f"{source}: field '{f.name}' must be a number, got {value!r}")
                value = float(value)
            elif f.name in ("damper_model", "velocity_source", "force_estimate"):
                if not isinstance(value, str):
                    raise StudioInputError(f"{source}: field '{f.name}' must be a string, got {value!r}")
            elif f.name in ("damper_params", "weights"):
                if not isinstance(value, dict) or not all(
                        isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                        for v in value.values()):
                    raise StudioInputError(f"{source}: field '{f.name}' must be a table of finite numbers")
            kw[f.name] = value
        design = cls(**kw)
        design.validate(source)
        return design

    @classmethod
    def load(cls, path: str | Path) -> "ClippedOptimalDesign":
        """Read a design written by :meth:`save`; bad files raise :class:`StudioInputError`."""
        data = read_artifact(path, FORMAT, FORMAT_VERSION, "clipped-optimal design file")
        return cls.from_dict(data, source=str(path))

    def validate(self, source: str = "design") -> None:
        """Check the shapes agree; raise :class:`StudioInputError` naming the field otherwise."""
        n, nz, ny = self.n_structure, self.n_estimator, self.H.shape[0]
        expect = {"A_struct": (n, n), "B_force_struct": (n, 1), "B_ground_struct": (n, 1), "K_continuous": (1, n),
                  "K": (1, n), "A": (nz, nz), "B_interval": (nz, 1), "B_measured": (nz, 1), "H": (ny, nz),
                  "D_measured": (ny, 1), "M": (nz, ny), "Q_process": (nz, nz),
                  "R_measurement": (ny, ny)}
        for name, shape in expect.items():
            if np.shape(getattr(self, name)) != shape:
                raise StudioInputError(f"{source}: field '{name}' has shape {np.shape(getattr(self, name))}, "
                                       f"expected {shape}")
        if ny != N_RAW:
            raise StudioInputError(f"{source}: field 'H' has {ny} rows, expected {N_RAW} (the raw sensor channels)")
        if self.force_estimate not in FORCE_ESTIMATES:
            raise StudioInputError(f"{source}: field 'force_estimate' is {self.force_estimate!r}; "
                                   f"known: {', '.join(FORCE_ESTIMATES)}")
        if self.velocity_source not in VELOCITY_SOURCES:
            raise StudioInputError(f"{source}: field 'velocity_source' is {self.velocity_source!r}; "
                                   f"known: {', '.join(VELOCITY_SOURCES)}")
        if not (np.isfinite(self.dt) and self.dt > 0 and np.isfinite(self.v_max) and self.v_max > 0):
            raise StudioInputError(f"{source}: fields 'dt' and 'v_max' must be positive, got {self.dt}, {self.v_max}")
        try:
            model = make_damper(self.damper_model, self.damper_params)
        except StudioInputError as exc:
            raise StudioInputError(f"{source}: fields 'damper_model', 'damper_params': {exc}") from None
        if not isinstance(model, BinghamType):
            raise StudioInputError(f"{source}: field 'damper_model' is {self.damper_model!r}; the force estimate "
                                   f"needs a static Bingham-type model (modified-bingham or bingham)")


# -- design -------------------------------------------------------------------------------
def _zoh(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    n, m = B.shape
    E = scipy.linalg.expm(np.block([[A, B], [np.zeros((m, n + m))]]) * dt)
    return E[:n, :n], E[:n, n:]


def _van_loan_noise(A: np.ndarray, W: np.ndarray, dt: float) -> np.ndarray:
    """Covariance ``int_0^dt e^{A t} W e^{A' t} dt`` of the state driven by continuous white
    noise of intensity matrix ``W`` over one sample (Van Loan 1978)."""
    n = A.shape[0]
    E = scipy.linalg.expm(np.block([[-A, W], [np.zeros((n, n)), A.T]]) * dt)
    Phi_T = E[n:, n:]
    Qd = Phi_T.T @ E[:n, n:]
    return 0.5 * (Qd + Qd.T)


def _sampled_cost(A, B, Q, N, R, dt):
    """Exact discrete weights ``(Qd, Nd, Rd)`` of ``int [x;u]' [Q N; N' R] [x;u] dt`` over one
    ZOH sample (Van Loan), and the ZOH model ``(Ad, Bd)``."""
    n, m = B.shape
    Ab = np.block([[A, B], [np.zeros((m, n + m))]])
    W = np.block([[Q, N], [N.T, R]])
    k = n + m
    E = scipy.linalg.expm(np.block([[-Ab.T, W], [np.zeros((k, k)), Ab]]) * dt)
    Phi = E[k:, k:]
    Wd = Phi.T @ E[:k, k:]
    Wd = 0.5 * (Wd + Wd.T)
    return Wd[:n, :n], Wd[:n, n:], Wd[n:, n:], Phi[:n, :n], Phi[:n, n:]


def _riccati(fn, *args, what: str, **kw):
    try:
        X = fn(*args, **kw)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise SolverError(f"clipped-optimal design: the {what} Riccati equation failed: {exc}") from None
    if not np.all(np.isfinite(X)):
        raise SolverError(f"clipped-optimal design: the {what} Riccati solution is not finite")
    return X


def filter_noise_gain(A, B, C, D) -> float:
    """Output variance of a discrete SISO filter per unit white-noise input variance (sum h_k^2)."""
    P = scipy.linalg.solve_discrete_lyapunov(A, B @ B.T)
    return float((C @ P @ C.T + D @ D.T)[0, 0])


def damper_force_capacity(damper: BinghamType, v_max: float, v_range_m_s: float = 2.0) -> float:
    """Largest force (N) the damper model gives at ``v_max`` for velocities up to ``v_range_m_s``."""
    xd = np.linspace(0.0, v_range_m_s, 2001)[1:]
    return float(np.max(np.abs(damper.force(xd, np.full_like(xd, v_max)))))


def design_clipped_optimal(problem, settings: ClippedOptimalSettings | None = None,
                           **overrides) -> ClippedOptimalDesign:
    """Design the clipped-optimal controller for ``problem``.

    Parameters
    ----------
    problem : :class:`studio.problem.Problem` (structure, Bingham-type damper, sensors)
    settings : :class:`studio.settings.ClippedOptimalSettings`; default the problem's
        ``[design.clipped_optimal]`` (``problem.design.clipped_optimal``)
    **overrides : fields of the settings to replace, e.g. ``drift_weight=2.0``

    Returns
    -------
    ClippedOptimalDesign

    Raises
    ------
    StudioInputError : a non-positive weight or band, an unknown option, or a damper model
        without a static force law
    SolverError : a Riccati equation without a stabilising solution

    Notes
    -----
    The settings' fields:

    acc_weight, drift_weight, force_weight : dimensionless factors on Bryson's-rule weights:
        ``q_acc = acc_weight / (g * design_pga_g)^2`` (1/(m/s^2)^2),
        ``q_drift = drift_weight / stroke^2`` (1/m^2),
        ``r = force_weight / F_cap^2`` (1/N^2), ``F_cap`` the damper model's largest force at
        ``v_max`` (:func:`damper_force_capacity`)
    design_pga_g : PGA (g) of the design ground motion; default the mean of the problem's
        cases (0.4 g without cases). Sets the acceleration scale and the process noise
    ground_band_hz : corner (Hz) of the first-order Gauss-Markov model of the ground
        acceleration, ``ag' = -w_g ag + w``, ``w_g = 2 pi band``, stationary RMS
        ``sigma = g design_pga_g / PEAK_FACTOR``, so ``w`` has intensity ``2 w_g sigma^2``
    velocity_source : ``"measured"`` or ``"estimated"`` base velocity in the force model
    force_estimate : ``"model"`` (the force model alone) or ``"corrected"`` (plus the Kalman
        filter's force-error state) as ``f`` in the switching law
    """
    from studio.excitation import G_ACC

    settings = settings if settings is not None else problem.design.clipped_optimal
    for name in overrides:
        if name not in settings.__dataclass_fields__:
            raise StudioInputError(unknown_key_message(name, settings.__dataclass_fields__, "design_clipped_optimal",
                                                       "setting"))
    s = dataclasses.replace(settings, **overrides).validate(where="design_clipped_optimal")
    acc_weight, drift_weight, force_weight = s.acc_weight, s.drift_weight, s.force_weight
    ground_band_hz, velocity_source, force_estimate = s.ground_band_hz, s.velocity_source, s.force_estimate
    design_pga_g = s.design_pga_g
    if design_pga_g is None:
        design_pga_g = float(np.mean([c.pga_g for c in problem.cases])) if problem.cases else DEFAULT_DESIGN_PGA_G
    damper = make_damper(problem.damper.model, problem.damper.params)
    if not isinstance(damper, BinghamType):
        raise StudioInputError(f"{problem.source or 'problem'} [damper]: field 'model' is {problem.damper.model!r}; "
                               "clipped-optimal control estimates the damper force with a static Bingham-type "
                               "model (modified-bingham or bingham)")

    st = ShearBuilding.from_spec(problem.structure)
    n = st.n_dof
    if n < 2:
        raise StudioInputError("design_clipped_optimal: the structure needs at least 2 DOF (base and a floor)")
    A, BF, Bw = st.state_space()
    dt = problem.sensors.dt
    v_max = problem.damper.v_max

    # Raw channels: q_base, q_floor1, absolute base and top-floor accelerations.
    top = n - 1
    acc_rows = A[n:, :]                                    # q'' = acc_rows xi + BF[n:] F + Bw[n:] ag
    C_raw = np.vstack([np.eye(2 * n)[0], np.eye(2 * n)[1], acc_rows[0], acc_rows[top]])
    D_raw = np.array([[0.0], [0.0], [BF[n, 0]], [BF[n + top, 0]]])
    ag_feedthrough = np.array([Bw[n, 0] + st.Lambda[0], Bw[n + top, 0] + st.Lambda[top]])
    if np.any(np.abs(ag_feedthrough) > 1e-12):  # absolute accelerations never see ag directly
        raise StudioInputError("design_clipped_optimal: the absolute accelerations depend directly on the ground "
                               "acceleration; check the structure's ground_influence")

    # LQR: regulated z = [absolute top-floor acceleration, base drift].
    g_pga = G_ACC * design_pga_g
    f_cap = damper_force_capacity(damper, v_max)
    q_acc = acc_weight / g_pga**2
    q_drift = drift_weight / problem.damper.stroke_m**2
    r_force = force_weight / f_cap**2
    Cz = np.vstack([acc_rows[top], np.eye(2 * n)[0]])
    Dz = np.array([[BF[n + top, 0]], [0.0]])
    Wz = np.diag([q_acc, q_drift])
    Q = Cz.T @ Wz @ Cz
    N = Cz.T @ Wz @ Dz
    R = np.array([[r_force]]) + Dz.T @ Wz @ Dz
    P = _riccati(scipy.linalg.solve_continuous_are, A, BF, Q, R, s=N, what="continuous LQR")
    K_c = np.linalg.solve(R, BF.T @ P + N.T)
    Qd, Nd, Rd, Ad, BdF = _sampled_cost(A, BF, Q, N, R, dt)
    Pd = _riccati(scipy.linalg.solve_discrete_are, Ad, BdF, Qd, Rd, s=Nd, what="sampled-data LQR")
    K_d = np.linalg.solve(Rd + BdF.T @ Pd @ BdF, BdF.T @ Pd @ Ad + Nd.T)

    # Estimator model. Continuous augmented state x_a = [xi, ag, dF]: the ground acceleration as
    # a first-order Gauss-Markov process (corner ground_band_hz, stationary RMS g pga /
    # PEAK_FACTOR), and dF, a random-walk correction of the damper-force model (stiction, the
    # delayed measured velocity); ZOH-discretised with the force held, noise covariance exact
    # (Van Loan). Then the sensors' discrete low-pass filters, fed by the raw channels.
    sigma_ag = g_pga / PEAK_FACTOR
    w_g = 2.0 * np.pi * ground_band_hz
    q_g = 2.0 * w_g * sigma_ag**2
    q_f = f_cap**2 / FORCE_ERROR_TIME_S
    ns = 2 * n
    na = ns + 2
    Aa = np.zeros((na, na))
    Aa[:ns, :ns], Aa[:ns, ns:ns + 1], Aa[:ns, ns + 1:ns + 2] = A, Bw, BF
    Aa[ns, ns] = -w_g
    Ba = np.vstack([BF, np.zeros((2, 1))])
    Ga = np.zeros((na, 2))
    Ga[ns, 0], Ga[ns + 1, 1] = 1.0, 1.0
    Ad_a, Bd_a = _zoh(Aa, Ba, dt)
    Qd_a = _van_loan_noise(Aa, Ga @ np.diag([q_g, q_f]) @ Ga.T, dt)
    C_raw_a = np.hstack([C_raw, np.zeros((N_RAW, 1)), D_raw])  # dF acts on the base like F

    sensors = SensorModel(problem.sensors)
    Af, Bf, Cf, Df = sensors.filter
    nf = Af.shape[0]
    I4 = np.eye(N_RAW)
    Afb, Bfb, Cfb, Dfb = np.kron(I4, Af), np.kron(I4, Bf), np.kron(I4, Cf), np.kron(I4, Df)
    Az = np.block([[Ad_a, np.zeros((na, N_RAW * nf))], [Bfb @ C_raw_a, Afb]])
    B_int = np.vstack([Bd_a, np.zeros((N_RAW * nf, 1))])
    B_meas = np.vstack([np.zeros((na, 1)), Bfb @ D_raw])
    H = np.hstack([Dfb @ C_raw_a, Cfb])
    D_meas = Dfb @ D_raw

    # Sensor noise: the raw white noise, once through the 18 Hz filter, taken as white noise on the
    # filtered channels with the filtered variance (the filter's noise gain). Modelling it exactly
    # (raw noise through Bf and Df) puts the filter's zeros at z = -1 into the Riccati pencil:
    # there is then no stabilising solution.
    spec = problem.sensors
    sd = max(spec.noise_disp_m, MIN_NOISE_DISP_M)
    sa = max(spec.noise_acc_m_s2, MIN_NOISE_ACC_M_S2)
    gain = filter_noise_gain(Af, Bf, Cf, Df)
    Qz = scipy.linalg.block_diag(Qd_a, np.zeros((N_RAW * nf, N_RAW * nf)))
    Ry = np.diag([sd**2, sd**2, sa**2, sa**2]) * gain
    Pk = _riccati(scipy.linalg.solve_discrete_are, Az.T, H.T, Qz, Ry, what="Kalman filter")
    M = np.linalg.solve((H @ Pk @ H.T + Ry).T, (Pk @ H.T).T).T

    names = tuple([f"q{i}" for i in range(n)] + [f"qd{i}" for i in range(n)] + ["ground_acc", "force_error"]
                  + [f"filter_{ch}_{j}" for ch in MEASUREMENT_NAMES[:N_RAW] for j in range(nf)])
    weights = {"acc_weight": float(acc_weight), "drift_weight": float(drift_weight),
               "force_weight": float(force_weight), "design_pga_g": float(design_pga_g),
               "acc_scale_m_s2": g_pga, "drift_scale_m": float(problem.damper.stroke_m), "force_scale_n": f_cap,
               "q_acc": q_acc, "q_drift": q_drift, "r_force": r_force,
               "ground_band_hz": float(ground_band_hz), "peak_factor": PEAK_FACTOR,
               "ground_rms_m_s2": sigma_ag, "ground_intensity_m2_s5": q_g,
               "force_error_time_s": FORCE_ERROR_TIME_S, "force_error_intensity_n2_s": q_f,
               "noise_disp_m": sd, "noise_acc_m_s2": sa, "filter_noise_gain": gain}
    design = ClippedOptimalDesign(
        dt=dt, v_max=v_max, damper_model=problem.damper.model, damper_params=dict(problem.damper.params),
        velocity_source=velocity_source, force_estimate=force_estimate, weights=weights, A_struct=A,
        B_force_struct=BF, B_ground_struct=Bw,
        K_continuous=K_c, K=K_d, A=Az, B_interval=B_int, B_measured=B_meas, H=H, D_measured=D_meas, M=M,
        Q_process=Qz, R_measurement=Ry, state_names=names)
    rho = np.max(np.abs(design.estimator_eigenvalues()))
    if not rho < 1:
        raise SolverError(f"clipped-optimal design: Kalman predictor not stable (spectral radius {rho:.6f})")
    return design


# -- the controller -----------------------------------------------------------------------
def step_expressions(design: ClippedOptimalDesign) -> dict:
    """The step as SX expressions of ``xc = [z_pred, v_prev]`` and ``meas`` (5): ``xc_next``,
    ``v`` (V), ``f_c`` (N), ``f`` (the force in the switching law, N), ``f_model`` (N),
    ``f_corrected`` (model plus estimated error, N), ``z_filt`` (filtered estimate)."""
    damper = design.damper()
    nz, ns = design.n_estimator, design.n_structure
    i_vel, i_df = ns // 2, design.force_error_index  # base velocity q0', force error dF
    xc = ca.SX.sym("xc", nz + 1)
    meas = ca.SX.sym("meas", N_MEAS)
    z_pred, v_prev = xc[:nz], xc[nz]
    DM = ca.DM

    def force(xd, v):
        return damper.force_expr(xd, 0.0, v, ca.SX(0, 1), smooth=False)

    measured = design.velocity_source == "measured"
    f_model = force(meas[N_MEAS - 1] if measured else z_pred[i_vel], v_prev)
    e = meas[:N_RAW] - ca.mtimes(DM(design.H), z_pred) - DM(design.D_measured) * f_model
    z_filt = z_pred + ca.mtimes(DM(design.M), e)
    f_corrected = f_model + z_filt[i_df]
    f = f_corrected if design.force_estimate == "corrected" else f_model
    f_c = -ca.mtimes(DM(design.K), z_filt[:ns])
    v = ca.if_else((f_c - f) * f > 0, design.v_max, 0.0)
    f_int = force(meas[N_MEAS - 1] if measured else z_filt[i_vel], v)
    z_next = ca.mtimes(DM(design.A), z_filt) + DM(design.B_interval) * f_int + DM(design.B_measured) * f_model
    return {"xc": xc, "meas": meas, "xc_next": ca.vertcat(z_next, v), "v": v, "f_c": f_c, "f": f,
            "f_model": f_model, "f_corrected": f_corrected, "z_filt": z_filt}


class ClippedOptimal(CasadiController):
    """The clipped-optimal controller of a :class:`ClippedOptimalDesign`.

    Controller state ``xc = [z_pred (estimator prediction), v_prev (V)]``, zero at rest.
    """

    def __init__(self, design: ClippedOptimalDesign, name: str = "clipped_optimal"):
        self.design = design
        ex = step_expressions(design)
        f = ca.Function("clipped_optimal_step", [ex["xc"], ex["meas"]], [ex["xc_next"], ex["v"]],
                        ["xc", "meas"], ["xc_next", "v"])
        self.diagnostics_function = ca.Function(
            "clipped_optimal_diagnostics", [ex["xc"], ex["meas"]],
            [ex["xc_next"], ca.vertcat(ex["v"], ex["f_c"], ex["f"], ex["f_model"], ex["f_corrected"], ex["z_filt"])],
            ["xc", "meas"], ["xc_next", "diag"])
        super().__init__(name, f, np.zeros(design.n_estimator + 1))

    def replay(self, measurements: np.ndarray) -> dict[str, np.ndarray]:
        """Run the controller from rest over recorded measurements (5 x N, e.g.
        ``SimulationResult.measurements`` of a run with this controller, which it reproduces).

        Returns per sample: ``voltage`` (V), desired force ``f_c`` (N), the switching law's
        force ``f`` (N), ``f_model`` and ``f_corrected`` (N), and the filtered estimator state
        ``z_filt`` (nz x N, :attr:`ClippedOptimalDesign.state_names`)."""
        meas = np.asarray(measurements, dtype=float)
        if meas.ndim != 2 or meas.shape[0] != N_MEAS:
            raise StudioInputError(f"replay: measurements must be ({N_MEAS}, N), got shape {meas.shape}")
        _, diag = self.diagnostics_function.mapaccum("replay", meas.shape[1])(self.x0, meas)
        diag = np.asarray(diag)
        return {"voltage": diag[0], "f_c": diag[1], "f": diag[2], "f_model": diag[3], "f_corrected": diag[4],
                "z_filt": diag[5:]}


def from_spec(problem, arg: str | None) -> "ClippedOptimal":
    """``clipped_optimal[:FILE]``: designed for the problem, or the design saved in ``FILE``."""
    if arg:
        design = ClippedOptimalDesign.load(arg)
        if abs(design.dt - problem.sensors.dt) > 1e-12:
            raise StudioInputError(f"{arg}: field 'dt' is {design.dt} s, the problem samples at "
                                   f"{problem.sensors.dt} s")
        if design.v_max != problem.damper.v_max:
            raise StudioInputError(f"{arg}: field 'v_max' is {design.v_max} V, the problem's damper has "
                                   f"v_max = {problem.damper.v_max} V")
    else:
        design = design_clipped_optimal(problem)
    return ClippedOptimal(design)
