"""The ``studio`` command line. Thin: every command is a few calls into the library.

Commands live in the modules of this package, each with ``register(subparsers)`` adding its
subcommands; a subcommand's handler takes the parsed arguments and returns an exit code.
Every command takes ``--problem FILE``; bad input exits with status 2 and a one-line message.
The command modules are imported inside :func:`main`, so a Ctrl-C while they load is answered
like any other (one line, status 130).
"""

from __future__ import annotations

import argparse
import sys

from studio import __version__, interrupts
from studio.errors import StudioError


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
    from studio.cli import bound, check, codegen, core, design, identify, sweep, tune

    for module in (core, check, identify, design, codegen, sweep, bound, tune):
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one command; its exit status (0, 1 for a failed check, 2 for bad input, 130 for Ctrl-C)."""
    with interrupts.command():
        code = _run(argv)
        if interrupts.requested() and code != 130:  # a library swallowed the KeyboardInterrupt
            interrupts.say_interrupted()
            code = 130
        return code


def entry() -> None:
    """The ``studio`` executable: :func:`main`, then the exit. After a Ctrl-C the process ends at
    once (:func:`studio.interrupts.exit_now`): a KeyboardInterrupt that a library swallowed would
    otherwise make the interpreter kill itself with SIGINT at exit instead of status 130."""
    code = main()
    if code == 130:
        interrupts.exit_now(130)
    sys.exit(code)


def _run(argv: list[str] | None) -> int:
    label = "studio"
    try:
        try:
            args = build_parser().parse_args(argv)
        except SystemExit as exc:  # argparse: --help (0) or a bad argument (2, one line printed)
            return int(exc.code or 0)
        label = f"studio {args.command}"
        interrupts.name_command(label)
        return int(args.handler(args) or 0)
    except StudioError as exc:
        print(f"{label}: error: {exc}".splitlines()[0], file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # also while the commands load
        interrupts.say_interrupted()
        return 130
    except Exception:
        # after a Ctrl-C, an extension's import may turn the KeyboardInterrupt into another error
        # (an ImportError "initialization failed"), as may a solver
        if interrupts.requested():
            interrupts.say_interrupted()
            return 130
        raise


if __name__ == "__main__":
    entry()
