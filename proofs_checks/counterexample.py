"""Counterexamples of the system checks: the smallest failing input found, and its replay.

When a sampled property fails, the check hands the failing sample to a *shrinker* here,
which simplifies it greedily while it keeps failing (re-evaluating the implementation
under test every time):

* conditions (1)-(4) of Sec. 5.1: the perturbation is reduced to the single coordinate
  that violates, then every coordinate of the point is replaced by a simpler number (0,
  a rounded value) inside the sampling domain;
* eq. (8): the horizon is cut after the violating row, the inner initial and disturbance
  boxes are made equal to the outer ones in every coordinate that does not matter, and
  the outer boxes are bisected towards the inner ones;
* eq. (9): the horizon is cut after the escape, the disturbance signal is replaced by a
  constant and its box by that point, the initial box is collapsed onto the initial state
  in every coordinate that does not matter and bisected in the others, and the numbers
  are rounded.

The result is a plain dictionary (JSON-safe after :func:`proofs_checks.result.jsonable`)
with a ``"property"`` key; :func:`replay` recomputes it from scratch, so a user can
reproduce a reported failure with ``replay(system, json.load(open(path)))``.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from verimpc.boxes import Box
from verimpc.reach import embedding_tube

__all__ = [
    "DECOMPOSITION_CONDITIONS",
    "shrink_decomposition",
    "shrink_embedding",
    "shrink_tube_soundness",
    "disturbance_signal",
    "disturbance_box",
    "NoDisturbance",
    "replay",
    "replay_decomposition",
    "replay_embedding",
    "replay_tube_soundness",
    "summary",
]

#: label -> (perturbed variable, required sign of the change of delta_i): "+" non-decreasing
DECOMPOSITION_CONDITIONS: dict[str, tuple[str, int]] = {
    "(2) d delta_i / d x_j >= 0 (j != i)": ("x", +1),
    "(3) d delta_i / d xh_j <= 0": ("xh", -1),
    "(4) d delta_i / d w_k >= 0": ("w", +1),
    "(4) d delta_i / d wh_k <= 0": ("wh", -1),
}
CONDITION_1 = "(1) delta(x,u,w,x,w) = f(x,u,w)"

#: Cap on re-evaluations of the implementation while shrinking one counterexample.
MAX_EVALUATIONS = 400
#: A simplification is kept only while the violation stays above this fraction of the one
#: first found (and above the check's tolerance): smaller is not worth a violation at the
#: level of rounding or integration error.
KEEP = 0.25


class _Budget:
    def __init__(self, limit: int = MAX_EVALUATIONS) -> None:
        self.used = 0
        self.limit = limit

    def spend(self) -> bool:
        self.used += 1
        return self.used <= self.limit


def _nice_values(v: float, lo: float, hi: float, positive: bool = False) -> list[float]:
    """Simpler numbers than ``v`` inside ``[lo, hi]``, simplest first (0 or, for a positive
    step, round powers of ten; then ``v`` rounded to 0, 1, 2 decimals or 3 digits)."""
    cands = [0.0] if not positive else [1.0, 0.5, 0.1, 0.05, 0.01, 0.001]
    cands += [round(v), round(v, 1), round(v, 2), float(f"{v:.3g}")]
    out: list[float] = []
    for c in cands:
        c = float(c)
        if lo <= c <= hi and c != v and c not in out and (c > 0 or not positive):
            out.append(c)
    return out


def _vec(value: Any) -> np.ndarray:
    return np.array(value, dtype=float).reshape(-1)


def _inputs(value: Any, m: int) -> np.ndarray:
    """Zero-order-hold inputs of shape (K, m) (also after a JSON round trip, and for m = 0)."""
    a = np.asarray(value, dtype=float)
    return a if a.ndim == 2 else a.reshape(-1, m)


class NoDisturbance:
    """The disturbance box of a system without disturbance (``p = 0``): the empty product
    ``R^0`` (a :class:`~verimpc.boxes.Box` cannot be empty).  It has the attributes of a Box
    that the checks use and, as the ``w_bounds`` of a tube, returns two empty vectors."""

    n = 0

    def __init__(self) -> None:
        self.lower = self.upper = self.width = self.center = np.zeros(0)

    def contains(self, point: Any, tol: float = 0.0) -> bool:
        return True

    def contains_box(self, other: Any, tol: float = 0.0) -> bool:
        return True

    def __call__(self, lower: Any, upper: Any) -> tuple[np.ndarray, np.ndarray]:
        return np.zeros(0), np.zeros(0)


def disturbance_box(lower: Any, upper: Any) -> Box | NoDisturbance:
    """``Box(lower, upper)``, or :class:`NoDisturbance` for empty bounds (``p = 0``)."""
    lo = _vec(lower)
    return Box(lo, upper) if lo.size else NoDisturbance()


# =============================================================================== (1)-(4)
def _delta(system: Any, a: dict[str, np.ndarray]) -> np.ndarray:
    return np.asarray(system.delta(a["x"], a["u"], a["w"], a["xh"], a["wh"]), dtype=float).reshape(-1)


def _tol(a: float, b: float) -> float:
    return 1e-9 * (1.0 + abs(a) + abs(b))


def replay_decomposition(system: Any, cex: dict[str, Any]) -> dict[str, Any]:
    """Re-evaluate a counterexample of conditions (1)-(4): ``{"violates", "amount",
    "tolerance", ...}`` with the values of ``delta`` (and ``f``) recomputed."""
    cond = cex["condition"]
    i = int(cex["component"])
    if cond == CONDITION_1:
        pt = {k: _vec(cex["point"][k]) for k in ("x", "u", "w")}
        d = np.asarray(system.delta(pt["x"], pt["u"], pt["w"], pt["x"], pt["w"]), dtype=float).reshape(-1)
        f = np.asarray(system.f(pt["x"], pt["u"], pt["w"]), dtype=float).reshape(-1)
        amount, tol = float(abs(d[i] - f[i])), _tol(d[i], f[i])
        return {"violates": bool(amount > tol), "amount": amount, "tolerance": tol, "delta_i": d[i], "f_i": f[i]}
    var, sign = DECOMPOSITION_CONDITIONS[cond]
    a = {k: _vec(cex["a"][k]) for k in ("x", "u", "w", "xh", "wh")}
    b = {k: _vec(cex["b"][k]) for k in ("x", "u", "w", "xh", "wh")}
    da, db = _delta(system, a)[i], _delta(system, b)[i]
    amount = float(sign * (da - db))  # > 0: delta_i moved the wrong way
    tol = _tol(da, db)
    return {"violates": bool(amount > tol), "amount": amount, "tolerance": tol, "delta_i(a)": da, "delta_i(b)": db}


def shrink_decomposition(
    system: Any,
    label: str,
    point: dict[str, np.ndarray],
    component: int,
    domain: Any,
    step: np.ndarray | None = None,
) -> dict[str, Any]:
    """Shrink a failing sample of condition ``label`` (see the module docstring).

    Parameters
    ----------
    system : MixedMonotoneSystem
    label : str
        :data:`CONDITION_1` or a key of :data:`DECOMPOSITION_CONDITIONS`.
    point : dict
        ``x, u, w, xh, wh`` of the base point (1-D arrays; for (1) ``x, u, w``).
    component : int
        The component ``i`` of ``delta`` that violates.
    domain : SamplingDomain
        The values stay in its pointwise ranges.
    step : ndarray, optional
        The non-negative perturbation of the condition's variable (conditions (2)-(4)).
    """
    budget = _Budget()
    ranges = {"x": domain.x, "u": domain.u, "w": domain.w, "xh": domain.x, "wh": domain.w}
    notes: list[str] = []
    pt = {k: _vec(v).copy() for k, v in point.items()}
    i = int(component)

    if label == CONDITION_1:

        def make(p: dict[str, np.ndarray], s: np.ndarray | None = None) -> dict[str, Any]:
            return {
                "property": "decomposition",
                "condition": label,
                "component": i,
                "point": {k: p[k].copy() for k in ("x", "u", "w")},
            }

        def excess(p: dict[str, np.ndarray], s: np.ndarray | None = None) -> float:
            r = replay_decomposition(system, make(p))
            return r["amount"] - max(r["tolerance"], floor)

        floor = KEEP * replay_decomposition(system, make(pt))["amount"]
    else:
        var, _sign = DECOMPOSITION_CONDITIONS[label]
        stp = _vec(step).copy()

        def make(p: dict[str, np.ndarray], s: np.ndarray | None = None) -> dict[str, Any]:
            s = stp if s is None else s
            b = {k: p[k].copy() for k in p}
            b[var] = b[var] + s
            return {
                "property": "decomposition",
                "condition": label,
                "component": i,
                "varied": [f"{var}[{j}]" for j in np.flatnonzero(s)],
                "a": {k: p[k].copy() for k in ("x", "u", "w", "xh", "wh")},
                "b": b,
            }

        def excess(p: dict[str, np.ndarray], s: np.ndarray | None = None) -> float:
            r = replay_decomposition(system, make(p, s))
            return r["amount"] - max(r["tolerance"], floor)

        floor = KEEP * replay_decomposition(system, make(pt))["amount"]

        # 1. reduce the perturbation to the single coordinate that violates most
        best, best_j = -math.inf, None
        for j in np.flatnonzero(stp):
            if not budget.spend():
                break
            s = np.zeros_like(stp)
            s[j] = stp[j]
            e = _safe(functools.partial(excess, pt, s))
            if e > 0 and e > best:
                best, best_j = e, int(j)
        if best_j is not None and np.count_nonzero(stp) > 1:
            s = np.zeros_like(stp)
            s[best_j] = stp[best_j]
            stp = s
            notes.append(f"perturbation reduced to the single coordinate {var}[{best_j}]")
        # 2. a rounder step
        for j in np.flatnonzero(stp):
            for c in _nice_values(float(stp[j]), 0.0, float(stp[j]) * 10 + 1.0, positive=True):
                if not budget.spend():
                    break
                s = stp.copy()
                s[j] = c
                if _safe(functools.partial(excess, pt, s)) > 0:
                    stp = s
                    break

    # 3. simpler numbers in every coordinate of the point
    rounded = 0
    for _pass in range(2):
        for key in pt:
            lo, hi = ranges[key]
            for idx in range(pt[key].size):
                for c in _nice_values(float(pt[key][idx]), float(lo[idx]), float(hi[idx])):
                    if not budget.spend():
                        break
                    trial = {k: v.copy() for k, v in pt.items()}
                    trial[key][idx] = c
                    if _safe(functools.partial(excess, trial)) > 0:
                        pt = trial
                        rounded += 1
                        break
    if rounded:
        notes.append(f"{rounded} coordinate(s) of the point replaced by simpler numbers")
    cex = make(pt)
    cex.update(replay_decomposition(system, cex))
    cex["shrink_steps"] = notes
    cex["evaluations"] = budget.used
    return cex


def _safe(fn: Callable[[], float]) -> float:
    """``fn()``, or ``-inf`` when the implementation raises or returns NaN on a candidate."""
    try:
        with np.errstate(all="ignore"):
            v = float(fn())
    except (ArithmeticError, ValueError, RuntimeError, TypeError):
        return -math.inf
    return v if math.isfinite(v) else -math.inf


# =============================================================================== eq. (8)
def replay_embedding(system: Any, cex: dict[str, Any], tube_fn: Callable[..., Any] = embedding_tube) -> dict[str, Any]:
    """Recompute the two tubes of an eq. (8) counterexample and the worst relative amount
    by which the tube of the inner boxes leaves the tube of the outer ones."""
    outer, inner = Box(*cex["outer_box0"]), Box(*cex["inner_box0"])
    W, Wi = disturbance_box(*cex["W"]), disturbance_box(*cex["W_inner"])
    inputs = _inputs(cex["inputs"], system.m)
    T = tube_fn(system, outer, inputs, float(cex["h"]), W)
    Ti = tube_fn(system, inner, inputs, float(cex["h"]), Wi)
    lo, hi, ilo, ihi = (np.asarray(a, dtype=float) for a in (T.lower, T.upper, Ti.lower, Ti.upper))
    finite = all(np.all(np.isfinite(a)) for a in (lo, hi, ilo, ihi))
    scale = 1.0 + np.maximum(np.abs(lo), np.abs(hi))
    viol = np.maximum(lo - ilo, ihi - hi) / scale
    tol = float(cex.get("tolerance", 1e-7))
    r, j = np.unravel_index(int(np.nanargmax(viol)), viol.shape) if finite else (0, 0)
    amount = float(viol[r, j]) if finite else -math.inf
    bad_rows = np.flatnonzero(np.any(viol > tol, axis=1)) if finite else np.zeros(0, dtype=int)
    return {
        "first_row": int(bad_rows[0]) if bad_rows.size else -1,
        "violates": bool(finite and amount > tol),
        "amount": amount,
        "tolerance": tol,
        "row": int(r),
        "time": float(r * float(cex["h"]) / max(1, (len(lo) - 1) // len(inputs))),
        "coordinate": int(j),
        "outer_tube_box": [lo[r], hi[r]],
        "inner_tube_box": [ilo[r], ihi[r]],
        "rows_per_move": (len(lo) - 1) // len(inputs),
    }


def shrink_embedding(
    system: Any,
    tube_fn: Callable[..., Any],
    outer: Box,
    inner: Box,
    W: Box | NoDisturbance,
    Wi: Box | NoDisturbance,
    inputs: np.ndarray,
    h: float,
    tol: float,
    domain: Any,
) -> dict[str, Any]:
    """Shrink a failing pair of eq. (8) (see the module docstring)."""
    budget = _Budget()
    notes: list[str] = []
    state: dict[str, Any] = {
        "property": "embedding_order",
        "outer_box0": [outer.lower.copy(), outer.upper.copy()],
        "inner_box0": [inner.lower.copy(), inner.upper.copy()],
        "W": [W.lower.copy(), W.upper.copy()],
        "W_inner": [Wi.lower.copy(), Wi.upper.copy()],
        "inputs": np.asarray(inputs, dtype=float).copy(),
        "h": float(h),
        "tolerance": float(tol),
    }

    def fails(c: dict[str, Any]) -> bool:
        if not budget.spend():
            return False
        try:
            with np.errstate(all="ignore"):
                r = replay_embedding(system, c, tube_fn)
        except (ArithmeticError, ValueError, RuntimeError, TypeError):
            return False
        return bool(r["violates"] and r["amount"] > floor)

    def copy(c: dict[str, Any]) -> dict[str, Any]:
        return {
            k: ([a.copy() for a in v] if isinstance(v, list) else (v.copy() if hasattr(v, "copy") else v))
            for k, v in c.items()
        }

    first = replay_embedding(system, state, tube_fn)
    floor = KEEP * first["amount"]
    # 1. cut the horizon after the first violating row
    moves = max(1, math.ceil(first["first_row"] / max(1, first["rows_per_move"])))
    if moves < len(state["inputs"]):
        trial = copy(state)
        trial["inputs"] = state["inputs"][:moves]
        if fails(trial):
            state = trial
            notes.append(f"horizon cut to {moves} move(s)")
    # 2. inner boxes equal to the outer ones wherever that keeps the violation
    for inner_key, outer_key, label in (("inner_box0", "outer_box0", "initial"), ("W_inner", "W", "disturbance")):
        same = []
        for j in range(state[outer_key][0].size):
            if state[inner_key][0][j] == state[outer_key][0][j] and state[inner_key][1][j] == state[outer_key][1][j]:
                continue
            trial = copy(state)
            trial[inner_key][0][j] = state[outer_key][0][j]
            trial[inner_key][1][j] = state[outer_key][1][j]
            if fails(trial):
                state = trial
                same.append(j)
        if same:
            notes.append(f"inner {label} box equal to the outer one in coordinate(s) {same}")
    # 3. bisect the outer boxes towards the inner ones
    for inner_key, outer_key, label in (("inner_box0", "outer_box0", "initial"), ("W_inner", "W", "disturbance")):
        halvings = 0
        for _ in range(12):
            trial = copy(state)
            ilo, ihi = state[inner_key]
            olo, ohi = state[outer_key]
            if np.all(olo == ilo) and np.all(ohi == ihi):
                break
            trial[outer_key] = [ilo - 0.5 * (ilo - olo), ihi + 0.5 * (ohi - ihi)]
            if not fails(trial):
                break
            state = trial
            halvings += 1
        if halvings:
            notes.append(f"outer {label} box bisected towards the inner one {halvings} time(s)")
    # 4. rounder inputs
    ulo, uhi = domain.tube_u
    rounded = 0
    for d in range(state["inputs"].shape[0]):
        for j in range(state["inputs"].shape[1]):
            for c in _nice_values(float(state["inputs"][d, j]), float(ulo[j]), float(uhi[j])):
                trial = copy(state)
                trial["inputs"][d, j] = c
                if fails(trial):
                    state = trial
                    rounded += 1
                    break
    if rounded:
        notes.append(f"{rounded} input value(s) replaced by simpler numbers")
    state.update(replay_embedding(system, state, tube_fn))
    state["shrink_steps"] = notes
    state["evaluations"] = budget.used
    return state


# =============================================================================== eq. (9)
def disturbance_signal(spec: dict[str, Any], W: Box | NoDisturbance) -> Callable[[float, np.ndarray], np.ndarray]:
    """The disturbance signal ``w(t, x)`` described by ``spec`` (values in ``W``):

    * ``{"kind": "constant", "value": w}``;
    * ``{"kind": "time", "omega": (p,), "phase": (p,)}``: ``W.lower + W.width (1 + sin(omega t + phase)) / 2``;
    * ``{"kind": "state", "kappa": (p, n), "phase": (p,)}``: the same with ``kappa @ x`` for ``omega t``.
    """
    kind = spec["kind"]
    if kind == "constant":
        w = _vec(spec["value"])
        return lambda t, x: w
    phase = _vec(spec["phase"])
    if kind == "time":
        omega = _vec(spec["omega"])
        return lambda t, x: W.lower + W.width * (0.5 + 0.5 * np.sin(omega * t + phase))
    if kind == "state":
        kappa = np.asarray(spec["kappa"], dtype=float)
        return lambda t, x: W.lower + W.width * (0.5 + 0.5 * np.sin(kappa @ x + phase))
    raise ValueError(f"unknown disturbance kind {kind!r} (constant, time or state)")


def replay_tube_soundness(
    system: Any, cex: dict[str, Any], tube_fn: Callable[..., Any] = embedding_tube
) -> dict[str, Any]:
    """Recompute the tube and the true trajectory (``solve_ivp``) of an eq. (9)
    counterexample and the worst excess of the trajectory over the tube's boxes."""
    from .soundness import simulate_zoh

    box0, W = Box(*cex["box0"]), disturbance_box(*cex["W"])
    inputs = _inputs(cex["inputs"], system.m)
    h = float(cex["h"])
    x0 = _vec(cex["x0"])
    tube = tube_fn(system, box0, inputs, h, W)
    lo, hi = np.asarray(tube.lower, dtype=float), np.asarray(tube.upper, dtype=float)
    substeps = (lo.shape[0] - 1) // len(inputs)
    traj = simulate_zoh(system, x0, inputs, h, substeps, disturbance_signal(cex["disturbance"], W))
    tol = float(cex.get("tolerance", 1e-6))
    excess = np.maximum(lo - traj, traj - hi)  # > 0: outside [lower, upper] (empty when lower > upper)
    hull = np.maximum(np.minimum(lo, hi) - traj, traj - np.maximum(lo, hi))  # > 0: outside even its hull
    slack = tol * (1.0 + np.abs(traj))
    rel = np.nan_to_num(excess - slack, nan=np.inf)
    r, j = np.unravel_index(int(np.argmax(rel)), rel.shape)
    bad_rows = np.flatnonzero(np.any(rel > 0, axis=1))
    rel_hull = np.nan_to_num(hull - slack, nan=-np.inf)
    rh, jh = np.unravel_index(int(np.argmax(rel_hull)), rel_hull.shape)
    if rel_hull[rh, jh] > 0:  # report the escape from the hull, the stronger statement
        r, j = rh, jh
    return {
        "first_row": int(bad_rows[0]) if bad_rows.size else -1,
        "hull_amount": float(hull[r, j]),
        "inverted": bool(lo[r, j] > hi[r, j]),
        "violates": bool(rel[r, j] > 0)
        and bool(box0.contains(x0))
        and bool(W.contains(disturbance_signal(cex["disturbance"], W)(0.0, x0))),
        "amount": float(excess[r, j]),
        "tolerance": float(tol * (1.0 + abs(traj[r, j]))),
        "row": int(r),
        "time": float(r * h / substeps),
        "coordinate": int(j),
        "state": traj[r],
        "tube_box": [lo[r], hi[r]],
        "substeps": int(substeps),
    }


