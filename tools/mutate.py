"""Mutation testing of verimpc's core math with mutmut (``make mutate``).

Why mutmut (3.x) and not cosmic-ray: mutmut compiles every mutant of a module into one
trampolined copy of the source and switches between them with an environment
variable inside a *forked* worker, so a mutant costs only the tests that reach the
mutated function (mutmut records test -> function coverage in a first "stats" run).
cosmic-ray rewrites the module on disk and starts the test command afresh for each
mutant, paying the ~3 s import of numpy/scipy/casadi/cvxpy every time, which for the
few thousand mutants of the core modules would not fit in two hours on two cores.

Each *module group* below (``boxes``, ``gp``, ``scalar``, ...) runs in its own scratch
project ``build/mutate/<group>/`` (symlinks to ``verimpc``, ``proofs_checks``, ``tests``
and ``pyproject.toml`` plus a generated ``setup.cfg`` with the ``[mutmut]`` section),
mutating only that group's files and running only that group's targeted tests, so
groups never share (or invalidate) each other's results.  Results are cached by
mutmut: a second run only re-tests what changed; ``--fresh`` starts over.

Usage::

    make mutate                                  # every group, one after the other
    make mutate MODULES="boxes reach"            # selected groups
    python tools/mutate.py boxes                 # the same without make
    python tools/mutate.py --report boxes        # re-print the last results only
    python tools/mutate.py --list                # the groups, their files and tests

Output: per group the kill rate (killed / (total - equivalent)), the surviving mutants
with their diffs (also written to ``build/mutate/<group>/survivors.txt``) and a final
table of all groups.  Adding a test file to a group's list keeps the cached verdicts (killed stays killed; the
survivors of the functions the new tests reach are re-tested); any other change of the
selection makes mutmut start the group over.  Mutants listed in ``tools/equivalent_mutants.txt`` (one
``name  # reason`` per line) are reported as equivalent and leave the denominator; a
reason that starts with "out of reach" marks a mutant no test can kill for a practical
reason (it stays in the rate, counted as not killed, but is not listed as a gap); entries
that no longer match a surviving mutant are reported as stale.

String mutations are disabled: they only alter log/exception messages here (the
status strings of results are compared by the tests, but a mutated status string is
indistinguishable from a renamed one).  So are argument removals (``f(a, b)`` ->
``f(None, b)`` / ``f(b)``): on numeric code they almost always raise, so any test that
runs the line kills them, and they would double the run time.  The kill rate therefore
measures the mutations of the math: operators and comparisons, numbers, booleans,
``and``/``or``, ternary branches and assignments (``x = ...`` -> ``x = None``).
Hypothesis runs with its derandomized CI profile so that a verdict is reproducible.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BUILD = ROOT / "build" / "mutate"
EQUIVALENTS = ROOT / "tools" / "equivalent_mutants.txt"


@dataclass(frozen=True)
class Group:
    """A set of source files mutated together and the tests that judge them."""

    files: tuple[str, ...]
    tests: tuple[str, ...]
    select: tuple[str, ...] = ()  # extra pytest selection arguments (``-k``, ``-m``)
    timeout_multiplier: float = 3.0  # a mutant is a timeout (killed) past 2 x this x (test time + 1 s) of CPU


# the hypothesis soundness properties of the case-study models take ~25 s per run (and a
# mutant that slows the tube down times out only after several times that)
SLOW_REACH = ("-k", "not test_soundness_property and not test_numpy_tube_equals_casadi_function")

# file globs (relative to the repository root) -> targeted test files
GROUPS: dict[str, Group] = {
    "boxes": Group(
        ("verimpc/boxes.py",), ("tests/test_boxes.py", "tests/test_power_core.py", "tests/test_power_bad_input.py")
    ),
    "decomposition": Group(
        ("verimpc/decomposition.py",),
        ("tests/test_decomposition.py", "tests/test_auto_rules.py", "tests/test_power_decomposition.py"),
    ),
    "system": Group(
        ("verimpc/system.py",),
        ("tests/test_reach.py", "tests/test_power_core.py", "tests/test_power_bad_input.py"),
        SLOW_REACH,
    ),
    "reach": Group(
        ("verimpc/reach.py",),
        ("tests/test_reach.py", "tests/test_power_core.py", "tests/test_power_certificate.py"),
        SLOW_REACH,
    ),
    "gp": Group(
        # the math of the GP bounds; hyperparameters.py wraps scikit-learn's optimiser and
        # parametric.py (the CasADi table bounds) is being removed
        (
            "verimpc/gp/posterior.py",
            "verimpc/gp/confidence.py",
            "verimpc/gp/smoothness.py",
            "verimpc/gp/cells.py",
            "verimpc/gp/intervals.py",
            "verimpc/gp/tabulated.py",
            "verimpc/gp/disturbance.py",
            "verimpc/gp/bounds.py",
        ),
        (
            "tests/test_gp_posterior.py",
            "tests/test_gp_bounds.py",
            "tests/test_gp_disturbance.py",
            "tests/test_gp_tabulated.py",
            "tests/test_power_gp.py",
            "tests/test_power_gp_api.py",
            "tests/test_power_gp_api2.py",
            "tests/test_power_gp_api3.py",
            "tests/test_power_bad_input.py",
            "tests/test_power_bad_input_api.py",
        ),
    ),
    "certificate": Group(
        ("verimpc/mpc/certificate.py",),
        ("tests/test_mpc.py", "tests/test_power_certificate.py"),
        ("-k", "not test_mpc_runs_unchanged_on_the_automatic_decomposition and not test_warm_start"),
    ),
    # algorithm1.py and strategies.py are left out: nearly every function there is reached
    # only through closed-loop MPC runs (10-50 s per mutant), which does not fit two hours
    "algorithms": Group(
        ("verimpc/algorithms/safety.py", "verimpc/algorithms/plant.py"),
        (
            "tests/test_safety_controllers.py",
            "tests/test_power_algorithms.py",
            "tests/test_power_algorithms_tail.py",
            "tests/test_power_bad_input_api.py",
        ),
        # closed-loop runs and the long trajectory properties would cost every surviving mutant that long
        (
            "-k",
            "not test_random_rivers_stay_safe and not test_boat_run_reaches_the_goal_after_exploring "
            "and not trajectories_stay_in_the_verified_tube and not test_algorithm1 and not test_audit "
            "and not test_run_ and not test_an_explore_plan",
        ),
    ),
    # many scalar mutants make the branch and bound run to its pass limit: a shorter timeout
    "scalar": Group(
        ("verimpc/scalar.py",),
        (
            "tests/test_scalar.py",
            "tests/test_power_scalar.py",
            "tests/test_power_scalar_api.py",
            "tests/test_power_bad_input.py",
            "tests/test_power_bad_input_api.py",
        ),
        timeout_multiplier=1.5,
    ),
    "auto": Group(
        ("verimpc/auto/*.py",),
        (
            "tests/test_auto_rules.py",
            "tests/test_auto_models.py",
            "tests/test_auto_property.py",
            "tests/test_power_decomposition.py",
            "tests/test_power_bad_input.py",
            "tests/test_power_auto.py",
        ),
        ("-k", "not test_random_systems_condition_one_and_soundness"),
    ),
    "proofs_checks": Group(
        # the checks' math and statistics; runner/registry format and dispatch, optimism and
        # theorem1_ref10 wrap campaigns and runs
        (
            "proofs_checks/order.py",
            "proofs_checks/monotonicity.py",
            "proofs_checks/soundness.py",
            "proofs_checks/theorem1.py",
            "proofs_checks/theorem2.py",
            "proofs_checks/result.py",
        ),
        ("tests/test_proofs_checks.py", "tests/test_power_proofs_checks.py"),
        ("-k", "not test_cli_check_command and not test_cli_exit_code"),
    ),
}

DISABLED_MUTATIONS = (
    "string.wrap",
    "string.lower",
    "string.upper",
    "string.method.swap",
    "argument.removal",
    "argument.keyword",
)


def _setup_cfg(group: Group) -> str:
    tests = [t for t in group.tests if (ROOT / t).exists()]
    lines = [
        "[mutmut]",
        "source_paths =",
        "    verimpc",
        "    proofs_checks",
        "only_mutate =",
        *(f"    {f}" for f in group.files),
        "pytest_add_cli_args_test_selection =",
        *(f"    {t}" for t in tests),
        *(f"    {a}" for a in group.select),
        "pytest_add_cli_args =",
        "    -p",
        "    no:cacheprovider",
        "    -p",
        "    no:randomly",
        "disable_mutation_types =",
        *(f"    {m}" for m in DISABLED_MUTATIONS),
        f"timeout_multiplier = {group.timeout_multiplier}",
        "timeout_constant = 1.0",
        "use_git_change_detection = False",
        "",
    ]
    return "\n".join(lines)


def _prepare(name: str, fresh: bool) -> Path:
    work = BUILD / name
    if fresh and work.exists():
        subprocess.run(["rm", "-rf", str(work)], check=True)
    work.mkdir(parents=True, exist_ok=True)
    for entry in ("verimpc", "proofs_checks", "tests", "pyproject.toml"):
        link = work / entry
        if not link.exists():
            link.symlink_to(ROOT / entry)
    cfg = _setup_cfg(GROUPS[name])
    path = work / "setup.cfg"
    if not path.exists() or path.read_text() != cfg:
        added = _added_test_files(path.read_text(), cfg) if path.exists() else None
        path.write_text(cfg)
        if added:
            _keep_results_for_added_tests(work, added)
    return work


def _selection(cfg: str) -> list[str]:
    lines = cfg.splitlines()
    start = lines.index("pytest_add_cli_args_test_selection =") + 1
    out = []
    for line in lines[start:]:
        if not line.startswith("    "):
            break
        out.append(line.strip())
    return out


def _added_test_files(old: str, new: str) -> list[str] | None:
    """The test files added to the selection when that is the ONLY change of setup.cfg."""
    try:
        old_sel, new_sel = _selection(old), _selection(new)
    except ValueError:
        return None
    rest_old = old.replace("\n".join(f"    {a}" for a in old_sel), "")
    rest_new = new.replace("\n".join(f"    {a}" for a in new_sel), "")
    added = [a for a in new_sel if a not in old_sel]
    if rest_old != rest_new or [a for a in new_sel if a in old_sel] != old_sel or not added:
        return None
    if not all(a.startswith("tests/") and a.endswith(".py") for a in added):
        return None
    return added


def _keep_results_for_added_tests(work: Path, added: list[str]) -> None:
    """Test files were added to a group's selection (nothing else changed): keep the cached
    verdicts instead of letting mutmut discard them all.

    mutmut resets every result when the selection changes, because in general a changed
    selection can turn a kill into a survivor.  ADDING test files cannot: every previously
    killing test still runs.  So the stored selection fingerprint is updated to the new one;
    mutmut then treats the added files' tests as new tests, collects their coverage and
    re-tests the survivors (and untested mutants) of the functions they reach -- exactly
    what it does for a new test in an already selected file."""
    import json

    stats = work / "mutants" / "mutmut-stats.json"
    if not stats.exists():
        return
    code = "from mutmut.configuration import config\nprint(config().config_fingerprint()['test_selection'])"
    proc = subprocess.run([sys.executable, "-c", code], cwd=work, env=_env(), text=True, capture_output=True)
    fp = proc.stdout.strip().splitlines()[-1] if proc.returncode == 0 and proc.stdout.strip() else ""
    if not re.fullmatch(r"[0-9a-f]{12}", fp):
        print(f"could not read the new selection fingerprint; mutmut will re-run everything: {proc.stderr[-500:]}")
        return
    data = json.loads(stats.read_text())
    data.setdefault("config_fingerprint", {})["test_selection"] = fp
    stats.write_text(json.dumps(data, indent=4))
    print(f"  test files added to the selection ({', '.join(added)}): cached verdicts kept, survivors re-tested")


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)  # mutmut puts the mutated copy first on sys.path itself
    env.update(CI="true", HYPOTHESIS_PROFILE="ci", OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
    return env


def _mutmut(work: Path, *args: str, capture: bool = False) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "mutmut", *args]
    return subprocess.run(cmd, cwd=work, env=_env(), text=True, capture_output=capture)


def _equivalents() -> dict[str, str]:
    out: dict[str, str] = {}
    if EQUIVALENTS.exists():
        for line in EQUIVALENTS.read_text().splitlines():
            line = line.strip()
            if not line or line.startswith("#"):
                continue
            name, _, reason = line.partition("#")
            out[name.strip()] = reason.strip()
    return out


_RESULT = re.compile(r"^\s*(\S+): (.+)$")


def _results(work: Path) -> dict[str, str]:
    proc = _mutmut(work, "results", "--all", "true", capture=True)
    res: dict[str, str] = {}
    for line in proc.stdout.splitlines():
        m = _RESULT.match(line)
        if m and "__mutmut_" in m.group(1):
            res[m.group(1)] = m.group(2).strip()
    return res


def _diffs(work: Path, names: list[str]) -> str:
    if not names:
        return ""
    code = (
        "import sys\nfrom mutmut.__main__ import cli\n"
        "for n in sys.argv[1:]:\n"
        "    try:\n        cli(['show', n], standalone_mode=False)\n"
        "    except Exception as e:\n        print('# ' + n + ': diff unavailable (' + repr(e) + ')')\n"
    )
    proc = subprocess.run([sys.executable, "-c", code, *names], cwd=work, env=_env(), text=True, capture_output=True)
    return proc.stdout


def report(name: str, equivalent: dict[str, str], out=sys.stdout) -> dict[str, int]:
    work = BUILD / name
    res = _results(work)
    counts = {
        "total": len(res),
        "killed": 0,
        "survived": 0,
        "equivalent": 0,
        "out of reach": 0,
        "timeout": 0,
        "no tests": 0,
        "other": 0,
    }
    survivors: list[str] = []
    for mutant, status in sorted(res.items()):
        if status == "killed":
            counts["killed"] += 1
        elif status == "timeout":
            counts["timeout"] += 1  # a mutant that hangs the tests is detected: counted as killed
        elif mutant in equivalent and equivalent[mutant].startswith("out of reach"):
            counts["out of reach"] += 1  # listed with its reason, but not killed: it stays in the rate
        elif mutant in equivalent:
            counts["equivalent"] += 1
        elif status in ("survived", "no tests"):
            counts["survived" if status == "survived" else "no tests"] += 1
            survivors.append(mutant)
        else:
            counts["other"] += 1
            survivors.append(mutant)
    denom = counts["total"] - counts["equivalent"]
    rate = 100.0 * (counts["killed"] + counts["timeout"]) / denom if denom else 100.0
    counts["rate_x10"] = round(rate * 10)
    mine = [m for m in equivalent if m.startswith(_prefixes(name))]
    stale = [m for m in mine if res.get(m) not in (None, "survived", "no tests")]
    diff_text = _diffs(work, survivors)
    (work / "survivors.txt").write_text(diff_text)
    print(f"\n=== {name}: kill rate {rate:.1f}% ({counts['killed'] + counts['timeout']} killed", file=out, end="")
    print(
        f" of {denom}; {counts['timeout']} by timeout), {counts['survived']} survived, "
        f"{counts['no tests']} not reached by a test, {counts['equivalent']} equivalent, "
        f"{counts['out of reach']} listed as out of reach, {counts['other']} other",
        file=out,
    )
    for mutant in survivors:
        print(f"  survived: {mutant} ({res[mutant]})", file=out)
    for mutant in stale:
        print(f"  stale equivalent entry (now {res[mutant]}): {mutant}", file=out)
    print(f"  diffs of the survivors: {work / 'survivors.txt'}", file=out)
    return counts


def _prefixes(name: str) -> tuple[str, ...]:
    out = []
    for f in GROUPS[name].files:
        mod = f.removesuffix(".py").replace("/", ".").replace("*", "")
        out.append(mod)
    return tuple(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("groups", nargs="*", help=f"module groups (default: all of {', '.join(GROUPS)})")
    ap.add_argument("--fresh", action="store_true", help="discard cached results of the groups first")
    ap.add_argument("--report", action="store_true", help="only print the last results")
    ap.add_argument("--list", action="store_true", help="list the groups, their files and tests")
    ap.add_argument("--max-children", type=int, default=2, help="parallel mutant workers (default 2)")
    ap.add_argument(
        "--only",
        action="append",
        default=[],
        metavar="GLOB",
        help="run only the mutants whose names match (e.g. 'verimpc.scalar.x*_Search*'); repeatable",
    )
    args = ap.parse_args(argv)
    names = args.groups or list(GROUPS)
    unknown = [n for n in names if n not in GROUPS]
    if unknown:
        ap.error(f"unknown group(s) {unknown}; choose from {list(GROUPS)}")
    if args.list:
        for n in names:
            print(f"{n}: files {' '.join(GROUPS[n].files)}; tests {' '.join(GROUPS[n].tests)}")
        return 0
    equivalent = _equivalents()
    summary: dict[str, tuple[dict[str, int], float]] = {}
    for n in names:
        t0 = time.perf_counter()
        if not args.report:
            work = _prepare(n, args.fresh)
            print(f"\n##### mutmut run: {n} ({' '.join(GROUPS[n].files)})", flush=True)
            with open(work / "mutmut.log", "w") as log:
                proc = subprocess.run(
                    [sys.executable, "-m", "mutmut", "run", "--max-children", str(args.max_children), *args.only],
                    cwd=work,
                    env=_env(),
                    text=True,
                    stdout=log,
                    stderr=subprocess.STDOUT,
                )
            if proc.returncode != 0:
                print((work / "mutmut.log").read_text()[-3000:], file=sys.stderr)
                print(f"mutmut run failed for {n} (exit {proc.returncode}); see {work / 'mutmut.log'}", file=sys.stderr)
                return proc.returncode
        summary[n] = (report(n, equivalent), time.perf_counter() - t0)
    print("\n group           mutants  killed  survived  equivalent  kill rate   time")
    for n, (c, dt) in summary.items():
        killed = c["killed"] + c["timeout"]
        surv = c["survived"] + c["no tests"] + c["other"] + c["out of reach"]
        print(
            f" {n:<15} {c['total']:>7}  {killed:>6}  {surv:>8}  {c['equivalent']:>10}  "
            f"{c['rate_x10'] / 10:>8.1f}%  {dt:>5.0f}s"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
