"""Damper identification (paper section III): experiment, force reconstruction, fits.

Modules: :mod:`~.signals` (data, CSV), :mod:`~.reconstruct` (force from the base's equation of
motion), :mod:`~.experiment` (the simulated chirp experiment), :mod:`~.selection` (samples in
motion), :mod:`~.nonlinear` (IPOPT multi-start), :mod:`~.linear` (standard Bingham by least
squares), :mod:`~.uncertainty` (standard errors, identifiability), :mod:`~.figure` (Fig. 2),
:mod:`~.api` (prepare, identify, compare).

Typical use::

    from studio.identification import simulate_experiment, compare_models
    exp = simulate_experiment(problem, truth="modified-bingham", noise_seed=0)
    cmp = compare_models(exp.signals, problem)        # reconstruct, select, fit both models
    cmp.modified.params, cmp.modified.rms_n, cmp.rms_improvement_pct

or from a lab file: ``identify(load_csv("run.csv"), "modified-bingham", problem)``.
"""

from studio.identification.api import MODELS, ModelComparison, compare_models, identify, prepare
from studio.identification.experiment import Experiment, NoiseLevels, simulate_experiment
from studio.identification.figure import fit_figure, mode_window, second_mode_hz
from studio.identification.linear import fit_bingham_ls
from studio.identification.nonlinear import FIT_DELTA, FitResult, StartResult, fit_nonlinear, start_ranges
from studio.identification.reconstruct import needs_table_acc, reconstruct_force, zero_phase_lowpass
from studio.identification.selection import select_moving
from studio.identification.signals import ForceData, MeasuredSignals, load_csv, write_csv
from studio.identification.uncertainty import IdentifiabilityWarning, JacobianStatistics

__all__ = [
    "MODELS", "FIT_DELTA", "Experiment", "FitResult", "ForceData", "IdentifiabilityWarning", "JacobianStatistics",
    "MeasuredSignals", "ModelComparison", "NoiseLevels", "StartResult", "compare_models", "fit_bingham_ls",
    "fit_figure", "fit_nonlinear", "identify", "load_csv", "mode_window", "needs_table_acc", "prepare",
    "reconstruct_force", "second_mode_hz", "select_moving", "simulate_experiment",
    "start_ranges", "write_csv", "zero_phase_lowpass",
]