def shrink_tube_soundness(
    system: Any,
    tube_fn: Callable[..., Any],
    box0: Box,
    x0: np.ndarray,
    inputs: np.ndarray,
    h: float,
    W: Box | NoDisturbance,
    disturbance: dict[str, Any],
    tol: float,
    domain: Any,
) -> dict[str, Any]:
    """Shrink a failing trajectory of eq. (9) (see the module docstring)."""
    budget = _Budget()
    notes: list[str] = []
    state: dict[str, Any] = {
        "property": "tube_soundness",
        "box0": [box0.lower.copy(), box0.upper.copy()],
        "x0": _vec(x0).copy(),
        "inputs": np.asarray(inputs, dtype=float).copy(),
        "h": float(h),
        "W": [W.lower.copy(), W.upper.copy()],
        "disturbance": dict(disturbance),
        "tolerance": float(tol),
    }

    def fails(c: dict[str, Any]) -> bool:
        if not budget.spend():
            return False
        try:
            with np.errstate(all="ignore"):
                r = replay_tube_soundness(system, c, tube_fn)
        except (ArithmeticError, ValueError, RuntimeError, TypeError):
            return False
        if strong:  # keep the state outside even the hull of the tube's box
            return bool(r["violates"] and r["hull_amount"] > max(r["tolerance"], floor))
        return bool(r["violates"] and r["amount"] > floor)

    def copy(c: dict[str, Any]) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for k, v in c.items():
            if isinstance(v, list):
                out[k] = [a.copy() for a in v]
            elif isinstance(v, dict):
                out[k] = dict(v)
            else:
                out[k] = v.copy() if hasattr(v, "copy") else v
        return out

    first = replay_tube_soundness(system, state, tube_fn)
    strong = first["hull_amount"] > first["tolerance"]
    floor = KEEP * (first["hull_amount"] if strong else first["amount"])
    # 1. cut the horizon after the escape
    moves = max(1, math.ceil(first["first_row"] / max(1, first["substeps"])))
    if moves < len(state["inputs"]):
        trial = copy(state)
        trial["inputs"] = state["inputs"][:moves]
        if fails(trial):
            state = trial
            notes.append(f"horizon cut to {moves} move(s)")
    # 2. a constant disturbance, then its box shrunk to that point
    Wb = disturbance_box(*state["W"])
    if state["disturbance"]["kind"] != "constant":
        sig = disturbance_signal(state["disturbance"], Wb)
        for w in (sig(first["time"], first["state"]), Wb.center, Wb.lower, Wb.upper, sig(0.0, state["x0"])):
            trial = copy(state)
            trial["disturbance"] = {"kind": "constant", "value": np.clip(_vec(w), Wb.lower, Wb.upper)}
            if fails(trial):
                state = trial
                notes.append("disturbance signal replaced by a constant")
                break
    if state["disturbance"]["kind"] == "constant":
        w = _vec(state["disturbance"]["value"])
        trial = copy(state)
        trial["W"] = [w.copy(), w.copy()]
        if fails(trial):
            state = trial
            notes.append("disturbance box reduced to the constant value")
    # 3. the initial box collapsed onto x0 where possible, bisected elsewhere
    collapsed = []
    for j in range(state["x0"].size):
        lo, hi = state["box0"]
        if lo[j] == hi[j]:
            continue
        trial = copy(state)
        trial["box0"][0][j] = trial["box0"][1][j] = state["x0"][j]
        if fails(trial):
            state = trial
            collapsed.append(j)
    if collapsed:
        notes.append(f"initial box collapsed onto x0 in coordinate(s) {collapsed}")
    halvings = 0
    for _ in range(12):
        lo, hi = state["box0"]
        if np.all(lo == hi):
            break
        x0v = state["x0"]
        trial = copy(state)
        trial["box0"] = [x0v - 0.5 * (x0v - lo), x0v + 0.5 * (hi - x0v)]
        if not fails(trial):
            break
        state = trial
        halvings += 1
    if halvings:
        notes.append(f"initial box bisected towards x0 {halvings} time(s)")
    # 4. simpler numbers: x0 (moving a collapsed box with it), the inputs, a constant w
    rounded = 0
    xlo, xhi = domain.tube_x
    for j in range(state["x0"].size):
        lo, hi = state["box0"]
        point = lo[j] == hi[j]
        rng_lo, rng_hi = (float(xlo[j]), float(xhi[j])) if point else (float(lo[j]), float(hi[j]))
        for c in _nice_values(float(state["x0"][j]), min(rng_lo, lo[j]), max(rng_hi, hi[j])):
            trial = copy(state)
            trial["x0"][j] = c
            if point:
                trial["box0"][0][j] = trial["box0"][1][j] = c
            elif not lo[j] <= c <= hi[j]:
                continue
            if fails(trial):
                state = trial
                rounded += 1
                break
    ulo, uhi = domain.tube_u
    for d in range(state["inputs"].shape[0]):
        for j in range(state["inputs"].shape[1]):
            for c in _nice_values(float(state["inputs"][d, j]), float(ulo[j]), float(uhi[j])):
                trial = copy(state)
                trial["inputs"][d, j] = c
                if fails(trial):
                    state = trial
                    rounded += 1
                    break
    if state["disturbance"]["kind"] == "constant":
        wlo, whi = state["W"]
        point_w = bool(np.all(wlo == whi))
        dlo, dhi = domain.tube_w
        for j in range(wlo.size):
            w = _vec(state["disturbance"]["value"])
            lo_j, hi_j = (float(dlo[j]), float(dhi[j])) if point_w else (float(wlo[j]), float(whi[j]))
            for c in _nice_values(float(w[j]), min(lo_j, w[j]), max(hi_j, w[j])):
                trial = copy(state)
                nw = w.copy()
                nw[j] = c
                trial["disturbance"] = {"kind": "constant", "value": nw}
                if point_w:
                    trial["W"] = [nw.copy(), nw.copy()]
                if fails(trial):
                    state = trial
                    rounded += 1
                    break
    if rounded:
        notes.append(f"{rounded} number(s) replaced by simpler ones")
    state.update(replay_tube_soundness(system, state, tube_fn))
    state["shrink_steps"] = notes
    state["evaluations"] = budget.used
    return state


