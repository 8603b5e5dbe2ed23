"""The ``studio`` command line. Thin: every command is a few calls into the library.

Commands live in the modules of this package, each with ``register(subparsers)`` adding its
subcommands; a subcommand's handler takes the parsed arguments and returns an exit code.
Every command takes ``--problem FILE``; bad input exits with status 2 and a one-line message.
"""

from __future__ import annotations

import argparse
import sys

from studio import __version__
from studio.cli import bound, check, codegen, core, design, identify, sweep, tune
from studio.errors import StudioError

COMMAND_MODULES = (core, check, identify, design, codegen, sweep, bound, tune)


class OneLineErrors(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr with exit status 2 (argparse's own
    print the usage first)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineErrors(
        prog="studio", description="Semi-active MR-damper control of base-isolated structures: identify the damper, "
                                   "design controllers, simulate earthquakes, generate C, reproduce the reference paper.",
        epilog="Every command takes --problem FILE (default: the paper's testbed) and has its own --help. Bad input "
               "exits with status 2 and a one-line message.")
    parser.add_argument("--version", action="version", version=f"studio {__version__}",
                        help="print the studio version and exit")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", title="commands")
    for module in COMMAND_MODULES:
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: --help (0) or a bad argument (2, one line printed)
        return int(exc.code or 0)
    try:
        return int(args.handler(args) or 0)
    except StudioError as exc:
        print(f"studio {args.command}: error: {exc}".splitlines()[0], file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"studio {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
