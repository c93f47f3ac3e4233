"""The autonomous vehicle on an icy road (ref. [10] of the paper; docs/reference/ref10_case_studies.md §1).

Kinematic bicycle with state ``x = (X, Y, psi, v)``, input ``u = (a, delta)`` (acceleration,
front steering angle) and one disturbance ``w = gamma(X, Y)``, the ice coefficient
(``1 - gamma`` is the friction ratio)::

    beta(delta) = atan(l_r tan(delta) / (l_r + l_f)) = atan(0.6 tan(delta))
    X'   = v cos(psi + beta)
    Y'   = v sin(psi + beta)
    psi' = (v / l_r) sin(beta)
    v'   = a (1 - clip(gamma, 0, 0.8))

with ``l_r = 3.3``, ``l_f = 2.2`` (the authors' ``kinematic_bicycle_icystate.m``).

The clip.  The true ice field is clipped to ``[0, 0.8]`` by construction (the friction
ratio lies in ``[0.2, 1]``), so ``clip(gamma)`` equals ``gamma`` at the truth and the
vector field is the authors' one there.  Writing the clip into ``f`` lets the *known*
physical range enter the reachable sets: the learner's GP bounds ``[gamma_lo, gamma_hi]``
(for gamma, possibly outside ``[0, 0.8]`` far from data) act through ``clip``, an
increasing function, so the decomposition below stays valid and is tighter.  Pass
``gamma_range=None`` for the unclipped model (the authors' embedding, whose clip lines are
commented out).

Decomposition function (hand-derived, tight; ``u`` exact so ``beta`` is exact;
``theta = psi + beta``)::

    d^X   = d^{b1b2}((v, d_cos(theta, thetah)), (vh, d_cos(thetah, theta)))
    d^Y   = d^{b1b2}((v, d_sin(theta, thetah)), (vh, d_sin(thetah, theta)))
    d^psi = d_scale(sin(beta) / l_r, v, vh)
    d^v   = a (1 - clip(wh))  if a >= 0  else  a (1 - clip(w))

(the authors' ``kin_bike_icystate_emb_mpc.m`` rows, eq. (47) products).  Each row is the
exact range of its term over the box, so conditions (1)-(4) of Sec. 5.1 hold (property-tested
in tests/test_icy_vehicle.py).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from ..backend import backend_of
from ..boxes import Box
from ..decomposition import d_cos, d_mul, d_scale, d_sin, excludes_zero, mul_range_pair, sin_cos_range
from ..mpc.costs import CostContext, CostTerms
from ..problem import SafeExplorationProblem, with_eq17_beta
from ..system import MixedMonotoneSystem
from .fields import AnchorField

__all__ = [
    "icy_vehicle",
    "slip_angle",
    "L_R",
    "L_F",
    "GAMMA_RANGE",
    "IcyExplorationCost",
    "IcyField",
    "icy_road",
    "ICY_GP",
    "ICY_SAFE",
    "ICY_AUTHORS_SAFE",
    "ICY_GOAL",
    "ICY_UNSAFE",
    "ICY_INPUTS",
    "ICY_X0",
    "icy_pi_safe",
    "icy_authors_pi_safe",
    "icy_vehicle_problem",
]

#: Distance of the rear axle from the centre of mass (5.5 * 0.6).
L_R = 3.3
#: Distance of the front axle from the centre of mass (5.5 * 0.4).
L_F = 2.2
#: Physical range of the ice coefficient (the truth field is clipped to it).
GAMMA_RANGE = (0.0, 0.8)


def slip_angle(delta: Any, l_r: float = L_R, l_f: float = L_F) -> Any:
    """``beta(delta) = atan(l_r tan(delta) / (l_r + l_f))`` (numpy, floats or CasADi)."""
    B = backend_of(delta)
    return B.arctan(l_r / (l_r + l_f) * B.tan(delta))


def icy_vehicle(*, gamma_range: tuple[float, float] | None = GAMMA_RANGE, auto: bool = False) -> MixedMonotoneSystem:
    """The kinematic bicycle on ice with its decomposition function (module docstring).

    Parameters
    ----------
    gamma_range : (float, float) or None, default (0, 0.8)
        Known range of the ice coefficient applied as ``clip(w, *gamma_range)`` inside
        ``f``; ``None``: no clip.
    auto : bool, default False
        Build the decomposition automatically (:func:`verimpc.auto.mixed_monotone`)
        instead of the hand-derived one.

    Returns
    -------
    MixedMonotoneSystem with n = 4 (X, Y, psi, v), m = 2 (a, delta), p = 1 (gamma).
    """
    if gamma_range is not None:
        g_lo, g_hi = (float(g) for g in gamma_range)
        if not g_lo <= g_hi:
            raise ValueError(f"gamma_range must be (low, high) with low <= high, got {gamma_range!r}")
    kr = L_R / (L_R + L_F)

    def clip(B: Any, w: Any) -> Any:
        if gamma_range is None:
            return w
        return B.minimum(B.maximum(w, g_lo), g_hi)

    def f(x, u, w):
        B = backend_of(x, u, w)
        _X, _Y, psi, v = B.split(x, 4)
        a, delta = B.split(u, 2)
        (g,) = B.split(w, 1)
        beta = B.arctan(kr * B.tan(delta))
        th = psi + beta
        return B.stack([v * B.cos(th), v * B.sin(th), v / L_R * B.sin(beta), a * (1.0 - clip(B, g))])

    def delta_fn(x, u, w, xh, wh):
        B = backend_of(x, u, w, xh, wh)
        _X, _Y, psi, v = B.split(x, 4)
        _Xh, _Yh, psih, vh = B.split(xh, 4)
        a, delta = B.split(u, 2)
        (g,) = B.split(w, 1)
        (gh,) = B.split(wh, 1)
        beta = B.arctan(kr * B.tan(delta))
        th, thh = psi + beta, psih + beta
        d_X = d_mul(v, d_cos(th, thh), vh, d_cos(thh, th))
        d_Y = d_mul(v, d_sin(th, thh), vh, d_sin(thh, th))
        d_psi = d_scale(B.sin(beta) / L_R, v, vh)
        d_v = d_scale(a, 1.0 - clip(B, gh), 1.0 - clip(B, g))
        return B.stack([d_X, d_Y, d_psi, d_v])

    def embedding(x, xh, u, w, wh):
        # both halves of eq. (7) in one pass, sharing the sin/cos ranges of theta and the
        # corner products (equal to (delta(x, u, w, xh, wh), delta(xh, u, wh, x, w)) on the
        # whole space: tests/test_icy_vehicle.py)
        B = backend_of(x, xh, u, w, wh)
        _X, _Y, psi, v = B.split(x, 4)
        _Xh, _Yh, psih, vh = B.split(xh, 4)
        a, delta = B.split(u, 2)
        (g,) = B.split(w, 1)
        (gh,) = B.split(wh, 1)
        beta = B.arctan(kr * B.tan(delta))
        th, thh = psi + beta, psih + beta
        smin, smax, cmin, cmax = sin_cos_range(B.minimum(th, thh), B.maximum(th, thh), B)
        ov, op = v <= vh, th <= thh
        nonzero_v = excludes_zero(v, vh, B)
        x_lo, x_hi = mul_range_pair(v, vh, cmin, cmax, ov, op, nonzero_v, B)
        y_lo, y_hi = mul_range_pair(v, vh, smin, smax, ov, op, nonzero_v, B)
        c = B.sin(beta) / L_R
        p_lo, p_hi = B.swap(c >= 0, c * v, c * vh)
        f_lo, f_hi = 1.0 - clip(B, gh), 1.0 - clip(B, g)  # (lower, upper) ends of 1 - clip(gamma)
        v_lo, v_hi = B.swap(a >= 0, a * f_lo, a * f_hi)
        return B.stack([x_lo, y_lo, p_lo, v_lo]), B.stack([x_hi, y_hi, p_hi, v_hi])

    names: dict[str, Any] = dict(
        state_names=("X", "Y", "psi", "v"), input_names=("a", "delta"), disturbance_names=("gamma",)
    )
    if auto:
        from ..auto import mixed_monotone

        return mixed_monotone(f, 4, 2, 1, name="icy vehicle (automatic)", **names)
    return MixedMonotoneSystem(4, 2, 1, f, delta_fn, name="icy vehicle", embedding=embedding, **names)


# =====================================================================================
# The scenario (the authors' av_mpc_example_icystate.m, with the changes documented in
# icy_vehicle_problem)
# =====================================================================================
#: (lengthscale, signal variance, noise variance) of the AV hyperparameters (sf = 0.01, l = 1.5, sn = 0.001).
ICY_GP = (1.5, 0.01, 0.001**2)
#: The 2-D anchors (X, Y, gamma) of the authors' state_based_ice_dist.m.
ICY_ANCHORS = np.array(
    [(-2, 0, -0.01), (0, 0, -0.01), (1, 0, 0.1), (2, 1, 0.2), (5, 0, 0.0), (5, 5, 0.2), (5, -5, -0.01), (7, 0, 0.1)],
    dtype=float,
)

_INF = math.inf
_TWO_PI = 2.0 * math.pi


class IcyField:
    """The true ice coefficient ``gamma(X, Y)``: the GP posterior mean through the authors'
    2-D anchors (AV hyperparameters), clipped to ``[0, 0.8]``.

    Call with numpy points of shape (..., 2) (result (...,)) or a CasADi (2, 1) column."""

    def __init__(
        self, anchors: Any = ICY_ANCHORS, hyper: tuple[float, float, float] = ICY_GP, clip: tuple = GAMMA_RANGE
    ) -> None:
        anchors = np.asarray(anchors, dtype=float)
        if anchors.ndim != 2 or anchors.shape[1] != 3:
            raise ValueError(f"anchors must have shape (a, 3) rows (X, Y, gamma), got {anchors.shape}")
        self.anchors = anchors
        self.clip = (float(clip[0]), float(clip[1]))
        self.mean = AnchorField(anchors[:, :2], anchors[:, 2], *hyper, name="gamma")

    def __call__(self, s: Any) -> Any:
        mu = self.mean(s)
        B = backend_of(mu)
        return B.minimum(B.maximum(mu, self.clip[0]), self.clip[1])

    def __repr__(self) -> str:
        return f"IcyField({len(self.anchors)} anchors, clip {self.clip})"


def icy_road(anchors: Any = ICY_ANCHORS) -> IcyField:
    """The 2-D ice field of the authors' ``state_based_ice_dist.m`` (2-D mode) — the ONE
    field that drives both the plant and the observations here (the authors' plant used
    the 1-D field of X, their learner the 2-D one; docs/reference/ref10_case_studies.md §1)."""
    return IcyField(anchors)


class IcyExplorationCost:
    """The authors' exploration cost of the vehicle (``sigma_x_plus_dist.m``)::

        J = sum_{d=0}^{D} ( |p_d - p_goal|_2 exp(-k sigma(p_d)) - k sigma(p_d) ),  k = 5,

    ``p_d`` the (X, Y) centre of the box at control instant d, ``sigma`` the current
    posterior std of the ice coefficient there (the 2-D GP).  A goal bias on the position
    only (speed and heading are free, unlike eq. (48) over the full state) plus an
    information term.  The norm is smoothed by ``eps`` as in
    :class:`verimpc.mpc.GoalDistanceCost`.

    Parameters
    ----------
    goal_position : (float, float)
    weight : float
        ``k`` (the authors: 5).
    component : int
        Disturbance component of the 2-D GP.
    coords : (int, int)
        State coordinates of the position.
    eps : float
    """

    name = "explore-icy"

    def __init__(
        self,
        goal_position: Any = (6.0, 0.0),
        weight: float = 5.0,
        component: int = 0,
        coords: tuple[int, int] = (0, 1),
        eps: float = 1e-4,
    ) -> None:
        self.goal_position = np.asarray(goal_position, dtype=float).reshape(2)
        self.weight = float(weight)
        self.component = int(component)
        self.coords = (int(coords[0]), int(coords[1]))
        self.eps = float(eps)

    def build(self, ctx: CostContext) -> CostTerms:
        total = 0.0
        k = self.weight
        for center in ctx.centers():
            px, py = center[self.coords[0]], center[self.coords[1]]
            _mu, sigma = ctx.provider.mean_std(self.component, [px, py], ctx.params)
            dx, dy = px - self.goal_position[0], py - self.goal_position[1]
            dist = (dx * dx + dy * dy + self.eps**2) ** 0.5
            total = total + dist * backend_of(sigma).exp(-k * sigma) - k * sigma
        return CostTerms(total)

    def initial_aux(self, inputs: np.ndarray) -> np.ndarray:
        return np.zeros(0)


def _xy_box(x0: float, x1: float, y0: float, y1: float) -> Box:
    """An unsafe box restricting only the position (psi and v span everything)."""
    return Box([x0, y0, -_INF, -_INF], [x1, y1, _INF, _INF], allow_inf=True)


#: Safe set used here (state order X, Y, psi, v): X ∈ [-2, 0], Y ∈ [-4.5, 4.5], psi ∈ [-2π, 2π],
#: v ∈ [-5, 5].  Smaller than the sheet's (Y ∈ [-5, 5] touches the road edges, v up to 50 m/s cannot
#: be stopped before the obstacles), so that Assumption 1 holds (see icy_pi_safe).
ICY_SAFE = Box([-2.0, -4.5, -_TWO_PI, -5.0], [0.0, 4.5, _TWO_PI, 5.0])
#: The authors' safe set: X ∈ [-2, 0], Y ∈ [-5, 5], psi ∈ [-2π, 2π], v ∈ [-50, 50].
ICY_AUTHORS_SAFE = Box([-2.0, -5.0, -_TWO_PI, -50.0], [0.0, 5.0, _TWO_PI, 50.0])
#: Goal: centre (6, 0, 0, 0) ± (1, 5, 2π, 15).
ICY_GOAL = Box([5.0, -5.0, -_TWO_PI, -15.0], [7.0, 5.0, _TWO_PI, 15.0])
#: Obstacles 1-3, then the upper and lower road edges (positions only).
ICY_UNSAFE = (
    _xy_box(0.5, 2.0, 2.0, 3.5),
    _xy_box(0.5, 2.0, -3.5, -2.0),
    _xy_box(3.0, 4.5, -1.0, 1.0),
    _xy_box(-2.0, 7.0, 5.0, 6.0),
    _xy_box(-2.0, 7.0, -6.0, -5.0),
)
#: Inputs: a ∈ [-600, 600], delta ∈ [-π/3, π/3].
ICY_INPUTS = Box([-600.0, -math.pi / 3], [600.0, math.pi / 3])
#: Initial state (X, Y, psi, v).
ICY_X0 = np.array([-1.5, 0.0, 0.0, 0.0])


def _bicycle_safety(x: Any, gain: float, a_max: float) -> Any:
    B = backend_of(x)
    v = B.split(x if B.name != "scalar" else list(x), 4)[3]
    a = B.minimum(B.maximum(-gain * v, -a_max), a_max)
    if B.name == "casadi":
        return B.stack([a, 0.0 * v])
    if B.name == "numpy" and np.ndim(a) > 0:
        return np.stack([a, np.zeros_like(a)], axis=-1)
    return np.array([float(a), 0.0])


def icy_pi_safe(x: Any, *, gain: float = 100.0, a_max: float = 600.0) -> Any:
    """The safety controller used here: brake, ``a = sat(-100 v, ±600)``, ``delta = 0``.

    Within the input box (the authors saturate at ±1000 although ``|a| <= 600``).  Why it
    satisfies Assumption 1 from :data:`ICY_SAFE` *forever*: with ``delta = 0`` the heading
    is constant and the car moves on a straight line; as ``|v| <= 5`` there, ``|a| =
    100|v| <= 500`` never saturates, so ``v' = -100 (1 - gamma) v`` with ``1 - gamma >= 0.2``
    for every admissible ice coefficient, hence ``|v(t)| <= |v0| e^{-20 t}`` and the whole
    future path is shorter than ``5 / 20 = 0.25`` m, less than the 0.5 m by which
    :data:`ICY_SAFE` is separated from every unsafe box (whatever the learner knows).
    The tube check (:func:`verimpc.algorithms.verify_safety_controller`) confirms it
    numerically (tests/test_safety_controllers.py).

    Returns an array (2,) for a state (n,), (..., 2) for a batch, a CasADi column for a
    symbol (backend operations, so :func:`verimpc.algorithms.closed_loop_system` can
    trace it)."""
    return _bicycle_safety(x, gain, a_max)


def icy_authors_pi_safe(x: Any) -> Any:
    """The authors' safety controller (``kin_bike_safety_control.m``): ``a = sat(-v / Ts,
    ±1000) = sat(-20 v, ±1000)``, ``delta = 0``.  Fails Assumption 1 from their safe set
    (from v = 50 m/s it needs more than 2.5 m to stop, into the obstacles), and its
    saturation exceeds the input box."""
    return _bicycle_safety(x, 20.0, 1000.0)


def icy_vehicle_problem(
    field: Callable[[Any], Any] | None = None,
    *,
    x0: Any = ICY_X0,
    safety: str = "braking",
    beta: float | str = 3.0,
    eta: float = 0.05,
    box_radius: Any = 0.0,
    D: int = 4,
    substeps: int = 7,
    extra_observations: Any = None,
    gamma_range: tuple[float, float] | None = GAMMA_RANGE,
) -> SafeExplorationProblem:
    """The icy-road vehicle of ref. [10] as a :class:`SafeExplorationProblem`.

    From the authors' code (docs/reference/ref10_case_studies.md §1): l_r = 3.3, l_f = 2.2; goal
    X ∈ [5, 7] (v ∈ [-15, 15]); the five unsafe boxes (three obstacles, two road edges);
    a ∈ [-600, 600], delta ∈ [-π/3, π/3]; h = 0.05 s, D = 4 moves with 7 integration
    points each; x0 = (-1.5, 0, 0, 0) with a zero-width box; GP with sf = 0.01, l = 1.5,
    sn = 0.001 on (X, Y), beta = 3; initial exact observations at X ∈ {-2, -1, 0} ×
    Y ∈ {0, -2, 2}; goal cost eq. (48) towards (6, 0, 0, 0).

    Changes (documented choices):

    * **one ice field** ``gamma(X, Y)`` (:func:`icy_road`, the 2-D field) drives the plant
      and the observations (the authors' plant used a different, 1-D field);
    * the vector field clips ``gamma`` to its physical range ``[0, 0.8]`` (see
      :func:`icy_vehicle`): the reachable sets use that known range;
    * **Assumption 1**: ``safety="braking"`` (default) uses :func:`icy_pi_safe` with the
      smaller safe set :data:`ICY_SAFE` (|Y| <= 4.5, |v| <= 5), for which it holds (by the
      closed-form argument of :func:`icy_pi_safe`; a box tube cannot prove it, since the
      braking car creeps for ever); ``safety="line-hold"`` uses the line-holding
      controller :class:`~verimpc.models.IcyLineHold` with its certified safe set
      :data:`~verimpc.models.ICY_HOLD_SAFE` (heading within 0.3 rad of the road, |Y| <= 4),
      whose invariance certificate holds forever; ``safety="authors"`` restores the authors' controller and safe set,
      which fail it (``run_algorithm1`` then refuses the problem unless
      ``assume_safe=True``);
    * exploration cost: the authors' AV cost :class:`IcyExplorationCost`
      (``sum(|p - (6, 0)| exp(-5 sigma) - 5 sigma)`` on the 2-D GP) as the problem's
      ``explore_cost`` (eq. (49) supports 1-D GP inputs only, and eq. (48) over the full
      state penalises speed, so the car creeps).
    * the GP surrogate of the planning NLPs samples hulls at 3 x 3 points
      (``surrogate_options``); plans are certified with sound bounds anyway.

    Parameters
    ----------
    field : callable, optional
        ``gamma(points (..., 2))`` replacing :func:`icy_road` (numpy; CasADi too for plots
        and baselines).  Its values should lie in ``gamma_range``.
    x0 : array_like (4,)
        Initial state (in the safe set).
    safety : {"braking", "line-hold", "authors"}
    beta : float or "eq17"
        Fixed multiplier, or ``"eq17"``: ``sqrt(beta_t)`` of eq. (17) with probability
        ``1 - eta`` (:func:`verimpc.problem.with_eq17_beta`).
    eta : float
        With ``beta="eq17"``.
    box_radius : float or array_like (4,)
        The MPC's box ``x ± box_radius`` (0: the paper's ``x[0] = xh[0]``).
    D, substeps : int
    extra_observations : array_like (k, 2), optional
        Further exact initial observations at these (X, Y) points (e.g. a surveyed road).
    gamma_range : (float, float) or None
        Passed to :func:`icy_vehicle`.

    Returns
    -------
    SafeExplorationProblem
    """
    if safety not in ("braking", "line-hold", "authors"):
        raise ValueError(f"safety must be 'braking', 'line-hold' or 'authors', got {safety!r}")
    gamma = icy_road() if field is None else field

    def true_disturbance(x: Any) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        return np.array([float(np.asarray(gamma(x[:2])).reshape(-1)[0])])

    obs = np.array([(X, Y) for Y in (0.0, -2.0, 2.0) for X in (-2.0, -1.0, 0.0)])
    if extra_observations is not None:
        extra = np.asarray(extra_observations, dtype=float).reshape(-1, 2)
        obs = np.vstack([obs, extra])
    values = np.asarray(gamma(obs), dtype=float).reshape(-1)
    pi_safe: Callable[[Any], Any]
    if safety == "braking":
        safe, pi_safe = ICY_SAFE, icy_pi_safe
    elif safety == "line-hold":
        from .icy_hold import ICY_HOLD_SAFE, IcyLineHold

        safe, pi_safe = ICY_HOLD_SAFE, IcyLineHold()
    else:
        safe, pi_safe = ICY_AUTHORS_SAFE, icy_authors_pi_safe
    ramp = np.array([[600.0, 0.0], [0.0, 0.0], [-600.0, 0.0], [0.0, 0.0]])
    guesses = [np.zeros((D, 2)), ramp[np.arange(D) % 4] * 0.5]
    if isinstance(beta, str) and beta != "eq17":
        raise ValueError(f"beta must be a number or 'eq17', got {beta!r}")
    problem = SafeExplorationProblem(
        name={"braking": "icy vehicle", "line-hold": "icy vehicle (line hold)"}.get(
            safety, "icy vehicle (authors' pi_safe)"
        ),
        system=icy_vehicle(gamma_range=gamma_range),
        true_disturbance=true_disturbance,
        disturbance_inputs=[(0, 1)],
        gp_hyperparameters=[ICY_GP],
        initial_observations=[(obs, values)],
        x0=np.asarray(x0, dtype=float),
        box_radius=box_radius,
        safe_set=safe,
        goal_set=ICY_GOAL,
        unsafe_sets=list(ICY_UNSAFE),
        input_box=ICY_INPUTS,
        h=0.05,
        D=D,
        substeps=substeps,
        pi_safe=pi_safe,
        beta=3.0 if isinstance(beta, str) else float(beta),
        gp_domain=(Box([-3.0, -5.5], [8.0, 5.5]),),  # gamma on (X, Y)
        goal_center=[6.0, 0.0, 0.0, 0.0],
        true_fields=[gamma],
        # the authors' AV exploration cost and a lighter GP surrogate (3 x 3 samples per
        # hull instead of 5 x 5: the 2-D surrogate dominates the NLP's size)
        explore_cost=IcyExplorationCost((6.0, 0.0)),
        initial_guesses=guesses,
        surrogate_options={"n_samples": 3},
    )
    return with_eq17_beta(problem, eta) if beta == "eq17" else problem
