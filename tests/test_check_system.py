"""``proofs_checks.check_system`` and ``verimpc check --system``: a user's own system or problem,
its sampling domain (TOML), counterexamples that really violate the property, bad input."""

from __future__ import annotations

import dataclasses
import functools
import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from proofs_checks import check_system, load_object, replay
from proofs_checks.check_system import SystemSpecError, system_check_names
from proofs_checks.domain import SamplingDomain, default_domain, domain_from_mapping, load_domain, resolve_domain
from proofs_checks.result import jsonable
from verimpc.boxes import Box
from verimpc.cli import main
from verimpc.reach import embedding_tube
from verimpc.system import MixedMonotoneSystem

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "your_own_system.py"
EXAMPLE_DOMAIN = ROOT / "examples" / "unicycle_domain.toml"

#: A pendulum with a hand-written decomposition; ``SWAP`` swaps the min and the max of
#: sin over the angle interval in the lower bound of the velocity's rate.
PENDULUM = """
from verimpc.backend import backend_of
from verimpc.decomposition import d_sin
from verimpc.system import MixedMonotoneSystem

SWAP = {swap}


def f(x, u, w):
    B = backend_of(x, u, w)
    theta, omega = B.split(x, 2)
    return B.stack([omega, -B.sin(theta) + B.split(u, 1)[0] + B.split(w, 1)[0]])


def delta(x, u, w, xh, wh):
    B = backend_of(x, u, w, xh, wh)
    theta, omega = B.split(x, 2)
    theta_h, _omega_h = B.split(xh, 2)
    # -sin over the interval between theta and theta_h: its minimum is -(max of sin),
    # d_sin(theta_h, theta); the bug takes d_sin(theta, theta_h), the minimum of sin
    lower = -d_sin(theta, theta_h) if SWAP else -d_sin(theta_h, theta)
    return B.stack([omega, lower + B.split(u, 1)[0] + B.split(w, 1)[0]])


def pendulum():
    return MixedMonotoneSystem(2, 1, 1, f, delta, name="pendulum" + (" (swapped)" if SWAP else ""))


def not_a_system():
    return {{"n": 2}}


def broken():
    raise RuntimeError("the model needs a parameter file")


NOT_CALLABLE = 3
"""

DOMAIN = """
h = 0.2
K = 3
[state]
lower = [-3.0, -2.0]
upper = [3.0, 2.0]
[input]
lower = [-1.0]
upper = [1.0]
[disturbance]
lower = [-0.2]
upper = [0.2]
[samples]
decomposition = 3000
embedding_pairs = 15
tubes = 6
trajectories = 4
"""


@pytest.fixture
def pendulum_module(tmp_path):
    def make(swap: bool) -> Path:
        path = tmp_path / ("pendulum_swapped.py" if swap else "pendulum_ok.py")
        path.write_text(PENDULUM.format(swap=swap))
        return path

    return make


@pytest.fixture
def domain_file(tmp_path):
    path = tmp_path / "pendulum.toml"
    path.write_text(DOMAIN)
    return path


def _cli(argv, capsys):
    code = main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


# ============================================================================ the example's unicycle
def test_cli_check_system_passes_on_the_example_unicycle(tmp_path, capsys):
    out = tmp_path / "res"
    code, printed, _err = _cli(
        ["check", "--system", f"{EXAMPLE}:unicycle", "--domain", str(EXAMPLE_DOMAIN), "--quick", "--out", str(out)],
        capsys,
    )
    assert code == 0, printed
    data = json.loads((out / "checks.json").read_text())
    status = {c["name"]: c["status"] for c in data["checks"]}
    assert status == {
        "decomposition": "passed",
        "embedding_order": "passed",
        "tube_soundness": "passed",
        "assumption1": "not-applicable",
        "theorem1": "not-applicable",
    }
    assert "NOT APPLICABLE" in printed and "unicycle_domain.toml" in printed
    dom = data["checks"][0]["details"]["domain"]
    assert dom["state"]["upper"] == [4.0, 4.0, 3.2] and dom["h"] == 0.3
    assert dom["tube"]["input"] == dom["input"]  # [tube.input] left out: the [input] ranges
    assert dom["defaults_used"] == []  # the file gives every part


