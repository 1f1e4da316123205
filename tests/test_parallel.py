"""flexreshape.parallel.map_tasks: the same results, in item order, serially, in a process pool and
on a dask.distributed cluster; mu_bounds over frequency chunks through each of them."""

import concurrent.futures as cf
import operator

import numpy as np
import pytest

from flexreshape.analysis import mu_bounds
from flexreshape.parallel import WORKERS_ENV, local_pool, map_tasks, usable_cores

BLK = [[-2, 0], [-2, 0], [1, 0], [1, 0]]


def _stack(n=12, seed=4):
    """A smooth M(j w) family on BLK (one lightly damped mode and a direct term), 6x6."""
    rng = np.random.default_rng(seed)
    b, c, d = rng.standard_normal((6, 1)), rng.standard_normal((1, 6)), rng.standard_normal((6, 6))
    w = np.linspace(0.8, 1.2, n)
    g = 1.0 / (1.0 - w**2 + 0.04j * w)
    return 0.4 * (g[:, None, None] * (b @ c) + 0.3 * d)


def _fields(r):
    return [r.upper, r.lower, r.delta, r.D, r.G, r.Dr, r.certificate]


def _assert_identical(a, b):
    for x, y in zip(_fields(a), _fields(b), strict=True):
        assert np.array_equal(x, y)


@pytest.fixture(scope="module")
def stack():
    return _stack()


@pytest.fixture(scope="module")
def serial(stack):
    return mu_bounds(stack, BLK, maxiter=60, chunk_size=4)


@pytest.fixture(scope="module")
def pool():
    with cf.ProcessPoolExecutor(max_workers=2) as ex:
        yield ex


@pytest.fixture(scope="module")
def dask_client():
    distributed = pytest.importorskip(
        "distributed", reason="dask.distributed is not installed (pip install 'flexreshape[dask]')"
    )
    cluster = distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    )
    client = distributed.Client(cluster)
    yield client
    client.close()
    cluster.close()


def test_map_tasks_serial_keeps_item_order():
    assert map_tasks(operator.neg, [3, 1, 2]) == [-3, -1, -2]


def test_map_tasks_process_pool_keeps_item_order(pool):
    assert map_tasks(operator.neg, range(20), pool) == [-k for k in range(20)]


def test_map_tasks_refuses_an_object_without_submit():
    with pytest.raises(TypeError, match="executor must be None"):
        map_tasks(operator.neg, [1], executor=object())


def test_map_tasks_reraises_a_task_error(pool):
    with pytest.raises(ZeroDivisionError):
        map_tasks(_divide_by_zero, [1, 2], pool)


def _divide_by_zero(x):
    return x / 0


def test_chunked_stack_is_certified_and_chunk_starts_are_cold(stack, serial):
    assert serial.upper.shape == (stack.shape[0],)
    assert np.all(serial.certificate <= 1e-9)
    assert np.all(serial.lower <= serial.upper)
    # the second chunk alone, with the seed that chunk gets, reproduces the chunked stack's values there
    alone = mu_bounds(
        stack[4:8], BLK, maxiter=60, chunk_size=4, seed=np.random.SeedSequence(0).spawn(2)[0]
    )
    np.testing.assert_array_equal(alone.upper, serial.upper[4:8])


def test_mu_bounds_in_a_process_pool_equals_serial(stack, serial, pool):
    _assert_identical(mu_bounds(stack, BLK, maxiter=60, chunk_size=4, executor=pool), serial)


def test_mu_bounds_on_a_dask_cluster_equals_serial_and_pool(stack, serial, pool, dask_client):
    on_dask = mu_bounds(stack, BLK, maxiter=60, chunk_size=4, executor=dask_client)
    _assert_identical(on_dask, serial)
    _assert_identical(on_dask, mu_bounds(stack, BLK, maxiter=60, chunk_size=4, executor=pool))


def test_map_tasks_on_dask_keeps_item_order(dask_client):
    assert map_tasks(operator.neg, range(20), dask_client) == [-k for k in range(20)]


@pytest.mark.extended  # make test-all: the same pool path is covered by a cheaper test here
def test_generator_seed_gives_the_same_chunks_everywhere(stack, pool):
    a = mu_bounds(stack, BLK, maxiter=60, chunk_size=4, seed=np.random.default_rng(5))
    b = mu_bounds(
        stack, BLK, maxiter=60, chunk_size=4, seed=np.random.default_rng(5), executor=pool
    )
    _assert_identical(a, b)


@pytest.mark.parametrize("where", ["serial", "pool"])
def test_on_result_sees_every_result_once_in_item_order(where, pool):
    seen = []
    out = map_tasks(operator.neg, range(7), None if where == "serial" else pool,
                    on_result=lambda i, r: seen.append((i, r)))
    assert seen == list(enumerate(out)) and out == [-k for k in range(7)]


def test_on_result_must_be_callable():
    with pytest.raises(TypeError, match="on_result must be callable"):
        map_tasks(operator.neg, [1], on_result=3)


@pytest.mark.extended  # make test-all / make falsify; make test keeps a cheaper test of the same path
def test_local_pool_with_one_worker_runs_here_and_with_two_gives_the_same_results(stack, serial):
    with local_pool(1) as ex:
        assert ex is None
    with local_pool(2) as ex:
        _assert_identical(mu_bounds(stack, BLK, maxiter=60, chunk_size=4, executor=ex), serial)


