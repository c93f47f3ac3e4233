"""A station-keeping safety controller for the boat (Sec. 8.1) and the coordinates in
which its invariance is certified.

Why the authors' controller cannot work
---------------------------------------
The authors' ``pi_safe = (-50 v, 0)`` stops the boat; with ``v = 0`` it drifts with the
river (6 m/s downstream plus the cross flow), so no safe set of the river stretch is
invariant under it.  A boat can only stay where it is by heading upstream and matching
the flow.

The controller (:class:`BoatStationKeeping`)
--------------------------------------------
Write the boat's velocity through the water as ``q = (v cos psi, -v sin psi)`` (the
ground velocity is ``q + (g_x(x), g_y(y) - f_y)``, eq. 45) and let ``mu_x, mu_y`` be a
*known* estimate of the flow (here the posterior means of the initial observations).
The controller asks for the water velocity ::

    b(x, y) = (-s_x(x) - mu_x(x),  f_y - mu_y(y) - s_y(y)),

which, if it were exact, gives the ground velocity ``(-s_x(x), -s_y(y))``: a smooth
saturated pull ``s_x = S_x tanh(k_x (x - x_r) / S_x)`` (``s_y`` likewise, with different
saturations up- and downstream) towards the station ``(x_r, y_r)``.  The tracking error
``e = q - b`` is driven by ::

    q' = (d b / d t)_nominal - k_e e,

where the nominal rate of ``b`` uses the ground velocity with the flow estimate.  The
boat realises ``q'`` through ``v' = -v + u1`` (tangential) and ``v psi' = 0.15 v^2 u2``
(normal): ``u1 = v + a``, ``u2 = lat / (0.15 max(v, v_min)^2)`` with ``(a, lat)`` the
components of the requested ``q'`` along and across the heading, both saturated to the
input box ``|u1| <= 500``, ``|u2| <= pi/2``.

Error coordinates (:class:`BoatErrorCoordinates`)
-------------------------------------------------
In ``z = (e_x, e_y, x, y)`` and with the residual ``w~ = g - mu`` the closed loop is,
wherever the inputs do not saturate and ``v >= v_min``, EXACTLY ::

    e_x' = -k_e e_x - b_x'(x) w~_x         x' = e_x - s_x(x) + w~_x
    e_y' = -k_e e_y - b_y'(y) w~_y         y' = e_y - s_y(y) + w~_y

(``b_x' = -s_x' - mu_x'``; derivation: ``q' = R(psi) (a, lat)`` with ``R`` the rotation
into water coordinates, ``(a, lat)`` its inverse applied to the requested ``q'``, and
``e' = q' - b'(x) x'_true``).  That is block triangular with a negative diagonal: its box
tube contracts, where the tube of the same loop in ``(v, psi, x, y)`` cannot (the
position is steered through the heading: a negative loop through two states).  Elsewhere
the field is the linear one plus a saturation correction (the dead-zone form: ``-d1 c -
corr s`` and ``d1 s - corr c``, zero where nothing saturates); the embedding adds the range
of that correction over the box, computed from an interval enclosure of the input demands
(:class:`~verimpc.models.error_coordinates.CorrectedEmbedding`: valid everywhere, exact
where nothing saturates, continuous, so the validated integrator can trace it).

The known functions ``mu, mu'`` enter the field as extra disturbance channels whose
ranges over a box are enclosed soundly (a grid plus the Lipschitz bound of a sum of
Gaussian bumps); the residual ``w~`` gets the sound range ``-/+ beta max sigma`` of the
confidence band (:class:`verimpc.algorithms.ConfidenceBand`), or ``W - mu`` for a
constant box ``W`` of flows.  The maps ``phi`` and ``phi^-1`` are enclosed by natural
interval evaluation (:func:`verimpc.auto.mixed_monotone` of the map as a function of its
"disturbance" argument) in outward-rounded interval arithmetic.

Certificate (``proofs_checks.assumption1.boat_certificate``, validated integrator): the
region :data:`BOAT_STATION_SAFE` is certified safe forever for every river in the band of
the initial data with ``beta = 3`` (466 cells, return within 3.4 s of T = 4 s, separation
0.69 m from the banks and rocks).  With ``sqrt(beta_t)`` of eq. (17) at the initial data
(9.7, ``eta = 0.05``) the validated tube of a core cell finds no enclosure after 0.23 s:
not certified.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..backend import backend_of
from ..boxes import Box
from ..system import MixedMonotoneSystem
from .error_coordinates import (
    CorrectedEmbedding,
    GaussianSum,
    MapEnclosure,
    dead_zone,
    gaussian_sum_tables,
    interval_product,
)

__all__ = [
    "BoatStationKeeping",
    "BoatErrorCoordinates",
    "boat_station_keeping",
    "BOAT_STATION_CORE",
    "BOAT_STATION_SAFE",
]

_HALF_PI = 0.5 * math.pi


def _finite_positive(name: str, value: float, allow_zero: bool = False) -> float:
    v = float(value)
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise ValueError(
            f"{name} must be a finite {'non-negative' if allow_zero else 'positive'} number, got {value!r}"
        )
    return v


@dataclass(frozen=True)
class BoatStationKeeping:
    """The boat's station-keeping safety controller (module docstring).

    Parameters
    ----------
    mean_x, mean_y : GaussianSum
        Known flow estimates ``mu_x(x)``, ``mu_y(y)`` (the posterior means of the
        initial observations: :meth:`from_problem`).
    x_ref, y_ref : float
        The station.
    k_x, sat_x : float
        Gain and saturation (m/s) of the cross-stream pull.
    k_y, sat_up, sat_down : float
        Gain and saturations of the along-stream pull (upstream / downstream).
    k_e : float
        Rate of the velocity-tracking error.
    v_min : float
        Speed below which the rudder command is computed as at ``v_min``.
    mean_flow : float
        ``f_y``.
    u1_max, u2_max : float
        The input box.

    Notes
    -----
    Call it with a state (4,) (result (2,)), a batch (..., 4) or a CasADi column.
    """

    mean_x: GaussianSum
    mean_y: GaussianSum
    x_ref: float = -0.6
    y_ref: float = 14.5
    k_x: float = 1.0
    sat_x: float = 4.0
    k_y: float = 0.6
    sat_up: float = 20.0
    sat_down: float = 2.5
    k_e: float = 2.5
    v_min: float = 1.0
    mean_flow: float = 6.0
    u1_max: float = 500.0
    u2_max: float = _HALF_PI
    name: str = field(default="boat station keeping")

    def __post_init__(self) -> None:
        for label in ("x_ref", "y_ref", "mean_flow"):
            if not math.isfinite(float(getattr(self, label))):
                raise ValueError(f"{label} must be finite, got {getattr(self, label)!r}")
        for label in ("k_x", "sat_x", "k_y", "sat_up", "sat_down", "k_e", "v_min", "u1_max", "u2_max"):
            _finite_positive(label, getattr(self, label))
        for label in ("mean_x", "mean_y"):
            if not isinstance(getattr(self, label), GaussianSum):
                raise TypeError(f"{label} must be a GaussianSum, got {type(getattr(self, label)).__name__}")

    @classmethod
    def from_problem(cls, problem: Any, **gains: Any) -> BoatStationKeeping:
        """The controller whose flow estimate is the posterior mean of the problem's
        initial observations (``problem.disturbance_model()``)."""
        model = problem.disturbance_model()
        return cls(GaussianSum.from_gp(model.gps[0]), GaussianSum.from_gp(model.gps[1]), **gains)

    # ----------------------------------------------------------------- pieces
    def pulls(self, B: Any, x: Any, y: Any) -> tuple[Any, Any, Any, Any]:
        """``(s_x, s_x', s_y, s_y')``."""
        t = B.tanh(self.k_x * (x - self.x_ref) / self.sat_x)
        e = y - self.y_ref
        tdn = B.tanh(self.k_y * B.maximum(e, 0.0) / self.sat_down)
        tup = B.tanh(self.k_y * B.minimum(e, 0.0) / self.sat_up)
        sy = self.sat_down * tdn + self.sat_up * tup
        dsy = self.k_y * (1.0 - tdn * tdn) * (1.0 - tup * tup)
        return self.sat_x * t, self.k_x * (1.0 - t * t), sy, dsy

    def targets(self, B: Any, x: Any, y: Any, mx: Any, dmx: Any, my: Any, dmy: Any) -> tuple:
        """``(b_x, b_x', b_y, b_y', s_x, s_y)`` for given flow estimates and slopes."""
        sx, dsx, sy, dsy = self.pulls(B, x, y)
        return -sx - mx, -dsx - dmx, self.mean_flow - my - sy, -dmy - dsy, sx, sy

    def demand(self, B: Any, c: Any, s: Any, ex: Any, ey: Any, dbx: Any, dby: Any, sx: Any, sy: Any) -> tuple:
        """Tangential and normal components ``(a, lat)`` of the requested ``q'``
        (``c, s = cos psi, sin psi``)."""
        qdx = dbx * (ex - sx) - self.k_e * ex
        qdy = dby * (ey - sy) - self.k_e * ey
        return qdx * c - qdy * s, -qdx * s - qdy * c

    def __call__(self, state: Any) -> Any:
        B = backend_of(state)
        v, psi, x, y = B.split(state if B.name != "scalar" else list(state), 4)
        mx, dmx = self.mean_x(B, x)
        my, dmy = self.mean_y(B, y)
        bx, dbx, by, dby, sx, sy = self.targets(B, x, y, mx, dmx, my, dmy)
        c, s = B.cos(psi), B.sin(psi)
        ex, ey = v * c - bx, -v * s - by
        a, lat = self.demand(B, c, s, ex, ey, dbx, dby, sx, sy)
        vm = B.maximum(v, self.v_min)
        u1 = B.minimum(B.maximum(v + a, -self.u1_max), self.u1_max)
        u2 = B.minimum(B.maximum(lat / (0.15 * vm * vm), -self.u2_max), self.u2_max)
        if B.name == "casadi":
            return B.stack([u1, u2])
        if B.name == "numpy" and np.ndim(u1) > 0:
            return np.stack(np.broadcast_arrays(u1, u2), axis=-1)
        return np.array([float(u1), float(u2)])

    def equilibrium(self) -> np.ndarray:
        """The state held with the flow estimate exact: ``(v, psi, x_ref, y_ref)``."""
        B = backend_of(0.0)
        mx, _ = self.mean_x(B, self.x_ref)
        my, _ = self.mean_y(B, self.y_ref)
        bx, by = -float(mx), self.mean_flow - float(my)
        return np.array([math.hypot(bx, by), -_HALF_PI + math.atan(bx / by), self.x_ref, self.y_ref])

    def describe(self) -> dict:
        d = {
            k: getattr(self, k)
            for k in ("x_ref", "y_ref", "k_x", "sat_x", "k_y", "sat_up", "sat_down", "k_e", "v_min", "mean_flow")
        }
        d.update(name=self.name, u1_max=self.u1_max, u2_max=self.u2_max)
        d.update(mean_x=self.mean_x.describe(), mean_y=self.mean_y.describe())
        return d


def boat_station_keeping(problem: Any = None, **gains: Any) -> BoatStationKeeping:
    """The station-keeping controller for ``problem`` (default: the boat of Sec. 8.1)."""
    if problem is None:
        from .boat_scenario import boat_problem

        problem = boat_problem()
    return BoatStationKeeping.from_problem(problem, **gains)


# ----------------------------------------------------------------- the z-fields
def _field(ctrl: BoatStationKeeping, form: str):
    """The closed loop in ``z = (e_x, e_y, x, y)`` with disturbance
    ``w = (w~_x, w~_y, mu_x, mu_x', mu_y, mu_y')``.

    ``form``: ``"linear"`` (valid where nothing saturates and ``v >= v_min``),
    ``"saturated"`` (exact everywhere: realised inputs), ``"dead-zone"`` (exact
    everywhere: the linear field plus the dead-zone corrections)."""

    def f(z, u, w):
        B = backend_of(z, w)
        ex, ey, x, y = B.split(z, 4)
        wx, wy, mx, dmx, my, dmy = B.split(w, 6)
        bx, dbx, by, dby, sx, sy = ctrl.targets(B, x, y, mx, dmx, my, dmy)
        if form == "linear":
            return B.stack([-ctrl.k_e * ex - dbx * wx, -ctrl.k_e * ey - dby * wy, ex - sx + wx, ey - sy + wy])
        qx, qy = ex + bx, ey + by
        v = B.sqrt(qx**2 + qy**2)
        c, s = qx / v, -qy / v  # cos psi, sin psi
        a, lat = ctrl.demand(B, c, s, ex, ey, dbx, dby, sx, sy)
        vm = B.maximum(v, ctrl.v_min)
        U2 = lat / (0.15 * vm * vm)
        if form == "saturated":
            ar = B.minimum(B.maximum(v + a, -ctrl.u1_max), ctrl.u1_max) - v
            latr = 0.15 * v**2 * B.minimum(B.maximum(U2, -ctrl.u2_max), ctrl.u2_max)
            dex = ar * c - latr * s - dbx * (ex - sx + wx)
            dey = -ar * s - latr * c - dby * (ey - sy + wy)
        else:
            rho = B.minimum(v / ctrl.v_min, 1.0)
            d1 = dead_zone(B, v + a, ctrl.u1_max)
            corr = (rho * rho - 1.0) * lat - 0.15 * v**2 * dead_zone(B, U2, ctrl.u2_max)
            dex = -ctrl.k_e * ex - dbx * wx - d1 * c - corr * s
            dey = -ctrl.k_e * ey - dby * wy + d1 * s - corr * c
        return B.stack([dex, dey, ex - sx + wx, ey - sy + wy])

    return f


def _demands(ctrl: BoatStationKeeping):
    """``(u2 demand, u1 demand, v, lat, cos psi, sin psi)`` as a function of
    ``w = (e_x, e_y, x, y, mu_x, mu_x', mu_y, mu_y')``."""

    def f(z, u, w):
        B = backend_of(z, w)
        ex, ey, x, y, mx, dmx, my, dmy = B.split(w, 8)
        bx, dbx, by, dby, sx, sy = ctrl.targets(B, x, y, mx, dmx, my, dmy)
        qx, qy = ex + bx, ey + by
        v = B.sqrt(qx**2 + qy**2)
        c, s = qx / v, -qy / v
        a, lat = ctrl.demand(B, c, s, ex, ey, dbx, dby, sx, sy)
        vm = B.maximum(v, ctrl.v_min)
        return B.stack([lat / (0.15 * vm * vm), v + a, v, lat, c, s])

    return f


def _correction(ctrl: BoatStationKeeping):
    """The range of the saturation correction of the dead-zone form (``_field``) over a
    box, from the ranges of the demands: ``-d1 c - corr s`` and ``d1 s - corr c`` with
    ``d1 = dz(v + a)``, ``corr = (rho^2 - 1) lat - 0.15 v^2 dz(U2)``, ``rho = min(v / v_min,
    1)``; every factor's range is monotone in its argument's, so the corner products are
    exact; all of it is ``[0, 0]`` where no input saturates and ``v >= v_min``."""

    def correction(B: Any, lo: list, hi: list) -> tuple[list, list]:
        (u2l, val, vl, latl, cl, sl), (u2h, vah, vh, lath, ch, sh) = lo, hi
        d1 = (dead_zone(B, val, ctrl.u1_max), dead_zone(B, vah, ctrl.u1_max))
        d2 = (dead_zone(B, u2l, ctrl.u2_max), dead_zone(B, u2h, ctrl.u2_max))
        v0, v1 = B.maximum(vl, 0.0), B.maximum(vh, 0.0)  # v = |q| >= 0
        r0, r1 = B.minimum(v0 / ctrl.v_min, 1.0), B.minimum(v1 / ctrl.v_min, 1.0)
        t1 = interval_product(B, r0 * r0 - 1.0, r1 * r1 - 1.0, latl, lath)
        t2 = interval_product(B, v0 * v0, v1 * v1, *d2)
        corr = (t1[0] - 0.15 * t2[1], t1[1] - 0.15 * t2[0])
        dc = interval_product(B, *d1, cl, ch)
        cs = interval_product(B, *corr, sl, sh)
        ds = interval_product(B, *d1, sl, sh)
        cc = interval_product(B, *corr, cl, ch)
        zero = 0.0 * vl
        return (
            [-dc[1] - cs[1], ds[0] - cc[1], zero, zero],
            [-dc[0] - cs[0], ds[1] - cc[0], zero, zero],
        )

    return correction


def _corrected_embedding(ctrl: BoatStationKeeping) -> CorrectedEmbedding:
    """The linear field plus the range of its saturation correction over the box
    (:class:`~verimpc.models.error_coordinates.CorrectedEmbedding`): exact where nothing
    saturates, valid everywhere, continuous (validated tubes)."""
    from ..auto import mixed_monotone

    return CorrectedEmbedding(
        mixed_monotone(_field(ctrl, "linear"), 4, 0, 6, name="boat error loop (linear)"),
        mixed_monotone(_demands(ctrl), 6, 0, 8, name="boat demands"),
        slice(2, 6),
        _correction(ctrl),
    )


class BoatErrorCoordinates:
    """Certification coordinates ``z = (e_x, e_y, x, y)`` of :class:`BoatStationKeeping`
    (module docstring), for :func:`verimpc.algorithms.certify_invariance`.

    Parameters
    ----------
    controller : BoatStationKeeping
    domain : (float, float, float, float)
        ``(x_lo, x_hi, y_lo, y_hi)`` on which the ranges of ``mu, mu'`` are tabulated
        (outside, their global bounds are used).
    spacing : float
        Grid spacing of those tables (m).
    """

    name = "boat error coordinates"

    def __init__(self, controller: BoatStationKeeping, domain: Any = (-8.0, 8.0, -10.0, 22.0), spacing: float = 1e-3):
        if not isinstance(controller, BoatStationKeeping):
            raise TypeError(f"controller must be a BoatStationKeeping, got {type(controller).__name__}")
        self.ctrl = controller
        self._tables = [
            gaussian_sum_tables(controller.mean_x, domain[0], domain[1], spacing),
            gaussian_sum_tables(controller.mean_y, domain[2], domain[3], spacing),
        ]
        self._embedding = _corrected_embedding(controller)
        self.system = MixedMonotoneSystem(
            4,
            0,
            6,
            lambda z, u, w: _field(controller, "saturated")(z, u, w),
            lambda x, u, w, xh, wh: self._embedding(x, xh, u, w, wh)[0],
            name="boat station keeping (error coordinates)",
            state_names=("e_x", "e_y", "x", "y"),
            disturbance_names=("w~_x", "w~_y", "mu_x", "mu_x'", "mu_y", "mu_y'"),
            embedding=self._embedding,
        )
        ctrl = controller

        def fwd(w):
            B = backend_of(w)
            v, psi, px, py, mx, my = B.split(w, 6)
            bx, _, by, _, _, _ = ctrl.targets(B, px, py, mx, 0.0, my, 0.0)
            return B.stack([v * B.cos(psi) - bx, -v * B.sin(psi) - by, px, py])

        def inv(w):
            B = backend_of(w)
            ex, ey, px, py, mx, my = B.split(w, 6)
            bx, _, by, _, _, _ = ctrl.targets(B, px, py, mx, 0.0, my, 0.0)
            qx, qy = ex + bx, ey + by
            return B.stack([B.sqrt(qx**2 + qy**2), -_HALF_PI + B.arctan(qx / qy), px, py])

        self._fwd = MapEnclosure(fwd, 6, 4, name="phi")
        self._inv = MapEnclosure(inv, 6, 4, name="phi^-1")

    # --------------------------------------------------------------- ranges
    def _means(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, ...]:
        """Sound ranges of ``mu_x, mu_x'`` over ``[lo[:, 2], hi[:, 2]]`` and of
        ``mu_y, mu_y'`` over ``[lo[:, 3], hi[:, 3]]``."""
        (tx, tdx), (ty, tdy) = self._tables
        mx = tx(lo[:, 2], hi[:, 2])
        dmx = tdx(lo[:, 2], hi[:, 2])
        my = ty(lo[:, 3], hi[:, 3])
        dmy = tdy(lo[:, 3], hi[:, 3])
        return mx, dmx, my, dmy

    def _apply(self, M: MapEnclosure, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = np.atleast_2d(lo), np.atleast_2d(hi)
        lo, hi = np.minimum(lo, hi), np.maximum(lo, hi)
        mx, _, my, _ = self._means(lo, hi)
        return M(np.column_stack([lo, mx[0], my[0]]), np.column_stack([hi, mx[1], my[1]]))

    def to_z(self, lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self._apply(self._fwd, lower, upper)

    def to_x(self, lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self._apply(self._inv, lower, upper)

    def closed_loop(self, w_bounds: Any) -> tuple[MixedMonotoneSystem, Any]:
        """The closed loop in ``z`` and the bounds of ``(w~, mu, mu')`` over z-boxes.

        ``w_bounds``: a confidence band whose mean is the controller's flow estimate
        (then ``w~`` gets ``-/+ beta max sigma``), or a constant Box ``W`` of flows (then
        ``w~ in W - range(mu)``)."""
        resid = getattr(w_bounds, "residual_bounds", None)
        if resid is not None:
            self._check_band(w_bounds)

            def residual(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
                out_lo = np.empty((len(lo), 2))
                out_hi = np.empty((len(lo), 2))
                full_lo = np.zeros(w_bounds.state_dim)
                full_hi = np.zeros(w_bounds.state_dim)
                for k in range(len(lo)):
                    full_lo[2:4], full_hi[2:4] = lo[k, 2:4], hi[k, 2:4]
                    a, b = resid(full_lo, full_hi)
                    out_lo[k], out_hi[k] = a, b
                return out_lo, out_hi

        elif isinstance(w_bounds, Box):
            if w_bounds.n != 2:
                raise ValueError(f"w_bounds must be a Box of the two flow components, got dimension {w_bounds.n}")

            def residual(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
                mx, _, my, _ = self._means(lo, hi)
                return (
                    np.column_stack([w_bounds.lower[0] - mx[1], w_bounds.lower[1] - my[1]]),
                    np.column_stack([w_bounds.upper[0] - mx[0], w_bounds.upper[1] - my[0]]),
                )

        else:
            raise TypeError("BoatErrorCoordinates needs a ConfidenceBand (of the controller's mean) or a Box of flows")

        def z_bounds(lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            lo, hi = np.minimum(lower, upper), np.maximum(lower, upper)
            rl, rh = residual(lo, hi)
            mx, dmx, my, dmy = self._means(lo, hi)
            return (
                np.column_stack([rl, mx[0], dmx[0], my[0], dmy[0]]),
                np.column_stack([rh, mx[1], dmx[1], my[1], dmy[1]]),
            )

        return self.system, z_bounds

    def _check_band(self, band: Any) -> None:
        """The band's posterior mean must be the controller's flow estimate (else the
        residual bound would not bound ``g - mu``)."""
        s = np.linspace(-4.0, 18.0, 45)
        S = np.zeros((s.size, 4))
        S[:, 2] = S[:, 3] = s
        mean, _ = band.model.predict(S)
        B = backend_of(s)
        mine = np.column_stack([self.ctrl.mean_x(B, s)[0], self.ctrl.mean_y(B, s)[0]])
        if not np.allclose(mean, mine, rtol=1e-9, atol=1e-9):
            raise ValueError("the confidence band's mean is not the controller's flow estimate")

    # --------------------------------------------------------------- points
    def point_to_z(self, x: np.ndarray) -> np.ndarray:
        B = backend_of(0.0)
        v, psi, px, py = (float(a) for a in x)
        mx, dmx = self.ctrl.mean_x.value(px)
        my, dmy = self.ctrl.mean_y.value(py)
        bx, _, by, _, _, _ = self.ctrl.targets(B, px, py, mx, dmx, my, dmy)
        return np.array([v * math.cos(psi) - float(bx), -v * math.sin(psi) - float(by), px, py])

    def z_field(self, z: np.ndarray, x: np.ndarray, w: np.ndarray) -> np.ndarray:
        mx, dmx = self.ctrl.mean_x.value(x[2])
        my, dmy = self.ctrl.mean_y.value(x[3])
        wz = np.array([w[0] - mx, w[1] - my, mx, dmx, my, dmy])
        return np.asarray(_field(self.ctrl, "saturated")(np.asarray(z, dtype=float), None, wz), dtype=float)

    def describe(self) -> dict:
        return {
            "name": self.name,
            "z": "(e_x, e_y, x, y) = (v cos psi - b_x(x), -v sin psi - b_y(y), x, y)",
            "controller": self.ctrl.describe(),
        }


#: Invariant core of :class:`BoatStationKeeping` (default gains, the initial data of the
#: paper's boat) in its error coordinates ``(e_x, e_y, x, y)``: tracking errors of at most
#: 0.4 m/s, x in [-1.2, 0.2], y in [13, 15.5] (the stretch around the initial observations
#: at y = 13, 14, 15, where the confidence band is narrow).
BOAT_STATION_CORE = Box([-0.4, -0.4, -1.2, 13.0], [0.4, 0.4, 0.2, 15.5])
#: The certified safe set in the original coordinates (v, psi, x, y): speed 5.0-6.4 m/s,
#: heading 0.3-0.5 rad to the left of upstream (psi = -pi/2 + [-0.5, -0.3]), x in
#: [-0.9, -0.3], y in [13.8, 15] -- a subset of the paper's X_safe (which allows
#: |v| <= 5000, any heading, x in [-2, 1], y in [-5, 15]).
BOAT_STATION_SAFE = Box([5.0, -_HALF_PI - 0.5, -0.9, 13.8], [6.4, -_HALF_PI - 0.3, -0.3, 15.0])
