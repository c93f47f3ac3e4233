"""Malformed arguments to the rest of the public API (the entry points beyond those of
``test_power_bad_input``): each call replaces ONE argument of a valid call by a malformed
value of a drawn kind and requires a ValueError/TypeError whose message names the
argument -- never another exception, never silent acceptance."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from verimpc import Box, embedding_rhs
from verimpc.algorithms import safety_tail
from verimpc.gp import (
    DisturbanceModel,
    GaussianProcess,
    TabulatedBounds,
    disturbance_bounds,
    smoothness_constants,
    sound_bounds,
    tau_t,
)
from verimpc.mpc import hull_separation, terminal_slack
from verimpc.scalar import ScalarProblem, beta_range, realized_u1
from verimpc.testing import LinearSystem

LIN = LinearSystem(np.array([[-1.0, 0.0], [1.0, -1.0]]), np.array([[1.0], [0.0]]), np.array([[1.0], [0.0]]))
SYS = LIN.system()
GP = GaussianProcess(1.0, 1.0, 1e-4).fit([0.0, 1.0], [0.0, 0.5])
MODEL = DisturbanceModel([GP], [0])
TABLE = TabulatedBounds(MODEL, Box([0.0], [1.0]))
PROBLEM = ScalarProblem(0.0, (1.0, 2.0), GP, 3.0)


class _Opaque:
    pass


KINDS = {
    "nan": lambda v: np.full(np.shape(v), math.nan) if np.ndim(v) else math.nan,
    "wrong_shape": lambda v: np.zeros((2, 3, 2)),
    "matrix": lambda v: np.zeros((2, 3)),
    "wrong_type": lambda v: _Opaque(),
    "string": lambda v: "abc",
    "empty": lambda v: [],
    "negative": lambda v: -1.0 if not isinstance(v, int) else -1,
    "zero": lambda v: 0.0 if not isinstance(v, int) else 0,
}
VEC = ("nan", "wrong_shape", "wrong_type", "string", "empty")
POS = ("nan", "wrong_type", "string", "negative", "zero")


def _tail_problem():
    from types import SimpleNamespace

    return SimpleNamespace(
        system=SYS,
        pi_safe=lambda x: [-x[0]],
        unsafe_sets=[Box([5.0, 5.0], [6.0, 6.0])],
        safe_set=None,
        h=0.5,
        substeps=2,
    )


# entry point -> (callable taking keywords, valid keywords, {argument: kinds that must be refused})
ENTRY_POINTS = {
    # the arrays of embedding_rhs (the integrators' inner loop) are not validated: the entry
    # points that call it (embedding_tube, verify_plan) validate theirs
    "embedding_rhs": (
        embedding_rhs,
        lambda: {"system": SYS, "x": [0.0, 0.0], "xh": [1.0, 1.0], "u": [0.5], "w_lo": [0.0], "w_hi": [0.1]},
        {"system": ("wrong_type", "string", "nan")},
    ),
    "tau_t": (
        tau_t,
        lambda: {"t": 2, "eta": 0.05, "n": 1, "p": 1, "a": 1.0, "b": 2.0, "r": 14.0},
        {"t": POS, "eta": POS, "r": POS, "b": ("nan", "wrong_type", "string", "negative", "zero")},
    ),
    "DisturbanceModel": (
        DisturbanceModel,
        lambda: {"gps": [GP], "inputs": [0]},
        {
            "gps": ("wrong_type", "string", "empty", "nan"),
            "inputs": ("nan", "wrong_type", "string", "negative", "empty"),
        },
    ),
    "TabulatedBounds": (
        lambda model, domain, **kw: TabulatedBounds(model, domain, **kw),
        lambda: {"model": MODEL, "domain": Box([0.0], [1.0]), "spacing": 0.1},
        {"model": ("wrong_type", "string", "nan"), "domain": ("wrong_type", "string", "nan"), "spacing": POS},
    ),
    "TabulatedBounds.bounds": (
        TABLE.bounds,
        lambda: {"lower": [0.2], "upper": [0.4], "beta_lo": 2.0},
        {"lower": VEC + ("matrix",), "upper": VEC + ("matrix",), "beta_lo": ("nan", "wrong_type", "string")},
    ),
    "disturbance_bounds": (
        disturbance_bounds,
        lambda: {"model": MODEL, "lower": [0.2], "upper": [0.4], "beta_lo": 2.0},
        {"model": ("wrong_type", "string", "nan"), "lower": VEC + ("matrix",), "upper": VEC + ("matrix",)},
    ),
    "sound_bounds": (
        lambda **kw: sound_bounds(kw.pop("model"), **kw)([0.2], [0.4]),
        lambda: {"model": MODEL, "beta": 2.0},
        {"model": ("wrong_type", "string", "nan"), "beta": ("nan", "wrong_type", "string")},
    ),
    "smoothness_constants": (
        smoothness_constants,
        lambda: {"gp": GP, "d": 1},
        {"gp": ("wrong_type", "string", "nan"), "d": ("nan", "wrong_type", "string", "negative", "zero")},
    ),
    "beta_range": (
        beta_range,
        lambda: {"problem": PROBLEM, "strategy": "Optimism"},
        {"problem": ("wrong_type", "string", "nan"), "strategy": ("wrong_type", "string", "nan")},
    ),
    "realized_u1": (
        realized_u1,
        lambda: {"problem": PROBLEM, "x1": 0.5, "g1": 0.1},
        {"x1": ("nan", "wrong_type", "string"), "g1": ("nan", "wrong_type", "string")},
    ),
    "hull_separation": (
        hull_separation,
        lambda: {"lower": np.zeros((3, 2)), "upper": np.ones((3, 2)), "unsafe": Box([5.0, 5.0], [6.0, 6.0])},
        {
            "lower": ("nan", "wrong_shape", "string", "empty", "matrix"),
            "upper": ("nan", "wrong_shape", "empty", "matrix"),
        },
    ),
    "terminal_slack": (
        terminal_slack,
        lambda: {"final": Box([0.2, 0.2], [0.4, 0.4]), "target": Box([0.0, 0.0], [1.0, 1.0])},
        {"final": ("wrong_type", "string", "nan"), "target": ("wrong_type", "string", "nan")},
    ),
    "safety_tail": (
        safety_tail,
        lambda: {
            "problem": _tail_problem(),
            "box": Box([0.0, 0.0], [0.1, 0.1]),
            "steps": 2,
            "w_bounds": Box([0.0], [0.1]),
        },
        {"box": ("wrong_type", "string", "nan"), "steps": ("nan", "wrong_type", "string", "negative", "zero")},
    ),
}

CASES = sorted((ep, a, k) for ep, (_f, _v, args) in ENTRY_POINTS.items() for a, kinds in args.items() for k in kinds)


def _check(ep, arg, kind):
    fn, valid, _ = ENTRY_POINTS[ep]
    kw = valid()
    kw[arg] = KINDS[kind](kw[arg])
    try:
        out = fn(**kw)
    except (ValueError, TypeError) as exc:
        assert arg in str(exc), f"{ep}({arg}={kind}): message does not name {arg!r}: {exc}"
        return
    except Exception as exc:  # noqa: BLE001
        pytest.fail(f"{ep}({arg}={kind}) raised {type(exc).__name__}: {exc}")
    pytest.fail(f"{ep}({arg}={kind}) was accepted and returned {type(out).__name__}")


@given(st.sampled_from(CASES))
@settings(max_examples=60)
def test_malformed_arguments_raise_a_named_error(case):
    _check(*case)


@pytest.mark.parametrize(("ep", "arg", "kind"), CASES)
def test_every_case_once(ep, arg, kind):
    _check(ep, arg, kind)


def test_the_valid_calls_are_accepted():
    for fn, valid, _ in ENTRY_POINTS.values():
        fn(**valid())
