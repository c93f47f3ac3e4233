"""Fast, guaranteed bounds of ``mu -/+ beta sigma`` over boxes from a precomputed table.

:class:`TabulatedBounds` is the numpy engine of the sound bounds when a domain is
known (:func:`verimpc.gp.sound_bounds` with ``domain=``).  It gives the same kind of
guarantee as :func:`verimpc.gp.interval_bounds` ``(method="sound")`` -- valid at EVERY
point of the box -- at a cost per box that does not depend on the box width or on the
number of observations ``t``.

Construction (per component ``i``, GP inputs ``I = model.inputs[i]``, per data version)
-------------------------------------------------------------------------------------
1. The component's domain ``[a, b]`` (its own box in the GP input coordinates ``I``, or the
   projection of a full-state ``domain`` onto ``I``) carries the uniform grid
   ``s_k = a + k h`` (``h_j <= spacing * l_j``, default 0.01 lengthscales in 1-D,
   0.05 in 2-D, 0.1 above, at most ``max_nodes`` nodes).  The exact posterior mean and
   variance are evaluated at the nodes (``O(G t^2)``, chunked).
2. For a multiplier pair ``(beta_lo, beta_hi)`` (cached per pair), every grid cell ``c``
   gets the rigorous cell bounds of :func:`verimpc.gp.cells.cell_bounds` (node values
   widened by the round-off allowances ``eps_mu``, ``eps_var`` and by the between-node
   margins of :mod:`verimpc.gp.smoothness`: the better of the first-order branch
   ``E_mu + beta sqrt(sf) |h/l|_2 / 2`` and the variance-curvature branch
   ``E_mu + beta sqrt(max var + sum_j Mvar_j h_j^2 / 8)``, ``E_mu = sum_j M_j h_j^2 / 8``),
   clipped by the global bounds ``|mu| <= sup_mu``, ``sigma <= sqrt(sf)``::

       L_c <= min_{x in c} mu(x) - beta_lo sigma(x),   U_c >= max_{x in c} mu(x) + beta_hi sigma(x).

   1-D tables are stored as sparse tables (``O(1)`` range-min/max queries); d >= 2 tables
   as arrays (vectorised ``min``/``max`` over the index range).
3. A query box ``[l, u]`` (``= [min, max](lower[I], upper[I])``) inside ``[a, b]`` is
   rounded outwards to the grid, ``x^- = max{s_k <= l}``, ``x^+ = min{s_k >= u}`` (the
   paper's eqs. (18)-(19), per coordinate), and ``gamma_lo = min L_c``, ``gamma_hi = max
   U_c`` over the cells between ``x^-`` and ``x^+`` -- these cells cover the box, so the
   bound holds at every point of it (eq. (10) / (25) with a guarantee instead of the
   ``1/t^2`` margin of eqs. (20)-(21)).  In 1-D the two partially covered edge cells
   are bounded on the covered part only, from the linear interpolant of their node
   values (same estimates, evaluated at the box corners): this removes the looseness
   of rounding out (one spacing times the slope) at a few flops per query.  The query
   runs as one fused function (:meth:`_Component.query_1d`; the per-cell differences and
   round-off terms of the edge estimate are tabulated with the table), bitwise the
   composition of :meth:`_Component.cover`, :meth:`_Component.edge` and
   :meth:`_Component.range_1d` that states it.

Boxes not inside the domain (``outside=``)
------------------------------------------
``"lipschitz"`` (default, fast)
    The box is clamped into ``[a, b]``; every point of the box is within
    ``e_j = max(a_j - l_j, u_j - b_j, 0)`` of the clamped box per coordinate, and
    ``mu -/+ beta sigma`` is ``(Lip_mu + beta sqrt(sf))``-Lipschitz in the scaled metric
    ``|(x - y)/l|_2``, so the clamped-box bound is widened by
    ``(Lip_mu + beta sqrt(sf)) sum_j e_j / l_j`` and clipped by the prior-based global
    bound ``-/+ (sup_mu + beta sqrt(sf))``.  Loose far outside, never unsound.  Boxes
    with an infinite GP coordinate get the global bound directly.
``"interval"``
    :func:`interval_bounds` ``(method="sound")`` on the whole component box: tight but
    as slow as before (its grid grows with the box width); infinite boxes still get the
    global bound.

Both are correct; ``"lipschitz"`` is the default because in the closed loop a tube that
leaves ``gp_domain`` (by default the hull of the safe and the goal set) has already
failed its safety check, so only speed matters there.

Agreement with :func:`interval_bounds`
--------------------------------------
For a box inside the domain, with ``h`` the table spacing (:meth:`TabulatedBounds.slack`)::

    interval_bounds(..., "sound")[0] - slack_lo <= gamma_lo <= min_box (mu - beta_lo sigma)

with ``slack = 2 eps_mu + 2 beta sqrt(eps_var) + E_mu + beta E_s + (Lip_mu + beta sqrt(sf))
sum_j h_j / l_j`` (rounding out to the grid moves each point by at most one spacing;
the cell margins of step 2).  The same holds for ``gamma_hi``.  In practice the gap to
the true extremum is at most about ``beta sqrt(sf) |h/l|_2 / 2`` (the first-order cell
margin: 0.026 for the boat at beta = 3 with the default spacing; the rounding-out term
only appears for d >= 2), against ~0.01 for :func:`interval_bounds` with its
0.005-lengthscale grid.  Halving ``spacing`` halves it at twice the rebuild cost.

Guarantee: exact arithmetic plus the round-off allowances of
:mod:`verimpc.gp.smoothness` (engineering estimates, as for ``interval_bounds``).
Hyperparameters or data changes are detected at every call (``gp.data_version``, the
GP object and its hyperparameters) and trigger a rebuild, so a stale table is never used.
"""

