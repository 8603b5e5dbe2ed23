"""``studio sweep SPEC``: run (or resume) a study on Dask, see :mod:`studio.study`."""

from __future__ import annotations

from pathlib import Path

from studio.cli.common import add_problem_option
from studio.errors import StudioInputError
from studio.fileio import check_output_dir


def register(sub) -> None:
    p = sub.add_parser("sweep", help="a study over records x intensities x controllers x uncertainty, on Dask",
                       description="Run the study SPEC (TOML, see examples/study.toml). Finished cases are stored "
                                   "in DIR/cases/; rerunning the same command resumes an interrupted study. Writes "
                                   "index.html (the report), cases.csv/.parquet, summary.csv/.txt and figures/ "
                                   "into DIR.")
    add_problem_option(p)
    p.add_argument("spec", metavar="SPEC", help="study spec file (TOML)")
    p.add_argument("--out", metavar="DIR", default=None, help="output directory (default: ./<SPEC stem>-study)")
    p.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="Dask scheduler address, e.g. tcp://10.0.0.5:8786 (default: a local cluster)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="local cluster worker processes (default: the number of cores)")
    p.add_argument("--batch-size", type=int, default=None, metavar="N",
                   help="cases per Dask task (default: the spec's batch_size, else about 8 tasks per worker, <= 32)")
    p.add_argument("--retry-failed", action="store_true", help="recompute the cases stored as failed")
    p.add_argument("--no-progress", "--quiet", dest="no_progress", action="store_true",
                   help="no progress display on stderr")
    p.set_defaults(handler=cmd_sweep)


def cmd_sweep(args) -> int:
    from studio.problem import load_problem
    from studio.study import load_spec, run_study

    if args.workers is not None and args.workers < 1:
        raise StudioInputError(f"--workers must be >= 1, got {args.workers}")
    if args.batch_size is not None and args.batch_size < 1:
        raise StudioInputError(f"--batch-size must be >= 1, got {args.batch_size}")
    out = check_output_dir(args.out if args.out else f"{Path(args.spec).stem}-study", "--out")
    spec = load_spec(args.spec)
    problem = load_problem(args.problem) if args.problem else None
    result = run_study(spec, out, problem=problem, scheduler=args.scheduler, workers=args.workers,
                       batch_size=args.batch_size, progress=not args.no_progress, retry_failed=args.retry_failed)
    print(result.files["summary_txt"].read_text().split("\nby PGA\n")[0])
    print(f"{len(result.rows)} cases: {result.computed} computed, {result.reused} reused, {result.failed} failed; "
          f"{result.seconds:.1f} s" + (f" on {result.workers} workers" if result.workers else ""))
    from studio.study.page import write_page

    page = write_page(result)
    print(f"results in {out}/ ({page.name}, cases.csv, cases.parquet, summary.csv, summary.txt, figures/)")
    return 1 if result.failed else 0
