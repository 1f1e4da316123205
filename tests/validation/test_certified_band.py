"""The certified outer band of Fig. 16 against members of the uncertainty set.

Independent references: the closed loop of a perturbed plant computed from the plant's own
``evaluate`` (F_u of its LFT at a given Delta) and ``loop_responses``; the sampled members of
``predicted_closed_loop`` (dynamic complex blocks, real parameters); a plant member of known size
whose exact closed loop is the "measurement".
"""

import control
import numpy as np
import pytest
from validation_loops import DT

from flexreshape.errors import ArgumentError, DimensionError
from flexreshape.uncertain import UComplex, UReal
from flexreshape.validation import (
    ClosedLoopFRF,
    certified_band_radius,
    closed_loop_lft,
    epsilon_floor,
    frf_band_coverage,
    loop_responses,
    predicted_closed_loop,
)
from flexreshape.validation.controller import frozen_controller

ALPHA = 0.5
F = np.linspace(5.0, 150.0, 400)


@pytest.fixture(scope="module")
def uncertain_plant(synthetic_loop):
    """The synthetic plant with an uncertain gain (real, +-20 %) and an additive complex term
    (about 1 % of the plant at low frequency)."""
    _, Gd, _, _ = synthetic_loop
    W = control.ss([], [], [], [[2e-5, 1e-5]], DT)
    return UReal("k", 1.0, percent=20) * Gd + W * UComplex("add", 1, 1)


def _admissible(rng, blk, eps):
    """A constant Delta of the normalised blocks (real scalars in [-1, 1]), scaled by eps."""
    n = int(sum(abs(r) for r, _ in blk))
    D = np.zeros((n, n), dtype=complex)
    i = 0
    for r, _ in blk:
        k = abs(int(r))
        D[i : i + k, i : i + k] = np.eye(k) * (rng.uniform(-1, 1) if r < 0 else
                                              rng.uniform() * np.exp(2j * np.pi * rng.uniform()))
        i += k
    return eps * D


def test_closed_loop_lft_reproduces_the_perturbed_loop(synthetic_loop, uncertain_plant):
    _, _, K0, K1 = synthetic_loop
    G = uncertain_plant
    w = 2 * np.pi * F
    N = closed_loop_lft(G, (K0, K1), ALPHA, F)
    Kf = control.frequency_response(frozen_controller((K0, K1), ALPHA), w).complex[:, 0, :].T
    zd = np.exp(-1j * w * DT)
    rng = np.random.default_rng(0)
    nz, nw = G.nz, G.nw
    for _ in range(5):
        Delta = _admissible(rng, G.blk, 1.0)
        T_direct = loop_responses(G.evaluate(w, Delta)[:, 0, :], Kf, zd)[0]
        X = np.eye(nz) - N[:, :nz, :nw] @ Delta
        T_lft = N[:, nz, nw:] + np.einsum("fw,fw...->f...", N[:, nz, :nw] @ Delta,
                                          np.linalg.solve(X, N[:, :nz, nw:]))
        np.testing.assert_allclose(T_lft, T_direct, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("eps", [0.1, 1.0])
def test_every_sampled_member_lies_in_the_outer_band(synthetic_loop, uncertain_plant, eps):
    _, _, K0, K1 = synthetic_loop
    pred = predicted_closed_loop(uncertain_plant, (K0, K1), ALPHA, F, epsilon=eps, n_samples=60, rng=2)
    r = certified_band_radius(uncertain_plant, (K0, K1), [ALPHA], F, epsilon=eps)[ALPHA]
    # inf only where robust stability is not proved (at eps = 1, above the 80 Hz mode)
    assert np.all(np.isfinite(r)) if eps < 1 else np.mean(np.isfinite(r)) > 0.3
    dev = np.abs(pred.T_ry_samples - pred.T_ry[None])
    assert np.all(dev <= r[None]), np.max(dev / r[None])
    # the band is not vacuous: the samples reach most of it somewhere
    assert np.max(dev / r[None]) > 0.8


def _member_frf(G, controller, f, values):
    """'Measured' FRF: the exact closed loop of one member, coherence 0.999, 60 averages."""
    K = frozen_controller(controller, ALPHA)
    w = 2 * np.pi * f
    Gm = G.substitute(values).nominal()
    Gf = control.frequency_response(Gm, w).complex[0].T
    Kf = control.frequency_response(K, w).complex[:, 0, :].T
    T = loop_responses(Gf, Kf, np.exp(-1j * w * DT))[0]
    return ClosedLoopFRF(ALPHA, f, T, np.full((f.size, 2), 0.999), np.array([60, 60]))


def test_a_member_is_explained_by_its_own_set_and_not_by_a_smaller_one(synthetic_loop, uncertain_plant):
    _, _, K0, K1 = synthetic_loop
    G = uncertain_plant
    # k at 0.3 of its range above nominal (+6 %), no additive term: a member of the 0.3-set only
    measured = _member_frf(G, (K0, K1), F, {"k": 1.06, "add": 0.0})
    pred = predicted_closed_loop(G, (K0, K1), ALPHA, F, epsilon=0.1, n_samples=30, rng=5)
    from dataclasses import replace

    r = certified_band_radius(G, (K0, K1), [ALPHA], F, epsilon=0.1)[ALPHA]
    pred = replace(pred, T_ry_radius=r)
    cov = frf_band_coverage(measured, pred, channel=0, f_range_hz=(5.0, 150.0))
    assert cov.fraction_in_outer_band >= cov.fraction_in_band
    assert cov.fraction_in_outer_band < 0.5  # 6 % is three times the 0.1-set's 2 %
    N = closed_loop_lft(G, (K0, K1), ALPHA, F)
    for ch in (0, 1):
        fl = epsilon_floor(measured, pred, N, G.blk, channel=ch, f_range_hz=(5.0, 150.0),
                           epsilons=(0.1, 0.2, 0.3, 0.5))
        # the 0.3-set holds the member at every point; a set below a third of that cannot
        assert fl.floor < 0.3 and fl.max_fraction[-1] >= 0.95, fl
        assert fl.floor >= 0.1, fl


def test_bad_input_names_the_argument(synthetic_loop, uncertain_plant):
    _, Gd, K0, K1 = synthetic_loop
    with pytest.raises(TypeError, match="plant must be an UncertainSystem"):
        closed_loop_lft(Gd, (K0, K1), ALPHA, F)
    with pytest.raises(ArgumentError, match="epsilon"):
        certified_band_radius(uncertain_plant, (K0, K1), [ALPHA], F, epsilon=1.5)
    with pytest.raises(ArgumentError, match="f_hz"):
        closed_loop_lft(uncertain_plant, (K0, K1), ALPHA, [5.0, 2000.0])
    with pytest.raises(DimensionError, match="plant_lft"):
        closed_loop_lft(uncertain_plant, (K0, K1), ALPHA, F, plant_lft=np.zeros((3, 3, 3)))
    measured = _member_frf(uncertain_plant, (K0, K1), F, {"k": 1.0, "add": 0.0})
    pred = predicted_closed_loop(uncertain_plant, (K0, K1), ALPHA, F, n_samples=0)
    N = closed_loop_lft(uncertain_plant, (K0, K1), ALPHA, F)
    with pytest.raises(ArgumentError, match="epsilons"):
        epsilon_floor(measured, pred, N, uncertain_plant.blk, epsilons=(0.3, 0.2))
    with pytest.raises(ArgumentError, match="lft"):
        epsilon_floor(measured, pred, N[:10], uncertain_plant.blk)
