"""Assumption 1 for all time: invariance certificates of the case studies' safety
controllers (:func:`verimpc.algorithms.certify_invariance`).

* :func:`boat_certificate` -- the boat's station-keeping controller
  (:class:`verimpc.models.BoatStationKeeping`) from :data:`verimpc.models.BOAT_STATION_SAFE`,
  in its error coordinates, for every river within the confidence band of the initial
  observations (``beta = 3``, the paper's fixed multiplier);
* :func:`boat_authors_certificate` -- the authors' braking ``pi_safe = (-50 v, 0)`` from
  the same region (refused: the boat drifts downstream);
* :func:`wind_certificate` -- the multirotor's hover controller
  (:class:`verimpc.models.HoverHold`, backstepping in error coordinates) around its
  hover point below the walls (not certified yet: see :mod:`verimpc.models.wind_hover`);
* :func:`icy_certificate` -- the vehicle's braking controller from its safe set, with
  the physical ice range ``gamma in [0, 0.8]``.

:func:`check_assumption1` turns a certificate into a :class:`~proofs_checks.result.CheckResult`.
A PASS needs a proof: the certificate of the validated integrator.  While only the
RK4 tube is available the check reports ``"not-available"`` and, in its details, what
the RK4 certificate found (an RK4 certificate is not a proof).

Which disturbance bounds Assumption 1 is proved for, and why: the paper's guarantee
(Theorem 1) holds on the event that the true ``g`` lies in the learner's confidence
band; on that event ``g`` lies in the band of the INITIAL data at every state (the
bands of eq. 12 are for all ``t``, and the later ones are used only where they are
narrower).  Proving Assumption 1 for every ``g`` in the initial band therefore proves it
on the same event, at no cost in probability.  The band is pointwise
(``|g(s) - mu_0(s)| <= beta sigma_0(s)`` at every ``s``), as eq. (10) states it.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from .result import CheckResult

__all__ = [
    "boat_certificate",
    "boat_authors_certificate",
    "wind_certificate",
    "icy_certificate",
    "check_assumption1",
    "check_assumption1_boat",
    "check_assumption1_wind_multirotor",
    "check_assumption1_icy_vehicle",
]

#: Candidate core of the hover controller in its error coordinates (y unbounded, v_y,
#: z - z_ref, r_z, e, r): altitudes -1.95..-1.35, below the walls.  Not certified yet
#: (its corner tubes diverge after about 2 s; verimpc.models.wind_hover, "Status").
WIND_CORE = ([-1.2, -0.45, -0.3, -0.15, -0.5], [1.2, 0.15, 0.3, 0.15, 0.5])


def boat_certificate(
    method: str = "rk4", region: Any = None, controller: Any = None, max_cells: int = 4096, horizon: float = 4.0
) -> Any:
    """The invariance certificate of the boat's station-keeping controller (module docstring)."""
    from verimpc.algorithms import ConfidenceBand, certify_invariance
    from verimpc.models import (
        BOAT_STATION_CORE,
        BOAT_STATION_SAFE,
        BoatErrorCoordinates,
        BoatStationKeeping,
        boat_problem,
    )

    problem = boat_problem()
    ctrl = controller if controller is not None else BoatStationKeeping.from_problem(problem)
    band = ConfidenceBand(problem.disturbance_model(), problem.beta, problem.gp_domain)
    return certify_invariance(
        problem,
        ctrl,
        BOAT_STATION_SAFE if region is None else region,
        band,
        horizon=horizon,
        h=problem.h,
        substeps=5,
        method=method,
        coordinates=BoatErrorCoordinates(ctrl),
        core=BOAT_STATION_CORE,
        max_cells=max_cells,
        split_scale=[0.5, 0.5, 0.25, 0.5],
    )


def boat_authors_certificate(method: str = "rk4", max_cells: int = 64) -> Any:
    """The authors' braking controller from the same region (identity coordinates)."""
    from verimpc.algorithms import ConfidenceBand, certify_invariance
    from verimpc.models import BOAT_STATION_SAFE, boat_pi_safe, boat_problem

    problem = boat_problem()
    band = ConfidenceBand(problem.disturbance_model(), problem.beta, problem.gp_domain)
    return certify_invariance(
        problem, boat_pi_safe, BOAT_STATION_SAFE, band, horizon=4.0, method=method, max_cells=max_cells
    )


