"""The fast paths of TabulatedBounds used by the validated certificates: the fused 1-D
query (``_Component.query_1d``) is bitwise the composition of ``cover``, ``edge`` and
``range_1d`` it replaces, ``TabulatedWBounds._stacked_bounds`` is bitwise the
concatenation of the public call, and both follow the model's data."""

import casadi as ca
import numpy as np
import pytest

from verimpc.boxes import Box
from verimpc.gp import DisturbanceModel, GaussianProcess, TabulatedBounds

DOMAIN = Box([-3.0, -4.0, -2.0], [3.0, 4.0, 2.0])


def _model(seed: int, t: int = 12) -> DisturbanceModel:
    rng = np.random.default_rng(seed)
    g1 = GaussianProcess(rng.uniform(0.6, 2.0), rng.uniform(0.5, 4.0), 10 ** rng.uniform(-5, -2))
    g1.fit(rng.uniform(-4, 4, (t, 1)), rng.uniform(-2, 2, t))
    g2 = GaussianProcess(rng.uniform(0.6, 2.0), rng.uniform(0.5, 3.0), 10 ** rng.uniform(-4, -2))
    g2.fit(rng.uniform(-3, 3, (t, 1)), rng.uniform(-2, 2, t))
    g3 = GaussianProcess(rng.uniform(0.8, 2.0, 2), rng.uniform(0.5, 3.0), 10 ** rng.uniform(-4, -2))
    g3.fit(rng.uniform([-3, -2], [3, 2], (t, 2)), rng.uniform(-2, 2, t))
    return DisturbanceModel([g1, g2, g3], [1, 0, (0, 2)], ["g_b", "g_a", "g_ac"])


def _bits(a) -> bytes:
    return np.asarray(a, dtype=float).tobytes()  # bitwise, signs of zero included


def _reference_1d(comp, tab, low: float, u: float) -> tuple[float, float]:
    """The former 1-D ``table_bounds``: edges of the two partial cells, the sparse range
    of the whole cells between them."""
    k0, k1 = comp.cover(0, low, u)
    if k1 - k0 == 1:
        return comp.edge(tab, k0, low, u)
    nodes = comp.node_lists[0]
    lo, hi = comp.edge(tab, k0, low, nodes[k0 + 1])
    lo2, hi2 = comp.edge(tab, k1 - 1, nodes[k1 - 1], u)
    lo, hi = min(lo, lo2), max(hi, hi2)
    if k1 - k0 > 2:
        lo2, hi2 = comp.range_1d(tab, k0 + 1, k1 - 1)
        lo, hi = min(lo, lo2), max(hi, hi2)
    return lo, hi


def _queries(comp, rng, k: int) -> list[tuple[float, float]]:
    """Boxes inside the table: random ones of every width, points, boxes on nodes, one
    cell, two cells, the ends of the table, zeros of both signs."""
    first, last = comp.first[0], comp.last[0]
    nodes = comp.node_lists[0]
    out = [(first, first), (last, last), (first, last), (-0.0, 0.0), (0.0, 0.0), (-0.0, -0.0)]
    mid = nodes[len(nodes) // 2]
    out += [(nodes[0], nodes[1]), (nodes[0], nodes[-1]), (nodes[-2], last), (mid, mid)]
    for _ in range(k):
        a = rng.uniform(first, last)
        w = (last - first) * 10 ** rng.uniform(-6, 0)
        b = min(a + w, last)
        out.append((a, b))
        j = int(rng.integers(0, len(nodes) - 1))
        out.append((nodes[j], nodes[min(j + int(rng.integers(0, 3)), len(nodes) - 1)]))  # on nodes
        out.append((nodes[j], float(np.nextafter(nodes[j + 1], np.inf))))  # just past a node
        out.append((float(np.nextafter(nodes[j], -np.inf)), nodes[j]))
        out.append((a, a))
    return [(a, b) for a, b in out if first <= a <= b <= last]


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("spacing", [None, 0.3, 1.5])
@pytest.mark.parametrize("range_query", ["auto", "slice"])  # auto: sparse tables in 1-D
def test_query_1d_is_bitwise_the_former_composition(seed, spacing, range_query):
    model = _model(seed)
    tb = TabulatedBounds(model, DOMAIN, spacing=spacing, range_query=range_query)
    rng = np.random.default_rng(seed + 100)
    for i in (0, 1):  # the 1-D components
        comp = tb._current(i)
        for b_lo, b_hi in ((3.0, 3.0), (0.0, 2.5), (1.7, 0.0)):
            tab = comp.cell_table(b_lo, b_hi)
            for a, b in _queries(comp, rng, 150):
                got = comp.query_1d(tab, a, b)
                ref = _reference_1d(comp, tab, a, b)
                assert _bits(got) == _bits(ref), (i, a, b, got, ref)
                assert _bits(comp.table_bounds(tab, [a], [b])) == _bits(ref)


@pytest.mark.parametrize("outside", ["lipschitz", "interval"])
def test_stacked_bounds_are_bitwise_the_public_call(outside):
    """Inside, partly outside, far outside, swapped corners, infinite coordinates."""
    model = _model(7)
    wb = TabulatedBounds(model, DOMAIN, outside=outside).w_bounds(beta_lo=[2.0, 0.5, 3.0], beta_hi=[1.0, 3.0, 2.5])
    rng = np.random.default_rng(8)
    boxes = []
    for scale in (0.5, 1.2, 3.0):
        for _ in range(40):
            lo = rng.uniform(DOMAIN.lower, DOMAIN.upper) * scale
            hi = lo + rng.uniform(0.0, 1.0, 3) * rng.choice([0.0, 1e-6, 1.0])
            boxes.append((lo, hi))
            boxes.append((hi, lo))  # unordered corners: the same box
    boxes.append((np.array([-np.inf, 0.0, 0.0]), np.array([0.0, 0.5, np.inf])))
    for lo, hi in boxes:
        w_lo, w_hi = wb(lo, hi)
        assert _bits(wb._stacked_bounds(lo, hi)) == _bits(np.concatenate([w_lo, w_hi]))
        assert _bits(wb._stacked_bounds(list(lo), list(hi))) == _bits(np.concatenate([w_lo, w_hi]))


def test_stacked_bounds_reject_what_the_call_rejects():
    wb = TabulatedBounds(_model(3), DOMAIN).w_bounds(3.0)
    with pytest.raises(ValueError, match="NaN"):
        wb._stacked_bounds(np.array([0.0, np.nan, 0.0]), np.zeros(3))
    with pytest.raises(ValueError, match="at least"):
        wb._stacked_bounds(np.zeros(2), np.zeros(2))
    x = ca.SX.sym("x", 3)
    with pytest.raises(TypeError, match="numpy corners"):
        wb._stacked_bounds(x, x)


def test_stacked_bounds_follow_the_model_data():
    """New observations: the next call rebuilds the tables (the same numbers as a table
    built from scratch on the new data, different from the old ones)."""
    model = _model(11)
    wb = TabulatedBounds(model, DOMAIN).w_bounds(2.0)
    lo, hi = np.array([0.1, -0.3, 0.2]), np.array([0.4, 0.2, 0.5])
    before = wb._stacked_bounds(lo, hi)
    rng = np.random.default_rng(12)
    for _ in range(5):
        model.observe([0.25, -0.05, 0.35], rng.uniform(2.0, 3.0, 3))  # data right in the box
    after = wb._stacked_bounds(lo, hi)
    fresh = TabulatedBounds(model, DOMAIN).w_bounds(2.0)._stacked_bounds(lo, hi)
    assert _bits(after) == _bits(fresh)
    assert not np.array_equal(after, before)
