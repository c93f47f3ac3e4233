"""Soundness of the reachable-set over-approximations: eq. (9) (known disturbance bounds)
and eq. (22) (GP bounds that hold with probability ``>= 1 - eta``).

The tubes checked are the validated ones (:mod:`verimpc.validated`), with **zero
tolerance on the tube**: a state may lie outside its box only by the error of the
reference integrator, :func:`reference_tol` ``= 1e-9 (1 + |x|)`` for scipy's DOP853 at
``rtol = atol = 1e-12`` (its measured error against closed forms, tests/test_validated.py,
is below 1e-11 on these horizons).  Besides the sample times, dense intersample times
are checked against ``Tube.enclosures``.  ``method="rk4"`` checks the classical RK4 tube
instead, with the tolerance ``tol * (1 + |x|)`` that its discretisation error needs.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

from verimpc._threads import limit_threads
from verimpc.boxes import Box
from verimpc.reach import embedding_tube
from verimpc.system import MixedMonotoneSystem

from ._systems import resolve_system
from .counterexample import NoDisturbance, disturbance_box, disturbance_signal, shrink_tube_soundness
from .domain import SamplingDomain, resolve_domain
from .result import CheckResult, clopper_pearson

__all__ = [
    "check_tube_soundness",
    "check_gp_soundness",
    "simulate_zoh",
    "simulate_dense",
    "REFERENCE_RTOL",
    "reference_tol",
]

#: Tolerances of the reference integrator (scipy DOP853).
REFERENCE_RTOL = 1e-12


def reference_tol(x: np.ndarray) -> np.ndarray:
    """The stated error bound of the reference solution (DOP853, rtol = atol = 1e-12)."""
    return 1e-9 * (1.0 + np.abs(x))


def simulate_zoh(
    system: MixedMonotoneSystem,
    x0: np.ndarray,
    inputs: np.ndarray,
    h: float,
    substeps: int,
    w_fn: Callable[[float, np.ndarray], np.ndarray],
    rtol: float = REFERENCE_RTOL,
    atol: float = REFERENCE_RTOL,
) -> np.ndarray:
    """True trajectory of ``x' = f(x, u, w(t, x))`` under zero-order-hold inputs (scipy
    ``solve_ivp``, DOP853), sampled at the tube's times ``i h / substeps``; shape (K*substeps+1, n)."""
    return simulate_dense(system, x0, inputs, h, substeps, w_fn, np.zeros(0), rtol, atol)[0]