def wind_certificate(
    method: str = "rk4", region: Any = None, controller: Any = None, max_cells: int = 1024, horizon: float = 6.0
) -> Any:
    """The hover controller's certificate: its core (``y`` unbounded) and ``region``
    (default: a small box around the hover point)."""
    from verimpc import Box
    from verimpc.algorithms import ConfidenceBand, certify_invariance
    from verimpc.models import HoverErrorCoordinates, HoverHold, wind_multirotor_problem

    problem = wind_multirotor_problem()
    ctrl = controller if controller is not None else HoverHold.from_problem(problem)
    band = ConfidenceBand(problem.disturbance_model(), problem.beta, problem.gp_domain)
    lo, hi = WIND_CORE
    core = Box([-math.inf, *lo], [math.inf, *hi], allow_inf=True)
    if region is None:
        region = Box([-1.0, -0.2, -1.6, -0.1, 0.2, -0.05], [0.0, 0.2, -1.4, 0.1, 0.28, 0.05])
    return certify_invariance(
        problem,
        ctrl,
        region,
        band,
        horizon=horizon,
        h=problem.h,
        substeps=5,
        method=method,
        coordinates=HoverErrorCoordinates(ctrl),
        core=core,
        max_cells=max_cells,
        split_scale=[1.0, 0.5, 0.2, 0.4, 0.1, 0.4],
    )


def icy_certificate(method: str = "rk4", pi_safe: Any = None, max_cells: int = 64) -> Any:
    """The vehicle's braking controller from its safe set for every ice coefficient in
    the physical range (identity coordinates)."""
    from verimpc import Box
    from verimpc.algorithms import certify_invariance
    from verimpc.models import ICY_SAFE, icy_vehicle_problem

    problem = icy_vehicle_problem()
    return certify_invariance(
        problem,
        pi_safe if pi_safe is not None else problem.pi_safe,
        ICY_SAFE,
        Box([0.0], [0.8]),
        horizon=1.0,
        method=method,
        max_cells=max_cells,
    )


def check_assumption1(name: str, claim: str, make: Any, gating: bool = True, require_proof: bool = True) -> CheckResult:
    """Run ``make(method)`` with the validated integrator (a proof) -- or, while it is not
    available, with RK4 and report ``"not-available"`` with the RK4 outcome.

    ``require_proof=False`` grades the RK4 certificate itself (passed / failed; for tests
    of the check and for exploring, never for a gating row)."""
    start = time.perf_counter()
    try:
        cert = make("validated")
        proof = True
    except ValueError as exc:
        if "method='validated' needs" not in str(exc):
            raise
        cert = make("rk4")
        proof = not require_proof
    details = {
        "holds_forever": cert.holds_forever,
        "status": cert.status,
        "message": cert.message,
        "integrator": cert.integrator,
        "is_proof": cert.is_proof,
        "region": cert.region,
        "core": cert.core,
        "coordinates": cert.coordinates.get("name"),
        "horizon": cert.horizon,
        "max_return_time": cert.max_return_time,
        "min_separation": cert.min_separation,
        "return_margin": cert.return_margin,
        "n_cells": cert.n_cells,
        "disturbance": cert.disturbance.get("statement"),
        "probability": cert.disturbance.get("probability", "none (a known bound)"),
        "certificate_time": cert.wall_time,
    }
    status = ("passed" if cert.holds_forever else "failed") if proof else "not-available"
    if not proof:
        details["note"] = "no validated integrator yet: the RK4 certificate above is not a proof"
    return CheckResult(
        name=name,
        claim=claim,
        equation="Assumption 1",
        success=cert.holds_forever and proof,
        statistic=float(cert.min_separation) if np.isfinite(cert.min_separation) else math.nan,
        statistic_name="smallest separation of the certified tubes from X_unsafe",
        n=cert.n_cells,
        wall_time=time.perf_counter() - start,
        details=details,
        status=status,
        gating=gating,
    )


def check_assumption1_boat(quick: bool = True, seed: int = 0) -> CheckResult:
    """Assumption 1 for the boat's station-keeping controller, for all time."""
    return check_assumption1(
        "assumption1_boat",
        "the station-keeping pi_safe keeps the boat out of X_unsafe for all time from its safe set, "
        "for every river in the confidence band of the initial data (Assumption 1)",
        lambda method: boat_certificate(method),
    )


def check_assumption1_wind_multirotor(quick: bool = True, seed: int = 0) -> CheckResult:
    """Assumption 1 for the multirotor's hover controller, for all time."""
    return check_assumption1(
        "assumption1_wind_multirotor",
        "the hover pi_safe keeps the multirotor out of X_unsafe for all time from its safe set, for every "
        "wind in the confidence band of the initial data (Assumption 1)",
        lambda method: wind_certificate(method),
    )


def check_assumption1_icy_vehicle(quick: bool = True, seed: int = 0) -> CheckResult:
    """Assumption 1 for the vehicle's braking controller, for all time, by box induction."""
    return check_assumption1(
        "assumption1_icy_vehicle",
        "the braking pi_safe keeps the vehicle out of X_unsafe for all time from its safe set, for every "
        "ice coefficient in [0, 0.8] (Assumption 1, by an invariance certificate)",
        lambda method: icy_certificate(method),
    )