def test_example_factories_load():
    good, bad = load_object(f"{EXAMPLE}:unicycle"), load_object(f"{EXAMPLE}:wrong_unicycle")
    assert isinstance(good, MixedMonotoneSystem) and (good.n, good.m, good.p) == (3, 2, 2)
    x, u, w = np.array([0.1, -0.2, 0.4]), np.array([0.7, 0.3]), np.array([0.01, -0.02])
    np.testing.assert_allclose(bad.delta(x, u, w, x, w), good.f(x, u, w), atol=1e-12)  # (1) holds for both


# ============================================================================ counterexamples
def _independent_decomposition_violation(system: MixedMonotoneSystem, cex: dict) -> float:
    """Re-evaluate conditions (2)-(4) from the stored points with the module's own delta."""
    i = cex["component"]
    var = cex["varied"][0].split("[")[0]
    a = {k: np.array(v, dtype=float) for k, v in cex["a"].items()}
    b = {k: np.array(v, dtype=float) for k, v in cex["b"].items()}
    changed = [k for k in a if not np.array_equal(a[k], b[k])]
    assert changed == [var] and np.all(b[var] >= a[var])  # one variable, increased
    da = float(np.asarray(system.delta(a["x"], a["u"], a["w"], a["xh"], a["wh"]))[i])
    db = float(np.asarray(system.delta(b["x"], b["u"], b["w"], b["xh"], b["wh"]))[i])
    # x, w: delta_i must not decrease (condition 2, 4); xh, wh: must not increase (3, 4)
    return (da - db) if var in ("x", "w") else (db - da)


def _independent_tube_escape(system: MixedMonotoneSystem, cex: dict) -> float:
    """Recompute the tube and the true trajectory (scipy, constant disturbance) of an eq. (9)
    counterexample; the largest distance of the true state outside the tube's box."""
    assert cex["disturbance"]["kind"] == "constant"
    w = np.array(cex["disturbance"]["value"], dtype=float)
    box0, W = Box(*cex["box0"]), Box(*cex["W"])
    x0 = np.array(cex["x0"], dtype=float)
    assert box0.contains(x0) and W.contains(w)
    inputs = np.array(cex["inputs"], dtype=float)
    h = float(cex["h"])
    tube = embedding_tube(system, box0, inputs, h, W)
    per = (len(tube) - 1) // len(inputs)
    x, states = x0, [x0]
    for k, u in enumerate(inputs):
        t = k * h + h * np.arange(1, per + 1) / per
        sol = solve_ivp(lambda _t, s, u=u: system.f(s, u, w), (k * h, (k + 1) * h), x, t_eval=t, rtol=1e-11, atol=1e-12)
        states.extend(sol.y.T)
        x = sol.y[:, -1]
    states = np.array(states)
    r = cex["row"]
    np.testing.assert_allclose(states[r], cex["state"], atol=1e-6)
    # outside the box [lower, upper], and outside its hull even if the box is inverted (empty)
    lo, hi = np.minimum(tube.lower[r], tube.upper[r]), np.maximum(tube.lower[r], tube.upper[r])
    return float(np.max(np.maximum(lo - states[r], states[r] - hi)))


def test_cli_swapped_min_max_fails_with_counterexamples_that_violate(pendulum_module, domain_file, tmp_path, capsys):
    module = pendulum_module(swap=True)
    out = tmp_path / "res"
    code, printed, _err = _cli(
        ["check", "--system", f"{module}:pendulum", "--domain", str(domain_file), "--quick", "--out", str(out)], capsys
    )
    assert code == 1
    data = json.loads((out / "checks.json").read_text())
    status = {c["name"]: c["status"] for c in data["checks"]}
    assert status["decomposition"] == "failed" and status["tube_soundness"] == "failed"
    assert "counterexample of decomposition" in printed
    system = load_object(f"{module}:pendulum")
    dec = json.loads((out / "counterexample_decomposition.json").read_text())
    assert dec["property"] == "decomposition" and len(dec["varied"]) == 1  # reduced to one coordinate
    amount = _independent_decomposition_violation(system, dec)
    assert amount > 1e-6 and amount == pytest.approx(dec["amount"], rel=1e-9)
    tube = json.loads((out / "counterexample_tube_soundness.json").read_text())
    assert _independent_tube_escape(system, tube) > 1e-4
    # (the check's tube is the validated one: its shrunk box need not collapse omega as the RK4 one did)
    assert len(tube["inputs"]) <= 3


