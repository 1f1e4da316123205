"""Independent tasks on one core, a local process pool or a dask cluster: :func:`map_tasks`.

One function decides where the independent pieces of an analysis run (frequency chunks of a mu
stack, for example). The executor is chosen by the caller and changes nothing but where the work
runs: each task is a pure function of its item (random seeds travel inside the items), so the
results are the same, bit for bit, serially, in a ``concurrent.futures.ProcessPoolExecutor`` and on
a ``dask.distributed`` cluster (``tests/test_parallel.py``).

Tasks are shipped by pickling (cloudpickle on dask): ``func`` must be importable on the workers
(a module-level function of an installed package) and the items and results picklable. Within a
task the BLAS is single-threaded (:mod:`flexreshape.threads`), so a worker process per core is the
intended layout (``LocalCluster(n_workers=cores, threads_per_worker=1)``).
"""

from __future__ import annotations

import os
from contextlib import contextmanager

__all__ = ["SCHEDULER_ENV", "WORKERS_ENV", "local_pool", "map_tasks", "usable_cores"]

#: Environment variable: number of worker processes of :func:`local_pool` (default: usable cores).
WORKERS_ENV = "FLEXRESHAPE_WORKERS"
#: Environment variable: address of a dask.distributed scheduler (``tcp://host:8786``); when set,
#: :func:`local_pool` hands the tasks to that cluster (the command line's ``--scheduler``).
SCHEDULER_ENV = "FLEXRESHAPE_SCHEDULER"


def map_tasks(func, items, executor=None, on_result=None):
    """``[func(item) for item in items]``, run where ``executor`` says, results in item order.

    Parameters
    ----------
    func : callable
        Function of one item; must be picklable (module level) for process or cluster executors.
    items : iterable
        The tasks' inputs.
    executor : None, concurrent.futures.Executor or dask.distributed.Client, optional
        None runs the tasks here, one after the other. An object with ``submit`` and ``gather``
        (a dask ``Client``, duck-typed; dask need not be importable here) gets one ``submit`` per
        item (``pure=False``: nothing is deduplicated or cached) and one ``gather``. Any other object
        with ``submit`` (a ``concurrent.futures`` Executor) gets one ``submit`` per item, and the
        results are collected with ``Future.result()``.
    on_result : callable(index, result), optional
        Called in item order as soon as each result (and those before it) is in: for progress
        reports while the later tasks still run. It runs here, not on the workers.

    Returns
    -------
    list
        ``func(item)`` for each item, in the order of ``items``.

    Raises
    ------
    TypeError
        If ``executor`` has no ``submit`` method.
    Exception
        The first failing task's exception is re-raised (by the executor's own mechanism).
    """
    items = list(items)
    if on_result is not None and not callable(on_result):
        raise TypeError(f"on_result must be callable or None, got {type(on_result).__name__}")
    if executor is None:
        out = []
        for i, item in enumerate(items):
            out.append(func(item))
            if on_result is not None:
                on_result(i, out[-1])
        return out
    if not callable(getattr(executor, "submit", None)):
        raise TypeError(
            "executor must be None, a concurrent.futures Executor or a dask.distributed Client "
            f"(an object with submit), got {type(executor).__name__}"
        )
    if callable(getattr(executor, "gather", None)):
        futures = [executor.submit(func, item, pure=False) for item in items]
        if on_result is None:
            return list(executor.gather(futures))
    else:
        futures = [executor.submit(func, item) for item in items]
    out = []
    for i, f in enumerate(futures):
        out.append(f.result())
        if on_result is not None:
            on_result(i, out[-1])
    return out


def usable_cores() -> int:
    """Worker processes for :func:`local_pool`: ``FLEXRESHAPE_WORKERS`` if set, else the cores
    this process may run on (``os.sched_getaffinity``, else ``os.cpu_count()``).

    Raises
    ------
    ValueError
        If ``FLEXRESHAPE_WORKERS`` is set but is not an integer >= 1.
    """
    env = os.environ.get(WORKERS_ENV, "").strip()
    if env:
        try:
            n = int(env)
        except ValueError:
            n = 0
        if n < 1:
            raise ValueError(f"{WORKERS_ENV} must be an integer >= 1, got {env!r}")
        return n
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


@contextmanager
def local_pool(n_workers=None):
    """A ``concurrent.futures.ProcessPoolExecutor`` of ``n_workers`` processes, or None for one.

    For :func:`map_tasks`: ``with local_pool() as ex: map_tasks(f, items, ex)``. When
    ``FLEXRESHAPE_SCHEDULER`` names a dask.distributed scheduler, it yields a ``Client`` of that
    cluster instead (and ``n_workers`` is the cluster's business). With one worker
    (or one usable core) the tasks run serially here, without a pool; the results are the same
    either way. On exit (also on an exception or Ctrl-C) queued tasks are cancelled.

    The workers are started with ``spawn`` (a fresh interpreter each, which imports what the tasks
    need once): a forked copy of a process that runs other threads can deadlock. They inherit
    the environment, so the BLAS thread settings of the caller's environment hold there too. As
    everywhere with ``spawn``, a script that uses the pool must keep its top-level work under
    ``if __name__ == "__main__":`` (each worker imports the main script); the command line and
    ``python -m flexreshape`` do.

    Parameters
    ----------
    n_workers : int, optional
        Default :func:`usable_cores`.

    Raises
    ------
    ValueError
        If n_workers is not an integer >= 1 (or ``FLEXRESHAPE_WORKERS`` is invalid).
    """
    address = os.environ.get(SCHEDULER_ENV, "").strip()
    if address:
        try:
            from dask.distributed import Client
        except ImportError as exc:
            raise ImportError(f"{SCHEDULER_ENV} (--scheduler) is set to {address!r}, but dask.distributed "
                              "is not installed: pip install 'flexreshape[dask]'") from exc
        try:
            client = Client(address, timeout="30s", set_as_default=False)
        except OSError as exc:
            raise OSError(f"{SCHEDULER_ENV} (--scheduler): no dask scheduler answers at {address!r} "
                          f"({exc})") from exc
        try:
            yield client
        finally:
            client.close()
        return
    n = usable_cores() if n_workers is None else n_workers
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"local_pool: n_workers must be an integer >= 1, got {n_workers!r}")
    if n == 1:
        yield None
        return
    import concurrent.futures as cf
    import multiprocessing

    ex = cf.ProcessPoolExecutor(max_workers=n, mp_context=multiprocessing.get_context("spawn"))
    try:
        yield ex
    finally:
        ex.shutdown(wait=True, cancel_futures=True)
