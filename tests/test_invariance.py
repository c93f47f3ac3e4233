"""Invariance certificates (Assumption 1 for all time): :func:`verimpc.algorithms.certify_invariance`.

Independent references: closed forms for the scalar loop ``x' = -k x + w`` (its box tube
is ``x_hi(t) = W/k + (x_hi(0) - W/k) e^{-kt}``), brute-force sampling for the union test
and the range tables, central differences for the error-coordinate fields, and
``solve_ivp`` (DOP853) for the true closed loops under random admissible disturbance
signals.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from verimpc import Box
from verimpc.algorithms import ConfidenceBand, InvarianceCertificate, certify_invariance
from verimpc.algorithms.invariance import boxes_in_union
from verimpc.auto import mixed_monotone
from verimpc.backend import backend_of
from verimpc.models import (
    BOAT_STATION_CORE,
    BOAT_STATION_SAFE,
    BOAT_UNSAFE,
    BoatErrorCoordinates,
    BoatStationKeeping,
    HoverErrorCoordinates,
    HoverHold,
    boat_problem,
    wind_multirotor_problem,
)
from verimpc.models.error_coordinates import GaussianSum, RangeTable
from verimpc.reach import rk4_embedding_step

W1 = Box([-1.0], [1.0])
UNSAFE1 = [Box([2.0], [3.0])]


def integrator():
    """``x' = u + w`` (n = m = p = 1)."""
    return mixed_monotone(lambda x, u, w: u + w, 1, 1, 1, name="integrator")


def gain(k):
    def pi(x):
        B = backend_of(x)
        (xx,) = B.split(x if B.name != "scalar" else list(x), 1)
        return B.stack([-k * xx]) if B.name == "casadi" else np.array([-k * float(xx)])

    return pi


R1 = Box([-0.9], [0.9])


def certify_scalar(k, region=R1, horizon=4.0, **kw):
    return certify_invariance(
        integrator(), gain(k), region, W1, horizon=horizon, h=0.1, substeps=5, unsafe_sets=UNSAFE1, **kw
    )


# ----------------------------------------------------------------- closed forms
def test_scalar_loop_certified_with_the_closed_form_margins():
    """k = 2: the tube from [-0.9, 0.9] shrinks towards [-W/k, W/k] = [-0.5, 0.5], so it
    is back inside at the first step; its largest point is 0.9 (separation 1.1 from x = 2)."""
    cert = certify_scalar(2.0)
    assert cert.holds_forever and cert.success and cert.status == "certified"
    assert cert.n_cells == 1 and cert.integrator == "rk4" and not cert.is_proof
    assert "NOT a proof" in cert.proof_note
    assert cert.max_return_time == pytest.approx(0.02)
    assert cert.min_separation == pytest.approx(1.1, abs=1e-9)
    np.testing.assert_allclose(cert.safe_hull, [[-0.9], [0.9]], atol=1e-9)
    # depth of the return box: 0.9 - x_hi(dt), x_hi(dt) = 0.5 + 0.4 e^{-2 dt}
    assert cert.return_margin == pytest.approx(0.9 - (0.5 + 0.4 * math.exp(-0.04)), abs=1e-6)


def test_scalar_loop_with_a_weak_gain_is_refused_with_the_reason():
    """k = 0.4 (gain scaled down 5x): x_hi(t) = 2.5 - 1.6 e^{-0.4 t} reaches x = 2 at
    t = ln(3.2) / 0.4 = 2.908 s: the tube enters the unsafe set and never returns."""
    cert = certify_scalar(0.4, max_cells=16)
    assert not cert.holds_forever and cert.status == "unsafe"
    assert "unsafe set 0" in cert.message
    t_hit = float(cert.message.split("by t = ")[1].split(" s")[0])
    assert abs(t_hit - math.log(3.2) / 0.4) <= 0.05
    short = certify_scalar(0.4, horizon=1.0, max_cells=4)
    assert not short.holds_forever and short.status == "no-return"
    assert "does not return" in short.message


def test_union_of_boxes_and_partition():
    cert = certify_scalar(2.0, region=[Box([-0.9], [0.0]), Box([0.0], [0.9])])
    assert cert.holds_forever and cert.n_cells == 2 and len(cert.region) == 2


