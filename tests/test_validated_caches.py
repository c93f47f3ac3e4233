"""The caches of the validated certificates: step functions shared by systems with the
same embedding graph (and only by them), tables that follow the GP data inside a tube,
bounds asked once per state box."""

import numpy as np

from verimpc import Box, embedding_tube
from verimpc.gp import DisturbanceModel, GaussianProcess, TabulatedBounds
from verimpc.models import boat, planar_multirotor
from verimpc.models.fields import BOAT_GP, boat_river
from verimpc.mpc import verify_plan
from verimpc.validated import integrator as integrator_module
from verimpc.validated import native, step_function
from verimpc.validated.graph import trace_embedding

BOX0 = Box([0.0, 0.0, 0.1, 0.0, 0.02, 0.0], [0.02, 0.02, 0.12, 0.01, 0.02, 0.0])
U = np.tile([9.81, 0.1], (3, 1))
W = Box([-0.3, -0.2], [0.3, 0.2])


def _arrays(tube) -> bytes:
    return b"".join(
        np.asarray(a, dtype=float).tobytes()
        for a in (tube.lower, tube.upper, tube.enclosures.lower, tube.enclosures.upper)
    )


def _tube(system, w=W, box0=BOX0):
    return embedding_tube(system, box0, U, 0.1, w, substeps=2, method="validated")


def test_equal_graphs_share_one_step_function_and_only_they():
    """Two multirotors built separately (distinct closures) share the step function; one
    with another gravity (another constant in the graph) gets its own, whose tube is the
    tube of that system alone (computed again with every cache emptied)."""
    a, b, c = planar_multirotor(), planar_multirotor(), planar_multirotor(gravity=5.0)
    assert a is not b and a.f is not b.f
    D = frozenset({4, 5})
    assert step_function(a, D) is step_function(b, D)
    assert step_function(c, D) is not step_function(a, D)
    assert step_function(c, D).key != step_function(a, D).key
    assert step_function(c, D).key == native.graph_key(trace_embedding(c, D))
    ta, tc = _tube(a), _tube(c)
    assert _arrays(ta) != _arrays(tc)  # gravity matters: a stale function would give ta
    with integrator_module._CACHE_LOCK:
        integrator_module._BY_KEY.clear()
        integrator_module._CACHE.clear()
    assert _arrays(_tube(c)) == _arrays(tc)
    assert _arrays(_tube(planar_multirotor())) == _arrays(ta)


def test_graph_key_covers_the_sources():
    g = trace_embedding(boat())
    key = native.graph_key(g)
    saved = native._SOURCE_DIGEST
    try:
        native._SOURCE_DIGEST = b"another version of the arithmetic"
        assert native.graph_key(g) != key
    finally:
        native._SOURCE_DIGEST = saved
    assert native.graph_key(g) == key


def _boat_model() -> DisturbanceModel:
    gx, gy = boat_river()
    m = DisturbanceModel([GaussianProcess(*BOAT_GP), GaussianProcess(*BOAT_GP)], [2, 3], ["g_x", "g_y"])
    for x, y in [(-1.0, 13.0), (0.0, 14.0), (1.0, 15.0), (4.0, 2.0)]:
        m.observe([0.0, 0.0, x, y], [float(gx(np.array([x]))), float(gy(np.array([y])))])
    return m


BOAT_DOMAIN = Box([-10.0, -20.0, -6.0, -8.0], [10.0, 20.0, 16.0, 18.0])
BOAT_BOX = Box([0.0, 0.0, 0.0, 0.0], [0.1, 0.1, 0.1, 0.1])


