"""The closed loop shared by Algorithm 1 and Algorithms 2-3: controller, plant, learner.

A *controller* (:class:`StepController`) decides one control period at a time from the
measured state (``make_step(x)``, returning a record whose ``control`` is a held input
``(m,)``, a state feedback ``x -> u`` applied continuously, or ``None`` to stop), and
learns from the state reached (``observe(x_next)``).  :func:`run_closed_loop` is the loop
around it (do-mpc's ``make_step`` pattern): the true continuous-time plant
(:func:`verimpc.algorithms.plant.simulate_step`), the fine trajectory, the samples that
enter an unsafe set, and the stop when the true state (a point) is in the goal set at a
control instant.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from tqdm.auto import tqdm

from .plant import simulate_step

__all__ = ["StepController", "ClosedLoopTrace", "run_closed_loop"]


class StepController(Protocol):
    """What :func:`run_closed_loop` needs of a controller."""

    def make_step(self, x: np.ndarray) -> Any:
        """Decide the next control period at the true state ``x``; the returned record's
        ``control`` is an input, a feedback callable, or ``None`` (stop)."""
        ...

    def observe(self, x_next: np.ndarray) -> None:
        """Learn from the state reached at the end of the period."""
        ...


@dataclass(kw_only=True)
class ClosedLoopTrace:
    """What happened in :func:`run_closed_loop`.

    Attributes
    ----------
    records : list
        The controller's step records (including the one that stopped the run).
    states : ndarray (steps + 1, n)
        True states at the control instants.
    trajectory, trajectory_times : ndarray (N, n), (N,)
        The fine true trajectory.
    violations : list of (time, state, unsafe index)
        Fine samples inside an unsafe set.
    reached : bool
        The state at some control instant is in the goal set.
    stopped : bool
        The controller returned no control (``control is None``).
    """

    records: list = field(default_factory=list)
    states: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    trajectory: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    trajectory_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    violations: list = field(default_factory=list)
    reached: bool = False
    stopped: bool = False

    @property
    def steps(self) -> int:
        return len(self.states) - 1


def run_closed_loop(
    controller: StepController,
    problem: Any,
    max_steps: int,
    *,
    samples_per_step: int = 21,
    progress: bool = False,
    on_step: Callable[[int, Any, np.ndarray], None] | None = None,
) -> ClosedLoopTrace:
    """Run ``controller`` on the true plant of ``problem`` for at most ``max_steps`` periods.

    Parameters
    ----------
    controller : StepController
    problem : SafeExplorationProblem or CostAwareProblem
        ``system``, ``true_disturbance``, ``x0``, ``h``, ``goal_set``, ``unsafe_sets``.
    max_steps : int
    samples_per_step : int
        Fine trajectory samples per control period.
    progress : bool
        Show a tqdm progress bar.
    on_step : callable ``(k, record, x_next)``, optional
        Called after every period (e.g. to pay the move's cost).

    Returns
    -------
    ClosedLoopTrace
    """
    x = np.asarray(problem.x0, dtype=float).copy()
    h = float(problem.h)
    trace = ClosedLoopTrace(reached=bool(problem.goal_set.contains(x)))
    states, traj_t, traj_x = [x.copy()], [np.array([0.0])], [x[None, :]]
    unsafe = list(problem.unsafe_sets)
    bar = tqdm(total=max_steps, disable=not progress, desc=getattr(problem, "name", "run"), leave=False)
    k = 0
    while k < max_steps and not trace.reached:
        rec = controller.make_step(x)
        control = rec.control
        if control is None:  # the record of the step that stopped the run is kept
            trace.records.append(rec)
            trace.stopped = True
            break
        x_next, times, traj = simulate_step(
            problem.system, problem.true_disturbance, x, control, h, samples=samples_per_step
        )
        for ti, si in zip(times[1:], traj[1:], strict=True):
            for j, box in enumerate(unsafe):
                if box.contains(si):
                    trace.violations.append((k * h + float(ti), si.copy(), j))
                    break
        traj_t.append(k * h + times[1:])
        traj_x.append(traj[1:])
        states.append(x_next.copy())
        trace.records.append(rec)
        controller.observe(x_next)
        if on_step is not None:
            on_step(k, rec, x_next)
        x = x_next
        k += 1
        bar.update(1)
        trace.reached = bool(problem.goal_set.contains(x))
    bar.close()
    trace.states = np.array(states)
    trace.trajectory = np.vstack(traj_x)
    trace.trajectory_times = np.concatenate(traj_t)
    return trace