from __future__ import annotations

import logging
import math
import time
from array import array
from collections.abc import Callable
from typing import Any

import numpy as np

from .._validation import beta_list, corner_list
from ..backend import is_symbolic
from ..boxes import Box
from .cells import NORM_EPS, Ops, posterior_cell_bounds
from .disturbance import DisturbanceModel, component_domains
from .intervals import interval_bounds
from .posterior import GaussianProcess
from .smoothness import SmoothnessConstants, smoothness_constants

__all__ = ["TabulatedBounds", "TabulatedWBounds", "default_spacing", "MAX_NODES", "SPARSE_MAX_CELLS"]

log = logging.getLogger("verimpc.gp.tabulated")

#: Default cap on the number of table nodes of one component.
MAX_NODES = 250_000
#: 1-D tables up to this many cells use a sparse table (``O(C log C)`` memory).
SPARSE_MAX_CELLS = 1 << 16
#: Posterior evaluations per chunk are limited to ``_CHUNK_ENTRIES / t`` nodes.
_CHUNK_ENTRIES = 4_000_000
#: Multiplier pairs cached per component (the cache is cleared when full).
_BETA_CACHE = 16


def default_spacing(d: int) -> float:
    """Table spacing in lengthscales: 0.01 (d = 1), 0.05 (d = 2), 0.1 (d >= 3)."""
    return 0.01 if d == 1 else 0.05 if d == 2 else 0.1


class _PerCellOps(Ops):
    """numpy :class:`Ops` whose whole-vector reductions are the identity, so that
    :func:`cell_bounds` returns its per-cell bounds instead of their min / max."""

    def __init__(self) -> None:
        super().__init__(False, None)

    def max_up(self, v: Any) -> Any:
        return v

    def min_down(self, v: Any) -> Any:
        return v


_PER_CELL = _PerCellOps()


def _as_array(v: np.ndarray) -> array:
    """A float vector as ``array('d')`` (fast scalar indexing from Python)."""
    out = array("d")
    out.frombytes(np.ascontiguousarray(v, dtype=float).tobytes())
    return out


def _cell_terms(v: np.ndarray, plain: bool = False) -> tuple[array, array]:
    """Per cell ``k`` of a 1-D table, the terms :meth:`_Component.edge` computes from the
    node values ``a = v[k]``, ``b = v[k + 1]``: ``b - a`` and ``1e-14 (1 + |a| + |b|)``
    (``plain``: ``1e-14 (a + b)``) — the same binary64 operations in the same order, so
    :meth:`_Component.query_1d` reads the numbers ``edge`` computes."""
    a, b = v[:-1], v[1:]
    tiny = 1e-14 * (a + b) if plain else 1e-14 * ((1.0 + np.abs(a)) + np.abs(b))
    return _as_array(b - a), _as_array(tiny)


def _sparse_levels(v: np.ndarray, fn: Callable) -> list[array]:
    """Sparse table of ``v``: level ``j`` holds ``fn`` over the windows ``[k, k + 2^j)``."""
    levels = [v]
    span = 1
    while 2 * span <= v.size:
        prev = levels[-1]
        levels.append(fn(prev[:-span], prev[span:]))
        span *= 2
    return [_as_array(lev) for lev in levels]


class _CellTable:
    """Per-cell bounds of one component for one multiplier pair (+ 1-D edge data)."""

    __slots__ = (
        "lo",
        "hi",
        "cap_lo",
        "cap_hi",
        "sparse",
        "widen_lo",
        "widen_hi",
        "b_lo",
        "b_hi",
        "a_lo",
        "a_hi",
        "m_lo",
        "m_hi",
        "da_lo",
        "ta_lo",
        "da_hi",
        "ta_hi",
    )
    # dense tables (ndarray) or sparse levels (list of array('d'))
    lo: Any
    hi: Any
    cap_lo: float
    cap_hi: float
    sparse: bool
    widen_lo: float
    widen_hi: float
    # 1-D edge data (set by the component that builds the table)
    b_lo: float
    b_hi: float
    a_lo: Any
    a_hi: Any
    m_lo: float
    m_hi: float
    # per cell k (query_1d): a[k + 1] - a[k] and the round-off term of edge()
    da_lo: Any
    ta_lo: Any
    da_hi: Any
    ta_hi: Any

    def __init__(
        self,
        lo: np.ndarray,
        hi: np.ndarray,
        cap_lo: float,
        cap_hi: float,
        sparse: bool,
        widen_lo: float,
        widen_hi: float,
    ) -> None:
        self.cap_lo, self.cap_hi = cap_lo, cap_hi
        self.widen_lo, self.widen_hi = widen_lo, widen_hi
        self.sparse = sparse
        if sparse:
            self.lo = _sparse_levels(lo, np.minimum)
            self.hi = _sparse_levels(hi, np.maximum)
        else:
            self.lo, self.hi = lo, hi


