"""The validation's independent pieces as tasks: the closed-loop experiments and the predicted
bands give the same numbers, bit for bit, serially, in a spawn process pool and on a dask
LocalCluster; the bands drawn apart from their evaluation are the bands drawn inside it."""

import concurrent.futures as cf
import json
import multiprocessing as mp

import control
import numpy as np
import pytest
from standin import standin_controller

from flexreshape.ident.excitation import paper_schedule
from flexreshape.testbed import EsaTestbed
from flexreshape.uncertain import UComplex
from flexreshape.validation import predicted_closed_loop, run_validation
from flexreshape.validation.prediction import band_samples

RELEASE = {"quiet_s": 1.0, "excite_s": 2.0, "decay_s": 4.0}


@pytest.fixture(scope="module")
def setup():
    twin = EsaTestbed.default(0)
    A, B, C = twin.plant.real_form()
    Gd = control.ss(A, B[:, :2], C, np.zeros((1, 2)), 1 / twin.fs)
    W = control.ss([], [], [], [[3e-3]], Gd.dt)
    G = Gd + W * UComplex("add") * np.array([[1.0, 1.0]])
    sched = paper_schedule(0.05, n_experiments=1, length_scale=1 / 512, rng=3)
    return twin, standin_controller(), sched, G, Gd


def _validate(setup, executor=None, counts=None):
    twin, K, sched, G, Gd = setup
    return run_validation(twin, K, sched, G, G_sys=G, alphas=(-1.0, 0.0, 1.0), n_samples=3, seed=2,
                          release_kwargs=RELEASE, executor=executor,
                          on_experiment=None if counts is None else counts.append)


@pytest.fixture(scope="module")
def serial(setup):
    counts = []
    res = _validate(setup, counts=counts)
    return res, counts


def _assert_same(a, b):
    assert json.dumps(a.summary, sort_keys=True) == json.dumps(b.summary, sort_keys=True)
    for al in a.experiments:
        for x, y in zip(a.experiments[al], b.experiments[al], strict=True):
            assert np.array_equal(x.recording.y, y.recording.y)
            assert np.array_equal(x.recording.u, y.recording.u)
        p, q = a.predictions[al], b.predictions[al]
        assert np.array_equal(p.T_ry, q.T_ry) and np.array_equal(p.T_ry_samples, q.T_ry_samples)
    assert np.array_equal(a.prediction_gsys.T_ry_samples, b.prediction_gsys.T_ry_samples)


def test_every_twin_experiment_is_counted_once(serial):
    # three closed-loop runs, the noise record, the release's open-loop run and two closed ones
    assert sum(serial[1]) == 3 + 1 + 3


def test_spawn_process_pool_gives_the_serial_validation_bit_for_bit(setup, serial):
    with cf.ProcessPoolExecutor(max_workers=2, mp_context=mp.get_context("spawn")) as ex:
        _assert_same(_validate(setup, ex), serial[0])


@pytest.mark.extended  # make test-all / make falsify; make test keeps a cheaper test of the same path
def test_dask_local_cluster_gives_the_serial_validation_bit_for_bit(setup, serial):
    distributed = pytest.importorskip("distributed", reason="dask.distributed is not installed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        _assert_same(_validate(setup, client), serial[0])


def test_a_band_drawn_apart_is_the_band_drawn_inside_the_prediction(setup):
    twin, K, _, G, _ = setup
    f = np.linspace(5.0, 200.0, 40)
    inside = predicted_closed_loop(G, K, 0.5, f, epsilon=0.1, n_samples=4, rng=np.random.default_rng(9))
    drawn = band_samples(G, 0.1, 4, np.random.default_rng(9))
    apart = predicted_closed_loop(G, K, 0.5, f, epsilon=0.1, samples=drawn)
    assert inside.T_ry_samples.shape == (4, f.size, 2)
    assert np.array_equal(inside.T_ry_samples, apart.T_ry_samples)
    # and the band really varies with the samples (the test would pass on a constant band)
    assert np.ptp(np.abs(inside.T_ry_samples), axis=0).max() > 0
