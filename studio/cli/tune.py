"""``studio tune KIND``: tune a controller's design settings by closed-loop optimisation.

See :mod:`studio.tuning`: CMA-ES over the design's free choices, every candidate designed,
certified and run over a training suite on Dask, scored by acceleration at equal drift against
the passive frontier; resumable (``--dir``), then validated on a separate suite.
"""

from __future__ import annotations

from pathlib import Path

from studio.cli.common import add_problem_option
from studio.errors import StudioInputError


def register(sub) -> None:
    p = sub.add_parser("tune", help="tune a controller's design settings on a record suite (CMA-ES, Dask)",
                       description="Tune the [design.KIND] settings of the problem by closed-loop optimisation on "
                                   "a training suite; every candidate is stored in --dir, so rerunning the same "
                                   "command resumes. The best settings are validated on --validation and written "
                                   "as a [design.KIND] TOML table to --out.")
    add_problem_option(p)
    p.add_argument("kind", choices=("lpv", "lpv_h2", "clipped_optimal", "nmpc"), help="the controller to tune")
    p.add_argument("--train", metavar="SPEC", default=None,
                   help="training suite, e.g. 'n=40,seed=1000,pga=0.2/0.3/0.4/0.5,at2=DIR' (default: that)")
    p.add_argument("--validation", metavar="SPEC", default=None,
                   help="validation suite (default: 'n=40,seed=2000,pga=0.2/0.3/0.4/0.5,cases=problem'); "
                        "'none' to skip")
    p.add_argument("--budget", type=int, default=200, metavar="N", help="candidates to evaluate (default 200)")
    p.add_argument("--out", metavar="FILE", default=None,
                   help="write the tuned [design.KIND] table here (TOML; default DIR/design_KIND.toml)")
    p.add_argument("--dir", metavar="DIR", default=None, help="store, history, figures (default ./tune-KIND)")
    p.add_argument("--seed", type=int, default=0, help="CMA-ES seed (the same seed resumes the same run)")
    p.add_argument("--population", type=int, default=None, metavar="N", help="candidates per generation")
    p.add_argument("--statistic", default="median+q80", help="median, q80, cvar20 or median+q80 (default)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="local Dask workers (default: one per core; 0: in this process)")
    p.add_argument("--scheduler", metavar="ADDRESS", default=None, help="Dask scheduler address")
    p.add_argument("--fix", metavar="NAMES", default="",
                   help="free choices held at the problem's own values, comma-separated (e.g. voltage_law)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(handler=cmd_tune)

    f = sub.add_parser("fair", help="controllers on the training and validation suites, against the passive frontier",
                       description="Run each controller over the training and the validation suite and print, per "
                                   "suite, the medians of peak acceleration and drift, the ratio to passive 4 V and "
                                   "to the passive frontier at equal drift; writes fair.md and pareto.png to --dir.")
    add_problem_option(f)
    f.add_argument("--controllers", default="lpv,clipped_optimal,nmpc_rti", metavar="LIST",
                   help="comma-separated controller specs (default: lpv,clipped_optimal,nmpc_rti)")
    f.add_argument("--train", metavar="SPEC", default=None, help="training suite (default: the tuner's)")
    f.add_argument("--validation", metavar="SPEC", default=None, help="validation suite (default: the tuner's)")
    f.add_argument("--dir", metavar="DIR", default="fair", help="output folder (default ./fair)")
    f.set_defaults(handler=cmd_fair)


def cmd_fair(args) -> int:
    from studio.controllers.registry import resolve
    from studio.problem import default_problem, load_problem
    from studio.tuning.suite import TRAIN_SPEC, VALIDATION_SPEC, parse_suite
    from studio.tuning.validate import fair_comparison

    problem = load_problem(args.problem) if args.problem else default_problem()
    specs = [s.strip() for s in args.controllers.split(",") if s.strip()]
    if not specs:
        raise StudioInputError("--controllers lists no controller")
    # both suites' specs are checked before any controller is designed or any suite is run
    suites = {"training": parse_suite(args.train or TRAIN_SPEC, "--train"),
              "validation": parse_suite(args.validation or VALIDATION_SPEC, "--validation")}
    controllers = {s: resolve(s, problem) for s in specs}
    res = fair_comparison(problem, controllers, suites, args.dir)
    print(res["table"])
    print(f"fair.md and pareto.png in {args.dir}/")
    return 0


def toml_table(name: str, table: dict) -> str:
    """``[design.<name>]`` with ``key = value`` lines (numbers, strings, booleans, lists)."""
    def fmt(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return '"' + v.replace('"', '\\"') + '"'
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(fmt(x) for x in v) + "]"
        return repr(float(v)) if isinstance(v, float) else repr(v)  # every digit: the design the tuner scored
    return f"[design.{name}]\n" + "".join(f"{k} = {fmt(v)}\n" for k, v in table.items())


def cmd_tune(args) -> int:
    from studio.problem import default_problem, load_problem
    from studio.settings import settings_as_table
    from studio.tuning import tunable, tune
    from studio.tuning.suite import VALIDATION_SPEC, parse_suite
    from studio.tuning.validate import validate_result

    if args.budget < 1:
        raise StudioInputError(f"--budget must be >= 1, got {args.budget}")
    if args.workers is not None and args.workers < 0:
        raise StudioInputError(f"--workers must be >= 0, got {args.workers}")
    t = tunable(args.kind)
    # the validation suite's spec is checked before the tuning, not after it
    validate = (args.validation or "").strip().lower() != "none"
    validation = parse_suite(args.validation or VALIDATION_SPEC, "--validation") if validate else None
    problem = load_problem(args.problem) if args.problem else default_problem()
    out_dir = Path(args.dir) if args.dir else Path(f"tune-{t.kind}")
    result = tune(t.kind, problem, train=args.train, budget=args.budget, out_dir=out_dir, seed=args.seed,
                  population=args.population, statistic=args.statistic, workers=args.workers,
                  scheduler=args.scheduler, progress=not args.no_progress,
                  fixed=tuple(n.strip() for n in args.fix.split(",") if n.strip()))
    if validate:
        validate_result(result, problem, validation, args.statistic)
    out = Path(args.out) if args.out else out_dir / f"design_{t.table}.toml"
    # the whole table: the tuned fields over the problem's own (fields the tuner does not search,
    # such as estimator_channels, stay what the candidates were designed with)
    table = {**settings_as_table(getattr(problem.design, t.table)), **result.table}
    out.write_text(f"# studio tune {t.kind}: best of {len(result.history)} candidates on "
                   f"{result.train.n_cases} training cases ({result.train.spec.text})\n" + toml_table(t.table, table))
    b, s = result.best, result.start
    print(f"tune {t.kind}: {len(result.history)} candidates ({result.evaluated} evaluated, {result.reused} stored), "
          f"{result.seconds:.0f} s wall, {result.cpu_seconds:.0f} s CPU")
    print(f"training, start: objective {s['objective']:.4f}, median ratio to the passive frontier "
          f"{s.get('median_ratio', float('nan')):.3f}, better on {100 * s.get('share_better', 0):.0f} %")
    print(f"training, best:  objective {b['objective']:.4f}, median ratio to the passive frontier "
          f"{b.get('median_ratio', float('nan')):.3f}, better on {100 * b.get('share_better', 0):.0f} %")
    if result.validation.get("table"):
        print(result.validation["table"])
    print(f"tuned settings in {out}; history, convergence.png, pareto.png and tuning.json in {out_dir}/")
    return 0 if b.get("feasible") else 1
