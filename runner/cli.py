"""The ``ahrs-testbed`` command line.

Subcommands live in small modules; each exposes ``add_parser(subparsers)`` and ``main(args) -> int``.
Errors that a user can fix (a bad file, an unflyable segment) print one line on stderr and exit
non-zero (2 for bad input, 3 for a flight that cannot be flown); nothing half-written is left behind.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from runner import cmd_fly

SUBCOMMANDS = ["runner.cmd_fly", "runner.cmd_sense", "runner.cmd_calibrate", "runner.cmd_replay", "runner.cmd_run"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="ahrs-testbed", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    cmd_fly.add_validate_parser(sub)
    for name in SUBCOMMANDS:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:  # that subcommand is not part of this build
                continue
            raise
        module.add_parser(sub)
    return parser


EXIT_BROKEN_PIPE = 128 + 13  # what a shell reports for a command stopped by SIGPIPE


def _stdout_to_devnull() -> None:
    """After EPIPE on stdout: point it at /dev/null so that the flush at exit does not fail again (the Python
    docs' recipe, "Note on SIGPIPE" in the signal module)."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # no file descriptor behind sys.stdout (captured in tests)
        pass


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        code = int(args.func(args) or 0)
        sys.stdout.flush()  # a reader that went away (`| head`) shows here, not as a traceback at exit
        return code
    except BrokenPipeError:
        _stdout_to_devnull()
        return EXIT_BROKEN_PIPE
    except KeyboardInterrupt:
        print("ahrs-testbed: interrupted; nothing was left half-written", file=sys.stderr)
        return 130
    except Exception as exc:  # user-fixable errors carry an exit_code and a one-line message
        code = getattr(exc, "exit_code", None)
        if code is None:
            raise
        print(f"ahrs-testbed {args.command}: {exc}", file=sys.stderr)
        return int(code)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