def test_local_pool_refuses_a_bad_worker_count(monkeypatch):
    for bad in (0, 1.5, True):
        with pytest.raises(ValueError, match="n_workers must be an integer"):
            with local_pool(bad):
                pass
    monkeypatch.setenv(WORKERS_ENV, "two")
    with pytest.raises(ValueError, match=WORKERS_ENV):
        usable_cores()
    monkeypatch.setenv(WORKERS_ENV, "3")
    assert usable_cores() == 3


def test_local_pool_hands_the_tasks_to_the_scheduler_named_by_the_environment(stack, serial, dask_client,
                                                                              monkeypatch):
    from flexreshape.parallel import SCHEDULER_ENV, local_pool

    monkeypatch.setenv(SCHEDULER_ENV, dask_client.scheduler.address)
    with local_pool() as ex:
        assert callable(getattr(ex, "gather", None))  # a dask Client, not a local process pool
        on_cluster = mu_bounds(stack, BLK, maxiter=60, chunk_size=4, executor=ex)
    _assert_identical(on_cluster, serial)


def test_the_cli_refuses_a_scheduler_that_does_not_answer_before_running_anything(tmp_path, capsys, monkeypatch):
    pytest.importorskip("distributed", reason="dask.distributed is not installed")
    from flexreshape import cli

    monkeypatch.setattr(cli, "SCHEDULER_TIMEOUT_S", 2)
    out = tmp_path / "run"
    rc = cli.main(["analyze", "--out", str(out), "--scheduler", "tcp://127.0.0.1:9"])
    err = capsys.readouterr().err
    assert rc == 1 and "--scheduler" in err and "127.0.0.1:9" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def _gain_task(inputs, sys, k):
    # a StateSpace in the shared inputs and one in the task's own arguments
    return float(inputs["scale"].D[0, 0] * sys.D[0, 0] * k)


def _stream_run(executor):
    """Tasks submitted while earlier results come in: each result k > 0 asks for task 10 k."""
    import control

    from flexreshape.parallel import TaskStream, shared_call

    stream = TaskStream(executor)
    task = shared_call(_gain_task, {"scale": control.ss([], [], [], [[2.0]])}, executor)
    for k in range(4):
        stream.submit(("first", k), task, control.ss([], [], [], [[3.0]]), k)
    got = {}
    for key, value in stream.finished():
        got[key] = value
        if key[0] == "first" and key[1] > 0:
            stream.submit(("then", key[1]), task, control.ss([], [], [], [[1.0]]), 10 * key[1])
    return got


@pytest.mark.parametrize("where", ["serial", "pool", "dask"])
def test_task_stream_runs_tasks_submitted_while_iterating_and_gives_the_serial_results(where, pool, request):
    executor = {"serial": None, "pool": pool}[where] if where != "dask" else request.getfixturevalue("dask_client")
    got = _stream_run(executor)
    expected = {**{("first", k): 6.0 * k for k in range(4)}, **{("then", k): 20.0 * k for k in (1, 2, 3)}}
    assert got == expected


def test_task_stream_yields_in_submission_order_here_and_reraises_a_task_error(pool):
    from flexreshape.parallel import TaskStream

    stream = TaskStream(None)
    for k in (3, 1, 2):
        stream.submit(k, operator.neg, k)
    assert [key for key, _ in stream.finished()] == [3, 1, 2]
    stream = TaskStream(pool)
    stream.submit("bad", _divide_by_zero, 1)
    with pytest.raises(ZeroDivisionError):
        list(stream.finished())
    with pytest.raises(TypeError, match="executor must be None"):
        TaskStream(object())


def _started_at(pause):
    import time

    t = time.monotonic()
    time.sleep(pause)
    return t


def test_task_stream_starts_a_queued_task_of_higher_priority_first(pool):
    from flexreshape.parallel import TaskStream

    stream = TaskStream(pool)      # two workers: three tasks at a time
    for k in range(9):
        stream.submit(("low", k), _started_at, 0.3)
    stream.submit("high", _started_at, 0.0, priority=1)
    got = dict(stream.finished())
    low = sorted(v for k, v in got.items() if k != "high")
    # the three first low tasks were already handed over; the high one goes before the other six
    assert got["high"] < low[3]


def _has_module(name):
    import sys

    return name in sys.modules


def test_keep_pool_shares_one_pool_between_local_pool_blocks_and_replaces_it_after_a_failure(monkeypatch):
    from flexreshape.parallel import keep_pool

    monkeypatch.setenv(WORKERS_ENV, "2")
    with keep_pool(preload=("flexreshape.validation.band",)):
        with local_pool() as a:
            # the preloaded module is there before any task of this block asked for it
            assert all(map_tasks(_has_module, ["flexreshape.validation.band"] * 2, a))
        with local_pool() as b:
            assert b is a
        with pytest.raises(ZeroDivisionError), local_pool() as c:
            assert c is a
            map_tasks(_divide_by_zero, [1], c)
        with local_pool() as d:
            assert d is not a
            assert map_tasks(operator.neg, [1, 2], d) == [-1, -2]
    monkeypatch.setenv(WORKERS_ENV, "1")
    with keep_pool(preload=("flexreshape.validation.band",)), local_pool() as e:
        assert e is None
