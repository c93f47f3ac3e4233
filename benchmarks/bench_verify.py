"""Plan certificates of real runs, the reference code and this tree's side by side.

Not a test: timings depend on the machine's load (printed next to every figure).

1. *Record.*  The script runs a few multirotor Monte Carlo tasks (Algorithms 2-3,
   :func:`verimpc.experiments.campaign.run_task`, ``--mc-seeds`` x ``--mc-strategies``)
   and the first ``--steps`` steps of Algorithm 1 on the boat, the icy vehicle and the
   wind multirotor, and records every certificate they make: the arguments of each
   :func:`verimpc.mpc.verify_plan` call and of each ``pi_safe`` tail
   (:func:`verimpc.algorithms.safety_tail`'s :func:`verimpc.reach.embedding_tube`), with a
   deep copy of the disturbance bounds as they were at the call (the GP data change
   during a run).
2. *Replay.*  Every recorded certificate is evaluated by the reference code (``old``: the
   files this issue changes — ``verimpc/validated/*``, ``verimpc/gp/tabulated.py``,
   ``verimpc/mpc/certificate.py``, ``verimpc/reach.py`` — taken from ``--ref``, default
   the commit this work started from, and imported under the package name
   ``verimpc_ref`` on top of this tree's other modules, so both versions see the same
   systems, boxes and GP models) and by this tree's code (``new``), alternately, in the
   recorded order (the first certificate of a run pays the set-up of its system, as in
   the run).  Each version gets its own copy of the bounds: a
   :class:`~verimpc.gp.TabulatedWBounds` is rebuilt from the recorded model by each
   version's own :class:`~verimpc.gp.TabulatedBounds` (so both pay the table refresh of
   the GP data, as the run did, and no table built by one version is used by the other).
3. *Check.*  For every certificate the two versions must agree on the verdict (success,
   status, message, minimum separation, terminal slack) and on every number of the tube
   (rows and step enclosures, compared bitwise, NaN equal to NaN); the script stops with
   an error otherwise.  Then it prints, per group (``mc`` and each case study), the mean
   and median milliseconds per certificate, old and new, and the speed-up; for
   Algorithm 1 a certificate is one ``Algorithm1Controller.certify`` call (the plan and,
   for an explore plan, its tail).

The step functions of both versions are compiled before the replay (the ``"c"`` engine
of :mod:`verimpc.validated.native`), so the timings compare the steady state of the
default ``"auto"`` engine.

Run: ``nice -n 10 python benchmarks/bench_verify.py [--mc-seeds 501,502] [--steps 6]
[--passes 2] [--ref 647c5a2]`` (a few minutes: most of it is the recording runs).
"""

from __future__ import annotations

import argparse
import atexit
import collections
import copy
import dataclasses
import functools
import importlib
import importlib.abc
import importlib.machinery
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
#: The modules of the reference version (the files issue 13's certificate work changes).
OVERLAID = (
    "validated/__init__.py",
    "validated/graph.py",
    "validated/integrator.py",
    "validated/interval.py",
    "validated/native.py",
    "validated/taylor.py",
    "gp/tabulated.py",
    "mpc/certificate.py",
    "reach.py",
)
#: Other files the reference reads (the sources hashed into the keys of its step cache).
READ_ONLY = ("backend.py", "decomposition.py")
REF_PACKAGE = "verimpc_ref"
CASES = ("boat", "icy_vehicle", "wind_multirotor")


def _load() -> str:
    return f"load {os.getloadavg()[0]:.2f}"


# --------------------------------------------------------------------- the old code
class _Alias(importlib.abc.Loader):
    """Loads ``verimpc_ref.X`` as this tree's ``verimpc.X`` (the same module object)."""

    def __init__(self, target: str) -> None:
        self.target = target

    def create_module(self, spec):
        return importlib.import_module(self.target)

    def exec_module(self, module) -> None:
        return None


