"""check_tube_soundness (eq. 9) pinned against an independent recomputation.

The system is the drift ``x' = u`` (n = m = 2, one disturbance that it ignores): its true
trajectory is the closed form ``x(t) = x0 + U(t)``, ``U(t) = int_0^t u``, and its exact tube is
``box0 + U(t)``.  A spy tube function records what the check samples (initial box, inputs,
disturbance box) and returns that exact tube, optionally with a defect; a spy around
``simulate_dense`` records each true trajectory's initial state and the dense times.  From
those records the tests recompute, with the closed form, every statistic the check reports
(escape count, fraction, CI, worst relative excess, the example, the trajectory chosen for
shrinking) and compare.  Sampling laws (uniform centres, 30 % point coordinates, 30 % corner
states, ...) are checked with binomial bounds of about 5 standard deviations.
"""

from __future__ import annotations

import numpy as np
import pytest

from proofs_checks import soundness
from proofs_checks.result import clopper_pearson
from proofs_checks.soundness import check_tube_soundness, reference_tol, simulate_dense
from verimpc.backend import backend_of
from verimpc.reach import StepEnclosures
from verimpc.system import MixedMonotoneSystem


def _drift(x, u, w, speed=1.0):
    """``speed u``, written with verimpc.backend operations (numpy, floats and CasADi)."""
    B = backend_of(x, u, w)
    return B.axpy(speed, u, B.axpy(-1.0, x, x))


DRIFT = MixedMonotoneSystem(2, 2, 1, _drift, lambda x, u, w, xh, wh: _drift(x, u, w), name="drift")
XLO, XHI = np.array([2.0, -6.0]), np.array([5.0, -1.0])  # widths 3, 5; xhi + xlo = 7, -7
ULO, UHI = np.array([0.5, -2.0]), np.array([2.0, -0.5])
WLO, WHI = np.array([1.0]), np.array([4.0])
H, K, S = 0.5, 2, 2  # period, periods, rows per period of the spy tube
DOMAIN = {
    "h": H,
    "K": K,
    "tube": {
        "state": {"lower": XLO.tolist(), "upper": XHI.tolist()},
        "input": {"lower": ULO.tolist(), "upper": UHI.tolist()},
        "disturbance": {"lower": WLO.tolist(), "upper": WHI.tolist()},
    },
}
TIMES = np.arange(K * S + 1) * (H / S)


def _U(inputs):
    """(K S + 1, n): int_0^{t_i} u of the zero-order-hold inputs at the rows' times."""
    steps = np.repeat(np.asarray(inputs, dtype=float), S, axis=0) * (H / S)
    return np.vstack([np.zeros(2), np.cumsum(steps, axis=0)])


class Tube:
    def __init__(self, lower, upper, enclosures=None):
        self.lower, self.upper, self.enclosures = lower, upper, enclosures


class Spy:
    """Records the check's samples; returns the exact tube with ``defect(lo, hi, box0)`` applied."""

    def __init__(self, defect=None, enclosures=None):
        self.calls, self.defect, self.enclosures = [], defect, enclosures

    def __call__(self, system, box0, inputs, h, W):
        U = _U(inputs)
        lo, hi = box0.lower + U, box0.upper + U
        if self.defect is not None:
            lo, hi = self.defect(lo.copy(), hi.copy(), box0)
        enc = None if self.enclosures is None else self.enclosures(box0, inputs)
        self.calls.append({"box0": box0, "inputs": np.array(inputs), "h": h, "W": W, "lo": lo, "hi": hi})
        return Tube(lo, hi, enc)


@pytest.fixture
def trajectories(monkeypatch):
    """The arguments of every ``simulate_dense`` call of the check (the real one runs)."""
    rec = []

    def spy(system, x0, inputs, h, substeps, w_fn, dense, *a):
        rec.append({"x0": np.array(x0), "inputs": np.array(inputs), "h": h, "substeps": substeps, "dense": dense})
        return simulate_dense(system, x0, inputs, h, substeps, w_fn, dense, *a)

    monkeypatch.setattr(soundness, "simulate_dense", spy)
    return rec


def _within(frac, p, n):
    sd = np.sqrt(p * (1 - p) / n)
    return abs(frac - p) <= 5 * sd


