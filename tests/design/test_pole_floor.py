"""The design's decay floor (design/pole_floor.py): the floor against H(alpha)'s own poles, and a tuned
K(alpha) whose loop poles, recomputed by control.feedback of G_exp and K(alpha), meet it."""

import control
import numpy as np
import pytest

from flexreshape.design import DecayFloor
from flexreshape.design.problem import ReshapingProblem
from flexreshape.errors import ArgumentError

BAND_HZ = (5.0, 25.0)


def _slowest_loop_decay(G_exp, K, alpha):
    """Least decay rate (1/s) of the in-band poles of the loop of G_exp and K(alpha) (u_k = K y_k,
    y_k = -y: negative feedback), by numpy on control.feedback's closed loop."""
    lam = np.linalg.eigvals(control.feedback(G_exp.nominal(), K.at(alpha), sign=-1).A)
    f = np.abs(lam) / (2 * np.pi)
    lam = lam[(f >= BAND_HZ[0]) & (f <= BAND_HZ[1])]
    return float(np.min(-lam.real))


def test_floor_is_the_fraction_of_the_slowest_reference_pole_in_the_band(small):
    H = small["H"]
    floor = DecayFloor((-1.0, 1.0), 0.8, BAND_HZ)
    for a in (-1.0, 1.0):
        lam = np.linalg.eigvals(H.at(a).A)
        f = np.abs(lam) / (2 * np.pi)
        sigma = np.min(-lam[(f >= BAND_HZ[0]) & (f <= BAND_HZ[1])].real)
        assert floor.floor(H, a) == pytest.approx(0.8 * sigma, rel=1e-12)
    regions = floor.regions(H, [-1.0, 0.0, 1.0, 1.0])
    assert regions[1] is None and all(r is not None for r in (regions[0], regions[2], regions[3]))
    assert regions[2].min_decay == pytest.approx(floor.floor(H, 1.0))
    assert regions[2].band == pytest.approx((2 * np.pi * 5.0, 2 * np.pi * 25.0))


def test_tuned_loop_meets_the_floor_up_to_the_objective(small):
    # gamma stays near 2.7 on this problem, so the floor (4 x H(-1)'s slow mode) is a soft term of
    # the max: its value, and with it the decay shortfall, ends at or below the objective
    G_exp, H, W = small["G_exp"], small["H"], small["W"]
    floor = DecayFloor((-1.0,), 4.0, BAND_HZ)
    sigma_min = floor.floor(H, -1.0)

    def tuned(poles):
        p = ReshapingProblem(G_exp, H, W, alphas=(-1.0, 1.0), n_samples=0, order=2, seed=4, poles=poles)
        return p.tune(None, max_iter=40, starts=1, seed=0)

    free, held = tuned(None), tuned(floor)
    f = max(held.gamma, held.pole_value)
    assert _slowest_loop_decay(G_exp, free.controller, -1.0) < sigma_min / f  # the floor is active
    assert _slowest_loop_decay(G_exp, held.controller, -1.0) >= sigma_min / f * (1 - 1e-6)
    assert [p.plant for p in held.poles] == [0]
    assert held.poles[0].value == pytest.approx(sigma_min / _slowest_loop_decay(G_exp, held.controller,
                                                                                -1.0), rel=1e-6)


@pytest.mark.parametrize("kwargs, name", [({"alphas": (2.0,)}, "alphas"), ({"fraction": 0.0}, "fraction"),
                                          ({"band_hz": (25.0, 5.0)}, "band_hz"),
                                          ({"min_damping": 1.0}, "min_damping")])
def test_bad_floor_names_the_argument(kwargs, name):
    with pytest.raises(ArgumentError, match=name):
        DecayFloor(**kwargs)


def test_a_floor_outside_the_reference_band_is_refused(small):
    with pytest.raises(ArgumentError, match="no pole in band_hz"):
        DecayFloor((1.0,), 1.0, (100.0, 200.0)).floor(small["H"], 1.0)