class _RefFinder(importlib.abc.MetaPathFinder):
    """``verimpc_ref``: the overlaid files from ``root``, every other module aliased."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.files = {REF_PACKAGE + "." + f[:-3].replace("/", ".").removesuffix(".__init__"): f for f in OVERLAID}
        self.packages = {REF_PACKAGE, REF_PACKAGE + ".gp", REF_PACKAGE + ".mpc"}  # empty shells

    def find_spec(self, name, path=None, target=None):
        if name != REF_PACKAGE and not name.startswith(REF_PACKAGE + "."):
            return None
        if name in self.files:
            file = self.root / self.files[name]
            is_pkg = file.name == "__init__.py"
            return importlib.util.spec_from_file_location(
                name, file, submodule_search_locations=[str(file.parent)] if is_pkg else None
            )
        if name in self.packages:
            spec = importlib.machinery.ModuleSpec(name, None, is_package=True)
            spec.submodule_search_locations = [str(self.root / name[len(REF_PACKAGE) + 1 :].replace(".", "/"))]
            return spec
        return importlib.machinery.ModuleSpec(name, _Alias("verimpc" + name[len(REF_PACKAGE) :]))


def load_reference(ref: str) -> dict:
    """The reference modules (``verify_plan``, ``embedding_tube``, ``TabulatedBounds``)."""
    root = Path(tempfile.mkdtemp(prefix="verimpc_ref_"))
    atexit.register(shutil.rmtree, root, True)  # the files are read at import only
    for f in OVERLAID + READ_ONLY:  # READ_ONLY files are hashed, never imported (aliased)
        text = subprocess.run(
            ["git", "-C", str(REPO), "show", f"{ref}:verimpc/{f}"], capture_output=True, text=True, check=True
        ).stdout
        (root / f).parent.mkdir(parents=True, exist_ok=True)
        (root / f).write_text(text)
    sys.meta_path.insert(0, _RefFinder(root))
    cert = importlib.import_module(REF_PACKAGE + ".mpc.certificate")
    reach = importlib.import_module(REF_PACKAGE + ".reach")
    tab = importlib.import_module(REF_PACKAGE + ".gp.tabulated")
    native = importlib.import_module(REF_PACKAGE + ".validated.native")
    integ = importlib.import_module(REF_PACKAGE + ".validated.integrator")
    return {
        "verify_plan": cert.verify_plan,
        "embedding_tube": reach.embedding_tube,
        "TabulatedBounds": tab.TabulatedBounds,
        "native": native,
        "integrator": integ,
    }


def new_version() -> dict:
    from verimpc.gp import tabulated
    from verimpc.mpc import certificate
    from verimpc.reach import embedding_tube
    from verimpc.validated import integrator, native

    return {
        "verify_plan": certificate.verify_plan,
        "embedding_tube": embedding_tube,
        "TabulatedBounds": tabulated.TabulatedBounds,
        "native": native,
        "integrator": integrator,
    }


# --------------------------------------------------------------------- recording
class Recorder:
    """Wraps the certificate calls of the library's callers; one record per call."""

    def __init__(self) -> None:
        self.records: list[dict] = []
        self.group = ""
        self.call = 0

    def _add(self, kind: str, args: tuple, kwargs: dict) -> None:
        from verimpc.gp.tabulated import TabulatedWBounds, _hyper_key

        kw = dict(kwargs)
        if kind == "plan":
            system, box0, inputs = args[:3]
            w_bounds = kw["w_bounds"]
            kw["w_bounds"] = copy.deepcopy(w_bounds)
            rec_args = (system, box0, np.array(inputs, dtype=float))
        else:  # embedding_tube(system, box0, u_seq, h, w_bounds, **kw)
            system, box0, u_seq, h, w_bounds = args[:5]
            rec_args = (system, box0, np.array(u_seq, dtype=float), h, copy.deepcopy(w_bounds))
        table = None
        if isinstance(w_bounds, TabulatedWBounds):  # which table, at which data (reused while unchanged)
            gps = w_bounds.table.model.gps
            table = (id(w_bounds.table), tuple((id(g), g.data_version, repr(_hyper_key(g))) for g in gps))
        self.records.append(
            {"kind": kind, "group": self.group, "call": self.call, "args": rec_args, "kw": kw, "table": table}
        )

    def install(self) -> None:
        import verimpc.algorithms.algorithm1 as a1
        import verimpc.algorithms.safety as safety
        import verimpc.algorithms.strategies as strategies

        rec = self

        def wrap_plan(fn):
            def verify_plan(*args, **kwargs):
                rec._add("plan", args, kwargs)
                return fn(*args, **kwargs)

            return verify_plan

        def wrap_tail(fn):
            def embedding_tube(*args, **kwargs):
                rec._add("tail", args, kwargs)
                return fn(*args, **kwargs)

            return embedding_tube

        strategies.verify_plan = wrap_plan(strategies.verify_plan)
        a1.verify_plan = wrap_plan(a1.verify_plan)
        safety.embedding_tube = wrap_tail(safety.embedding_tube)
        certify = a1.Algorithm1Controller.certify

        def counted(self, *args, **kwargs):
            rec.call += 1
            return certify(self, *args, **kwargs)

        a1.Algorithm1Controller.certify = counted

    def run_mc(self, seeds: list[int], strategies: list[str]) -> None:
        from verimpc.experiments.campaign import campaign_settings, run_task

        settings = campaign_settings()
        for seed in seeds:
            for s in strategies:
                self.group = "mc"
                before = len(self.records)
                r = run_task(seed, s, settings)
                if "error" in r:
                    raise RuntimeError(f"run_task({seed}, {s}) failed: {r['error']}")
                for k in range(before, len(self.records)):
                    self.records[k]["call"] = k  # one certificate per verify_plan call
                print(f"   recorded mc seed {seed} {s}: {len(self.records) - before} certificates ({_load()})")

    def run_algorithm1(self, cases: list[str], steps: int) -> None:
        from verimpc.algorithms import run_algorithm1
        from verimpc.models import boat_problem, icy_vehicle_problem, wind_multirotor_problem

        make = {
            "boat": (lambda: boat_problem(explore_cost="authors"), {"assume_safe": True}),
            "icy_vehicle": (icy_vehicle_problem, {}),
            "wind_multirotor": (wind_multirotor_problem, {}),
        }
        for name in cases:
            factory, options = make[name]
            self.group = name
            before = len(self.records)
            res = run_algorithm1(factory(), max_steps=steps, seed=0, **options)
            print(
                f"   recorded {name}: {len(res.modes)} steps, {len(self.records) - before} tubes ({_load()})",
                flush=True,
            )


