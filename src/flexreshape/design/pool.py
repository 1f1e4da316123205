"""Worker processes for the independent tasks of the design stage: :func:`forked_map`.

The design's independent pieces (the robust phase's per-alpha mu analyses, the full-order levels
per plant, the 21-alpha limit sweep) share large inputs: the uncertain plant, the reference model,
the weights and the controller. python-control's ``StateSpace`` does not pickle, so the inputs
travel by ``fork``: they are placed in this module's table before the pool starts, and the forked
workers inherit them. Only the task items (floats, indices) and the results go through pickling.

Each task is a pure function of the shared inputs and its item and runs the same arithmetic in a
worker as in the parent (same libraries, one BLAS thread under ``OPENBLAS_NUM_THREADS=1``), so the
results are the same, bit for bit, with any number of workers (``tests/design/test_pool.py``).
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
import os
import signal
from contextlib import contextmanager

from flexreshape.parallel import map_tasks

__all__ = ["default_workers", "forked_chain", "forked_map", "shared"]

_SHARED: dict = {}


def default_workers() -> int:
    """Processes the design stage uses for independent tasks: the cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def shared(key: str):
    """The input ``key`` that :func:`forked_map` placed for its tasks."""
    return _SHARED[key]


def forked_map(func, items, inputs: dict, workers: int | None = None) -> list:
    """``[func(item) for item in items]`` with ``inputs`` readable through :func:`shared`.

    Parameters
    ----------
    func : callable
        A module-level function of one item (it reads the large inputs with :func:`shared`).
    items : iterable
        Picklable task items.
    inputs : dict
        The shared inputs (need not pickle: the workers inherit them by ``fork``).
    workers : int, optional
        Most processes (default :func:`default_workers`); 1, a single item or a platform without
        ``fork`` runs the tasks here, one after the other.

    Returns
    -------
    list
        In the order of ``items``.

    Raises
    ------
    ValueError
        If ``workers`` is not a positive integer.
    """
    items = list(items)
    n = default_workers() if workers is None else workers
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"forked_map: workers must be a positive integer, got {workers!r}")
    with _forked_pool(inputs, min(n, len(items))) as ex:
        return map_tasks(func, items, ex)


def forked_chain(first, then, items, inputs: dict, workers: int | None = None) -> list:
    """``[then(item, first(item)) for item in items]``, each ``then`` started as soon as its
    ``first`` has finished (so that two-step tasks of unequal lengths keep every process busy).

    Parameters and errors as :func:`forked_map`; ``first``'s results must pickle.
    """
    items = list(items)
    n = default_workers() if workers is None else workers
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"forked_chain: workers must be a positive integer, got {workers!r}")
    with _forked_pool(inputs, min(n, 2 * len(items))) as ex:
        if ex is None:
            return [then(item, first(item)) for item in items]
        firsts = {ex.submit(first, item): k for k, item in enumerate(items)}
        seconds = {}
        for f in cf.as_completed(firsts):
            k = firsts[f]
            seconds[k] = ex.submit(then, items[k], f.result())
        return [seconds[k].result() for k in range(len(items))]


@contextmanager
def _forked_pool(inputs: dict, n: int):
    """``inputs`` readable through :func:`shared` for the block, and a fork pool of ``n`` processes
    (None for one process or where ``fork`` is missing). On Ctrl-C or a failed task the tasks not
    started are dropped, not waited for."""
    saved = dict(_SHARED)
    _SHARED.update(inputs)
    try:
        if n <= 1 or "fork" not in mp.get_all_start_methods():
            yield None
            return
        ex = cf.ProcessPoolExecutor(max_workers=n, mp_context=mp.get_context("fork"),
                                    initializer=_ignore_sigint)
        try:
            yield ex
        except BaseException:
            ex.shutdown(wait=False, cancel_futures=True)
            raise
        ex.shutdown()
    finally:
        _SHARED.clear()
        _SHARED.update(saved)


def _ignore_sigint() -> None:
    # Ctrl-C is the parent's to handle (it drops the pool); a worker finishes its task and exits
    signal.signal(signal.SIGINT, signal.SIG_IGN)
