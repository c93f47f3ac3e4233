"""Outward-rounded interval arithmetic, written once for numpy and CasADi.

The validated integrator (:mod:`verimpc.validated`) evaluates the embedding system in
this arithmetic.  An :class:`Iv` is a pair ``(lo, hi)`` of backend values — floats or
numpy arrays (element-wise, for tests) or CasADi ``SX`` expressions (the integrator
compiles the whole step into one ``casadi.Function``).  :class:`Arith` implements the
operations; every result encloses the exact real result of the operation over the
argument intervals, in IEEE arithmetic.

Error model (IEEE 754 binary64, round to nearest — the default rounding mode)
------------------------------------------------------------------------------
* ``+ - * /`` and ``sqrt`` are correctly rounded: a computed ``r`` of an exact result
  ``y`` satisfies ``|r - y| <= u |r| + eta0`` with ``u = 2**-53`` and
  ``eta0 = 2**-1074`` (gradual underflow).
* ``exp log sin cos tan atan tanh sinh cosh asinh erf expm1 log1p`` come from the C
  library (glibc's libm, called by CasADi's virtual machine; numpy's own kernels on the
  numpy path).  **Assumption:** they are accurate to 4 ulps, ``|r - y| <= 8 u |r| +
  eta0``.  glibc documents at most 2 ulps for these functions on x86-64 (its manual,
  "Known Maximum Errors in Math Functions"); 4 leaves a margin.
* Each raw result ``r`` is widened to ``down(r) = r - (|r| c + eta)`` and ``up(r) =
  r + (|r| c + eta)``, evaluated in the same arithmetic, with ``c = 4u`` for the
  correctly rounded operations, ``c = 32u`` for libm and ``eta = 2**-1000``.

  *Lemma.*  ``down(r) <= y <= up(r)``.  Proof for ``down`` (``up`` is symmetric):
  ``w = fl(fl(|r| c) + eta) >= (|r| c - eta0 + eta)(1 - u)`` (the product by a power of
  two is exact unless it underflows), and ``fl(r - w) <= (r - w) + u (|r| + w)``.  So
  ``fl(r - w) <= r - w (1 - u) + u|r| <= r - e|r| - 2 eta0 <= y`` whenever
  ``c (1 - u)^2 >= e + 2u`` and ``eta (1-u)^2 >= 3 eta0``, where ``e`` is the relative
  error above (``u`` or ``8u``); both hold with the constants chosen.

  The same widening may be applied after a ``min`` (``max``) of several raw values
  ``r_i`` of exact ``y_i``: ``down(min r_i) <= min y_i``.  (If the minimum ``m`` of the
  ``r_i`` is not ``r_k`` of the smallest ``y_k``, either ``r_k - e|r_k| >= m`` and
  ``down(m) <= m - eta0 <= y_k``, or ``m`` lies within ``e|r_k|`` of ``r_k``, so ``|m|
  >= (1 - e)|r_k|`` and ``down(m) <= r_k - (c(1-e) - ...)|r_k| <= y_k``.)  Interval
  products and quotients therefore round only their two selected corners.
* ``min``, ``max``, ``|.|``, negation, ``floor``, ``ceil``, ``sign``, comparisons and
  selections are exact on finite values.
* Non-finite values.  Every widening ``w`` (``inf`` or ``nan`` iff a raw value it widens
  was) is added to a *poison* sum of non-negative terms; so is ``nan`` for every domain violation
  (a divisor interval containing 0, ``log`` of a non-positive number, a pole of ``tan``
  inside an interval, ...).  With finite inputs, a finite poison proves that every
  intermediate value was finite — in particular that no ``fmin``/``fmax`` silently
  dropped a ``nan`` — and only then are the results used (otherwise the integrator
  reports a failure).  CasADi's on-the-fly simplifications (``x + 0 -> x``,
  ``(x + y) - y -> x``, ``x - x -> 0``, constant folding in binary64) only replace an
  expression by one with the same exact value and no more roundings, so the error
  bounds above still hold.
"""

from __future__ import annotations

import math
import sys
from typing import Any

import numpy as np

from ..decomposition import _extras

__all__ = ["Iv", "Arith", "C_BASIC", "C_LIBM", "ETA"]

