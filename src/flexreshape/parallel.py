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

Inputs that many tasks share and that hold python-control systems go into a :class:`Shared`:
python-control's ``StateSpace`` does not pickle (a lambda in its ``__init__``, control 0.10.2), and
a :class:`Shared` pickles its value once, with each ``StateSpace`` reduced to its matrices, sample
time and signal names (a private dispatch table of its own pickler: nothing is registered
globally), and unpickles it once per worker process; :func:`shared_map` is :func:`map_tasks` with
such inputs. :func:`chain_tasks` (:func:`shared_chain`) runs two-step tasks whose second steps
start as soon as their first steps end; a :class:`TaskStream` takes tasks while earlier ones run
and hands their results back as they finish (tasks whose inputs are other tasks' results, in one
queue that keeps every worker busy).
"""

from __future__ import annotations

import functools
import hashlib
import heapq
import io
import os
import pickle
from collections import OrderedDict
from contextlib import contextmanager

__all__ = ["SCHEDULER_ENV", "WORKERS_ENV", "Shared", "TaskStream", "chain_tasks", "keep_pool", "local_pool", "map_tasks",
           "shared_call", "shared_chain", "shared_map", "usable_cores"]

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
    _check_executor(executor)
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


def _check_executor(executor) -> None:
    if not callable(getattr(executor, "submit", None)):
        raise TypeError(
            "executor must be None, a concurrent.futures Executor or a dask.distributed Client "
            f"(an object with submit), got {type(executor).__name__}"
        )


def chain_tasks(first, then, items, executor=None) -> list:
    """``[then(item, first(item)) for item in items]``, each ``then`` started as soon as its
    ``first`` has finished (two-step tasks of unequal lengths keep every worker busy).

    Parameters and errors as :func:`map_tasks` (``first``'s results travel to ``then``: they must
    pickle). On a dask ``Client`` the second step is submitted with the first's future as its
    argument (the scheduler starts it when the first ends, on the worker that holds the result);
    on a ``concurrent.futures`` Executor it is submitted here as each first step completes.
    """
    import concurrent.futures as cf

    items = list(items)
    if executor is None:
        return [then(item, first(item)) for item in items]
    _check_executor(executor)
    if callable(getattr(executor, "gather", None)):
        firsts = [executor.submit(first, item, pure=False) for item in items]
        seconds = [executor.submit(then, item, f, pure=False)
                   for item, f in zip(items, firsts, strict=True)]
        return list(executor.gather(seconds))
    firsts = {executor.submit(first, item): k for k, item in enumerate(items)}
    seconds = {}
    for f in cf.as_completed(firsts):
        k = firsts[f]
        seconds[k] = executor.submit(then, items[k], f.result())
    return [seconds[k].result() for k in range(len(items))]


class TaskStream:
    """Tasks handed to an executor while earlier ones run, their results taken as they finish.

    ``stream.submit(key, func, *args, priority=p)`` queues ``func(*args)`` (the arguments pickled
    as a :class:`Shared` value is, python-control systems included; ``func`` as made by
    :func:`shared_call` for inputs that many tasks read); iterating over :meth:`finished` yields
    ``(key, result)`` for every task, also those submitted during the iteration: the consumer
    submits the tasks that need a result as soon as it is in, so the steps of a computation share
    one queue and no worker waits for a step to end everywhere. A process pool gets one task
    more than it has workers at a time, the queued task of highest ``priority`` first (then the
    earliest submitted): a long task that becomes ready late still starts early. A dask
    ``Client`` gets every task at once, with its ``priority``. Without an executor each task runs
    at its ``submit``, here, and the results come in submission order.

    Every task is a pure function of its arguments, so the results do not depend on the executor
    or on the order in which they finish; a consumer must not let that order reach its results.

    Parameters
    ----------
    executor : None, concurrent.futures.Executor or dask.distributed.Client, optional
        As :func:`map_tasks`'s (a ``Client`` is recognised by its ``gather`` method).

    Raises
    ------
    TypeError
        If ``executor`` has no ``submit`` method.
    """

    def __init__(self, executor=None):
        if executor is not None:
            _check_executor(executor)
        self._ex = executor
        self._dask = executor is not None and callable(getattr(executor, "gather", None))
        workers = getattr(executor, "_max_workers", None)
        self._limit = (int(workers) if isinstance(workers, int) and workers > 0 else usable_cores()) + 1
        self._ready: list = []          # (key, result) run here, not yet yielded
        self._queued: list = []         # heap of (-priority, submission number, key, func, args)
        self._running: dict = {}        # future -> (submission number, key)
        self._count = 0

    def submit(self, key, func, *args, priority: float = 0) -> None:
        """Queue ``func(*args)`` under ``key`` (any label); higher ``priority`` starts first."""
        self._count += 1
        if self._ex is None:
            self._ready.append((key, func(*args)))
        elif self._dask:
            fut = self._ex.submit(_Unpacking(func), _Args(args), pure=False, priority=priority)
            self._running[fut] = (self._count, key)
        else:
            heapq.heappush(self._queued, (-float(priority), self._count, key, func, args))
            self._start()

    def _start(self):
        while self._queued and len(self._running) < self._limit:
            _, n, key, func, args = heapq.heappop(self._queued)
            self._running[self._ex.submit(_Unpacking(func), _Args(args))] = (n, key)

    def finished(self):
        """``(key, result)`` of every task, as they finish; a failed task's exception is raised
        here (the tasks still queued are dropped; the running ones are the executor's, e.g.
        :func:`local_pool`'s exit cancels them)."""
        while self._ready or self._running:
            if self._ready:
                yield self._ready.pop(0)
                continue
            done = self._wait()
            fut = min(done, key=lambda f: self._running[f][0])
            _, key = self._running.pop(fut)
            try:
                value = fut.result()
            except BaseException:
                self._queued.clear()
                raise
            self._start()
            yield key, value

    def _wait(self):
        if self._dask:
            from dask.distributed import wait

            return wait(list(self._running), return_when="FIRST_COMPLETED").done
        import concurrent.futures as cf

        return cf.wait(list(self._running), return_when=cf.FIRST_COMPLETED).done


def _statespace(A, B, C, D, dt, inputs, outputs, states, name):
    import control

    return control.StateSpace(A, B, C, D, dt, inputs=inputs, outputs=outputs, states=states,
                              name=name)


def _reduce_statespace(S):
    return _statespace, (S.A, S.B, S.C, S.D, S.dt, list(S.input_labels), list(S.output_labels),
                         list(S.state_labels), S.name)


# values of Shared already unpickled in this process (a worker keeps the last few)
_UNPICKLED: OrderedDict = OrderedDict()
_KEEP = 4


class Shared:
    """A value that many tasks read, pickled once: ``Shared(inputs)`` in the items, ``.value`` in
    the task.

    The value is pickled when the holder is first pickled (not at all when the tasks run here),
    with every python-control ``StateSpace`` in it reduced to ``(A, B, C, D, dt)`` and its input,
    output and state names and rebuilt from them (the same matrices, bit for bit); other objects
    pickle as usual. In a worker the bytes are unpickled at the first ``.value`` and kept (the
    last four values, by the SHA-256 of their bytes), so the tasks of one map pay it once per
    process. The value should be read, not changed, in the tasks.

    Parameters
    ----------
    value : object
        Anything picklable once its ``StateSpace`` objects are reduced (no lambdas or open files:
        e.g. a progress callback must be left out).
    """

    def __init__(self, value):
        self._value = value
        self._blob = None
        self._key = None

    @property
    def value(self):
        """The value (here: the object given; in a worker: its unpickled copy)."""
        if self._value is not _MISSING:
            return self._value
        got = _UNPICKLED.get(self._key, _MISSING)
        if got is _MISSING:
            got = pickle.loads(self._blob)
            _UNPICKLED[self._key] = got
            while len(_UNPICKLED) > _KEEP:
                _UNPICKLED.popitem(last=False)
        else:
            _UNPICKLED.move_to_end(self._key)
        self._value = got
        return got

    @property
    def nbytes(self) -> int:
        """Size of the pickled value (bytes), pickling it now if needed."""
        return len(self._pickled())

    def _pickled(self) -> bytes:
        if self._blob is None:
            self._blob = _dumps(self._value)
            self._key = hashlib.sha256(self._blob).hexdigest()
        return self._blob

    def __getstate__(self):
        return {"blob": self._pickled(), "key": self._key}

    def __setstate__(self, state):
        self._blob, self._key, self._value = state["blob"], state["key"], _MISSING


_MISSING = object()


def _dumps(value) -> bytes:
    """``pickle.dumps(value)`` with every python-control ``StateSpace`` reduced to its data."""
    import control

    buf = io.BytesIO()
    pickler = pickle.Pickler(buf, protocol=pickle.HIGHEST_PROTOCOL)
    pickler.dispatch_table = {control.StateSpace: _reduce_statespace}
    pickler.dump(value)
    return buf.getvalue()


class _Args:
    """A task's own arguments, pickled as :class:`Shared` pickles (``StateSpace`` reduced) but
    not kept in the worker after the task."""

    def __init__(self, args):
        self.args = args

    def __getstate__(self):
        return {"blob": _dumps(self.args)}

    def __setstate__(self, state):
        self.args = pickle.loads(state["blob"])


class _Unpacking:
    """``func(*packed.args)``: the task that a :class:`TaskStream` hands to an executor."""

    def __init__(self, func):
        self.func = func

    def __call__(self, packed: _Args):
        return self.func(*packed.args)


def shared_map(func, items, inputs: dict, executor=None, on_result=None) -> list:
    """``[func(inputs, item) for item in items]``, run where ``executor`` says.

    Parameters
    ----------
    func : callable
        A module-level function of the shared inputs and one item.
    items : iterable
        Picklable task items.
    inputs : dict
        The shared inputs; with an executor they travel in one :class:`Shared`
        (``StateSpace`` objects may be among them, callables defined in a function may not).
    executor : None, concurrent.futures.Executor or dask.distributed.Client, optional
        As :func:`map_tasks`; None (or a single item) runs the tasks here, on ``inputs``
        themselves.
    on_result : callable(index, result), optional
        As :func:`map_tasks`'s (here, in item order).

    Returns
    -------
    list
        In the order of ``items``.

    Raises
    ------
    TypeError
        An ``executor`` without ``submit``.
    """
    items = list(items)
    if executor is None or len(items) <= 1:
        return map_tasks(functools.partial(func, inputs), items, None, on_result=on_result)
    return map_tasks(_Call(func, Shared(inputs)), items, executor, on_result=on_result)


def shared_chain(first, then, items, inputs: dict, executor=None) -> list:
    """``[then(inputs, item, first(inputs, item)) for item in items]``, each ``then`` started as
    soon as its ``first`` has finished (:func:`chain_tasks`), so that two-step tasks of unequal
    lengths keep every worker busy.

    Parameters and errors as :func:`shared_map`; ``first``'s results must pickle.
    """
    items = list(items)
    if executor is None:
        return [then(inputs, item, first(inputs, item)) for item in items]
    held = Shared(inputs)
    return chain_tasks(_Call(first, held), _Call(then, held), items, executor)


def shared_call(func, inputs: dict, executor=None):
    """``lambda *args: func(inputs, *args)`` as a task for ``executor`` (e.g. a
    :class:`TaskStream`'s): with an executor, ``inputs`` travel in one :class:`Shared` (pickled
    once for all the tasks made from this call, unpickled once per worker); without one, the
    inputs themselves."""
    if executor is None:
        return functools.partial(func, inputs)
    return _Call(func, Shared(inputs))


class _Call:
    """``func(shared.value, *args)``: a picklable task of :func:`shared_map` (``func`` is pickled
    by reference, the shared inputs once per map)."""

    def __init__(self, func, shared: Shared):
        self.func, self.shared = func, shared

    def __call__(self, *args):
        return self.func(self.shared.value, *args)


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
    kept = _KEPT[-1] if _KEPT else None
    if kept is not None and kept[0] == n:
        if kept[1] is None:
            kept[1] = _spawn_pool(n)
        try:
            yield kept[1]
        except BaseException:
            # the queued tasks of a failed block go; the next block starts a fresh pool
            kept[1].shutdown(wait=True, cancel_futures=True)
            kept[1] = None
            raise
        return
    ex = _spawn_pool(n)
    try:
        yield ex
    finally:
        ex.shutdown(wait=True, cancel_futures=True)


def _import_modules(names):
    import importlib

    for name in names:
        importlib.import_module(name)


def _spawn_pool(n):
    import concurrent.futures as cf
    import multiprocessing

    return cf.ProcessPoolExecutor(max_workers=n, mp_context=multiprocessing.get_context("spawn"))


# open keep_pool blocks: [number of workers, pool or None until first used]
_KEPT: list = []


@contextmanager
def keep_pool(preload=()):
    """Within this block, :func:`local_pool` calls with the default number of workers share one
    process pool, shut down at the end of the block (the stages of one ``reproduce`` run: the
    workers start and import once). A block of ``local_pool`` that ends with an exception shuts
    the pool down (cancelling its queued tasks) and the next one starts a new pool. Nothing
    changes with a scheduler (``FLEXRESHAPE_SCHEDULER``), with one worker, or for an explicit
    ``n_workers`` other than the default.

    Parameters
    ----------
    preload : sequence of str
        Modules the workers import at once, in the background (while the first steps of the run
        need no pool); without it the pool starts at the first ``local_pool``.

    Raises
    ------
    ValueError
        If ``FLEXRESHAPE_WORKERS`` is invalid.
    """
    slot = [usable_cores(), None]
    if preload and slot[0] > 1 and not os.environ.get(SCHEDULER_ENV, "").strip():
        slot[1] = _spawn_pool(slot[0])
        for _ in range(slot[0]):
            slot[1].submit(_import_modules, tuple(preload))
    _KEPT.append(slot)
    try:
        yield
    finally:
        _KEPT.pop()
        if slot[1] is not None:
            slot[1].shutdown(wait=True, cancel_futures=True)
