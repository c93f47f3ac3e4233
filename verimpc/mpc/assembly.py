"""A block-sparse NLP whose exact derivatives are assembled from small functions.

CasADi derives an NLP's Jacobian and Hessian from its whole expression graph.  For the
multiple-shooting tube NLP that graph is ``N`` copies of one RK4 step, and the
derivatives CasADi builds for it (global colouring of a few hundred variables) are two
to three times larger than the sum of the per-step derivatives, and far too large to
compile.  :class:`BlockNLP` instead keeps the structure explicit:

* a *block* is one small ``casadi.Function`` ``(vx, vp) -> (g_b, f_b)`` of a few decision
  variables ``vx = x[ix_k]`` and parameters ``vp = p[ip_k]``, evaluated for ``K``
  instances ``k`` through ``Function.map``; ``g_b`` are constraint rows of the NLP and
  ``f_b`` a contribution to its objective (with a weight);
* its derivatives are small functions too: the sparse Jacobian ``d g_b / d vx``, the
  gradient ``d f_b / d vx`` and the upper triangle of the Hessian of
  ``lam_f w f_b + lam_g . g_b``, each mapped over the instances;
* the NLP's ``jac_g``, ``grad_f`` and ``hess_lag`` (the functions Ipopt and
  ``sqpmethod`` call) scatter the blocks' nonzeros into the global sparsity patterns
  with one constant sparse matrix each (entries shared by several blocks, e.g. the
  inputs of one move, are summed).

The small functions are what :mod:`verimpc.mpc.codegen` compiles; the assembly stays a
short ``MX`` graph.

Sharing structurally identical functions
----------------------------------------
The NLPs of one controller (Algorithm 1's goal and explore MPCs) build the same block
functions (gap-closing steps, avoidance, move hulls, disturbance pinning) from the same
model: only their targets and costs differ.  :class:`FunctionCache` (the process-wide
:data:`FUNCTIONS`) hands out one ``casadi.Function`` per *structure*: the key of a function
is the SHA-256 digest of the CasADi version, its options and the serialisation of the
function built from the caller's expressions *without* options (cheap: the expensive part
of constructing these functions is the common-subexpression pass ``cse``, and the
derivatives).  Equal serialisations are equal graphs (every operation, constant (binary)
and sparsity), so a cached function evaluates bitwise like the one it replaces; its name
is content-addressed (``<stem>_<digest>``), so within a process and across processes the
same name is the same function, and two blocks on one function (e.g. ``pin`` and
``pin_tail``) give it to a library once.  The blocks' derivative functions are cached
under the digest, the objective weight and :func:`derivation_tag` (the source of the code
that derives them), and :mod:`verimpc.mpc.codegen` keys a library by the digests instead
of serialising the functions again (:meth:`verimpc.mpc.formulation.MultipleShootingNLP.
functions` compiles each shared block function with its derivatives into a library of its
own, so the second NLP of a model finds it on disk instead of compiling it again).  The
cache is a bounded LRU (:attr:`FunctionCache.maxsize` functions), so a campaign that
builds many NLPs does not grow it without bound; ``VERIMPC_SHARE_FUNCTIONS=0`` (or
``FUNCTIONS.enabled = False``) builds every function anew under its NLP's own name into
one library per NLP, as before the cache (``benchmarks/bench_build.py`` compares both).
"""

from __future__ import annotations

import hashlib
import inspect
import os
import threading
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

__all__ = ["Block", "BlockNLP", "FunctionCache", "FUNCTIONS", "derivation_tag"]


@dataclass
class Block:
    """One block of constraints/objective terms (see the module docstring).

    Attributes
    ----------
    name : str
    fn : casadi.Function
        ``(vx[nvx], vp[nvp]) -> (g[ng], f[1])`` (SX).
    ix : ndarray (K, nvx) of int
        Indices into ``(x, p)`` (``n_x + j`` is parameter ``j``) of every instance,
        distinct within an instance; derivatives are taken with respect to the entries
        that are decision variables (a parameter in ``vx``, e.g. the initial box in the
        first step, is held fixed).
    ip : ndarray (K, nvp) or (1, nvp) of int
        Parameter indices of every instance (one row: shared by all instances).
    lbg, ubg : ndarray (K * ng,)
    labels : list of str, length K * ng
    f_weight : float
        Weight of ``f`` in the objective.
    per_move : int
        Constraint entries per move (the warm start shifts them by one move); 0: none.
    """

    name: str
    fn: ca.Function
    ix: np.ndarray
    ip: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    labels: list
    f_weight: float = 1.0
    per_move: int = 0
    offset: int = 0
    derivatives: dict = field(default_factory=dict)

    @property
    def K(self) -> int:
        return int(self.ix.shape[0])

    @property
    def ng(self) -> int:
        return int(self.fn.size1_out(0))

    @property
    def size(self) -> int:
        return self.K * self.ng