U = 2.0**-53
#: Relative widening of a correctly rounded operation (4u).
C_BASIC = 2.0**-51
#: Relative widening of a libm function (32u, for an assumed accuracy of 4 ulps).
C_LIBM = 2.0**-48
#: Absolute widening (covers gradual underflow).
ETA = 2.0**-1000
DBL_MAX = sys.float_info.max
_NAN = math.nan
_TWO_PI = 2.0 * math.pi
#: Relative margin of the extremum tests of sin/cos/tan (dominates the rounding of the
#: test, about 1e-15 relative to the argument).
_TRIG_MARGIN = 2.0**-40
#: Beyond this magnitude the period index of an angle is not resolved: sin/cos -> [-1, 1].
_TRIG_LIMIT = 2.0**40


class Iv:
    """A closed interval ``[lo, hi]`` of backend values.

    ``exact`` marks a degenerate interval whose two ends are one exactly known number
    (an input or a constant: no rounding error yet); ``value`` holds that number when
    it is known while the code is generated (a constant of the graph)."""

    __slots__ = ("lo", "hi", "exact", "value")

    def __init__(self, lo: Any, hi: Any, exact: bool = False, value: float | None = None) -> None:
        self.lo, self.hi, self.exact, self.value = lo, hi, exact, value

    def __repr__(self) -> str:
        return f"Iv({self.lo!r}, {self.hi!r}{', exact' if self.exact else ''})"


