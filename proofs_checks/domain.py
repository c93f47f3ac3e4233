"""Sampling domains of the checks: where states, inputs and disturbances are drawn from.

A :class:`SamplingDomain` gives, for a system with ``n`` states, ``m`` inputs and ``p``
disturbances,

* ``x``, ``u``, ``w``: the (lower, upper) ranges of the pointwise conditions (1)-(4) of
  Sec. 5.1 (shapes (n,), (m,), (p,));
* ``tube_x``, ``tube_u``, ``tube_w``: the ranges of the tube checks (8) and (9): centres of
  the initial boxes, zero-order-hold inputs, centres of the disturbance boxes;
* ``h`` and ``K``: the period and the number of moves of every tube;
* ``samples``: sample counts that override the checks' quick/full defaults (keys
  :data:`SAMPLE_KEYS`).

A domain is read from a TOML file (stdlib ``tomllib``) by :func:`load_domain`::

    h = 0.1          # control period of the tubes
    K = 3            # moves per tube

    [state]          # ranges of the pointwise conditions (1)-(4)
    lower = [-4.0, -4.0, -3.2]
    upper = [4.0, 4.0, 3.2]

    [input]
    lower = [0.0, -1.0]
    upper = [1.0, 1.0]

    [disturbance]
    lower = [-0.1, -0.1]
    upper = [0.1, 0.1]

    [tube.state]     # optional: ranges of the tube checks (default: the ranges above)
    lower = [-2.0, -2.0, -1.0]
    upper = [2.0, 2.0, 1.0]

    [samples]        # optional: override the quick/full sample counts
    decomposition = 20000
    tubes = 20

Every part that is left out comes from :func:`default_domain` and is listed in
``defaults_used``, so a report can say which defaults it used.  A system without inputs
or disturbances (``m = 0`` or ``p = 0``) has empty ranges.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "ALL_PARTS",
    "SamplingDomain",
    "SAMPLE_KEYS",
    "default_domain",
    "problem_domain",
    "load_domain",
    "domain_from_mapping",
    "resolve_domain",
]

_PI = math.pi

#: Sample-count keys of ``[samples]``: base points of (1)-(4), tube pairs of (8), tubes and
#: true trajectories per tube of (9), control steps of the Algorithm 1 run.
SAMPLE_KEYS = ("decomposition", "embedding_pairs", "tubes", "trajectories", "algorithm1_steps")

#: (TOML section, field of the pointwise range, field of the tube range, dimension name)
_PARTS = (("state", "x", "tube_x", "n"), ("input", "u", "tube_u", "m"), ("disturbance", "w", "tube_w", "p"))
_RANGE_FIELDS = ("x", "u", "w", "tube_x", "tube_u", "tube_w")
_SAMPLES_DEFAULT = "samples (quick/full defaults of each check)"
#: Every part of a domain, as listed in ``defaults_used``.
ALL_PARTS = (
    "state",
    "input",
    "disturbance",
    "tube.state",
    "tube.input",
    "tube.disturbance",
    "h",
    "K",
    _SAMPLES_DEFAULT,
)
_FIELD_PART = dict(zip((*_RANGE_FIELDS, "h", "K", "samples"), ALL_PARTS, strict=True))

#: Domains of the paper's case studies (by system name).
_CASE_STUDIES: dict[str, dict[str, Any]] = {
    "boat": {
        "x": ([-10, -2 * _PI, -10, -10], [10, 2 * _PI, 15, 15]),
        "u": ([-50, -_PI / 2], [50, _PI / 2]),
        "w": ([-5, -5], [5, 5]),
        "tube_x": ([-3, -_PI, -2, -5], [3, _PI, 12, 15]),
        "tube_u": ([-10, -_PI / 2], [10, _PI / 2]),
        "tube_w": ([-3.5, -3.5], [3.5, 3.5]),
        "h": 0.2,
        "K": 3,
    },
    "planar multirotor": {
        "x": ([-6, -8, -2, -8, -2 * _PI, -3 * _PI], [6, 8, 12, 8, 2 * _PI, 3 * _PI]),
        "u": ([-100, -6 * _PI], [100, 6 * _PI]),
        "w": ([-5, -5], [5, 5]),
        "tube_x": ([-5, -2, 0, -2, -0.5, -1], [5, 2, 10, 2, 0.5, 1]),
        "tube_u": ([0, -3], [20, 3]),
        "tube_w": ([-5, -3], [5, 3]),
        "h": 0.2,
        "K": 3,
    },
}
_ALIASES = {"multirotor": "planar multirotor", "quadrotor": "planar multirotor"}

#: The generic domain of a system the checks know nothing about.
GENERIC = "generic: states, inputs and disturbances in [-3, 3], tubes started, driven and disturbed in [-1, 1]"


def _pair(value: Any, label: str, size: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Validate a (lower, upper) pair: 1-D, equal finite lengths, lower <= upper."""
    try:
        lo_raw, hi_raw = value
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{label} must be a pair (lower, upper), got {value!r}") from exc
    out = []
    for which, raw in (("lower", lo_raw), ("upper", hi_raw)):
        try:
            arr = np.array(raw, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{label}.{which} must be a list of numbers, got {raw!r}") from exc
        if arr.ndim != 1:
            raise ValueError(f"{label}.{which} must be a list of numbers, got {raw!r}")
        if size is not None and arr.size != size:
            raise ValueError(f"{label}.{which} has {arr.size} entries, expected {size}")
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            raise ValueError(f"{label}.{which}[{int(bad[0])}] = {arr[bad[0]]} is not a finite number")
        arr.setflags(write=False)
        out.append(arr)
    lo, hi = out
    if lo.size != hi.size:
        raise ValueError(f"{label}: lower has {lo.size} entries, upper has {hi.size}")
    bad = np.flatnonzero(lo > hi)
    if bad.size:
        i = int(bad[0])
        raise ValueError(f"{label}: lower[{i}] = {lo[i]:g} > upper[{i}] = {hi[i]:g}")
    return lo, hi


def _positive_int(value: Any, label: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{label} must be a positive integer, got {value!r}")
    return int(value)


@dataclass(frozen=True)
class SamplingDomain:
    """Sampling ranges, tube timing and sample counts of the checks (see the module docstring).

    Attributes
    ----------
    x, u, w : (ndarray, ndarray)
        Lower and upper bounds, shapes (n,), (m,), (p,), of the pointwise conditions (1)-(4).
    tube_x, tube_u, tube_w : (ndarray, ndarray)
        The same for the tube checks (8) and (9).
    h : float
        Control period of the tubes.
    K : int
        Moves per tube.
    samples : mapping str -> int
        Overrides of sample counts (keys in :data:`SAMPLE_KEYS`); missing keys use the
        quick/full defaults of each check.
    source : str
        Where the domain came from (a file, ``"given"``, a default).
    defaults_used : tuple of str
        The parts that were not given and came from the default domain.
    """

    x: tuple[np.ndarray, np.ndarray]
    u: tuple[np.ndarray, np.ndarray]
    w: tuple[np.ndarray, np.ndarray]
    tube_x: tuple[np.ndarray, np.ndarray]
    tube_u: tuple[np.ndarray, np.ndarray]
    tube_w: tuple[np.ndarray, np.ndarray]
    h: float = 0.1
    K: int = 3
    samples: Mapping[str, int] = field(default_factory=dict)
    source: str = "given"
    defaults_used: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for name in _RANGE_FIELDS:
            object.__setattr__(self, name, _pair(getattr(self, name), f"domain {_FIELD_PART[name]}"))
        for small, big in (("x", "tube_x"), ("u", "tube_u"), ("w", "tube_w")):
            if getattr(self, small)[0].size != getattr(self, big)[0].size:
                raise ValueError(f"domain {_FIELD_PART[small]} and {_FIELD_PART[big]} must have the same length")
        h = self.h
        if (
            isinstance(h, bool)
            or not isinstance(h, (int, float, np.integer, np.floating))
            or not (math.isfinite(h) and h > 0)
        ):
            raise ValueError(f"domain h must be a positive finite number, got {h!r}")
        object.__setattr__(self, "h", float(h))
        object.__setattr__(self, "K", _positive_int(self.K, "domain K"))
        samples = {}
        for key, value in dict(self.samples).items():
            if key not in SAMPLE_KEYS:
                raise ValueError(f"domain samples: unknown key {key!r} (known: {', '.join(SAMPLE_KEYS)})")
            samples[key] = _positive_int(value, f"domain samples.{key}")
        object.__setattr__(self, "samples", samples)
        object.__setattr__(self, "defaults_used", tuple(self.defaults_used))

    @property
    def dimensions(self) -> tuple[int, int, int]:
        """``(n, m, p)``."""
        return (int(self.x[0].size), int(self.u[0].size), int(self.w[0].size))

    def check_dimensions(self, n: int, m: int, p: int) -> SamplingDomain:
        """Raise ``ValueError`` unless the ranges have lengths ``n``, ``m``, ``p``; returns self."""
        for (section, _f, _t, dim), have, want in zip(_PARTS, self.dimensions, (n, m, p), strict=True):
            if have != want:
                raise ValueError(
                    f"domain ({self.source}): the {section} ranges have {have} entries, the system has {dim} = {want}"
                )
        return self

    def sample_count(self, key: str, quick: int, full: int, quick_mode: bool) -> int:
        """The count of ``key``: the domain's override, else ``quick`` or ``full``."""
        if key not in SAMPLE_KEYS:
            raise KeyError(key)
        return int(self.samples.get(key, quick if quick_mode else full))

    def to_dict(self) -> dict[str, Any]:
        """A JSON-safe dictionary in the layout of the TOML file (plus source/defaults)."""
        out: dict[str, Any] = {"h": self.h, "K": self.K}
        for section, small, _big, _dim in _PARTS:
            lo, hi = getattr(self, small)
            out[section] = {"lower": lo.tolist(), "upper": hi.tolist()}
        out["tube"] = {}
        for section, _small, big, _dim in _PARTS:
            lo, hi = getattr(self, big)
            out["tube"][section] = {"lower": lo.tolist(), "upper": hi.tolist()}
        out["samples"] = dict(self.samples)
        out["source"] = self.source
        out["defaults_used"] = list(self.defaults_used)
        return out

    def describe(self) -> str:
        """A few lines for a report: the ranges, h, K, and which parts are defaults."""

        def fmt(pair: tuple[np.ndarray, np.ndarray]) -> str:
            lo, hi = pair
            if lo.size == 0:
                return "(none)"
            return "[" + ", ".join(f"[{a:.4g}, {b:.4g}]" for a, b in zip(lo, hi, strict=True)) + "]"

        lines = [f"sampling domain ({self.source}):"]
        for section, small, big, _dim in _PARTS:
            lines.append(f"  {section:11s} {fmt(getattr(self, small))}; tubes {fmt(getattr(self, big))}")
        lines.append(f"  tubes: h = {self.h:g}, K = {self.K}" + (f"; samples {self.samples}" if self.samples else ""))
        if self.defaults_used:
            lines.append(f"  defaults used for: {', '.join(self.defaults_used)}")
        return "\n".join(lines)


def _as_domain(data: Mapping[str, Any], source: str, defaults_used: tuple[str, ...] = ()) -> SamplingDomain:
    return SamplingDomain(
        **{k: data[k] for k in (*_RANGE_FIELDS, "h", "K")},
        samples=data.get("samples", {}),
        source=source,
        defaults_used=defaults_used,
    )


def default_domain(system: Any) -> SamplingDomain:
    """The sampling domain of a case study (by ``system.name``), else the generic one
    (``[-3, 3]`` boxes for the conditions, ``[-1, 1]`` for the tubes, ``h = 0.1``, ``K = 3``)."""
    name = _ALIASES.get(system.name, system.name)
    if name in _CASE_STUDIES:
        return _as_domain(_CASE_STUDIES[name], f"default of the case study {name!r}", ALL_PARTS)
    n, m, p = system.n, system.m, system.p
    generic = {
        "x": ([-3] * n, [3] * n),
        "u": ([-3] * m, [3] * m),
        "w": ([-3] * p, [3] * p),
        "tube_x": ([-1] * n, [1] * n),
        "tube_u": ([-1] * m, [1] * m),
        "tube_w": ([-1] * p, [1] * p),
        "h": 0.1,
        "K": 3,
    }
    return _as_domain(generic, f"default, {GENERIC}", ALL_PARTS)


def problem_domain(problem: Any) -> SamplingDomain:
    """The default domain of a :class:`~verimpc.problem.SafeExplorationProblem`: states in the
    hull of its safe and goal sets (coordinates unbounded there: ``[-3, 3]``), inputs in its
    input box, disturbances in ``[-3, 3]``; the tubes use the same ranges, ``h`` the problem's
    period and ``K`` its ``D`` moves."""
    system = problem.system
    hull_lo = np.minimum(problem.safe_set.lower, problem.goal_set.lower)
    hull_hi = np.maximum(problem.safe_set.upper, problem.goal_set.upper)
    finite = np.isfinite(hull_lo) & np.isfinite(hull_hi)
    x = (np.where(finite, hull_lo, -3.0), np.where(finite, hull_hi, 3.0))
    u = (problem.input_box.lower, problem.input_box.upper)
    w = ([-3.0] * system.p, [3.0] * system.p)
    data = {"x": x, "u": u, "w": w, "tube_x": x, "tube_u": u, "tube_w": w, "h": problem.h, "K": problem.D}
    return _as_domain(
        data,
        f"default of the problem {problem.name!r}: states in the hull of its safe and goal sets, inputs in its "
        "input box, disturbances in [-3, 3], h and K = D of the problem",
        ALL_PARTS,
    )


def _section(data: Mapping[str, Any], key: str, label: str) -> tuple[Any, Any] | None:
    """``{"lower": [...], "upper": [...]}`` of a TOML table (None when absent)."""
    if key not in data:
        return None
    table = data[key]
    if not isinstance(table, Mapping):
        raise ValueError(f"domain {label} must be a table with 'lower' and 'upper', got {table!r}")
    unknown = set(table) - {"lower", "upper"}
    if unknown:
        raise ValueError(f"domain {label}: unknown key(s) {', '.join(sorted(unknown))} (expected lower, upper)")
    missing = {"lower", "upper"} - set(table)
    if missing:
        raise ValueError(f"domain {label}: missing {', '.join(sorted(missing))}")
    return table["lower"], table["upper"]


def domain_from_mapping(data: Mapping[str, Any], base: SamplingDomain, source: str = "given") -> SamplingDomain:
    """A domain from the TOML layout (see the module docstring); missing parts from ``base``."""
    if not isinstance(data, Mapping):
        raise TypeError(f"a domain must be a mapping (the TOML layout), got {type(data).__name__}")
    known = {"h", "K", "state", "input", "disturbance", "tube", "samples"}
    unknown = set(data) - known
    if unknown:
        raise ValueError(f"domain: unknown key(s) {', '.join(sorted(unknown))} (known: {', '.join(sorted(known))})")
    tube = data.get("tube", {})
    if not isinstance(tube, Mapping):
        raise ValueError("domain tube must be a table with state/input/disturbance sub-tables")
    bad = set(tube) - {"state", "input", "disturbance"}
    if bad:
        raise ValueError(f"domain tube: unknown key(s) {', '.join(sorted(bad))} (known: disturbance, input, state)")
    values: dict[str, Any] = {}
    defaults: list[str] = []
    for section, small, big, _dim in _PARTS:
        given = _section(data, section, section)
        values[small] = given if given is not None else getattr(base, small)
        if given is None:
            defaults.append(section)
        tube_given = _section(tube, section, f"tube.{section}")
        if tube_given is not None:
            values[big] = tube_given
        elif given is not None:
            values[big] = given
        else:
            values[big] = getattr(base, big)
            defaults.append(f"tube.{section}")
    for key in ("h", "K"):
        values[key] = data[key] if key in data else getattr(base, key)
        if key not in data:
            defaults.append(key)
    samples = data.get("samples", {})
    if not isinstance(samples, Mapping):
        raise ValueError("domain samples must be a table of counts")
    values["samples"] = {**base.samples, **samples}
    if not samples:
        defaults.append(_SAMPLES_DEFAULT)
    return _as_domain(values, source, tuple(defaults))


def load_domain(path: str | Path, system: Any = None, base: SamplingDomain | None = None) -> SamplingDomain:
    """Read a TOML domain file (layout in the module docstring).

    Parameters
    ----------
    path : str or Path
    system : MixedMonotoneSystem, optional
        When given, the lengths are checked against ``(n, m, p)`` and missing parts come
        from :func:`default_domain` of it (or ``base``).
    base : SamplingDomain, optional
        Where missing parts come from (default: :func:`default_domain` of ``system``).

    Raises
    ------
    ValueError
        For an unreadable file, invalid TOML, unknown keys, wrong lengths, NaN or infinite
        bounds, ``lower > upper``, a non-positive ``h``, ``K`` or sample count (the message
        names the file and the key).
    """
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise ValueError(f"domain file {p}: cannot be read ({exc.strerror or exc})") from exc
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"domain file {p}: invalid TOML ({exc})") from exc
    if base is None:
        if system is None:
            raise ValueError("load_domain needs the system (or a base domain) to fill in the missing parts")
        base = default_domain(system)
    try:
        dom = domain_from_mapping(data, base, source=f"file {p}")
        if system is not None:
            dom.check_dimensions(system.n, system.m, system.p)
    except (TypeError, ValueError) as exc:
        text = str(exc)
        raise ValueError(f"domain file {p}: {text[len('domain ') :] if text.startswith('domain ') else text}") from exc
    return dom


def resolve_domain(system: Any, domain: Any = None, base: SamplingDomain | None = None) -> SamplingDomain:
    """The domain a check uses for ``system``.

    ``None``: ``base`` (default :func:`default_domain`); a :class:`SamplingDomain`: checked
    against the system's dimensions; a ``str``/``Path``: a TOML file (:func:`load_domain`);
    a mapping: either the TOML layout, or overrides of the base's fields (``x``, ``u``,
    ``w``, ``tube_x``, ``tube_u``, ``tube_w``, ``h``, ``K``, ``samples``).  Parts that are
    not given come from ``base``."""
    base = default_domain(system) if base is None else base
    if domain is None:
        dom = base
    elif isinstance(domain, SamplingDomain):
        dom = domain
    elif isinstance(domain, (str, Path)):
        return load_domain(domain, system, base)
    elif isinstance(domain, Mapping):
        if set(domain) <= {*_RANGE_FIELDS, "h", "K", "samples"}:
            given = {_FIELD_PART[k] for k in domain}
            dom = replace(
                base,
                **dict(domain),
                source=f"{base.source}, with overrides of {', '.join(sorted(domain))}",
                defaults_used=tuple(p for p in base.defaults_used if p not in given),
            )
        else:
            dom = domain_from_mapping(domain, base)
    else:
        raise TypeError(f"domain must be a SamplingDomain, a TOML path or a mapping, got {type(domain).__name__}")
    return dom.check_dimensions(system.n, system.m, system.p)
