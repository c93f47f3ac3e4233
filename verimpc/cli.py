"""The ``verimpc`` command line (argparse).  Sub-commands:

* ``verimpc check``  — run the executable checks of the paper's claims (proofs_checks).
* ``verimpc montecarlo multirotor`` / ``verimpc report multirotor`` — the Sec. 8.2 campaign.

The commands are the literal table :data:`COMMANDS`; their options and bodies are plain
functions in :mod:`verimpc.cli_commands`.  ``python -m verimpc`` runs the same :func:`main`.
The CLI prints; the library only logs: without ``--verbose`` the terminal shows warnings only
(no ``distributed.*`` INFO lines from the Dask path except one per worker start/stop).
"""

from __future__ import annotations

import argparse
import logging
from collections.abc import Callable, Sequence

from .cli_commands import (
    CHECK_HELP,
    MONTECARLO_HELP,
    REPORT_HELP,
    add_check_arguments,
    add_montecarlo_arguments,
    add_report_arguments,
    run_check,
    run_montecarlo,
    run_report,
)

__all__ = ["COMMANDS", "main", "build_parser"]

AddArguments = Callable[[argparse.ArgumentParser], None]
Run = Callable[[argparse.Namespace], int]

#: sub-command name -> (help text, add_arguments(parser), run(args) -> exit code)
COMMANDS: dict[str, tuple[str, AddArguments, Run]] = {
    "check": (CHECK_HELP, add_check_arguments, run_check),
    "montecarlo": (MONTECARLO_HELP, add_montecarlo_arguments, run_montecarlo),
    "report": (REPORT_HELP, add_report_arguments, run_report),
}

#: dask.distributed scheduler messages still shown without ``--verbose`` (one line per worker start/stop)
_WORKER_EVENTS = ("Register worker", "Remove worker")


class _QuietFilter(logging.Filter):
    """Pass warnings and errors, plus the scheduler's worker start/stop lines.

    The root logger's level does not filter records that propagate from loggers with their
    own level (``distributed`` sets ``INFO`` on import), so the CLI filters at its handler.
    """

    def filter(self, record: logging.LogRecord) -> bool:
        if record.levelno >= logging.WARNING:
            return True
        return record.name == "distributed.scheduler" and str(record.msg).startswith(_WORKER_EVENTS)


def _configure_logging(verbose: bool) -> None:
    """One stderr handler on the root logger: everything at INFO with ``verbose``, else quiet."""
    handler = logging.StreamHandler()
    handler.setFormatter(logging.Formatter("%(name)s: %(message)s"))
    if not verbose:
        handler.addFilter(_QuietFilter())
    logging.basicConfig(level=logging.INFO if verbose else logging.WARNING, handlers=[handler], force=True)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with one sub-parser per entry of :data:`COMMANDS`."""
    parser = argparse.ArgumentParser(
        prog="verimpc", description="verimpc: the checks of the paper's claims and the Sec. 8.2 campaign"
    )
    parser.add_argument(
        "-v", "--verbose", action="store_true", help="log progress (logging level INFO, dask.distributed included)"
    )
    sub = parser.add_subparsers(dest="command", required=True)
    for name, (help_text, add_arguments, _run) in COMMANDS.items():
        add_arguments(sub.add_parser(name, help=help_text, description=help_text))
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` (default ``sys.argv[1:]``), run the sub-command and return its exit code."""
    args = build_parser().parse_args(argv)
    _configure_logging(args.verbose)
    _help, _add_arguments, run = COMMANDS[args.command]
    return int(run(args) or 0)
