"""Frozen-rho frequency responses of a designed LPV controller against passive damping.

For a frozen base velocity ``rho`` the transmissibility ``|a_2 / a_g|`` (absolute 2nd-floor
acceleration per ground acceleration) of

* the structure with the damper at 0 V (the open loop of the design model),
* the structure with the damper held at a constant voltage (passive, default 4 V; its
  quasi-LPV model is that of a damper with ``f_a + V f_b`` and ``c_0 + V c_0v``),
* the LPV closed loop,

and the closed loop's voltage per unit ground acceleration ``|u / a_g|`` (V per m/s^2). These are
linear, frozen-parameter responses: they show what the controller does around the three modes,
not the saturated, semi-active behaviour (that is the closed-loop simulation's job).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from studio.models.plant import CoupledPlant


@dataclass
class FrozenResponse:
    rho: float
    freq_hz: np.ndarray
    passive_0v: np.ndarray
    passive_v: np.ndarray
    closed_loop: np.ndarray
    voltage_per_acc: np.ndarray
    passive_voltage: float


def _tf(A, B, C, D, s):
    n = A.shape[0]
    return np.array([(C @ np.linalg.solve(si * np.eye(n) - A, B) + D).item() for si in s])


#: the frozen ``rho`` of the figures, as fractions of the design's ``rho_max`` (0.05, 0.15 and
#: 0.3 m/s for the paper's range)
FROZEN_FRACTIONS = (1.0 / 6.0, 0.5, 1.0)


def _frozen_rhos(design, rhos):
    return tuple(min(round(f * design.rho_max, 12), design.rho_max) for f in FROZEN_FRACTIONS) if rhos is None else rhos


def frozen_responses(design, rhos=None, freq_hz=None, passive_voltage: float = 4.0):
    """Frequency responses at frozen ``rhos`` (m/s; default :data:`FROZEN_FRACTIONS` of the
    design's range) over ``freq_hz`` (default 0.3-30 Hz)."""
    rhos = _frozen_rhos(design, rhos)
    freq_hz = np.logspace(np.log10(0.3), np.log10(30.0), 400) if freq_hz is None else np.asarray(freq_hz, float)
    s = 2j * np.pi * freq_hz
    p = design.problem
    prm = p.damper.params
    passive = p.with_damper(f_a=prm["f_a"] + passive_voltage * prm["f_b"],
                            c_0=prm["c_0"] + passive_voltage * prm["c_0v"])
    q0 = CoupledPlant.from_problem(p).quasi_lpv(design.eps)
    qv = CoupledPlant.from_problem(passive).quasi_lpv(design.eps)
    out = []
    for r in rhos:
        r = float(r)
        h0 = _tf(q0.A(r), q0.B1, -q0.C2, -q0.D21, s)
        hv = _tf(qv.A(r), qv.B1, -qv.C2, -qv.D21, s)
        AK, BK, CK, DK = design.controller_matrices(r)
        Acl, Bcl, _, _, gp = design.analysis_closed_loop(r)
        nK = AK.shape[0]
        # the acceleration itself: not the filtered one, nor a measured output that blends more in
        Cy = np.hstack([q0.C2, np.zeros((1, gp.n - q0.C2.shape[1] + nK))])
        Cu = np.hstack([DK @ gp.C2, CK])
        # y = -(absolute 2nd-floor acceleration): the transmissibility is |y / w|
        hc = _tf(Acl, Bcl[:, [0]], -Cy, np.zeros((1, 1)), s)
        hu = _tf(Acl, Bcl[:, [0]], Cu, np.zeros((1, 1)), s)
        out.append(FrozenResponse(r, freq_hz, np.abs(h0), np.abs(hv), np.abs(hc), np.abs(hu), passive_voltage))
    return out


def peak_table(responses, bands_hz=((1.5, 3.0), (4.0, 7.0), (7.5, 11.0))) -> list[dict]:
    """Peak transmissibility per band (around each mode) for every frozen response."""
    rows = []
    for fr in responses:
        for lo, hi in bands_hz:
            m = (fr.freq_hz >= lo) & (fr.freq_hz <= hi)
            rows.append({"rho": fr.rho, "band_hz": (lo, hi), "passive_0v": float(fr.passive_0v[m].max()),
                         f"passive_{fr.passive_voltage:g}v": float(fr.passive_v[m].max()),
                         "lpv": float(fr.closed_loop[m].max()), "lpv_voltage_peak": float(fr.voltage_per_acc[m].max())})
    return rows


def plot_frozen_responses(design, path, rhos=None, passive_voltage: float = 4.0):
    """Write a PNG of :func:`frozen_responses` (transmissibility and voltage per rho)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from studio.models.structure import ShearBuilding

    res = frozen_responses(design, rhos, passive_voltage=passive_voltage)
    modes = ShearBuilding.from_spec(design.problem.structure).modal().undamped_frequencies_hz
    fig, axes = plt.subplots(2, len(res), figsize=(4.2 * len(res), 6.2), sharex=True, squeeze=False)
    for j, fr in enumerate(res):
        ax = axes[0, j]
        ax.loglog(fr.freq_hz, fr.passive_0v, color="0.55", label="passive 0 V")
        ax.loglog(fr.freq_hz, fr.passive_v, "--", color="tab:orange", label=f"passive {passive_voltage:g} V")
        ax.loglog(fr.freq_hz, fr.closed_loop, color="tab:blue", lw=1.8, label="LPV closed loop")
        for f in modes:
            ax.axvline(f, color="0.85", lw=0.8, zorder=0)
        ax.set_title(f"frozen rho = {fr.rho:.2f} m/s")
        ax.set_ylabel("|a2 / ag|")
        ax.grid(True, which="both", alpha=0.3)
        if j == 0:
            ax.legend(fontsize=8)
        ax = axes[1, j]
        ax.loglog(fr.freq_hz, fr.voltage_per_acc, color="tab:blue")
        ax.set_xlabel("frequency (Hz)")
        ax.set_ylabel("|u / ag| (V per m/s^2)")
        ax.grid(True, which="both", alpha=0.3)
    fig.suptitle(f"LPV design (gamma = {design.gamma:.3f}, objective {design.objective}): frozen-rho responses")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return res
