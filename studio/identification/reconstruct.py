"""The damper force from the base's equation of motion (the damper force is not measured).

Row 0 of ``M q'' + C q' + K q = Gamma F - M Lambda x_g''`` (paper eq. 2), with ``q`` relative
to the table, reads, for a lumped-mass structure whose base row couples only to the first floor,

    Gamma_0 F = M_00 (x_b'' + Lambda_0 x_g'') + M_01 (x_1'' + Lambda_1 x_g'')
                + C_00 x_b' + C_01 x_1' + K_00 x_b + K_01 x_1 .

What the testbed measures decides what is needed:

* the base accelerometer is absolute, ``a_b = x_b'' + x_g''``, so ``M_00 (x_b'' + Lambda_0 x_g'')
  = M_00 a_b`` whenever ``Lambda_0 = 1`` (a rigid table): **the table acceleration is not
  needed** for the paper's testbed (``M`` diagonal, ``Lambda = 1``);
* the lasers give ``x_b`` and ``x_1`` relative to the table; ``x_b'``, ``x_1'`` (and ``x_1''``
  if ``M_01 != 0``) come from differentiating the *filtered* displacements;
* the table acceleration (column ``table_acc_m_s2``, the shaker's commanded or measured
  acceleration) is required only if ``Lambda_0 != 1`` or ``M_01 != 0``;
* a structure whose base row involves the second floor or above cannot be reconstructed from
  these sensors (error).

All channels are low-pass filtered with the same zero-phase Butterworth filter (``filtfilt``,
:data:`FILTER_ORDER`, cut-off ``problem.sensors.lowpass_hz``, 18 Hz in the paper: twice the third
natural frequency). The damper velocity is ``-Gamma_0 x_b'``.

The reconstructed force is a *filtered* force: every Coulomb jump ``2 fc`` at a velocity reversal
is spread over the filter's impulse response (about +-25 ms at 18 Hz). Fitting ``fc sign(xd)``
to it biases ``f_a`` by about 30 % on the paper's experiment. The filter is linear and the voltage
slow, so the filtered Coulomb force is ``fc(v) L[sign(xd)]``: the reconstruction returns the
filtered sign ``L[sign(xd)]`` as ``info["coulomb_regressor"]``, which the fits use in place of
the sign (the viscous part is smooth and passes the filter almost unchanged).
"""

from __future__ import annotations

import numpy as np
from scipy import signal

from studio.errors import StudioInputError
from studio.identification.signals import TABLE_ACC_COLUMN, ForceData, MeasuredSignals
from studio.problem import StructureSpec

#: Order of the Butterworth prototype run forwards and backwards (``sosfiltfilt``); the
#: zero-phase result has twice this order and -6 dB at the cut-off. See
#: ``docs/tutorials/20-identify-damper.md`` for the measured effect of the order.
FILTER_ORDER = 4
#: Samples at each end whose filtered values and derivatives are edge-affected; they get zero
#: weight in the fit (0.1 s at 500 Hz, about two periods of the 18 Hz cut-off).
EDGE_SAMPLES = 50


def zero_phase_lowpass(x: np.ndarray, cutoff_hz: float, fs_hz: float, order: int = FILTER_ORDER) -> np.ndarray:
    """Zero-phase Butterworth low-pass of ``x`` (along the last axis)."""
    if not 0 < cutoff_hz < fs_hz / 2:
        raise StudioInputError(f"low-pass cut-off {cutoff_hz} Hz must be between 0 and the Nyquist "
                               f"frequency {fs_hz / 2:g} Hz of the data")
    sos = signal.butter(order, cutoff_hz, fs=fs_hz, output="sos")
    n = np.shape(x)[-1]
    padlen = min(3 * (2 * sos.shape[0] + 1) * 10, n - 1)
    return signal.sosfiltfilt(sos, x, axis=-1, padlen=padlen)