# --------------------------------------------------------------------- replay
class _Session:
    """One replay pass of one version: its own copies of the systems (new objects, as
    each run of the campaign builds its own, so the set-up keyed on the system object is
    paid again) and of the bound tables (kept while the recorded table's GP data are
    unchanged, rebuilt from the recorded model when they changed, as in the run)."""

    def __init__(self, version: dict) -> None:
        self.version = version
        self.systems: dict = {}
        self.tables: dict = {}

    def system(self, system):
        fresh = self.systems.get(id(system))
        if fresh is None:
            extra = {} if system.embedding is None else {"embedding": functools.partial(system.embedding)}
            fresh = dataclasses.replace(
                system, f=functools.partial(system.f), delta=functools.partial(system.delta), **extra
            )
            self.systems[id(system)] = (system, fresh)  # keeps the original alive: ids stay unique
            return fresh
        return fresh[1]

    def bounds(self, w_bounds, table_key):
        if table_key is None:
            return copy.deepcopy(w_bounds)
        table_id, data = table_key
        cached = self.tables.get(table_id)
        if cached is None or cached[0] != data:
            t = copy.deepcopy(w_bounds.table)
            table = self.version["TabulatedBounds"](
                t.model, t.domain, t.spacing, max_nodes=t.max_nodes, outside=t.outside, range_query=t.range_query
            )
            cached = self.tables[table_id] = (data, table)
        return cached[1].w_bounds(beta_lo=list(w_bounds.beta_lo), beta_hi=list(w_bounds.beta_hi))

    def prepare(self, record: dict) -> tuple:
        kw = dict(record["kw"])
        args = list(record["args"])
        args[0] = self.system(args[0])
        if record["kind"] == "plan":
            kw["w_bounds"] = self.bounds(kw["w_bounds"], record["table"])
            return self.version["verify_plan"], args, kw
        args[4] = self.bounds(args[4], record["table"])
        return self.version["embedding_tube"], args, kw


def _same(a: np.ndarray | None, b: np.ndarray | None) -> bool:
    """Bitwise equal (NaN equal to NaN, signs of zero compared)."""
    if a is None or b is None:
        return a is None and b is None
    if a.shape != b.shape or not np.array_equal(a, b, equal_nan=True):
        return False
    return bool(np.array_equal(np.signbit(a[a == 0]), np.signbit(b[b == 0])))


def _tube_arrays(tube) -> tuple:
    if tube is None:
        return (None,) * 4
    enc = tube.enclosures
    return (tube.lower, tube.upper, None if enc is None else enc.lower, None if enc is None else enc.upper)


def _outcome(kind: str, result) -> tuple:
    if kind == "plan":
        verdict = (
            bool(result.success),
            str(result.status),
            result.message,
            result.min_separation,
            result.terminal_slack,
        )
        return verdict, _tube_arrays(result.tube)
    return (bool(result.success), str(result.status), result.message), _tube_arrays(result)


def compile_steps(records: list, versions: dict) -> None:
    """Evaluate every record once per version with the ``"c"`` engine (the step functions
    are compiled into the disk cache now, not in the background during the timings)."""
    for version in versions.values():
        session = _Session(version)
        with version["native"].use_engine("c"):
            for r in records:
                fn, args, kw = session.prepare(r)
                fn(*args, **kw)


