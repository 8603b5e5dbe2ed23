"""The ``studio`` command line. Thin: every command is a few calls into the library.

Commands live in ``studio/cli_*.py`` modules, each with ``register(subparsers)`` adding its
subcommands; a subcommand's handler takes the parsed arguments and returns an exit code.
Every command takes ``--problem FILE``; bad input exits with status 2 and a one-line message.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from studio.errors import StudioError

COMMAND_MODULES = ("studio.cli_core", "studio.cli_identify", "studio.cli_design", "studio.cli_codegen",
                   "studio.cli_sweep", "studio.cli_bound")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="studio", description="Semi-active MR-damper control of base-isolated structures")
    sub = parser.add_subparsers(dest="command", required=True)
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:
                continue
            raise
        module.register(sub)
    return parser


def add_problem_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--problem", metavar="FILE", default=None,
                   help="problem file (TOML); default: the paper's two-story testbed")


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.handler(args) or 0)
    except StudioError as exc:
        print(f"studio {args.command}: error: {exc}".splitlines()[0], file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