def _nonzeros(expr: ca.SX) -> ca.SX:
    return expr.nz[:] if expr.nnz() else ca.SX(0, 1)


def _weight_tag(f_weight: float) -> str:
    """``f_weight`` as a name fragment (``1.0 -> "1"``, ``0.001 -> "0p001"``, ``1e-05 -> "1em05"``)."""
    text = repr(float(f_weight))
    text = text[:-2] if text.endswith(".0") else text
    return text.replace(".", "p").replace("-", "m").replace("+", "")


def _derivative_functions(fn: ca.Function, f_weight: float) -> dict:
    """The sparse Jacobian, gradient and Hessian (upper triangle) functions of the block
    function ``fn`` with objective weight ``f_weight``: ``{kind: (function, sparsity)}``.

    The Hessian's name carries the weight (``hess_<fn>_w<weight>``): one block function
    under two weights has two Hessians, which must not share a name in a library."""
    vx, vp = fn.sx_in()
    g, f = fn.call([vx, vp])
    name = fn.name()
    lam_g = ca.SX.sym("lam_g", g.shape[0])
    lam_f = ca.SX.sym("lam_f")
    jac = ca.jacobian(g, vx)
    grad = ca.jacobian(f, vx).T
    lag = lam_f * f_weight * f + (ca.dot(lam_g, g) if g.shape[0] else 0.0)
    hess = ca.triu(ca.hessian(lag, vx)[0])
    hname = f"hess_{name}_w{_weight_tag(f_weight)}"
    return {
        "jac": (ca.Function(f"jac_{name}", [vx, vp], [_nonzeros(jac)]), jac.sparsity()),
        "grad": (ca.Function(f"grad_{name}", [vx, vp], [_nonzeros(grad)]), grad.sparsity()),
        "hess": (ca.Function(hname, [vx, vp, lam_f, lam_g], [_nonzeros(hess)]), hess.sparsity()),
    }


def derivation_tag() -> str:
    """A digest of the code that derives the blocks' derivative functions (the source of
    :func:`_derivative_functions` and its helpers, as this module currently binds them).

    Derivatives are never serialised for a cache key (:mod:`verimpc.mpc.codegen`): they
    are keyed by their base function, their kind and this tag, so a library compiled by
    another version of the derivation is never loaded for this one."""
    code = (_derivative_functions, _nonzeros, _weight_tag)
    tag = _DERIVATION_TAGS.get(code)
    if tag is None:
        tag = _DERIVATION_TAGS[code] = _source_digest(code)
    return tag


#: :func:`derivation_tag` per binding of the derivation code (one entry, unless patched)
_DERIVATION_TAGS: dict = {}


def _source_digest(code: tuple) -> str:
    parts = []
    for obj in code:
        try:
            parts.append(inspect.getsource(obj))
        except (OSError, TypeError):  # no source (frozen / compiled module): its code object
            parts.append(repr(getattr(obj, "__code__", obj)))
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()[:16]


