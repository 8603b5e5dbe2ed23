"""``studio identify`` and ``studio identify-experiment``: damper identification from a CSV.

``studio identify DATA.csv --model modified-bingham|bingham`` reads measured signals
(``time_s, base_disp_m, floor1_disp_m, base_acc_m_s2, voltage_v``, optional
``table_acc_m_s2``) or the direct form (``time_s, velocity_m_s, voltage_v, force_n``), fits the
model and prints its parameters (``f_a, f_b, c_0, c_0v[, v_0]`` in SI units, with ``rms_n``);
with ``--out FILE`` it also writes them as JSON and the fit figure (paper Fig. 2, both models)
beside it. ``studio identify-experiment OUT.csv`` writes the simulated paper experiment in the
measured layout, to try the first command on.
"""

from __future__ import annotations

import math
import sys
import warnings
from pathlib import Path

import numpy as np

from studio.cli.common import add_problem_option, finite_json
from studio.errors import StudioInputError
from studio.fileio import check_output_file

UNITS = {"f_a": "N", "f_b": "N/V", "c_0": "N s/m", "c_0v": "N s/(m V)", "v_0": "m/s"}


def register(subparsers) -> None:
    from studio.identification.api import MODELS
    from studio.identification.experiment import TRUTH_MODELS

    p = subparsers.add_parser(
        "identify", help="identify MR-damper parameters from a CSV of measured signals or of velocity/voltage/force",
        description=__doc__.split("\n\n")[1].replace("``", "'"))
    p.add_argument("data", metavar="DATA.csv", help="CSV file with a header row")
    p.add_argument("--model", choices=MODELS, default="modified-bingham",
                   help="modified-bingham (IPOPT multi-start) or bingham (linear least squares)")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object on stdout instead of text")
    p.add_argument("--out", metavar="FILE", default=None,
                   help="write the parameters to FILE (JSON), and the fit figure beside it (FILE with .png) unless "
                        "--figure or --no-figure says otherwise; default: write no file")
    p.add_argument("--figure", metavar="FILE", default=None,
                   help="write the fit figure (PNG) to FILE; default: beside --out, or none without --out")
    p.add_argument("--no-figure", action="store_true", help="write no fit figure")
    p.add_argument("--drop-nan", action="store_true", help="drop rows with NaN or missing values instead of failing")
    p.add_argument("--starts", type=int, default=None, metavar="N",
                   help="IPOPT starts (default: the problem's [design.identification] starts)")
    p.add_argument("--seed", type=int, default=0, metavar="N", help="seed of the Sobol start sequence (default: 0)")
    p.add_argument("--max-iter", type=int, default=None, metavar="N",
                   help="IPOPT iteration limit per start (default: 200)")
    p.add_argument("--min-speed", type=float, default=None, metavar="M_S",
                   help="fit only samples with |velocity| >= M_S (m/s) (default: 0.01 for measured signals, "
                        "0.001 for the direct form)")
    p.add_argument("--guard", type=float, default=None, metavar="S",
                   help="also drop samples within S seconds of a slow one (default: half a period of the "
                        "low-pass cut-off for measured signals, 0 for the direct form)")
    add_problem_option(p)
    p.set_defaults(handler=run_identify)

    q = subparsers.add_parser("identify-experiment",
                              help="simulate the paper's identification experiment, write its CSV")
    q.add_argument("out", metavar="OUT.csv", help="CSV to write (measured-signal layout)")
    q.add_argument("--truth", choices=TRUTH_MODELS, default="modified-bingham",
                   help="damper model inside the plant (default: modified-bingham)")
    q.add_argument("--noise-seed", type=int, default=0, metavar="N", help="seed of the sensor noise (default: 0)")
    q.add_argument("--noise-free", action="store_true", help="no sensor noise")
    q.add_argument("--peak-acc", type=float, default=None, metavar="M_S2",
                   help="chirp peak table acceleration (m/s^2) (default: the problem's [design.identification])")
    q.add_argument("--duration", type=float, default=None, metavar="S",
                   help="chirp duration (s) (default: the problem's [design.identification])")
    q.add_argument("--with-truth", action="store_true",
                   help="add the plant's true_velocity_m_s and true_force_n columns (ignored by identify)")
    add_problem_option(q)
    q.set_defaults(handler=run_experiment)


def _problem(args):
    from studio.problem import load_problem

    return load_problem(args.problem)


def _nan_rows(data) -> int:
    """Rows with NaN/missing values that --drop-nan removed (direct form) or bridged (measured)."""
    from studio.identification.signals import MeasuredSignals

    if isinstance(data, MeasuredSignals):
        return int((~data.valid).sum())
    return len(data.info.get("dropped_lines", []))


def _finite_or_none(d: dict) -> dict:
    """A start's record with the values of a failed start (NaN RMS) as null."""
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}