def replay(records: list, versions: dict, passes: int) -> list:
    """Per record: ``{version: [seconds per pass]}``; checks that the outcomes agree."""
    times: list = [{v: [] for v in versions} for _ in records]
    for p in range(passes):
        sessions = {name: _Session(v) for name, v in versions.items()}
        for i, r in enumerate(records):
            outcome = {}
            order = list(versions) if (i + p) % 2 == 0 else list(reversed(versions))  # alternate who goes first
            for name in order:
                fn, args, kw = sessions[name].prepare(r)
                t0 = time.perf_counter()
                res = fn(*args, **kw)
                times[i][name].append(time.perf_counter() - t0)
                outcome[name] = _outcome(r["kind"], res)
            (v_old, a_old), (v_new, a_new) = outcome["old"], outcome["new"]
            if v_old != v_new or not all(_same(x, y) for x, y in zip(a_old, a_new, strict=True)):
                raise AssertionError(f"record {i} ({r['group']}, {r['kind']}): {v_old} != {v_new} or the tubes differ")
    return times


def report(records: list, times: list, passes: int) -> None:
    """Per group: ms per certificate, old and new: the mean over all certificates (the
    first of each system pays its set-up), the mean and the median over the others."""
    per_call: dict = {}
    seen: set = set()
    for r, t in zip(records, times, strict=True):
        key = (r["group"], r["call"])
        entry = per_call.setdefault(key, {"old": 0.0, "new": 0.0, "first": False})
        if id(r["args"][0]) not in seen:
            seen.add(id(r["args"][0]))
            entry["first"] = True  # the first certificate with this system (plan or tail)
        for v, ts in t.items():
            entry[v] += statistics.median(ts)
    groups: dict = collections.defaultdict(list)
    for (g, _), entry in per_call.items():
        groups[g].append(entry)
    counts = collections.Counter(r["group"] for r in records)
    print(f"\nms per certificate (each the median of {passes} passes); {_load()}")
    head = ("group", "certs", "tubes", "all: old", "new", "x", "steady: old", "new", "x", "median old", "new")
    print("{:<16}{:>6}{:>6}{:>10}{:>8}{:>7}{:>13}{:>8}{:>7}{:>12}{:>8}".format(*head))
    for g, calls in groups.items():
        row = [g, len(calls), counts[g]]
        for subset in (calls, [c for c in calls if not c["first"]] or calls):
            old = statistics.mean(c["old"] for c in subset) * 1e3
            new = statistics.mean(c["new"] for c in subset) * 1e3
            row += [old, new, old / new]
        steady = [c for c in calls if not c["first"]] or calls
        row += [statistics.median(c["old"] for c in steady) * 1e3, statistics.median(c["new"] for c in steady) * 1e3]
        print("{:<16}{:>6}{:>6}{:>10.2f}{:>8.2f}{:>6.2f}x{:>13.2f}{:>8.2f}{:>6.2f}x{:>12.2f}{:>8.2f}".format(*row))
    print(
        "(all: every certificate; steady: without the first certificate of each run, which pays the\n"
        " set-up of the run's system objects; every certificate gave identical verdicts and\n"
        f" bitwise-identical tubes, old vs new; {_load()})"
    )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ref", default="647c5a2", help="git revision of the reference (old) code")
    parser.add_argument("--mc-seeds", default="501,502,503", help="comma-separated seeds ('' for none)")
    parser.add_argument("--mc-strategies", default="Pessimism,Opt2")
    parser.add_argument("--cases", default=",".join(CASES), help="Algorithm-1 case studies ('' for none)")
    parser.add_argument("--steps", type=int, default=6, help="Algorithm-1 steps recorded per case study")
    parser.add_argument("--passes", type=int, default=3, help="replays of every certificate per version")
    args = parser.parse_args(argv)
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    print(f"bench_verify: reference {args.ref} vs this tree ({REPO}); {os.cpu_count()} cores; {_load()}")
    versions = {"old": load_reference(args.ref), "new": new_version()}
    rec = Recorder()
    rec.install()
    seeds = [int(s) for s in args.mc_seeds.split(",") if s.strip()]
    t0 = time.perf_counter()
    if seeds:
        rec.run_mc(seeds, [s for s in args.mc_strategies.split(",") if s])
    cases = [c for c in args.cases.split(",") if c]
    if cases:
        rec.run_algorithm1(cases, args.steps)
    print(f"recorded {len(rec.records)} tubes in {time.perf_counter() - t0:.1f} s; compiling the step functions")
    compile_steps(rec.records, versions)
    times = replay(rec.records, versions, args.passes)
    report(rec.records, times, args.passes)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