def test_tube_follows_the_model_data():
    """The same bounds object after new observations: the certificate sees the new data
    (bitwise the tube of bounds built from scratch on them) — a table or bounds kept from
    the first tube would give the first tube again."""
    model = _boat_model()
    wb = TabulatedBounds(model, BOAT_DOMAIN).w_bounds(2.0)
    u = np.tile([1.0, 0.5], (4, 1))
    first = embedding_tube(boat(), BOAT_BOX, u, 0.2, wb, substeps=2, method="validated")
    for x in np.linspace(-0.5, 0.6, 6):  # data where the tube goes: the bounds tighten
        model.observe([0.0, 0.0, x, x], [0.4, -0.3])
    second = embedding_tube(boat(), BOAT_BOX, u, 0.2, wb, substeps=2, method="validated")
    fresh = TabulatedBounds(model, BOAT_DOMAIN).w_bounds(2.0)
    ref = embedding_tube(boat(), BOAT_BOX, u, 0.2, fresh, substeps=2, method="validated")
    assert first.success and second.success
    assert _arrays(second) == _arrays(ref)
    assert _arrays(second) != _arrays(first)
    # the certificate: the same verdict and numbers as with the fresh bounds
    c1 = verify_plan(boat(), BOAT_BOX, u, h=0.2, substeps=1, w_bounds=wb, refine=2)
    c2 = verify_plan(boat(), BOAT_BOX, u, h=0.2, substeps=1, w_bounds=fresh, refine=2)
    assert (c1.success, c1.status, c1.message) == (c2.success, c2.status, c2.message)
    assert _arrays(c1.tube) == _arrays(c2.tube)


def test_bounds_are_asked_once_per_state_box(monkeypatch):
    """Retries of a step on the same state box reuse its bounds (eq. 11 evaluates them once
    per box); a grown box is asked again.  The bounds depend on the box, so the tube is the
    tube of the callable itself."""
    guesses = [0]
    initial = integrator_module._Integrator._initial_state_guess

    def counted(self, lo, hi):
        guesses[0] += 1  # once per step attempt (try_step) with state-dependent bounds
        return initial(self, lo, hi)

    monkeypatch.setattr(integrator_module._Integrator, "_initial_state_guess", counted)
    model = _boat_model()
    wb = TabulatedBounds(model, BOAT_DOMAIN).w_bounds(2.0)
    asked: list = []

    def counting(lower, upper):
        asked.append((np.array(lower), np.array(upper)))
        return wb(lower, upper)

    u = np.array([[2.0, 1.0], [-2.0, -1.0], [2.0, -1.0]])  # input jumps: retries of the guess
    tube = embedding_tube(boat(), BOAT_BOX, u, 0.2, counting, substeps=4, method="validated")
    attempts = guesses[0]
    assert tube.success
    ref = embedding_tube(boat(), BOAT_BOX, u, 0.2, wb, substeps=4, method="validated")
    assert _arrays(tube) == _arrays(ref)
    assert len(asked) < tube.extra["step_calls"]  # some retries used the bounds they had
    assert len(asked) > attempts  # grown boxes were asked again (one first box per attempt)
    for (l0, u0), (l1, u1) in zip(asked, asked[1:], strict=False):
        assert not (np.array_equal(l0, l1) and np.array_equal(u0, u1))


def test_graph_key_is_the_key_of_the_imported_code(monkeypatch):
    """The sources are hashed once, at import: a file edited while a process runs does not
    change its keys (formerly each key re-read the files, so a process still running the
    old code stored its step functions under the new code's key, for the next process to
    load)."""
    import pathlib

    g = trace_embedding(boat())
    key = native.graph_key(g)
    monkeypatch.setattr(pathlib.Path, "read_bytes", lambda self: b"edited after the import")
    assert native.graph_key(g) == key


def test_valid_bounds_rejects_non_finite_and_unordered():
    ok = integrator_module._valid_bounds
    assert ok(np.array([-1.0, 0.0, 1.0, 0.0]), 2)  # equal ends are a point
    for bad in ([np.nan, 0.0, 1.0, 1.0], [0.0, 0.0, np.inf, 1.0], [-np.inf, 0.0, 1.0, 1.0], [0.0, 2.0, 1.0, 1.0]):
        assert not ok(np.array(bad), 2), bad
    assert not ok(np.array([0.0, 0.0, 1.0, np.nan]), 2)
