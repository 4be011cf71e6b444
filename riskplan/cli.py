"""The ``riskplan`` command line: thin dispatch to :mod:`riskplan.commands`.

Each subcommand lives in its own module ``riskplan/commands/<name>.py`` exposing
``add_parser(subparsers)`` (registers its arguments and sets ``func``) so that commands stay
independent and import their heavy dependencies only when run.
"""

from __future__ import annotations

import argparse
import importlib
import sys

COMMANDS = ("run", "doctor", "dataset", "train", "bench", "report", "calibrate")


class UserError(Exception):
    """Bad input from the user: printed as one line on stderr, exit code 2."""


def build_parser() -> argparse.ArgumentParser:
    from riskplan import __version__

    parser = argparse.ArgumentParser(prog="riskplan", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"riskplan {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"riskplan.commands.{name}")
        except ModuleNotFoundError as exc:  # a command whose module is not there yet
            if exc.name != f"riskplan.commands.{name}":
                raise
            continue
        module.add_parser(sub)
    return parser


def _terminate(signum, frame) -> None:
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    import signal
    import threading

    # SIGTERM (a scheduler, `kill`) takes the same path as Ctrl-C: pools stop their workers, finished
    # results are already on disk, and a re-run resumes
    old = signal.signal(signal.SIGTERM, _terminate) if threading.current_thread() is threading.main_thread() else None
    try:
        return int(args.func(args) or 0)
    except UserError as exc:
        print(f"riskplan {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"riskplan {args.command}: interrupted", file=sys.stderr)
        return 130
    finally:
        if old is not None:
            signal.signal(signal.SIGTERM, old)


def entry() -> None:
    """Console entry point: run :func:`main`, flush, and exit without interpreter teardown.

    The drivability checker's nanobind extension reports its still-referenced collision objects
    as "leaked" during interpreter shutdown (hundreds of stderr lines, harmless); ``os._exit``
    after flushing skips that teardown. In-process callers (tests) use :func:`main`.
    """
    import os

    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    from riskplan.cli import entry as _entry  # the package's classes, not __main__'s copies

    _entry()
