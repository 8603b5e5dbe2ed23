"""Observer-based LPV H2 synthesis in force coordinates (``docs/lpv-h2.md``).

The design model has the damper *force* as its input. The damper enters through its model's
inverse at the measured velocity ``rho``: the controller asks for a force ``f`` and applies

    v = clip((f - F(rho, 0 V)) / (F(rho, 1 V) - F(rho, 0 V)), 0, v_max),

which is exact for the Bingham-type models (their force is affine in the voltage). Inside the
voltage range the quasi-LPV plant of the paper (``B2(rho) = B_F dF/dv``) then becomes the
force-input plant for every ``rho`` and every rate of change of ``rho``; the scheduling sits in
the inverse. With ``passive = "scheduled"`` the design model also carries the passive secant
``theta = k(rho) = F(rho, 0)/rho`` (quasi-LPV, eps-regularised) over ``[0, rho_max]``, a polytope
of two vertices in ``theta``, and the controller is scheduled on ``theta`` too.

Design model (SI units): the structure, a Kanai-Tajimi filter of the ground acceleration, and a
first-order force error ``dF`` (what the force model misses); measured ``y = [a2, x_b, ...]``
(the top level's absolute acceleration, the damper's displacement and any ``extra_channels``)
with white noise, through the channels' low-pass filters (``sensor_filters``); performance
``z = [a2, drift_weight x_b, force_weight f]``.

Synthesis: two convex problems with one constant Lyapunov matrix over the polytope, solved with
cvxpy and Clarabel: the H2 state feedback ``K(theta) = W(theta) Q^-1`` and the H2 filter
``L(theta) = P^-1 Y(theta)`` that estimates ``K x`` best (with one vertex, the passive force
inverted, their optimum is the LQG controller, taken from the two Riccati equations; the tests
check the LMI route against it). The controller is the observer
``xh' = A xh + B2 f_applied + L (y - C2 xh)``, ``f = K xh``: the applied force (after the
inverse and its clip) enters the observer, which is its anti-windup.

Certificate: an analysis LMI on the closed loop with one constant ``Q`` at both vertices (the
closed loop is affine in ``theta``): for *any* trajectory of ``rho`` (no rate bound) while the
voltage is inside ``[0, v_max]``, the loop is exponentially stable and each performance output
``z_i`` has peak at most ``sqrt(Z_ii)`` times the energy of ``w`` (``sqrt(trace Z)`` bounds the
H2 norm of every frozen loop). It is then checked a posteriori in congruence-normalised form at
points between the vertices, against python-control's H2 norms of the frozen loops, and on the
sampled loop (Tustin controller, zero-order-hold plant).

``discretisation = "sampled"`` (passive force inverted, an LTI model) designs the 500 Hz step
itself instead: the LQR of the zero-order-hold model with the cost integrated over each sample
and the current-estimator Kalman filter (two discrete Riccati equations); its certificate is the
discrete counterpart on the sampled loop (:meth:`LPVH2Design.sampled_closed_loop`), checked the
same way against python-control's discrete H2 norm.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import scipy.linalg

from studio.errors import SolverError, StudioInputError
from studio.settings import LPVH2Settings
from studio.synthesis.sampled import sampled_cost, tustin, van_loan_noise, zoh

#: strictness margin of the synthesis and analysis LMIs (scaled units)
LMI_MARGIN = 1e-7
#: the a posteriori checks: a normalised eigenvalue must be below ``-CHECK_TOL`` (decrease) or
#: above it (positivity); the frozen H2 norms must not exceed the bound by more than this
CHECK_TOL = 1e-9
NORM_TOL = 1e-6
#: the certificate's bound may exceed the analysis minimum by this much (relative), for margin
ANALYSIS_BACKOFF = 2e-3
#: points per check between the two vertices (both vertices included)
CHECK_POINTS = 11
#: the controller's fastest pole must stay below this fraction of the Nyquist frequency
POLE_LIMIT_FRACTION = 0.2
#: filter objective: the estimate of ``K x`` plus this small weight on the performance outputs
#: (keeps the filter defined where ``K`` ignores a state)
FILTER_OUTPUT_WEIGHT = 1e-3
FORMAT = "studio-lpv-h2-design"
VERSION = 1


@dataclass(frozen=True)
class ForcePlant:
    """The design model at the vertices ``theta`` (N s/m) of the passive secant (both 0 when the
    passive force is inverted): ``x' = A_j x + B1 w + B2 f``, ``z = C1 x + D12 f``,
    ``y = C2 x + D21 w``; states ``[q, q', ground filter (2), dF]`` and, with the sensor filters,
    two per filtered channel; ``w = [ground, force error, one noise per channel, one raw noise
    per filtered channel]``, ``y = [a2, x_b, extra channels]``,
    ``z = [a2, drift_weight x_b, force_weight f]``."""

    theta: tuple[float, float]
    A: tuple[np.ndarray, np.ndarray]
    B1: np.ndarray
    B2: np.ndarray
    C1: np.ndarray
    D12: np.ndarray
    C2: np.ndarray
    D21: np.ndarray
    state_names: tuple[str, ...]

    @property
    def n(self) -> int:
        return self.B1.shape[0]

    @property
    def scheduled(self) -> bool:
        """Two distinct vertices (the passive secant in the model); else the model is LTI."""
        return self.theta[0] != self.theta[1]

    def A_at(self, t: float) -> np.ndarray:
        """``A`` at the fraction ``t`` in ``[0, 1]`` of the way from vertex 0 to vertex 1."""
        return (1.0 - t) * self.A[0] + t * self.A[1]


def secant_range(damper, settings: LPVH2Settings) -> tuple[float, float]:
    """``(theta at rho_max, theta at 0)``: the passive secant's range (N s/m), or ``(0, 0)`` when
    the passive force is inverted."""
    if settings.passive == "inverted":
        return 0.0, 0.0
    k = secant_function(damper, settings.eps)
    return float(k(settings.rho_max)), float(k(0.0))


def secant_function(damper, eps: float):
    """``rho -> k(rho)`` (N s/m), the damper's eps-regularised passive secant (CasADi)."""
    import casadi as ca

    r = ca.SX.sym("rho")
    k, _ = damper.quasi_lpv_terms(r, eps)
    return ca.Function("passive_secant", [r], [k])


def force_plant(problem, settings: LPVH2Settings) -> ForcePlant:
    """The design model of ``problem`` (one Bingham-type damper, its displacement measured)."""
    from studio.models.dampers import BinghamType, make_damper
    from studio.models.structure import ShearBuilding

    d = problem.single_damper("the LPV H2 design")
    damper = make_damper(d.model, d.params)
    if not isinstance(damper, BinghamType):
        raise StudioInputError(f"damper {d.name!r} is {d.model!r}: the LPV H2 design inverts a force affine in the "
                               "voltage (a Bingham-type model: modified-bingham or bingham)")
    st = ShearBuilding.from_spec(problem.structure)
    n = st.n_dof
    A0, BF, Bw = st.state_space()
    top = 2 * n - 1
    if BF[top, 0] != 0.0:
        raise StudioInputError("the LPV H2 design needs the damper away from the top level (its measured "
                               "acceleration would depend on the force directly)")
    E = st.damper_selector.reshape(1, -1)
    e_vel = np.hstack([np.zeros((1, n)), E])
    e_disp = np.hstack([E, np.zeros((1, n))])
    w = 2.0 * np.pi * settings.ground_hz
    zeta = settings.ground_damping
    Af = np.array([[0.0, 1.0], [-w * w, -2.0 * zeta * w]])
    Cf = np.array([[w * w, 2.0 * zeta * w]])          # unit static gain from the filter's input
    ns = 2 * n + 3
    theta = secant_range(damper, settings)
    As = []
    for th in theta:
        A = np.zeros((ns, ns))
        A[:2 * n, :2 * n] = A0 + BF @ (th * e_vel)
        A[:2 * n, 2 * n:2 * n + 2] = Bw @ Cf
        A[:2 * n, 2 * n + 2:] = BF
        A[2 * n:2 * n + 2, 2 * n:2 * n + 2] = Af
        A[2 * n + 2, 2 * n + 2] = -1.0 / settings.force_error_tau_s
        As.append(A)
    acc = np.zeros((1, ns))
    acc[0, :2 * n] = A0[top]                            # the top row does not see the damper
    acc[0, 2 * n:2 * n + 2] = (Bw[top, 0] + st.Lambda[-1]) * Cf[0]
    disp = np.hstack([e_disp, np.zeros((1, 3))])
    B1 = np.zeros((ns, 4))
    B1[2 * n + 1, 0] = settings.ground_intensity
    B1[2 * n + 2, 1] = settings.force_error_n
    B2 = np.zeros((ns, 1))
    B2[:2 * n] = BF
    C1 = np.vstack([acc, settings.drift_weight * disp, np.zeros((1, ns))])
    D12 = np.array([[0.0], [0.0], [settings.force_weight]])
    channels = extra_channel_rows(problem, settings, st)
    # an acceleration sees the force (and the force error, which acts like it) directly
    extra = [np.hstack([row, np.zeros(2), [d]]) for row, d in channels]
    force_gain = np.array([0.0, 0.0] + [d for _, d in channels])
    C2 = np.vstack([acc, disp, *extra])
    ny = C2.shape[0]
    B1 = np.hstack([B1, np.zeros((ns, len(extra)))])
    D21 = np.zeros((ny, 2 + ny))
    D21[0, 2] = settings.acc_noise
    quantities = channel_quantities(problem, settings)
    for j in range(1, ny):
        D21[j, 2 + j] = settings.acc_noise if quantities[j] == "acceleration" else settings.drift_noise
    names = [f"q{i}" for i in range(n)] + [f"qd{i}" for i in range(n)] + ["ground_filter_0", "ground_filter_1",
                                                                            "force_error"]
    plant = ForcePlant(theta, tuple(As), B1, B2, C1, D12, C2, D21, tuple(names))
    cutoffs = sensor_cutoffs(problem, settings)
    direct = [name for name, d, cut in zip(measured_channels(problem, settings), force_gain, cutoffs)
              if d != 0.0 and not (settings.sensor_filters and cut > 0)]
    if direct:
        raise StudioInputError(f"[design.lpv_h2] extra_channels: {direct[0]!r} sees the damper force directly; the "
                               "design reads it only through its modelled low-pass filter (sensor_filters = true and "
                               "a filtered channel)")
    return with_sensor_filters(plant, problem, settings, force_gain) if settings.sensor_filters else plant


#: the channel quantities the design can read besides its two (an acceleration that sees the damper
#: force directly only through its modelled sensor filter)
EXTRA_QUANTITIES = ("displacement", "damper-displacement", "acceleration")


def readable_extra_channels(problem) -> tuple[str, ...]:
    """The problem's channels the design can read besides its two (``extra_channels``)."""
    acc, _, disp = problem.lpv_inputs("lpv_h2", displacement=True)
    return _readable_besides(problem, acc, disp)


def _readable_besides(problem, acc: str, disp: str) -> tuple[str, ...]:
    return tuple(c.name for c in problem.sensors.layout.channels if c.quantity in EXTRA_QUANTITIES
                 and c.name not in (acc, disp))


def measured_channels(problem, settings: LPVH2Settings) -> tuple[str, ...]:
    """The names of the channels in ``y``: the top level's acceleration, the damper's
    displacement, then ``settings.extra_channels`` (checked: displacement or acceleration
    channels of the problem, each once, not one of the first two)."""
    acc, _, disp = problem.lpv_inputs("lpv_h2", displacement=True)
    allowed = _readable_besides(problem, acc, disp)
    seen = set()
    for i, name in enumerate(settings.extra_channels):
        if name not in allowed:
            raise StudioInputError(f"[design.lpv_h2] extra_channels[{i}] is {name!r}, not one of the problem's other "
                                   f"displacement or acceleration channels ({', '.join(allowed) or 'none'})")
        if name in seen:
            raise StudioInputError(f"[design.lpv_h2] extra_channels names {name!r} twice")
        seen.add(name)
    return (acc, disp, *settings.extra_channels)


def _measured(problem, settings: LPVH2Settings) -> list:
    """The problem's channel objects of :func:`measured_channels`, in ``y``'s order."""
    by_name = {c.name: c for c in problem.sensors.layout.channels}
    return [by_name[name] for name in measured_channels(problem, settings)]


def channel_quantities(problem, settings: LPVH2Settings) -> list[str]:
    """The quantity of each channel in ``y`` (``"acceleration"``, ``"displacement"``, ...)."""
    return [c.quantity for c in _measured(problem, settings)]


def extra_channel_rows(problem, settings: LPVH2Settings, structure) -> list[tuple[np.ndarray, float]]:
    """Per extra channel its row on ``[q, q']`` and its direct gain from the damper force
    ((m/s^2)/N for an acceleration at the damper's level, else 0)."""
    A0, BF, _ = structure.state_space()
    n = structure.n_dof
    rows = []
    for c in _measured(problem, settings)[2:]:
        if c.quantity == "displacement":
            rows.append((np.eye(2 * n)[c.index], 0.0))
        elif c.quantity == "acceleration":
            rows.append((A0[n + c.index].copy(), float(BF[n + c.index, 0])))
        else:
            rows.append((np.concatenate([structure.damper_selector[c.index], np.zeros(n)]), 0.0))
    return rows


def sensor_cutoffs(problem, settings: LPVH2Settings) -> list[float]:
    """The low-pass cut-offs (Hz, 0: none) of the channels the design reads, in ``y``'s order."""
    return [float(problem.sensors.cutoff(c)) for c in _measured(problem, settings)]


def with_sensor_filters(plant: ForcePlant, problem, settings: LPVH2Settings,
                        force_gain: np.ndarray | None = None) -> ForcePlant:
    """The plant seen through the channels' second-order Butterworth low-pass filters (the
    analogue filters whose bilinear transforms the sensors apply, cut-offs pre-warped). Each
    channel's noise enters the filter, as the sensor's does, and once more white on the filtered
    output (without it the filter states are known exactly and the filter LMI is singular).
    ``force_gain``: each raw channel's direct gain from the damper force, which then drives its
    filter (the filtered channel has none)."""
    fs = float(problem.sensors.sample_rate_hz)
    blocks = []
    for j, cut in enumerate(sensor_cutoffs(problem, settings)):
        if cut <= 0:
            continue
        w = 2.0 * fs * np.tan(np.pi * cut / fs)
        blocks.append((j, w))
    if not blocks:
        return plant
    n0, nf = plant.n, 2 * len(blocks)
    n = n0 + nf
    C2 = np.zeros((plant.C2.shape[0], n))
    C2[:, :n0] = plant.C2
    As = []
    for A0 in plant.A:
        A = np.zeros((n, n))
        A[:n0, :n0] = A0
        for k, (j, w) in enumerate(blocks):
            i = n0 + 2 * k
            A[i, i + 1] = 1.0
            A[i + 1, i] = -w * w
            A[i + 1, i + 1] = -np.sqrt(2.0) * w
            A[i + 1, :n0] += w * w * plant.C2[j]
        As.append(A)
    # the raw noise of each filtered channel: a noise input of its own (the same input on the
    # output as well would make the filter's input known exactly from the difference)
    nw0 = plant.B1.shape[1]
    B1 = np.zeros((n, nw0 + len(blocks)))
    B1[:n0, :nw0] = plant.B1
    for k, (j, w) in enumerate(blocks):
        B1[n0 + 2 * k + 1, nw0 + k] = w * w * np.linalg.norm(plant.D21[j])
    D21 = np.hstack([plant.D21, np.zeros((plant.D21.shape[0], len(blocks)))])
    for k, (j, _) in enumerate(blocks):
        C2[j, :] = 0.0
        C2[j, n0 + 2 * k] = 1.0
    pad = lambda M: np.vstack([M, np.zeros((nf, M.shape[1]))])  # noqa: E731
    names = plant.state_names + tuple(f"sensor_filter_{j}_{i}" for j, _ in blocks for i in range(2))
    B2 = pad(plant.B2)
    if force_gain is not None:
        for k, (j, w) in enumerate(blocks):
            B2[n0 + 2 * k + 1, 0] = w * w * force_gain[j]
    return ForcePlant(plant.theta, tuple(As), B1, B2,
                      np.hstack([plant.C1, np.zeros((plant.C1.shape[0], nf))]), plant.D12, C2, D21, names)


@dataclass
class H2Verification:
    """The a posteriori checks of an :class:`LPVH2Design` (``verified``: all of them pass)."""

    verified: bool
    bound: float                      # sqrt(trace Z), the certified H2-type bound
    output_bounds: list[float]        # sqrt(Z_ii): energy-to-peak bound of each output
    worst_decrease: float             # largest normalised eigenvalue of the Lyapunov inequality
    worst_output: float               # smallest normalised eigenvalue of the output inequality
    frozen_h2_norms: list[float]      # python-control's H2 norm of each frozen loop
    sampled_spectral_radius: float    # largest over the points, the sampled loop
    controller_max_pole_rad_s: float  # of a sampled design, its discrete poles' |ln z| / dt
    pole_limit_rad_s: float | None    # None for a sampled design: no continuous design is approximated
    points: int
    messages: list[str] = field(default_factory=list)

    @property
    def meets_pole_limit(self) -> bool:
        return self.pole_limit_rad_s is None or self.controller_max_pole_rad_s <= self.pole_limit_rad_s

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "H2Verification":
        return cls(**d)


@dataclass
class LPVH2Design:
    """An observer-based LPV H2 controller (physical units) and its certificate.

    ``K[j]`` (N per state unit) and ``L[j]`` are the state-feedback and filter gains at vertex
    ``j`` of ``plant.theta``; between the vertices they are affine in ``theta``. The controller
    is ``xh' = AK xh + BK y + B2 (f_applied - f)``, ``f = CK xh`` with
    ``AK = A + B2 K - L C2``, ``BK = L``, ``CK = K`` (:meth:`controller_matrices`)."""

    settings: LPVH2Settings
    plant: ForcePlant
    K: tuple[np.ndarray, np.ndarray]
    L: tuple[np.ndarray, np.ndarray]
    damper_model: str
    damper_params: dict
    dt: float
    Q: np.ndarray                     # the analysis Lyapunov matrix (closed loop, scaled)
    Z: np.ndarray
    analysis_transform: np.ndarray    # T, x = T xs: the coordinates of the analysis (Q, Z)
    verification: H2Verification | None = None
    solve_seconds: float = 0.0
    metadata: dict = field(default_factory=dict)

    name = "lpv_h2"

    @property
    def n_states(self) -> int:
        return self.plant.n

    @property
    def verified(self) -> bool:
        return bool(self.verification is not None and self.verification.verified)

    @property
    def sampled(self) -> bool:
        """A sampled-data design (``K``, ``L`` discrete); else continuous, run by Tustin."""
        return self.settings.discretisation == "sampled"

    @property
    def bound(self) -> float:
        return float(np.sqrt(max(np.trace(self.Z), 0.0)))

    def t_of_theta(self, theta: float) -> float:
        lo, hi = self.plant.theta
        return float(np.clip((theta - lo) / (hi - lo), 0.0, 1.0)) if self.plant.scheduled else 0.0

    def gains_at(self, t: float):
        K = (1.0 - t) * self.K[0] + t * self.K[1]
        L = (1.0 - t) * self.L[0] + t * self.L[1]
        return K, L

    def controller_matrices(self, t: float = 0.0):
        """``(AK, BK, CK, B2)`` at the fraction ``t`` between the vertices (continuous time;
        ``y = [a2 (m/s^2), x_b (m)]`` to the force ``f`` (N)); not of a sampled design."""
        if self.sampled:
            raise ValueError("a sampled-data LPV H2 design has no continuous controller")
        K, L = self.gains_at(t)
        p = self.plant
        return p.A_at(t) + p.B2 @ K - L @ p.C2, L, K, p.B2

    def discrete_controller(self, t: float = 0.0, force_error: bool = False):
        """``(Ad, Bd, Cd, Dd, Ed)`` of the step at ``dt``: ``f = Cd xh + Dd y``,
        ``xh+ = Ad xh + Bd y + Ed (f_applied - f)``. A continuous design's bilinear transform; a
        sampled design's current-estimator observer: with the prediction ``xh``, the estimate
        ``xe = xh + L (y - C2 xh)``, ``f = K xe`` and ``xh+ = Phi xe + Gamma f_applied``
        (``Phi``, ``Gamma`` the zero-order-hold model). ``force_error``: ``Cd``, ``Dd`` get a
        second row, the observer's estimate of the force error ``dF`` (N)."""
        p = self.plant
        rows = 2 if force_error else 1
        if not self.sampled:
            AK, BK, CK, B2 = self.controller_matrices(t)
            C = np.vstack([CK, self.force_error_row()]) if force_error else CK
            Ad, Bx, Cd, Dx = tustin(AK, np.hstack([BK, B2]), C, np.zeros((rows, BK.shape[1] + 1)), self.dt)
            return Ad, Bx[:, :-1], Cd, Dx[:, :-1], Bx[:, -1:]
        K, L = self.gains_at(t)
        Phi, Gam = zoh(p.A_at(t), p.B2, self.dt)
        innovation = np.eye(p.n) - L @ p.C2
        R = np.vstack([K, self.force_error_row()]) if force_error else K
        Cd, Dd = R @ innovation, R @ L
        return Phi @ innovation + Gam @ Cd[:1], Phi @ L + Gam @ Dd[:1], Cd, Dd, Gam

    def force_error_row(self) -> np.ndarray:
        """``(1, n)``: the design state's force error ``dF`` (N)."""
        e = np.zeros((1, self.plant.n))
        e[0, self.plant.state_names.index("force_error")] = 1.0
        return e

    def sampled_closed_loop(self, t: float = 0.0):
        """``(A, B, C, D)`` of the unsaturated sampled loop ``w_k -> z_k`` at ``t``: the
        zero-order-hold plant, the step (:meth:`discrete_controller`) and the sampled noises of
        the design model (the process noise's exact covariance over a sample, the channels' white
        noise of covariance ``D21 D21' / dt``), each a unit-covariance input; ``z_k`` the
        performance outputs at the samples; state ``[x_k, xh_k]``."""
        p = self.plant
        A = p.A_at(t)
        Phi, Gam = zoh(A, p.B2, self.dt)
        Ad, Bd, Cd, Dd, _ = self.discrete_controller(t)
        G = _sqrt_transform(van_loan_noise(A, p.B1 @ p.B1.T, self.dt))
        Hv = p.D21 / np.sqrt(self.dt)
        n = p.n
        Acl = np.block([[Phi + Gam @ Dd @ p.C2, Gam @ Cd], [Bd @ p.C2, Ad]])
        Bcl = np.block([[G, Gam @ Dd @ Hv], [np.zeros((n, n)), Bd @ Hv]])
        Ccl = np.hstack([p.C1 + p.D12 @ Dd @ p.C2, p.D12 @ Cd])
        Dcl = np.hstack([np.zeros((p.C1.shape[0], n)), p.D12 @ Dd @ Hv])
        return Acl, Bcl, Ccl, Dcl

    def closed_loop(self, t: float):
        """``(A, B, C)`` of the unsaturated closed loop ``w -> z`` at ``t`` (state ``[x, xh]``)."""
        p = self.plant
        K, L = self.gains_at(t)
        A = p.A_at(t)
        Acl = np.block([[A, p.B2 @ K], [L @ p.C2, A + p.B2 @ K - L @ p.C2]])
        Bcl = np.vstack([p.B1, L @ p.D21])
        Ccl = np.hstack([p.C1, p.D12 @ K])
        return Acl, Bcl, Ccl

    def verify(self) -> H2Verification:
        self.verification = verify_h2(self)
        return self.verification

    def require_verified(self) -> None:
        if not self.verified:
            why = "; ".join(self.verification.messages) if self.verification else "not verified"
            raise StudioInputError(f"the LPV H2 design is not verified ({why}): refusing to use it")

    def summary(self) -> dict:
        v = self.verification
        return {"name": self.name, "passive": self.settings.passive, "theta_n_s_m": list(self.plant.theta),
                "bound": self.bound, "output_bounds": v.output_bounds if v else None,
                "discretisation": self.settings.discretisation,
                "verified": self.verified, "controller_states": self.n_states,
                "controller_max_pole_rad_s": v.controller_max_pole_rad_s if v else None,
                "solve_seconds": self.solve_seconds}

    def save(self, path) -> None:
        """Write the design as JSON (a verified design only: nothing unverified is exported)."""
        self.require_verified()
        p = self.plant
        data = {"format": FORMAT, "version": VERSION, "settings": asdict(self.settings),
                "plant": {"theta": list(p.theta), "A": [a.tolist() for a in p.A],
                          **{k: getattr(p, k).tolist() for k in ("B1", "B2", "C1", "D12", "C2", "D21")},
                          "state_names": list(p.state_names)},
                "K": [k.tolist() for k in self.K], "L": [x.tolist() for x in self.L],
                "damper_model": self.damper_model, "damper_params": self.damper_params, "dt": self.dt,
                "Q": self.Q.tolist(), "Z": self.Z.tolist(), "analysis_transform": self.analysis_transform.tolist(),
                "verification": self.verification.to_dict(), "solve_seconds": self.solve_seconds,
                "metadata": self.metadata}
        Path(path).write_text(json.dumps(data))

    @classmethod
    def load(cls, path) -> "LPVH2Design":
        path = Path(path)
        try:
            data = json.loads(path.read_text())
        except FileNotFoundError:
            raise StudioInputError(f"{path}: no such LPV H2 design file") from None
        except (OSError, ValueError) as exc:
            raise StudioInputError(f"{path}: not a readable JSON design file ({exc})") from None
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise StudioInputError(f"{path}: not an LPV H2 design file (format {data.get('format')!r} "
                                   f"if a dict; expected {FORMAT!r})" if isinstance(data, dict) else
                                   f"{path}: not an LPV H2 design file")
        try:
            pl = data["plant"]
            plant = ForcePlant(tuple(float(x) for x in pl["theta"]), tuple(np.asarray(a, float) for a in pl["A"]),
                               *(np.asarray(pl[k], float) for k in ("B1", "B2", "C1", "D12", "C2", "D21")),
                               tuple(pl["state_names"]))
            design = cls(LPVH2Settings(**data["settings"]).validate(f"{path} settings"), plant,
                         tuple(np.asarray(k, float) for k in data["K"]), tuple(np.asarray(x, float) for x in data["L"]),
                         str(data["damper_model"]), dict(data["damper_params"]), float(data["dt"]),
                         np.asarray(data["Q"], float), np.asarray(data["Z"], float),
                         np.asarray(data["analysis_transform"], float), H2Verification.from_dict(data["verification"]),
                         float(data.get("solve_seconds", 0.0)), dict(data.get("metadata", {})))
        except (KeyError, TypeError, ValueError) as exc:
            raise StudioInputError(f"{path}: malformed LPV H2 design file ({type(exc).__name__}: {exc})") from None
        return design


def design_lpv_h2(problem=None, settings: LPVH2Settings | None = None, *, verify: bool = True,
                  **overrides) -> LPVH2Design:
    """Design the observer-based LPV H2 controller of ``problem`` (default: the paper's testbed).

    Parameters
    ----------
    problem : :class:`studio.problem.Problem`, one Bingham-type damper
    settings : :class:`studio.settings.LPVH2Settings`; default the problem's ``[design.lpv_h2]``
    verify : run the a posteriori checks (:func:`verify_h2`)
    **overrides : settings fields to replace, e.g. ``drift_weight=30.0``

    Returns
    -------
    LPVH2Design

    Raises
    ------
    StudioInputError : bad settings or a problem the design does not cover
    SolverError : an infeasible or failed LMI solve

    Examples
    --------
    >>> import studio
    >>> d = studio.design_lpv_h2(studio.default_problem())      # doctest: +SKIP
    >>> d.verified, round(d.bound, 3)                           # doctest: +SKIP
    """
    from studio import __version__
    from studio.problem import default_problem

    t0 = time.perf_counter()
    problem = problem if problem is not None else default_problem()
    settings = settings if settings is not None else problem.design.lpv_h2
    settings = (settings.replace(**overrides) if overrides else settings).validate()
    plant = force_plant(problem, settings)
    d = problem.single_damper("the LPV H2 design")
    f_scale = _force_scale(problem)
    dt = float(problem.sensors.dt)
    K, L = _synthesise_sampled(plant, f_scale, dt) if settings.discretisation == "sampled" else \
        _synthesise(plant, f_scale)
    if not settings.disturbance_feedback:
        K = tuple(_without_disturbance_states(k, plant) for k in K)
    design = LPVH2Design(settings, plant, K, L, d.model, dict(d.params), dt,
                         np.zeros((0, 0)), np.zeros((0, 0)), np.zeros(0))
    design.Q, design.Z, design.analysis_transform = _analysis(design)
    design.solve_seconds = time.perf_counter() - t0
    design.metadata = {"studio_version": __version__}
    if verify:
        design.verify()
    return design


#: the design model's disturbance states: the ground filter and the force error
DISTURBANCE_STATES = ("ground_filter_0", "ground_filter_1", "force_error")


def _without_disturbance_states(K: np.ndarray, plant: ForcePlant) -> np.ndarray:
    """``K`` with its entries on the disturbance states zeroed: feedback of the structure's
    estimated state only (the disturbance states still shape the observer)."""
    K = K.copy()
    for i, name in enumerate(plant.state_names):
        if name in DISTURBANCE_STATES:
            K[:, i] = 0.0
    return K


def _force_scale(problem) -> float:
    from studio.models.dampers import force_capacity, make_damper

    d = problem.dampers[0]
    return force_capacity(make_damper(d.model, d.params), d.v_max, d.stroke_m)


def _solve(problem, what: str) -> None:
    """Solve with Clarabel; an "inaccurate" answer is kept (the certificate is checked a
    posteriori, :func:`verify_h2`), a failure raises."""
    import warnings

    import cvxpy as cp

    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Solution may be inaccurate")
            problem.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as exc:
        raise SolverError(f"LPV H2 synthesis ({what}): the solver failed ({exc})") from None
    if problem.status not in ("optimal", "optimal_inaccurate"):
        raise SolverError(f"LPV H2 synthesis ({what}): solver status '{problem.status}'")


def _sym(M):
    return (M + M.T) / 2


def _synthesise(plant: ForcePlant, f_scale: float, lti_by_riccati: bool = True):
    """The vertex gains ``K_j``, ``L_j`` (physical units) of the two LMI problems, the force in
    units of ``f_scale`` and each measured channel in units of its noise. Each problem is solved
    in the coordinates where the LTI optimum between the vertices (the LQR's closed-loop Gramian,
    the Kalman filter's error covariance) is ``I``: in the physical ones these matrices have
    condition numbers up to 1e16 and the solver breaks down."""
    import cvxpy as cp

    sy = np.linalg.norm(plant.D21, axis=1)
    B1, B2 = plant.B1, plant.B2 * f_scale
    C1, C2 = plant.C1, plant.C2 / sy[:, None]
    D12, D21 = plant.D12 * f_scale, plant.D21 / sy[:, None]
    ns, nw, nz, ny = plant.n, B1.shape[1], C1.shape[0], C2.shape[0]
    A_mid = plant.A_at(0.5)
    m = LMI_MARGIN
    R, S = D12.T @ D12, C1.T @ D12
    P_lqr = _riccati(A_mid, B2, C1.T @ C1, R, S, "the LQR of the design model")
    K0 = -np.linalg.solve(R, B2.T @ P_lqr + S.T)
    V, Sw = D21 @ D21.T, B1 @ D21.T
    P_kf = _riccati(A_mid.T, C2.T, B1 @ B1.T, V, Sw, "the Kalman filter of the design model")
    if lti_by_riccati and not plant.scheduled:
        L0 = (P_kf @ C2.T + Sw) @ np.linalg.inv(V)
        return (f_scale * K0,) * 2, (L0 / sy[None, :],) * 2

    # state feedback: Q = P^-1, W_j = K_j Q; trace(Z) bounds the H2 cost of full information
    T = _sqrt_transform(scipy.linalg.solve_continuous_lyapunov(A_mid + B2 @ K0, -B1 @ B1.T))
    As = [np.linalg.solve(T, a @ T) for a in plant.A]
    B1s, B2s, C1s = np.linalg.solve(T, B1), np.linalg.solve(T, B2), C1 @ T
    Q = cp.Variable((ns, ns), symmetric=True)
    Z = cp.Variable((nz, nz), symmetric=True)
    W = [cp.Variable((1, ns)) for _ in As]
    cons = []
    for A, Wj in zip(As, W):
        cons.append(_sym(A @ Q + Q @ A.T + B2s @ Wj + (B2s @ Wj).T + B1s @ B1s.T) << -m * np.eye(ns))
        Rj = C1s @ Q + D12 @ Wj
        cons.append(_sym(cp.bmat([[Z, Rj], [Rj.T, Q]])) >> m * np.eye(nz + ns))
    prob = cp.Problem(cp.Minimize(cp.trace(Z)), cons)
    _solve(prob, "state feedback")
    Ks = [np.linalg.solve(Q.value.T, Wj.value.T).T @ np.linalg.inv(T) for Wj in W]

    # filter: P, Y_j = P L_j; the estimate of K x (both vertices) and, lightly, of z
    Tf = _sqrt_transform(P_kf)
    As = [np.linalg.solve(Tf, a @ Tf) for a in plant.A]
    B1s, C1s, C2s = np.linalg.solve(Tf, B1), C1 @ Tf, C2 @ Tf
    Ce = np.vstack([D12 @ K @ Tf for K in Ks] + [FILTER_OUTPUT_WEIGHT * C1s])
    ne = Ce.shape[0]
    P = cp.Variable((ns, ns), symmetric=True)
    Zf = cp.Variable((ne, ne), symmetric=True)
    Y = [cp.Variable((ns, ny)) for _ in As]
    cons = []
    for A, Yj in zip(As, Y):
        m11 = P @ A + A.T @ P - Yj @ C2s - (Yj @ C2s).T
        m12 = P @ B1s - Yj @ D21
        cons.append(_sym(cp.bmat([[m11, m12], [m12.T, -np.eye(nw)]])) << -m * np.eye(ns + nw))
        cons.append(_sym(cp.bmat([[P, Ce.T], [Ce, Zf]])) >> m * np.eye(ns + ne))
    prob = cp.Problem(cp.Minimize(cp.trace(Zf)), cons)
    _solve(prob, "filter")
    Ls = [Tf @ np.linalg.solve(P.value, Yj.value) for Yj in Y]
    # back to physical units: the force in N, the channels in their own units
    return tuple(f_scale * K for K in Ks), tuple(Lj / sy[None, :] for Lj in Ls)


def _synthesise_sampled(plant: ForcePlant, f_scale: float, dt: float):
    """The sampled-data LQG gains of the LTI design model (passive force inverted) at the period
    ``dt``: ``K`` of the LQR of the zero-order-hold model with the continuous cost integrated
    over each sample (Van Loan), and ``L``, the current-estimator Kalman gain with the process
    noise's exact covariance over a sample and the channels' white noise sampled (covariance
    ``D21 D21' / dt``); the force in units of ``f_scale``, each channel in units of its noise,
    as :func:`_synthesise`. The process and channel noises are independent (``B1 D21' = 0``)."""
    sy = np.linalg.norm(plant.D21, axis=1)
    A, B1 = plant.A[0], plant.B1
    B2, C2, D21 = plant.B2 * f_scale, plant.C2 / sy[:, None], plant.D21 / sy[:, None]
    C1, D12 = plant.C1, plant.D12 * f_scale
    Qd, Nd, Rd, Phi, Gam = sampled_cost(A, B2, C1.T @ C1, C1.T @ D12, D12.T @ D12, dt)
    P = _riccati(Phi, Gam, Qd, Rd, Nd, "the sampled-data LQR of the design model", discrete=True)
    K = -np.linalg.solve(Rd + Gam.T @ P @ Gam, Gam.T @ P @ Phi + Nd.T)
    V = D21 @ D21.T / dt
    Pk = _riccati(Phi.T, C2.T, van_loan_noise(A, B1 @ B1.T, dt), V, None, "the sampled Kalman filter of the design model",
                  discrete=True)
    L = np.linalg.solve((C2 @ Pk @ C2.T + V).T, (Pk @ C2.T).T).T
    return (f_scale * K,) * 2, (L / sy[None, :],) * 2


def _riccati(A, B, Q, R, S, what: str, discrete: bool = False) -> np.ndarray:
    """The stabilising solution of the continuous (or discrete) algebraic Riccati equation."""
    solve = scipy.linalg.solve_discrete_are if discrete else scipy.linalg.solve_continuous_are
    try:
        X = solve(A, B, Q, R, s=S)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise SolverError(f"LPV H2 synthesis: {what} has no stabilising Riccati solution ({exc})") from None
    return _sym(X)


def _sqrt_transform(W: np.ndarray) -> np.ndarray:
    """``T = V diag(sqrt(w))`` from ``W = V diag(w) V'`` (tiny eigenvalues raised to 1e-14 of
    the largest): coordinates ``x = T xs`` in which ``W`` is ``I``."""
    w, V = np.linalg.eigh(_sym(W))
    w = np.clip(w, w.max() * 1e-14, None)
    return V @ np.diag(np.sqrt(w))


def _analysis(design: LPVH2Design):
    """The certificate: ``min trace Z`` over ``Q > 0`` with ``A_j Q + Q A_j' + B B' < 0`` and
    ``[Z, C Q; Q C', Q] > 0`` at both vertices, for the closed loop in the coordinates where the
    controllability Gramian of the loop between the vertices is ``I`` (the Gramians of these
    loops have condition numbers near 1e8; in those coordinates the LMIs are well scaled)."""
    import cvxpy as cp

    if design.sampled:
        A, B, C, D = design.sampled_closed_loop()
        T = _gramian_transform_discrete(A, B)
        return (*_lti_certificate_discrete(*_transformed(T, A, B, C), D), T)
    T = _gramian_transform(*design.closed_loop(0.5))
    if not design.plant.scheduled:
        return (*_lti_certificate(*_transformed(T, *design.closed_loop(0.0))), T)
    loops = [design.closed_loop(t) for t in (0.0, 1.0)]
    scaled = [_transformed(T, *loop) for loop in loops]
    n, nz = scaled[0][0].shape[0], scaled[0][2].shape[0]
    m = LMI_MARGIN
    Q = cp.Variable((n, n), symmetric=True)
    Z = cp.Variable((nz, nz), symmetric=True)
    cons = []
    for A, B, C in scaled:
        cons.append(_sym(A @ Q + Q @ A.T + B @ B.T) << -m * np.eye(n))
        R = C @ Q
        cons.append(_sym(cp.bmat([[Z, R], [R.T, Q]])) >> m * np.eye(nz + n))
    prob = cp.Problem(cp.Minimize(cp.trace(Z)), cons)
    _solve(prob, "closed-loop analysis")
    # the minimum sits on the boundary of the set; the certificate is taken a little inside it:
    # the largest decrease margin with trace Z at most (1 + ANALYSIS_BACKOFF) times the minimum
    best = float(np.trace(Z.value))
    level = 10.0 * float(np.linalg.eigvalsh(Q.value).max())
    s = cp.Variable()
    cons = [cp.trace(Z) <= (1.0 + ANALYSIS_BACKOFF) * best, Q << level * np.eye(n)]
    for A, B, C in scaled:
        cons.append(_sym(A @ Q + Q @ A.T + B @ B.T) << -s * np.eye(n))
        R = C @ Q
        cons.append(_sym(cp.bmat([[Z, R], [R.T, Q]])) >> s * np.eye(nz + n))
    prob = cp.Problem(cp.Maximize(s), cons)
    _solve(prob, "closed-loop analysis, margin")
    return np.asarray(Q.value), np.asarray(Z.value), T


def _lti_certificate(A, B, C):
    """``(Q, Z)`` of one LTI loop: ``Q = W + delta X`` with ``W`` its controllability Gramian
    (``A W + W A' = -B B'``) and ``A X + X A' = -I``, so that ``A Q + Q A' + B B' = -delta I``
    decreases strictly; ``Z = C Q C'`` plus a hair; ``delta`` keeps ``trace Z`` within
    ``1 + ANALYSIS_BACKOFF`` of the squared H2 norm ``trace C W C'``."""
    n = A.shape[0]
    W = _sym(scipy.linalg.solve_continuous_lyapunov(A, -B @ B.T))
    X = _sym(scipy.linalg.solve_continuous_lyapunov(A, -np.eye(n)))
    h2 = float(np.trace(C @ W @ C.T))
    delta = 0.5 * ANALYSIS_BACKOFF * h2 / max(float(np.trace(C @ X @ C.T)), 1e-300)
    Q = W + delta * X
    Z = _sym(C @ Q @ C.T) + 0.25 * ANALYSIS_BACKOFF * h2 / C.shape[0] * np.eye(C.shape[0])
    return Q, Z


def _lti_certificate_discrete(A, B, C, D):
    """``(Q, Z)`` of one discrete loop, as :func:`_lti_certificate`: ``Q = W + delta X`` with
    ``A W A' - W = -B B'`` and ``A X A' - X = -I``, so that ``A Q A' - Q + B B' = -delta I``;
    ``Z = C Q C' + D D'`` plus a hair; ``trace Z`` within ``1 + ANALYSIS_BACKOFF`` of the squared
    H2 norm ``trace (C W C' + D D')``."""
    n = A.shape[0]
    W = _sym(scipy.linalg.solve_discrete_lyapunov(A, B @ B.T))
    X = _sym(scipy.linalg.solve_discrete_lyapunov(A, np.eye(n)))
    h2 = float(np.trace(C @ W @ C.T + D @ D.T))
    delta = 0.5 * ANALYSIS_BACKOFF * h2 / max(float(np.trace(C @ X @ C.T)), 1e-300)
    Q = W + delta * X
    Z = _sym(C @ Q @ C.T + D @ D.T) + 0.25 * ANALYSIS_BACKOFF * h2 / C.shape[0] * np.eye(C.shape[0])
    return Q, Z


def _gramian_transform_discrete(A, B) -> np.ndarray:
    if np.abs(np.linalg.eigvals(A)).max() >= 1.0:
        raise SolverError("LPV H2 synthesis: the designed sampled loop is unstable; the design is not used")
    return _sqrt_transform(scipy.linalg.solve_discrete_lyapunov(A, B @ B.T))


def _gramian_transform(A, B, C) -> np.ndarray:
    """``T`` with ``x = T xs`` and the loop's controllability Gramian ``I`` in ``xs``."""
    if np.linalg.eigvals(A).real.max() >= 0:
        raise SolverError("LPV H2 synthesis: the designed closed loop is unstable (numerically inaccurate "
                          "synthesis); the design is not used")
    return _sqrt_transform(scipy.linalg.solve_continuous_lyapunov(A, -B @ B.T))


def _transformed(T, A, B, C):
    return np.linalg.solve(T, A @ T), np.linalg.solve(T, B), C @ T


def _normalised_decrease(Q: np.ndarray, A: np.ndarray, B: np.ndarray) -> float:
    """Largest eigenvalue of ``Q^-1/2 (A Q + Q A' + B B') Q^-1/2`` over the sum of the norms of
    its two parts (scale-free: a congruence and a positive factor change nothing)."""
    w, V = np.linalg.eigh(Q)
    if w.min() <= 0:
        return float("inf")
    Qh, Qmh = V @ np.diag(np.sqrt(w)) @ V.T, V @ np.diag(1.0 / np.sqrt(w)) @ V.T
    At = Qmh @ A @ Qh
    Bt = Qmh @ B
    M = At + At.T + Bt @ Bt.T
    scale = 2.0 * np.linalg.norm(At, 2) + np.linalg.norm(Bt, 2) ** 2
    return float(np.linalg.eigvalsh(_sym(M)).max() / scale)


def _normalised_decrease_discrete(Q: np.ndarray, A: np.ndarray, B: np.ndarray) -> float:
    """Largest eigenvalue of ``Q^-1/2 (A Q A' - Q + B B') Q^-1/2`` over the sum of the norms of
    its three parts (scale-free, as :func:`_normalised_decrease`)."""
    w, V = np.linalg.eigh(Q)
    if w.min() <= 0:
        return float("inf")
    Qh, Qmh = V @ np.diag(np.sqrt(w)) @ V.T, V @ np.diag(1.0 / np.sqrt(w)) @ V.T
    At, Bt = Qmh @ A @ Qh, Qmh @ B
    M = At @ At.T - np.eye(A.shape[0]) + Bt @ Bt.T
    scale = np.linalg.norm(At, 2) ** 2 + 1.0 + np.linalg.norm(Bt, 2) ** 2
    return float(np.linalg.eigvalsh(_sym(M)).max() / scale)


def _normalised_output(Q: np.ndarray, Z: np.ndarray, C: np.ndarray, D: np.ndarray | None = None) -> float:
    """Smallest eigenvalue of ``S (Z - C Q C' - D D') S`` with ``S = diag(Z)^-1/2`` (scale-free)."""
    d = np.sqrt(np.clip(np.diag(Z), 1e-300, None))
    M = (Z - C @ Q @ C.T - (D @ D.T if D is not None else 0.0)) / np.outer(d, d)
    return float(np.linalg.eigvalsh(_sym(M)).min())


def verify_h2(design: LPVH2Design, points: int = CHECK_POINTS) -> H2Verification:
    """Check the certificate of ``design`` a posteriori at ``points`` values of ``theta`` from
    one vertex to the other (both included): the decrease and output inequalities with the
    analysis ``Q``, ``Z`` in normalised form, the frozen loops' H2 norms (python-control) against
    the bound, the sampled loop's stability (the step's tables, ZOH plant at ``design.dt``) and,
    for a continuous design, the controller's fastest pole against :data:`POLE_LIMIT_FRACTION`
    of Nyquist (its Tustin transform is what runs). A sampled design's certificate is on the
    sampled loop itself (:meth:`LPVH2Design.sampled_closed_loop`), checked the same way."""
    import control

    T = design.analysis_transform
    ts = np.linspace(0.0, 1.0, points) if design.plant.scheduled else np.array([0.0])
    bound = design.bound
    worst_dec, worst_out, norms, radius, fastest = -np.inf, np.inf, [], 0.0, 0.0
    dt = design.dt
    p = design.plant
    for t in ts:
        t = float(t)
        # the sampled loop that runs: ZOH plant, the step's tables; its lower right block is the step's
        A_s, B_s, C_s, D_s = design.sampled_closed_loop(t)
        radius = max(radius, float(np.abs(np.linalg.eigvals(A_s)).max()))
        if design.sampled:
            A, B, C, D = A_s, B_s, C_s, D_s
            As, Bs, Cs = _transformed(T, A, B, C)
            worst_dec = max(worst_dec, _normalised_decrease_discrete(design.Q, As, Bs))
            worst_out = min(worst_out, _normalised_output(design.Q, design.Z, Cs, D))
            stable = np.abs(np.linalg.eigvals(A)).max() < 1.0
            frozen = control.ss(A, B, C, D, dt)
            step = A_s[p.n:, p.n:]
            poles = np.abs(np.log(np.clip(np.abs(np.linalg.eigvals(step)), 1e-12, None))) / dt
        else:
            A, B, C = design.closed_loop(t)
            As, Bs, Cs = _transformed(T, A, B, C)
            worst_dec = max(worst_dec, _normalised_decrease(design.Q, As, Bs))
            worst_out = min(worst_out, _normalised_output(design.Q, design.Z, Cs))
            stable = np.linalg.eigvals(A).real.max() < 0
            frozen = control.ss(A, B, C, np.zeros((C.shape[0], B.shape[1])))
            poles = np.abs(np.linalg.eigvals(design.controller_matrices(t)[0]))
        norms.append(float(control.norm(frozen, p=2)) if stable else float("inf"))
        fastest = max(fastest, float(poles.max()))
    pole_limit = None if design.sampled else POLE_LIMIT_FRACTION * np.pi / dt
    messages: list[str] = []
    if worst_dec >= -CHECK_TOL:
        messages.append(f"the Lyapunov decrease fails between the vertices (normalised eigenvalue {worst_dec:.3g})")
    if worst_out <= CHECK_TOL:
        messages.append(f"the output bound fails between the vertices (normalised eigenvalue {worst_out:.3g})")
    if max(norms) > bound * (1.0 + NORM_TOL):
        messages.append(f"a frozen loop's H2 norm {max(norms):.6g} exceeds the certified bound {bound:.6g}")
    if radius >= 1.0:
        messages.append(f"the sampled loop is unstable (spectral radius {radius:.6g})")
    if pole_limit is not None and fastest > pole_limit:
        messages.append(f"the controller's fastest pole {fastest:.4g} rad/s is above {pole_limit:.4g} rad/s "
                        f"({POLE_LIMIT_FRACTION:g} of Nyquist)")
    return H2Verification(not messages, bound, [float(np.sqrt(max(z, 0.0))) for z in np.diag(design.Z)],
                          float(worst_dec), float(worst_out), norms, radius, fastest,
                          None if pole_limit is None else float(pole_limit), int(ts.size), messages)
