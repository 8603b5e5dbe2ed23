"""Synthetic table motions: a chirp for identification and seeded stochastic earthquakes.

Every generator returns a :class:`GroundMotion` [m/s^2] whose ``source`` lists its parameters;
the same arguments (and seed) give the same record bit for bit.
"""

from __future__ import annotations

import inspect
import math

import numpy as np
import scipy.linalg

from studio.errors import StudioInputError
from studio.excitation.motion import (
    G_ACC,
    GroundMotion,
    _n_samples,
    _nonnegative,
    _positive,
    _scale_to_peak,
)

__all__ = ["chirp", "kanai_tajimi", "suite"]


# --------------------------------------------------------------------------------------------
# chirp
# --------------------------------------------------------------------------------------------
def chirp(
    f0_hz: float = 1.0,
    f1_hz: float = 10.0,
    duration_s: float = 70.0,
    dt: float = 0.002,
    peak_acc_m_s2: float = 2.0,
    seed: int | None = None,
) -> GroundMotion:
    """A linear frequency sweep of the table acceleration with varying amplitude.

    ``acc(t) = w(t) * (0.55 + 0.45 sin(2 pi t / T_mod)) * sin(phi0 + 2 pi (f0 t + (f1 - f0)
    t^2 / (2 T)))`` with ``T`` the duration, ``T_mod = T / 4`` and ``w`` a 0.5 s cosine taper
    at both ends (shorter if the sweep is shorter than 1 s), normalised so max |acc| is the
    requested peak. The instantaneous frequency runs linearly from ``f0`` to ``f1``.

    Parameters
    ----------
    f0_hz, f1_hz : float
        Start and end frequency [Hz], finite, >= 0 and below the Nyquist frequency ``0.5/dt``;
        not both zero. ``f1 < f0`` gives a downward sweep.
    duration_s : float
        Length of the sweep [s], > 0; the grid is ``k * dt`` up to ``duration_s``.
    dt : float
        Sample interval [s], > 0 and <= ``duration_s``.
    peak_acc_m_s2 : float
        Peak |acc| [m/s^2], > 0.
    seed : int or None
        None: the sweep starts with phase 0. An int draws a random start phase ``phi0`` in
        [0, 2 pi) from ``numpy.random.default_rng(seed)``.

    Returns
    -------
    GroundMotion
        Named ``"chirp"``; ``source`` describes the parameters.
    """
    f0 = _nonnegative(f0_hz, "chirp f0 [Hz]")
    f1 = _nonnegative(f1_hz, "chirp f1 [Hz]")
    big_t = _positive(duration_s, "chirp duration [s]")
    step = _positive(dt, "chirp dt [s]")
    peak = _positive(peak_acc_m_s2, "chirp peak acceleration [m/s^2]")
    if step > big_t:
        raise StudioInputError(f"chirp dt = {step} s is longer than the duration {big_t} s")
    nyquist = 0.5 / step
    if max(f0, f1) >= nyquist:
        raise StudioInputError(
            f"chirp frequencies up to {max(f0, f1)} Hz need dt < {0.5 / max(f0, f1):g} s "
            f"(Nyquist {nyquist:g} Hz at dt = {step} s)"
        )
    if f0 == 0.0 and f1 == 0.0:
        raise StudioInputError("chirp needs f0 or f1 > 0 Hz")
    phi0 = 0.0
    if seed is not None:
        try:
            phi0 = float(np.random.default_rng(seed).uniform(0.0, 2.0 * np.pi))
        except (TypeError, ValueError) as exc:
            raise StudioInputError(f"chirp seed {seed!r} is not usable: {exc}") from None

    n = _n_samples(big_t, step)
    t = np.arange(n) * step
    t_end = t[-1]
    sweep_t = t_end if t_end > 0 else big_t
    phase = phi0 + 2.0 * np.pi * (f0 * t + (f1 - f0) * t**2 / (2.0 * sweep_t))
    taper_s = min(0.5, 0.5 * t_end)
    window = np.ones(n)
    if taper_s > 0:
        rise = t < taper_s
        window[rise] = 0.5 * (1.0 - np.cos(np.pi * t[rise] / taper_s))
        fall = t > t_end - taper_s
        window[fall] = 0.5 * (1.0 - np.cos(np.pi * (t_end - t[fall]) / taper_s))
    t_mod = sweep_t / 4.0
    amplitude = 0.55 + 0.45 * np.sin(2.0 * np.pi * t / t_mod)
    raw = window * amplitude * np.sin(phase)
    if not np.any(raw):
        raise StudioInputError("chirp is identically zero for these parameters")
    acc = _scale_to_peak(raw, peak)
    src = (
        f"linear chirp {f0:g}->{f1:g} Hz over {t_end:g} s, dt {step:g} s, peak {peak:g} m/s^2, "
        f"0.5 s cosine tapers, amplitude 0.55+0.45 sin(2 pi t/{t_mod:g} s), start phase "
        f"{phi0:.6g} rad"
    )
    return GroundMotion("chirp", step, acc, src)


