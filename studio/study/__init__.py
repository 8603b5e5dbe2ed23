"""Studies at scale: records x intensities x time scales x controllers x uncertainty, on Dask.

>>> spec = load_spec("examples/study.toml")            # doctest: +SKIP
>>> result = run_study(spec, "out/study")               # doctest: +SKIP
>>> print(result.summary)                               # doctest: +SKIP

Modules: :mod:`~studio.study.spec` (the spec file), :mod:`~studio.study.records`,
:mod:`~studio.study.cases` (expansion, keys, seeds), :mod:`~studio.study.runner` (one case, one
batch), :mod:`~studio.study.execute` (Dask, resume, outputs), :mod:`~studio.study.summary`,
:mod:`~studio.study.figures`. Metrics come from :mod:`studio.metrics`.
"""

from studio.study.cases import StudyCase, StudyPlan, case_key, derive_seed, draw_variant, plan_study
from studio.study.execute import StudyResult, auto_batch_size, make_batches, run_study, write_outputs
from studio.study.records import load_records
from studio.study.runner import run_batch
from studio.study.spec import StudySpec, load_spec, spec_from_dict
from studio.study.store import CaseStore
from studio.study.summary import format_summary, summarise, with_ratios

__all__ = ["CaseStore", "StudyCase", "StudyPlan", "StudyResult", "auto_batch_size", "case_key", "derive_seed",
           "draw_variant", "format_summary", "load_records", "load_spec", "make_batches", "plan_study", "run_batch",
           "run_study", "StudySpec", "spec_from_dict", "summarise", "with_ratios", "write_outputs"]
