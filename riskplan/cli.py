"""The ``riskplan`` command line: thin dispatch to :mod:`riskplan.commands`.

Each subcommand lives in its own module ``riskplan/commands/<name>.py`` exposing
``add_parser(subparsers)`` (registers its arguments and sets ``func``) so that commands stay
independent and import their heavy dependencies only when run.
"""

from __future__ import annotations

import argparse
import importlib
import sys

COMMANDS = ("run", "bench", "report", "config", "calibrate", "predict", "dataset", "train", "doctor", "warmup")


def add_settings_arguments(p: argparse.ArgumentParser, config_help: str) -> None:
    """``--config FILE`` and ``--set KEY=VALUE`` (repeatable, into ``args.assignments``), as run and bench take them."""
    p.add_argument("--config", metavar="FILE", help=config_help)
    p.add_argument("--set", dest="assignments", action="append", default=[], metavar="KEY=VALUE",
                   help="change one setting, e.g. planners.hybrid.sampling.dx=1.5 (repeatable)")


class UserError(Exception):
    """Bad input from the user: printed as one line on stderr, exit code 2."""


def build_parser() -> argparse.ArgumentParser:
    from riskplan import __version__

    parser = argparse.ArgumentParser(
        prog="riskplan",
        description="Risk-aware motion planning on CommonRoad scenarios: drive a scenario with a planner (run), "
                    "many scenarios into a results table (bench), summarise it (report), show or change the "
                    "settings (config), precompute learned predictions (predict), make the training data and the "
                    "network (dataset, train), compile the kernels once (warmup), check the "
                    "installation (doctor).",
        epilog="example: riskplan run --planner hybrid --solution out/   (riskplan COMMAND --help for more)")
    parser.add_argument("--version", action="version", version=f"riskplan {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0,
                        help="say more on stderr (-v: steps of the work, -vv: debug details)")
    parser.add_argument("-q", "--quiet", action="store_true", help="only errors on stderr (no progress)")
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


def _setup_logging(verbose: int, quiet: bool) -> None:
    """The ``riskplan`` logger on stderr: warnings by default, info with -v, debug with -vv, errors with -q."""
    import logging

    level = logging.ERROR if quiet else logging.DEBUG if verbose >= 2 else logging.INFO if verbose else logging.WARNING
    logger = logging.getLogger("riskplan")
    logger.setLevel(level)
    if not any(getattr(h, "_riskplan", False) for h in logger.handlers):
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("riskplan: %(message)s"))
        handler._riskplan = True
        logger.addHandler(handler)
    logger.propagate = False


def _terminate(signum, frame) -> None:
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    _setup_logging(args.verbose, args.quiet)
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

    code = 1
    try:
        code = main()
    except SystemExit as exc:  # argparse's usage errors and --help
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    except BrokenPipeError:  # output piped into e.g. `head`: stop quietly
        code = 0
    except BaseException:
        import traceback

        traceback.print_exc()
        code = 1
    finally:
        try:
            from riskplan.runtime import run_cleanups

            run_cleanups()
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(code)


if __name__ == "__main__":
    from riskplan.cli import entry as _entry  # the package's classes, not __main__'s copies

    _entry()
