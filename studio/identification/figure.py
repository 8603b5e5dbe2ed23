"""The fit figure, after the paper's Fig. 2: force against time around the second mode for the
modified and the standard Bingham model, and force against velocity (hysteresis)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy import signal

from studio.identification.nonlinear import FitResult
from studio.identification.signals import ForceData
from studio.models.structure import ShearBuilding
from studio.problem import Problem

WINDOW_S = 1.0
LABELS = {"modified-bingham": "modified Bingham", "bingham": "standard Bingham"}


def second_mode_hz(problem: Problem) -> float:
    """The structure's second natural frequency (Hz), where the paper shows its Fig. 2."""
    f = ShearBuilding.from_spec(problem.structure).modal().frequencies_hz
    return float(f[1] if f.size > 1 else f[0])


def mode_window(data: ForceData, f_hz: float, width_s: float = WINDOW_S) -> tuple[float, float]:
    """A ``width_s`` window (s) where the velocity oscillates at ``f_hz``: the largest share of
    power within +-0.5 Hz of ``f_hz``, among windows with at least 1 % of the largest power
    (the share, not the power itself, so that harmonics of louder low-frequency motion lose)."""
    dt = float(np.median(np.diff(data.time)))
    nper = max(8, min(data.n, int(round(width_s / dt))))
    f, t, S = signal.spectrogram(data.velocity, fs=1.0 / dt, nperseg=nper, noverlap=nper * 3 // 4)
    band = np.abs(f - f_hz) <= 0.5
    if not band.any() or S.shape[1] == 0:
        t0 = float(data.time[0])
        return t0, min(t0 + width_s, float(data.time[-1]))
    total = S.sum(axis=0)
    share = np.where(total >= 0.01 * total.max(), S[band].sum(axis=0) / np.maximum(total, 1e-300), -1.0)
    k = int(np.argmax(share))
    centre = float(data.time[0] + t[k])
    lo = max(float(data.time[0]), centre - width_s / 2)
    return lo, min(lo + width_s, float(data.time[-1]))


def fit_figure(data: ForceData, fits: list[FitResult], path: str | Path, mode_hz: float | None = None,
               title: str = "") -> Path:
    """Write the fit figure (PNG) for one or more fits of the same data.

    Parameters
    ----------
    data : the fitted samples (force measured or reconstructed, N)
    fits : fit results whose ``fitted`` arrays belong to ``data``
    path : output file
    mode_hz : frequency (Hz) of the mode to centre the time window on (default: the second
        natural frequency is unknown here, so the window of most velocity power)
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    path = Path(path)
    if mode_hz is not None:
        lo, hi = mode_window(data, mode_hz)
    else:
        dt = float(np.median(np.diff(data.time)))
        k = max(1, int(round(WINDOW_S / dt)))
        power = np.convolve(data.velocity ** 2, np.ones(k), mode="valid")
        i = int(np.argmax(power))
        lo, hi = float(data.time[i]), float(data.time[min(i + k, data.n - 1)])
    sel = (data.time >= lo) & (data.time <= hi)
    fig, (ax_t, ax_v) = plt.subplots(1, 2, figsize=(11, 4.6), layout="constrained")
    t = data.time[sel]
    measured = "measured force" if data.info.get("form") != "measured" else "force reconstructed from the signals"
    ax_t.plot(t, data.force[sel], color="0.2", lw=1.6, label=measured)
    styles = ["-", "--", ":"]
    for i, fit in enumerate(fits):
        lab = f"{LABELS.get(fit.model, fit.model)} (RMS {fit.rms_n:.3g} N)"
        ax_t.plot(t, fit.fitted[sel], ls=styles[i % 3], lw=1.3, label=lab, color=f"C{i}")
        ax_v.plot(data.velocity[sel], fit.fitted[sel], ls=styles[i % 3], lw=1.1, color=f"C{i}")
    excluded = sel & ~data.used
    if excluded.any():
        ax_t.plot(data.time[excluded], data.force[excluded], ".", ms=2, color="0.6",
                  label="not fitted (|velocity| too small)")
    ax_v.plot(data.velocity[sel], data.force[sel], color="0.2", lw=1.0, zorder=0)
    ax_t.set_xlabel("time (s)")
    ax_t.set_ylabel("damper force (N)")
    ax_t.set_title(f"force around {mode_hz:.2f} Hz" if mode_hz else "force, most energetic second")
    ax_v.set_xlabel("damper velocity (m/s)")
    ax_v.set_ylabel("damper force (N)")
    ax_v.set_title("force vs velocity")
    for ax in (ax_t, ax_v):
        ax.grid(alpha=0.3)
    handles, labels = ax_t.get_legend_handles_labels()  # one legend for both panels, below them: it covers no data
    fig.legend(handles, labels, loc="outside lower center", ncol=min(4, len(labels)), fontsize=8.5, frameon=False)
    if title:
        fig.suptitle(title)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
