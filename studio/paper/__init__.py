"""Everything specific to the reference paper (LPV control of an MR damper with stiction for smart
base isolation): its published numbers (:mod:`~.published`), ``studio reproduce`` and its sections
(:mod:`~.reproduce`, :mod:`~.identification`, :mod:`~.lpv`, :mod:`~.robustness`, :mod:`~.codegen`,
:mod:`~.nmpc`), the time-scale fit and passive sweep (:mod:`~.baselines`), and its tables and
figures (:mod:`~.report`). The library below this package holds no paper constant.
"""
