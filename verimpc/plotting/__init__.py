"""Plotting (matplotlib).  Every function takes ``ax=`` (a new figure's axes when ``None``),
returns the axes and never calls ``show()``.

The functions live in submodules (``scalar.py`` for Theorem 2, others added beside it, e.g.
``boat.py``); each submodule lists its public functions in a literal ``__all__``.  They are
re-exported here *lazily*: ``import verimpc.plotting`` imports neither matplotlib nor any
submodule; ``verimpc.plotting.plot_x`` imports only the submodule that defines ``plot_x``.
A submodule that fails to import is skipped with a warning (its functions are then missing),
so one broken plot never breaks the others.  Adding a submodule needs no change here.
"""

from __future__ import annotations

import ast
import importlib
import logging
import pkgutil
from pathlib import Path
from typing import Any

_logger = logging.getLogger("verimpc.plotting")
_INDEX: dict[str, str] | None = None


def _declared_names(path: Path) -> list[str] | None:
    """The literal ``__all__`` of a module file (None if absent or not a literal)."""
    try:
        tree = ast.parse(path.read_text())
    except (OSError, SyntaxError, ValueError):
        return None
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "__all__" for t in node.targets):
            try:
                value = ast.literal_eval(node.value)
            except ValueError:
                return None
            return [str(v) for v in value]
    return None


def _index() -> dict[str, str]:
    """``function name -> submodule`` for every submodule of the package."""
    global _INDEX
    if _INDEX is None:
        index: dict[str, str] = {}
        for info in sorted(pkgutil.iter_modules(__path__), key=lambda i: i.name):
            if info.name.startswith("_"):
                continue
            names = _declared_names(Path(__path__[0]) / f"{info.name}.py")
            if names is None:  # no literal __all__: import to find out (guarded)
                try:
                    names = list(getattr(importlib.import_module(f"{__name__}.{info.name}"), "__all__", ()))
                except Exception as exc:  # noqa: BLE001
                    _logger.warning("verimpc.plotting.%s could not be imported: %s", info.name, exc)
                    continue
            for name in names:
                index.setdefault(name, info.name)
        _INDEX = index
    return _INDEX


def __getattr__(name: str) -> Any:
    if name == "__all__":  # ``from verimpc.plotting import *``
        return sorted(_index()) + ["available"]
    module = _index().get(name)
    if module is None:
        raise AttributeError(f"module 'verimpc.plotting' has no attribute {name!r}")
    try:
        mod = importlib.import_module(f"{__name__}.{module}")
    except Exception as exc:  # noqa: BLE001
        _logger.warning("verimpc.plotting.%s could not be imported: %s", module, exc)
        raise AttributeError(
            f"verimpc.plotting.{name} is unavailable: importing "
            f"verimpc.plotting.{module} failed ({type(exc).__name__}: {exc})"
        ) from exc
    value = getattr(mod, name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_index()))


def available() -> dict[str, str]:
    """``{function name: submodule}`` of every re-exported plotting function."""
    return dict(_index())
