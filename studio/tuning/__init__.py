"""Design by closed-loop optimisation: tune a controller's design settings on a record suite.

>>> result = tune("lpv", problem, train="n=40,seed=1000,pga=0.2/0.3/0.4/0.5", budget=200)  # doctest: +SKIP
>>> result.best["median_ratio"], result.table                                              # doctest: +SKIP

Modules: :mod:`~studio.tuning.space` (the search box), :mod:`~studio.tuning.tunables` (what each
controller kind exposes and how a candidate is designed and certified), :mod:`~studio.tuning.suite`
(training and validation suites, their passive frontiers), :mod:`~studio.tuning.objective`
(acceleration at equal drift, robust statistics), :mod:`~studio.tuning.evaluate` (one
candidate), :mod:`~studio.tuning.engine` (CMA-ES, Dask, store and resume),
:mod:`~studio.tuning.validate` (train / validation tables, fair comparison),
:mod:`~studio.tuning.figures` (convergence, Pareto).
"""

from studio.tuning.engine import CandidateStore, TuningResult, tune
from studio.tuning.objective import STATISTICS, ratio_at_equal_drift, statistic
from studio.tuning.space import Parameter, SearchSpace
from studio.tuning.suite import TRAIN_SPEC, VALIDATION_SPEC, Suite, build_suite, parse_suite
from studio.tuning.tunables import TUNABLES, tunable

__all__ = ["CandidateStore", "Parameter", "STATISTICS", "SearchSpace", "Suite", "TRAIN_SPEC", "TUNABLES",
           "TuningResult", "VALIDATION_SPEC", "build_suite", "parse_suite", "ratio_at_equal_drift", "statistic",
           "tunable", "tune"]