def test_reference_tol_is_1e_9_times_one_plus_abs_x():
    np.testing.assert_array_equal(reference_tol(np.array([0.0, 3.0, -1.0])), [1e-9, 4e-9, 2e-9])


def test_the_sampled_boxes_inputs_and_disturbance_boxes_follow_the_domain(trajectories):
    spy = Spy()
    r = check_tube_soundness(system=DRIFT, n=300, trajectories=2, seed=3, tube_fn=spy, domain=DOMAIN)
    assert r.success and r.n == 600 and len(spy.calls) == 300 and len(trajectories) == 600
    box_lo = np.array([c["box0"].lower for c in spy.calls])
    box_hi = np.array([c["box0"].upper for c in spy.calls])
    centre, half, width = (box_lo + box_hi) / 2, (box_hi - box_lo) / 2, XHI - XLO
    assert np.all(centre >= XLO) and np.all(centre <= XHI)
    assert np.all(centre.min(axis=0) < XLO + 0.05 * width) and np.all(centre.max(axis=0) > XHI - 0.05 * width)
    # half-widths uniform on [0, 0.03 width], a point coordinate with probability 0.3
    assert np.all(half <= 0.03 * width + 1e-15) and np.all(half.max(axis=0) > 0.027 * width)
    assert _within(float(np.mean(half == 0)), 0.3, half.size)
    W = [(c["W"].lower, c["W"].upper) for c in spy.calls]
    wc, wr = np.array([(lo + hi) / 2 for lo, hi in W]), np.array([(hi - lo) / 2 for lo, hi in W])
    wwidth = WHI - WLO
    assert np.all(wc >= WLO - 1e-12) and np.all(wc <= WHI + 1e-12)
    assert wc.min() < WLO[0] + 0.05 * wwidth[0] and wc.max() > WHI[0] - 0.05 * wwidth[0]
    assert np.all(wr <= 0.25 * wwidth + 1e-12) and wr.max() > 0.22 * wwidth[0]
    u = np.array([c["inputs"] for c in spy.calls])
    assert u.shape == (300, K, 2) and np.all(u >= ULO) and np.all(u <= UHI)
    assert np.all(u.min(axis=(0, 1)) < ULO + 0.02 * (UHI - ULO)) and np.all(
        u.max(axis=(0, 1)) > UHI - 0.02 * (UHI - ULO)
    )
    assert all(c["h"] == H for c in spy.calls)
    # the true trajectories: initial states in their box, a corner coordinate w.p. 0.3 (either end)
    x0 = np.array([t["x0"] for t in trajectories])
    lo2, hi2 = np.repeat(box_lo, 2, axis=0), np.repeat(box_hi, 2, axis=0)
    assert np.all(x0 >= lo2) and np.all(x0 <= hi2)
    wide = hi2 > lo2
    at_lo, at_hi = (x0 == lo2)[wide], (x0 == hi2)[wide]
    assert _within(float(np.mean(at_lo)), 0.15, wide.sum()) and _within(float(np.mean(at_hi)), 0.15, wide.sum())
    # the trajectories get the tube's inputs and rows, and no dense times without enclosures
    for c, t in zip(np.repeat(spy.calls, 2), trajectories, strict=True):
        np.testing.assert_array_equal(t["inputs"], c["inputs"])
        assert type(t["substeps"]) is int and t["substeps"] == S and t["h"] == H and t["dense"].size == 0
    d = r.details
    assert d["tubes"] == 300 and d["trajectories_per_tube"] == 2 and d["dense intersample states checked"] == 0
    assert d["max_dense_excess (<= 0: inside)"] == -np.inf
    assert d["example"] is None and d["counterexample"] is None


def _shrink_row3(lo, hi, box0, delta=0.1):
    hi[3, 0] -= delta
    return lo, hi