class _Component:
    """Grid, posterior table and per-beta cell tables of one disturbance component."""

    def __init__(
        self,
        index: int,
        inputs: tuple[int, ...],
        gp: GaussianProcess,
        domain: Box,
        spacing: float | None,
        max_nodes: int,
        range_query: str,
    ) -> None:
        d = len(inputs)
        self.index = index
        self.inputs = inputs
        self.d = d
        lo = np.asarray(domain.lower, dtype=float)  # the component's own box (GP inputs)
        hi = np.asarray(domain.upper, dtype=float)
        self.gp = gp
        self.hyper = _hyper_key(gp)
        ls = gp.lengthscales(d).astype(float)
        rel = default_spacing(d) if spacing is None else spacing
        G = np.maximum(np.ceil((hi - lo) / (rel * ls)), 1.0) + 1.0
        total = float(np.prod(G))
        if total > max_nodes:
            scale = (max_nodes / total) ** (1.0 / d)
            G = np.maximum(np.floor(G * scale), 2.0)
            while float(np.prod(G)) > max_nodes and np.any(G > 2):
                G[np.argmax(G)] -= 1.0
            log.debug("component %d: table coarsened to %s nodes (max_nodes=%d)", index, G.astype(int), max_nodes)
        self.G = tuple(int(g) for g in G)
        self.axes = [lo[j] + ((hi[j] - lo[j]) / (self.G[j] - 1)) * np.arange(self.G[j]) for j in range(d)]
        # the table covers [first, last] of the float nodes; margins use the largest float spacing
        self.first = [float(a[0]) for a in self.axes]
        self.last = [float(a[-1]) for a in self.axes]
        self.step = [float((hi[j] - lo[j]) / (self.G[j] - 1)) for j in range(d)]
        self.delta = [float(np.max(np.diff(a))) * (1.0 + 1e-12) for a in self.axes]
        self.node_lists = [a.tolist() for a in self.axes]
        mesh = np.meshgrid(*self.axes, indexing="ij")
        self.nodes = np.stack([m.reshape(-1) for m in mesh], axis=1)  # (prod G, d), C order
        self.cell_shape = tuple(g - 1 for g in self.G)
        n_cells = int(np.prod(self.cell_shape))
        if range_query == "auto":
            range_query = "sparse" if (d == 1 and n_cells <= SPARSE_MAX_CELLS) else "slice"
        if range_query == "sparse" and d != 1:
            raise ValueError("range_query='sparse' is available for 1-D components only")
        self.sparse = range_query == "sparse"
        self.ls = ls
        self.ls_list = ls.tolist()
        self.version: int | None = None
        self.mean: np.ndarray | None = None
        self.var: np.ndarray | None = None
        self.const: SmoothnessConstants | None = None
        self.cells: dict[tuple[float, float], _CellTable] = {}
        self.rebuild_time = 0.0

    @property
    def n_nodes(self) -> int:
        return int(self.nodes.shape[0])

    # -------------------------------------------------------------- data
    def refresh(self) -> None:
        """Re-tabulate the posterior of the GP's current data."""
        t0 = time.perf_counter()
        gp = self.gp
        t = max(gp.n_observations, 1)
        chunk = max(1024, _CHUNK_ENTRIES // t)
        K = self.n_nodes
        mean = np.empty(K)
        var = np.empty(K)
        for s in range(0, K, chunk):
            mean[s : s + chunk], var[s : s + chunk] = gp.predict_mean_var(self.nodes[s : s + chunk])
        self.mean, self.var = mean, var
        self.const = c = smoothness_constants(gp, d=self.d)
        if self.d == 1:
            h = self.delta[0]
            self.e_mu = float(c.M[0]) * h * h / 8.0  # as in cell_bounds (eq. of verimpc.gp.cells)
            self.e_s = 0.5 * c.lip_sigma * h / float(c.lengthscale[0])
            self.m_var = float(c.Mvar[0]) * h * h / 8.0
            mu_lo, mu_hi, var_hi = mean - c.eps_mu, mean + c.eps_mu, var + c.eps_var
            self.mu_lo, self.mu_hi, self.var_hi = _as_array(mu_lo), _as_array(mu_hi), _as_array(var_hi)
            self.dmu_lo, self.tmu_lo = _cell_terms(mu_lo)
            self.dmu_hi, self.tmu_hi = _cell_terms(mu_hi)
            self.dvar, self.tvar = _cell_terms(var_hi, plain=True)
        self.cells = {}
        self.version = gp.data_version
        self.rebuild_time = time.perf_counter() - t0

    def cell_table(self, b_lo: float, b_hi: float) -> _CellTable:
        key = (b_lo, b_hi)
        tab = self.cells.get(key)
        if tab is not None:
            return tab
        mean, var, c = self.mean, self.var, self.const
        if mean is None or var is None or c is None:
            raise RuntimeError("cell_table() needs refresh() first (the posterior tables)")
        var_hi = var + c.eps_var
        lo, hi = posterior_cell_bounds(_PER_CELL, self.G, mean, var, self.delta, c, b_lo, b_hi)
        bl, bh = max(b_lo, 0.0), max(b_hi, 0.0)
        cap_lo, cap_hi = c.global_bounds(bl, bh)
        lo = np.maximum(np.asarray(lo, dtype=float), cap_lo).reshape(self.cell_shape)
        hi = np.minimum(np.asarray(hi, dtype=float), cap_hi).reshape(self.cell_shape)
        if self.sparse:
            lo, hi = lo.reshape(-1), hi.reshape(-1)
        tab = _CellTable(lo, hi, cap_lo, cap_hi, self.sparse, c.lip_mu + bl * c.lip_sigma, c.lip_mu + bh * c.lip_sigma)
        if self.d == 1:  # node values for the partial edge cells (see edge())
            sig_hi = np.sqrt(var_hi)
            tab.b_lo, tab.b_hi = bl, bh
            a_lo, a_hi = mean - c.eps_mu - bl * sig_hi, mean + c.eps_mu + bh * sig_hi
            tab.a_lo, tab.a_hi = _as_array(a_lo), _as_array(a_hi)
            tab.da_lo, tab.ta_lo = _cell_terms(a_lo)
            tab.da_hi, tab.ta_hi = _cell_terms(a_hi)
            tab.m_lo = self.e_mu + bl * self.e_s
            tab.m_hi = self.e_mu + bh * self.e_s
        if len(self.cells) >= _BETA_CACHE:
            self.cells.clear()
        self.cells[key] = tab
        return tab

    # -------------------------------------------------------------- queries
    def cover(self, j: int, low: float, u: float) -> tuple[int, int]:
        """Cells ``[k0, k1)`` of axis ``j`` covering ``[low, u]`` (inside the table):
        ``s_{k0} = max{s_k <= low}``, ``s_{k1} = min{s_k >= u}`` (eqs. 18-19)."""
        nodes = self.node_lists[j]
        last = len(nodes) - 1
        k0 = min(int((low - self.first[j]) / self.step[j]), last)
        while k0 > 0 and nodes[k0] > low:
            k0 -= 1
        while k0 < last and nodes[k0 + 1] <= low:
            k0 += 1
        k1 = min(max(int(math.ceil((u - self.first[j]) / self.step[j])), 0), last)
        while k1 < last and nodes[k1] < u:
            k1 += 1
        while k1 > 0 and nodes[k1 - 1] >= u:
            k1 -= 1
        if k1 <= k0:  # a point on a node: any adjacent cell
            if k0 < last:
                k1 = k0 + 1
            else:
                k0, k1 = last - 1, last
        return k0, k1

    def edge(self, tab: _CellTable, k: int, x0: float, x1: float) -> tuple[float, float]:
        """1-D: bounds over the part ``[x0, x1]`` of cell ``k`` (``s_k <= x0 <= x1 <= s_{k+1}``).

        On a cell, ``mu >= I[mu] - E_mu``, ``sigma <= I[sigma] + sqrt(sf) h / (2 l)`` and
        ``sigma^2 <= I[sigma^2] + Mvar h^2 / 8`` with ``I`` the linear interpolant of the
        node values (the estimates behind :func:`cell_bounds`); ``I`` is linear, so its
        extrema over ``[x0, x1]`` are at ``x0`` or ``x1``.  This is never looser than the
        whole-cell bound and removes the cost of rounding the box out to the grid."""
        s0 = self.node_lists[0][k]
        w = self.node_lists[0][k + 1] - s0
        t0 = min(max((x0 - s0) / w, 0.0), 1.0)
        t1 = min(max((x1 - s0) / w, 0.0), 1.0)
        k1 = k + 1
        # first-order branch A
        a, b = tab.a_lo[k], tab.a_lo[k1]
        ia, ib = a + t0 * (b - a), a + t1 * (b - a)
        tiny = 1e-14 * (1.0 + abs(a) + abs(b))
        lo_a = (ia if ia < ib else ib) - tab.m_lo - tiny
        a, b = tab.a_hi[k], tab.a_hi[k1]
        ia, ib = a + t0 * (b - a), a + t1 * (b - a)
        tiny = 1e-14 * (1.0 + abs(a) + abs(b))
        hi_a = (ia if ia > ib else ib) + tab.m_hi + tiny
        # variance-curvature branch B
        a, b = self.var_hi[k], self.var_hi[k1]
        ia, ib = a + t0 * (b - a), a + t1 * (b - a)
        sig = math.sqrt((ia if ia > ib else ib) + self.m_var + 1e-14 * (a + b))
        a, b = self.mu_lo[k], self.mu_lo[k1]
        ia, ib = a + t0 * (b - a), a + t1 * (b - a)
        lo_b = (ia if ia < ib else ib) - self.e_mu - tab.b_lo * sig - 1e-14 * (1.0 + abs(a) + abs(b))
        a, b = self.mu_hi[k], self.mu_hi[k1]
        ia, ib = a + t0 * (b - a), a + t1 * (b - a)
        hi_b = (ia if ia > ib else ib) + self.e_mu + tab.b_hi * sig + 1e-14 * (1.0 + abs(a) + abs(b))
        lo = lo_a if lo_a > lo_b else lo_b
        hi = hi_a if hi_a < hi_b else hi_b
        return (lo if lo > tab.cap_lo else tab.cap_lo), (hi if hi < tab.cap_hi else tab.cap_hi)

    def range_1d(self, tab: _CellTable, k0: int, k1: int) -> tuple[float, float]:
        """1-D: ``(min L_c, max U_c)`` over the whole cells ``[k0, k1)`` (``k1 > k0``)."""
        if tab.sparse:
            j = (k1 - k0).bit_length() - 1
            lo_j, hi_j = tab.lo[j], tab.hi[j]
            k2 = k1 - (1 << j)
            a, b = lo_j[k0], lo_j[k2]
            c, e = hi_j[k0], hi_j[k2]
            return (a if a < b else b), (c if c > e else e)
        return float(tab.lo[k0:k1].min()), float(tab.hi[k0:k1].max())

    def query_1d(self, tab: _CellTable, low: float, u: float) -> tuple[float, float]:
        """1-D: :meth:`table_bounds` of ``[low, u]`` (inside the table) in one call — the
        same operations on the same numbers as :meth:`cover`, :meth:`edge` and
        :meth:`range_1d` (``min``/``max`` written as the comparisons the builtins make, so
        even the signs of zeros agree), without their call overhead."""
        nodes = self.node_lists[0]
        last = len(nodes) - 1
        first, step = self.first[0], self.step[0]
        # cover(0, low, u)
        k0 = int((low - first) / step)
        if k0 > last:
            k0 = last
        while k0 > 0 and nodes[k0] > low:
            k0 -= 1
        while k0 < last and nodes[k0 + 1] <= low:
            k0 += 1
        k1 = int(math.ceil((u - first) / step))
        if k1 < 0:
            k1 = 0
        if k1 > last:
            k1 = last
        while k1 < last and nodes[k1] < u:
            k1 += 1
        while k1 > 0 and nodes[k1 - 1] >= u:
            k1 -= 1
        if k1 <= k0:
            if k0 < last:
                k1 = k0 + 1
            else:
                k0, k1 = last - 1, last
        a_lo, a_hi, mu_lo, mu_hi, var_hi = tab.a_lo, tab.a_hi, self.mu_lo, self.mu_hi, self.var_hi
        da_lo, ta_lo, da_hi, ta_hi = tab.da_lo, tab.ta_lo, tab.da_hi, tab.ta_hi
        dmu_lo, tmu_lo, dmu_hi, tmu_hi, dvar, tvar = (
            self.dmu_lo,
            self.tmu_lo,
            self.dmu_hi,
            self.tmu_hi,
            self.dvar,
            self.tvar,
        )
        m_lo, m_hi, b_lo, b_hi, cap_lo, cap_hi = tab.m_lo, tab.m_hi, tab.b_lo, tab.b_hi, tab.cap_lo, tab.cap_hi
        e_mu, m_var = self.e_mu, self.m_var
        if k1 - k0 == 1:
            pieces: tuple = ((k0, low, u),)
        else:
            pieces = ((k0, low, nodes[k0 + 1]), (k1 - 1, nodes[k1 - 1], u))
        out_lo = out_hi = 0.0
        for n_piece, (k, x0, x1) in enumerate(pieces):  # edge(tab, k, x0, x1)
            s0 = nodes[k]
            w = nodes[k + 1] - s0
            t0 = (x0 - s0) / w
            t0 = 0.0 if 0.0 > t0 else t0  # max(t0, 0.0)
            t0 = 1.0 if 1.0 < t0 else t0  # min(t0, 1.0)
            t1 = (x1 - s0) / w
            t1 = 0.0 if 0.0 > t1 else t1
            t1 = 1.0 if 1.0 < t1 else t1
            # edge(tab, k, x0, x1); d = b - a and the round-off terms are per cell (_cell_terms)
            a, d = a_lo[k], da_lo[k]
            ia, ib = a + t0 * d, a + t1 * d
            lo_a = (ia if ia < ib else ib) - m_lo - ta_lo[k]
            a, d = a_hi[k], da_hi[k]
            ia, ib = a + t0 * d, a + t1 * d
            hi_a = (ia if ia > ib else ib) + m_hi + ta_hi[k]
            a, d = var_hi[k], dvar[k]
            ia, ib = a + t0 * d, a + t1 * d
            sig = math.sqrt((ia if ia > ib else ib) + m_var + tvar[k])
            a, d = mu_lo[k], dmu_lo[k]
            ia, ib = a + t0 * d, a + t1 * d
            lo_b = (ia if ia < ib else ib) - e_mu - b_lo * sig - tmu_lo[k]
            a, d = mu_hi[k], dmu_hi[k]
            ia, ib = a + t0 * d, a + t1 * d
            hi_b = (ia if ia > ib else ib) + e_mu + b_hi * sig + tmu_hi[k]
            lo = lo_a if lo_a > lo_b else lo_b
            hi = hi_a if hi_a < hi_b else hi_b
            lo = lo if lo > cap_lo else cap_lo
            hi = hi if hi < cap_hi else cap_hi
            if n_piece == 0:
                out_lo, out_hi = lo, hi
            else:
                if lo < out_lo:
                    out_lo = lo
                if hi > out_hi:
                    out_hi = hi
        if k1 - k0 > 2:
            lo, hi = self.range_1d(tab, k0 + 1, k1 - 1)
            if lo < out_lo:
                out_lo = lo
            if hi > out_hi:
                out_hi = hi
        return out_lo, out_hi

    def table_bounds(self, tab: _CellTable, ls_: list[float], us_: list[float]) -> tuple[float, float]:
        """Bounds over ``[ls_, us_]`` (inside the table): ``(min L_c, max U_c)`` over the
        covering cells (eqs. 18-19); in 1-D the two partially covered edge cells use
        :meth:`edge` instead of their whole-cell bounds."""
        if self.d == 1:
            return self.query_1d(tab, ls_[0], us_[0])
        sl = tuple(slice(*self.cover(j, ls_[j], us_[j])) for j in range(self.d))
        return float(tab.lo[sl].min()), float(tab.hi[sl].max())


def _hyper_key(gp: GaussianProcess) -> tuple:
    return (gp.signal_variance, gp.noise_variance, gp.lengthscale.tolist())


class TabulatedBounds:
    """Eq. (25) bounds of a :class:`DisturbanceModel` from per-component posterior tables.

    Guaranteed at every point of every box (see the module docstring); ``O(1)`` per 1-D
    component and box, independent of the box width and of ``t``.

    Parameters
    ----------
    model : DisturbanceModel
        Read at every call; tables are rebuilt lazily when a GP's data change.
    domain : Box or sequence of Box
        One Box per component in its GP input coordinates (finite, positive width), or
        a Box over the FULL state (``domain.n >= model.min_state_dim``), projected onto
        every component's inputs (only those coordinates matter).
    spacing : float, optional
        Table spacing in lengthscales of each input (default :func:`default_spacing`:
        0.01 in 1-D, 0.05 in 2-D, 0.1 above).
    max_nodes : int
        Cap on the nodes of one component's table (the spacing is coarsened to fit).
    outside : {"lipschitz", "interval"}
        Treatment of boxes not inside the domain (module docstring).
    range_query : {"auto", "sparse", "slice"}
        Range-min/max structure: ``"sparse"`` (1-D only, ``O(1)``), ``"slice"`` (numpy
        ``min``/``max`` over the index range); ``"auto"`` picks sparse for 1-D tables of at
        most :data:`SPARSE_MAX_CELLS` cells.

    Attributes
    ----------
    model, domain, spacing, outside
    domains : list of Box
        The per-component domains (GP input coordinates).
    n_nodes : list of int
        Table nodes per component.
    """

    def __init__(
        self,
        model: DisturbanceModel,
        domain: Box | list[Box] | tuple[Box, ...],
        spacing: float | None = None,
        *,
        max_nodes: int = MAX_NODES,
        outside: str = "lipschitz",
        range_query: str = "auto",
    ) -> None:
        if not isinstance(model, DisturbanceModel):
            raise TypeError(f"model must be a DisturbanceModel, got {type(model).__name__}")
        domains = component_domains(model.inputs, domain)
        if spacing is not None:
            if isinstance(spacing, bool) or not isinstance(spacing, (int, float, np.floating, np.integer)):
                raise TypeError(f"spacing must be a positive float (in lengthscales) or None, got {spacing!r}")
            spacing = float(spacing)
            if not (math.isfinite(spacing) and spacing > 0):
                raise ValueError(f"spacing must be a positive finite float (in lengthscales), got {spacing!r}")
        if isinstance(max_nodes, bool) or not isinstance(max_nodes, (int, np.integer)) or max_nodes < 2:
            raise ValueError(f"max_nodes must be an integer >= 2, got {max_nodes!r}")
        if outside not in ("lipschitz", "interval"):
            raise ValueError(f"outside must be 'lipschitz' or 'interval', got {outside!r}")
        if range_query not in ("auto", "sparse", "slice"):
            raise ValueError(f"range_query must be 'auto', 'sparse' or 'slice', got {range_query!r}")
        self.model = model
        self.domain = domain
        self.domains = domains
        self.spacing = spacing
        self.max_nodes = int(max_nodes)
        self.outside = outside
        self.range_query = range_query
        self._n_min = model.min_state_dim
        self._components = [self._make(i, gp) for i, gp in enumerate(model.gps)]

    def _make(self, i: int, gp: GaussianProcess) -> _Component:
        return _Component(i, self.model.inputs[i], gp, self.domains[i], self.spacing, self.max_nodes, self.range_query)

    # ------------------------------------------------------------------ info
    @property
    def p(self) -> int:
        """Number of disturbance components."""
        return len(self._components)

    @property
    def n_nodes(self) -> list[int]:
        """Table nodes of every component."""
        return [c.n_nodes for c in self._components]

    @property
    def grid_spacing(self) -> list[list[float]]:
        """Largest node spacing ``h`` (state units) per component and GP input."""
        return [list(c.delta) for c in self._components]

    @property
    def rebuild_time(self) -> float:
        """Wall time (s) of the last table rebuild, summed over the components."""
        return float(sum(c.rebuild_time for c in self._components))

    def refresh(self) -> TabulatedBounds:
        """Bring every table up to date with the model's current data (done lazily by
        :meth:`bounds`; call it to control when the ``O(G t^2)`` work happens)."""
        for i in range(self.p):
            self._current(i)
        return self

    def _current(self, i: int) -> _Component:
        comp = self._components[i]
        gp = self.model.gps[i]
        if gp is not comp.gp or _hyper_key(gp) != comp.hyper:
            comp = self._components[i] = self._make(i, gp)
        if comp.version != gp.data_version:
            comp.refresh()
        return comp

    # ------------------------------------------------------------------ bounds
    def bounds(self, lower: Any, upper: Any, beta_lo: Any = 3.0, beta_hi: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """Eq. (25): guaranteed ``(w_lo, w_hi)`` over the state box ``[lower, upper]``.

        Parameters
        ----------
        lower, upper : array_like, shape (n,)
            Full-state corners (numpy; ordered per coordinate by min / max, so an
            unordered pair is the same box).  GP coordinates may be infinite (global
            bound) but not NaN.
        beta_lo, beta_hi : float or array_like (p,)
            Multipliers of the lower / upper bound (``beta_hi`` defaults to ``beta_lo``;
            a negative multiplier acts as 0).

        Returns
        -------
        w_lo, w_hi : ndarray, shape (p,)
        """
        b_lo = beta_list(beta_lo, self.p, "beta_lo")
        b_hi = b_lo if beta_hi is None else beta_list(beta_hi, self.p, "beta_hi")
        return self._bounds(lower, upper, b_lo, b_hi)

    def _bounds(self, lower: Any, upper: Any, b_lo: list[float], b_hi: list[float]) -> tuple[np.ndarray, np.ndarray]:
        if is_symbolic(lower, upper):
            raise TypeError(
                "TabulatedBounds answers numpy corners only; for CasADi corners use "
                "verimpc.gp.sound_bounds(model) without a domain (interval_bounds per component)"
            )
        L = corner_list(lower, self._n_min, "lower")
        U = corner_list(upper, self._n_min, "upper")
        w_lo, w_hi = self._bound_lists(L, U, b_lo, b_hi)
        return np.array(w_lo), np.array(w_hi)

    def _bound_lists(self, L: list[float], U: list[float], b_lo: list[float], b_hi: list[float]) -> tuple[list, list]:
        """:meth:`_bounds` on checked corners (lists of floats), as two lists."""
        p = self.p
        w_lo = [0.0] * p
        w_hi = [0.0] * p
        for i in range(p):
            comp = self._current(i)
            tab = comp.cell_table(b_lo[i], b_hi[i])
            if comp.d == 1:  # the common case, without the lists
                j = comp.inputs[0]
                a, b = L[j], U[j]
                if a > b:
                    a, b = b, a
                elif not a <= b:
                    raise ValueError(f"the box corners (lower, upper) contain NaN at state index {j}")
                if a < comp.first[0] or b > comp.last[0]:
                    w_lo[i], w_hi[i] = self._outside(comp, tab, [a], [b], b_lo[i], b_hi[i])
                else:
                    w_lo[i], w_hi[i] = comp.query_1d(tab, a, b)
                continue
            ls_, us_ = [], []
            inside = True
            for j in comp.inputs:
                a, b = L[j], U[j]
                if a > b:
                    a, b = b, a
                elif not a <= b:
                    raise ValueError(f"the box corners (lower, upper) contain NaN at state index {j}")
                ls_.append(a)
                us_.append(b)
            for j in range(comp.d):
                if ls_[j] < comp.first[j] or us_[j] > comp.last[j]:
                    inside = False
                    break
            if inside:
                w_lo[i], w_hi[i] = comp.table_bounds(tab, ls_, us_)
            else:
                w_lo[i], w_hi[i] = self._outside(comp, tab, ls_, us_, b_lo[i], b_hi[i])
        return w_lo, w_hi

    def _outside(
        self, comp: _Component, tab: _CellTable, ls_: list[float], us_: list[float], b_lo: float, b_hi: float
    ) -> tuple[float, float]:
        """Bound of a box not inside the table (module docstring, ``outside=``)."""
        if not all(math.isfinite(v) for v in ls_ + us_):
            return tab.cap_lo, tab.cap_hi
        if self.outside == "interval":
            lo, hi = interval_bounds(comp.gp, np.array(ls_), np.array(us_), (b_lo, b_hi), method="sound")
            return lo, hi
        cl, cu, excess = [], [], 0.0
        for j in range(comp.d):
            f, g = comp.first[j], comp.last[j]
            cl.append(min(max(ls_[j], f), g))
            cu.append(min(max(us_[j], f), g))
            excess += max(f - ls_[j], us_[j] - g, 0.0) / comp.ls_list[j]
        lo, hi = comp.table_bounds(tab, cl, cu)
        excess *= 1.0 + 1e-12
        lo = max(lo - tab.widen_lo * excess, tab.cap_lo)
        hi = min(hi + tab.widen_hi * excess, tab.cap_hi)
        return lo, hi

    def w_bounds(self, beta: Any = 3.0, beta_lo: Any = None, beta_hi: Any = None) -> TabulatedWBounds:
        """These tables at fixed multipliers: a :class:`~verimpc.wbounds.WBounds`
        ``(lower, upper) -> (w_lo (p,), w_hi (p,))`` for :func:`verimpc.reach.embedding_tube`
        (eq. 11); reads the model's data at call time.

        ``beta_lo`` / ``beta_hi`` default to ``beta``."""
        b_lo = beta_list(beta if beta_lo is None else beta_lo, self.p, "beta_lo")
        b_hi = beta_list(beta if beta_hi is None else beta_hi, self.p, "beta_hi")
        return TabulatedWBounds(self, b_lo, b_hi)

    def slack(self, beta_lo: Any = 3.0, beta_hi: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """Largest possible excess looseness vs :func:`interval_bounds` ``(method="sound")``
        for boxes inside the domain (module docstring), per component.

        Returns
        -------
        slack_lo, slack_hi : ndarray, shape (p,)
            ``interval_lo - slack_lo <= w_lo`` and ``w_hi <= interval_hi + slack_hi``.
        """
        b_lo = beta_list(beta_lo, self.p, "beta_lo")
        b_hi = b_lo if beta_hi is None else beta_list(beta_hi, self.p, "beta_hi")
        out_lo, out_hi = np.empty(self.p), np.empty(self.p)
        for i in range(self.p):
            comp = self._current(i)
            c = comp.const
            if c is None:
                raise RuntimeError("the component's posterior tables are not built (refresh() first)")
            h = np.asarray(comp.delta)
            e_mu = float(np.sum(c.M * h**2) / 8.0)
            hl = h / comp.ls
            e_s = 0.5 * c.lip_sigma * (float(hl[0]) if comp.d == 1 else math.sqrt(float(hl @ hl) + NORM_EPS**2))
            for out, b in ((out_lo, max(b_lo[i], 0.0)), (out_hi, max(b_hi[i], 0.0))):
                out[i] = (
                    2 * c.eps_mu
                    + 2 * b * math.sqrt(c.eps_var)
                    + e_mu
                    + b * e_s
                    + (c.lip_mu + b * c.lip_sigma) * float(np.sum(hl))
                )
        return out_lo, out_hi

    def __repr__(self) -> str:
        return f"TabulatedBounds(p={self.p}, nodes={self.n_nodes}, outside={self.outside!r})"


class TabulatedWBounds:
    """A :class:`TabulatedBounds` at fixed multipliers ``(beta_lo, beta_hi)``: the
    :class:`~verimpc.wbounds.WBounds` ``(lower, upper) -> (w_lo, w_hi)`` (numpy)."""

    __slots__ = ("table", "beta_lo", "beta_hi")

    def __init__(self, table: TabulatedBounds, beta_lo: list[float], beta_hi: list[float]) -> None:
        self.table = table
        self.beta_lo = beta_lo
        self.beta_hi = beta_hi

    def __call__(self, lower: Any, upper: Any) -> tuple[np.ndarray, np.ndarray]:
        return self.table._bounds(lower, upper, self.beta_lo, self.beta_hi)

    def _stacked_bounds(self, lower: Any, upper: Any) -> np.ndarray:
        """``np.concatenate(self(lower, upper))``, shape (2p,): the same numbers in the
        layout the validated integrator reads (:mod:`verimpc.validated`), in one array."""
        table = self.table
        if is_symbolic(lower, upper):
            return np.concatenate(table._bounds(lower, upper, self.beta_lo, self.beta_hi))  # raises its TypeError
        L = corner_list(lower, table._n_min, "lower")
        U = corner_list(upper, table._n_min, "upper")
        w_lo, w_hi = table._bound_lists(L, U, self.beta_lo, self.beta_hi)
        return np.array(w_lo + w_hi)

    def __repr__(self) -> str:
        return f"TabulatedWBounds({self.table!r}, beta_lo={self.beta_lo}, beta_hi={self.beta_hi})"
