"""The Pessimistic/Optimistic MPC (27) of the multirotor at the NLP level.

The chance constraint is checked independently with scipy's normal CDF:
``Phi(beta_hi) - Phi(-beta_lo) >= 1 - eta_o`` (docs/reference/case_studies.md §2, ``likely_to_happen``)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

import verimpc.gp
from verimpc.algorithms.strategies import STRATEGIES, CostAwareController, run_strategy
from verimpc.gp import coverage_probability
from verimpc.models.multirotor_scenario import multirotor_problem
from verimpc.mpc import MPCOptions

TOL = 1e-6


def chance_ok(beta_lo: float, beta_hi: float, min_probability: float, tol: float = TOL) -> bool:
    """Independent check of the chance constraint of (27) and of the beta bounds [0, 3]."""
    in_box = -1e-9 <= beta_lo <= 3 + 1e-9 and -1e-9 <= beta_hi <= 3 + 1e-9
    return bool(in_box and stats.norm.cdf(beta_hi) - stats.norm.cdf(-beta_lo) >= min_probability - tol)


#: NLP-level properties of (27) are checked with the quasi-Newton Hessian and Ipopt's best
#: feasible iterate kept (the stagnation monitor): the closed loops accept only certified
#: plans, whatever the solver returns, but these tests are about the NLP's constraints
#: themselves (and the no-freedom case has no interior for the exact-Hessian barrier path)
NLP_OPTIONS = MPCOptions(hessian="limited-memory", monitor=True, monitor_tol=1e-6, max_iter=150)


@pytest.fixture(scope="module")
def setup():
    problem = multirotor_problem(501)
    controller = CostAwareController(problem, mpc_options=NLP_OPTIONS)
    controller.refresh(problem, problem.disturbance_model())
    mpc = controller.mpc("gp", "final")
    box0 = problem.state_box(problem.x0)
    mpc.reset()
    pes = mpc.solve(box0, beta_bounds=(3.0, 3.0), min_probability=0.0)
    assert pes.feasible and pes.beta_lo == pes.beta_hi == 3.0
    return problem, controller, mpc, box0, pes


def test_strategy_table_matches_the_sheet():
    probs = {"Opt5": 0.5, "Opt4": 0.4, "Opt3": 0.3, "Opt2": 0.2, "Opt1": 0.1, "Opt05": 0.05, "Opt01": 0.01}
    for name, p in probs.items():
        s = STRATEGIES[name]
        assert (s.kind, s.beta_min, s.beta_max, s.min_probability) == ("gp", 0.0, 3.0, p)
    assert (STRATEGIES["Pessimism"].beta_min, STRATEGIES["Pessimism"].beta_max) == (3.0, 3.0)
    assert STRATEGIES["Best"].kind == "true"


def test_no_freedom_optimism_returns_the_pessimistic_plan(setup):
    """1 - eta_o = Phi(3) - Phi(-3): the only feasible betas in [0, 3]^2 are (3, 3)."""
    _problem, _ctrl, mpc, box0, pes = setup
    mpc.reset()
    opt = mpc.solve(box0, beta_bounds=(0.0, 3.0), min_probability=coverage_probability(3.0, 3.0))
    assert opt.feasible
    assert abs(opt.beta_lo - 3.0) < 1e-4 and abs(opt.beta_hi - 3.0) < 1e-4
    half = 0.5 * mpc.input_box.width
    assert np.max(np.abs(opt.inputs - pes.inputs) / half) < 1e-3
    assert abs(opt.cost - pes.cost) <= 1e-3 * pes.cost


@pytest.mark.parametrize("min_probability", [0.5, 0.2, 0.05])
def test_optimistic_betas_satisfy_the_chance_constraint(setup, min_probability):
    _problem, _ctrl, mpc, box0, pes = setup
    mpc.reset()
    res = mpc.solve(box0, beta_bounds=(0.0, 3.0), min_probability=min_probability)
    assert res.feasible
    assert chance_ok(res.beta_lo, res.beta_hi, min_probability)
    # the betas moved away from the Pessimistic (3, 3), and (3, 3) stays feasible in (27),
    # so the Optimistic plan is no more expensive
    assert min(res.beta_lo, res.beta_hi) < 2.9
    assert res.cost <= pes.cost * (1 + 1e-3)


def test_closed_loop_optimism_betas_satisfy_the_chance_constraint(setup):
    problem, ctrl, _mpc, _box0, _pes = setup
    run = run_strategy(problem, "Opt2", controller=ctrl, max_steps=3)
    assert run.betas and len(run.betas) == sum(run.accepted)
    assert all(chance_ok(b_lo, b_hi, 0.2) for b_lo, b_hi in run.betas)


def test_a_broken_chance_constraint_is_caught(setup, monkeypatch):
    """An NLP whose chance constraint overstates the probability by 0.4 chooses betas that
    violate the true constraint; the independent check flags them (and passes the genuine
    NLP's betas for the same 1 - eta_o)."""
    problem, _ctrl, mpc, box0, _pes = setup
    q = 0.6
    mpc.reset()
    good = mpc.solve(box0, beta_bounds=(0.0, 3.0), min_probability=q)
    assert good.feasible and chance_ok(good.beta_lo, good.beta_hi, q)

    def overstated(beta_lo, beta_hi):
        return coverage_probability(beta_lo, beta_hi) + 0.4

    monkeypatch.setattr(verimpc.gp, "coverage_probability", overstated)
    broken_ctrl = CostAwareController(problem, mpc_options=NLP_OPTIONS)
    broken_ctrl.refresh(problem, problem.disturbance_model())
    broken = broken_ctrl.mpc("gp", "final")
    res = broken.solve(box0, beta_bounds=(0.0, 3.0), min_probability=q)
    assert res.feasible  # the broken NLP is satisfied with its own constraint ...
    assert not chance_ok(res.beta_lo, res.beta_hi, q)  # ... but the independent check catches it


def test_sound_table_is_kept_for_the_run_model(setup):
    """The certificate's tabulated sound bounds live on the controller, one per run model
    (they follow that model's data; a new run's model gets new tables)."""
    problem, controller, *_ = setup
    model = problem.disturbance_model()
    table = controller.sound_table(model)
    assert controller.sound_table(model) is table
    assert controller.sound_table(problem.disturbance_model()) is not table
    lo = hi = problem.x0
    np.testing.assert_array_equal(table.w_bounds(3.0)(lo, hi)[0], table.bounds(lo, hi, 3.0)[0])


def test_faulty_solves_are_never_accepted(setup, monkeypatch):
    """Whatever the solver returns, the closed loop accepts only certified plans whose
    betas pass the independent chance check: NaN inputs, a 'converged' plan that misses
    the goal, and a certifiable plan reported with betas that break the chance constraint
    are all rejected (the stored plan, or none, is used instead)."""
    problem, ctrl, mpc, box0, pes = setup
    from verimpc.mpc import MPCResult

    def fake(inputs, betas):
        def solve(*_args, **_kwargs):
            return MPCResult(
                success=True,
                status="converged",
                solver_status="Solve_Succeeded",
                message="fake",
                inputs=np.asarray(inputs, float),
                tube=None,
                cost=0.0,
                wall_time=0.0,
                iterations=0,
                beta_lo=betas[0],
                beta_hi=betas[1],
            )

        return solve

    hover = np.tile([9.81, 0.0], (problem.D, 1))
    cases = {
        "nan": fake(np.full((problem.D, 2), np.nan), (3.0, 3.0)),
        "misses the goal": fake(hover, (3.0, 3.0)),
        "chance broken": fake(pes.inputs, (0.0, 0.0)),
    }
    for label, solve in cases.items():
        ctrl.start(problem, STRATEGIES["Opt2"])
        monkeypatch.setattr(ctrl.mpc("gp", "final"), "solve", solve)
        step = ctrl.make_step(problem.x0)
        assert not step.accepted, label
        assert step.control is None, label  # nothing stored yet: the run would stop
    # the genuine certified plan is accepted (the check is not vacuous)
    ctrl.start(problem, STRATEGIES["Pessimism"])
    monkeypatch.setattr(ctrl.mpc("gp", "final"), "solve", fake(pes.inputs, (3.0, 3.0)))
    step = ctrl.make_step(problem.x0)
    assert step.accepted and np.allclose(step.control, pes.inputs[0])


def test_a_failed_first_solve_is_retried_with_the_quasi_newton_hessian(multirotor_controller, monkeypatch):
    """With nothing stored (the run would end), a solve that gives no acceptable plan is
    retried once with the quasi-Newton Hessian, and that plan is accepted only once
    certified like any other."""
    from verimpc.mpc import MPCResult

    problem, ctrl = multirotor_controller  # the default exact Hessian
    mpc = ctrl.mpc("gp", "final")
    real = type(mpc).solve
    calls = []

    def solve(self, *args, hessian=None, **kwargs):
        calls.append(hessian)
        if hessian is None:  # the first (exact-Hessian) solve fails
            nan = np.full((problem.D, 2), np.nan)
            return MPCResult(
                success=False,
                status="not-converged",
                solver_status="Maximum_Iterations_Exceeded",
                message="",
                inputs=nan,
                tube=None,
                cost=0.0,
                wall_time=0.0,
                iterations=0,
            )
        return real(self, *args, hessian=hessian, **kwargs)

    ctrl.start(problem, STRATEGIES["Pessimism"])
    monkeypatch.setattr(type(mpc), "solve", solve)
    step = ctrl.make_step(problem.x0)
    assert calls == [None, "limited-memory"]
    assert step.accepted and step.control is not None


def test_in_solve_certificate_questions_and_the_applied_plans(multirotor_controller, monkeypatch):
    """The Monte Carlo solves ask the plan's certificate inside the solve
    (``MPCOptions.accept_every``) with the plan's own betas; every plan applied is certified
    by a fresh, independent check (not the remembered verdict), and a question answered
    True for one plan is never taken as the verdict on another."""
    import verimpc.algorithms.strategies as strategies_module

    problem, _default = multirotor_controller
    ctrl = CostAwareController(problem, mpc_options={"accept_every": 20})  # opt in (default 0)
    real_certify = strategies_module._certify
    asked: list = []

    def spy(problem_, strategy, model, controller, box0, res, rule):
        asked.append((np.array(res.inputs), float(res.beta_lo), float(res.beta_hi)))
        return real_certify(problem_, strategy, model, controller, box0, res, rule)

    monkeypatch.setattr(strategies_module, "_certify", spy)
    seen_accept: list = []
    mpc = ctrl.mpc("gp", "final")
    real_solve = type(mpc).solve

    def solve(self, *args, **kwargs):
        seen_accept.append((kwargs.get("accept") is not None, kwargs.get("accept_betas", False)))
        return real_solve(self, *args, **kwargs)

    monkeypatch.setattr(type(mpc), "solve", solve)
    for name in ("Pessimism", "Opt2"):
        ctrl.start(problem, STRATEGIES[name])
        step = ctrl.make_step(problem.x0)
        assert seen_accept[-1] == (True, True)
        assert step.accepted and step.control is not None
        # the betas of every question are those of a plan of this strategy's bounds
        assert all(0.0 <= b <= 3.0 for _u, lo, hi in asked for b in (lo, hi))
        res = step.result
        fresh = real_certify(
            problem, STRATEGIES[name], ctrl._run.model, ctrl, problem.state_box(problem.x0), res, "final"
        )
        assert fresh, name
        np.testing.assert_allclose(step.control, res.inputs[0])
    # the remembered verdict is keyed by the plan: another plan is certified afresh
    ctrl.start(problem, STRATEGIES["Pessimism"])
    box0 = problem.state_box(problem.x0)
    plan = step.result
    n = len(asked)
    assert ctrl._certified(box0, plan, "final") == ctrl._certified(box0, plan, "final")
    assert len(asked) == n + 1  # the second call was remembered
    from types import SimpleNamespace

    hover = SimpleNamespace(inputs=np.tile([9.81, 0.0], (problem.D, 1)), beta_lo=3.0, beta_hi=3.0)
    assert not ctrl._certified(box0, hover, "final")
    assert len(asked) == n + 2


def test_no_in_solve_question_without_accept_every(multirotor_controller, monkeypatch):
    """``accept_every=0``, the Monte Carlo's default, keeps the solves as before (no
    question inside the solve; the plan is still certified before it is applied)."""
    problem, ctrl = multirotor_controller
    assert CostAwareController.DEFAULT_MPC["accept_every"] == 0 and ctrl.options.accept_every == 0
    mpc = ctrl.mpc("gp", "final")
    real_solve = type(mpc).solve
    seen: list = []

    def solve(self, *args, **kwargs):
        seen.append(kwargs.get("accept"))
        return real_solve(self, *args, **kwargs)

    monkeypatch.setattr(type(mpc), "solve", solve)
    ctrl.start(problem, STRATEGIES["Pessimism"])
    step = ctrl.make_step(problem.x0)
    assert seen and all(a is None for a in seen)
    if step.accepted:
        assert strategies_module_certify(problem, ctrl, step)


def strategies_module_certify(problem, ctrl, step) -> bool:
    import verimpc.algorithms.strategies as strategies_module

    return bool(
        strategies_module._certify(
            problem, ctrl._run.strategy, ctrl._run.model, ctrl, problem.state_box(problem.x0), step.result, "final"
        )
    )


@pytest.mark.parametrize("strategy", ["Pessimism", "Opt2"])
def test_lazy_monitor_and_in_solve_certificate_keep_the_closed_loop(strategy, monkeypatch):
    """The options before (every iterate judged at once, no question inside the Monte Carlo
    solves) and the defaults: on a fixed seed both runs reach the goal, every applied plan
    was certified by the real check (on exactly its inputs and betas, not a remembered
    verdict on another plan), and the costs agree within 10 % (one run; the campaign's
    paired mean difference over 180 runs was +0.58 +- 0.80)."""
    import verimpc.algorithms.strategies as strategies_module

    real_certify = strategies_module._certify
    verdicts: dict = {}

    def spy(problem_, strategy_, model, controller, box0, res, rule):
        ok = real_certify(problem_, strategy_, model, controller, box0, res, rule)
        key = (np.asarray(res.inputs, dtype=float).tobytes(), float(res.beta_lo), float(res.beta_hi))
        verdicts[key] = verdicts.get(key, False) or bool(ok)
        return ok

    monkeypatch.setattr(strategies_module, "_certify", spy)
    problem = multirotor_problem(502)
    costs = {}
    for label, options in (("pre", {"judge_every": 1, "accept_every": 0}), ("new", {"accept_every": 20})):
        verdicts.clear()
        ctrl = CostAwareController(problem, mpc_options=options)
        run = run_strategy(problem, strategy, controller=ctrl, keep_plans=True)
        assert run.reached, (label, run.message)
        assert run.plans and len(run.plans) == sum(run.accepted) == len(run.betas)
        for plan, (b_lo, b_hi) in zip(run.plans, run.betas, strict=True):
            key = (np.asarray(plan["inputs"], dtype=float).tobytes(), float(b_lo), float(b_hi))
            assert verdicts.get(key) is True, (label, plan["step"])
        costs[label] = run.cost
    assert costs["new"] == pytest.approx(costs["pre"], rel=0.10)


def _record_certificates(monkeypatch) -> list:
    """The verdicts of every plan certificate of the closed loop (``strategies._certify``),
    in order, in the returned list."""
    import verimpc.algorithms.strategies as strategies_module

    verdicts: list = []
    real_certify = strategies_module._certify

    def certify(*args, **kwargs):
        verdict = real_certify(*args, **kwargs)
        verdicts.append(verdict)
        return verdict

    monkeypatch.setattr(strategies_module, "_certify", certify)
    return verdicts


def test_an_iteration_budget_bounds_every_solve_and_repeats_exactly(multirotor_controller, monkeypatch):
    """Deterministic real-time mode of Algorithms 2-3 (``run_strategy(step_iterations=K)``):
    no period's solves make more than K Ipopt iterations, accepted plans are certified, and
    the same seed gives the same run twice (costs, statuses, iterations, inputs)."""
    problem, ctrl = multirotor_controller
    certified = _record_certificates(monkeypatch)
    budget = 10  # (5 finds no plan from the cold start of step 0; 10 reaches the goal)
    runs = []
    for _ in range(2):
        certified.clear()
        run = run_strategy(problem, "Pessimism", controller=ctrl, step_iterations=budget)
        assert all(r.iterations <= budget for r in run.results)
        assert any(st == "Deadline_Reached" for st in run.solver_statuses)  # (the budget did cut)
        assert sum(run.accepted) <= sum(certified)
        assert run.reached, run.message
        runs.append(
            (run.cost, run.solver_statuses, [r.iterations for r in run.results], [u.tobytes() for u in run.states])
        )
    assert runs[0] == runs[1]
    with pytest.raises(ValueError, match="step_iterations"):
        run_strategy(problem, "Pessimism", controller=ctrl, max_steps=1, step_iterations=0)


def test_a_step_budget_cuts_the_solves_and_skips_the_retry(multirotor_controller, monkeypatch):
    """Real-time mode of Algorithms 2-3 (``run_strategy(step_budget=...)``): every solve gets
    the period's deadline, a cut solve is not retried with the quasi-Newton Hessian, and only
    certified plans are applied (every accepted plan passes a fresh certificate)."""
    from verimpc.mpc import MPCStatus

    problem, ctrl = multirotor_controller
    mpc = ctrl.mpc("gp", "final")
    real = type(mpc).solve
    seen: list = []

    def solve(self, *args, **kwargs):
        seen.append((kwargs.get("deadline"), kwargs.get("hessian")))
        return real(self, *args, **kwargs)

    monkeypatch.setattr(type(mpc), "solve", solve)
    certified = _record_certificates(monkeypatch)
    run = run_strategy(problem, "Pessimism", controller=ctrl, max_steps=3, step_budget=1e-4)
    assert seen and all(deadline is not None for deadline, _h in seen)
    assert all(h is None for _d, h in seen)  # no retry after the deadline
    assert all(st == MPCStatus.DEADLINE for st in run.statuses)
    # an accepted plan is a certified one; with nothing certified the run stops (no stored move)
    assert sum(run.accepted) <= sum(certified)
    assert run.reached or run.status in ("infeasible", "max-steps")
    for bad in (0.0, float("inf"), "1"):
        with pytest.raises(ValueError, match="step_budget"):
            run_strategy(problem, "Pessimism", controller=ctrl, max_steps=1, step_budget=bad)