_SCALAR_HULL = None


@settings(deadline=None, max_examples=15)
@given(x0=st.floats(-0.9, 0.9), seed=st.integers(0, 2**16))
def test_scalar_loop_true_trajectories_stay_in_the_safe_hull(x0, seed):
    """60 s of the true loop under a random admissible disturbance signal (piecewise
    constant in [-1, 1]) from a random state of R stay in the certificate's safe hull."""
    global _SCALAR_HULL
    if _SCALAR_HULL is None:
        _SCALAR_HULL = certify_scalar(2.0).safe_hull
    lo, hi = (np.array(v) for v in _SCALAR_HULL)
    rng = np.random.default_rng(seed)
    levels = rng.uniform(-1.0, 1.0, 121)
    x = np.array([x0])
    for j in range(120):
        sol = solve_ivp(lambda t, s, w=levels[j]: -2.0 * s + w, (0.0, 0.5), x, rtol=1e-9, atol=1e-12, dense_output=True)
        pts = sol.sol(np.linspace(0.0, 0.5, 11)).T
        assert np.all(pts >= lo - 1e-9) and np.all(pts <= hi + 1e-9)
        x = sol.y[:, -1]


def test_certificates_are_deterministic_and_round_trip_json():
    a, b = certify_scalar(2.0), certify_scalar(2.0)
    assert a.same_as(b)
    back = InvarianceCertificate.from_json(a.to_json())
    assert back.same_as(a) and back.to_json() == a.to_json()
    weak = certify_scalar(0.4, max_cells=8)
    assert InvarianceCertificate.from_json(weak.to_json()).same_as(weak)


# ----------------------------------------------------------------- bad input
def test_bad_input_is_rejected_clearly():
    sys1 = integrator()
    with pytest.raises(TypeError, match="region must be a Box"):
        certify_invariance(sys1, gain(2.0), [[-0.9, 0.9]], W1, horizon=1.0, unsafe_sets=UNSAFE1)
    with pytest.raises(ValueError, match="not inside the safe set"):
        certify_invariance(sys1, gain(2.0), Box([-0.9], [0.9]), W1, horizon=1.0, safe_set=Box([-0.5], [0.5]))
    with pytest.raises(ValueError, match="intersects unsafe set 0"):
        certify_invariance(sys1, gain(2.0), Box([-0.9], [2.5]), W1, horizon=1.0, unsafe_sets=UNSAFE1)
    with pytest.raises(ValueError, match="finite inputs"):
        certify_invariance(sys1, gain(float("nan")), Box([-0.9], [0.9]), W1, horizon=1.0)
    with pytest.raises(ValueError, match="leave the input box"):
        certify_invariance(sys1, gain(2.0), Box([-0.9], [0.9]), W1, horizon=1.0, input_box=Box([-1.0], [1.0]))
    with pytest.raises(ValueError, match="method must be one of"):
        certify_invariance(sys1, gain(2.0), Box([-0.9], [0.9]), W1, horizon=1.0, method="euler")
    with pytest.raises(ValueError, match="horizon"):
        certify_invariance(sys1, gain(2.0), Box([-0.9], [0.9]), W1, horizon=0.0)
    with pytest.raises(ValueError, match="w_bounds is required"):
        certify_invariance(sys1, gain(2.0), Box([-0.9], [0.9]), None, horizon=1.0)
    if not _has_validated():
        with pytest.raises(ValueError, match="method='validated' needs"):
            certify_scalar(2.0, method="validated")
    problem = boat_problem()
    with pytest.raises(ValueError, match="not inside the safe set"):  # y up to 15.2 leaves X_safe
        taller = Box(BOAT_STATION_SAFE.lower, BOAT_STATION_SAFE.upper + [0, 0, 0, 0.2])
        ctrl = BoatStationKeeping.from_problem(problem)
        certify_invariance(problem, ctrl, taller, Box([-1.0, -1.0], [1.0, 1.0]), horizon=1.0)
    for bad in (dict(k_e=float("nan")), dict(k_x=-1.0), dict(sat_up=0.0)):
        with pytest.raises(ValueError, match="must be a finite"):
            BoatStationKeeping.from_problem(problem, **bad)
    with pytest.raises(ValueError, match="must be a finite"):
        HoverHold.from_problem(wind_multirotor_problem(), k_th=float("nan"))


