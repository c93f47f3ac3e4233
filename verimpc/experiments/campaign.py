"""The planar-multirotor Monte Carlo campaign of Sec. 8.2 (Table 1, Fig. 4), resumable.

A campaign is the set of *tasks* ``(seed, strategy)``: one closed-loop run of one strategy
(:data:`verimpc.algorithms.STRATEGIES`) on the wind field of one seed
(:func:`verimpc.models.multirotor_scenario.multirotor_problem`).  Every finished task is
one JSON line of ``out/runs.jsonl`` (:meth:`StrategyRun.to_record` plus ``config``,
``code`` and ``family``), written by the *calling* process (workers only return records),
flushed and ``fsync``-ed.

Resuming
--------
A line counts once its terminating newline is on disk.  When a campaign starts it drops a
truncated last line (a kill in the middle of a write) and skips every task that already
has a line, so a campaign can be killed at any moment and re-run: nothing is lost (a task
killed before its line was written is simply run again), nothing is duplicated, and the
numbers are the same (a run is deterministic for a given seed and configuration, whatever
process runs it and whatever it ran before).  The file is in completion order; nothing
downstream depends on that order.

Configuration
-------------
``out/config.json`` records everything that changes the numbers of a run (the problem
factory and its options, ``max_steps``, the effective MPC options, ``verify``, the
integration samples, the :class:`~verimpc.experiments.Variant`) together with the
definitions of the strategies; its hash is stored in every line, and so is the variant's
name (``variant``).  Adding seeds or strategies to an existing campaign is allowed; running a
different configuration (another variant included) into the same directory raises
:class:`ConfigMismatchError`, and so does a directory holding a record of another variant.

Variants
--------
``variant`` (:mod:`verimpc.experiments.variants`) switches ingredients of the closed loop to
the authors'.  Under ``failure=authors`` a task is one *script group* of one seed (the
authors' three strategies run in lockstep): every strategy of a group touched by
``strategies`` is run and the group's records are written together, cut by
:func:`~verimpc.experiments.variants.apply_script_break`.  :func:`campaign_dir` is the
default directory of a variant (``results/multirotor/`` for ``ours``,
``results/multirotor/<name>/`` otherwise).  A
fingerprint of the library source is recorded as well (``code`` in every line); a campaign
resumed after the library changed logs a warning and the report lists the code versions.

Backends
--------
* ``workers == 1``: the tasks run one after the other in the calling process;
* ``backend="loky"`` (``workers > 1``): ``joblib.Parallel(backend="loky",
  return_as="generator_unordered")``;
* ``backend="dask"``: the same tasks on a ``dask.distributed`` cluster: a
  ``LocalCluster(n_workers=workers, threads_per_worker=1)`` when ``address`` is None, else
  the running cluster at ``address`` (its workers need ``verimpc`` importable).

Every worker process (thread, on a multi-threaded dask worker) keeps one
:class:`~verimpc.algorithms.CostAwareController` per configuration, so the CasADi/Ipopt
NLPs are built once per process.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import hashlib
import importlib
import json
import logging
import math
import os
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

from ..algorithms.strategies import STRATEGIES, CostAwareController, run_strategy
from ..mpc.options import MPCOptions
from ..mpc.reach_mpc import step_iteration_budget
from .variants import Variant, apply_script_break, expand_to_groups, parse_variant

__all__ = [
    "multirotor_campaign",
    "campaign_dir",
    "run_group_task",
    "load_runs",
    "parse_seeds",
    "parse_strategies",
    "record_content",
    "campaign_settings",
    "run_task",
    "solve_record",
    "code_fingerprint",
    "CampaignError",
    "ConfigMismatchError",
    "RUNS_FILE",
    "CONFIG_FILE",
    "TIMING_KEYS",
    "DEFAULT_OUT",
]

log = logging.getLogger("verimpc.experiments")

RUNS_FILE = "runs.jsonl"
CONFIG_FILE = "config.json"
LOCK_FILE = ".campaign.lock"
DEFAULT_OUT = "results/multirotor/"
#: Seed of the template problem the per-process controllers are built from (the NLPs take
#: the wind and the GP data as parameters, so any seed of the family gives the same NLP).
TEMPLATE_SEED = 501
#: Record fields that are measurements of this machine, not results (ignored when two
#: campaigns are compared).
TIMING_KEYS = ("solve_time_median", "solve_time_max", "solve_times", "wall_time")
_FORMAT = 1
_DEFAULT_FACTORY = "verimpc.models.multirotor_scenario:multirotor_problem"


class CampaignError(RuntimeError):
    """Some tasks raised (a bug, not a solver failure); the other tasks were recorded."""

    def __init__(self, message: str, errors: Sequence[dict]) -> None:
        super().__init__(message)
        self.errors = list(errors)


class ConfigMismatchError(ValueError):
    """The output directory holds results of a different configuration."""


# ---------------------------------------------------------------------------- parsing
def parse_seeds(spec: Any) -> list[int]:
    """Seeds from ``"501-600"``, ``"501,503,510-512"``, an int or a sequence of ints.

    Returns the seeds in the given order without duplicates; raises ``ValueError`` for an
    empty, non-positive or malformed specification.
    """
    if isinstance(spec, bool):
        raise TypeError("seeds must be an int, a string like '501-600' or a sequence of ints")
    if isinstance(spec, (int,)) or (hasattr(spec, "__index__") and not isinstance(spec, str)):
        items: list[int] = [int(spec)]
    elif isinstance(spec, str):
        items = []
        for part in spec.replace(" ", "").split(","):
            if not part:
                continue
            if "-" in part[1:]:
                a, b = part.split("-", 1) if not part.startswith("-") else (part, "")
                try:
                    lo, hi = int(a), int(b)
                except ValueError:
                    raise ValueError(f"seeds: cannot parse range {part!r} (expected e.g. '501-600')") from None
                if hi < lo:
                    raise ValueError(f"seeds: empty range {part!r}")
                items.extend(range(lo, hi + 1))
            else:
                try:
                    items.append(int(part))
                except ValueError:
                    raise ValueError(f"seeds: cannot parse {part!r} (expected an integer or a range a-b)") from None
    else:
        try:
            items = [int(s) for s in spec]
        except (TypeError, ValueError):
            raise TypeError("seeds must be an int, a string like '501-600' or a sequence of ints") from None
        for s in spec:
            if isinstance(s, bool) or (isinstance(s, float) and not float(s).is_integer()):
                raise TypeError(f"seeds must be integers, got {s!r}")
    out: list[int] = []
    for s in items:
        if s <= 0:
            raise ValueError(f"seeds must be positive integers (MATLAB rng(seed)), got {s}")
        if s not in out:
            out.append(s)
    if not out:
        raise ValueError("seeds: no seed given")
    return out


def parse_strategies(spec: Any) -> list[str]:
    """Strategy names from ``"all"``, ``"Pessimism,Opt2"`` or a sequence of names (in the
    order of :data:`STRATEGIES` for ``"all"``, else as given, without duplicates)."""
    if isinstance(spec, str):
        names = list(STRATEGIES) if spec.strip().lower() == "all" else [s.strip() for s in spec.split(",") if s.strip()]
    else:
        try:
            names = [str(s) for s in spec]
        except TypeError:
            raise TypeError("strategies must be 'all', a comma-separated string or a sequence of names") from None
    unknown = [s for s in names if s not in STRATEGIES]
    if unknown:
        raise ValueError(f"unknown strategy name(s) {unknown}; known: {', '.join(STRATEGIES)} (or 'all')")
    out = list(dict.fromkeys(names))
    if not out:
        raise ValueError("strategies: no strategy given")
    return out


# ---------------------------------------------------------------------------- configuration
def _factory_name(factory: Callable[..., Any]) -> str:
    module = getattr(factory, "__module__", None)
    qual = getattr(factory, "__qualname__", None)
    if not module or not qual or "<" in qual:
        raise TypeError("problem_factory must be a module-level function (it names the configuration)")
    return f"{module}:{qual}"


def _resolve_factory(name: str) -> Callable[..., Any]:
    module, _, qual = name.partition(":")
    obj: Any = importlib.import_module(module)
    for part in qual.split("."):
        obj = getattr(obj, part)
    return obj


def _jsonable_options(value: Any, label: str) -> Any:
    try:
        return json.loads(json.dumps(value, sort_keys=True))
    except (TypeError, ValueError):
        raise TypeError(f"{label} must be JSON-serialisable (numbers, strings, lists, dicts)") from None


def campaign_dir(variant: Any = "ours", root: Any = DEFAULT_OUT) -> Path:
    """The default directory of a variant's campaign: ``root`` for ``ours``, else
    ``root/<variant name>``."""
    v = parse_variant(variant)
    return Path(root) if v.name == "ours" else Path(root) / v.name


def campaign_settings(
    *,
    max_steps: int | None = None,
    mpc_options: dict | None = None,
    problem_factory: Callable[..., Any] | None = None,
    problem_options: dict | None = None,
    verify: bool = True,
    samples_per_step: int = 11,
    variant: Any = "ours",
    step_iterations: int | None = None,
) -> dict:
    """The configuration that determines the numbers of a run (see the module docstring).

    ``max_steps`` None resolves to the problem's own limit and ``mpc_options`` are merged
    into :attr:`CostAwareController.DEFAULT_MPC` (and then the variant's MPC options), so
    equivalent calls give equal settings.  ``variant``: a :class:`Variant` or a name
    accepted by :func:`~verimpc.experiments.variants.parse_variant`.  ``step_iterations``:
    the deterministic real-time mode of every run (:func:`run_strategy`; Ipopt iterations
    per control period), recorded in the settings only when given, so the settings (and
    the config hash) of a campaign without it are those of before.
    """
    v = parse_variant(variant)
    v.check_available()
    if mpc_options is not None and not isinstance(mpc_options, dict):
        raise TypeError("mpc_options must be a dict or None")
    if problem_options is not None and not isinstance(problem_options, dict):
        raise TypeError("problem_options must be a dict or None")
    factory_name = _DEFAULT_FACTORY if problem_factory is None else _factory_name(problem_factory)
    factory = _resolve_factory(factory_name) if problem_factory is None else problem_factory
    options = _jsonable_options(dict(problem_options or {}), "problem_options")
    template = factory(TEMPLATE_SEED, **options)
    if max_steps is None:
        max_steps = int(template.max_steps)
    if isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1:
        raise ValueError(f"max_steps must be a positive integer or None, got {max_steps!r}")
    if isinstance(samples_per_step, bool) or not isinstance(samples_per_step, int) or samples_per_step < 2:
        raise ValueError(f"samples_per_step must be an integer >= 2, got {samples_per_step!r}")
    merged = _jsonable_options(
        {**CostAwareController.DEFAULT_MPC, **(mpc_options or {}), **v.mpc_options()}, "mpc_options"
    )
    settings = {
        "family": "multirotor",
        "problem": {"factory": factory_name, "options": options},
        "max_steps": int(max_steps),
        "mpc_options": merged,
        "verify": bool(verify),
        "samples_per_step": int(samples_per_step),
        "variant": v.to_dict(),
    }
    if step_iterations is not None:
        settings["step_iterations"] = step_iteration_budget(step_iterations, None, MPCOptions.from_any(merged))
    return settings


def _hash(obj: Any) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, separators=(",", ":")).encode()).hexdigest()[:12]


def _strategy_definition(name: str) -> dict:
    s = STRATEGIES[name]
    return {"kind": s.kind, "beta_min": s.beta_min, "beta_max": s.beta_max, "min_probability": s.min_probability}


_FINGERPRINT: list[str] = []


def code_fingerprint() -> str:
    """SHA-256 (12 hex digits) of the library source that determines a run's numbers
    (every ``verimpc/**/*.py`` except ``experiments/``, ``plotting/`` and the CLI), computed
    once per process."""
    if not _FINGERPRINT:
        root = Path(__file__).resolve().parents[1]
        digest = hashlib.sha256()
        for path in sorted(root.rglob("*.py")):
            rel = path.relative_to(root).as_posix()
            if rel.startswith(("experiments/", "plotting/")) or rel.startswith("cli"):
                continue
            digest.update(rel.encode())
            digest.update(b"\0")
            digest.update(path.read_bytes())
            digest.update(b"\0")
        _FINGERPRINT.append(digest.hexdigest()[:12])
    return _FINGERPRINT[0]


# ---------------------------------------------------------------------------- the task
_LOCAL = threading.local()


def _controller(settings: dict, factory: Callable[..., Any]) -> CostAwareController:
    """The cached controller of this process/thread for ``settings`` (built on first use)."""
    cache = getattr(_LOCAL, "controllers", None)
    if cache is None:
        cache = _LOCAL.controllers = {}
    key = _hash({k: settings[k] for k in ("problem", "max_steps", "mpc_options", "variant")})
    ctrl = cache.get(key)
    if ctrl is None:
        template = factory(TEMPLATE_SEED, **settings["problem"]["options"])
        variant = _variant(settings)
        ctrl = CostAwareController(template, mpc_options=settings["mpc_options"], **variant.controller_options())
        cache[key] = ctrl
    return ctrl


def _variant(settings: dict) -> Variant:
    return parse_variant(settings.get("variant", {}).get("switches", {}))


def solve_record(result: Any) -> dict:
    """The solver's outcome of one MPC solve, as a campaign record keeps it.

    Returns
    -------
    dict
        ``status`` (:class:`~verimpc.mpc.MPCStatus` value), ``solver_status`` (the
        solver's own string, e.g. ``"Search_Direction_Becomes_Too_Small"``,
        ``"No_Feasible_Point"``), ``exit_flag`` (fmincon's sign,
        :func:`verimpc.mpc.authors.exit_flag`), ``iterations``, ``violation`` (largest
        violation of the NLP's constraints at the returned plan, its tube
        re-integrated; None when not finite), ``feasible`` (violation <= 1e-6 with
        finite inputs) and ``attempts``.
    """
    from ..mpc.authors import exit_flag

    viol = float(result.constraint_violation)
    return {
        "status": str(result.status),
        "solver_status": str(result.solver_status),
        "exit_flag": int(exit_flag(result)),
        "iterations": int(result.iterations),
        "violation": float(f"{viol:.6g}") if math.isfinite(viol) else None,
        "feasible": bool(result.feasible),
        "attempts": int(result.attempts),
    }


def run_task(seed: int, strategy: str, settings: dict, factory: Callable[..., Any] | None = None) -> dict:
    """Run one task and return its record (never raises: an exception becomes a record
    with an ``"error"`` field, which the campaign does not write).

    Parameters
    ----------
    seed : int
    strategy : str
        A name in :data:`STRATEGIES`.
    settings : dict
        From :func:`campaign_settings`.
    factory : callable ``(seed, **options) -> CostAwareProblem``, optional
        Defaults to the factory named in ``settings``.
    """
    start = time.perf_counter()
    try:
        factory = factory if factory is not None else _resolve_factory(settings["problem"]["factory"])
        controller = _controller(settings, factory)
        problem = factory(int(seed), **settings["problem"]["options"])
        if STRATEGIES[strategy].kind == "true":
            # build the true-wind NLPs (and their wind provider) before the run: a provider
            # created inside the run would be bound to the template's wind, not this seed's
            controller.mpc("true", "final")
        run = run_strategy(
            problem,
            strategy,
            controller=controller,
            verify=settings["verify"],
            max_steps=settings["max_steps"],
            samples_per_step=settings["samples_per_step"],
            step_iterations=settings.get("step_iterations"),
        )
        record = run.to_record()
        record["seed"] = int(seed)
        record["solves"] = [solve_record(res) for res in run.results]
        record.update(
            family=settings["family"], config=_hash(settings), code=code_fingerprint(), variant=_variant(settings).name
        )
        return record
    except Exception as exc:  # noqa: BLE001 - reported by the campaign, which goes on with the others
        return {
            "seed": int(seed),
            "strategy": strategy,
            "error": f"{type(exc).__name__}: {exc}",
            "traceback": traceback.format_exc(),
            "wall_time": time.perf_counter() - start,
        }


def run_group_task(
    seed: int, group: Sequence[str], settings: dict, factory: Callable[..., Any] | None = None
) -> list[dict]:
    """Run the strategies of one script group on one seed, in the group's order, and cut
    their records by the authors' ``break`` (:func:`~verimpc.experiments.variants.apply_script_break`).

    Returns one record per strategy; if any run raised, every record of the group is an
    error record (the others depend on it)."""
    records = [run_task(seed, name, settings, factory) for name in group]
    errors = [r for r in records if "error" in r]
    if errors:
        first = errors[0]
        return [
            r
            if "error" in r
            else {
                "seed": int(seed),
                "strategy": r["strategy"],
                "error": f"its script group mate {first['strategy']} raised: {first['error']}",
                "wall_time": r.get("wall_time", 0.0),
            }
            for r in records
        ]
    return apply_script_break(records)


def _run_task_tuple(task: tuple) -> list[dict]:
    seed, what, settings, factory = task
    if isinstance(what, tuple):
        return run_group_task(seed, what, settings, factory)
    return [run_task(seed, what, settings, factory)]


# ---------------------------------------------------------------------------- the results file
def _runs_path(out: Any) -> Path:
    p = Path(out)
    return p if p.suffix == ".jsonl" else p / RUNS_FILE


def _read_lines(path: Path) -> tuple[list[dict], int]:
    """Complete records of ``path`` and the byte length of its complete part."""
    data = path.read_bytes() if path.exists() else b""
    end = data.rfind(b"\n") + 1  # bytes after the last newline are a truncated line
    if end < len(data):
        log.warning("%s: dropping a truncated last line (%d bytes)", path, len(data) - end)
    records = []
    for number, raw in enumerate(data[:end].splitlines(), start=1):
        if not raw.strip():
            continue
        try:
            rec = json.loads(raw)
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path}, line {number}: not a JSON record ({exc}); the file is corrupt") from None
        if not isinstance(rec, dict) or "seed" not in rec or "strategy" not in rec:
            raise ValueError(f"{path}, line {number}: not a campaign record (needs 'seed' and 'strategy')")
        records.append(rec)
    return records, end


def load_runs(out: Any = DEFAULT_OUT) -> list[dict]:
    """The records of a campaign (directory or ``runs.jsonl`` path), one per task.

    A truncated last line is ignored; for a task recorded twice (files concatenated by
    hand) the first line wins and a warning is logged.  A missing file gives ``[]``.
    """
    records, _end = _read_lines(_runs_path(out))
    seen: dict[tuple, dict] = {}
    for rec in records:
        key = (int(rec["seed"]), str(rec["strategy"]))
        if key in seen:
            log.warning("%s: task %s recorded twice; keeping the first line", _runs_path(out), key)
            continue
        seen[key] = rec
    return list(seen.values())


def record_content(record: dict) -> dict:
    """The reproducible part of a record (drops the timing fields :data:`TIMING_KEYS`)."""
    return {k: v for k, v in record.items() if k not in TIMING_KEYS}


@contextlib.contextmanager
def _locked(out: Path) -> Iterator[None]:
    """An exclusive lock on ``out`` so two campaigns never write the same file."""
    import fcntl  # POSIX only

    out.mkdir(parents=True, exist_ok=True)
    with open(out / LOCK_FILE, "a+") as fh:
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise RuntimeError(f"another campaign is writing to {out} (lock {out / LOCK_FILE} is held)") from None
        try:
            yield
        finally:
            fcntl.flock(fh.fileno(), fcntl.LOCK_UN)


def _write_json(path: Path, obj: Any) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    with open(tmp, "w") as fh:
        json.dump(obj, fh, indent=2, sort_keys=True)
        fh.write("\n")
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


def _merge_config(
    out: Path, settings: dict, strategies: Sequence[str], seeds: Sequence[int], records: Sequence[dict]
) -> dict:
    """The config of ``out`` extended by this call (``ConfigMismatchError`` if it differs)."""
    config_hash = _hash(settings)
    path = out / CONFIG_FILE
    definitions = {s: _strategy_definition(s) for s in strategies}
    if path.exists():
        try:
            old = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path} is not valid JSON ({exc}); remove it or use another --out") from None
        if old.get("settings") != settings:
            diff = sorted(
                k
                for k in set(old.get("settings", {})) | set(settings)
                if old.get("settings", {}).get(k) != settings.get(k)
            )
            raise ConfigMismatchError(
                f"{out} holds results of a different configuration (differs in: {', '.join(diff)}); "
                f"recorded {json.dumps({k: old.get('settings', {}).get(k) for k in diff})}, "
                f"requested {json.dumps({k: settings.get(k) for k in diff})}. Use another output directory."
            )
        for name, d in definitions.items():
            known = old.get("strategy_definitions", {}).get(name)
            if known is not None and known != d:
                raise ConfigMismatchError(f"{out}: strategy {name!r} was recorded with {known}, now defined as {d}")
        config = old
    else:
        config = {
            "format": _FORMAT,
            "settings": settings,
            "config_hash": config_hash,
            "created": _now(),
            "strategy_definitions": {},
            "seeds": [],
            "strategies": [],
            "code_versions": [],
        }
    name = settings.get("variant", {}).get("name", "ours")
    other = [r for r in records if r.get("variant", "ours") != name]
    if other:
        raise ConfigMismatchError(
            f"{out / RUNS_FILE}: {len(other)} record(s) of variant {other[0].get('variant', 'ours')!r}, "
            f"this campaign is variant {name!r}; records of different variants never mix (use another "
            "output directory, e.g. campaign_dir(variant))"
        )
    bad = [r for r in records if r.get("config") != config_hash]
    if bad:
        raise ConfigMismatchError(
            f"{out / RUNS_FILE}: {len(bad)} record(s) come from another configuration "
            f"(config {bad[0].get('config')!r}, expected {config_hash!r}); use another "
            "output directory"
        )
    config["strategy_definitions"] = {**config.get("strategy_definitions", {}), **definitions}
    config["strategies"] = list(dict.fromkeys(list(config.get("strategies", [])) + list(strategies)))
    config["seeds"] = sorted(set(config.get("seeds", [])) | set(int(s) for s in seeds))
    code = code_fingerprint()
    versions = list(config.get("code_versions", []))
    if versions and code not in versions:
        log.warning(
            "%s: the library source changed since this campaign started (code %s, recorded %s); "
            "the report lists the code version of every record",
            out,
            code,
            ", ".join(versions),
        )
    if code not in versions:
        versions.append(code)
    config["code_versions"] = versions
    from .. import __version__

    config["verimpc_version"] = __version__
    config["python"] = sys.version.split()[0]
    return config


# ---------------------------------------------------------------------------- backends
def _execute_local(tasks: list[tuple]) -> Iterator[list[dict]]:
    for task in tasks:
        yield _run_task_tuple(task)


def _execute_loky(tasks: list[tuple], workers: int) -> Iterator[list[dict]]:
    from joblib import Parallel, delayed

    try:
        parallel = Parallel(n_jobs=workers, backend="loky", return_as="generator_unordered", batch_size=1)
    except ValueError:  # joblib < 1.4: ordered generator
        parallel = Parallel(n_jobs=workers, backend="loky", return_as="generator", batch_size=1)
    yield from parallel(delayed(_run_task_tuple)(t) for t in tasks)


def _execute_dask(tasks: list[tuple], workers: int, address: str | None) -> Iterator[list[dict]]:
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError as exc:  # pragma: no cover - optional dependency
        raise ImportError("backend='dask' needs dask.distributed (pip install 'dask[distributed]')") from exc
    cluster = None
    if address is None:
        cluster = LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=logging.ERROR
        )
        client = Client(cluster)
    else:
        client = Client(address)
    try:
        futures = [client.submit(_run_task_tuple, t, pure=False) for t in tasks]
        for fut in as_completed(futures):
            yield fut.result()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


# ---------------------------------------------------------------------------- the campaign
def multirotor_campaign(
    seeds: Any,
    strategies: Any = "all",
    *,
    workers: int = 1,
    backend: str = "loky",
    address: str | None = None,
    out: Any = None,
    progress: bool = True,
    max_steps: int | None = None,
    mpc_options: dict | None = None,
    problem_factory: Callable[..., Any] | None = None,
    problem_options: dict | None = None,
    verify: bool = True,
    samples_per_step: int = 11,
    variant: Any = "ours",
    step_iterations: int | None = None,
) -> Path:
    """Run (or resume) the Monte Carlo of Sec. 8.2 into ``out`` (see the module docstring).

    Parameters
    ----------
    seeds : int, str or sequence of int
        Wind seeds (``"501-600"``, ``"501,505-507"``; the authors used 501-600).
    strategies : "all", str or sequence of str
        Names in :data:`verimpc.algorithms.STRATEGIES`.
    workers : int
        Parallel worker processes (1: run in the calling process).
    backend : {"loky", "dask"}
    address : str, optional
        Scheduler address of a running dask cluster (implies ``backend="dask"``).
    out : path, optional
        Output directory (``runs.jsonl``, ``config.json``); default
        :func:`campaign_dir` of the variant.
    progress : bool
        tqdm progress bar on stderr (only when stderr is a terminal).
    max_steps : int, optional
        Cap on the closed-loop steps (default: the problem's 100).
    mpc_options : dict, optional
        Extra :class:`~verimpc.mpc.ReachMPC` options (merged into the controller defaults).
    problem_factory : callable ``(seed, **problem_options) -> CostAwareProblem``, optional
        A module-level function (default :func:`~verimpc.models.multirotor_scenario.multirotor_problem`);
        it must be importable by the workers.
    problem_options : dict, optional
        Keyword arguments of the factory (e.g. ``{"goal_relaxation": "paper"}``).
    verify : bool
        Certify every accepted plan independently (:func:`run_strategy`).
    samples_per_step : int
    variant : Variant or str
        The switches of :mod:`verimpc.experiments.variants` (a preset name such as
        ``"ours"``, ``"bounds=authors"``, ``"authors"``, or ``switch=value`` joined by
        ``+``).  Under ``failure=authors`` whole script groups are run (see the module
        docstring).
    step_iterations : int, optional
        Every run in the deterministic real-time mode: at most this many Ipopt iterations
        per control period (:func:`~verimpc.algorithms.run_strategy`); part of the
        configuration (a directory holds one budget).

    Returns
    -------
    pathlib.Path
        The results file ``out/runs.jsonl``.

    Raises
    ------
    ConfigMismatchError
        ``out`` holds results of another configuration.
    CampaignError
        Some tasks raised (after every other task was recorded).
    """
    seed_list = parse_seeds(seeds)
    names = parse_strategies(strategies)
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    if address is not None:
        backend = "dask"
    if backend not in ("loky", "dask"):
        raise ValueError(f"backend must be 'loky' or 'dask', got {backend!r}")
    v = parse_variant(variant)
    settings = campaign_settings(
        max_steps=max_steps,
        mpc_options=mpc_options,
        problem_factory=problem_factory,
        problem_options=problem_options,
        verify=verify,
        samples_per_step=samples_per_step,
        variant=v,
        step_iterations=step_iterations,
    )
    groups: list[tuple[str, ...]] = []
    if v.failure == "authors":
        groups = expand_to_groups(names)
        full = [s for g in groups for s in g]
        added = [s for s in full if s not in names]
        if added:
            log.info("variant %s: failure=authors runs whole script groups; adding %s", v.name, ", ".join(added))
        names = full
    out = campaign_dir(v) if out is None else Path(out)
    path = out / RUNS_FILE
    start = time.perf_counter()
    with _locked(out):
        records, end = _read_lines(path)
        if path.exists() and end < path.stat().st_size:
            with open(path, "r+b") as fh:  # drop the truncated tail before appending
                fh.truncate(end)
                fh.flush()
                os.fsync(fh.fileno())
        config = _merge_config(out, settings, names, seed_list, records)
        _write_json(out / CONFIG_FILE, config)
        done = {(int(r["seed"]), str(r["strategy"])) for r in records}
        all_tasks = [(s, n) for s in seed_list for n in names]
        todo: list[tuple] = []
        if groups:
            for s in seed_list:
                for g in groups:
                    if any((s, n) not in done for n in g):
                        todo.append((s, g, settings, problem_factory))
        else:
            todo = [(s, n, settings, problem_factory) for s, n in all_tasks if (s, n) not in done]
        n_todo = sum(sum((t[0], n) not in done for n in t[1]) if isinstance(t[1], tuple) else 1 for t in todo)
        log.info(
            "campaign %s (variant %s): %d runs, %d already done, %d to run (%s, %d worker(s))",
            out,
            v.name,
            len(all_tasks),
            len(all_tasks) - n_todo,
            n_todo,
            backend if workers > 1 or backend == "dask" else "local",
            workers,
        )
        errors: list[dict] = []
        if todo:
            if backend == "dask":
                results: Iterable[list[dict]] = _execute_dask(todo, workers, address)
            elif workers > 1:
                results = _execute_loky(todo, min(workers, len(todo)))
            else:
                results = _execute_local(todo)
            from tqdm.auto import tqdm

            bar = tqdm(
                total=len(all_tasks),
                initial=len(all_tasks) - n_todo,
                unit="run",
                desc="multirotor",
                disable=not (progress and sys.stderr.isatty()),
                file=sys.stderr,
            )
            with open(path, "a", encoding="utf-8") as fh, bar:
                for recs in results:
                    for rec in recs:
                        if (int(rec["seed"]), str(rec["strategy"])) in done:
                            continue  # a group re-run after a partial write: keep the recorded line
                        if "error" in rec:
                            log.error("task (%s, %s) raised: %s", rec["seed"], rec["strategy"], rec["error"])
                            errors.append(rec)
                        else:
                            fh.write(json.dumps(rec, sort_keys=True) + "\n")
                            log.info(
                                "seed %s %s: cost %.2f, %d steps, %s",
                                rec["seed"],
                                rec["strategy"],
                                rec["cost"],
                                rec["steps"],
                                "reached" if rec["reached"] else rec["failure"],
                            )
                            bar.set_postfix_str(f"{rec['seed']} {rec['strategy']} {rec['cost']:.1f}", refresh=False)
                        bar.update(1)
                    fh.flush()
                    os.fsync(fh.fileno())
        config["updated"] = _now()
        config["last_wall_time_s"] = round(time.perf_counter() - start, 1)
        config["last_call"] = {
            "seeds": len(seed_list),
            "strategies": names,
            "ran": n_todo,
            "workers": workers,
            "backend": backend if (workers > 1 or backend == "dask") else "local",
        }
        _write_json(out / CONFIG_FILE, config)
    if errors:
        raise CampaignError(
            f"{len(errors)} task(s) raised (first: seed {errors[0]['seed']} "
            f"{errors[0]['strategy']}: {errors[0]['error']}); the other tasks were recorded",
            errors,
        )
    return path
