"""The ``studio`` command line. Thin: every command is a few calls into the library.

Commands live in the modules of this package, each with ``register(subparsers)`` adding its
subcommands; a subcommand's handler takes the parsed arguments and returns an exit code.
Every command takes ``--problem FILE``; bad input exits with status 2 and a one-line message.
"""

from __future__ import annotations

import argparse
import sys

from studio.cli import codegen, core, design, identify, sweep, tune
from studio.errors import StudioError

COMMAND_MODULES = (core, identify, design, codegen, sweep, tune)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="studio", description="Semi-active MR-damper control of base-isolated structures")
    sub = parser.add_subparsers(dest="command", required=True)
    for module in COMMAND_MODULES:
        module.register(sub)
    return parser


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
