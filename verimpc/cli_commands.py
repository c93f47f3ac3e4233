"""Sub-commands of the ``verimpc`` CLI.  Each command is a factory returning
``(configure(parser), run(args) -> int)``, registered with :func:`verimpc.cli.register`.
Heavy imports happen inside ``run`` so ``verimpc --help`` stays fast."""

from __future__ import annotations

from .cli import register
