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
`threadpoolctl <https://github.com/joblib/threadpoolctl>`_ (``threadpoolctl>=3.1``);
when it is not installed the context manager logs a warning and does nothing (only
speed is affected, never results).
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Iterator

__all__ = ["single_threaded_blas", "limit_threads"]

log = logging.getLogger("verimpc.threads")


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
    with threadpool_limits(limits=n, user_api=user_api):
        yield


def single_threaded_blas() -> contextlib.AbstractContextManager[None]:
    """Context manager: every native thread pool (BLAS and OpenMP) limited to one thread
    (``threadpoolctl.threadpool_limits(1)``), restored on exit."""
    return limit_threads(1)
