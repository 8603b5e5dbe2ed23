"""Options shared by the ``studio`` subcommands."""

from __future__ import annotations

import argparse


def add_problem_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--problem", metavar="FILE", default=None,
                   help="problem file (TOML); default: the paper's two-story testbed")
