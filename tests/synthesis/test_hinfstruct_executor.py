"""hinfstruct's starts as independent tasks: the same design, bit for bit, serially, in a spawn
process pool and on a dask.distributed LocalCluster; a start's outcome does not depend on the
starts before it."""

import concurrent.futures as cf
import multiprocessing as mp

import numpy as np
import pytest
from synthesis_plants import mixed_sensitivity_problem

from flexreshape.synthesis import hinfstruct

# every kind of start, the continuation (nested designs in its task) included
KINDS = {"hinfsyn": 1, "continuation": 1, "initial": 1, "random": 1, "perturbed": 1}
KW = dict(starts=KINDS, seed=3, max_iter=15, minimal=True, warm_start=True)


def _problem():
    return mixed_sensitivity_problem(0)[0]


def _design(executor=None):
    return hinfstruct(_problem(), 1, 1, 2, executor=executor, **KW)


def _assert_same_design(a, b):
    assert np.array_equal(a.theta, b.theta)
    assert np.array_equal(a.gammas, b.gammas)
    assert np.array_equal(a.peaks_rad_s, b.peaks_rad_s, equal_nan=True)
    assert np.array_equal(a.spectral_abscissas, b.spectral_abscissas)
    for M in ("A", "B", "C", "D"):
        assert np.array_equal(getattr(a.controller, M), getattr(b.controller, M))
    assert len(a.starts) == len(b.starts)
    for r, s in zip(a.starts, b.starts, strict=True):
        assert (r.start, r.kind, r.gamma, r.iterations, r.evaluations, r.stabilised, r.message,
                r.poles) == (s.start, s.kind, s.gamma, s.iterations, s.evaluations, s.stabilised,
                             s.message, s.poles)
    assert a.distinct_minima == b.distinct_minima


@pytest.fixture(scope="module")
def serial():
    return _design()


def test_every_kind_of_start_ran(serial):
    assert [r.kind for r in serial.starts] == [k for k in KINDS]
    assert all(np.isfinite(r.gamma) for r in serial.starts)
    assert serial.starts[1].message.startswith("order continuation")


def test_spawn_process_pool_gives_the_serial_design_bit_for_bit(serial):
    with cf.ProcessPoolExecutor(max_workers=2, mp_context=mp.get_context("spawn")) as ex:
        _assert_same_design(_design(ex), serial)


@pytest.mark.extended  # make test-all / make falsify; make test keeps a cheaper test of the same path
def test_dask_local_cluster_gives_the_serial_design_bit_for_bit(serial):
    distributed = pytest.importorskip(
        "distributed", reason="dask.distributed is not installed (pip install 'flexreshape[dask]')")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        _assert_same_design(_design(client), serial)


def test_a_start_does_not_depend_on_the_starts_before_it(serial):
    # the "initial" start (index 2) of the five, against a search of that start alone: the same
    # end point, so nothing (peak frequencies, iteration state) crossed from one start to the next
    alone = hinfstruct(_problem(), 1, 1, 2, **dict(KW, starts=1))
    mine = serial.starts[2]
    assert (alone.starts[0].gamma, alone.starts[0].iterations, alone.starts[0].poles) == \
        (mine.gamma, mine.iterations, mine.poles)
