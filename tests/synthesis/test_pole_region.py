"""The pole-region requirement (synthesis/poles.py) against independent computations.

Gradients against central finite differences of the region value computed from the poles of
``control.StateSpace.lft`` closed loops (``numpy.linalg.eigvals``); the returned controllers'
poles recomputed by ``numpy`` on the ``lft`` closed loop and by ``control.feedback``; an
unreachable region against the trace bound ``max Re lambda >= trace(A_cl) / n``.
"""

import control
import numpy as np
import pytest
from synthesis_plants import random_plant

from flexreshape.errors import ArgumentError
from flexreshape.synthesis import AffineLPV, TunableStateSpace, hinfstruct
from flexreshape.synthesis.closed_loop import augment
from flexreshape.synthesis.objective import MultiModelObjective
from flexreshape.synthesis.poles import PoleRegion, PoleRequirement
from flexreshape.synthesis.tunable import unpack


def _independent_value(P, K, region):
    """Largest region value of the poles of ``P.lft(K)`` in the band (numpy eigvals)."""
    lam = np.linalg.eigvals(P.lft(K, nu=1, ny=1).A)
    lam = lam[region.covers(lam)]
    return float(np.max(region.values(lam)))


@pytest.mark.parametrize("region", [PoleRegion(min_decay=3.0), PoleRegion(min_damping=0.6),
                                    PoleRegion(max_frequency=0.5),
                                    PoleRegion(min_decay=1.0, min_damping=0.3, band=(0.1, 50.0))])
def test_region_gradient_matches_finite_differences(region):
    P = random_plant(3, n=4)
    order = 2
    tun = TunableStateSpace.make(order, 1, 1)
    rng = np.random.default_rng(1)
    Kbar = 0.3 * rng.standard_normal((order + 1, order + 1))
    Kbar[:order, :order] -= 2.0 * np.eye(order)
    theta = Kbar[tun.free]
    req = PoleRequirement([P], [region], 1, 1, order)
    obj = MultiModelObjective([augment(P, 1, 1, order)], tun, poles=req)
    v, _, _, g = obj.pole_pieces(theta, -np.inf)[0]
    assert v == pytest.approx(_independent_value(P, tun.statespace(theta), region), rel=1e-10)
    h = 1e-6
    fd = np.empty(theta.size)
    for k in range(theta.size):
        e = np.zeros(theta.size)
        e[k] = h
        fd[k] = (_independent_value(P, tun.statespace(theta + e), region)
                 - _independent_value(P, tun.statespace(theta - e), region)) / (2 * h)
    np.testing.assert_allclose(g, fd, rtol=1e-4, atol=1e-6 * max(1.0, np.max(np.abs(fd))))


def test_lpv_region_gradient_matches_finite_differences():
    P = random_plant(5, n=3)
    order, alpha = 1, 0.7
    tun = AffineLPV.make(order, 1, 1)
    rng = np.random.default_rng(2)
    theta = 0.3 * rng.standard_normal(tun.n_params)
    theta[0] = -2.0  # K0's A_K
    region = PoleRegion(min_decay=2.0)
    req = PoleRequirement([P], [region], 1, 1, order)
    obj = MultiModelObjective([augment(P, 1, 1, order)], tun, alphas=[alpha], poles=req)
    _, _, _, g = obj.pole_pieces(theta, -np.inf)[0]

    def value(t):
        return _independent_value(P, unpack(tun.matrix(t, alpha), order), region)
    h = 1e-6
    fd = np.array([(value(theta + h * e) - value(theta - h * e)) / (2 * h) for e in np.eye(theta.size)])
    np.testing.assert_allclose(g, fd, rtol=1e-4, atol=1e-7)


def _second_order(extra_slow_state=False):
    """``G = 1 / (s^2 + 3 s + 2)`` (relative degree 2) in companion form: inputs ``[w, u]``,
    outputs ``[G (w + u), 2 u, G (w + u)]`` (last: the measurement); optionally a third state
    ``x3' = -0.1 x3 + w`` seen by the second performance output only (uncontrollable from u,
    unobservable from y)."""
    A = np.array([[0.0, 1.0], [-2.0, -3.0]])
    B = np.array([[0.0, 0.0], [1.0, 1.0]])
    C = np.array([[1.0, 0.0], [0.0, 0.0], [1.0, 0.0]])
    D = np.array([[0.0, 0.0], [0.0, 2.0], [0.0, 0.0]])
    if extra_slow_state:
        A = np.block([[A, np.zeros((2, 1))], [np.zeros((1, 2)), -0.1 * np.ones((1, 1))]])
        B = np.vstack([B, [[1.0, 0.0]]])
        C = np.hstack([C, [[0.0], [0.1], [0.0]]])
    return control.ss(A, B, C, D)


