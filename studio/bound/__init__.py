"""The limit: the best any semi-active controller could do on a record.

The clairvoyant optimal voltage history for a whole record (the ground motion known in advance,
the same plant, no sensors, ``0 <= v <= v_max``, the damper dissipative as it is), found by IPOPT
on a direct multiple-shooting transcription of the studio's CasADi plant
(:mod:`~studio.bound.transcription`), then replayed in the exact simulator
(:mod:`~studio.bound.solve`). The replayed figure is the bound.

>>> from studio.problem import default_problem
>>> result = semi_active_bound(default_problem(), "el-centro", 0.6)        # doctest: +SKIP
>>> result.bound_cm_s2, result.drift_limit_cm                             # doctest: +SKIP
"""

from studio.bound.section import bound_section
from studio.bound.solve import DEFAULT_DRIFT_OF, BoundResult, BoundSettings, drift_limit_of, semi_active_bound
from studio.bound.transcription import MultipleShooting, TranscriptionSettings

__all__ = ["DEFAULT_DRIFT_OF", "BoundResult", "BoundSettings", "MultipleShooting", "TranscriptionSettings", "bound_section",
           "drift_limit_of", "semi_active_bound"]
