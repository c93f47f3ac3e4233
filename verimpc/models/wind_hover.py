"""A hover controller for the planar multirotor in the wind (ref. [10] of the paper)
whose invariance certificate holds for all time, and its error coordinates.

The controller (:class:`HoverHold`, backstepping)
-------------------------------------------------
State ``(y, v_y, z, v_z, theta, omega)``, inputs ``(u1 thrust, u2 = omega')``, wind
``(g_1(z), g_2(z)) = (mu_1(z), mu_2(z)) + w~`` with the known estimate ``mu`` (the
posterior means of the initial observations) and the unknown residual ``w~``.

* Altitude: the vertical thrust ``T = a_g - mu_2(z) + a_z``, ``a_z = -lam v_z - k_rz r_z``,
  ``r_z = v_z + lam (z - z_ref)``.
* Tilt reference ``theta_d = atan(N / T)``, ``N = mu_1(z) + k_v v_y``: it balances the
  estimated wind and damps ``v_y``; ``u1 = T / cos theta`` (so ``u1 cos theta = T``).
* Attitude: ``e = theta - theta_d``, ``omega_d = D theta_d - k_th e`` and ``r = omega -
  omega_d``; ``u2 = D omega_d - k_r r`` (saturated to ``|u2| <= 2 pi``), where ``D`` is the
  time derivative along the *nominal* dynamics (wind = its estimate).  ``D`` is taken
  symbolically (CasADi) with ``mu, mu', mu''`` as symbols; since ``theta_d`` and
  ``D theta_d`` are functions of the state, their true rates differ from the nominal
  ones only through the residual's VALUES (never its derivatives).

The position ``y`` is not held: the residual lets the multirotor drift sideways at a
bounded speed.  That is safe because it hovers at ``z_ref = -1.5``, below the lower end
(``z = -1``) of the walls, where the scenario has nothing unsafe (the walls and the
obstacle are finite bands, docs/reference/ref10_case_studies.md §2).

Error coordinates (:class:`HoverErrorCoordinates`)
--------------------------------------------------
In ``zeta = (y, v_y, e_z, r_z, e, r)``, ``e_z = z - z_ref``, the closed loop is EXACTLY ::

    y'   = v_y                       v_y' = -k_v v_y - tan(e) (T^2 + N^2) / (T - N tan e) + w~_1
    e_z' = r_z - lam e_z             r_z' = -k_rz r_z + w~_2
    e'   = r - k_th e - c_1 . w~     r'   = -k_r r - (c_2 + k_th c_1) . w~ - (U2 - sat(U2))

with ``c_1 = d theta_d / d(v_y, v_z)``, ``c_2 = d (D theta_d) / d(v_y, v_z)``, on the
domain where the thrust does not saturate (``T >= t_min``, ``cos theta >= 0.1``,
``T / cos theta <= u1_max``; a domain guard makes the field NaN outside, so a tube that
could leave it fails instead of using the formula).  Its Metzler part at the hover point
is triangular with the negative diagonal ``(-k_v, -lam, -k_rz, -k_th, -k_r)``, where the
tube of the cascade in the original coordinates has a growing mode (the reason the
previous hover controller was certified for 1 s only).  The dead zone enters as the range
of its correction over the box, from an interval enclosure of ``U2``
(:class:`~verimpc.models.error_coordinates.CorrectedEmbedding`).  The core is unbounded in
``y`` (nothing depends on ``y``; the validated tube integrates it from a placeholder).

Status: NOT certified.  With the residual of the confidence band of the initial data
(``beta = 3``, about +-0.3 m/s^2 on both wind components at the hover altitude, where the
GP's noise level sets the floor) the validated tube from either half of the core finds no
a-priori enclosure after about 0.31 s (``proofs_checks.assumption1.wind_certificate``:
status ``tube-failed``): the coupling coefficients of the residual grow with the box, and
their natural enclosures grow faster than the loop contracts.  The pieces (the exact
field, the maps, the controller) are tested; certifying them needs tighter enclosures of
those coefficients (e.g. centred forms over split boxes) or a smaller residual.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from ..backend import backend_of
from ..boxes import Box
from ..system import MixedMonotoneSystem
from .error_coordinates import CorrectedEmbedding, GaussianSum, MapEnclosure, dead_zone, gaussian_sum_tables
from .multirotor import GRAVITY

__all__ = ["HoverHold", "HoverErrorCoordinates", "hover_hold"]

_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class HoverHold:
    """The forever-certifiable hover controller (module docstring).

    Parameters
    ----------
    mean_1, mean_2 : GaussianSum
        Wind estimates ``mu_1(z)``, ``mu_2(z)``.
    z_ref : float
        Hover altitude (below the walls' lower end at z = -1).
    lam, k_rz : float
        Altitude loop.
    k_v : float
        Horizontal speed damping.
    k_th, k_r : float
        Attitude loop.
    t_min : float
        Smallest vertical thrust used in the tilt reference.
    gravity, u1_max, u2_max : float

    Notes
    -----
    Call it with a state (6,) (result (2,)), a batch (..., 6) or a CasADi column.
    """

    mean_1: GaussianSum
    mean_2: GaussianSum
    z_ref: float = -1.5
    lam: float = 0.5
    k_rz: float = 1.5
    k_v: float = 0.8
    k_th: float = 3.0
    k_r: float = 3.0
    t_min: float = 0.5
    gravity: float = GRAVITY
    u1_max: float = 40.0
    u2_max: float = _TWO_PI
    name: str = field(default="hover hold")
    _fn: Any = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not math.isfinite(float(self.z_ref)):
            raise ValueError(f"z_ref must be finite, got {self.z_ref!r}")
        for label in ("lam", "k_rz", "k_v", "k_th", "k_r", "t_min", "gravity", "u1_max", "u2_max"):
            v = float(getattr(self, label))
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{label} must be a finite positive number, got {getattr(self, label)!r}")
        for label in ("mean_1", "mean_2"):
            if not isinstance(getattr(self, label), GaussianSum):
                raise TypeError(f"{label} must be a GaussianSum, got {type(getattr(self, label)).__name__}")
        object.__setattr__(self, "_fn", _Symbolic(self))

    @classmethod
    def from_problem(cls, problem: Any, **gains: Any) -> HoverHold:
        """The controller whose wind estimate is the posterior mean of the problem's
        initial observations."""
        model = problem.disturbance_model()
        return cls(GaussianSum.from_gp(model.gps[0]), GaussianSum.from_gp(model.gps[1]), **gains)

    def aux(self, B: Any, z: Any) -> list:
        """``(mu_1, mu_1', mu_1'', mu_2, mu_2', mu_2'')`` at altitude ``z``."""
        m1, d1 = self.mean_1(B, z)
        m2, d2 = self.mean_2(B, z)
        return [m1, d1, self.mean_1.second(B, z), m2, d2, self.mean_2.second(B, z)]

    def __call__(self, state: Any) -> Any:
        B = backend_of(state)
        fn = self._fn.control
        if B.name == "casadi":
            x = state if state.shape[1] == 1 else state.T
            return fn(x, B.stack(self.aux(B, x[2])))
        X = np.asarray(state, dtype=float)
        batch = X.reshape(-1, 6)
        A = np.column_stack(self.aux(backend_of(batch), batch[:, 2]))
        U = np.asarray(fn.map(len(batch))(batch.T, A.T), dtype=float).T
        return U.reshape(X.shape[:-1] + (2,))

    def describe(self) -> dict:
        d = {k: getattr(self, k) for k in ("z_ref", "lam", "k_rz", "k_v", "k_th", "k_r", "t_min", "gravity")}
        d.update(name=self.name, u1_max=self.u1_max, u2_max=self.u2_max)
        d.update(mean_1=self.mean_1.describe(), mean_2=self.mean_2.describe())
        return d


class _Symbolic:
    """CasADi functions of the controller and of its error coordinates, with the wind
    estimate's values ``a = (mu_1, mu_1', mu_1'', mu_2, mu_2', mu_2'')`` as arguments.

    Everything is derived in ``zeta`` with the simplified nominal rates
    (``v_y'_nom = -k_v v_y - tan(e) (T^2 + N^2) / (T - N tan e)``, ``e'_nom = r - k_th e``),
    so that the interval enclosures do not have to rediscover the cancellations
    ``T tan(theta_d) = N``; the controller evaluates the same expressions at
    ``zeta = phi(x)``."""

    def __init__(self, c: HoverHold) -> None:
        Z = ca.SX.sym("zeta", 6)
        a = ca.SX.sym("a", 6)
        y, vy, ez, rz, e, r = (Z[i] for i in range(6))
        m1, d1, dd1, m2, d2, dd2 = (a[i] for i in range(6))
        vz = rz - c.lam * ez
        a_z = -c.lam * vz - c.k_rz * rz
        T = c.gravity - m2 + a_z
        N = m1 + c.k_v * vy
        thd = ca.atan(N / T)
        t = ca.tan(e)
        vy_nom = -c.k_v * vy - t * (T**2 + N**2) / (T - N * t)
        rates = ca.vertcat(vy_nom, vz, -c.k_rz * rz, r - c.k_th * e)  # (vy, ez, rz, e)' nominal
        moving = ca.vertcat(vy, ez, rz, e)

        def D(expr: Any) -> Any:
            # d/dt along the nominal dynamics; the estimate's values move with z' = v_z
            dx = ca.mtimes(ca.jacobian(expr, moving), rates)
            da = ca.mtimes(ca.jacobian(expr, ca.vertcat(m1, d1, m2, d2)), ca.vertcat(d1, dd1, d2, dd2)) * vz
            return dx + da

        thd_dot = D(thd)
        omd = thd_dot - c.k_th * e
        U2 = D(omd) - c.k_r * r
        th = e + thd
        om = r + omd
        # residual couplings (module docstring): e' and r' differ from nominal by -D1, -D2
        w = ca.SX.sym("w", 2)
        D1 = ca.jacobian(thd, vy) * w[0] + ca.jacobian(thd, rz) * w[1]
        D2 = (
            ca.jacobian(thd_dot, vy) * w[0]
            + ca.jacobian(thd_dot, rz) * w[1]
            - ca.jacobian(thd_dot, e) * D1
            + c.k_th * D1
        )
        guard = 0.0 * ca.sqrt(T - c.t_min) + 0.0 * ca.sqrt(ca.cos(th) - 0.1) + 0.0 * ca.sqrt(c.u1_max - T / ca.cos(th))
        linear = ca.vertcat(vy, vy_nom + w[0], vz, -c.k_rz * rz + w[1], r - c.k_th * e - D1, -c.k_r * r - D2)
        dead = linear - ca.vertcat(0, 0, 0, 0, 0, dead_zone(_CASADI, U2, c.u2_max))
        #: exact where u2 does not saturate (on the guarded domain)
        self.linear = ca.Function("hover_zeta_linear", [Z, w, a], [linear + guard])
        #: exact on the guarded domain
        self.field = ca.Function("hover_zeta_field", [Z, w, a], [dead + guard])
        #: the u2 demand (its enclosure decides whether the linear field applies)
        self.demand = ca.Function("hover_u2_demand", [Z, a], [U2 + guard])
        self.to_x = ca.Function("phi_inv", [Z, a], [ca.vertcat(y, vy, ez + c.z_ref, vz, th, om)])
        # the controller: zeta = phi(x), then the same expressions
        X = ca.SX.sym("x", 6)
        xz, xvz, xth, xom = X[2], X[3], X[4], X[5]
        zez = xz - c.z_ref
        zrz = xvz + c.lam * zez
        Tx = c.gravity - m2 + (-c.lam * xvz - c.k_rz * zrz)
        thd_x = ca.atan((m1 + c.k_v * X[1]) / ca.fmax(Tx, c.t_min))
        ze = xth - thd_x
        zeta_x = ca.vertcat(X[0], X[1], zez, zrz, ze, 0)
        omd_x = ca.substitute(omd, Z, zeta_x)
        zr = xom - omd_x
        zeta_x = ca.vertcat(X[0], X[1], zez, zrz, ze, zr)
        self.to_zeta = ca.Function("phi", [X, a], [zeta_x])
        u2 = ca.fmin(ca.fmax(ca.substitute(U2, Z, zeta_x), -c.u2_max), c.u2_max)
        u1 = ca.fmin(ca.fmax(Tx, c.t_min) / ca.fmax(ca.cos(xth), 0.1), c.u1_max)
        self.control = ca.Function("hover_hold", [X, a], [ca.vertcat(u1, u2)])


_CASADI = backend_of(ca.SX.sym("s"))


def hover_hold(problem: Any = None, **gains: Any) -> HoverHold:
    """The forever hover controller for ``problem`` (default: the wind multirotor)."""
    if problem is None:
        from .wind_multirotor import wind_multirotor_problem

        problem = wind_multirotor_problem()
    return HoverHold.from_problem(problem, **gains)


class HoverErrorCoordinates:
    """Certification coordinates ``zeta = (y, v_y, z - z_ref, r_z, e, r)`` of
    :class:`HoverHold` for :func:`verimpc.algorithms.certify_invariance`.

    The closed loop's disturbance is ``(w~_1, w~_2, mu_1, mu_1', mu_1'', mu_2, mu_2',
    mu_2'')`` (the estimate's values enter as channels with sound ranges over each box).

    Parameters
    ----------
    controller : HoverHold
    z_domain : (float, float)
        Altitudes on which the ranges of ``mu, mu', mu''`` are tabulated.
    spacing : float
    """

    name = "hover error coordinates"

    def __init__(
        self,
        controller: HoverHold,
        z_domain: Any = (-10.0, 20.0),
        spacing: float = 1e-3,
    ) -> None:
        if not isinstance(controller, HoverHold):
            raise TypeError(f"controller must be a HoverHold, got {type(controller).__name__}")
        from ..auto import mixed_monotone

        self.ctrl = controller
        self._tables = [
            gaussian_sum_tables(g, z_domain[0], z_domain[1], spacing, second=True)
            for g in (controller.mean_1, controller.mean_2)
        ]
        sym = controller._fn
        u2_max = controller.u2_max

        def correction(B: Any, lo: list, hi: list) -> tuple[list, list]:
            # r' carries -(U2 - sat(U2)) = -dz(U2), decreasing in U2; the rest is exact
            zero = 0.0 * lo[0]
            return [zero] * 5 + [-dead_zone(B, hi[0], u2_max)], [zero] * 5 + [-dead_zone(B, lo[0], u2_max)]

        self._embedding = CorrectedEmbedding(
            mixed_monotone(lambda z, u, w: sym.linear(z, w[:2], w[2:]), 6, 0, 8, name="hover (linear)"),
            mixed_monotone(lambda z, u, w: sym.demand(w[:6], w[6:]), 1, 0, 12, name="hover demand"),
            slice(2, 8),
            correction,
        )
        self.system = MixedMonotoneSystem(
            6,
            0,
            8,
            lambda z, u, w: sym.field(z, w[:2], w[2:]),
            lambda x, u, w, xh, wh: self._embedding(x, xh, u, w, wh)[0],
            name="hover hold (error coordinates)",
            state_names=("y", "v_y", "e_z", "r_z", "e", "r"),
            disturbance_names=("w~_1", "w~_2", "mu_1", "mu_1'", "mu_1''", "mu_2", "mu_2'", "mu_2''"),
            embedding=self._embedding,
        )
        self._fwd = MapEnclosure(lambda v: sym.to_zeta(v[:6], v[6:]), 12, 6, name="phi")
        self._inv = MapEnclosure(lambda v: sym.to_x(v[:6], v[6:]), 12, 6, name="phi^-1")

    def _aux(self, zlo: np.ndarray, zhi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = [], []
        for tables in self._tables:
            for t in tables:
                a, b = t(zlo, zhi)
                lo.append(a)
                hi.append(b)
        return np.column_stack(lo), np.column_stack(hi)

    def to_z(self, lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = np.minimum(lower, upper), np.maximum(lower, upper)
        al, ah = self._aux(lo[:, 2], hi[:, 2])
        l0, h0 = lo.copy(), hi.copy()
        l0[:, 0] = h0[:, 0] = 0.0  # y maps to itself (see to_x)
        zl, zh = self._fwd(np.hstack([l0, al]), np.hstack([h0, ah]))
        zl[:, 0], zh[:, 0] = lo[:, 0], hi[:, 0]
        return zl, zh

    def to_x(self, lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = np.minimum(lower, upper), np.maximum(lower, upper)
        zr = self.ctrl.z_ref
        al, ah = self._aux(lo[:, 2] + zr, hi[:, 2] + zr)
        # nothing depends on y: map with y = 0 and keep y exact (also when unbounded,
        # which the map's rigorous enclosure would turn into an unbounded box)
        l0, h0 = lo.copy(), hi.copy()
        l0[:, 0] = h0[:, 0] = 0.0
        xl, xh = self._inv(np.hstack([l0, al]), np.hstack([h0, ah]))
        xl[:, 0], xh[:, 0] = lo[:, 0], hi[:, 0]
        return xl, xh

    def closed_loop(self, w_bounds: Any) -> tuple[MixedMonotoneSystem, Any]:
        """The closed loop in ``zeta`` and the bounds of its disturbance over boxes;
        ``w_bounds``: a confidence band of the controller's wind estimate, or a Box of winds."""
        resid = getattr(w_bounds, "residual_bounds", None)
        zr = self.ctrl.z_ref
        if resid is not None:
            self._check_band(w_bounds)
            n_full = w_bounds.state_dim

            def residual(zlo: np.ndarray, zhi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
                out_lo, out_hi = np.empty((len(zlo), 2)), np.empty((len(zlo), 2))
                a, b = np.zeros(n_full), np.zeros(n_full)
                for k in range(len(zlo)):
                    a[2], b[2] = zlo[k], zhi[k]
                    out_lo[k], out_hi[k] = resid(a, b)
                return out_lo, out_hi

        elif isinstance(w_bounds, Box):
            if w_bounds.n != 2:
                raise ValueError(f"w_bounds must be a Box of the two wind components, got dimension {w_bounds.n}")

            def residual(zlo: np.ndarray, zhi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
                al, ah = self._aux(zlo, zhi)
                return (
                    np.column_stack([w_bounds.lower[0] - ah[:, 0], w_bounds.lower[1] - ah[:, 3]]),
                    np.column_stack([w_bounds.upper[0] - al[:, 0], w_bounds.upper[1] - al[:, 3]]),
                )

        else:
            raise TypeError("HoverErrorCoordinates needs a ConfidenceBand (of the controller's mean) or a Box of winds")

        def z_bounds(lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            zlo = np.minimum(lower[:, 2], upper[:, 2]) + zr
            zhi = np.maximum(lower[:, 2], upper[:, 2]) + zr
            rl, rh = residual(zlo, zhi)
            al, ah = self._aux(zlo, zhi)
            return np.hstack([rl, al]), np.hstack([rh, ah])

        return self.system, z_bounds

    def _check_band(self, band: Any) -> None:
        s = np.linspace(-6.0, 16.0, 45)
        S = np.zeros((s.size, 6))
        S[:, 2] = s
        mean, _ = band.model.predict(S)
        B = backend_of(s)
        mine = np.column_stack([self.ctrl.mean_1(B, s)[0], self.ctrl.mean_2(B, s)[0]])
        if not np.allclose(mean, mine, rtol=1e-9, atol=1e-9):
            raise ValueError("the confidence band's mean is not the controller's wind estimate")

    def point_to_z(self, x: np.ndarray) -> np.ndarray:
        a = np.asarray(x, dtype=float)
        aux = [float(v) for v in self.ctrl.aux(backend_of(0.0), float(a[2]))]
        return self.ctrl._fn.to_zeta(a, aux).full().reshape(-1)

    def z_field(self, z: np.ndarray, x: np.ndarray, w: np.ndarray) -> np.ndarray:
        aux = [float(v) for v in self.ctrl.aux(backend_of(0.0), float(x[2]))]
        wt = [float(w[0]) - aux[0], float(w[1]) - aux[3]]
        return self.ctrl._fn.field(np.asarray(z, dtype=float), wt, aux).full().reshape(-1)

    def describe(self) -> dict:
        return {
            "name": self.name,
            "z": "(y, v_y, z - z_ref, v_z + lam (z - z_ref), theta - theta_d, omega - omega_d)",
            "controller": self.ctrl.describe(),
        }