def test_correct_pendulum_passes(pendulum_module, domain_file):
    results = check_system(load_object(f"{pendulum_module(swap=False)}:pendulum"), domain=domain_file)
    assert [r.status for r in results] == ["passed"] * 3 + ["not-applicable"] * 2
    assert all(r.details["counterexample"] is None for r in results[:3])


def test_embedding_counterexample_violates(pendulum_module, domain_file):
    system = load_object(f"{pendulum_module(swap=True)}:pendulum")
    (res,) = check_system(system, domain=domain_file, only=["embedding_order"])
    assert res.status == "failed"
    cex = res.details["counterexample"]
    outer, inner = Box(*cex["outer_box0"]), Box(*cex["inner_box0"])
    W, Wi = Box(*cex["W"]), Box(*cex["W_inner"])
    assert outer.contains_box(inner) and W.contains_box(Wi)  # nested, as eq. (8) presumes
    T = embedding_tube(system, outer, np.array(cex["inputs"]), cex["h"], W)
    Ti = embedding_tube(system, inner, np.array(cex["inputs"]), cex["h"], Wi)
    scale = 1.0 + np.maximum(np.abs(T.lower), np.abs(T.upper))
    poke = np.max(np.maximum(T.lower - Ti.lower, Ti.upper - T.upper) / scale)
    assert poke > 1e-5 and poke == pytest.approx(cex["amount"], rel=1e-9)


def test_condition_one_counterexample(pendulum_module):
    good = load_object(f"{pendulum_module(swap=False)}:pendulum")

    def offset(x, u, w, xh, wh):  # 1e-3 added to the velocity row: delta(x, u, w, x, w) != f(x, u, w)
        d = np.array(good.delta(x, u, w, xh, wh), dtype=float)
        d[..., 1] += 1e-3
        return d

    system = dataclasses.replace(good, delta=offset)
    (res,) = check_system(system, only=["decomposition"], domain={"samples": {"decomposition": 500}})
    cex = res.details["counterexample"]
    assert res.status == "failed" and cex["condition"].startswith("(1)") and cex["component"] == 1
    p = {k: np.array(v, dtype=float) for k, v in cex["point"].items()}
    gap = np.asarray(system.delta(p["x"], p["u"], p["w"], p["x"], p["w"])) - np.asarray(
        system.f(p["x"], p["u"], p["w"])
    )
    assert gap[1] == pytest.approx(1e-3, rel=1e-6) and gap[0] == 0.0
    assert np.all(p["x"] == 0.0) and np.all(p["u"] == 0.0)  # shrunk to the simplest point


@pytest.mark.parametrize("swap", [False, True])
def test_systems_without_inputs_or_disturbances(swap):
    """``m = p = 0``: ``x' = (x2, -sin x1)``; the swapped decomposition fails all three checks,
    and each counterexample survives a JSON round trip and replays."""
    from verimpc.backend import backend_of
    from verimpc.decomposition import d_sin

    def f(x, u, w):
        B = backend_of(x)
        a, b = B.split(x, 2)
        return B.stack([b, -B.sin(a)])

    def delta(x, u, w, xh, wh):
        B = backend_of(x, xh)
        a, b = B.split(x, 2)
        ah, _bh = B.split(xh, 2)
        return B.stack([b, -(d_sin(a, ah) if swap else d_sin(ah, a))])

    system = MixedMonotoneSystem(2, 0, 0, f, delta, name="oscillator")
    results = check_system(system, only=["decomposition", "embedding_order", "tube_soundness"])
    assert [r.status for r in results] == ["failed" if swap else "passed"] * 3
    for r in results:
        cex = r.details["counterexample"]
        assert (cex is None) != swap
        if swap:
            again = replay(system, json.loads(json.dumps(jsonable(cex))))
            assert again["violates"] and again["amount"] == pytest.approx(cex["amount"], rel=1e-6)