def run_identify(args) -> int:
    from studio.identification.api import compare_models
    from studio.identification.figure import fit_figure
    from studio.identification.figure import second_mode_hz
    from studio.identification.signals import load_csv
    from studio.identification.uncertainty import IdentifiabilityWarning

    if args.starts is not None and args.starts < 1:
        raise StudioInputError(f"--starts must be >= 1, got {args.starts}")
    if args.max_iter is not None and args.max_iter < 1:
        raise StudioInputError(f"--max-iter must be >= 1, got {args.max_iter}")
    data_path = Path(args.data)
    # files only where the user asks, each checked before any work starts
    out = check_output_file(args.out, "--out") if args.out else None
    figure = None if args.no_figure else (
        check_output_file(args.figure, "--figure") if args.figure
        else check_output_file(out.with_suffix(".png"), "--figure") if out else None)
    problem = _problem(args)
    data = load_csv(data_path, drop_nan=args.drop_nan)
    ipopt = {"max_iter": args.max_iter} if args.max_iter else None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", IdentifiabilityWarning)
        cmp = compare_models(data, problem, starts=args.starts, seed=args.seed, min_speed=args.min_speed,
                             guard_s=args.guard, ipopt_options=ipopt)
    fit, other = (cmp.modified, cmp.standard) if args.model == "modified-bingham" else (cmp.standard, cmp.modified)
    errors = np.array(list(fit.std_errors.values()), dtype=float)
    if fit.stats.rank < len(fit.params) or not np.all(np.isfinite(errors)):
        raise StudioInputError(f"{data_path}: the data do not determine the {fit.model} parameters, nothing written: "
                               + "; ".join(fit.warnings or ["unbounded standard errors"]))
    doc = {**fit.params, "rms_n": fit.rms_n, "model": fit.model, "units": {k: UNITS[k] for k in fit.params},
           "nrms": fit.nrms, "std_errors": fit.std_errors,
           "correlation": fit.as_dict()["correlation"], "condition_number": fit.stats.condition_number,
           "identifiable": fit.identifiable, "warnings": fit.warnings, "method": fit.method,
           "data": str(data_path), "form": cmp.data.info.get("form", "direct"), "n_samples": cmp.data.n,
           "n_fitted": fit.n_samples, "selection": {"min_speed_m_s": cmp.data.info["min_speed_m_s"],
                                                    "guard_s": cmp.data.info["guard_s"]},
           "nan_rows": _nan_rows(data),
           "comparison": {"model": other.model, "params": other.params, "rms_n": other.rms_n},
           "rms_improvement_pct": cmp.rms_improvement_pct,
           "starts": [_finite_or_none(s.as_dict()) for s in cmp.modified.starts],
           "best_start": cmp.modified.best_start,
           "figure": str(figure) if figure else None}
    text = finite_json(doc, indent=2)
    if out is not None:
        out.write_text(text + "\n")
    if figure is not None:
        fit_figure(cmp.data, [cmp.modified, cmp.standard], figure, mode_hz=second_mode_hz(problem),
                   title=f"Identification: {data_path.name}")
    for w in caught:
        if issubclass(w.category, IdentifiabilityWarning):
            print(f"studio identify: warning: {w.message}", file=sys.stderr)
    if args.json:
        print(text)
    else:
        print(f"{fit.model} ({fit.method}) fitted to {fit.n_samples} of {cmp.data.n} samples "
              f"({doc['form']} form, {data_path})")
        for k, v in fit.params.items():
            print(f"  {k:<5} = {v:12.6g} {UNITS[k]:<10} +- {fit.std_errors[k]:.3g}")
        print(f"  RMS error {fit.rms_n:.4g} N (NRMS {100 * fit.nrms:.2f} %); {other.model}: {other.rms_n:.4g} N; "
              f"modified Bingham {cmp.rms_improvement_pct:.1f} % lower than standard")
        written = [str(p) for p in (out, figure) if p is not None]
        print(f"wrote {' and '.join(written)}" if written else "wrote no file (give --out FILE to keep the result)")
    return 0


def run_experiment(args) -> int:
    from studio.identification.experiment import NoiseLevels, simulate_experiment
    from studio.identification.signals import write_csv

    check_output_file(args.out, "OUT.csv")
    problem = _problem(args)
    noise = NoiseLevels() if args.noise_free else None
    exp = simulate_experiment(problem, truth=args.truth, noise=noise, noise_seed=args.noise_seed,
                              peak_acc_m_s2=args.peak_acc, duration_s=args.duration)
    extra = {"true_velocity_m_s": exp.truth.velocity, "true_force_n": exp.truth.force} if args.with_truth else None
    path = write_csv(args.out, exp.signals, extra)
    print(f"wrote {path}: {exp.signals.n} samples at {problem.sensors.sample_rate_hz:g} Hz, truth {args.truth}, "
          f"noise {'none' if args.noise_free else exp.noise.as_dict()}; {exp.info['shaker']}")
    if not exp.info["shaker_ok"]:
        print("studio identify-experiment: warning: the chirp exceeds the shaker limits", file=sys.stderr)
    return 0
