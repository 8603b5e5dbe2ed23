"""The CLI explains itself: a version, help on every option, no stray markup or "None"."""

import argparse
import re

import pytest

from studio import __version__
from studio.cli import build_parser, main
from studio.cli.common import CONTROLLER_FORMS


def parsers(parser=None, path=("studio",)):
    """Every (command path, parser), the main one first."""
    parser = parser or build_parser()
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from parsers(sub, path + (name,))


ALL = list(parsers())


def test_version(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"studio {__version__}"


@pytest.mark.parametrize("path, parser", ALL, ids=[" ".join(p) for p, _ in ALL])
def test_every_option_has_help_without_markup(path, parser):
    for action in parser._actions:
        if isinstance(action, (argparse._HelpAction, argparse._SubParsersAction)):
            continue
        assert action.help and len(action.help) > 8, f"{' '.join(path)} {action.option_strings or action.dest}: no help"
    text = parser.format_help()
    assert "`" not in text, f"{' '.join(path)}: RST backticks in the help"
    assert "None" not in text, f"{' '.join(path)}: 'None' in the help"
    assert not re.search(r"default:?\s[^)]*\)\s*\(default", text), f"{' '.join(path)}: two defaults"
    if any("--json" in a.option_strings for a in parser._actions):
        assert "JSON" in text


def test_simulate_controller_help_lists_every_spec_form():
    from studio.controllers.registry import known_kinds

    assert set(known_kinds()) <= set(CONTROLLER_FORMS)
    sim = dict(ALL)[("studio", "simulate")]
    text = " ".join(sim.format_help().split())
    for form in CONTROLLER_FORMS.values():
        assert form.split(":")[0] in text
    assert "..." not in text.split("--controller", 1)[1].split("--noise-seed")[0]


def test_records_honours_problem(tmp_path, capsys):
    """``records --problem`` plays the records at that problem's time scale and lists its cases."""
    import json

    from studio.problem import default_problem_path

    text = default_problem_path().read_text()
    assert "time_scale = 5.25" in text
    faster = tmp_path / "p.toml"
    faster.write_text(text.replace("time_scale = 5.25", "time_scale = 2.5"))
    assert main(["records", "--json"]) == 0
    default = {r["name"]: r for r in json.loads(capsys.readouterr().out)}
    assert main(["records", "--json", "--problem", str(faster)]) == 0
    other = {r["name"]: r for r in json.loads(capsys.readouterr().out)}
    for name, r in default.items():
        assert r["time_scale"] == 5.25 and other[name]["time_scale"] == 2.5
        assert r["played_duration_s"] == pytest.approx(r["duration_s"] / 5.25, rel=1e-9)
        # time compression by s divides the Arias intensity and the significant duration by s
        assert other[name]["played_arias_m_s"] / r["played_arias_m_s"] == pytest.approx(5.25 / 2.5, rel=1e-6)
        assert other[name]["played_d5_95_s"] / r["played_d5_95_s"] == pytest.approx(5.25 / 2.5, rel=1e-3)
    assert default["el-centro"]["cases_pga_g"] == [0.2, 0.6]