# ============================================================================ not applicable
def test_only_a_problem_check_on_a_system(pendulum_module, tmp_path, capsys):
    module = pendulum_module(swap=False)
    code, _out, err = _cli(["check", "--system", f"{module}:pendulum", "--only", "assumption1"], capsys)
    assert code == 2 and "does not apply" in err and "SafeExplorationProblem" in err and "Traceback" not in err
    (res,) = check_system(load_object(f"{module}:pendulum"), only=["theorem1"])
    assert res.status == "not-applicable" and not res.success and not res.counts_as_failure
    with pytest.raises(ValueError, match="unknown system check"):
        check_system(load_object(f"{module}:pendulum"), only=["nope"])
    code, _out, err = _cli(["check", "--system", f"{module}:pendulum", "--only", "nope"], capsys)
    assert code == 2 and "unknown system check" in err
    code, out, _err = _cli(["check", "--system", f"{module}:pendulum", "--list"], capsys)
    assert code == 0 and "assumption1" in out and "needs a problem" in out


def test_problem_assumption1_passes_and_a_failing_one_reports_its_start_box(capsys, tmp_path):
    code, printed, _err = _cli(
        ["check", "--system", "verimpc.models:icy_vehicle_problem", "--only", "assumption1", "--out", str(tmp_path)],
        capsys,
    )
    assert code == 0 and "no --domain given" in printed and "icy vehicle" in printed
    from verimpc.algorithms import verify_safety_controller
    from verimpc.models import icy_vehicle_problem
    from verimpc.models.icy_vehicle import icy_pi_safe

    # a slightly wrong safety controller: brakes with a tenth of the gain (a = -10 v)
    problem = dataclasses.replace(icy_vehicle_problem(), pi_safe=functools.partial(icy_pi_safe, gain=10.0))
    (res,) = check_system(problem, only=["assumption1"])
    assert res.status == "failed" and res.statistic < 0
    cex = res.details["counterexample"]
    box = Box(*cex["start_box"])
    assert problem.safe_set.contains_box(box) and cex["bisections"] > 0
    rep = verify_safety_controller(problem, problem.D, region=box)  # its own default (sound) GP bounds
    assert not rep.success and rep.min_separation < 0  # the reported start box really fails


@pytest.mark.slow
def test_problem_short_algorithm1_run_is_audited():
    from verimpc.models import icy_vehicle_problem

    (res,) = check_system(icy_vehicle_problem(), only=["theorem1"], domain={"samples": {"algorithm1_steps": 2}})
    assert res.status == "passed" and res.details["max_steps"] == 2 and "verified" in res.details["assumption1"]


# ============================================================================ bad input
@pytest.mark.parametrize(
    ("text", "message"),
    [
        (DOMAIN.replace("upper = [3.0, 2.0]", "upper = [3.0, -2.5]"), "lower[1] = -2 > upper[1] = -2.5"),
        (DOMAIN.replace("lower = [-0.2]", "lower = [nan]"), "disturbance.lower[0] = nan is not a finite number"),
        (
            DOMAIN.replace("lower = [-3.0, -2.0]", "lower = [-3.0, -2.0, 0.0]"),
            "state: lower has 3 entries, upper has 2",
        ),
        (DOMAIN.replace("upper = [1.0]", "upper = [1.0, 2.0]"), "input: lower has 1 entries, upper has 2"),
        (DOMAIN.replace("h = 0.2", "h = -0.2"), "h must be a positive finite number"),
        (DOMAIN.replace("K = 3", "K = 0"), "K must be a positive integer"),
        (DOMAIN.replace("[state]", "[stat]"), "unknown key(s) stat"),
        (DOMAIN.replace("tubes = 6", "tubez = 6"), "unknown key 'tubez'"),
        (DOMAIN.replace("h = 0.2", "h = "), "invalid TOML"),
    ],
)
def test_domain_file_errors(text, message, pendulum_module, tmp_path, capsys):
    module = pendulum_module(swap=False)
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    code, _out, err = _cli(["check", "--system", f"{module}:pendulum", "--domain", str(bad)], capsys)
    assert code == 2 and message in err and str(bad) in err
    assert err.count("\n") == 1 and "Traceback" not in err
    with pytest.raises(ValueError, match="bad.toml"):
        load_domain(bad, load_object(f"{module}:pendulum"))