def base_row(structure: StructureSpec) -> dict:
    """The base's equation-of-motion coefficients, checked against what the sensors measure."""
    M, C, K = structure.mass, structure.damping, structure.stiffness
    gam, lam = np.asarray(structure.damper_location), structure.ground_influence
    if gam.ndim == 2:
        if gam.shape[1] != 1:
            raise StudioInputError(f"force reconstruction handles one damper; the structure has {gam.shape[1]}")
        gam = gam[:, 0]
    n = M.shape[0]
    if gam[0] == 0 or np.any(gam[1:] != 0):
        raise StudioInputError(f"force reconstruction needs the damper on the base only (damper_location "
                               f"= [g, 0, ...]), got {list(gam)}")
    if n < 2:
        raise StudioInputError("force reconstruction needs at least a base and a first floor")
    far = [j for j in range(2, n) if M[0, j] != 0 or C[0, j] != 0 or K[0, j] != 0]
    if far:
        raise StudioInputError(f"the base row of M, C, K couples to floor(s) {far}, which are not measured; "
                               "the force cannot be reconstructed from base and first-floor sensors")
    return {"gamma": float(gam[0]), "m00": float(M[0, 0]), "m01": float(M[0, 1]), "c00": float(C[0, 0]),
            "c01": float(C[0, 1]), "k00": float(K[0, 0]), "k01": float(K[0, 1]),
            "lam0": float(lam[0]), "lam1": float(lam[1])}


def needs_table_acc(structure: StructureSpec) -> bool:
    """Whether the base's equation needs the table acceleration besides the absolute base acceleration."""
    r = base_row(structure)
    return r["m01"] != 0 or r["lam0"] != 1.0


def reconstruct_force(signals: MeasuredSignals, structure: StructureSpec, lowpass_hz: float = 18.0,
                      order: int = FILTER_ORDER, edge_samples: int = EDGE_SAMPLES) -> ForceData:
    """Damper velocity (m/s), voltage (V) and force (N) from the measured signals.

    Parameters
    ----------
    signals : the testbed's channels (uniform grid)
    structure : M (kg), C (N s/m), K (N/m), Gamma, Lambda of the problem
    lowpass_hz : zero-phase low-pass cut-off applied to every channel (Hz)
    order : Butterworth order of each pass
    edge_samples : samples at each end given zero weight (filter and difference edge effects)

    Returns
    -------
    ForceData with the filtered velocity and voltage and the reconstructed force; rows that were
    missing in the file (``signals.valid`` False) and the edges get weight 0.
    """
    row = base_row(structure)
    dt = signals.dt
    fs = 1.0 / dt
    need_ag = row["m01"] != 0 or row["lam0"] != 1.0
    if need_ag and signals.table_acc is None:
        raise StudioInputError(
            f"{signals.source or 'measured signals'}: missing column {TABLE_ACC_COLUMN}: this structure's base "
            f"equation needs the table acceleration (M[0,1] = {row['m01']}, Lambda[0] = {row['lam0']})")
    chans = [signals.base_disp, signals.floor1_disp, signals.base_acc, signals.voltage]
    if need_ag:
        chans.append(signals.table_acc)
    filt = zero_phase_lowpass(np.vstack(chans), lowpass_hz, fs, order)
    xb, x1, ab, volt = filt[:4]
    xb_d = np.gradient(xb, dt)
    x1_d = np.gradient(x1, dt)
    inertia = row["m00"] * ab
    if need_ag:
        ag = filt[4]
        x1_dd = np.gradient(x1_d, dt)
        inertia = row["m00"] * (ab + (row["lam0"] - 1.0) * ag) + row["m01"] * (x1_dd + row["lam1"] * ag)
    force = (inertia + row["c00"] * xb_d + row["c01"] * x1_d + row["k00"] * xb + row["k01"] * x1) / row["gamma"]
    velocity = -row["gamma"] * xb_d
    weight = signals.valid.astype(float)
    e = min(int(edge_samples), signals.n // 4)
    if e > 0:
        weight[:e] = 0.0
        weight[-e:] = 0.0
    info = {"form": "measured", "lowpass_hz": float(lowpass_hz), "filter": f"Butterworth order {order}, zero-phase",
            "sample_rate_hz": fs, "table_acc_used": bool(need_ag), "edge_samples": e,
            "bridged_rows": int((~signals.valid).sum()),
            "coulomb_regressor": zero_phase_lowpass(np.sign(velocity), lowpass_hz, fs, order)}
    return ForceData(signals.time, velocity, volt, force, weight, signals.source, info)
