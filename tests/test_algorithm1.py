"""Algorithm 1 on the boat: persistent safety, fallback, fault injection, Theorem 1 check."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from proofs_checks.theorem1 import check_persistent_safety
from verimpc import Box
from verimpc.algorithms import Algorithm1Controller, build_nominal_mpc, run_algorithm1
from verimpc.models import BOAT_GOAL, BOAT_SAFE, AnchorField, boat_problem
from verimpc.models.fields import BOAT_GP
from verimpc.mpc import ConstantDisturbance, MPCResult


def test_reaches_the_goal_safely_when_the_bank_is_explored(boat_known_run):
    res = boat_known_run
    assert res.reached_goal, res.summary()
    assert res.violations == []
    assert res.modes[-1] == "goal"
    assert BOAT_GOAL.contains(res.trajectory[-1])
    # the executed goal plan stayed inside its certified tube and the check agrees
    check = check_persistent_safety(res)
    assert check.success, check.details["failures"]
    assert res.trajectory.shape[1] == 4 and res.trajectory_times.shape == (res.trajectory.shape[0],)
    assert np.all(np.diff(res.trajectory_times) > 0)


def test_theorem1_check_fails_on_corrupted_results(boat_known_run):
    # a stored certified tube moved onto a rock
    bad = copy.deepcopy(boat_known_run)
    rec = next(r for r in bad.records if r.plan_origin == r.k)
    rock = bad.problem.unsafe_sets[1]  # x in [7, 8], y in [2, 4]
    rec.plan_tube.lower[3, 2:] = [7.2, 2.5]
    rec.plan_tube.upper[3, 2:] = [7.6, 3.5]
    check = check_persistent_safety(bad)
    assert not check.success
    assert any("intersects unsafe set 1" in f for f in check.details["failures"])
    assert rock.contains([0.0, 0.0, 7.4, 3.0])
    # a fallback step that does not shift the previous plan
    bad2 = copy.deepcopy(boat_known_run)
    r1 = bad2.records[1]
    r1.mode, r1.plan_origin, r1.plan = "fallback", bad2.records[0].plan_origin, [np.array([1.0, 0.0])] * 5
    assert not check_persistent_safety(bad2).success
    # a true trajectory that enters a rock
    bad3 = copy.deepcopy(boat_known_run)
    bad3.trajectory[5] = [0.0, 0.0, 7.5, 3.0]
    assert not check_persistent_safety(bad3).success


class _Faulty:
    """A solver wrapper that fails at some steps and returns garbage at others."""

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self.log: list = []

    def __call__(self, kind, mpc, box0, step):
        r = self.rng.random()
        if r < 0.3:
            self.log.append((step, kind, "raise"))
            raise RuntimeError("injected solver crash")
        if r < 0.6:
            self.log.append((step, kind, "garbage"))
            garbage = self.rng.uniform(-2000, 2000, size=(mpc.D, mpc.system.m))
            return MPCResult(
                success=True,
                status="converged",
                solver_status="Solve_Succeeded",
                message="garbage",
                inputs=garbage,
                tube=None,
                cost=0.0,
                wall_time=0.0,
                iterations=0,
            )
        if r < 0.7:
            self.log.append((step, kind, "nan"))
            return MPCResult(
                success=True,
                status="converged",
                solver_status="Solve_Succeeded",
                message="nan",
                inputs=np.full((mpc.D, mpc.system.m), np.nan),
                tube=None,
                cost=0.0,
                wall_time=0.0,
                iterations=0,
            )
        self.log.append((step, kind, "real"))
        return mpc.solve(box0)


@pytest.mark.parametrize("seed", [0, 1])
def test_fault_injection_never_leads_to_an_unsafe_state(boat_controller, seed):
    problem = boat_problem()
    faulty = _Faulty(seed)
    res = run_algorithm1(problem, max_steps=6, controller=boat_controller, solve=faulty, assume_safe=True)
    assert res.violations == []
    assert any(kind != "real" for _s, _k, kind in faulty.log)
    # every step whose plans were all faulty fell back and says why
    for rec in res.records:
        if rec.mode == "fallback":
            assert rec.reasons and all(":" in r for r in rec.reasons)
    reasons = " ".join(" ".join(r.reasons) for r in res.records)
    assert "Exception" in reasons or "invalid-inputs" in reasons or "outside the input box" in reasons
    check = check_persistent_safety(res)
    assert check.success, check.details["failures"]


@settings(max_examples=3, deadline=None)
@given(
    st.lists(st.floats(-3.0, 3.0), min_size=7, max_size=7),
    st.lists(st.floats(-3.0, 3.0), min_size=9, max_size=9),
    st.floats(-1.5, 0.5),
    st.floats(-1.0, 13.0),
)
def test_random_rivers_stay_safe(boat_controller, gx_vals, gy_vals, x_start, y_start):
    """Random rivers (GP-mean fields through random anchors) and random starts in the
    safe set: no unsafe state, every stored plan certified (Theorem 1 check)."""
    gx = AnchorField([10, 5, 2, 0, -2, -7, -10], gx_vals, *BOAT_GP, name="g_x")
    gy = AnchorField([-3, 0, 2, 5, -5, 7, 9, 11, 13], gy_vals, *BOAT_GP, name="g_y")
    problem = boat_problem(river=(gx, gy), x0=(0.0, 0.0, x_start, y_start))
    try:
        res = run_algorithm1(problem, max_steps=3, controller=boat_controller, assume_safe=True)
    except ValueError as exc:  # pi_safe drifts into a bank from x0: refusing to start is correct
        assert "cannot start safely" in str(exc)
        from verimpc.algorithms import safety_tail
        from verimpc.gp import sound_bounds

        model = problem.disturbance_model()
        tail = safety_tail(
            problem,
            problem.state_box(problem.x0),
            problem.D,
            sound_bounds(model, domain=problem.gp_domain, beta=3.0),
            margin=1e-3,
        )
        assert not tail.success
        return
    assert res.violations == []
    check = check_persistent_safety(res)
    assert check.success, check.details["failures"]


def test_bad_problems_are_rejected():
    base = boat_problem()
    with pytest.raises(ValueError, match="unsafe_sets"):
        dataclasses.replace(base, x0=np.array([0.0, 0.0, 4.5, -3.0]))
    with pytest.raises(ValueError, match="safe_set"):
        dataclasses.replace(base, x0=np.array([0.0, 0.0, 5.5, 8.0]))
    with pytest.raises(ValueError, match="D must be"):
        dataclasses.replace(base, D=0)
    with pytest.raises(ValueError, match="substeps"):
        dataclasses.replace(base, substeps=0)
    with pytest.raises(ValueError, match="inverted box"):
        Box([1.0, 0.0], [-1.0, 0.0])  # an empty input box cannot even be built
    with pytest.raises(ValueError, match="input_box must have dimension"):
        dataclasses.replace(base, input_box=Box([0.0], [1.0]))
    with pytest.raises(ValueError, match="max_steps"):
        run_algorithm1(base, max_steps=0)
    with pytest.raises(TypeError, match="SafeExplorationProblem"):
        run_algorithm1("boat")
    # the authors' braking pi_safe fails Assumption 1 from their safe set (|v| <= 5000)
    with pytest.raises(ValueError, match="Assumption 1"):
        run_algorithm1(base, max_steps=1)
    assert BOAT_SAFE.contains(base.x0)


def test_boat_run_reaches_the_goal_after_exploring(boat_controller):
    """Fig. 3: explore first, then a certified goal plan, no violation (full run)."""
    res = run_algorithm1(boat_problem(), max_steps=100, seed=0, controller=boat_controller, assume_safe=True)
    assert res.violations == []
    assert res.reached_goal, res.summary()
    modes = res.modes
    assert "explore" in modes and modes.index("explore") < modes.index("goal")
    assert check_persistent_safety(res).success


def test_nominal_seed_is_a_field_of_the_controller(boat_controller):
    """The goal MPC's certainty-equivalent companion belongs to the controller (built for
    the implicit GP provider), not to an attribute patched onto the goal MPC."""
    assert boat_controller.nominal is not None and boat_controller.nominal.name == "nominal_mpc"
    assert not hasattr(boat_controller.goal, "nominal")
    assert build_nominal_mpc(boat_problem(), ConstantDisturbance(Box([-1.0, -1.0], [1.0, 1.0]))) is None


def test_solver_out_of_iterations_never_applies_an_unverified_plan():
    """One iteration per solve (the solver always runs out of iterations): every step that
    follows a new plan has that plan's certificate, nothing enters a rock, and the
    persistent-safety check (Theorem 1) passes."""
    from verimpc.mpc import MPCOptions

    problem = boat_problem()
    ctrl = Algorithm1Controller(problem, mpc_options=MPCOptions(max_iter=1))
    res = run_algorithm1(problem, max_steps=4, controller=ctrl, assume_safe=True)
    assert res.violations == []
    for rec in res.records:
        if rec.plan_origin == rec.k:  # a new plan was adopted at this step
            cert = rec.goal_certificate if rec.mode == "goal" else rec.explore_certificate
            assert cert is not None and cert.success
        if rec.mode == "fallback":
            assert rec.reasons
    assert check_persistent_safety(res).success


def test_a_step_budget_bounds_the_solves_and_keeps_every_plan_certified(boat_controller, monkeypatch):
    """Real-time mode (``step_budget``): with a budget far below one Ipopt iteration every
    solve is cut at its deadline, no restart or re-seeding is tried (the nominal seed only
    once: later goal solves continue the cut one), and still only certified plans are
    applied (or the stored plan falls back): no unsafe state, the Theorem 1 check passes,
    and the deadlines are cleared after each step."""
    problem = boat_problem()
    seeds: list = []
    nominal_solve = boat_controller.nominal.solve
    monkeypatch.setattr(boat_controller.nominal, "solve", lambda *a, **k: seeds.append(1) or nominal_solve(*a, **k))
    res = run_algorithm1(problem, max_steps=3, controller=boat_controller, assume_safe=True, step_budget=1e-4)
    assert len(seeds) == 1
    assert res.violations == []
    solved = [r for r in res.records if r.goal_status or r.explore_status]
    assert solved
    for rec in solved:
        assert rec.goal_status in ("Deadline_Reached", "Exception")
        assert rec.explore_status in ("", "Deadline_Reached")
        if rec.mode != "fallback":  # an applied new plan carries its certificate
            cert = rec.goal_certificate if rec.mode == "goal" else rec.explore_certificate
            assert cert is not None and cert.success
    check = check_persistent_safety(res)
    assert check.success, check.details["failures"]
    assert all(m.deadline is None for m in (boat_controller.goal, boat_controller.explore, boat_controller.nominal))


def test_an_iteration_budget_gives_the_same_run_twice_and_bounds_every_period(boat_controller, monkeypatch):
    """Deterministic real-time mode (``step_iterations``): the solves of a period share a
    budget of Ipopt iterations (at most that many in every period), applied plans are
    certified, the Theorem 1 check passes, and a second run with the same seed is the same
    run: modes, solver statuses, iteration counts and applied inputs bit for bit (a wall
    clock budget of ~ten iterations would differ from run to run).  The clocks are restored
    after each step."""
    import time

    problem = boat_problem()
    budget = 12
    runs = []
    for _ in range(2):
        solves: list = []
        for m in (boat_controller.goal, boat_controller.explore, boat_controller.nominal):
            real = type(m).solve

            def spy(*a, _real=real, _m=m, **k):
                res = _real(_m, *a, **k)
                solves.append(res.iterations)
                return res

            monkeypatch.setattr(m, "solve", spy)
        per_step = []
        original = boat_controller.make_step

        def make_step(x, _orig=original, _solves=solves, _per=per_step):
            before = len(_solves)
            rec = _orig(x)
            _per.append(sum(_solves[before:]))
            return rec

        monkeypatch.setattr(boat_controller, "make_step", make_step)
        res = run_algorithm1(problem, max_steps=3, controller=boat_controller, assume_safe=True, step_iterations=budget)
        monkeypatch.undo()
        assert res.violations == []
        assert max(per_step) <= budget and sum(per_step) > 0
        for rec in res.records:
            if rec.plan_origin == rec.k:  # a new plan was adopted: it carries its certificate
                cert = rec.goal_certificate if rec.mode == "goal" else rec.explore_certificate
                assert cert is not None and cert.success
        check = check_persistent_safety(res)
        assert check.success, check.details["failures"]
        runs.append(
            (
                res.modes,
                [(r.goal_status, r.explore_status) for r in res.records],
                solves,
                [None if r.applied is None else r.applied.tobytes() for r in res.records],
            )
        )
    assert runs[0] == runs[1]
    assert any("Deadline_Reached" in st for pair in runs[0][1] for st in pair)  # (the budget did cut)
    for m in (boat_controller.goal, boat_controller.explore, boat_controller.nominal):
        assert m.deadline is None and m.clock is time.perf_counter


def test_an_iteration_budget_is_validated(boat_controller):
    problem = boat_problem()
    for bad in (0, -3, 2.5, True, "10"):
        with pytest.raises(ValueError, match="step_iterations"):
            boat_controller.start(problem, step_iterations=bad)
    with pytest.raises(ValueError, match="not both"):
        boat_controller.start(problem, step_iterations=10, step_budget=0.1)


def test_a_step_budget_is_validated(boat_controller):
    problem = boat_problem()
    for bad in (0.0, -1.0, float("nan"), "fast"):
        with pytest.raises(ValueError, match="step_budget"):
            boat_controller.start(problem, step_budget=bad)
    with pytest.raises(ValueError, match="goal_share"):
        boat_controller.start(problem, step_budget=0.1, goal_share=0.0)
