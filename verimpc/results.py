"""The result convention shared by every verimpc result type.

Every function that computes something a user inspects (a tube, a plan, a certificate, a
closed-loop run, a check) returns a ``@dataclass(kw_only=True)`` with at least

``success : bool``
    Whether the computation achieved what was asked (a certified plan, an enclosed tube, a
    passed check).
``status : <Name>Status``
    Why, as a member of a :class:`ResultStatus` subclass defined next to the result type
    (``TubeStatus``, ``CertificateStatus``, ``MPCStatus``, ...).  The values are lowercase
    words joined by hyphens (``"tube-failed"``); a member *is* its string, so
    ``result.status == "tube-failed"`` holds.
``message : str``
    One sentence for a human, saying what happened and, on failure, what to try.
``wall_time : float``
    Wall-clock seconds the computation took.

A solver's own return string (Ipopt's ``"Solve_Succeeded"``, CVXPY's ``"optimal"``) is kept
verbatim in ``solver_status`` where there is a solver; ``status`` never holds it.
"""

from __future__ import annotations

import re
from enum import StrEnum
from typing import Protocol, runtime_checkable

__all__ = ["ResultStatus", "Result"]

_SPELLING = re.compile(r"^[a-z0-9]+(-[a-z0-9]+)*$")


class ResultStatus(StrEnum):
    """Base of the per-result status enumerations (lowercase-hyphen values).

    A subclass lists the outcomes of one result type; members compare equal to their
    values, so code that compares with strings keeps working.  Constructing a member from
    an unknown string raises a ``ValueError`` naming the accepted values.
    """

    @classmethod
    def _missing_(cls, value: object) -> ResultStatus:
        accepted = ", ".join(repr(m.value) for m in cls)
        raise ValueError(f"{value!r} is not a {cls.__name__}; accepted: {accepted}")

    @classmethod
    def check_spelling(cls) -> None:
        """Raise ``ValueError`` unless every value is lowercase words joined by hyphens."""
        bad = [m.value for m in cls if not _SPELLING.match(m.value)]
        if bad:
            raise ValueError(f"{cls.__name__} values must be lowercase-hyphen words, got {bad}")


@runtime_checkable
class Result(Protocol):
    """What every result type provides (see the module docstring)."""

    success: bool
    status: ResultStatus
    message: str
    wall_time: float