def _has_validated():
    import inspect

    from verimpc.reach import embedding_tube

    return "method" in inspect.signature(embedding_tube).parameters


# ----------------------------------------------------------------- building blocks
@settings(deadline=None, max_examples=40)
@given(
    boxes=st.lists(
        st.tuples(st.floats(-3, 2), st.floats(0.1, 2), st.floats(-3, 2), st.floats(0.1, 2)), min_size=1, max_size=4
    ),
    q=st.tuples(st.floats(-3, 2), st.floats(0.05, 2), st.floats(-3, 2), st.floats(0.05, 2)),
)
def test_boxes_in_union_agrees_with_sampling(boxes, q):
    union = [Box([a, c], [a + w, c + h]) for a, w, c, h in boxes]
    lo, hi = np.array([[q[0], q[2]]]), np.array([[q[0] + q[1], q[2] + q[3]]])
    inside = boxes_in_union(lo, hi, union)[0]
    pts = Box(lo[0], hi[0]).sample(np.random.default_rng(0), 400)
    pts = np.vstack([pts, Box(lo[0], hi[0]).vertices()])
    covered = np.zeros(len(pts), dtype=bool)
    for b in union:
        covered |= b.contains(pts)
    if inside:
        assert covered.all()
    if not covered.all():
        assert not inside


@settings(deadline=None, max_examples=60)
@given(a=st.floats(-6, 6), w=st.floats(0, 4))
def test_range_tables_enclose_the_gp_mean_and_its_derivatives(a, w):
    g = GaussianSum.from_gp(boat_problem().disturbance_model().gps[0])
    from verimpc.models.error_coordinates import gaussian_sum_tables

    tables = gaussian_sum_tables(g, -8.0, 8.0, 1e-2, second=True)
    B = backend_of(np.zeros(1))
    s = np.linspace(a, a + w, 2001)
    values = (g(B, s)[0], g(B, s)[1], g.second(B, s))
    for t, v in zip(tables, values, strict=True):
        lo, hi = t(np.array([a]), np.array([a + w]))
        assert lo[0] <= v.min() + 1e-12 and v.max() <= hi[0] + 1e-12
    # outside the table: the global bound
    lo, hi = tables[0](np.array([-20.0]), np.array([-19.0]))
    assert lo[0] == pytest.approx(-g.bounds[0], rel=1e-9) and hi[0] == pytest.approx(g.bounds[0], rel=1e-9)


def test_range_table_rejects_a_bad_grid():
    with pytest.raises(ValueError):
        RangeTable(np.sin, 1.0, 1.0, 1.0, 0.0, 0.1)


def test_confidence_band_encloses_the_band_and_its_residual():
    problem = boat_problem()
    model = problem.disturbance_model()
    band = ConfidenceBand(model, 3.0, problem.gp_domain)
    rng = np.random.default_rng(1)
    for _ in range(20):
        x0, y0 = rng.uniform(-3, 2), rng.uniform(-6, 16)
        lo = np.array([0.0, 0.0, x0, y0])
        hi = lo + [0, 0, rng.uniform(0, 1), rng.uniform(0, 2)]
        S = np.column_stack([np.zeros((400, 2)), rng.uniform(lo[2], hi[2], 400), rng.uniform(lo[3], hi[3], 400)])
        mu, sd = model.predict(S)
        bl, bh = band(lo, hi)
        rl, rh = band.residual_bounds(lo, hi)
        assert np.all(mu - 3 * sd >= bl - 1e-9) and np.all(mu + 3 * sd <= bh + 1e-9)
        assert np.all(-3 * sd >= rl - 1e-9) and np.all(3 * sd <= rh + 1e-9)
    d = band.describe()
    assert d["type"] == "gp_band" and d["beta"] == 3.0 and len(d["observations"]) == 2


