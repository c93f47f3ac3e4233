"""Systems the checks run on by default (their sampling domains are in :mod:`.domain`)."""

from __future__ import annotations

from typing import Any

from verimpc.system import MixedMonotoneSystem

from .domain import default_domain

__all__ = ["resolve_system", "default_domain"]


def resolve_system(system: Any) -> MixedMonotoneSystem:
    """``"boat"``/``"multirotor"`` -> the case-study model; a system is returned unchanged."""
    if isinstance(system, MixedMonotoneSystem):
        return system
    if system == "boat":
        from verimpc.models import boat

        return boat()
    if system in ("multirotor", "planar multirotor"):
        from verimpc.models import planar_multirotor

        return planar_multirotor()
    raise ValueError(f"system must be 'boat', 'multirotor' or a MixedMonotoneSystem, got {system!r}")