def test_missing_domain_file_and_domain_without_system(pendulum_module, tmp_path, capsys):
    module = pendulum_module(swap=False)
    missing = tmp_path / "nope.toml"
    code, _out, err = _cli(["check", "--system", f"{module}:pendulum", "--domain", str(missing)], capsys)
    assert code == 2 and "cannot be read" in err
    code, _out, err = _cli(["check", "--domain", str(missing)], capsys)
    assert code == 2 and "--domain needs --system" in err
    code, _out, err = _cli(["check", "--system", f"{module}:pendulum", "--n", "10"], capsys)
    assert code == 2 and "[samples]" in err


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("no_colon_here", "must be MODULE:FACTORY"),
        ("verimpc_no_such_module_xyz:make", "cannot import module 'verimpc_no_such_module_xyz'"),
        ("{file}:missing", "has no attribute 'missing' (it defines: broken, delta, f, not_a_system, pendulum)"),
        ("{file}:not_a_system", "returned a dict; expected a MixedMonotoneSystem"),
        ("{file}:broken", "raised RuntimeError: the model needs a parameter file"),
        ("{file}:NOT_CALLABLE", "is a int, neither callable"),
        ("{dir}/nope.py:pendulum", "no such file"),
    ],
)
def test_factory_errors(spec, message, pendulum_module, capsys):
    module = pendulum_module(swap=False)
    spec = spec.format(file=module, dir=module.parent)
    code, _out, err = _cli(["check", "--system", spec], capsys)
    assert code == 2 and message in err, err
    assert err.count("\n") == 1 and "Traceback" not in err
    with pytest.raises(SystemSpecError, match="MODULE:FACTORY|cannot import|has no|returned|raised|neither|no such"):
        load_object(spec)


def test_check_system_rejects_other_objects():
    with pytest.raises(TypeError, match="MixedMonotoneSystem"):
        check_system("boat")


# ============================================================================ the domain
def test_domain_defaults_are_reported(pendulum_module):
    system = load_object(f"{pendulum_module(swap=False)}:pendulum")
    dom = default_domain(system)
    assert dom.x[0].tolist() == [-3.0, -3.0] and "defaults used" in dom.describe() and "generic" in dom.source
    (res,) = check_system(system, only=["decomposition"])
    assert "generic" in res.details["domain"]["source"] and "state" in res.details["domain"]["defaults_used"]
    part = domain_from_mapping({"state": {"lower": [0, 0], "upper": [1, 1]}}, dom)
    assert part.tube_x[1].tolist() == [1.0, 1.0]  # the tube ranges follow the given state ranges
    assert "state" not in part.defaults_used and "input" in part.defaults_used and "h" in part.defaults_used
    legacy = resolve_domain(system, {"x": ([0, 0], [1, 1]), "h": 0.5})
    assert legacy.h == 0.5 and legacy.u[0].tolist() == [-3.0] and "h" not in legacy.defaults_used
    with pytest.raises(ValueError, match="the state ranges have 2 entries, the system has n = 3"):
        resolve_domain(load_object(f"{EXAMPLE}:unicycle"), dom)


@st.composite
def _ranges(draw, size):
    lo = np.array(draw(st.lists(st.floats(-1e3, 1e3), min_size=size, max_size=size)), dtype=float)
    width = np.array(draw(st.lists(st.floats(0, 1e3), min_size=size, max_size=size)), dtype=float)
    return lo.tolist(), (lo + width).tolist()


@given(
    n=st.integers(1, 4),
    m=st.integers(0, 2),
    p=st.integers(0, 2),
    data=st.data(),
    h=st.floats(1e-3, 10.0),
    K=st.integers(1, 20),
)
def test_domain_round_trips_through_the_toml_layout(n, m, p, data, h, K):
    """Property: a domain written out as its TOML layout and read back is the same domain."""
    ranges = {k: data.draw(_ranges(s)) for k, s in (("x", n), ("u", m), ("w", p))}
    tubes = {k: data.draw(_ranges(s)) for k, s in (("tube_x", n), ("tube_u", m), ("tube_w", p))}
    dom = SamplingDomain(**ranges, **tubes, h=h, K=K, samples={"tubes": 3})
    layout = {k: v for k, v in dom.to_dict().items() if k not in ("source", "defaults_used")}
    back = domain_from_mapping(layout, dom)
    for name in ("x", "u", "w", "tube_x", "tube_u", "tube_w"):
        for a, b in zip(getattr(dom, name), getattr(back, name), strict=True):
            np.testing.assert_array_equal(a, b)
    assert (back.h, back.K, back.samples, back.dimensions) == (dom.h, dom.K, {"tubes": 3}, (n, m, p))
    assert math.isfinite(back.h) and back.defaults_used == ()


def test_system_check_names():
    assert system_check_names() == ["decomposition", "embedding_order", "tube_soundness", "assumption1", "theorem1"]
