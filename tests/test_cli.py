"""The command line: the literal command table, ``python -m verimpc``, and the quiet logging."""

from __future__ import annotations

import argparse
import ast
import logging
import subprocess
import sys
from pathlib import Path

import pytest

import verimpc.cli_commands
from verimpc import cli


@pytest.fixture
def restore_logging():
    root = logging.getLogger()
    handlers, level = root.handlers[:], root.level
    yield
    root.handlers[:] = handlers
    root.setLevel(level)


def test_python_dash_m_verimpc_lists_the_commands():
    proc = subprocess.run(
        [sys.executable, "-m", "verimpc", "--help"], capture_output=True, text=True, timeout=120, check=False
    )
    assert proc.returncode == 0, proc.stderr
    for name in cli.COMMANDS:
        assert name in proc.stdout


def test_every_command_has_a_parser_and_a_runner():
    parser = cli.build_parser()
    assert set(cli.COMMANDS) == {"check", "montecarlo", "report"}
    for help_text, add_arguments, run in cli.COMMANDS.values():
        assert help_text and callable(add_arguments) and callable(run)
        assert add_arguments.__module__ == run.__module__ == "verimpc.cli_commands"
    assert parser.parse_args(["check", "--quick"]).command == "check"
    with pytest.raises(SystemExit):
        parser.parse_args(["no-such-command"])


def test_cli_commands_does_not_import_cli():
    """The table in cli.py points at cli_commands; nothing points back (no cycle)."""
    tree = ast.parse(Path(verimpc.cli_commands.__file__).read_text())
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            imported.add(("." * node.level) + (node.module or ""))
        elif isinstance(node, ast.Import):
            imported.update(a.name for a in node.names)
    assert not {m for m in imported if m in (".cli", "verimpc.cli") or m.startswith("verimpc.cli.")}


@pytest.mark.usefixtures("restore_logging")
@pytest.mark.parametrize("verbose", [False, True])
def test_dask_info_logs_are_quiet_unless_verbose(verbose, capsys):
    cli._configure_logging(verbose)
    dist = logging.getLogger("distributed.scheduler")
    old = dist.level
    dist.setLevel(logging.INFO)  # what dask.distributed does on import
    try:
        dist.info("State start")
        logging.getLogger("distributed.core").info("Starting established connection to %s", "tcp://x")
        dist.info("Register worker addr: %s name: %s", "tcp://w", 0)
        dist.info("Remove worker addr: %s name: %s", "tcp://w", 0)
        dist.warning("worker lost")
        logging.getLogger("verimpc.experiments").info("campaign progress")
    finally:
        dist.setLevel(old)
    err = capsys.readouterr().err
    assert "Register worker" in err and "Remove worker" in err and "worker lost" in err
    for chatty in ("State start", "Starting established connection", "campaign progress"):
        assert (chatty in err) == verbose


def test_the_cli_reference_page_lists_every_option():
    """docs/reference/cli.md shows the --help of every command; an option added to a parser
    without the page being regenerated fails here."""
    page = (Path(__file__).resolve().parents[1] / "docs" / "reference" / "cli.md").read_text()
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, sp in sub.choices.items():
        assert f"## verimpc {name}" in page
        for action in sp._actions:
            for opt in action.option_strings:
                assert opt in page, f"{opt} of 'verimpc {name}' is missing from docs/reference/cli.md"


def test_montecarlo_refuses_a_bad_iteration_budget_or_one_its_solver_cannot_keep(tmp_path, capsys, restore_logging):
    """``--step-iterations``: not positive, or with a solver that has no Ipopt monitor (the
    authors' SQP stand-in), is an argument error (exit 2, one line), before any run."""
    common = ["montecarlo", "multirotor", "--seeds", "501", "--strategies", "Pessimism", "--no-progress"]
    assert cli.main([*common, "--out", str(tmp_path / "a"), "--step-iterations", "0"]) == 2
    assert "--step-iterations must be a positive integer" in capsys.readouterr().err
    args = [*common, "--out", str(tmp_path / "b"), "--step-iterations", "5", "--variant", "solver=authors"]
    assert cli.main(args) == 2
    assert "step_iterations needs Ipopt with the iteration monitor" in capsys.readouterr().err
    assert not (tmp_path / "a" / "runs.jsonl").exists() and not (tmp_path / "b" / "runs.jsonl").exists()