class Arith:
    """Rounded interval operations on backend ``B`` (:data:`verimpc.backend.NUMPY` or
    :data:`~verimpc.backend.CASADI`), collecting the poison terms.

    Parameters
    ----------
    B : backend namespace
    zero : backend value
        A runtime zero (unused by the rules; kept for callers that need one).
    """

    def __init__(self, B: Any, zero: Any) -> None:
        self.B = B
        self.X = _extras(B)
        self.zero = zero
        self.poison_terms: list[Any] = []

    # ------------------------------------------------------------------ rounding
    def _lifted(self, raw: Any) -> Any:
        return self._lift(raw) if isinstance(raw, float) else raw

    def _track(self, w: Any) -> None:
        """Add a widening ``w`` (``>= 0``; ``inf``/``nan`` iff a raw value was) to the poison."""
        if self.B.name == "casadi" and w.is_constant():
            if not math.isfinite(float(w)):
                self.poison_terms.append(_NAN)
            return
        self.poison_terms.append(w)

    def poison_if(self, cond: Any) -> None:
        """Record a domain violation where ``cond`` holds."""
        self.poison_terms.append(self.B.where(cond, _NAN, 0.0))

    def poison(self) -> Any:
        """The poison sum: finite iff every widened raw value was finite and no domain
        violation occurred (a sum of non-negative widths, ``nan`` terms and zeros)."""
        total: Any = 0.0
        for term in self.poison_terms:
            total = total + term
        return total

    def down(self, raw: Any, c: float = C_BASIC) -> Any:
        raw = self._lifted(raw)
        w = self.B.abs(raw) * c + ETA
        self._track(w)
        return raw - w

    def up(self, raw: Any, c: float = C_BASIC) -> Any:
        raw = self._lifted(raw)
        w = self.B.abs(raw) * c + ETA
        self._track(w)
        return raw + w

    def both(self, raw: Any, c: float = C_BASIC) -> Iv:
        """The rounded enclosure ``[down(raw), up(raw)]`` of one raw result."""
        raw = self._lifted(raw)
        w = self.B.abs(raw) * c + ETA
        self._track(w)
        return Iv(raw - w, raw + w)

    def rounded(self, lo_raw: Any, hi_raw: Any, c: float = C_BASIC) -> Iv:
        """``[lo_raw, hi_raw]`` widened by one width ``(|lo_raw| + |hi_raw|) c + eta``
        (at least each end's own widening, so the lemma applies)."""
        lo_raw, hi_raw = self._lifted(lo_raw), self._lifted(hi_raw)
        B = self.B
        w = (B.abs(lo_raw) + B.abs(hi_raw)) * c + ETA
        self._track(w)
        return Iv(lo_raw - w, hi_raw + w)

    # ---------------------------------------------------------------- constructors
    def const(self, v: float) -> Iv:
        v = float(v)
        c = self._lift(v)
        return Iv(c, c, True, v)

    def _lift(self, v: float) -> Any:
        """A constant as a backend value (``SX`` constants fold in binary64 like the VM)."""
        if self.B.name == "casadi":
            import casadi as ca

            return ca.SX(v)
        return np.float64(v)

    def exact(self, x: Any) -> Iv:
        return Iv(x, x, True)

    # ------------------------------------------------------------------ arithmetic
    def add(self, a: Iv, b: Iv) -> Iv:
        if a.value == 0.0:
            return b
        if b.value == 0.0:
            return a
        if a.exact and b.exact:
            return self.both(a.lo + b.lo)
        return self.rounded(a.lo + b.lo, a.hi + b.hi)

    def neg(self, a: Iv) -> Iv:
        return Iv(-a.hi, -a.lo, a.exact, None if a.value is None else -a.value)

    def sub(self, a: Iv, b: Iv) -> Iv:
        if b.value == 0.0:
            return a
        if a.value == 0.0:
            return self.neg(b)
        if a.exact and b.exact:
            return self.both(a.lo - b.lo)
        return self.rounded(a.lo - b.hi, a.hi - b.lo)

    def scale(self, c: float, a: Iv) -> Iv:
        """``c * a`` for a constant ``c`` known while the code is generated."""
        c = float(c)
        if c == 0.0:
            return self.const(0.0)
        if c == 1.0:
            return a
        if c == -1.0:
            return self.neg(a)
        if a.exact:
            return self.both(a.lo * c)
        if abs(c) >= 1.0 and math.frexp(abs(c))[0] == 0.5:  # a power of two >= 1: exact unless overflow
            lo, hi = (a.lo * c, a.hi * c) if c > 0 else (a.hi * c, a.lo * c)
            self._track(self.B.abs(lo) + self.B.abs(hi))
            return Iv(lo, hi)
        if c > 0:
            return self.rounded(a.lo * c, a.hi * c)
        return self.rounded(a.hi * c, a.lo * c)

    def mul(self, a: Iv, b: Iv) -> Iv:
        """``a * b`` for two intervals of independent quantities (use :meth:`sqr` for one
        quantity times itself)."""
        if a.value is not None:
            return self.scale(a.value, b)
        if b.value is not None:
            return self.scale(b.value, a)
        B = self.B
        if a.exact and b.exact:
            return self.both(a.lo * b.lo)
        if a.exact:
            a, b = b, a
        if b.exact:  # a point of unknown sign
            p, q = a.lo * b.lo, a.hi * b.lo
            return self.rounded(B.minimum(p, q), B.maximum(p, q))
        p1, p2, p3, p4 = a.lo * b.lo, a.lo * b.hi, a.hi * b.lo, a.hi * b.hi
        lo = B.minimum(B.minimum(p1, p2), B.minimum(p3, p4))
        hi = B.maximum(B.maximum(p1, p2), B.maximum(p3, p4))
        return self.rounded(lo, hi)

    def sqr(self, a: Iv) -> Iv:
        if a.value is not None:
            return self.both(a.value * a.value)
        if a.exact:
            return self.both(a.lo * a.lo)
        B = self.B
        p, q = a.lo * a.lo, a.hi * a.hi
        inside = B.logical_and(a.lo <= 0.0, a.hi >= 0.0)
        r = self.rounded(B.minimum(p, q), B.maximum(p, q))
        return Iv(B.where(inside, 0.0, B.maximum(r.lo, 0.0)), r.hi)

    def div(self, a: Iv, b: Iv) -> Iv:
        B = self.B
        if b.value is not None:
            c = b.value
            if c == 0.0:
                self.poison_terms.append(_NAN)
                return self.const(0.0)
            if c == 1.0:
                return a
            if a.exact:
                return self.both(a.lo / c)
            if c > 0:
                return self.rounded(a.lo / c, a.hi / c)
            return self.rounded(a.hi / c, a.lo / c)
        # a divisor interval must exclude 0 (then the quotient is monotone in each argument)
        self.poison_if(B.logical_and(b.lo <= 0.0, b.hi >= 0.0))
        safe_lo = B.where(b.lo == 0.0, 1.0, b.lo)  # avoid 0/0 in the poisoned case
        safe_hi = B.where(b.hi == 0.0, 1.0, b.hi)
        if a.exact and b.exact:
            return self.both(a.lo / safe_lo)
        if b.exact:
            p, q = a.lo / safe_lo, a.hi / safe_lo
            return self.rounded(B.minimum(p, q), B.maximum(p, q))
        p1, p2, p3, p4 = a.lo / safe_lo, a.lo / safe_hi, a.hi / safe_lo, a.hi / safe_hi
        lo = B.minimum(B.minimum(p1, p2), B.minimum(p3, p4))
        hi = B.maximum(B.maximum(p1, p2), B.maximum(p3, p4))
        return self.rounded(lo, hi)

    def inv(self, a: Iv) -> Iv:
        return self.div(self.const(1.0), a)

    def mul_step(self, c: Any, a: Iv) -> Iv:
        """``[0, c] * a`` for a runtime ``c >= 0`` (the step ``[0, dt]`` or ``[0, dt^2]``)."""
        B = self.B
        return self.rounded(B.minimum(c * a.lo, 0.0), B.maximum(c * a.hi, 0.0))

    def powi(self, a: Iv, k: int) -> Iv:
        """Integer power ``a**k`` (repeated rounded multiplication; ``k < 0`` via 1/x)."""
        k = int(k)
        if k == 0:
            return self.const(1.0)
        if k == 1:
            return a
        if k == 2:
            return self.sqr(a)
        if k < 0:
            return self.inv(self.powi(a, -k))
        B = self.B
        if a.exact:
            return self._pow_exact(a, k)
        if k % 2 == 0:
            inside = B.logical_and(a.lo <= 0.0, a.hi >= 0.0)
            mig = B.where(inside, 0.0, B.minimum(B.abs(a.lo), B.abs(a.hi)))
            mag = B.maximum(B.abs(a.lo), B.abs(a.hi))
            return Iv(self._pow_nonneg(mig, k, down=True), self._pow_nonneg(mag, k, down=False))
        # odd: increasing
        lo = B.where(a.lo >= 0.0, self._pow_nonneg(a.lo, k, True), -self._pow_nonneg(-a.lo, k, False))
        hi = B.where(a.hi >= 0.0, self._pow_nonneg(a.hi, k, False), -self._pow_nonneg(-a.hi, k, True))
        return Iv(lo, hi)

    def _pow_exact(self, a: Iv, k: int) -> Iv:
        B = self.B
        mag = B.abs(a.lo)
        lo_m, hi_m = self._pow_nonneg(mag, k, True), self._pow_nonneg(mag, k, False)
        if k % 2 == 0:
            return Iv(lo_m, hi_m)
        neg = a.lo < 0.0
        return Iv(B.where(neg, -hi_m, lo_m), B.where(neg, -lo_m, hi_m))

    def _pow_nonneg(self, m: Any, k: int, down: bool) -> Any:
        """``m**k`` rounded down (up) for ``m >= 0``: binary powering, each product rounded
        in the same direction (all factors non-negative, so rounding is monotone)."""
        rnd = self.down if down else self.up
        B = self.B
        result = None
        base = m
        while k:
            if k & 1:
                result = base if result is None else B.maximum(rnd(result * base), 0.0)
            k >>= 1
            if k:
                base = B.maximum(rnd(base * base), 0.0)
        return result

    # ----------------------------------------------------------- exact operations
    def minimum(self, a: Iv, b: Iv) -> Iv:
        B = self.B
        return Iv(B.minimum(a.lo, b.lo), B.minimum(a.hi, b.hi), a.exact and b.exact)

    def maximum(self, a: Iv, b: Iv) -> Iv:
        B = self.B
        return Iv(B.maximum(a.lo, b.lo), B.maximum(a.hi, b.hi), a.exact and b.exact)

    def hull(self, a: Iv, b: Iv) -> Iv:
        B = self.B
        return Iv(B.minimum(a.lo, b.lo), B.maximum(a.hi, b.hi))

    def intersect(self, a: Iv, b: Iv) -> Iv:
        """``a ∩ b`` (both enclose the same quantity; the caller ensures it is not empty)."""
        B = self.B
        return Iv(B.maximum(a.lo, b.lo), B.minimum(a.hi, b.hi))

    def hull0(self, a: Iv) -> Iv:
        """``hull(a, {0})``."""
        B = self.B
        return Iv(B.minimum(a.lo, 0.0), B.maximum(a.hi, 0.0))

    def abs(self, a: Iv) -> Iv:
        B = self.B
        lo = B.where(a.lo >= 0.0, a.lo, B.where(a.hi <= 0.0, -a.hi, 0.0))
        return Iv(lo, B.maximum(-a.lo, a.hi), a.exact)

    def mag(self, a: Iv) -> Any:
        """``max |x|`` over ``a``."""
        return self.B.maximum(-a.lo, a.hi)

    def floor(self, a: Iv) -> Iv:
        return Iv(self.B.floor(a.lo), self.B.floor(a.hi), a.exact)

    def ceil(self, a: Iv) -> Iv:
        return Iv(self.B.ceil(a.lo), self.B.ceil(a.hi), a.exact)

    def sign(self, a: Iv) -> Iv:
        return Iv(self.B.sign(a.lo), self.B.sign(a.hi), a.exact)

    def select(self, cond: Any, a: Iv, b: Iv) -> Iv:
        """``a`` where ``cond`` (a runtime boolean), else ``b``."""
        B = self.B
        return Iv(B.where(cond, a.lo, b.lo), B.where(cond, a.hi, b.hi))

    def contains(self, a: Iv, x: float) -> Any:
        return self.B.logical_and(a.lo <= x, a.hi >= x)

    # ----------------------------------------------------------- libm functions
    def monotone(self, a: Iv, fn: Any, lo_clamp: float | None = None, hi_clamp: float | None = None) -> Iv:
        """An increasing libm function ``fn`` over ``a``, optionally clamped to its range."""
        B = self.B
        r = self.both(fn(a.lo), C_LIBM) if a.exact else self.rounded(fn(a.lo), fn(a.hi), C_LIBM)
        lo, hi = r.lo, r.hi
        if lo_clamp is not None:
            lo = B.maximum(lo, lo_clamp)
        if hi_clamp is not None:
            hi = B.minimum(hi, hi_clamp)
        return Iv(lo, hi)

    def exp(self, a: Iv) -> Iv:
        return self.monotone(a, self.B.exp, lo_clamp=0.0)

    def expm1(self, a: Iv) -> Iv:
        return self.monotone(a, self.X.expm1, lo_clamp=-1.0)

    def log(self, a: Iv) -> Iv:
        B = self.B
        bad = a.lo <= 0.0
        self.poison_if(bad)
        return self.monotone(Iv(B.where(bad, 1.0, a.lo), B.where(bad, 1.0, a.hi), a.exact), B.log)

    def log1p(self, a: Iv) -> Iv:
        B = self.B
        bad = a.lo <= -1.0
        self.poison_if(bad)
        return self.monotone(Iv(B.where(bad, 0.0, a.lo), B.where(bad, 0.0, a.hi), a.exact), self.X.log1p)

    def sqrt(self, a: Iv) -> Iv:
        B = self.B
        self.poison_if(a.lo < 0.0)
        lo = B.maximum(a.lo, 0.0)
        if a.exact:
            r = self.both(B.sqrt(lo))
            return Iv(B.maximum(r.lo, 0.0), r.hi)
        r = self.rounded(B.sqrt(lo), B.sqrt(B.maximum(a.hi, 0.0)))
        return Iv(B.maximum(r.lo, 0.0), r.hi)

    def tanh(self, a: Iv) -> Iv:
        return self.monotone(a, self.B.tanh, -1.0, 1.0)

    def atan(self, a: Iv) -> Iv:
        return self.monotone(a, self.B.arctan)

    def erf(self, a: Iv) -> Iv:
        return self.monotone(a, self.B.erf, -1.0, 1.0)

    def sinh(self, a: Iv) -> Iv:
        return self.monotone(a, self.X.sinh)

    def asinh(self, a: Iv) -> Iv:
        return self.monotone(a, self.X.asinh)

    def cosh(self, a: Iv) -> Iv:
        B = self.B
        fl, fh = self.X.cosh(a.lo), self.X.cosh(a.hi)
        inside = B.logical_and(a.lo <= 0.0, a.hi >= 0.0)
        r = self.rounded(B.minimum(fl, fh), B.maximum(fl, fh), C_LIBM)
        return Iv(B.maximum(B.where(inside, 1.0, r.lo), 1.0), r.hi)

    def _has_point(self, a: Iv, phase: float, period: float) -> Any:
        """Conservative test: some ``phase + k * period`` may lie in ``a`` (the interval is
        widened by a relative margin that dominates the rounding of the test)."""
        B = self.B
        e = (B.abs(a.lo) + B.abs(a.hi) + 1.0) * _TRIG_MARGIN
        lo, hi = a.lo - e, a.hi + e
        k = B.ceil((lo - phase) / period)
        return k * period + phase <= hi

    def _trig(self, a: Iv, fn: Any, crest: float, trough: float) -> Iv:
        B = self.B
        wide = B.logical_or(a.hi - a.lo >= 6.28, B.logical_or(B.abs(a.lo) >= _TRIG_LIMIT, B.abs(a.hi) >= _TRIG_LIMIT))
        fl, fh = fn(a.lo), fn(a.hi)
        if a.exact:
            r = self.both(fl, C_LIBM)
            lo, hi = r.lo, r.hi
        else:
            r = self.rounded(B.minimum(fl, fh), B.maximum(fl, fh), C_LIBM)
            lo = B.where(self._has_point(a, trough, _TWO_PI), -1.0, r.lo)
            hi = B.where(self._has_point(a, crest, _TWO_PI), 1.0, r.hi)
        lo = B.where(wide, -1.0, B.maximum(lo, -1.0))
        hi = B.where(wide, 1.0, B.minimum(hi, 1.0))
        return Iv(lo, hi)

    def sin(self, a: Iv) -> Iv:
        return self._trig(a, self.B.sin, 0.5 * math.pi, 1.5 * math.pi)

    def cos(self, a: Iv) -> Iv:
        return self._trig(a, self.B.cos, 0.0, math.pi)

    def tan(self, a: Iv) -> Iv:
        B = self.B
        self.poison_if(
            B.logical_or(
                B.logical_or(a.hi - a.lo >= 3.14, B.abs(a.lo) >= _TRIG_LIMIT),
                self._has_point(a, 0.5 * math.pi, math.pi),
            )
        )
        return self.monotone(a, B.tan)

    # -------------------------------------------------------- time polynomials
    def quadratic_range(self, C: Iv, Q: Iv, sa: Any, sb: Any) -> Iv:
        """An enclosure of ``{s c + s^2 q : s in [sa, sb], c in C, q in Q}`` for
        ``0 <= sa <= sb`` (backend values, exact): for each ``s`` the lower end is
        ``phi(s) = s C.lo + s^2 Q.lo`` (``s >= 0``); its minimum over ``[sa, sb]`` is at an
        end, or at the vertex ``-C.lo / (2 Q.lo)`` of a convex ``phi`` — taken whenever the
        vertex may lie inside (the test is biased to include it; the vertex value is below
        ``phi`` everywhere, so using it is never wrong).  The upper end likewise."""
        B = self.B
        from_zero = isinstance(sa, float) and sa == 0.0  # the whole step: the value at s = 0 is 0
        eb = self.exact(sb)
        sb2 = self.sqr(eb)

        def at(s: Iv, s2: Iv, c: Any, q: Any) -> Iv:
            return self.add(self.mul(s, self.exact(c)), self.mul(s2, self.exact(q)))

        lo_b, hi_b = at(eb, sb2, C.lo, Q.lo), at(eb, sb2, C.hi, Q.hi)
        if from_zero:
            lo, hi = B.minimum(lo_b.lo, 0.0), B.maximum(hi_b.hi, 0.0)
        else:
            ea = self.exact(sa)
            sa2 = self.sqr(ea)
            lo = B.minimum(at(ea, sa2, C.lo, Q.lo).lo, lo_b.lo)
            hi = B.maximum(at(ea, sa2, C.hi, Q.hi).hi, hi_b.hi)
        bias_lo, bias_hi = 1.0 - 1e-12, 1.0 + 1e-12
        # convex lower end with its vertex possibly in [sa, sb]: value -C.lo^2 / (4 Q.lo)
        convex = Q.lo > 0.0
        q_lo = B.where(convex, Q.lo, 1.0)
        inside_lo = B.logical_and(-C.lo >= 2.0 * q_lo * sa * bias_lo, -C.lo <= 2.0 * q_lo * sb * bias_hi)
        v_lo = self.div(self.neg(self.sqr(self.exact(C.lo))), self.scale(4.0, self.exact(q_lo))).lo
        lo = B.where(B.logical_and(convex, inside_lo), B.minimum(lo, v_lo), lo)
        # concave upper end: value C.hi^2 / (4 |Q.hi|)
        concave = Q.hi < 0.0
        q_hi = B.where(concave, Q.hi, -1.0)
        inside_hi = B.logical_and(C.hi >= -2.0 * q_hi * sa * bias_lo, C.hi <= -2.0 * q_hi * sb * bias_hi)
        v_hi = self.div(self.sqr(self.exact(C.hi)), self.scale(-4.0, self.exact(q_hi))).hi
        hi = B.where(B.logical_and(concave, inside_hi), B.maximum(hi, v_hi), hi)
        return Iv(lo, hi)

    # ----------------------------------------------------------------- booleans
    def as_bool(self, cond: Any) -> Any:
        """A backend truth value as 0.0/1.0 (CasADi comparisons already are)."""
        if self.B.name == "casadi":
            return cond
        return self.B.where(cond, 1.0, 0.0)