# =============================================================================== replay
def replay(system: Any, cex: dict[str, Any], tube_fn: Callable[..., Any] | None = None) -> dict[str, Any]:
    """Re-evaluate a counterexample (as stored in a check's details or its JSON file) on
    ``system``: ``{"violates": bool, "amount": float, "tolerance": float, ...}``; the tube is
    the counterexample's ``method`` (RK4 if it names none) unless ``tube_fn`` is given."""
    if tube_fn is None:
        method = cex.get("method", "rk4")
        tube_fn = functools.partial(_tube_by_method, method=method)
    prop = cex.get("property")
    if prop == "decomposition":
        return replay_decomposition(system, cex)
    if prop == "embedding_order":
        return replay_embedding(system, cex, tube_fn)
    if prop == "tube_soundness":
        return replay_tube_soundness(system, cex, tube_fn)
    raise ValueError(f"unknown counterexample property {prop!r} (decomposition, embedding_order, tube_soundness)")


def _tube_by_method(system: Any, box0: Box, inputs: Any, h: float, W: Any, method: str) -> Any:
    return embedding_tube(system, box0, inputs, h, W, method=method)


def _fmt(v: Any) -> str:
    a = np.asarray(v, dtype=float)
    if a.ndim == 0:
        return f"{float(a):.4g}"
    return "[" + ", ".join(_fmt(x) for x in a) + "]"


