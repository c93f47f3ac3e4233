"""Validated reachable tubes: rigorous enclosures of the embedding system (eqs. 7, 9, 11).

``embedding_tube(..., method="validated")`` returns boxes that contain every true state
at the sample times and, in ``Tube.enclosures``, boxes that contain it at *every* time
of each integration step — proved, in IEEE binary64 arithmetic, not estimated.  This
package implements it.

What is enclosed, and the theorems used
---------------------------------------
1. *Mixed monotonicity (eq. 9).*  Over a step ``[t, t + dt]`` let the disturbance bounds
   be a constant box ``W`` (eq. 7).  For every initial state in ``[lo, hi]`` and every
   measurable disturbance signal with values in ``W``, the true state lies in the box of
   the exact solution ``z(s) = (lo(s), hi(s))`` of the embedding system ``z' = G(z)``
   (eq. 7) at every ``s`` of the step.  ``G`` is Lipschitz (decomposition functions are
   continuous and piecewise smooth), so ``z`` is unique.
2. *Bounds that depend on the box (eq. 11).*  Per step the bounds are evaluated once, on
   a state box ``S``: ``W = w_bounds(S)``; the step is accepted only if its enclosure lies
   in ``S``.  Then the true state never leaves ``S``: the system with the disturbance
   ``g(t, proj_S x)`` has all disturbances in ``W``, so by 1. it stays in the enclosure
   ``⊆ S``, where it coincides with the true system, whose solution is unique.  The true
   disturbance must be ``w(t) = g(t, x(t))`` with ``g`` measurable in ``t`` and locally
   Lipschitz in ``x`` (a signal ``w(t)`` or a smooth field ``g(x)`` such as a GP mean),
   with ``g(t, x) ∈ w_bounds(X)`` whenever ``x ∈ X``.  This costs a little tightness
   against RK4, which re-evaluates the bounds at every stage (first order in the drift of
   the box over a step); for constant boxes there is no such loss.
3. *An a-priori enclosure (Picard-Lindelöf, Banach's fixed point theorem).*  The paths
   ``z(s) ∈ z0 + s B1 + s^2 A2`` (``s ∈ [0, dt]``, interval vectors ``B1``, ``A2``) form a
   closed convex set ``P``.  :mod:`.taylor` encloses ``G(z(s))`` along every path of
   ``P`` by a second-order Taylor model in ``s``, ``c0 + s c1 + s^2 c2``; so the Picard
   operator maps ``P`` into paths ``z0 + s c0 + s^2 (c1/2 + [0, dt/3] c2)``.  If
   ``c0 ⊆ B1`` and ``c1/2 + [0, dt/3] c2 ⊆ A2`` the operator maps ``P`` into itself, its
   fixed point — the embedding solution — lies in ``P``, and

   ``z(dt) ∈ z0 + dt c0 + dt^2/2 c1 + dt^3/3 c2``,
   ``z(s) ∈ z0 + [0, dt] c0 + [0, dt^2] A2`` for every ``s`` of the step.

   ``B1`` is the derivative at the start (a first, plain interval evaluation) and ``A2``
   a guess — the last step's image, extrapolated and widened; a second Taylor pass with
   ``A2`` replaced by its image (valid once the test holds) gives the endpoint.  When the
   test fails the guess is widened and the step retried, then halved (at most
   ``max_halvings`` times); after that the tube reports ``success=False``, status
   ``"no-enclosure"`` (e.g. a field that blows up) — never an unbounded box.
4. *Taylor models of the decomposition.*  The branches of a decomposition function
   (orientation tests ``x <= xh``, extrema of sin/cos inside a range, the sign of a
   factor) are decided over the whole step from the Taylor model of the *difference* of
   the compared quantities, so two corners of a thin box that drift together are still
   ordered.  With every branch decided the local error is ``O(dt^4)``; a branch that
   switches inside a step costs one first-order step.  Coordinates whose box is a point
   and whose dynamics involve only such coordinates (e.g. the multirotor's attitude
   under exact inputs) are integrated as one point each (``hi_j := lo_j`` in the graph,
   :mod:`.graph`), off the switching surface ``lo_j = hi_j`` of the decomposition.

The validated boxes are within 0.03 % of the RK4 tube at the same step for the boat's
case-study tube and within 1 % for the multirotor at its coarse 0.1 s step (0.01 % at a
four times finer step); ``benchmarks/bench_reach.py`` prints the figures.

Floating point
--------------
Every operation is rounded outward (:mod:`.interval`: the error model, the lemma that
makes the widening rigorous, the assumption that libm is accurate to 4 ulps, and the
poison sum that turns an overflow or a domain violation into a failed step).  The
graph's constants are the binary64 numbers the model code computed (``0.15``, ``pi``)
and are taken as exact; the right-hand side is widened by :data:`DEFECT` = 1e-15 to cover
the library's sin/cos ranges, which place the extrema at multiples of fl(pi)/2.  The
times of the enclosures are the binary64 multiples of the binary64 step.

Cost
----
One step is one evaluation of a ``casadi.Function`` (three interval passes over the graph
of ``G``, the guess and the Picard test; about 15 000 instructions for the boat, 110 000
for the closed loop of its station-keeping controller), built once per system and set of
point coordinates and cached in memory and on disk (``$VERIMPC_CACHE/validated``: the
next process deserialises it in a fraction of a second instead of seconds of symbolic
construction); in memory it is shared by every system whose embedding traces to the same
graph (:func:`~verimpc.validated.native.graph_key`: e.g. the systems each run of a
campaign builds), so a new system object costs two traces of its embedding, not a
deserialisation and a compiled library per object.  Per step the bounds are asked once
per state box (a retry of the Picard test on the same box reuses them), and a
:class:`~verimpc.gp.TabulatedWBounds` answers in one array (the same numbers).
:mod:`.native` evaluates it faster with the same binary64 numbers:

* one tube (a plan certificate, a ``pi_safe`` tail): the step's straight-line C (CasADi's
  code generator, value-preserving compiler flags), compiled in the background once the
  step function has served :data:`~verimpc.validated.integrator.COMPILE_AFTER`
  evaluations and cached on disk — about 4 times faster than CasADi's VM for the boat;
* many tubes (:func:`validated_tubes`, the cells of
  :func:`verimpc.algorithms.certify_invariance`): one call of a C interpreter of the
  instruction list per round for all tubes, the lanes stored contiguously — about 5 times
  faster per evaluation than the VM.

``use_engine("vm")`` (or ``VERIMPC_VALIDATED_ENGINE=vm``) keeps CasADi's VM, the former
path; without a C compiler it is the only one.  ``benchmarks/bench_certificates.py``
times both side by side and checks that the certificates are identical;
``benchmarks/bench_verify.py`` replays the certificates of real runs (Monte Carlo and
Algorithm 1) with a reference revision of this code and this tree, and checks identical
verdicts and bitwise-identical tubes.
"""

from .integrator import DEFECT, StepFunction, step_function, validated_tube, validated_tubes
from .native import use_engine

__all__ = ["validated_tube", "validated_tubes", "step_function", "StepFunction", "DEFECT", "use_engine"]
