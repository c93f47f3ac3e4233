"""Limit native thread pools (OpenBLAS / MKL / OpenMP) around small linear algebra.

The GP solves of verimpc are small (``t <= a few hundred``); on a busy machine with
few cores a multi-threaded OpenBLAS makes them 10-90x slower (threads spin and
compete).  :func:`single_threaded_blas` is a context manager for the closed-loop
runners and the CLI::

    from verimpc._threads import single_threaded_blas

    with single_threaded_blas():
        run_closed_loop(...)

Nothing is changed at import time; the limits apply only inside the ``with`` block
and the previous settings are restored on exit (also on exceptions).  Uses
`threadpoolctl <https://github.com/joblib/threadpoolctl>`_ (``threadpoolctl>=3.2``);
when it is not installed the context manager logs a warning and does nothing (only
speed is affected, never results).

The casadi wheel ships its own OpenBLAS (``libcasadi-tp-openblas``), which its MUMPS, and
so every Ipopt solve, calls; threadpoolctl does not know that file name, so the limits
used to miss it.  With one thread per core (the default), its idle workers then spin in
``sched_yield`` for the whole run once a factorisation woke them: on the Monte Carlo
closed loop (one process, seeds 501-506, Pessimism) the process used 5.1-6.3 s of CPU
(1.7-2.0 s of it system time) for 3.3-4.0 s of wall time, and with this module's limit
3.5-3.6 s of CPU for 3.2-3.3 s: the spinning took a second core from whatever else ran.  :func:`limit_threads` registers
a controller for it (:class:`CasadiOpenBLASController`) and loads the library first, so a
limit set before the first Ipopt solver is built applies too.  (A joblib/loky worker
already starts with ``OPENBLAS_NUM_THREADS`` set to its share of the cores, so the
campaigns' workers were not affected.)
"""

from __future__ import annotations

import contextlib
import ctypes
import glob
import logging
import os
from collections.abc import Iterator

__all__ = ["single_threaded_blas", "limit_threads", "casadi_openblas_path", "CasadiOpenBLASController"]

log = logging.getLogger("verimpc.threads")

_REGISTERED: list[bool] = []  # the controller is registered once per process
_SONAME = "libcasadi-tp-openblas.so.0"

try:
    from threadpoolctl import OpenBLASController as _OpenBLASController
except ImportError:  # pragma: no cover - threadpoolctl is a dependency
    _OpenBLASController = object


class CasadiOpenBLASController(_OpenBLASController):
    """threadpoolctl's OpenBLAS controller, for the file name of the casadi wheel's copy."""

    filename_prefixes = ("libcasadi-tp-openblas",)


def casadi_openblas_path() -> str | None:
    """The OpenBLAS library of the casadi wheel (``libcasadi-tp-openblas.so.0``, the name
    its MUMPS links against, next to casadi's own libraries), or None when there is none
    (another casadi build)."""
    try:
        import casadi
    except ImportError:  # pragma: no cover - casadi is a dependency
        return None
    folder = os.path.dirname(casadi.__file__)
    if os.path.exists(os.path.join(folder, _SONAME)):
        return os.path.join(folder, _SONAME)
    found = sorted(glob.glob(os.path.join(folder, "libcasadi-tp-openblas*.so*")))
    return found[0] if found else None


def _register_casadi_openblas() -> None:
    """Register :class:`CasadiOpenBLASController` with threadpoolctl and load the library
    (``ctypes``; the file the Ipopt plugin loads later by the same name, so it is loaded
    once)."""
    if _REGISTERED:
        return
    _REGISTERED.append(True)
    path = casadi_openblas_path()
    if path is None:
        return
    try:
        ctypes.CDLL(path)
    except OSError as err:  # pragma: no cover - a broken wheel
        log.warning("could not load %s (%s); its threads are not limited", path, err)
        return
    import threadpoolctl

    threadpoolctl.register(CasadiOpenBLASController)


@contextlib.contextmanager
def limit_threads(n: int = 1, user_api: str | None = None) -> Iterator[None]:
    """Limit native thread pools to ``n`` threads inside the ``with`` block.

    Parameters
    ----------
    n : int >= 1
        Maximum number of threads per pool.
    user_api : {None, "blas", "openmp"}
        Which pools to limit (``None``: all, as ``threadpoolctl.threadpool_limits``).
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"n must be a positive integer, got {n!r}")
    if user_api not in (None, "blas", "openmp"):
        raise ValueError(f"user_api must be None, 'blas' or 'openmp', got {user_api!r}")
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - threadpoolctl is a dependency
        log.warning("threadpoolctl is not installed; native thread pools are not limited")
        yield
        return
    if user_api in (None, "blas"):
        _register_casadi_openblas()
    with threadpool_limits(limits=n, user_api=user_api):
        yield


def single_threaded_blas() -> contextlib.AbstractContextManager[None]:
    """Context manager: every native thread pool (BLAS and OpenMP) limited to one thread
    (``threadpoolctl.threadpool_limits(1)``), restored on exit."""
    return limit_threads(1)