def summary(cex: dict[str, Any]) -> str:
    """A one-line description of a counterexample (for reports and the CLI)."""
    prop = cex.get("property")
    if prop == "decomposition":
        i = cex["component"]
        if cex["condition"] == CONDITION_1:
            p = cex["point"]
            return (
                f"condition (1): delta_{i}(x, u, w, x, w) = {cex['delta_i']:.6g} but f_{i}(x, u, w) = {cex['f_i']:.6g} "
                f"at x = {_fmt(p['x'])}, u = {_fmt(p['u'])}, w = {_fmt(p['w'])}"
            )
        var, sign = DECOMPOSITION_CONDITIONS[cex["condition"]]
        a, b = cex["a"], cex["b"]
        moved = "fell" if sign > 0 else "rose"
        varied = ", ".join(cex.get("varied", [])) or var
        return (
            f"condition {cex['condition'].split()[0]}: delta_{i} {moved} from {cex['delta_i(a)']:.6g} to "
            f"{cex['delta_i(b)']:.6g} when {varied} increased from {_fmt(a[var])} to {_fmt(b[var])}, at x = "
            f"{_fmt(a['x'])}, u = {_fmt(a['u'])}, w = {_fmt(a['w'])}, xh = {_fmt(a['xh'])}, wh = {_fmt(a['wh'])}"
        )
    if prop == "embedding_order":
        return (
            f"eq. (8): at t = {cex['time']:.4g} the tube from the inner box {_fmt(cex['inner_box0'])} (W' = "
            f"{_fmt(cex['W_inner'])}) leaves the tube from the outer box {_fmt(cex['outer_box0'])} (W = "
            f"{_fmt(cex['W'])}) in coordinate {cex['coordinate']} by {cex['amount']:.3g} (relative); inputs "
            f"{_fmt(cex['inputs'])}, h = {cex['h']:g}"
        )
    if prop == "tube_soundness":
        dist = cex["disturbance"]
        wtxt = f"constant w = {_fmt(dist['value'])}" if dist["kind"] == "constant" else f"a {dist['kind']} signal"
        how = f"by {cex['amount']:.3g}"
        if cex.get("inverted"):
            how = "the box is inverted (lower > upper, empty)" + (
                f", the state is outside even its hull by {cex['hull_amount']:.3g}" if cex["hull_amount"] > 0 else ""
            )
        return (
            f"eq. (9): the true trajectory from x0 = {_fmt(cex['x0'])} with {wtxt} and inputs {_fmt(cex['inputs'])} "
            f"(h = {cex['h']:g}) is at {_fmt(cex['state'])} at t = {cex['time']:.4g}, outside the tube box "
            f"{_fmt(cex['tube_box'])} of the initial box {_fmt(cex['box0'])} (coordinate {cex['coordinate']}: {how})"
        )
    if prop == "assumption1":
        return (
            f"Assumption 1: the closed-loop pi_safe tube from the start box {_fmt(cex['start_box'])} reaches the "
            f"unsafe set within {cex['horizon_periods']} periods (separation {cex['min_separation']:.3g}); the true "
            f"trajectory from its centre enters it: {cex['true_trajectory_from_centre_enters_unsafe']}"
        )
    return str(cex)