def test_the_statistics_of_a_tube_with_a_defect_are_those_recomputed_from_the_closed_form(trajectories, monkeypatch):
    """The upper face of x1 at row 3 (t = 0.75) is pulled in by 0.1, with the tube tolerance 0.01:
    a trajectory escapes iff its excess there beats 0.01 (1 + |x|) + 1e-9 (1 + |x|)."""
    shrunk = []
    monkeypatch.setattr(soundness, "shrink_tube_soundness", lambda *a: shrunk.append(a) or {"shrunk": True})
    spy = Spy(_shrink_row3)
    tol = 0.01
    r = check_tube_soundness(system=DRIFT, n=60, trajectories=4, seed=11, tube_fn=spy, domain=DOMAIN, tol=tol)
    calls = np.repeat(spy.calls, 4)
    escaped, worst, first, strength = 0, -np.inf, None, []
    alt = {"tol / (1+|x|)": 0, "tol (1-|x|)": 0, "tol (2+|x|)": 0, ">=": 0}
    for c, t in zip(calls, trajectories, strict=True):
        traj = t["x0"] + _U(c["inputs"])
        excess = np.maximum(c["lo"] - traj, traj - c["hi"])
        a = np.abs(traj)
        slack = tol * (1 + a) + 1e-9 * (1 + a)
        out = bool(np.any(excess > slack))
        escaped += out
        worst = max(worst, float(np.max(excess / (1 + a))))
        for key, s in (
            ("tol / (1+|x|)", tol / (1 + a)),
            ("tol (1-|x|)", tol * (1 - a)),
            ("tol (2+|x|)", tol * (2 + a)),
        ):
            alt[key] += bool(np.any(excess > s + 1e-9 * (1 + a)))
        if out:
            row = int(np.argmax(np.max(excess - slack, axis=1)))
            if first is None:
                first = (row, traj[row], c)
            hull = np.maximum(np.minimum(c["lo"], c["hi"]) - traj, traj - np.maximum(c["lo"], c["hi"])) - slack
            strength.append((float(hull.max()), t["x0"]))
    # the case separates the slack formulas and the sign of the worst excess
    assert 0 < escaped < len(trajectories) and all(v != escaped for k, v in alt.items() if k != ">=")
    total = len(trajectories)
    assert r.n == total == 240 and not r.success
    assert r.statistic == escaped / total and r.ci == clopper_pearson(escaped, total)
    d = r.details
    assert d["max_relative_excess (<= 0: inside)"] == pytest.approx(worst, rel=1e-9, abs=1e-12) and worst > 0
    ex = d["example"]
    row, state, c = first
    assert ex["row"] == row == 3 and ex["time"] == pytest.approx(TIMES[row], abs=1e-15)
    np.testing.assert_allclose(ex["state"], state, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(ex["tube"][1], c["hi"][row])
    np.testing.assert_array_equal(ex["inputs"], c["inputs"])
    np.testing.assert_array_equal(ex["W"][0], c["W"].lower)
    # the shrunk trajectory is the strongest escape (the first of equals)
    best = max(range(len(strength)), key=lambda i: (strength[i][0], -i))
    assert len(shrunk) == 1 and d["counterexample"] == {"shrunk": True}
    np.testing.assert_array_equal(shrunk[0][3], strength[best][1])
    assert shrunk[0][8] == tol
    # shrink=False keeps the verdict and skips the counterexample
    off = check_tube_soundness(
        system=DRIFT, n=60, trajectories=4, seed=11, tube_fn=Spy(_shrink_row3), domain=DOMAIN, tol=tol, shrink=False
    )
    assert off.statistic == r.statistic and off.details["counterexample"] is None and len(shrunk) == 1


def test_a_non_finite_tube_escapes_but_a_finite_escape_is_shrunk(trajectories, monkeypatch):
    """Tube 1 is all NaN (every trajectory counts as escaping, no finite hull): the trajectory
    to shrink must be a finite escape of a later tube, never the NaN one."""
    shrunk = []
    monkeypatch.setattr(soundness, "shrink_tube_soundness", lambda *a: shrunk.append(a) or {})
    count = {"i": 0}

    def defect(lo, hi, box0):
        count["i"] += 1
        if count["i"] == 1:
            return lo * np.nan, hi * np.nan
        return _shrink_row3(lo, hi, box0, delta=1.0)  # every trajectory of the others escapes

    r = check_tube_soundness(system=DRIFT, n=3, trajectories=2, seed=5, tube_fn=Spy(defect), domain=DOMAIN)
    assert r.n == 6 and r.statistic == 1.0 and r.details["example"]["row"] == 0  # the NaN tube's first row
    assert len(shrunk) == 1 and not np.array_equal(shrunk[0][3], trajectories[0]["x0"])
    assert any(np.array_equal(shrunk[0][3], t["x0"]) for t in trajectories[2:])
    # only NaN tubes: still a failure to shrink, the first one
    nan = Spy(lambda lo, hi, box0: (lo * np.nan, hi * np.nan))
    r = check_tube_soundness(system=DRIFT, n=2, trajectories=2, seed=5, tube_fn=nan, domain=DOMAIN)
    assert r.statistic == 1.0 and len(shrunk) == 2
    np.testing.assert_array_equal(shrunk[1][3], trajectories[6]["x0"])


def _x2_zero_domain(**tube_u):
    dom = {"h": H, "K": K, "tube": {k: dict(v) for k, v in DOMAIN["tube"].items()}}
    dom["tube"]["state"] = {"lower": [2.0, 0.0], "upper": [5.0, 0.0]}  # x2 = 0 exactly
    dom["tube"]["input"] = {"lower": [0.5, 0.0], "upper": [2.0, 0.0]}  # and stays 0 (u2 = 0)
    return dom


@pytest.mark.parametrize("ulp", [0, 1])
def test_an_excess_equal_to_the_slack_is_inside_and_one_ulp_more_is_outside(ulp):
    """x2 = 0 along every trajectory, so its slack is exactly tol + 1e-9; a lower face of x2 at
    exactly that value (row 2) is a tie (inside), one ulp above it an escape of every trajectory."""
    tol = 0.0625
    face = float(np.nextafter(tol + 1e-9, 1.0)) if ulp else tol + 1e-9

    def defect(lo, hi, box0):
        lo[2, 1] = face
        hi[2, 1] = max(hi[2, 1], face)
        return lo, hi

    r = check_tube_soundness(
        system=DRIFT, n=4, trajectories=3, seed=2, tube_fn=Spy(defect), domain=_x2_zero_domain(), tol=tol, shrink=False
    )
    assert r.success is (ulp == 0) and r.statistic == ulp


def _enclosures(face_x2):
    """Per period the hull of the exact tube on [k h, (k+1) h], with x2's lower face set to ``face_x2``."""

    def make(box0, inputs):
        U = _U(inputs)
        lo = np.array([np.minimum(U[k * S], U[(k + 1) * S]) for k in range(K)]) + box0.lower
        hi = np.array([np.maximum(U[k * S], U[(k + 1) * S]) for k in range(K)]) + box0.upper
        lo[:, 1] = face_x2
        hi[:, 1] = np.maximum(hi[:, 1], face_x2)
        return StepEnclosures(lo, hi, np.arange(K) * H, np.arange(1, K + 1) * H)

    return make


@pytest.mark.parametrize("ulp", [0, 1])
def test_dense_states_are_judged_against_the_smallest_slack_of_their_coordinates(ulp, trajectories):
    """The dense states have x2 = 0 (slack tol + 1e-9, the smallest: |x1| >= 2): an enclosure
    face of x2 at exactly that value passes, one ulp more fails every dense sample's trajectory."""
    tol = 0.0625
    face = float(np.nextafter(tol + 1e-9, 1.0)) if ulp else tol + 1e-9
    r = check_tube_soundness(
        system=DRIFT,
        n=3,
        trajectories=2,
        seed=8,
        tube_fn=Spy(enclosures=_enclosures(face)),
        domain=_x2_zero_domain(),
        tol=tol,
        shrink=False,
    )
    assert r.success is (ulp == 0) and r.statistic == ulp
    d = r.details
    assert d["dense intersample states checked"] == 3 * 2 * 8 * K
    assert d["max_dense_excess (<= 0: inside)"] == face  # x2: face - 0; x1 inside its hull
    # x2 = 0 on the exact faces of the rows, x1 on its faces at the corners (up to the rounding of DOP853)
    assert d["max_relative_excess (<= 0: inside)"] == pytest.approx(0.0, abs=1e-12)
    for t in trajectories:
        dense = t["dense"]
        assert dense.size == 8 * K and np.all(np.diff(dense) >= 0) and dense.min() >= 0 and dense.max() <= K * H


def test_an_enclosure_list_without_boxes_checks_no_dense_state():
    empty = lambda box0, inputs: StepEnclosures(np.zeros((0, 2)), np.zeros((0, 2)), [], [])  # noqa: E731
    r = check_tube_soundness(system=DRIFT, n=2, trajectories=2, seed=1, tube_fn=Spy(enclosures=empty), domain=DOMAIN)
    assert r.success and r.details["dense intersample states checked"] == 0


def test_defaults_counts_tolerances_and_claims(trajectories):
    spy = Spy()
    full = check_tube_soundness(system=DRIFT, trajectories=1, tube_fn=spy, domain=DOMAIN)
    assert full.details["tubes"] == 150 and full.n == 150 and full.seed == 0
    quick = check_tube_soundness(system=DRIFT, quick=True, trajectories=1, tube_fn=spy, domain=DOMAIN)
    assert quick.details["tubes"] == 20
    assert check_tube_soundness(system=DRIFT, n=1, tube_fn=spy, domain=DOMAIN).details["trajectories_per_tube"] == 20
    q = check_tube_soundness(system=DRIFT, n=1, quick=True, tube_fn=spy, domain=DOMAIN)
    assert q.details["trajectories_per_tube"] == 10 and q.details["tolerance on the tube (relative)"] == 0.0
    assert q.claim.endswith(" at every time (validated enclosures)")
    rk4 = check_tube_soundness(system=DRIFT, n=1, trajectories=1, tube_fn=spy, domain=DOMAIN, method="rk4")
    assert rk4.details["tolerance on the tube (relative)"] == 1e-6 and rk4.claim.endswith(" (RK4 tube, sample times)")
    given = check_tube_soundness(system=DRIFT, n=1, trajectories=1, tube_fn=spy, domain=DOMAIN, method="rk4", tol=0.25)
    assert given.details["tolerance on the tube (relative)"] == 0.25
    # the same seed gives the same samples, another seed others
    one = Spy()
    check_tube_soundness(system=DRIFT, n=1, trajectories=1, tube_fn=one, domain=DOMAIN)
    zero = Spy()
    check_tube_soundness(system=DRIFT, n=1, trajectories=1, tube_fn=zero, domain=DOMAIN, seed=0)
    other = Spy()
    check_tube_soundness(system=DRIFT, n=1, trajectories=1, tube_fn=other, domain=DOMAIN, seed=1)
    np.testing.assert_array_equal(one.calls[0]["box0"].lower, zero.calls[0]["box0"].lower)
    assert not np.array_equal(one.calls[0]["box0"].lower, other.calls[0]["box0"].lower)


def test_one_trajectory_is_enough_and_the_wall_time_is_the_elapsed_time():
    import time

    t0 = time.perf_counter()
    r = check_tube_soundness(system=DRIFT, n=1, trajectories=1, tube_fn=Spy(), domain=DOMAIN)
    assert r.success and r.n == 1 and r.statistic == 0.0
    assert 0.0 <= r.wall_time <= time.perf_counter() - t0
    none = check_tube_soundness(system=DRIFT, n=0, trajectories=1, tube_fn=Spy(), domain=DOMAIN)
    assert none.n == 0 and not none.success


def test_the_progress_bar_is_off_by_default_and_cleared_when_on(capsys):
    check_tube_soundness(system=DRIFT, n=2, trajectories=1, tube_fn=Spy(), domain=DOMAIN)
    assert capsys.readouterr().err == ""
    check_tube_soundness(system=DRIFT, n=2, trajectories=1, tube_fn=Spy(), domain=DOMAIN, progress=True)
    err = capsys.readouterr().err
    assert "tubes (drift)" in err and not err.endswith("\n")


def _wrong_delta(x, u, w, xh, wh):  # claims the drift is half as fast as it is: the tube lags
    return _drift(x, u, w, speed=0.5)


def test_a_failing_default_tube_is_shrunk_and_the_counterexample_names_the_integrator():
    lagging = MixedMonotoneSystem(2, 2, 1, _drift, _wrong_delta, name="lagging drift")
    for method in ("rk4", "validated"):
        r = check_tube_soundness(system=lagging, n=1, trajectories=1, seed=0, domain=DOMAIN, method=method, dense=1)
        assert not r.success and r.statistic == 1.0
        cex = r.details["counterexample"]
        assert cex is not None and cex["method"] == method
