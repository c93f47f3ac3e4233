"""Malformed arguments to every public constructor and entry point give a ValueError or
TypeError whose message names the argument -- never another exception, never silent
acceptance.

Each entry point is listed with a builder of valid keyword arguments; the property test
replaces ONE argument by a malformed value of a drawn kind (NaN, inf, a wrong shape, a
wrong type, an empty value, an inverted box, a negative or zero count) and requires the
named error.  Kinds that are legitimately accepted for an argument (an infinite input
bound, for instance) are excluded per argument, with the reason.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from verimpc import Box, MixedMonotoneSystem, embedding_tube
from verimpc.algorithms import verify_safety_controller
from verimpc.auto import mixed_monotone
from verimpc.boxes import as_vector
from verimpc.gp.posterior import GaussianProcess
from verimpc.mpc import verify_plan
from verimpc.scalar import ScalarProblem, plan, plan_many
from verimpc.testing import LinearSystem

LIN = LinearSystem(np.array([[-1.0, 0.0], [1.0, -1.0]]), np.array([[1.0], [0.0]]), np.array([[1.0], [0.0]]))
SYS = LIN.system()
BOX0 = Box([0.0, 0.0], [0.1, 0.1])
WBOX = Box([-0.1], [0.1])
GP = GaussianProcess(1.0, 1.0, 1e-4).fit([0.0, 1.0], [0.0, 0.5])
PROBLEM = ScalarProblem(0.0, (1.0, 2.0), GP, 3.0)


class _NotANumber:
    pass


# malformed values by kind; each is a function of the valid value (to keep its shape)
KINDS = {
    "nan": lambda v: _fill(v, math.nan),
    "inf": lambda v: _fill(v, math.inf),
    "wrong_shape": lambda v: np.zeros((2, 3, 2)),
    "wrong_type": lambda v: _NotANumber(),
    "string": lambda v: "abc",
    "empty": lambda v: [],
    "negative": lambda v: _fill(v, -1.0),
    "zero": lambda v: _fill(v, 0.0),
}


def _fill(v, value):
    if isinstance(v, Box):
        return Box(np.full(v.n, value), np.full(v.n, value), allow_inf=True) if not math.isnan(value) else "nan-box"
    if isinstance(v, (list, tuple, np.ndarray)):
        return np.full(np.shape(v), value)
    if isinstance(v, (int, np.integer)) and not isinstance(v, bool) and not math.isnan(value) and value != math.inf:
        return int(value)
    return value


def _inverted(v):
    assert isinstance(v, Box)
    return "inverted"  # handled in _malformed


def _malformed(kind, valid):
    if kind == "inverted":
        lo, hi = np.asarray(valid[0], dtype=float), np.asarray(valid[1], dtype=float)
        return hi + 1.0, lo
    return KINDS[kind](valid)


# entry point -> (callable, valid kwargs, {argument: kinds that must be refused})
NUMERIC = ("nan", "inf", "wrong_shape", "wrong_type", "string", "empty")
COUNT = ("nan", "inf", "wrong_type", "string", "negative", "zero")
POSITIVE = ("nan", "inf", "wrong_type", "string", "negative", "zero")

ENTRY_POINTS = {
    "Box": (Box, lambda: {"lower": [0.0, 0.0], "upper": [1.0, 1.0]}, {"lower": NUMERIC, "upper": NUMERIC}),
    "Box.from_point": (
        Box.from_point,
        lambda: {"point": [0.0, 1.0], "radius": 0.5},
        {"point": NUMERIC, "radius": ("nan", "negative", "wrong_type", "string")},
    ),
    "as_vector": (lambda value: as_vector(value, "value"), lambda: {"value": [1.0]}, {"value": NUMERIC}),
    "MixedMonotoneSystem": (
        MixedMonotoneSystem,
        lambda: {"n": 2, "m": 1, "p": 1, "f": LIN.system().f, "delta": LIN.system().delta},
        {
            "n": ("nan", "wrong_type", "string", "negative", "zero"),
            "m": ("nan", "wrong_type", "string", "negative"),
            "p": ("nan", "wrong_type", "string", "negative"),
            "f": ("wrong_type", "string", "nan"),
            "delta": ("wrong_type", "string", "nan"),
        },
    ),
    "embedding_tube": (
        embedding_tube,
        lambda: {"system": SYS, "box0": BOX0, "inputs": [[0.5]], "h": 0.1, "w_bounds": WBOX, "substeps": 2},
        {
            "system": ("wrong_type", "string", "nan"),
            "box0": ("wrong_type", "string", "nan"),
            "inputs": NUMERIC,
            "h": POSITIVE,
            "w_bounds": ("wrong_type", "string", "nan"),
            "substeps": COUNT,
        },
    ),
    "verify_plan": (
        lambda **kw: verify_plan(kw.pop("system"), kw.pop("box0"), kw.pop("inputs"), **kw),
        lambda: {"system": SYS, "box0": BOX0, "inputs": [[0.5]], "h": 0.1, "substeps": 2, "w_bounds": WBOX},
        {"h": POSITIVE, "substeps": COUNT, "refine": COUNT, "w_bounds": ("wrong_type", "string", "nan")},
    ),
    "ScalarProblem": (
        ScalarProblem,
        lambda: {"x0": 0.0, "goal": (1.0, 2.0), "gp": GP, "beta_max": 3.0},
        {
            "x0": ("nan", "inf", "wrong_type", "string", "wrong_shape"),
            "goal": ("nan", "inf", "wrong_type", "string", "empty", "inverted"),
            "gp": ("wrong_type", "string", "nan"),
            "beta_max": ("nan", "inf", "wrong_type", "string", "negative"),
            "g0": ("nan", "inf", "wrong_type", "string"),
            "u_max": ("nan", "wrong_type", "string", "negative"),
        },
    ),
    "plan": (
        plan,
        lambda: {"problem": PROBLEM, "strategy": "Optimism"},
        {
            "problem": ("wrong_type", "string", "nan"),
            "strategy": ("wrong_type", "string", "nan"),
            "grid": COUNT,
            "tol": POSITIVE,
            "max_passes": COUNT,
        },
    ),
    "plan_many": (
        plan_many,
        lambda: {"problems": [PROBLEM], "strategy": "Pessimism"},
        {"problems": ("wrong_type", "nan"), "batch": COUNT},
    ),
    "mixed_monotone": (
        mixed_monotone,
        lambda: {"f": lambda x, u, w: ca.vertcat(-x[0] + u[0], x[0] - x[1] + w[0]), "n": 2, "m": 1, "p": 1},
        {
            "f": ("wrong_type", "string", "nan"),
            "n": ("nan", "wrong_type", "string", "negative", "zero"),
            "method": ("wrong_type", "string", "nan"),
        },
    ),
    "verify_safety_controller": (
        lambda **kw: verify_safety_controller(kw.pop("problem"), kw.pop("horizon"), **kw),
        lambda: {
            "problem": _safety_problem(),
            "horizon": 2,
            "w_bounds": WBOX,
            "region": Box([0.0], [1.0]),
            "partition": [2],
        },
        {"horizon": COUNT, "partition": ("wrong_shape", "negative", "zero", "nan", "string"), "region": ("inf",)},
    ),
}


from verimpc.gp import beta_t, coverage_probability, interval_bounds, symmetric_beta  # noqa: E402

ENTRY_POINTS.update(
    {
        "GaussianProcess": (
            GaussianProcess,
            lambda: {"lengthscale": 1.0, "signal_variance": 1.0, "noise_variance": 1e-4},
            {
                "lengthscale": ("nan", "inf", "wrong_type", "string", "negative", "zero", "empty"),
                "signal_variance": ("nan", "inf", "wrong_type", "string", "negative", "zero"),
                "noise_variance": ("nan", "inf", "wrong_type", "string", "negative"),
            },
        ),
        "GaussianProcess.fit": (
            lambda X, y: GaussianProcess(1.0, 1.0, 1e-4).fit(X, y),
            lambda: {"X": [[0.0], [1.0]], "y": [0.0, 1.0]},
            {"X": ("nan", "inf", "wrong_type", "string", "empty"), "y": ("nan", "inf", "wrong_type", "string")},
        ),
        "interval_bounds": (
            interval_bounds,
            lambda: {"gp": GP, "lower": [0.0], "upper": [1.0], "beta": 2.0},
            {
                "gp": ("wrong_type", "string", "nan"),
                "lower": ("nan", "inf", "wrong_type", "string", "empty"),  # lower > upper: the same box (documented)
                "upper": ("nan", "inf", "wrong_type", "string", "empty"),
                "beta": ("nan", "inf", "wrong_type", "string"),
                "method": ("wrong_type", "string", "nan"),
            },
        ),
        "beta_t": (
            beta_t,
            lambda: {"t": 2, "eta": 0.05, "n": 1, "p": 1, "a": 1.0, "b": 2.0, "r": 14.0},
            {
                "t": ("nan", "inf", "wrong_type", "string", "zero", "negative"),
                "eta": ("nan", "inf", "wrong_type", "string", "zero", "negative"),
                "n": ("nan", "wrong_type", "string", "zero", "negative"),
                "a": ("nan", "inf", "wrong_type", "string", "zero", "negative"),
                "r": ("nan", "inf", "wrong_type", "string", "zero", "negative"),
            },
        ),
        "coverage_probability": (
            coverage_probability,
            lambda: {"beta_lo": 1.0, "beta_hi": 1.0},
            {"beta_lo": ("nan", "wrong_type", "string"), "beta_hi": ("nan", "wrong_type", "string")},
        ),
        "symmetric_beta": (
            symmetric_beta,
            lambda: {"prob": 0.5},
            {"prob": ("nan", "wrong_type", "string", "negative")},
        ),
    }
)


def _safety_problem():
    from types import SimpleNamespace

    decay = MixedMonotoneSystem(1, 1, 1, lambda x, u, w: u + w, lambda x, u, w, xh, wh: u + w)
    return SimpleNamespace(
        system=decay,
        pi_safe=lambda x: -x,
        unsafe_sets=[Box([5.0], [6.0])],
        safe_set=Box([0.0], [1.0]),
        h=0.5,
        substeps=2,
    )


CASES = sorted(
    (ep, arg, kind) for ep, (_f, _v, args) in ENTRY_POINTS.items() for arg, kinds in args.items() for kind in kinds
)


def _call(ep, arg, kind):
    fn, valid, _args = ENTRY_POINTS[ep]
    kw = valid()
    if arg == "goal" and kind == "inverted":
        kw[arg] = (2.0, 1.0)
    elif kind == "inverted":  # lower above upper
        kw["lower"], kw["upper"] = [1.5], [0.5]
    elif arg in kw:
        kw[arg] = _malformed(kind, kw[arg])
    else:  # an optional argument: malform its default-like value
        defaults = {"g0": 0.0, "u_max": 1.0, "grid": 31, "tol": 1e-3, "max_passes": 12, "batch": 4, "refine": 4,
                    "method": "natural"}  # fmt: skip
        kw[arg] = _malformed(kind, defaults[arg])
    if isinstance(kw[arg], str) and kw[arg] in ("nan-box",):
        kw[arg] = math.nan
    return fn(**kw)


def _expected_name(arg):
    return {"w_bounds": "w_bounds", "value": "value"}.get(arg, arg)


@given(st.sampled_from(CASES))
@settings(max_examples=120)
def test_malformed_arguments_raise_a_named_error(case):
    ep, arg, kind = case
    try:
        out = _call(ep, arg, kind)
    except (ValueError, TypeError) as exc:
        assert _expected_name(arg) in str(exc), f"{ep}({arg}={kind}): message does not name {arg!r}: {exc}"
        return
    except Exception as exc:  # noqa: BLE001
        pytest.fail(f"{ep}({arg}={kind}) raised {type(exc).__name__}: {exc}")
    pytest.fail(f"{ep}({arg}={kind}) was accepted and returned {type(out).__name__}")


@pytest.mark.parametrize(("ep", "arg", "kind"), CASES)
def test_every_case_once(ep, arg, kind):
    """The same table exhaustively (the property test samples it)."""
    test_malformed_arguments_raise_a_named_error.hypothesis.inner_test((ep, arg, kind))


def test_verify_plan_reports_malformed_inputs_as_a_status():
    for bad in ([[math.nan]], [[0.5, 0.5]], [], [[math.inf]]):
        cert = verify_plan(SYS, BOX0, bad, h=0.1, substeps=2, w_bounds=WBOX)
        assert not cert.success and cert.status == "invalid-inputs" and "input" in cert.message


def test_mixed_monotone_says_how_many_components_f_must_return():
    with pytest.raises(ValueError, match=r"must return 2 components \(n = 2\), got shape \(3, 1\)"):
        mixed_monotone(lambda x, u, w: ca.vertcat(x[0], x[1], u[0]), 2, 1, 1)
    with pytest.raises(ValueError, match=r"must return 2 components \(n = 2\), got shape \(1, 1\)"):
        mixed_monotone(lambda x, u, w: x[0] * u[0], 2, 1, 1)
    x, u, w = ca.SX.sym("x", 2), ca.SX.sym("u", 1), ca.SX.sym("w", 1)
    F = ca.Function("F", [x, u, w], [ca.vertcat(x, u)])
    with pytest.raises(ValueError, match="must return 2 components"):
        mixed_monotone(F, 2, 1, 1)
    with pytest.raises(ValueError, match=r"input 1 \(u\) of f must have 2 elements"):
        mixed_monotone(F, 2, 2, 1)
