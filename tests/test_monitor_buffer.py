"""The iteration monitor's two entry points: Ipopt calls :meth:`IterationMonitor.eval_buffer`
(raw buffers), a direct call goes through :meth:`IterationMonitor.eval` (DMs); both make the
same decisions on the same iterates."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from verimpc.mpc.solvers import IterationMonitor


def _nlp():
    """A constrained Rosenbrock problem: about 20 Ipopt iterations from (-1.2, 1)."""
    x = ca.SX.sym("x", 2)
    return {"x": x, "f": (1 - x[0]) ** 2 + 100 * (x[1] - x[0] ** 2) ** 2, "g": x[0] ** 2 + x[1] ** 2}


def _monitor(cls, name, patience=3):
    mon = cls(name, 2, 1, patience=patience, rel_tol=1e-3, feas_tol=1e-6)
    mon.bounds = (np.full(2, -5.0), np.full(2, 5.0), np.array([-np.inf]), np.array([1.5]))
    return mon


class _DMOnly(IterationMonitor):
    """The monitor as it was: Ipopt's callback through DM arguments."""

    def has_eval_buffer(self) -> bool:
        return False


class _BufferOnly(IterationMonitor):
    """A monitor whose DM entry point must not be used."""

    def eval(self, arg):
        raise AssertionError("Ipopt should call eval_buffer")


def _solve(mon, **opts):
    solver = ca.nlpsol(
        f"s_{mon.name()}",
        "ipopt",
        _nlp(),
        {
            "iteration_callback": mon,
            "iteration_callback_ignore_errors": False,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "print_time": False,
            **opts,
        },
    )
    mon.reset()
    sol = solver(x0=[-1.2, 1.0], lbx=-5, ubx=5, ubg=1.5)
    return solver.stats(), np.array(sol["x"]).ravel()


@pytest.mark.parametrize("judge_every", [1, 4])
def test_ipopt_calls_the_buffer_entry_point_with_the_same_decisions_as_the_dm_one(judge_every):
    """Inside Ipopt the buffer entry point is used (the DM one raises here), and it sees the
    same iterates and makes the same decisions as the DM entry point of before: the same
    iterations, best feasible point and stagnation stop, bit for bit."""
    runs = {}
    for cls in (_BufferOnly, _DMOnly):
        mon = _monitor(cls, f"mon{cls.__name__.strip('_')}_{judge_every}")
        mon.judge_every = judge_every
        seen = []
        mon.check = lambda x, _seen=seen: (_seen.append(x.copy()), (0.0, float(np.sum((x - 1.0) ** 2)), x))[1]
        stats, x = _solve(mon)
        runs[cls] = (stats["return_status"], stats["iter_count"], mon.iterations, mon.stopped, mon.stop_call, seen)
        runs[cls] += (None if mon.best_x is None else mon.best_x.tobytes(), x.tobytes())
    a, b = runs[_BufferOnly], runs[_DMOnly]
    assert a[0] == b[0] == "User_Requested_Stop"  # (the stagnation stop, patience 3)
    assert a[1:5] == b[1:5] and a[2] > 3
    assert len(a[5]) == len(b[5]) and all(np.array_equal(u, v) for u, v in zip(a[5], b[5], strict=True))
    assert a[6:] == b[6:]


def test_the_buffer_entry_point_writes_the_stop_flag_and_keeps_its_own_copy_of_x():
    """``eval_buffer`` on plain buffers: 0 until the deadline passes, then 1; the kept
    iterates are copies (the solver reuses its buffers)."""
    mon = _monitor(IterationMonitor, "buffers", patience=50)
    mon.judge_every = 10
    x, f, g, ret = np.array([0.5, 0.5]), np.array([2.0]), np.array([0.5]), np.zeros(1)
    empty = np.zeros(0)
    assert mon.eval_buffer([memoryview(x), memoryview(f), memoryview(g), empty, empty, empty], [memoryview(ret)]) == 0
    assert ret[0] == 0.0
    x[:] = 9.0  # the solver overwrites its buffer
    mon.deadline = 0.0
    mon.eval_buffer([memoryview(np.array([0.1, 0.1])), memoryview(f), memoryview(g), empty, empty, empty], [ret])
    assert ret[0] == 1.0 and mon.timed_out and mon.stop_call == 2
    assert np.array_equal(mon.best_x, [0.5, 0.5])  # the first iterate, not the overwritten buffer


def test_the_dm_entry_point_agrees_with_the_buffer_one_on_a_sequence_of_iterates():
    """Fed the same iterates, the two entry points return the same flags and end in the same
    state (best point, stop call, acceptance)."""
    rng = np.random.default_rng(3)
    pts = rng.uniform(-2, 2, size=(30, 2))
    objs = rng.uniform(0, 5, size=30)
    accepted_at = tuple(pts[12])
    ends = []
    for entry in ("dm", "buffer"):
        mon = _monitor(IterationMonitor, f"seq_{entry}", patience=6)
        mon.judge_every = 3
        mon.accept_every = 4
        mon.accept = lambda p: tuple(p) == accepted_at
        flags = []
        for p, f in zip(pts, objs, strict=True):
            g = np.array([float(p @ p)])
            if entry == "dm":
                flags.append(int(mon.eval([ca.DM(p), ca.DM(f), ca.DM(g), ca.DM(2, 1), ca.DM(1, 1), ca.DM(0, 1)])[0]))
            else:
                ret = np.zeros(1)
                z = np.zeros(0)
                mon.eval_buffer([memoryview(p.copy()), memoryview(np.array([f])), memoryview(g), z, z, z], [ret])
                flags.append(int(ret[0]))
            if flags[-1]:
                break
        best = None if mon.best_x is None else tuple(mon.best_x)
        ends.append((flags, mon.stopped, mon.accepted, mon.stop_call, best))
    assert ends[0] == ends[1]
    assert ends[0][1]  # (the sequence does stop: the comparison is not vacuous)