# ----------------------------------------------------------------- error coordinates
def _jacobian_of(point_to_z, x, n):
    eps = 1e-6 * (1.0 + np.abs(x))
    J = np.empty((len(point_to_z(x)), n))
    for j in range(n):
        d = np.zeros(n)
        d[j] = eps[j]
        J[:, j] = (point_to_z(x + d) - point_to_z(x - d)) / (2 * eps[j])
    return J


def test_boat_error_field_equals_the_chain_rule():
    """``z' = D phi(x) f(x, pi(x), mu(x) + w~)`` (central differences) at random states
    and residuals, against the error-coordinate field evaluated at a degenerate box."""
    problem = boat_problem()
    ctrl = BoatStationKeeping.from_problem(problem)
    co = BoatErrorCoordinates(ctrl)
    rng = np.random.default_rng(2)
    worst = 0.0
    for _ in range(150):
        x = np.array([rng.uniform(0.5, 15), rng.uniform(-3.0, -0.2), rng.uniform(-2.5, 2), rng.uniform(-6, 16)])
        w = rng.uniform(-4, 4, 2)
        ref = _jacobian_of(co.point_to_z, x, 4) @ np.asarray(problem.system.f(x, ctrl(x), w))
        got = co.z_field(co.point_to_z(x), x, w)
        # the decomposition at a degenerate box is the field (condition (1))
        mx, dmx = ctrl.mean_x.value(x[2])
        my, dmy = ctrl.mean_y.value(x[3])
        wz = np.array([[w[0] - mx, w[1] - my, mx, dmx, my, dmy]])
        z = co.point_to_z(x)[None]
        low, high = co.system.embedding(z, z, np.zeros((1, 0)), wz, wz)
        np.testing.assert_allclose(low[0], got, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(high[0], got, rtol=1e-9, atol=1e-9)
        worst = max(worst, float(np.max(np.abs(got - ref) / (1 + np.abs(ref)))))
    assert worst < 1e-6


def test_hover_error_field_equals_the_chain_rule():
    problem = wind_multirotor_problem()
    ctrl = HoverHold.from_problem(problem)
    co = HoverErrorCoordinates(ctrl)
    rng = np.random.default_rng(3)
    worst = 0.0
    checked = 0
    for _ in range(120):
        x = np.array([rng.uniform(-3, 1), rng.uniform(-1, 1), rng.uniform(-2, 0), rng.uniform(-1, 1)] + [0.0, 0.0])
        x[4] = rng.uniform(0.0, 0.4)
        x[5] = rng.uniform(-0.3, 0.3)
        w = rng.uniform(-1, 1, 2) + [1.0, 5.0]
        got = co.z_field(co.point_to_z(x), x, w)
        if not np.all(np.isfinite(got)):  # outside the guarded domain (thrust saturates)
            continue
        ref = _jacobian_of(co.point_to_z, x, 6) @ np.asarray(problem.system.f(x, ctrl(x), w)).reshape(-1)
        worst = max(worst, float(np.max(np.abs(got - ref) / (1 + np.abs(ref)))))
        checked += 1
    assert checked > 80 and worst < 1e-6


@pytest.mark.parametrize("case", ["boat", pytest.param("hover", marks=[pytest.mark.slow, pytest.mark.timeout(600)])])
def test_error_coordinate_tubes_contain_true_trajectories(case):
    """The tube of one cell (in error coordinates, with the residual band) contains the
    true closed loop (solve_ivp, a random river/wind inside the band) mapped by phi."""
    if case == "boat":
        problem = boat_problem()
        ctrl = BoatStationKeeping.from_problem(problem)
        co = BoatErrorCoordinates(ctrl)
        cell = Box([-0.1, -0.1, -0.7, 14.2], [0.1, 0.1, -0.5, 14.6])
        n = 4
    else:
        problem = wind_multirotor_problem()
        ctrl = HoverHold.from_problem(problem)
        co = HoverErrorCoordinates(ctrl)
        cell = Box([-0.5, -0.1, -0.05, -0.05, -0.02, -0.05], [0.5, 0.1, 0.05, 0.05, 0.02, 0.05])
        n = 6
    model = problem.disturbance_model()
    band = ConfidenceBand(model, problem.beta, problem.gp_domain)
    cl, zb = co.closed_loop(band)
    dt, steps = 0.02, 50
    lo, hi = cell.lower[None].copy(), cell.upper[None].copy()
    rows_lo, rows_hi = [lo[0].copy()], [hi[0].copy()]
    for _ in range(steps):
        lo, hi = rk4_embedding_step(cl, lo, hi, np.zeros((1, 0)), dt, zb)
        rows_lo.append(np.asarray(lo)[0].copy())
        rows_hi.append(np.asarray(hi)[0].copy())
    rows_lo, rows_hi = np.array(rows_lo), np.array(rows_hi)
    assert np.all(np.isfinite(rows_lo[:, 1:])) and np.all(np.isfinite(rows_hi[:, 1:]))
    rng = np.random.default_rng(4)
    # start points: states whose error coordinates lie in the cell
    starts = []
    while len(starts) < 6:
        z = cell.sample(rng, 1)[0]
        x = _from_z(co, z, n)
        if x is not None and cell.contains(co.point_to_z(x), tol=1e-9):
            starts.append(x)
    for x0 in starts:
        c = rng.uniform(-0.99, 0.99, 2)

        def rhs(_t, x, c=c):
            mu, sd = model.predict(x[None])
            w = mu[0] + c * problem.beta * sd[0]
            return np.asarray(problem.system.f(x, ctrl(x), w), dtype=float).reshape(-1)

        ts = np.arange(steps + 1) * dt
        sol = solve_ivp(rhs, (0.0, ts[-1]), x0, method="DOP853", rtol=1e-10, atol=1e-12, t_eval=ts)
        Z = np.array([co.point_to_z(x) for x in sol.y.T])
        assert np.all(Z >= rows_lo - 1e-6) and np.all(Z <= rows_hi + 1e-6), case


def _from_z(co, z, n):
    """A state x with phi(x) = z (phi^-1 at a point, through its enclosure at a degenerate box)."""
    lo, hi = co.to_x(z[None], z[None])
    x = 0.5 * (lo[0] + hi[0])
    return x if np.all(np.isfinite(x)) else None


def test_station_keeping_maps_into_the_input_box_and_batches():
    problem = boat_problem()
    ctrl = BoatStationKeeping.from_problem(problem)
    rng = np.random.default_rng(5)
    X = rng.uniform(-1, 1, (3000, 4)) * [30, 8, 6, 20] + [0, 0, 0, 5]
    U = ctrl(X)
    assert U.shape == (3000, 2) and np.all(problem.input_box.contains(U))
    for i in range(0, 3000, 300):
        np.testing.assert_allclose(ctrl(X[i]), U[i], rtol=0, atol=1e-12)
    hover = HoverHold.from_problem(wind_multirotor_problem())
    Xh = rng.uniform(-1, 1, (2000, 6)) * [5, 3, 3, 3, 1, 2] + [0, 0, -1, 0, 0, 0]
    Uh = hover(Xh)
    assert Uh.shape == (2000, 2) and np.all(wind_multirotor_problem().input_box.contains(Uh))
    np.testing.assert_allclose(hover(Xh[7]), Uh[7], rtol=0, atol=1e-12)


# ----------------------------------------------------------------- the boat certificate
@pytest.fixture(scope="module")
def boat_cert():  # about 30-60 s on two shared cores
    from proofs_checks.assumption1 import boat_certificate

    return boat_certificate()


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_boat_station_keeping_is_certified_forever(boat_cert):
    cert = boat_cert
    assert cert.holds_forever, cert.message
    assert cert.integrator == "rk4" and not cert.is_proof
    assert cert.region == [[BOAT_STATION_SAFE.lower.tolist(), BOAT_STATION_SAFE.upper.tolist()]]
    assert cert.core == [[BOAT_STATION_CORE.lower.tolist(), BOAT_STATION_CORE.upper.tolist()]]
    assert cert.disturbance["type"] == "gp_band" and cert.disturbance["beta"] == 3.0
    assert cert.min_separation > 0.5 and 0.0 < cert.max_return_time <= cert.horizon
    assert cert.consistency_error < 1e-6
    hull = Box(*cert.safe_hull)
    for U in BOAT_UNSAFE:  # the safe hull itself avoids every unsafe set
        c = np.flatnonzero(np.isfinite(U.lower))
        gaps = np.concatenate([U.lower[c] - hull.upper[c], hull.lower[c] - U.upper[c]])
        assert gaps.max() > 0
    assert InvarianceCertificate.from_json(cert.to_json()).same_as(cert)


def test_authors_boat_controller_is_refused():
    from proofs_checks.assumption1 import boat_authors_certificate

    cert = boat_authors_certificate(max_cells=8)
    assert not cert.holds_forever and cert.status in ("unsafe", "no-return", "tube-failed", "cell-budget")
    assert cert.message


@pytest.mark.slow
@pytest.mark.timeout(600)
@settings(deadline=None, max_examples=4)
@given(
    u=st.tuples(*[st.floats(0.0, 1.0)] * 4),
    seed=st.integers(0, 2**16),
)
def test_boat_true_trajectories_stay_safe_for_60_s(boat_cert, u, seed):
    """Random states of the certified region, random admissible rivers (the residual a
    piecewise-constant fraction of the band, switching every 0.5 s), 60 s of the true
    closed loop: never unsafe, always inside the certificate's safe hull."""
    problem = boat_problem()
    model = problem.disturbance_model()
    ctrl = BoatStationKeeping.from_problem(problem)
    x = BOAT_STATION_SAFE.lower + np.array(u) * BOAT_STATION_SAFE.width
    hull = Box(*boat_cert.safe_hull)
    rng = np.random.default_rng(seed)
    for _ in range(120):
        c = rng.uniform(-0.999, 0.999, 2)

        def rhs(_t, s, c=c):
            mu, sd = model.predict(s[None])
            return np.asarray(problem.system.f(s, ctrl(s), mu[0] + c * problem.beta * sd[0]), dtype=float)

        sol = solve_ivp(rhs, (0.0, 0.5), x, method="DOP853", rtol=1e-8, atol=1e-10, dense_output=True)
        pts = sol.sol(np.linspace(0.0, 0.5, 6)).T
        assert np.all(hull.contains(pts, tol=1e-6))
        assert all(problem.in_unsafe(p) is None for p in pts)
        x = sol.y[:, -1]


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_boat_certificate_is_reproducible():
    """Two runs give the same certificate (a small region next to the station: its cell
    maps into the core, so the run certifies the core's cells)."""
    from proofs_checks.assumption1 import boat_certificate

    small = Box([5.6, -math.pi / 2 - 0.42, -0.65, 14.4], [5.9, -math.pi / 2 - 0.38, -0.55, 14.6])
    a, b = boat_certificate(region=small), boat_certificate(region=small)
    assert a.holds_forever and a.same_as(b)
    assert InvarianceCertificate.from_json(a.to_json()).same_as(b)


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_weak_station_keeping_gains_are_refused():
    """The tracking gain scaled down 10x: the tube from the core does not close."""
    from proofs_checks.assumption1 import boat_certificate

    problem = boat_problem()
    weak = BoatStationKeeping.from_problem(problem, k_e=0.25, k_x=0.1, k_y=0.06)
    cert = boat_certificate(controller=weak, max_cells=24)
    assert not cert.holds_forever and cert.message and cert.status != "certified"


# ----------------------------------------------------------------- the check building block
def test_assumption1_check_grades_certificates_and_needs_a_proof():
    from proofs_checks.assumption1 import check_assumption1

    good = check_assumption1("a1", "claim", lambda m: certify_scalar(2.0, method=m), require_proof=False)
    assert good.success and good.status == "passed" and good.details["holds_forever"]
    assert good.statistic == pytest.approx(1.1, abs=1e-9)
    assert good.details["integrator"] == ("validated" if _has_validated() else "rk4")
    bad = check_assumption1("a1", "claim", lambda m: certify_scalar(0.4, method=m, max_cells=8), require_proof=False)
    assert not bad.success and bad.status == "failed" and "unsafe set 0" in bad.details["message"]
    graded = check_assumption1("a1", "claim", lambda m: certify_scalar(2.0, method=m))
    if _has_validated():
        assert graded.success and graded.details["is_proof"]
    else:  # an RK4 certificate is never a pass
        assert graded.status == "not-available" and not graded.success
        assert "not a proof" in graded.details["note"]
