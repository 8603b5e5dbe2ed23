"""Names for people: every controller kind the registry knows has a printed name."""

from studio.controllers.registry import known_kinds
from studio.report.labels import CONTROLLER_NAMES, controller_name


def test_every_registered_kind_has_a_printed_name():
    missing = [k for k in known_kinds() if k not in CONTROLLER_NAMES]
    assert not missing, f"kinds without a name in figures and tables: {missing}"
    assert controller_name("lpv_h2:design.json") == "LPV H2 (force coordinates)"