def _poles(P, K):
    """Closed-loop poles by numpy on the lft closed loop and by control.feedback of P22 and K."""
    lft = np.linalg.eigvals(P.lft(K, nu=1, ny=1).A)
    G = control.ss(P.A, P.B[:, -1:], P.C[-1:, :], 0)
    fb = np.linalg.eigvals(control.feedback(G, K, sign=1).A)
    return lft, fb


@pytest.mark.parametrize("order, method", [(0, "hybrid"), (1, "hybrid"), (1, "minimax"), (1, "bfgs")])
def test_returned_controller_meets_the_region(order, method):
    P = _second_order()
    region = PoleRegion(min_decay=1.2)
    free = hinfstruct(P, 1, 1, order, starts=1, seed=0, method=method)
    assert np.max(_poles(P, free.controller)[0].real) > -1.2  # the norm alone leaves a slow pole
    des = hinfstruct(P, 1, 1, order, starts=1, seed=0, poles=region, method=method)
    assert des.gamma < 1.0 and des.pole_value <= 1.0
    for lam in _poles(P, des.controller):
        assert np.max(lam.real) <= -1.2 * (1 - 1e-9)
    # the report's covered poles are the independent ones
    np.testing.assert_allclose(np.sort_complex(des.poles[0].covered),
                               np.sort_complex(_poles(P, des.controller)[1]), atol=1e-8)


def test_unreachable_region_is_reported():
    # static output feedback with C B = 0 keeps trace(A_cl) = -3: the slower of the two poles has
    # Re >= -1.5 for every gain, so a decay floor of 2 has value >= 2 / 1.5 = 1.33 > 1
    P = _second_order()
    des = hinfstruct(P, 1, 1, 0, starts=1, seed=0, poles=PoleRegion(min_decay=2.0))
    lam = _poles(P, des.controller)[0]
    bound = 2.0 / (-np.trace(P.A) / P.nstates)
    assert bound == pytest.approx(4 / 3)
    assert des.pole_value > 1.0
    assert des.pole_value >= bound - 1e-9
    assert des.pole_value <= bound + 0.01  # and the optimiser gets to the bound
    assert np.max(lam.real) > -2.0


def test_fixed_poles_are_excluded_and_reported():
    P = _second_order(extra_slow_state=True)
    des = hinfstruct(P, 1, 1, 0, starts=1, seed=0, poles=PoleRegion(min_decay=1.2))
    lam = _poles(P, des.controller)[0]
    # -0.1 is a pole of every closed loop: the requirement cannot cover it ...
    assert np.min(np.abs(lam + 0.1)) < 1e-9
    rep = des.poles[0]
    np.testing.assert_allclose(rep.fixed, [-0.1], atol=1e-9)
    assert rep.fixed_value == pytest.approx(1.2 / 0.1)
    # ... and it meets the region on the poles the controller moves
    assert des.pole_value <= 1.0
    assert np.max(lam[np.abs(lam + 0.1) > 1e-6].real) <= -1.2 * (1 - 1e-9)


@pytest.mark.parametrize("kwargs, name", [({"min_decay": -1.0}, "min_decay"),
                                          ({"min_damping": 1.0}, "min_damping"),
                                          ({"max_frequency": 0.0}, "max_frequency"),
                                          ({"min_decay": 1.0, "band": (2.0, 1.0)}, "band"),
                                          ({}, "no bound")])
def test_bad_region_names_the_argument(kwargs, name):
    with pytest.raises(ArgumentError, match=name):
        PoleRegion(**kwargs)


def test_poles_of_the_wrong_length_are_refused():
    P = _second_order()
    with pytest.raises(ValueError, match="poles"):
        hinfstruct([P, P], 1, 1, 0, starts=1, poles=[PoleRegion(min_decay=1.0)])
