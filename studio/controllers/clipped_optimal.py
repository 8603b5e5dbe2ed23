"""Clipped-optimal control (Dyke, Spencer, Sain and Carlson 1996), the semi-active baseline.

An LQG regulator computes the force ``f_c`` (N) a fully active device would apply, and each
damper's voltage is switched between 0 and its ``v_max``::

    v = v_max * H((f_c - f) f)

with ``f`` the damper force now (``H`` the unit step, ``H(0) = 0``). The ``"continuous"``
voltage law (``voltage_law``) sets instead the voltage whose model force is the desired one,
``v = clip((f_c - F(0 V)) / (F(1 V) - F(0 V)), 0, v_max)`` (the force affine in the voltage,
as the Bingham-type models are; ``v = 0`` where the force does not depend on it): a law a
voltage-scheduled controller can express, for comparison with the LPV design. Where the problem measures
a damper's force (a ``damper-force`` channel, a load cell), ``f`` is that measurement: Dyke et
al.'s original algorithm. Otherwise ``f`` is the design damper model (any model, through the same
``force_expr``; a model with internal states, such as Spencer's Bouc-Wen, is integrated inside
the controller) at the measured (or estimated) damper velocity and displacement and the
previously applied voltage; optionally corrected by the Kalman filter's force-error state
(``force_estimate``). The paper's setup measures no force.

Design (formulas, reasons and measured figures in ``docs/clipped-optimal.md``):

* LQR on the linear structure (:meth:`ShearBuilding.state_space`, the damper forces as inputs),
  cost ``int q_acc a_top^2 + sum_j q_drift,j d_j^2 + sum_j r_j F_j^2 dt`` with ``a_top`` the
  absolute top-floor acceleration and ``d_j`` the damper displacements (the paper's: the base
  drift); Bryson's-rule weights (design PGA, damper stroke, the damper's largest force) times
  dimensionless factors. Designed in continuous time and, for the sampled loop, as the exact
  sampled-data LQR (cost integrated over the ZOH sample).
* Kalman filter on the structure augmented with the ground acceleration (a first-order
  Gauss-Markov process, the process noise), a random-walk correction of each damper's force, and
  the sensors' discrete low-pass filters (so the estimate is not delayed by them); ZOH-discretised
  with exact noise covariances (Van Loan), steady-state gain from the discrete Riccati equation.
  Its measurements are the problem's displacement, acceleration and damper-displacement channels
  (:mod:`studio.controllers.estimation`; the paper's four filtered raw channels); the damper
  velocity channels carry nothing new and feed the force model instead.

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
from studio.controllers.estimation import MIN_NOISE, ChannelModel, channel_model, not_detectable
from studio.fileio import read_artifact, write_artifact
from studio.errors import SolverError, StudioInputError
from studio.models.dampers import DamperModel, force_capacity, make_damper
from studio.models.structure import ShearBuilding
from studio.models.sensors import MEASUREMENT_NAMES
from studio.settings import CLIPPED_FORCE_ESTIMATES as FORCE_ESTIMATES
from studio.settings import CLIPPED_VELOCITY_SOURCES as VELOCITY_SOURCES
from studio.settings import CLIPPED_VOLTAGE_LAWS as VOLTAGE_LAWS
from studio.settings import ClippedOptimalSettings, unknown_key_message
from studio.synthesis.sampled import sampled_cost, van_loan_noise, zoh

#: Peak factor of the design ground motion: RMS = PGA / peak factor (a usual value for
#: earthquake records and for Gaussian processes of a few hundred cycles).
PEAK_FACTOR = 3.0
#: Default design PGA (g) when the problem lists no cases.
DEFAULT_DESIGN_PGA_G = 0.4
#: Lower bounds of the sensor noise levels used in the Kalman filter when the problem sets a
#: level to zero (the filter needs a positive-definite measurement covariance): 1 um, 1e-4 m/s^2.
MIN_NOISE_DISP_M = MIN_NOISE["displacement"]
MIN_NOISE_ACC_M_S2 = MIN_NOISE["acceleration"]
#: The force-model correction dF is a random walk that may move by the damper's whole force
#: range in this time (s): the true force sticks (Karnopp) or flips sign at a velocity reversal
#: within a sample or two, which the delayed measured velocity sees late.
FORCE_ERROR_TIME_S = 0.01
#: version 3: any number of dampers and any sensor set (version 2: one damper, the paper's sensors)
FORMAT, FORMAT_VERSION = "studio.clipped-optimal-design", 3

_ARRAYS = ("A_struct", "B_force_struct", "B_ground_struct", "K_continuous", "K", "A", "B_interval",
           "B_measured", "H", "D_measured", "M", "Q_process", "R_measurement", "damper_selector")


@dataclass(frozen=True)
class ClippedOptimalDesign:
    """A clipped-optimal design: everything the sampled step needs, SI units.

    Estimator state ``z = [q (n), q' (n), ag, dF (n_d), sensor-filter states]``: ``n`` DOF
    relative to the table (m, m/s), the ground acceleration ``ag`` (m/s^2), each damper's
    force-model error ``dF`` (N), the filter states of the estimator's channels in their order
    (the paper's: four channels, two states each).

    Discrete model (sample ``k``, interval ``dt``)::

        z[k+1] = A z[k] + B_interval F_int[k] + B_measured F_meas[k] + process noise
        y[k]   = H z[k] + D_measured F_meas[k] + measurement noise   (the estimator's channels)

    ``F_meas`` is the damper forces at ``t_k`` with the previous voltages (in the accelerations
    the sensors see at ``t_k``): measured where the problem has the damper's force channel, else
    the model force; ``F_int`` the force held over the sample with the new voltages (the
    measured force held, or the model's); the true force is ``F`` plus ``dF``. Per step, with
    ``e = y - H z_pred - D_measured F_meas``::

        z_filt  = z_pred + M e
        f_c     = -K z_filt[:2n]                              desired forces (N)
        f       = F_meas            ("model", or measured)  or  F_meas + z_filt[dF]  ("corrected")
        v_j     = v_max_j if (f_c_j - f_j) f_j > 0 else 0     (V, "switched")
                  clip((f_c_j - F_j(0)) / (F_j(1) - F_j(0)), 0, v_max_j)   ("continuous")
        z_pred' = A z_filt + B_interval F_int + B_measured F_meas

    Attributes
    ----------
    dt : sample interval (s)
    v_max : each damper's switched voltage (V)
    damper_models, damper_params : each damper's force model (any model, N)
    damper_between : the levels each damper connects (``None``: by ``damper_selector`` only)
    damper_selector : ``E`` (n_d x n), the damper displacements ``E q``
    velocity_source : damper velocity in the force model, ``"measured"`` (the damper's velocity
        channel) or ``"estimated"`` (the Kalman estimate)
    force_estimate : ``"model"`` or ``"corrected"`` force ``f`` in the switching law (for the
        dampers whose force is not measured)
    voltage_law : ``"switched"`` or ``"continuous"`` (the model's inverse at the desired force)
    inputs : the measurement names the step reads: the estimator's channels, then each
        damper's velocity and force channels where used (see ``estimator_inputs``,
        ``velocity_inputs``, ``force_inputs``, ``displacement_inputs``: per damper the name
        used, ``""`` for none)
    weights : the LQR weights and noise intensities as designed, with their scales
    A_struct, B_force_struct, B_ground_struct : continuous structure model (2n states)
    K_continuous : continuous-time LQR gain (N per state unit), for reference
    K : sampled-data LQR gain used by the step (n_d x 2n)
    A, B_interval, B_measured, H, D_measured : the discrete estimator model above
    M : filter (measurement-update) gain (nz x channels)
    Q_process, R_measurement : the discrete noise covariances behind ``M``
    state_names : names of the estimator states
    """

    dt: float
    v_max: tuple[float, ...]
    damper_models: tuple[str, ...]
    damper_params: tuple[dict, ...]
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
    damper_selector: np.ndarray = field(default_factory=lambda: np.array([[1.0, 0.0, 0.0]]))
    damper_between: tuple = ((0, 1),)
    estimator_inputs: tuple[str, ...] = MEASUREMENT_NAMES[:4]
    velocity_inputs: tuple[str, ...] = (MEASUREMENT_NAMES[4],)
    force_inputs: tuple[str, ...] = ("",)
    displacement_inputs: tuple[str, ...] = ("",)
    voltage_law: str = "switched"

    # -- derived quantities ---------------------------------------------------------------
    @property
    def n_structure(self) -> int:
        """Number of structural states (2 n_dof)."""
        return self.A_struct.shape[0]

    @property
    def n_dampers(self) -> int:
        return len(self.v_max)

    @property
    def n_estimator(self) -> int:
        return self.A.shape[0]

    @property
    def inputs(self) -> tuple[str, ...]:
        """The measurement names the step reads, in order (estimator channels, then the other
        channels in use, each once)."""
        extra = [x for x in self.velocity_inputs + self.displacement_inputs + self.force_inputs if x]
        return tuple(dict.fromkeys(self.estimator_inputs + tuple(extra)))

    @property
    def ground_index(self) -> int:
        """Index of the ground-acceleration state in ``z``."""
        return self.n_structure

    @property
    def force_error_index(self) -> int:
        """Index of the first damper's force-model error state ``dF`` in ``z``."""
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

    def dampers(self) -> list[DamperModel]:
        return [make_damper(m, p) for m, p in zip(self.damper_models, self.damper_params)]

    def damper(self) -> DamperModel:
        """The first damper's force model."""
        return self.dampers()[0]

    # -- persistence ------------------------------------------------------------------------
    def to_dict(self) -> dict:
        d = asdict(self)
        for k in _ARRAYS:
            d[k] = np.asarray(getattr(self, k)).tolist()
        for k in ("state_names", "v_max", "damper_models", "estimator_inputs", "velocity_inputs", "force_inputs",
                  "displacement_inputs"):
            d[k] = list(getattr(self, k))
        d["damper_params"] = [dict(p) for p in self.damper_params]
        d["damper_between"] = [list(b) if b is not None else None for b in self.damper_between]
        return d

    def save(self, path: str | Path) -> Path:
        """Write the design as a studio design file (:data:`FORMAT`; arrays as nested lists, SI)."""
        return write_artifact(path, FORMAT, FORMAT_VERSION, self.to_dict())

    @classmethod
    def from_dict(cls, data: dict, source: str = "<dict>") -> "ClippedOptimalDesign":
        kw = {}
        defaults = {f.name for f in fields(cls) if f.default is not dataclasses.MISSING
                    or f.default_factory is not dataclasses.MISSING}
        for f in fields(cls):
            if f.name not in data:
                if f.name in defaults:
                    continue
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
            else:
                try:
                    value = _field_value(f.name, value)
                except (TypeError, ValueError):
                    raise StudioInputError(f"{source}: field '{f.name}' is malformed: {value!r}") from None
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
        n, nz, ny, nd = self.n_structure, self.n_estimator, self.H.shape[0], self.n_dampers
        expect = {"A_struct": (n, n), "B_force_struct": (n, nd), "B_ground_struct": (n, 1), "K_continuous": (nd, n),
                  "K": (nd, n), "A": (nz, nz), "B_interval": (nz, nd), "B_measured": (nz, nd), "H": (ny, nz),
                  "D_measured": (ny, nd), "M": (nz, ny), "Q_process": (nz, nz),
                  "R_measurement": (ny, ny), "damper_selector": (nd, n // 2)}
        for name, shape in expect.items():
            if np.shape(getattr(self, name)) != shape:
                raise StudioInputError(f"{source}: field '{name}' has shape {np.shape(getattr(self, name))}, "
                                       f"expected {shape}")
        if ny != len(self.estimator_inputs):
            raise StudioInputError(f"{source}: field 'H' has {ny} rows, expected {len(self.estimator_inputs)} (the "
                                   "estimator's channels)")
        for name in ("damper_models", "damper_params", "damper_between", "velocity_inputs", "force_inputs",
                     "displacement_inputs"):
            if len(getattr(self, name)) != nd:
                raise StudioInputError(f"{source}: field '{name}' has {len(getattr(self, name))} entries, expected "
                                       f"{nd} (one per damper)")
        if self.force_estimate not in FORCE_ESTIMATES:
            raise StudioInputError(f"{source}: field 'force_estimate' is {self.force_estimate!r}; "
                                   f"known: {', '.join(FORCE_ESTIMATES)}")
        if self.voltage_law not in VOLTAGE_LAWS:
            raise StudioInputError(f"{source}: field 'voltage_law' is {self.voltage_law!r}; "
                                   f"known: {', '.join(VOLTAGE_LAWS)}")
        if self.velocity_source not in VELOCITY_SOURCES:
            raise StudioInputError(f"{source}: field 'velocity_source' is {self.velocity_source!r}; "
                                   f"known: {', '.join(VELOCITY_SOURCES)}")
        if not (np.isfinite(self.dt) and self.dt > 0 and all(np.isfinite(v) and v > 0 for v in self.v_max)):
            raise StudioInputError(f"{source}: fields 'dt' and 'v_max' must be positive, got {self.dt}, {self.v_max}")
        for j, (model, params) in enumerate(zip(self.damper_models, self.damper_params)):
            try:
                make_damper(model, params)
            except StudioInputError as exc:
                raise StudioInputError(f"{source}: fields 'damper_models', 'damper_params' (damper {j + 1}): {exc}") \
                    from None


def _finite_numbers(value) -> bool:
    """A number, or lists and tables of them, all finite."""
    if isinstance(value, dict):
        return all(_finite_numbers(v) for v in value.values())
    if isinstance(value, (list, tuple)):
        return all(_finite_numbers(v) for v in value)
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _field_value(name: str, value):
    """A design file's field as the dataclass holds it, type-checked (TypeError or ValueError
    when it is malformed)."""
    if name in ("state_names", "damper_models", "estimator_inputs", "velocity_inputs", "force_inputs",
                "displacement_inputs"):
        if not isinstance(value, list) or not all(isinstance(s, str) for s in value):
            raise TypeError(name)
        return tuple(value)
    if name == "dt":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise TypeError(name)
        return float(value)
    if name == "v_max":
        if not isinstance(value, list) or not _finite_numbers(value):
            raise TypeError(name)
        return tuple(float(v) for v in value)
    if name in ("velocity_source", "force_estimate", "voltage_law"):
        if not isinstance(value, str):
            raise TypeError(name)
        return value
    if name == "weights":
        if not isinstance(value, dict) or not _finite_numbers(value):
            raise TypeError(name)
        return value
    if name == "damper_params":
        if not isinstance(value, list) or not all(isinstance(p, dict) and _finite_numbers(p) for p in value):
            raise TypeError(name)
        return tuple(dict(p) for p in value)
    if name == "damper_between":
        return tuple(tuple(int(i) for i in b) if b is not None else None for b in value)
    return value


# -- design -------------------------------------------------------------------------------
def _riccati(fn, *args, what: str, **kw):
    try:
        X = fn(*args, **kw)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise SolverError(f"clipped-optimal design: the {what} Riccati equation failed: {exc}") from None
    if not np.all(np.isfinite(X)):
        raise SolverError(f"clipped-optimal design: the {what} Riccati solution is not finite")
    return X


def damper_force_capacity(damper: DamperModel, v_max: float, stroke_m: float = 0.02,
                          v_range_m_s: float = 2.0) -> float:
    """The damper's force scale (N): :func:`studio.models.dampers.force_capacity` (for a static
    model, the largest force at ``v_max`` for velocities up to ``v_range_m_s``)."""
    return force_capacity(damper, v_max, stroke_m, v_range_m_s)


def required_inputs(problem, velocity_source: str | None = None, estimator_channels=None):
    """The channels clipped-optimal control reads on ``problem``: the estimator's channels
    (:func:`studio.controllers.estimation.channel_model`; ``estimator_channels``, default the
    problem's ``[design.clipped_optimal]`` ones, chooses among them), then per damper the name of
    its measured force, velocity and displacement channel (``""``: not used). A clear error when
    the problem lacks what is needed."""
    s = problem.design.clipped_optimal
    velocity_source = velocity_source or s.velocity_source
    estimator_channels = s.estimator_channels if estimator_channels is None else tuple(estimator_channels)
    where = f"{problem.source or 'problem'}: clipped-optimal control"
    sensors = problem.sensors
    channels = select_channels(channel_model(ShearBuilding.from_spec(problem.structure), sensors, where),
                               estimator_channels, where)
    force_inputs = tuple(sensors.channel("damper-force", j) or "" for j in range(problem.n_dampers))
    velocity_inputs, displacement_inputs = [], []
    for j, d in enumerate(problem.dampers):
        model_based = not force_inputs[j]
        vel = sensors.velocity_of(j) if velocity_source == "measured" and model_based else None
        if velocity_source == "measured" and model_based and vel is None:
            raise StudioInputError(
                f"{where}: velocity_source = 'measured' needs the velocity of damper {d.name!r}, which the problem's "
                "sensors do not give (a displacement channel at each end it does not share with the ground, or a "
                "damper-displacement channel); measure its force or set [design.clipped_optimal] velocity_source = "
                "\"estimated\"")
        velocity_inputs.append(vel or "")
        dynamic = make_damper(d.model, d.params).n_states > 0
        disp = sensors.channel("damper-displacement", j) if model_based and dynamic else None
        displacement_inputs.append(disp or "")
    return channels, force_inputs, tuple(velocity_inputs), tuple(displacement_inputs)


def select_channels(channels: ChannelModel, names, where: str) -> ChannelModel:
    """The estimator channels ``names`` of ``channels``, in the problem's order (all of them
    when ``names`` is empty); a clear error naming an unknown one."""
    if not names:
        return channels
    unknown = [n for n in names if n not in channels.names]
    if unknown:
        raise StudioInputError(f"{where}: [design.clipped_optimal] estimator_channels names {unknown[0]!r}, which is "
                               f"not one of the problem's estimator channels ({', '.join(channels.names)})")
    keep = [i for i, n in enumerate(channels.names) if n in names]
    return ChannelModel(tuple(channels.names[i] for i in keep), tuple(channels.quantities[i] for i in keep),
                        channels.C[keep], channels.D[keep], tuple(channels.filters[i] for i in keep),
                        channels.noise[keep])


def design_clipped_optimal(problem, settings: ClippedOptimalSettings | None = None,
                           **overrides) -> ClippedOptimalDesign:
    """Design the clipped-optimal controller for ``problem``.

    Parameters
    ----------
    problem : :class:`studio.problem.Problem` (structure, dampers of any model, sensors)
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
        ``q_drift,j = drift_weight / stroke_j^2`` (1/m^2),
        ``r_j = force_weight / F_cap,j^2`` (1/N^2), ``F_cap,j`` damper j's force scale at
        ``v_max`` (:func:`studio.models.dampers.force_capacity`)
    design_pga_g : PGA (g) of the design ground motion; default the mean of the problem's
        cases (0.4 g without cases). Sets the acceleration scale and the process noise
    ground_band_hz : corner (Hz) of the first-order Gauss-Markov model of the ground
        acceleration, ``ag' = -w_g ag + w``, ``w_g = 2 pi band``, stationary RMS
        ``sigma = g design_pga_g / PEAK_FACTOR``, so ``w`` has intensity ``2 w_g sigma^2``
    velocity_source : ``"measured"`` or ``"estimated"`` damper velocity in the force model
    force_estimate : ``"model"`` (the force model alone) or ``"corrected"`` (plus the Kalman
        filter's force-error state) as ``f`` in the switching law
    voltage_law : ``"switched"`` (0 or ``v_max``) or ``"continuous"`` (the model's inverse at
        ``f_c``, clipped; every damper's model must be static, its force a function of the
        voltage now)
    estimator_channels : the channels the Kalman filter reads; empty: all of them

    Channels: the estimator reads the problem's displacement, acceleration and damper-
    displacement channels (or the ``estimator_channels`` among them); a damper with a
    ``damper-force`` channel switches on its measured force; ``velocity_source = "measured"``
    needs each model-estimated damper's velocity channel.

    Returns
    -------
    ClippedOptimalDesign

    Raises
    ------
    StudioInputError : a non-positive weight or band, an unknown option, a missing channel
    SolverError : a Riccati equation without a stabilising solution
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
    dampers = [make_damper(d.model, d.params) for d in problem.dampers]
    nd = len(dampers)

    st = ShearBuilding.from_spec(problem.structure)
    n = st.n_dof
    if n < 2:
        raise StudioInputError("design_clipped_optimal: the structure needs at least 2 DOF (base and a floor)")
    A, BF, Bw = st.state_space()
    dt = problem.sensors.dt
    v_max = tuple(float(d.v_max) for d in problem.dampers)

    channels, force_inputs, velocity_inputs, displacement_inputs = required_inputs(problem, velocity_source,
                                                                                   s.estimator_channels)
    if s.voltage_law == "continuous":
        dynamic = [d.name for d, dm in zip(problem.dampers, dampers) if dm.n_states]
        if dynamic:
            raise StudioInputError(f"design_clipped_optimal: voltage_law = 'continuous' inverts a static force model; "
                                   f"damper {dynamic[0]!r} has a model with internal states (its force does not "
                                   "follow the voltage now): use voltage_law = 'switched'")
    top = n - 1
    acc_rows = A[n:, :]                                    # q'' = acc_rows xi + BF[n:] F + Bw[n:] ag
    E = st.damper_selector + 0.0
    E_xi = np.hstack([E, np.zeros((nd, n))])

    # LQR: regulated z = [absolute top-floor acceleration, damper displacements].
    g_pga = G_ACC * design_pga_g
    f_cap = np.array([force_capacity(dm, vm, d.stroke_m) for dm, vm, d in zip(dampers, v_max, problem.dampers)])
    strokes = np.array([d.stroke_m for d in problem.dampers])
    q_acc = acc_weight / g_pga**2
    q_drift = drift_weight / strokes**2
    r_force = force_weight / f_cap**2
    Cz = np.vstack([acc_rows[top], E_xi])
    Dz = np.vstack([BF[n + top, :], np.zeros((nd, nd))])
    Wz = np.diag([q_acc, *q_drift])
    Q = Cz.T @ Wz @ Cz
    N = Cz.T @ Wz @ Dz
    R = np.diag(r_force) + Dz.T @ Wz @ Dz
    P = _riccati(scipy.linalg.solve_continuous_are, A, BF, Q, R, s=N, what="continuous LQR")
    K_c = np.linalg.solve(R, BF.T @ P + N.T)
    Qd, Nd, Rd, Ad, BdF = sampled_cost(A, BF, Q, N, R, dt)
    Pd = _riccati(scipy.linalg.solve_discrete_are, Ad, BdF, Qd, Rd, s=Nd, what="sampled-data LQR")
    K_d = np.linalg.solve(Rd + BdF.T @ Pd @ BdF, BdF.T @ Pd @ Ad + Nd.T)

    # Estimator model. Continuous augmented state x_a = [xi, ag, dF]: the ground acceleration as
    # a first-order Gauss-Markov process (corner ground_band_hz, stationary RMS g pga /
    # PEAK_FACTOR), and dF, a random-walk correction of each damper's force (stiction, the
    # delayed measured velocity, the force sensor's errors); ZOH-discretised with the force
    # held, noise covariance exact (Van Loan). Then the sensors' discrete low-pass filters, fed by
    # the raw channels.
    sigma_ag = g_pga / PEAK_FACTOR
    w_g = 2.0 * np.pi * ground_band_hz
    q_g = 2.0 * w_g * sigma_ag**2
    q_f = f_cap**2 / FORCE_ERROR_TIME_S
    ns = 2 * n
    na = ns + 1 + nd
    Aa = np.zeros((na, na))
    Aa[:ns, :ns], Aa[:ns, ns:ns + 1], Aa[:ns, ns + 1:] = A, Bw, BF
    Aa[ns, ns] = -w_g
    Ba = np.vstack([BF, np.zeros((1 + nd, nd))])
    Ga = np.zeros((na, 1 + nd))
    Ga[ns, 0] = 1.0
    Ga[ns + 1:, 1:] = np.eye(nd)
    Ad_a, Bd_a = zoh(Aa, Ba, dt)
    Qd_a = van_loan_noise(Aa, Ga @ np.diag([q_g, *q_f]) @ Ga.T, dt)
    m = channels.m
    C_raw_a = np.hstack([channels.C, np.zeros((m, 1)), channels.D])  # dF acts on the structure like F

    Afb, Bfb, Cfb, Dfb = channels.filter_blocks()
    nfb = Afb.shape[0]
    Az = np.block([[Ad_a, np.zeros((na, nfb))], [Bfb @ C_raw_a, Afb]])
    B_int = np.vstack([Bd_a, np.zeros((nfb, nd))])
    B_meas = np.vstack([np.zeros((na, nd)), Bfb @ channels.D])
    H = np.hstack([Dfb @ C_raw_a, Cfb])
    D_meas = Dfb @ channels.D

    gain = channels.noise_gains()
    Qz = scipy.linalg.block_diag(Qd_a, np.zeros((nfb, nfb)))
    Ry = channels.covariance()
    Pk = _riccati(scipy.linalg.solve_discrete_are, Az.T, H.T, Qz, Ry, what="Kalman filter")
    M = np.linalg.solve((H @ Pk @ H.T + Ry).T, (Pk @ H.T).T).T

    filter_names = [f"filter_{ch}_{j}" for ch, f in zip(channels.names, channels.filters)
                    for j in range(f[0].shape[0] if f is not None else 0)]
    force_names = ["force_error"] if nd == 1 else [f"force_error_{d.name}" for d in problem.dampers]
    names = tuple([f"q{i}" for i in range(n)] + [f"qd{i}" for i in range(n)] + ["ground_acc"] + force_names
                  + filter_names)
    per = {"drift_scale_m": [float(x) for x in strokes], "force_scale_n": [float(x) for x in f_cap],
           "q_drift": [float(x) for x in q_drift], "r_force": [float(x) for x in r_force],
           "force_error_intensity_n2_s": [float(x) for x in q_f]}
    weights = {"acc_weight": float(acc_weight), "drift_weight": float(drift_weight),
               "force_weight": float(force_weight), "design_pga_g": float(design_pga_g),
               "acc_scale_m_s2": g_pga, **{k: (v[0] if nd == 1 else v) for k, v in per.items()},
               "q_acc": q_acc, "ground_band_hz": float(ground_band_hz), "peak_factor": PEAK_FACTOR,
               "ground_rms_m_s2": sigma_ag, "ground_intensity_m2_s5": q_g,
               "force_error_time_s": FORCE_ERROR_TIME_S,
               "noise": {nm: float(x) for nm, x in zip(channels.names, channels.noise)},
               "filter_noise_gain": float(gain[0]) if np.all(gain == gain[0]) else [float(x) for x in gain]}
    if channels.names == MEASUREMENT_NAMES[:4]:  # the paper's keys
        weights.update(noise_disp_m=float(channels.noise[0]), noise_acc_m_s2=float(channels.noise[2]))
    design = ClippedOptimalDesign(
        dt=dt, v_max=v_max, damper_models=tuple(d.model for d in problem.dampers),
        damper_params=tuple(dict(d.params) for d in problem.dampers),
        velocity_source=velocity_source, force_estimate=force_estimate, weights=weights, A_struct=A,
        B_force_struct=BF, B_ground_struct=Bw,
        K_continuous=K_c, K=K_d, A=Az, B_interval=B_int, B_measured=B_meas, H=H, D_measured=D_meas, M=M,
        Q_process=Qz, R_measurement=Ry, state_names=names, damper_selector=E,
        damper_between=tuple(d.between for d in problem.dampers), estimator_inputs=channels.names,
        velocity_inputs=tuple(velocity_inputs), force_inputs=force_inputs,
        displacement_inputs=tuple(displacement_inputs), voltage_law=s.voltage_law)
    rho = np.max(np.abs(design.estimator_eigenvalues()))
    if not rho < 1:
        raise SolverError(not_detectable("clipped-optimal design", rho, design.A - design.L_predictor @ design.H,
                                         names))
    return design


# -- the controller -----------------------------------------------------------------------
def _damper_coordinate(v, between, row):
    """A damper's displacement or velocity from the level displacements or velocities ``v``."""
    if between is not None:
        lo, hi = between
        return v[hi - 1] if lo == 0 else v[hi - 1] - v[lo - 1]
    return ca.mtimes(ca.DM(row.reshape(1, -1)), v)


def inverse_voltage(f_c, f_0v, f_1v, v_max):
    """The voltage in ``[0, v_max]`` whose force ``f_0v + v (f_1v - f_0v)`` is nearest ``f_c``
    (0 where the force does not depend on the voltage, as at zero velocity)."""
    slope = f_1v - f_0v
    ratio = (f_c - f_0v) / ca.if_else(slope == 0, 1.0, slope)
    return ca.if_else(slope == 0, 0.0, ca.fmin(ca.fmax(ratio, 0.0), v_max))


def _advance_damper(damper: DamperModel, s, xd, x, v, dt: float):
    """A damper model's internal states over one sample (RK4, its own minimum substeps), the
    velocity, displacement and voltage held."""
    steps = max(1, damper.min_substeps)
    h = dt / steps
    for _ in range(steps):
        k1 = damper.state_rate_expr(xd, x, v, s)
        k2 = damper.state_rate_expr(xd, x, v, s + h / 2 * k1)
        k3 = damper.state_rate_expr(xd, x, v, s + h / 2 * k2)
        k4 = damper.state_rate_expr(xd, x, v, s + h * k3)
        s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return s


#: the design's numbers the step uses (:func:`step_expressions`' ``numbers``)
STEP_MATRICES = ("H", "D_measured", "M", "K", "A", "B_interval", "B_measured")


def step_expressions(design: ClippedOptimalDesign, numbers: dict | None = None) -> dict:
    """The step as SX expressions of ``xc = [z_pred, v_prev (n_d), damper model states]`` and its
    inputs (:attr:`ClippedOptimalDesign.inputs`): ``xc_next``, ``v`` (V), ``f_c`` (N), ``f`` (the
    force in the switching law, N), ``f_model`` (N), ``f_corrected`` (model plus estimated
    error, N), ``z_filt`` (filtered estimate); one entry per damper where it says force.

    ``numbers``: SX symbols standing for the matrices :data:`STEP_MATRICES` and ``v_max`` (the
    step of a whole family of designs, :mod:`studio.controllers.parametric`); default the
    design's own values."""
    dampers = design.dampers()
    nd, nz, ns = design.n_dampers, design.n_estimator, design.n_structure
    n = ns // 2
    names = design.inputs
    ms = [dm.n_states if not design.force_inputs[j] else 0 for j, dm in enumerate(dampers)]
    xc = ca.SX.sym("xc", nz + nd + sum(ms))
    meas = ca.SX.sym("meas", len(names))
    z_pred, v_prev = xc[:nz], xc[nz:nz + nd]
    offsets = np.cumsum([nz + nd] + ms)
    s_model = [xc[offsets[j]:offsets[j + 1]] for j in range(nd)]
    numbers = numbers or {}

    def mat(key):  # the design's matrix, or the symbol standing for it
        return numbers[key] if key in numbers else ca.DM(getattr(design, key))

    v_max = numbers.get("v_max", design.v_max)
    y = meas[:len(design.estimator_inputs)]
    E = np.asarray(design.damper_selector)

    def channel(name):
        return meas[names.index(name)]

    def velocity(j, z):
        if design.velocity_inputs[j]:
            return channel(design.velocity_inputs[j])
        return _damper_coordinate(z[n:ns], design.damper_between[j], E[j])

    def displacement(j, z):
        if design.displacement_inputs[j]:
            return channel(design.displacement_inputs[j])
        return _damper_coordinate(z[:n], design.damper_between[j], E[j])

    def model_force(j, z, v):
        return dampers[j].force_expr(velocity(j, z), displacement(j, z) if dampers[j].n_states else 0.0, v,
                                     s_model[j], smooth=False)

    f_model = [channel(design.force_inputs[j]) if design.force_inputs[j] else model_force(j, z_pred, v_prev[j])
               for j in range(nd)]
    F_meas = ca.vertcat(*f_model)
    e = y - ca.mtimes(mat("H"), z_pred) - ca.mtimes(mat("D_measured"), F_meas)
    z_filt = z_pred + ca.mtimes(mat("M"), e)
    i_df = design.force_error_index
    f_corrected = [f_model[j] + z_filt[i_df + j] for j in range(nd)]
    f = [f_corrected[j] if design.force_estimate == "corrected" and not design.force_inputs[j] else f_model[j]
         for j in range(nd)]
    f_c = -ca.mtimes(mat("K"), z_filt[:ns])
    if design.voltage_law == "continuous":
        v = [inverse_voltage(f_c[j], model_force(j, z_pred, 0.0), model_force(j, z_pred, 1.0), v_max[j])
             for j in range(nd)]
    else:
        v = [ca.if_else((f_c[j] - f[j]) * f[j] > 0, v_max[j], 0.0) for j in range(nd)]
    f_int = [f_model[j] if design.force_inputs[j] else model_force(j, z_filt, v[j]) for j in range(nd)]
    z_next = ca.mtimes(mat("A"), z_filt) + ca.mtimes(mat("B_interval"), ca.vertcat(*f_int)) \
        + ca.mtimes(mat("B_measured"), F_meas)
    s_next = [_advance_damper(dampers[j], s_model[j], velocity(j, z_filt), displacement(j, z_filt), v[j], design.dt)
              for j in range(nd) if ms[j]]
    return {"xc": xc, "meas": meas, "xc_next": ca.vertcat(z_next, *v, *s_next), "v": ca.vertcat(*v), "f_c": f_c,
            "f": ca.vertcat(*f), "f_model": F_meas, "f_corrected": ca.vertcat(*f_corrected), "z_filt": z_filt,
            "n_model_states": sum(ms)}


class ClippedOptimal(CasadiController):
    """The clipped-optimal controller of a :class:`ClippedOptimalDesign`.

    Controller state ``xc = [z_pred (estimator prediction), v_prev (V, per damper), the force
    models' internal states]``, at rest initially (the models' own initial states)."""

    def __init__(self, design: ClippedOptimalDesign, name: str = "clipped_optimal", measurements=None):
        self.design = design
        ex = step_expressions(design)
        f = ca.Function("clipped_optimal_step", [ex["xc"], ex["meas"]], [ex["xc_next"], ex["v"]],
                        ["xc", "meas"], ["xc_next", "v"])
        self.diagnostics_function = ca.Function(
            "clipped_optimal_diagnostics", [ex["xc"], ex["meas"]],
            [ex["xc_next"], ca.vertcat(ex["v"], ex["f_c"], ex["f"], ex["f_model"], ex["f_corrected"], ex["z_filt"])],
            ["xc", "meas"], ["xc_next", "diag"])
        x0 = [np.zeros(design.n_estimator + design.n_dampers)]
        x0 += [dm.initial_state() for j, dm in enumerate(design.dampers())
               if not design.force_inputs[j] and dm.n_states]
        super().__init__(name, f, np.concatenate(x0), inputs=design.inputs,
                         measurements=measurements if measurements is not None else MEASUREMENT_NAMES)

    def replay(self, measurements: np.ndarray) -> dict[str, np.ndarray]:
        """Run the controller from rest over recorded measurements (one row per measurement of
        the problem it was made for, e.g. ``SimulationResult.measurements`` of a run with this
        controller, which it reproduces; or its own inputs only).

        Returns per sample: ``voltage`` (V), desired force ``f_c`` (N), the switching law's
        force ``f`` (N), ``f_model`` and ``f_corrected`` (N), and the filtered estimator state
        ``z_filt`` (nz x N, :attr:`ClippedOptimalDesign.state_names`); with several dampers the
        force and voltage entries have one row per damper."""
        meas = np.asarray(measurements, dtype=float)
        if meas.ndim != 2:
            raise StudioInputError(f"replay: measurements must be (measurements, N), got shape {meas.shape}")
        meas = self.select(meas)
        _, diag = self.diagnostics_function.mapaccum("replay", meas.shape[1])(self.x0, meas)
        diag = np.asarray(diag)
        nd = self.design.n_dampers
        part = [diag[i * nd:(i + 1) * nd] for i in range(5)]
        part = [p[0] if nd == 1 else p for p in part]
        return {"voltage": part[0], "f_c": part[1], "f": part[2], "f_model": part[3], "f_corrected": part[4],
                "z_filt": diag[5 * nd:]}


def from_spec(problem, arg: str | None) -> "ClippedOptimal":
    """``clipped_optimal[:FILE]``: designed for the problem, or the design saved in ``FILE``."""
    if arg:
        design = ClippedOptimalDesign.load(arg)
        if abs(design.dt - problem.sensors.dt) > 1e-12:
            raise StudioInputError(f"{arg}: field 'dt' is {design.dt} s, the problem samples at "
                                   f"{problem.sensors.dt} s")
        if list(design.v_max) != [d.v_max for d in problem.dampers]:
            raise StudioInputError(f"{arg}: field 'v_max' is {list(design.v_max)} V, the problem's dampers have "
                                   f"v_max = {[d.v_max for d in problem.dampers]} V")
    else:
        design = design_clipped_optimal(problem)
    return ClippedOptimal(design, measurements=problem.sensors.measurement_names)