class FunctionCache:
    """Structurally identical ``casadi.Function`` s and their block derivatives, shared
    across the NLPs of a process (see the module docstring).

    Parameters
    ----------
    maxsize : int
        Most functions kept (least recently used dropped first), and as many derivative
        sets.
    enabled : bool, optional
        Default: True unless the environment variable ``VERIMPC_SHARE_FUNCTIONS`` is ``0``.

    Attributes
    ----------
    hits, misses : int
        Lookups of :meth:`function` and :meth:`derivatives` served from / added to the cache.
    """

    def __init__(self, maxsize: int = 64, enabled: bool | None = None) -> None:
        if int(maxsize) < 1:
            raise ValueError(f"maxsize must be positive, got {maxsize}")
        self.maxsize = int(maxsize)
        self.enabled = os.environ.get("VERIMPC_SHARE_FUNCTIONS", "1") != "0" if enabled is None else bool(enabled)
        self._functions: OrderedDict[str, ca.Function] = OrderedDict()
        self._derivatives: OrderedDict[tuple, dict] = OrderedDict()
        self.hits = self.misses = 0
        self._lock = threading.RLock()  # (NLPs built in threads, e.g. a threaded Dask worker)

    def __len__(self) -> int:
        return len(self._functions)

    def clear(self) -> None:
        """Drop every cached function and derivative (the counters are kept)."""
        with self._lock:
            self._functions.clear()
            self._derivatives.clear()

    @staticmethod
    def key(stem: str, inputs: Sequence[Any], outputs: Sequence[Any], opts: dict | None = None, names=()) -> str:
        """The structural key of ``casadi.Function(stem, inputs, outputs, *names, opts)``:
        SHA-256 of the CasADi version, the options and the serialisation of the function
        without options (hex, 64 digits)."""
        raw = ca.Function(stem, list(inputs), list(outputs), *names)
        h = hashlib.sha256()
        h.update(f"casadi {getattr(ca, '__version__', '')}|{sorted((opts or {}).items())!r}|".encode())
        h.update(raw.serialize().encode())
        return h.hexdigest()

    def function(
        self,
        name: str,
        stem: str,
        inputs: Sequence[Any],
        outputs: Sequence[Any],
        opts: dict | None = None,
        names: Sequence[Sequence[str]] = (),
    ) -> ca.Function:
        """``casadi.Function`` of ``inputs -> outputs`` (SX) with ``opts``: the cached one of
        the same structure, named ``<stem>_<digest>``, or, with the cache disabled, a new
        one named ``name``.  ``names``: optional ``(input names, output names)``."""
        args: list[Any] = [list(inputs), list(outputs), *names, dict(opts or {})]
        if not self.enabled:
            return ca.Function(name, *args)
        digest = self.key(stem, inputs, outputs, opts, names)
        return self._cached(self._functions, digest, lambda: ca.Function(f"{stem}_{digest[:16]}", *args))

    def _cached(self, table: OrderedDict, key: Any, build: Callable[[], Any]) -> Any:
        """``table[key]`` (counted as a hit, most recently used now), else ``build()`` stored
        under ``key`` (a miss; built outside the lock, the least recently used entries
        dropped beyond :attr:`maxsize`)."""
        with self._lock:
            hit = table.get(key)
            if hit is not None:
                table.move_to_end(key)
                self.hits += 1
                return hit
            self.misses += 1
        value = build()
        with self._lock:
            value = table.setdefault(key, value)  # (another thread may have built it)
            table.move_to_end(key)
            while len(table) > self.maxsize:
                table.popitem(last=False)
        return value

    def digest(self, fn: ca.Function) -> str | None:
        """The key of ``fn`` if it is a function this cache handed out (and still holds)."""
        name = fn.name()
        cut = name.rfind("_")
        if cut < 0:
            return None
        with self._lock:
            for digest, cached in self._functions.items():  # (at most maxsize entries)
                if digest.startswith(name[cut + 1 :]) and cached is fn:
                    return digest
        return None

    def derivatives(self, fn: ca.Function, f_weight: float) -> dict:
        """:func:`_derivative_functions` of ``fn``, shared for a cached ``fn`` (keyed by its
        digest, the weight and :func:`derivation_tag`)."""
        digest = self.digest(fn) if self.enabled else None
        if digest is None:
            return _derivative_functions(fn, f_weight)
        key = (digest, repr(float(f_weight)), derivation_tag())
        return self._cached(self._derivatives, key, lambda: _derivative_functions(fn, f_weight))


#: The process-wide cache of :class:`FunctionCache` used by the MPC formulation.
FUNCTIONS = FunctionCache()


