"""Boxes and the southeast order (Sec. 3 of the paper, eq. 1)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from verimpc import Box, se_leq, testing
from verimpc.boxes import as_vector


# ----------------------------------------------------------------------------- strategies
def boxes(n=None):
    """A whole box: random lower corner in [-100, 100]^n AND random widths up to 50 (zero
    and sub-1e-6 widths included)."""
    return testing.boxes(n, max_dim=5, bound=100.0, max_width=50.0)


@st.composite
def box_pairs(draw):
    """Two boxes of one dimension: independent, or the second derived from the first
    (shrunk inside it, shifted, or sharing faces) so that containment and overlap occur."""
    a = draw(boxes())
    n = a.n
    kind = draw(st.sampled_from(["independent", "inside", "shifted", "same", "bumped"]))
    if kind == "independent":
        b = draw(boxes(n))
    elif kind == "same":
        b = Box(a.lower.copy(), a.upper.copy())
    elif kind == "bumped":  # one face moved outwards by one ulp: no longer contained
        lo, hi = a.lower.copy(), a.upper.copy()
        j = draw(st.integers(0, n - 1))
        if draw(st.booleans()):
            hi[j] = np.nextafter(hi[j], np.inf)
        else:
            lo[j] = np.nextafter(lo[j], -np.inf)
        b = Box(lo, hi)
    else:
        t = np.array(draw(st.lists(st.floats(0, 1), min_size=n, max_size=n)))
        s = np.array(draw(st.lists(st.floats(0, 1), min_size=n, max_size=n)))
        lo = a.lower + t * a.width
        hi = lo + s * (a.upper - lo)
        if kind == "shifted":
            shift = np.array(draw(st.lists(st.floats(-2, 2), min_size=n, max_size=n)))
            lo, hi = lo + shift * (a.width + 1), hi + shift * (a.width + 1)
        b = Box(lo, np.maximum(lo, hi))
    return a, b


# ---------------------------------------------------------------------------- eq. (1)
@given(box_pairs())
def test_southeast_order_iff_containment(pair):
    """Eq. (1): for ordered pairs, (x, x') <=_SE (y, y') iff [y, y'] ⊆ [x, x']; containment
    is checked by brute force on the definition (every vertex of [y, y'] in [x, x'])."""
    a, b = pair
    brute = bool(np.all([a.contains(v) for v in b.vertices()])) if b.n <= 5 else None
    assert se_leq(a.to_embedding(), b.to_embedding()) == brute
    assert a.contains_box(b) == brute


def test_se_leq_definition_and_batch():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(500, 6))
    Bv = rng.normal(size=(500, 6))
    expected = np.all(A[:, :3] <= Bv[:, :3], axis=1) & np.all(Bv[:, 3:] <= A[:, 3:], axis=1)
    got = se_leq(A, Bv)
    assert got.shape == (500,) and got.dtype == bool
    np.testing.assert_array_equal(got, expected)
    # reflexive, and not symmetric in general
    assert se_leq(A[0], A[0]) is True
    assert se_leq([0, 0, 1, 1], [0.5, 0.5, 0.6, 0.6]) is True
    assert se_leq([0.5, 0.5, 0.6, 0.6], [0, 0, 1, 1]) is False
    assert se_leq([0, 0, 1, 1], [0, 0, 1 + 1e-15, 1]) is False
    assert se_leq([0, 0, 1, 1], [-1e-300, 0, 1, 1]) is False


def test_se_leq_bad_input():
    with pytest.raises(ValueError, match="even length 2n"):
        se_leq([0.0, 1.0, 2.0], [0.0, 1.0, 2.0])
    with pytest.raises(ValueError, match="same last dimension"):
        se_leq([0.0, 1.0], [0.0, 1.0, 2.0, 3.0])


# --------------------------------------------------------------------------- Box methods
@given(boxes())
def test_box_basic_properties(box):
    np.testing.assert_array_equal(box.width, box.upper - box.lower)
    np.testing.assert_allclose(box.center, (box.lower + box.upper) / 2)
    assert box.contains(box.center) and box.contains(box.lower) and box.contains(box.upper)
    assert box.contains_box(box) and box.intersects(box)
    assert len(box) == box.n == box.lower.size
    round_trip = Box.from_embedding(box.to_embedding())
    assert round_trip == box and hash(round_trip) == hash(box)
    assert box.to_embedding().shape == (2 * box.n,)
    V = box.vertices()
    assert V.shape == (2**box.n, box.n)
    assert np.all(box.contains(V))
    # every sign pattern of lower/upper appears exactly once
    pattern = (V == box.upper) & (box.width > 0)
    assert len({tuple(r) for r in pattern[:, box.width > 0]}) == 2 ** int(np.sum(box.width > 0))


@given(box_pairs())
def test_intersects_matches_brute_force(pair):
    """Closed boxes intersect iff the interval overlap is non-empty in every coordinate
    (a shared face counts); checked against the point max(lo_a, lo_b)."""
    a, b = pair
    p = np.maximum(a.lower, b.lower)
    brute = bool(a.contains(p) and b.contains(p))
    assert a.intersects(b) == brute == b.intersects(a)


def test_intersects_shared_face_and_hull():
    a = Box([0.0, 0.0], [1.0, 1.0])
    assert a.intersects(Box([1.0, 0.5], [2.0, 3.0]))  # shared face
    assert a.intersects(Box([1.0, 1.0], [2.0, 2.0]))  # shared corner
    assert not a.intersects(Box([1.0 + 1e-12, 0.0], [2.0, 1.0]))
    h = a.hull(Box([2.0, -1.0], [3.0, 0.5]))
    assert h == Box([0.0, -1.0], [3.0, 1.0])
    assert a.inflate(0.5) == Box([-0.5, -0.5], [1.5, 1.5])
    assert a.project([1]) == Box([0.0], [1.0])
    assert Box.from_point([1.0, 2.0], [0.5, 0.0]) == Box([0.5, 2.0], [1.5, 2.0])


def test_contains_tolerance_and_batch():
    a = Box([0.0, 0.0], [1.0, 1.0])
    pts = np.array([[0.5, 0.5], [1.0 + 1e-9, 0.5], [2.0, 0.0]])
    np.testing.assert_array_equal(a.contains(pts), [True, False, False])
    np.testing.assert_array_equal(a.contains(pts, tol=1e-8), [True, True, False])
    assert not a.contains_box(Box([0.0, 0.0], [1.0 + 1e-9, 1.0]))
    assert a.contains_box(Box([0.0, 0.0], [1.0 + 1e-9, 1.0]), tol=1e-8)


def test_sample_uniform_over_whole_box_and_seeded():
    box = Box([-1.0, 2.0, 5.0], [3.0, 2.5, 5.0])
    X = box.sample(0, 20000)
    assert X.shape == (20000, 3)
    assert np.all(box.contains(X))
    np.testing.assert_array_equal(X, box.sample(np.random.default_rng(0), 20000))
    # uniform: each coordinate's mean/variance match U(lower, upper) (5 sigma)
    w = box.width
    assert np.all(np.abs(X.mean(0) - box.center) <= 5 * w / np.sqrt(12 * 20000) + 1e-15)
    assert np.allclose(X.var(0), w**2 / 12, rtol=0.05, atol=1e-15)
    # covers the corners' neighbourhoods (not only the centre)
    assert np.all(X.min(0) - box.lower <= 0.01 * w + 1e-15)
    assert np.all(box.upper - X.max(0) <= 0.01 * w + 1e-15)
    assert box.sample(1, 0).shape == (0, 3)


def test_box_is_immutable():
    box = Box([0.0], [1.0])
    with pytest.raises(AttributeError):
        box.lower = np.array([2.0])
    with pytest.raises(ValueError):
        box.lower[0] = 3.0  # read-only array
    src = np.array([0.0, 1.0])
    b2 = Box(src, src + 1)
    src[0] = 5.0
    assert b2.lower[0] == 0.0  # copied, not aliased


# ----------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "lower, upper, match",
    [
        ([0.0, 2.0], [1.0, 1.0], r"inverted box: lower\[1\]"),
        ([np.nan, 0.0], [1.0, 1.0], r"lower contains NaN at index 0"),
        ([0.0, 0.0], [1.0, np.nan], r"upper contains NaN at index 1"),
        ([0.0, -np.inf], [1.0, 1.0], r"lower contains ±inf at index 1"),
        ([0.0, 0.0], [np.inf, 1.0], r"upper contains ±inf at index 0"),
        ([0.0, 0.0], [1.0, 1.0, 1.0], r"lower and upper must have the same length"),
        ([], [], r"lower must not be empty"),
        ([[0.0, 1.0]], [[1.0, 2.0]], r"lower must be a 1-D vector"),
    ],
)
def test_box_bad_input(lower, upper, match):
    with pytest.raises(ValueError, match=match):
        Box(lower, upper)


def test_box_bad_input_types_and_allow_inf():
    with pytest.raises(TypeError, match="lower must be a numeric vector"):
        Box(["a", "b"], [1.0, 2.0])
    unbounded = Box([0.0, -np.inf], [1.0, np.inf], allow_inf=True)
    assert unbounded.contains([0.5, 1e300])
    with pytest.raises(ValueError, match="unbounded"):
        unbounded.sample(0, 3)
    with pytest.raises(ValueError, match="k must be a non-negative integer"):
        Box([0.0], [1.0]).sample(0, -1)
    with pytest.raises(ValueError, match="point must have last dimension 2"):
        Box([0.0, 0.0], [1.0, 1.0]).contains([1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="other has dimension 1, expected 2"):
        Box([0.0, 0.0], [1.0, 1.0]).contains_box(Box([0.0], [1.0]))
    with pytest.raises(TypeError, match="other must be a Box"):
        Box([0.0], [1.0]).intersects([0.0, 1.0])
    with pytest.raises(ValueError, match="a must have even length 2n"):
        Box.from_embedding([0.0, 1.0, 2.0])
    with pytest.raises(ValueError, match="radius must be non-negative"):
        Box.from_point([0.0], -1.0)
    with pytest.raises(ValueError, match="x0 must have length 3"):
        as_vector([1.0, 2.0], "x0", size=3)
