"""Automatic decomposition functions for vector fields written with CasADi.

``mixed_monotone(f, n, m, p, method="natural")`` traces ``f(x, u, w)`` to an SX graph
and builds the decomposition function of Sec. 5.1 by interval evaluation of that
graph with the tight primitives of :mod:`verimpc.decomposition` (``"natural"``), by an
interval enclosure of the Jacobian (``"jacobian"``), or by the componentwise tighter
of both (``"best"``).  See :func:`mixed_monotone`.
"""

from .build import AutoDecomposition, AutoEmbedding, AutoVectorField, mixed_monotone
from .graph import SUPPORTED, UnsupportedOperationError

__all__ = [
    "mixed_monotone",
    "AutoDecomposition",
    "AutoEmbedding",
    "AutoVectorField",
    "UnsupportedOperationError",
    "SUPPORTED",
]