def simulate_dense(
    system: MixedMonotoneSystem,
    x0: np.ndarray,
    inputs: np.ndarray,
    h: float,
    substeps: int,
    w_fn: Callable[[float, np.ndarray], np.ndarray],
    dense: np.ndarray,
    rtol: float = REFERENCE_RTOL,
    atol: float = REFERENCE_RTOL,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`simulate_zoh` plus the states at the times ``dense`` (sorted, in ``[0, K h]``)
    from the integrator's dense output: ``(samples (K*substeps+1, n), states (len(dense), n))``."""
    out = [np.asarray(x0, dtype=float)]
    x = out[0]
    dense_out: list = []
    dense = np.asarray(dense, dtype=float)
    for k, u in enumerate(np.asarray(inputs, dtype=float)):
        t0 = k * h
        t_eval = t0 + h * np.arange(1, substeps + 1) / substeps
        t_eval[-1] = min(t_eval[-1], t0 + h)
        sol = solve_ivp(
            lambda t, s, u=u: np.asarray(system.f(s, u, w_fn(t, s)), dtype=float),
            (t0, t0 + h),
            x,
            method="DOP853",
            t_eval=t_eval,
            rtol=rtol,
            atol=atol,
            dense_output=dense.size > 0,
        )
        if not sol.success or sol.y.shape[1] != substeps:
            raise RuntimeError(f"solve_ivp failed: {sol.message}")
        out.extend(sol.y.T)
        x = sol.y[:, -1]
        if dense.size:
            inside = dense[(dense >= t0) & (dense < t0 + h) if k < len(inputs) - 1 else (dense >= t0)]
            if inside.size:  # scipy's dense output cannot be evaluated at no time
                dense_out.extend(sol.sol(inside).T)
    return np.array(out), np.array(dense_out).reshape(len(dense_out), len(x))


def _disturbance(rng: np.random.Generator, W: Box | NoDisturbance, n: int) -> dict[str, Any]:
    """A random disturbance signal with values in ``W``, as a description for
    :func:`proofs_checks.counterexample.disturbance_signal`: a constant (often a corner), a
    time-varying or a state-dependent smooth signal."""
    p = W.n
    kind = rng.integers(3)
    if kind == 0:
        frac = np.where(rng.random(p) < 0.5, rng.integers(0, 2, p).astype(float), rng.random(p))
        return {"kind": "constant", "value": W.lower + frac * W.width}
    phase = rng.uniform(0, 2 * np.pi, p)
    if kind == 1:
        return {"kind": "time", "omega": rng.uniform(0.5, 20.0, p), "phase": phase}
    return {"kind": "state", "kappa": rng.normal(0.0, 2.0, (p, n)), "phase": phase}


def _validated_tube(method: str) -> Callable[..., Any]:
    def tube(system, box0, inputs, h, w_bounds):
        return embedding_tube(system, box0, inputs, h, w_bounds, method=method)

    return tube


def check_tube_soundness(
    *,
    system: Any = "boat",
    quick: bool = False,
    seed: int = 0,
    n: int | None = None,
    tube_fn: Callable[..., Any] | None = None,
    trajectories: int | None = None,
    domain: SamplingDomain | dict | None = None,
    method: str = "validated",
    tol: float | None = None,
    dense: int = 8,
    progress: bool = False,
    shrink: bool = True,
) -> CheckResult:
    """Check eq. (9): every true trajectory that starts in ``X0`` and whose disturbance stays in
    ``[w, wh]`` lies in the box of the embedding tube at every recorded time — and, for a
    validated tube, in its step enclosures at every time in between.

    For each sampled initial box, input sequence and disturbance box ``W``, the tube is
    computed with ``tube_fn`` and ``trajectories`` true trajectories are integrated with
    ``solve_ivp`` (initial states in the box — corners included — and constant, time-varying
    or state-dependent disturbances with values in ``W``).  Pass iff every sampled state
    lies in its box, and every dense sample in its enclosure, up to the tolerance: for the
    validated tube only the reference integrator's error :func:`reference_tol` (the tube
    itself gets zero tolerance); for ``method="rk4"`` ``tol * (1 + |x|)`` (default 1e-6: the
    RK4 tube is not a validated integrator).

    Parameters
    ----------
    system : "boat", "multirotor" or MixedMonotoneSystem
    quick : bool
        20 tubes x 10 trajectories instead of 150 x 20.
    seed : int
    n : int, optional
        Number of tubes (default the domain's ``samples["tubes"]``, else the above).
    tube_fn : callable ``(system, box0, inputs, h, w_bounds) -> Tube``, optional
        Implementation under test (default: :func:`verimpc.reach.embedding_tube` with
        ``method``).
    trajectories : int, optional
        True trajectories per tube (default the domain's ``samples["trajectories"]``).
    domain : SamplingDomain, TOML path or dict, optional
        Its ``tube_x``, ``tube_u``, ``tube_w``, ``h``, ``K`` are used
        (:func:`proofs_checks.domain.resolve_domain`).
    method : {"validated", "rk4"}
    tol : float, optional
        Relative tolerance on the tube (default 0 for validated, 1e-6 for RK4).
    dense : int
        Random intersample times per control period checked against the enclosures.
    progress : bool
        Show a tqdm bar.
    shrink : bool
        On failure, shrink the first escaping trajectory into ``details["counterexample"]``
        (:func:`proofs_checks.counterexample.shrink_tube_soundness`).
    """
    from tqdm import tqdm

    start = time.perf_counter()
    sysm = resolve_system(system)
    dom = resolve_domain(sysm, domain)
    n_tubes = int(n) if n is not None else dom.sample_count("tubes", 20, 150, quick)
    per = int(trajectories) if trajectories is not None else dom.sample_count("trajectories", 10, 20, quick)
    tol = (0.0 if method == "validated" else 1e-6) if tol is None else float(tol)
    fn = tube_fn if tube_fn is not None else _validated_tube(method)
    rng = np.random.default_rng(seed)
    xlo, xhi = dom.tube_x
    wlo, whi = dom.tube_w
    ulo, uhi = dom.tube_u
    K, h = dom.K, dom.h
    failing, failing_strength = None, -np.inf
    escaped = total = dense_checked = 0
    worst = worst_dense = -math.inf
    example = None
    for _ in tqdm(range(n_tubes), desc=f"tubes ({sysm.name})", disable=not progress, leave=False):
        centre = xlo + rng.random(sysm.n) * (xhi - xlo)
        half = rng.random(sysm.n) * 0.03 * (xhi - xlo) * (rng.random(sysm.n) > 0.3)
        box0 = Box(centre - half, centre + half)
        wc = wlo + rng.random(sysm.p) * (whi - wlo)
        wr = rng.random(sysm.p) * 0.25 * (whi - wlo)
        W = disturbance_box(wc - wr, wc + wr)
        inputs = ulo + rng.random((K, sysm.m)) * (uhi - ulo)
        tube = fn(sysm, box0, inputs, h, W)
        lo, hi = np.asarray(tube.lower), np.asarray(tube.upper)
        substeps = (lo.shape[0] - 1) // K
        enc = getattr(tube, "enclosures", None)
        t_dense = np.sort(rng.random(dense * K) * K * h) if enc is not None and len(enc) else np.zeros(0)
        for _j in range(per):
            frac = np.where(rng.random(sysm.n) < 0.3, rng.integers(0, 2, sysm.n).astype(float), rng.random(sysm.n))
            x0 = box0.lower + frac * box0.width
            signal = _disturbance(rng, W, sysm.n)
            traj, states = simulate_dense(sysm, x0, inputs, h, substeps, disturbance_signal(signal, W), t_dense)
            slack = tol * (1.0 + np.abs(traj)) + reference_tol(traj)
            excess = np.maximum(lo - traj, traj - hi)
            total += 1
            out = bool(np.any(excess > slack)) or not np.all(np.isfinite(excess))
            ratio = excess / (1.0 + np.abs(traj))
            ratio = ratio[~np.isnan(ratio)]  # (an all-NaN tube leaves worst as it was, as nanmax did)
            if ratio.size:
                worst = max(worst, float(ratio.max()))
            if enc is not None and t_dense.size:  # every dense sample inside an enclosure covering its time
                idx = enc.covering(t_dense)
                j = np.maximum(idx, 0)
                gap = np.max(np.maximum(enc.lower[j] - states, states - enc.upper[j]), axis=1)
                allowed = np.min(tol * (1.0 + np.abs(states)) + reference_tol(states), axis=1)
                dense_checked += len(t_dense)
                worst_dense = max(worst_dense, float(gap.max()))
                out = out or bool(np.any((idx < 0) | (gap > allowed)))
            if out:
                escaped += 1
                if example is None:
                    i = int(np.argmax(np.max(np.nan_to_num(excess - slack, nan=np.inf), axis=1)))
                    example = {
                        "row": i,
                        "time": i * h / substeps,
                        "state": traj[i],
                        "tube": [lo[i], hi[i]],
                        "W": [W.lower, W.upper],
                        "inputs": inputs,
                    }
                # the counterexample to shrink: preferably a state outside even the hull of an
                # inverted (lower > upper, i.e. empty) box, the most convincing escape
                hull = np.maximum(np.minimum(lo, hi) - traj, traj - np.maximum(lo, hi)) - slack
                strength = float(np.nanmax(hull)) if np.any(np.isfinite(hull)) else -np.inf
                if failing is None or strength > failing_strength:
                    failing, failing_strength = (box0, x0, inputs, h, W, signal), strength
    counterexample = None
    if failing is not None and shrink:
        counterexample = shrink_tube_soundness(sysm, fn, *failing, tol, dom)
        if tube_fn is None:  # replays of the counterexample use the same integrator
            counterexample["method"] = method
    return CheckResult(
        name="tube_soundness",
        claim=f"embedding tubes of the {sysm.name} contain the true reachable set (eq. 9)"
        + (" at every time (validated enclosures)" if method == "validated" else " (RK4 tube, sample times)"),
        equation="(9)",
        success=(escaped == 0 and total > 0),
        statistic=escaped / max(total, 1),
        statistic_name="fraction of true trajectories leaving the tube",
        ci=clopper_pearson(escaped, total),
        n=total,
        seed=seed,
        wall_time=time.perf_counter() - start,
        details={
            "system": sysm.name,
            "method": method,
            "tubes": n_tubes,
            "trajectories_per_tube": per,
            "K": K,
            "h": h,
            "tolerance on the tube (relative)": tol,
            "reference integrator": "scipy DOP853, rtol = atol = 1e-12, error bound 1e-9 (1 + |x|)",
            "dense intersample states checked": dense_checked,
            "max_relative_excess (<= 0: inside)": worst,
            "max_dense_excess (<= 0: inside)": worst_dense,
            "example": example,
            "domain": dom.to_dict(),
            "counterexample": counterexample,
        },
    )


# =============================================================================== eq. (22)
def _integrator_system() -> MixedMonotoneSystem:
    """``x' = u + w`` (n = m = p = 1), written for every backend; ``delta = f`` (it is monotone)."""
    from verimpc.backend import backend_of

    def f(x, u, w):
        return backend_of(x, u, w).axpy(1.0, u, w)

    return MixedMonotoneSystem(1, 1, 1, f, lambda x, u, w, xh, wh: f(x, u, w), name="x' = u + g(x)")


def derivative_tail_constants(signal_variance: float, lengthscale: float, r: float) -> tuple[float, float]:
    """Constants ``(a, b)`` of assumption (16) for a 1-D zero-mean SE-kernel GP prior on an
    interval of length ``r``: ``P(sup |g'| > L) <= a exp(-L^2 / b^2)``.

    ``g'`` is a stationary GP with standard deviation ``s1 = sqrt(sf) / l`` whose canonical
    metric is at most ``s2 |x - y|``, ``s2 = sqrt(3 sf) / l^2``.  Dudley's bound gives
    ``m = E sup g' <= 12 int_0^{2 s1} sqrt(log(1 + r s2 / (2 e))) de``; Borell-TIS gives
    ``P(sup |g'| > m + u) <= 2 exp(-u^2 / (2 s1^2))``, and ``(L - m)^2 >= L^2 / 2 - m^2`` turns
    it into (16) with ``b = 2 s1`` and ``a = 2 exp(m^2 / (2 s1^2))``."""
    from scipy.integrate import quad

    s1 = math.sqrt(signal_variance) / lengthscale
    s2 = math.sqrt(3.0 * signal_variance) / lengthscale**2
    integral, _ = quad(lambda e: math.sqrt(math.log(1.0 + r * s2 / (2.0 * e))), 0.0, 2.0 * s1)
    m = 12.0 * integral
    return 2.0 * math.exp(m * m / (2.0 * s1 * s1)), 2.0 * s1


def check_gp_soundness(
    *,
    quick: bool = False,
    seed: int = 0,
    n: int | None = None,
    progress: bool = False,
    bounds: Callable[..., tuple[float, float]] | None = None,
    beta_fn: Callable[..., float] | None = None,
    tau_fn: Callable[..., float] | None = None,
    method: str = "paper",
    eta: float = 0.05,
    hyper: tuple[float, float, float] = (2.0, 5.0, 0.01),
    domain: tuple[float, float] = (-2.0, 12.0),
    t_max: int = 5,
    boxes: int = 15,
    grid_step: float = 0.02,
) -> CheckResult:
    """Check (22) (through (10), (17), (20)-(21)): with ``beta = sqrt(beta_t)`` the gamma bounds
    contain ``g`` — and the tubes of (11) contain the true trajectory — for ALL boxes and all
    ``t`` simultaneously, in at least ``1 - eta`` of the draws ``g ~ GP prior``.

    Per draw: ``g`` is sampled from the prior (SE kernel, ``hyper = (lengthscale, signal
    variance, noise variance)``) on a grid of ``domain`` (spacing ``grid_step``, cubic
    spline in between); for ``t = 1..t_max`` a noisy observation ``y = g(x_t) + eps`` is added,
    the posterior is fitted, and ``boxes`` random boxes ``[lo, hi] ⊆ D`` get their bounds
    ``bounds(gp, lo, hi, sqrt(beta_t), method=...)``; every grid point of a box (and its
    ends) is tested.  With the final posterior, a tube of ``x' = u + g(x)`` (eq. 11) is
    computed with those bounds and the true trajectory (``solve_ivp``) is tested.  ``(a, b)``
    of (16) come from :func:`derivative_tail_constants`.  A draw fails if any test fails.
    Pass iff the Clopper-Pearson 99 % lower bound of the failure probability is ``<= eta``.
    Checking finitely many points can only refute the bounds, never prove them.

    Parameters
    ----------
    quick : bool
        150 draws instead of 1 500.
    seed, n, progress :
    bounds : callable, default :func:`verimpc.gp.interval_bounds`
        ``(gp, lower, upper, beta, method=..., [domain=, t=, tau=]) -> (w_lo, w_hi)``.
    beta_fn, tau_fn : callable, default :func:`verimpc.gp.beta_t`, :func:`verimpc.gp.tau_t`
        ``(t, eta, n, p, a, b, r)``.
    method : str
        Passed to ``bounds`` (``"paper"`` also gets ``domain``, ``t`` and ``tau = tau_t``).
    eta : float
        The claimed failure probability.
    """
    start = time.perf_counter()
    try:
        from verimpc.gp import GaussianProcess

        if bounds is None:
            from verimpc.gp import interval_bounds as bounds
        if beta_fn is None:
            from verimpc.gp import beta_t as beta_fn
        if tau_fn is None:
            from verimpc.gp import tau_t as tau_fn
    except ImportError as exc:
        return CheckResult.not_available(
            "gp_soundness",
            "GP bounds with beta_t of (17) hold w.p. >= 1 - eta (eq. 22)",
            "(17), (20)-(22)",
            f"{type(exc).__name__}: {exc}",
            seed=seed,
        )
    with limit_threads(1, user_api="blas"):
        return _gp_soundness(
            quick,
            seed,
            n,
            progress,
            bounds,
            beta_fn,
            tau_fn,
            method,
            eta,
            hyper,
            domain,
            t_max,
            boxes,
            grid_step,
            GaussianProcess,
            start,
        )


def _gp_soundness(
    quick,
    seed,
    n,
    progress,
    bounds,
    beta_fn,
    tau_fn,
    method,
    eta,
    hyper,
    domain,
    t_max,
    boxes,
    grid_step,
    GaussianProcess,
    start,
) -> CheckResult:
    from scipy.interpolate import CubicSpline
    from tqdm import tqdm

    ell, sf2, noise = (float(v) for v in hyper)
    dlo, dhi = (float(v) for v in domain)
    r = dhi - dlo
    draws = int(n) if n is not None else (150 if quick else 1_500)
    rng = np.random.default_rng(seed)
    a, b = derivative_tail_constants(sf2, ell, r)
    betas = {t: math.sqrt(max(beta_fn(t, eta, 1, 1, a, b, r), 0.0)) for t in range(1, t_max + 1)}
    taus = {t: tau_fn(t, eta, 1, 1, a, b, r) for t in range(1, t_max + 1)}
    grid = np.linspace(dlo, dhi, int(round(r / grid_step)) + 1)
    Kg = sf2 * np.exp(-0.5 * ((grid[:, None] - grid[None, :]) / ell) ** 2)
    Lg = np.linalg.cholesky(Kg + 1e-10 * sf2 * np.eye(grid.size))
    system = _integrator_system()

    def extra(t: int) -> dict:
        return {
            "method": method,
            **({"domain": (np.array([dlo]), np.array([dhi])), "t": t, "tau": taus[t]} if method == "paper" else {}),
        }

    failed = box_fail = tube_fail = left_domain = tests = 0
    worst = -math.inf
    for _ in tqdm(range(draws), desc="GP draws", disable=not progress, leave=False):
        g_grid = Lg @ rng.standard_normal(grid.size)
        spline = CubicSpline(grid, g_grid)
        obs_idx = rng.integers(0, grid.size, t_max)
        X, Y = grid[obs_idx], g_grid[obs_idx] + math.sqrt(noise) * rng.standard_normal(t_max)
        bad = False
        gp = None
        for t in range(1, t_max + 1):
            gp = GaussianProcess(ell, sf2, noise).fit(X[:t], Y[:t])
            for _k in range(boxes):
                lo = dlo + rng.random() * r
                hi = min(dhi, lo + rng.random() * min(3.0, r))
                w_lo, w_hi = bounds(gp, np.array([lo]), np.array([hi]), betas[t], **extra(t))
                inside = (grid >= lo) & (grid <= hi)
                vals = np.concatenate([g_grid[inside], spline([lo, hi])])
                tests += 1
                excess = float(max(np.max(w_lo - vals), np.max(vals - w_hi)))
                worst = max(worst, excess)
                if excess > 1e-9:
                    bad = True
                    box_fail += 1
        # the tube of (11) with the final posterior
        x0 = dlo + (0.3 + 0.4 * rng.random()) * r
        inputs = rng.uniform(-1.0, 1.0, (3, 1))
        wb = lambda lo_, hi_: bounds(gp, lo_, hi_, betas[t_max], **extra(t_max))  # noqa: E731
        try:
            tube = embedding_tube(system, Box([x0], [x0]), inputs, 0.2, wb, method="validated")
        except ValueError:  # the tube left D (method "paper" needs boxes inside D)
            left_domain += 1
        else:
            traj = simulate_zoh(
                system,
                np.array([x0]),
                inputs,
                0.2,
                (len(tube) - 1) // 3,
                lambda _t, s: np.array([float(spline(s[0]))]),
            )
            inside = (traj >= tube.lower - reference_tol(traj)) & (traj <= tube.upper + reference_tol(traj))
            if not (tube.success and np.all(inside)):
                bad = True
                tube_fail += 1
        failed += bad
    ci = clopper_pearson(failed, draws)
    return CheckResult(
        name="gp_soundness",
        claim=f"the gamma bounds (20)-(21) with beta_t of (17) contain g, and the tubes (11) the true "
        f"trajectory, for all boxes and t <= {t_max}, with probability >= 1 - eta = {1 - eta} (eq. 22)",
        equation="(17), (20)-(22)",
        success=(ci[0] <= eta),
        statistic=failed / draws,
        statistic_name="fraction of prior draws for which some bound or tube fails (claim: <= eta)",
        ci=ci,
        n=draws,
        seed=seed,
        wall_time=time.perf_counter() - start,
        details={
            "eta": eta,
            "method": method,
            "hyper (lengthscale, signal variance, noise variance)": hyper,
            "domain": domain,
            "a": a,
            "b": b,
            "sqrt_beta_t": betas,
            "tau_t": taus,
            "box_tests": tests,
            "failed_box_tests": box_fail,
            "failed_tubes": tube_fail,
            "tubes_leaving_domain": left_domain,
            "max_excess_over_bound (< 0: inside)": worst,
            "pass_rule": "Clopper-Pearson 99% lower bound of the failure probability <= eta",
        },
    )