def _scatter(n_out: int, targets: np.ndarray, keep: np.ndarray | None = None) -> ca.DM:
    """Sparse 0/1 matrix adding entry ``t`` of a vector into ``out[targets[t]]`` (entries
    with ``keep[t]`` False are dropped)."""
    cols = np.arange(targets.size)
    if keep is not None:
        cols, targets = cols[keep], targets[keep]
    return ca.DM(
        ca.Sparsity.triplet(n_out, cols.size if keep is None else keep.size, targets.tolist(), cols.tolist()), 1.0
    )


class BlockNLP:
    """An NLP ``min f(x, p) s.t. lbg <= g(x, p) <= ubg`` made of :class:`Block` s.

    Parameters
    ----------
    n_x, n_p : int
        Sizes of the decision and parameter vectors.
    name : str
    """

    def __init__(self, n_x: int, n_p: int, name: str = "nlp") -> None:
        self.n_x, self.n_p, self.name = int(n_x), int(n_p), name
        self.blocks: list[Block] = []
        self.n_g = 0

    def add(
        self,
        name: str,
        fn: ca.Function,
        ix: np.ndarray,
        ip: np.ndarray | None = None,
        *,
        lbg: float | np.ndarray = 0.0,
        ubg: float | np.ndarray = 0.0,
        labels: Sequence[str] | Callable[[int, int], str] | None = None,
        f_weight: float = 1.0,
        per_move: int = 0,
    ) -> Block:
        """Append a block (constraint rows in instance-major order)."""
        ix = np.atleast_2d(np.asarray(ix, dtype=int))
        ip = np.zeros((1, 0), dtype=int) if ip is None else np.atleast_2d(np.asarray(ip, dtype=int))
        if fn.n_in() != 2 or fn.n_out() != 2 or fn.size1_out(1) != 1:
            raise ValueError(f"block {name}: fn must map (vx, vp) to (g, f) with a scalar f")
        if fn.nnz_in(0) != ix.shape[1] or fn.nnz_in(1) != ip.shape[1]:
            raise ValueError(f"block {name}: fn takes {fn.nnz_in(0)}+{fn.nnz_in(1)} inputs, got {ix.shape}, {ip.shape}")
        if ip.shape[0] not in (1, ix.shape[0]):
            raise ValueError(f"block {name}: ip must have one row or one per instance")
        if np.any(ix < 0) or np.any(ix >= self.n_x + self.n_p) or np.any(ip < 0) or np.any(ip >= self.n_p):
            raise ValueError(f"block {name}: index out of range")
        if any(len(set(row)) != len(row) for row in ix.tolist()):
            raise ValueError(f"block {name}: decision-variable indices must be distinct within an instance")
        K, ng = ix.shape[0], int(fn.size1_out(0))
        size = K * ng
        if labels is None:
            labels = [f"{name}[{k}][{j}]" for k in range(K) for j in range(ng)]
        elif callable(labels):
            labels = [labels(k, j) for k in range(K) for j in range(ng)]
        labels = list(labels)
        if len(labels) != size:
            raise ValueError(f"block {name}: {size} constraint entries but {len(labels)} labels")
        block = Block(
            name,
            fn,
            ix,
            ip,
            np.broadcast_to(np.asarray(lbg, dtype=float), (size,)).copy(),
            np.broadcast_to(np.asarray(ubg, dtype=float), (size,)).copy(),
            labels,
            float(f_weight),
            int(per_move),
            self.n_g,
        )
        self.blocks.append(block)
        self.n_g += size
        return block

    # ------------------------------------------------------------------ numerics
    @property
    def lbg(self) -> np.ndarray:
        return np.concatenate([b.lbg for b in self.blocks]) if self.blocks else np.zeros(0)

    @property
    def ubg(self) -> np.ndarray:
        return np.concatenate([b.ubg for b in self.blocks]) if self.blocks else np.zeros(0)

    @property
    def labels(self) -> list[str]:
        return [lab for b in self.blocks for lab in b.labels]

    def small_functions(self) -> list[ca.Function]:
        """Every block function and derivative (what code generation compiles), each once:
        blocks on one function (e.g. a plan's and a tail's disturbance pinning) share it
        and, for the same objective weight, its derivatives.

        Raises
        ------
        ValueError
            If two different functions have the same name."""
        out: dict[str, ca.Function] = {}
        for i, b in enumerate(self.blocks):
            if not b.derivatives:
                same = [a for a in self.blocks[:i] if a.fn is b.fn]  # (derivatives set above)
                if same and same[0].f_weight == b.f_weight:
                    b.derivatives = same[0].derivatives
                else:
                    b.derivatives = FUNCTIONS.derivatives(b.fn, b.f_weight)
                    if same:  # another weight: only the Hessian differs
                        b.derivatives = {**b.derivatives, **{k: same[0].derivatives[k] for k in ("jac", "grad")}}
            for fn in [b.fn] + [fn for fn, _sp in b.derivatives.values()]:
                if out.setdefault(fn.name(), fn) is not fn:
                    raise ValueError(f"{self.name}: two different functions are named {fn.name()!r}")
        return list(out.values())

    def derived_functions(self) -> dict[str, tuple[ca.Function, str]]:
        """``{derivative name: (block function, how)}`` of :meth:`small_functions` (the
        derivatives are determined by the block function, its objective weight and the
        derivation code, :func:`derivation_tag`)."""
        self.small_functions()
        tag = derivation_tag()
        return {
            fn.name(): (b.fn, f"{kind}:f_weight={b.f_weight!r}:derivation={tag}")
            for b in self.blocks
            for kind, (fn, _sp) in b.derivatives.items()
        }

    def digests(self) -> dict[str, str]:
        """``{name: structural key}`` of the block functions handed out by :data:`FUNCTIONS`
        (what :mod:`verimpc.mpc.codegen` keys them by instead of serialising them)."""
        out = {}
        for b in self.blocks:
            d = FUNCTIONS.digest(b.fn) if FUNCTIONS.enabled else None
            if d is not None:
                out[b.fn.name()] = d
        return out

    def build(self, compiled: dict[str, ca.Function] | None = None) -> dict[str, ca.Function]:
        """The NLP functions in the form ``casadi.nlpsol`` takes.

        Parameters
        ----------
        compiled : dict, optional
            Replacements of small functions by name (e.g. compiled externals).

        Returns
        -------
        dict
            ``"nlp"``: ``(x, p) -> (f, g)``; ``"grad_f"``: ``(x, p) -> (f, grad_f)``;
            ``"jac_g"``: ``(x, p) -> (g, jac_g)``; ``"hess_lag"``: ``(x, p, lam_f, lam_g) ->
            triu(hess)`` (Ipopt); ``"hess_lag_full"``: the same, full symmetric
            (``sqpmethod``); ``"jac_fg"``: ``(x, p) -> (f, grad_f, g, jac_g)``.
        """
        self.small_functions()
        compiled = compiled or {}

        def use(fn: ca.Function) -> ca.Function:
            return compiled.get(fn.name(), fn)

        x, p = ca.MX.sym("x", self.n_x), ca.MX.sym("p", self.n_p)
        xp = ca.vertcat(x, p)
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", self.n_g)
        f_terms, g_parts, jac_nz, grad_nz, hess_nz = [], [], [], [], []
        jac_rows, jac_cols, grad_idx, hess_rows, hess_cols = [], [], [], [], []
        for b in self.blocks:
            K, ng = b.K, b.ng
            vx = ca.reshape(xp[b.ix.reshape(-1).tolist()], b.ix.shape[1], K)
            vp = ca.reshape(p[b.ip.reshape(-1).tolist()], b.ip.shape[1], b.ip.shape[0])
            mapped = (lambda fn, K=K: use(fn).map(K)) if K > 1 else use
            g_b, f_b = mapped(b.fn)(vx, vp)
            g_parts.append(ca.vec(g_b))
            f_terms.append(b.f_weight * ca.sum2(f_b))
            # Jacobian nonzeros and where they go
            jfn, jsp = b.derivatives["jac"]
            if jsp.nnz():
                jac_nz.append(ca.vec(mapped(jfn)(vx, vp)))
                r, c = (np.asarray(v, dtype=int) for v in jsp.get_triplet())
                k = np.repeat(np.arange(K), r.size)
                jac_rows.append(b.offset + k * ng + np.tile(r, K))
                jac_cols.append(b.ix[k, np.tile(c, K)])
            gfn, gsp = b.derivatives["grad"]
            if gsp.nnz():
                grad_nz.append(ca.vec(mapped(gfn)(vx, vp)))
                r, _c = (np.asarray(v, dtype=int) for v in gsp.get_triplet())
                k = np.repeat(np.arange(K), r.size)
                grad_idx.append(b.ix[k, np.tile(r, K)])
            hfn, hsp = b.derivatives["hess"]
            if hsp.nnz():
                lg = ca.reshape(lam_g[b.offset : b.offset + K * ng], ng, K) if ng else ca.MX(0, K)
                hess_nz.append(ca.vec(mapped(hfn)(vx, vp, lam_f, lg)))
                r, c = (np.asarray(v, dtype=int) for v in hsp.get_triplet())
                k = np.repeat(np.arange(K), r.size)
                gr, gc = b.ix[k, np.tile(r, K)], b.ix[k, np.tile(c, K)]
                hess_rows.append(np.minimum(gr, gc))
                hess_cols.append(np.maximum(gr, gc))
        cat = lambda parts: np.concatenate(parts) if parts else np.zeros(0, dtype=int)  # noqa: E731
        f = ca.sum1(ca.vertcat(*f_terms)) if f_terms else ca.MX(0.0)
        g = ca.vertcat(*g_parts) if g_parts else ca.MX(0, 1)
        # Jacobian of g
        nx = self.n_x
        # Jacobian of g (columns of parameters dropped)
        jr, jc = cat(jac_rows), cat(jac_cols)
        jkeep = jc < nx
        jsp, jmap = ca.Sparsity.triplet(self.n_g, nx, jr[jkeep].tolist(), jc[jkeep].tolist(), True)
        jtarget = np.zeros(jr.size, dtype=int)
        jtarget[jkeep] = np.asarray(jmap, dtype=int)
        jv = ca.vertcat(*jac_nz) if jac_nz else ca.MX(0, 1)
        jac = ca.MX(jsp, ca.mtimes(_scatter(jsp.nnz(), jtarget, jkeep), jv))
        # gradient of f (dense)
        gi = cat(grad_idx)
        gv = ca.vertcat(*grad_nz) if grad_nz else ca.MX(0, 1)
        gkeep = gi < nx
        grad = ca.densify(ca.mtimes(_scatter(nx, np.where(gkeep, gi, 0), gkeep), gv)) if gi.size else ca.MX.zeros(nx)
        # Hessian of the Lagrangian (upper triangle; entries of several blocks summed)
        hr, hc = cat(hess_rows), cat(hess_cols)
        hkeep = hc < nx  # hr <= hc
        hsp, hmap = ca.Sparsity.triplet(nx, nx, hr[hkeep].tolist(), hc[hkeep].tolist(), True)
        htarget = np.zeros(hr.size, dtype=int)
        htarget[hkeep] = np.asarray(hmap, dtype=int)
        hv = ca.vertcat(*hess_nz) if hess_nz else ca.MX(0, 1)
        hess = ca.MX(hsp, ca.mtimes(_scatter(hsp.nnz(), htarget, hkeep), hv))
        full = hess + ca.triu(hess, False).T
        self.jac_sparsity, self.hess_sparsity = jsp, hsp
        return {
            "nlp": ca.Function(self.name, [x, p], [f, g], ["x", "p"], ["f", "g"]),
            "grad_f": ca.Function(f"{self.name}_grad_f", [x, p], [f, grad], ["x", "p"], ["f", "grad_f_x"]),
            "jac_g": ca.Function(f"{self.name}_jac_g", [x, p], [g, jac], ["x", "p"], ["g", "jac_g_x"]),
            "hess_lag": ca.Function(
                f"{self.name}_hess_lag",
                [x, p, lam_f, lam_g],
                [hess],
                ["x", "p", "lam_f", "lam_g"],
                ["triu_hess_gamma_x_x"],
            ),
            "hess_lag_full": ca.Function(
                f"{self.name}_hess_lag_full",
                [x, p, lam_f, lam_g],
                [full],
                ["x", "p", "lam_f", "lam_g"],
                ["hess_gamma_x_x"],
            ),
            "jac_fg": ca.Function(
                f"{self.name}_jac_fg", [x, p], [f, grad, g, jac], ["x", "p"], ["f", "grad_f_x", "g", "jac_g_x"]
            ),
        }