# --------------------------------------------------------------------------------------------
# stochastic records
# --------------------------------------------------------------------------------------------
def _clough_penzien_ss(omega_g, zeta_g, omega_f, zeta_f):
    """State space (A, B, C) of the Kanai-Tajimi filter followed by the Clough-Penzien filter.

    States ``[x, x', p, p']``: ``x'' + 2 zg wg x' + wg^2 x = w`` (KT, output
    ``u = 2 zg wg x' + wg^2 x``), ``p'' + 2 zf wf p' + wf^2 p = u`` (CP, output ``a = p''``).
    Transfer function ``(2 zg wg s + wg^2) s^2 / ((s^2 + 2 zg wg s + wg^2)(s^2 + 2 zf wf s +
    wf^2))``: strictly proper, so the output is a function of the state alone.
    """
    wg2, cg = omega_g**2, 2.0 * zeta_g * omega_g
    wf2, cf = omega_f**2, 2.0 * zeta_f * omega_f
    a = np.array(
        [
            [0.0, 1.0, 0.0, 0.0],
            [-wg2, -cg, 0.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
            [wg2, cg, -wf2, -cf],
        ]
    )
    b = np.array([0.0, 1.0, 0.0, 0.0])
    c = np.array([wg2, cg, -wf2, -cf])
    return a, b, c


def _envelope(t: np.ndarray, t1: float, t2: float, c: float) -> np.ndarray:
    """Piecewise envelope: (t/t1)^2 up to t1, 1 up to t2, exp(-c (t - t2)) after."""
    e = np.ones_like(t)
    if t1 > 0:
        rise = t < t1
        e[rise] = (t[rise] / t1) ** 2
    fall = t > t2
    e[fall] = np.exp(-c * (t[fall] - t2))
    return e


def _seed_label(seed) -> str:
    if isinstance(seed, np.random.SeedSequence):
        return f"SeedSequence(entropy={seed.entropy}, spawn_key={seed.spawn_key})"
    return repr(seed)


def kanai_tajimi(
    duration_s: float = 20.0,
    dt: float = 0.01,
    pga_g: float = 0.3,
    omega_g: float = 15.6,
    zeta_g: float = 0.6,
    omega_f: float = 1.5,
    zeta_f: float = 0.6,
    envelope: tuple[float, float, float] = (2.0, 10.0, 0.25),
    seed: int | np.random.SeedSequence | None = 0,
    name: str | None = None,
) -> GroundMotion:
    """A stochastic ground motion: Clough-Penzien filtered white noise with a time envelope.

    Gaussian white noise drives the Kanai-Tajimi filter (ground frequency ``omega_g``, damping
    ``zeta_g``) followed by the Clough-Penzien high-pass (``omega_f``, ``zeta_f``), which removes
    the unbounded low-frequency displacement of the pure Kanai-Tajimi model. The noise is held
    constant over an internal step ``h = dt / m`` (m >= 4, and h <= 2 pi / (40 max(omega_g,
    omega_f))); the filters are integrated exactly for that held input (matrix exponential),
    lifted to one step per output sample, and started from a draw of their stationary
    distribution, so the record has no start-up transient. The stationary output is multiplied
    by the envelope and scaled so that its peak is exactly ``pga_g``.

    Parameters
    ----------
    duration_s : float
        Duration [s], > 0; samples at ``k * dt`` up to ``duration_s``.
    dt : float
        Output sample interval [s], > 0 and <= ``duration_s``.
    pga_g : float
        Peak |acc| [g], > 0.
    omega_g, zeta_g : float
        Kanai-Tajimi ground frequency [rad/s] and damping ratio [-], > 0.
    omega_f, zeta_f : float
        Clough-Penzien high-pass frequency [rad/s] and damping ratio [-], > 0.
    envelope : tuple of float
        ``(t1, t2, c)``: quadratic rise ``(t/t1)^2`` over ``0 <= t < t1`` [s], 1 until ``t2``
        [s], then ``exp(-c (t - t2))`` with ``c`` [1/s]; ``0 <= t1 <= t2``, ``c >= 0``.
        ``(0, duration, 0)`` gives a stationary record.
    seed : int, numpy.random.SeedSequence or None
        Passed to ``numpy.random.default_rng``: the same seed gives the same record bit for bit.
    name : str, optional
        Record name; default ``"kt-seed<seed>"`` (``"kanai-tajimi"`` for a non-int seed).

    Returns
    -------
    GroundMotion
        Table acceleration [m/s^2]; ``source`` lists the parameters.
    """
    big_t = _positive(duration_s, "kanai_tajimi duration [s]")
    step = _positive(dt, "kanai_tajimi dt [s]")
    if step > big_t:
        raise StudioInputError(f"kanai_tajimi dt = {step} s is longer than the duration {big_t} s")
    target_g = _positive(pga_g, "kanai_tajimi pga [g]")
    wg = _positive(omega_g, "kanai_tajimi omega_g [rad/s]")
    zg = _positive(zeta_g, "kanai_tajimi zeta_g")
    wf = _positive(omega_f, "kanai_tajimi omega_f [rad/s]")
    zf = _positive(zeta_f, "kanai_tajimi zeta_f")
    try:
        t1_raw, t2_raw, c_raw = envelope
    except (TypeError, ValueError):
        raise StudioInputError(
            f"kanai_tajimi envelope must be (t1 [s], t2 [s], c [1/s]), got {envelope!r}"
        ) from None
    t1 = _nonnegative(t1_raw, "kanai_tajimi envelope t1 [s]")
    t2 = _nonnegative(t2_raw, "kanai_tajimi envelope t2 [s]")
    c = _nonnegative(c_raw, "kanai_tajimi envelope c [1/s]")
    if t2 < t1:
        raise StudioInputError(f"kanai_tajimi envelope needs t1 <= t2, got t1={t1}, t2={t2}")
    if name is not None and not isinstance(name, str):
        raise StudioInputError(f"kanai_tajimi name must be a string, got {name!r}")
    try:
        rng = np.random.default_rng(seed)
    except (TypeError, ValueError) as exc:
        raise StudioInputError(f"kanai_tajimi seed {seed!r} is not usable: {exc}") from None

    # exact discretisation for noise held over h, lifted to one step per output sample
    a, b, cvec = _clough_penzien_ss(wg, zg, wf, zf)
    h_max = 2.0 * np.pi / (40.0 * max(wg, wf))
    m = max(4, math.ceil(step / h_max - 1e-9))
    h = step / m
    aug = np.zeros((5, 5))
    aug[:4, :4] = a * h
    aug[:4, 4] = b * h
    e = scipy.linalg.expm(aug)
    ad, bd = e[:4, :4], e[:4, 4]
    lift = np.empty((4, m))  # column j: effect of the noise held in substep j on x at the end
    col = bd.copy()
    for j in range(m - 1, -1, -1):
        lift[:, j] = col
        col = ad @ col
    phi = np.linalg.matrix_power(ad, m)
    noise_scale = 1.0 / math.sqrt(h)  # unit-intensity white noise held over h
    q = (lift @ lift.T) * noise_scale**2
    p_stat = scipy.linalg.solve_discrete_lyapunov(phi, q)
    p_stat = 0.5 * (p_stat + p_stat.T)
    vals, vecs = np.linalg.eigh(p_stat)
    sqrt_p = vecs * np.sqrt(np.clip(vals, 0.0, None))

    n = _n_samples(big_t, step)
    x0 = sqrt_p @ rng.standard_normal(4)
    noise = rng.standard_normal((n - 1, m)) * noise_scale
    drive = noise @ lift.T
    states = np.empty((n, 4))
    states[0] = x0
    x = x0
    for k in range(n - 1):
        x = phi @ x + drive[k]
        states[k + 1] = x
    stationary = states @ cvec

    t = np.arange(n) * step
    raw = stationary * _envelope(t, t1, t2, c)
    if not np.any(raw):  # pragma: no cover - probability zero
        raise StudioInputError("kanai_tajimi produced an all-zero record")
    acc = _scale_to_peak(raw, target_g * G_ACC)
    if name is None:
        name = f"kt-seed{seed}" if isinstance(seed, (int, np.integer)) else "kanai-tajimi"
    src = (
        f"Clough-Penzien filtered white noise: omega_g={wg:g} rad/s, zeta_g={zg:g}, "
        f"omega_f={wf:g} rad/s, zeta_f={zf:g}, envelope t1={t1:g} s, t2={t2:g} s, c={c:g} 1/s, "
        f"pga={target_g:g} g, duration={t[-1]:g} s, dt={step:g} s, seed={_seed_label(seed)}"
    )
    return GroundMotion(name, step, acc, src)


def suite(n: int, seed: int = 0, **kanai_kwargs) -> list[GroundMotion]:
    """A reproducible suite of ``n`` stochastic records.

    Record ``i`` uses the i-th child of ``numpy.random.SeedSequence(seed).spawn(n)``: one
    grandchild draws its parameters, ``omega_g`` uniform in [10, 25] rad/s and ``zeta_g`` uniform
    in [0.4, 0.8], the other seeds its noise. Record ``i`` is therefore the same whatever ``n``
    is (``suite(5)[:3] == suite(3)``).

    Parameters
    ----------
    n : int
        Number of records, >= 1.
    seed : int
        Root seed, >= 0.
    **kanai_kwargs
        Further arguments of :func:`kanai_tajimi` (``duration_s``, ``dt``, ``pga_g``,
        ``omega_f``, ``zeta_f``, ``envelope``). Giving ``omega_g`` or ``zeta_g`` holds that
        parameter fixed instead of varying it. ``seed`` and ``name`` are not allowed.

    Returns
    -------
    list of GroundMotion
        Named ``"kt-000"``, ``"kt-001"``, ...; accelerations in m/s^2.
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise StudioInputError(f"suite size n must be an integer >= 1, got {n!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise StudioInputError(f"suite seed must be an integer >= 0, got {seed!r}")
    for key in ("seed", "name"):
        if key in kanai_kwargs:
            raise StudioInputError(f"suite sets {key!r} per record; do not pass it")
    allowed = set(inspect.signature(kanai_tajimi).parameters) - {"seed", "name"}
    unknown = sorted(set(kanai_kwargs) - allowed)
    if unknown:
        raise StudioInputError(
            f"suite: unknown kanai_tajimi argument(s) {', '.join(unknown)}; "
            f"allowed: {', '.join(sorted(allowed))}"
        )
    records = []
    for i, child in enumerate(np.random.SeedSequence(int(seed)).spawn(int(n))):
        param_ss, noise_ss = child.spawn(2)
        prng = np.random.default_rng(param_ss)
        kw = dict(kanai_kwargs)
        omega_g = float(prng.uniform(10.0, 25.0))
        zeta_g = float(prng.uniform(0.4, 0.8))
        kw.setdefault("omega_g", omega_g)
        kw.setdefault("zeta_g", zeta_g)
        records.append(kanai_tajimi(seed=noise_ss, name=f"kt-{i:03d}", **kw))
    return records
