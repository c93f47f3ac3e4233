"""Conservative smooth maxima and minima (log-sum-exp) for NLP constraints.

``softmax_tau(v) = tau * log(sum exp(v_k / tau))`` satisfies
``max(v) <= softmax_tau(v) <= max(v) + tau * log(len(v))``, and
``softmin_tau(v) = -softmax_tau(-v)`` satisfies ``min(v) - tau*log(len(v)) <= softmin(v) <= min(v)``.
A constraint ``softmax_tau(v) - tau*log(len(v)) >= c`` therefore implies ``max(v) >= c``
(the smoothing can only make the constraint stricter).  The implementation shifts by
the exact maximum for numerical stability; the derivative of the shift cancels, so
the expression is smooth.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from ..backend import backend_of

__all__ = ["softmax", "softmin", "lower_softmax"]


def softmax(values: Sequence[Any], tau: float) -> Any:
    """Upper smooth maximum ``tau * log(sum exp(v / tau)) >= max(v)``."""
    vals = list(values)
    if not vals:
        raise ValueError("softmax needs at least one value")
    if len(vals) == 1 or tau <= 0:
        B = backend_of(*vals)
        out = vals[0]
        for v in vals[1:]:
            out = B.maximum(out, v)
        return out
    B = backend_of(*vals)
    top = vals[0]
    for v in vals[1:]:
        top = B.maximum(top, v)
    total = 0.0
    for v in vals:
        total = total + B.exp((v - top) / tau)
    return top + tau * B.log(total)


def softmin(values: Sequence[Any], tau: float) -> Any:
    """Lower smooth minimum ``-softmax(-v) <= min(v)``."""
    return -softmax([-v for v in values], tau)


def lower_softmax(values: Sequence[Any], tau: float) -> Any:
    """A smooth *lower* bound of ``max(v)``: ``softmax_tau(v) - tau*log(len(v))``."""
    vals = list(values)
    return softmax(vals, tau) - (tau * math.log(len(vals)) if tau > 0 else 0.0)
