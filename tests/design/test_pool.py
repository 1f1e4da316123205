"""forked_map and the design's parallel verbs: the serial results, bit for bit, in item order,
with shared inputs that do not pickle (python-control's StateSpace)."""

import pickle
import warnings

import control
import numpy as np
import pytest

from flexreshape.design.pool import forked_chain, forked_map, shared
from flexreshape.design.problem import ReshapingProblem


def _gain_at(w):
    """|G(jw)| of the shared system (a module-level task, as forked_map needs)."""
    return float(abs(shared("G")(1j * w)))


def test_forked_map_shares_inputs_that_do_not_pickle_and_keeps_item_order():
    G = control.ss([[-1.0, 5.0], [-5.0, -1.0]], [[1.0], [0.0]], [[1.0, 0.0]], [[0.0]])
    with pytest.raises((AttributeError, pickle.PicklingError)):
        pickle.dumps(G)        # why the inputs travel by fork
    w = np.linspace(0.5, 8.0, 9)
    ref = [float(abs(G(1j * x))) for x in w]
    assert forked_map(_gain_at, w, {"G": G}, workers=1) == ref
    assert forked_map(_gain_at, w, {"G": G}, workers=2) == ref


def test_forked_map_removes_its_inputs_afterwards():
    forked_map(_gain_at, [1.0], {"G": control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]])})
    with pytest.raises(KeyError):
        shared("G")


def _fails_at_two(x):
    if x == 2:
        raise ArithmeticError("task 2 fails")
    return x


def test_forked_map_reraises_a_task_error_and_leaves_no_inputs_behind():
    with pytest.raises(ArithmeticError, match="task 2 fails"):
        forked_map(_fails_at_two, [1, 2, 3], {"G": 1.0}, workers=2)
    with pytest.raises(KeyError):
        shared("G")


def _double(x):
    return 2.0 * x


def _plus_gain(x, y):
    return y + _gain_at(x)


def test_forked_chain_feeds_each_first_result_to_its_second_step():
    G = control.ss([[-2.0]], [[1.0]], [[3.0]], [[0.0]])
    w = [0.1, 1.0, 4.0, 9.0, 20.0]
    ref = [2.0 * x + float(abs(G(1j * x))) for x in w]
    for n in (1, 2):
        assert forked_chain(_double, _plus_gain, w, {"G": G}, workers=n) == ref


@pytest.mark.parametrize("bad", [0, -1, 1.5, True])
def test_forked_map_refuses_a_bad_worker_count(bad):
    with pytest.raises(ValueError, match="forked_map: workers must be a positive integer"):
        forked_map(_gain_at, [1.0], {}, workers=bad)


@pytest.fixture(scope="module")
def tuned_problem(small):
    p = ReshapingProblem(small["G_exp"], small["H"], small["W"], alphas=(-1.0, 0.0, 1.0), n_samples=1,
                         order=2, seed=4, workers=1)
    return p, p.tune(None, max_iter=15, starts=1, seed=0)


def _with_workers(p, n):
    return ReshapingProblem(p.G_exp, p.reference, p.weights, p.alphas, p.n_samples, p.epsilon, p.order,
                            seed=4, workers=n)


def test_full_order_levels_with_two_workers_are_the_serial_ones(tuned_problem):
    p, _ = tuned_problem
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = p.full_order_levels("all", runs=1)
        got = _with_workers(p, 2).full_order_levels("all", runs=1)
    for a, b in zip(got, ref, strict=True):
        assert np.array_equal(a, b, equal_nan=True)


@pytest.mark.extended  # make test-all: the same pool path is covered by a cheaper test here
def test_robust_phase_analyses_with_two_workers_are_the_serial_ones(tuned_problem):
    # the per-alpha tasks of limiting_blocks (acceptance_mu and the worst-case rounds run the
    # same coarse robust-stability analysis through forked_map)
    from flexreshape.design.problem import _robust_task, _sensitivity_task

    p, res = tuned_problem
    inputs = {"problem": p, "controller": res.controller}
    ref = forked_chain(_robust_task, _sensitivity_task, [-1.0, 1.0], inputs, workers=1)
    got = forked_chain(_robust_task, _sensitivity_task, [-1.0, 1.0], inputs, workers=2)
    for (mu, w, sens), (mu_r, w_r, sens_r) in zip(got, ref, strict=True):
        assert (mu, w) == (mu_r, w_r)
        assert sens.percent == sens_r.percent and sens.mu_widened == sens_r.mu_widened
    # the second step rebuilds M(alpha): the sensitivity of the analysed loop itself, unchanged
    from flexreshape.analysis.sensitivity import margin_sensitivity

    M, rs = p._coarse_robust_stability(res.controller, 1.0)
    direct = margin_sensitivity(M, [rs.critical_frequency])
    assert got[1][2].percent == direct.percent and got[1][1] == rs.critical_frequency
