"""shared_map and the design's parallel verbs: the serial results, bit for bit, in item order, in
a spawn process pool and on a dask LocalCluster, with shared inputs that do not pickle by
themselves (python-control's StateSpace)."""

import pickle
import warnings

import control
import numpy as np
import pytest

from flexreshape.design.pool import shared_chain, shared_map
from flexreshape.design.problem import ReshapingProblem
from flexreshape.parallel import Shared


def _gain_at(inputs, w):
    """|G(jw)| of the shared system (a module-level task)."""
    return float(abs(inputs["G"](1j * w)))


def _system():
    return control.ss([[-1.0, 5.0], [-5.0, -1.0]], [[1.0], [0.0]], [[1.0, 0.0]], [[0.0]],
                      inputs=["u"], outputs=["y"], name="G")


def test_shared_rebuilds_a_statespace_with_the_same_matrices_and_names():
    G = _system()
    with pytest.raises((AttributeError, pickle.PicklingError)):
        pickle.dumps(G)        # why the shared inputs need their own pickler
    back = pickle.loads(pickle.dumps(Shared({"G": G, "n": 3}))).value
    assert back["n"] == 3
    for M in ("A", "B", "C", "D"):
        assert np.array_equal(getattr(back["G"], M), getattr(G, M))
    assert (back["G"].dt, back["G"].input_labels, back["G"].output_labels, back["G"].name) == \
        (G.dt, G.input_labels, G.output_labels, G.name)


def test_shared_map_in_a_spawn_pool_is_the_direct_evaluation_in_item_order(spawn_pool):
    G = _system()
    w = np.linspace(0.5, 8.0, 9)
    # reference: the frequency response evaluated directly, without the task machinery
    ref = [float(abs(G(1j * x))) for x in w]
    assert shared_map(_gain_at, w, {"G": G}) == ref
    assert shared_map(_gain_at, w, {"G": G}, spawn_pool) == ref


@pytest.mark.extended  # make test-all / make falsify; make test keeps a cheaper test of the same path
def test_shared_map_on_a_dask_local_cluster_is_the_serial_map():
    distributed = pytest.importorskip("distributed", reason="dask.distributed is not installed")
    G = _system()
    w = np.linspace(0.5, 8.0, 7)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        got = shared_map(_gain_at, w, {"G": G}, client)
        chained = shared_chain(_double, _plus_gain, w, {"G": G}, client)
    assert got == shared_map(_gain_at, w, {"G": G})
    assert chained == [2.0 * x + float(abs(G(1j * x))) for x in w]


def _fails_at_two(inputs, x):
    if x == 2:
        raise ArithmeticError("task 2 fails")
    return x


def test_shared_map_reraises_a_task_error(spawn_pool):
    with pytest.raises(ArithmeticError, match="task 2 fails"):
        shared_map(_fails_at_two, [1, 2, 3], {"G": 1.0}, spawn_pool)


def _double(inputs, x):
    return 2.0 * x


def _plus_gain(inputs, x, y):
    return y + _gain_at(inputs, x)


def test_shared_chain_feeds_each_first_result_to_its_second_step(spawn_pool):
    G = control.ss([[-2.0]], [[1.0]], [[3.0]], [[0.0]])
    w = [0.1, 1.0, 4.0, 9.0, 20.0]
    ref = [2.0 * x + float(abs(G(1j * x))) for x in w]
    assert shared_chain(_double, _plus_gain, w, {"G": G}) == ref
    assert shared_chain(_double, _plus_gain, w, {"G": G}, spawn_pool) == ref


def test_shared_map_refuses_an_executor_without_submit():
    with pytest.raises(TypeError, match="executor must be None"):
        shared_map(_gain_at, [1.0, 2.0], {"G": _system()}, executor=object())


@pytest.fixture(scope="module")
def tuned_problem(small):
    p = ReshapingProblem(small["G_exp"], small["H"], small["W"], alphas=(-1.0, 0.0, 1.0), n_samples=1,
                         order=2, seed=4)
    return p, p.tune(None, max_iter=15, starts=1, seed=0)


def _with_executor(p, ex):
    return ReshapingProblem(p.G_exp, p.reference, p.weights, p.alphas, p.n_samples, p.epsilon, p.order,
                            seed=4, progress=lambda line: None, executor=ex)


def test_full_order_levels_in_a_spawn_pool_are_the_serial_ones(tuned_problem, spawn_pool):
    p, _ = tuned_problem
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = p.full_order_levels("all", runs=1)
        # the problem carries a progress callback (a lambda): it stays here
        got = _with_executor(p, spawn_pool).full_order_levels("all", runs=1)
    for a, b in zip(got, ref, strict=True):
        assert np.array_equal(a, b, equal_nan=True)


@pytest.mark.extended  # make test-all: the same pool path is covered by a cheaper test here
def test_robust_phase_analyses_in_a_spawn_pool_are_the_serial_ones(tuned_problem, spawn_pool):
    # the per-alpha tasks of limiting_blocks (acceptance_mu and the worst-case rounds run the
    # same coarse robust-stability analysis through shared_map)
    from flexreshape.design.problem import _robust_task, _sensitivity_task

    p, res = tuned_problem
    inputs = {"problem": p, "controller": res.controller}
    ref = shared_chain(_robust_task, _sensitivity_task, [-1.0, 1.0], inputs)
    got = shared_chain(_robust_task, _sensitivity_task, [-1.0, 1.0], inputs, spawn_pool)
    for (mu, w, sens), (mu_r, w_r, sens_r) in zip(got, ref, strict=True):
        assert (mu, w) == (mu_r, w_r)
        assert sens.percent == sens_r.percent and sens.mu_widened == sens_r.mu_widened
    # the second step rebuilds M(alpha): the sensitivity of the analysed loop itself, unchanged
    from flexreshape.analysis.sensitivity import margin_sensitivity

    M, rs = p._coarse_robust_stability(res.controller, 1.0)
    direct = margin_sensitivity(M, [rs.critical_frequency])
    assert got[1][2].percent == direct.percent and got[1][1] == rs.critical_frequency


@pytest.mark.extended  # make test-all / make falsify; make test keeps a cheaper test of the same path
def test_a_multi_start_tuning_in_a_spawn_pool_is_the_serial_one(tuned_problem, spawn_pool):
    # ReshapingProblem.tune hands its executor to hinfstruct: two starts, one task each
    p, _ = tuned_problem
    ref = p.tune(None, max_iter=10, starts=2, seed=0)
    got = _with_executor(p, spawn_pool).tune(None, max_iter=10, starts=2, seed=0)
    assert [r.kind for r in got.starts] == ["initial", "perturbed"]
    assert np.array_equal(got.theta, ref.theta) and np.array_equal(got.gammas, ref.gammas)
    assert [(r.gamma, r.iterations, r.poles) for r in got.starts] == \
        [(r.gamma, r.iterations, r.poles) for r in ref.starts]
