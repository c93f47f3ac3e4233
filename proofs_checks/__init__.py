"""Executable checks of the paper's claims (one module per claim).

Each check is a function returning a :class:`CheckResult`; the implementation under test is
an argument (default: the real library), so a check can be fed a broken implementation and
must then fail.  :data:`REGISTRY` lists the checks; :func:`run_checks` runs them and
``verimpc check`` prints the table and writes ``results/checks.{json,md}``.

:func:`check_system` runs the checks that apply to a user's own system or problem
(``verimpc check --system MODULE:FACTORY [--domain FILE.toml]``) on a
:class:`SamplingDomain`; a failing property reports its shrunk counterexample, which
:func:`replay` re-evaluates.

This package imports the library; the library never imports it.
"""

from .check_system import SYSTEM_CHECKS, check_system, load_object, system_check_names
from .counterexample import replay
from .domain import SamplingDomain, default_domain, load_domain
from .registry import REGISTRY, CheckSpec, get, names
from .result import STATUSES, CheckResult, clopper_pearson, mean_ci
from .runner import exit_code, format_markdown, format_table, run_check, run_checks, write_results

__all__ = [
    "CheckResult",
    "CheckSpec",
    "REGISTRY",
    "STATUSES",
    "clopper_pearson",
    "mean_ci",
    "get",
    "names",
    "run_check",
    "run_checks",
    "exit_code",
    "format_table",
    "format_markdown",
    "write_results",
    "check_system",
    "SYSTEM_CHECKS",
    "system_check_names",
    "load_object",
    "SamplingDomain",
    "default_domain",
    "load_domain",
    "replay",
]
