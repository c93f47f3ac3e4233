"""The ``verimpc`` command line (argparse).  Sub-commands:

* ``verimpc check``  — run the executable checks of the paper's claims (proofs_checks).
* ``verimpc montecarlo multirotor`` / ``verimpc report multirotor`` — the Sec. 8.2 campaign.

The CLI prints; the library only logs.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Callable, Sequence

__all__ = ["main", "build_parser", "register"]

#: name -> (configure(subparser), run(args) -> exit code)
_COMMANDS: dict[str, tuple[Callable[[argparse.ArgumentParser], None], Callable[[argparse.Namespace], int]]] = {}


def register(name: str, help_text: str):
    """Decorator used by command modules: ``@register("check", "...")`` on a pair
    ``(configure, run)`` returned by the decorated factory."""

    def deco(factory):
        configure, run = factory()
        _COMMANDS[name] = (help_text, configure, run)
        return factory

    return deco


def _load_commands() -> None:
    # each module registers its sub-commands on import
    from . import cli_commands  # noqa: F401, PLC0415


def build_parser() -> argparse.ArgumentParser:
    _load_commands()
    parser = argparse.ArgumentParser(prog="verimpc", description=__doc__.splitlines()[0])
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress (logging level INFO)")
    sub = parser.add_subparsers(dest="command", required=True)
    for name, (help_text, configure, _run) in sorted(_COMMANDS.items()):
        sp = sub.add_parser(name, help=help_text, description=help_text)
        configure(sp)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="%(name)s: %(message)s")
    _help, _configure, run = _COMMANDS[args.command]
    return int(run(args) or 0)


if __name__ == "__main__":  # pragma: no cover
    # run the registered copy of this module (commands register into verimpc.cli, not __main__)
    from verimpc.cli import main as _main

    sys.exit(_main())
