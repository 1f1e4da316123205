"""DeviationBound: the certified radius of F_u(N, Delta) about N22, tried against perturbations.

Independent references: the worst case over one full complex block is rank one, Delta = eps u v^H,
where the deviation has the closed form eps (c u)(v^H b) / (1 - eps v^H A u) (Sherman-Morrison),
maximised here over unit u, v by multistart BFGS; for mixed structures, the deviation of explicit
admissible perturbations (random, and locally maximised by Nelder-Mead) computed with a linear
solve; robust stability from det(I - N11 Delta) on a perturbation that makes it singular.
"""

import numpy as np
import pytest
from scipy import optimize

from flexreshape.analysis import DeviationBound
from flexreshape.errors import ArgumentError, DimensionError


def _random_lft(rng, nz, nw, p, m, n_freq, scale11=0.3):
    N = rng.standard_normal((n_freq, nz + p, nw + m)) + 1j * rng.standard_normal((n_freq, nz + p, nw + m))
    N[:, :nz, :nw] *= scale11
    return N


def _deviation(N, nz, nw, Delta):
    N11, N12, N21 = N[:nz, :nw], N[:nz, nw:], N[nz:, :nw]
    return N21 @ Delta @ np.linalg.solve(np.eye(nz) - N11 @ Delta, N12)


def _rank_one_worst(A, b, c, eps, rng, starts=6):
    """max over unit u (rows of Delta), v (columns) of |eps (c u)(v^H b) / (1 - eps v^H A u)|."""
    nw, nz = A.shape[1], A.shape[0]

    def neg(x):
        u = x[:nw] + 1j * x[nw : 2 * nw]
        v = x[2 * nw : 2 * nw + nz] + 1j * x[2 * nw + nz :]
        u, v = u / np.linalg.norm(u), v / np.linalg.norm(v)
        return -abs(eps * (c @ u) * (v.conj() @ b) / (1 - eps * v.conj() @ A @ u))

    best = 0.0
    for _ in range(starts):
        res = optimize.minimize(neg, rng.standard_normal(2 * (nw + nz)), method="BFGS")
        best = max(best, -res.fun)
    return best


def test_one_full_block_radius_is_the_exact_worst_case():
    # One full complex block: the D scaling is trivial and the performance scaling is optimised in
    # closed form, so the bound is the worst case itself (mu is exact for two full blocks).
    rng = np.random.default_rng(1)
    nz, nw = 3, 2  # Delta is 2 x 3
    N = _random_lft(rng, nz, nw, 1, 1, 4, scale11=0.4)
    for eps in (0.3, 0.8, 1.5):
        r = DeviationBound(N, [[2, 3]]).radius(eps)[:, 0, 0]
        for k in range(N.shape[0]):
            A, b, c = N[k, :nz, :nw], N[k, :nz, nw], N[k, nz, :nw]
            if eps * np.linalg.norm(A, 2) >= 1:  # a Delta of the set makes I - A Delta singular
                assert np.isinf(r[k])
                continue
            worst = _rank_one_worst(A, b, c, eps, rng)
            assert worst <= r[k]
            assert worst >= r[k] * (1 - 1e-4), (eps, k, worst, r[k])


def _admissible(rng, eps):
    """A Delta of blk [[-2, 0], [1, 0], [2, 3]] (real x2, complex scalar, full 2 x 3) in the eps-ball."""
    D = np.zeros((5, 6), dtype=complex)
    D[0, 0] = D[1, 1] = rng.uniform(-1, 1)
    D[2, 2] = np.exp(2j * np.pi * rng.uniform()) * rng.uniform() ** 0.2
    F = rng.standard_normal((2, 3)) + 1j * rng.standard_normal((2, 3))
    D[3:5, 3:6] = F / np.linalg.norm(F, 2) * rng.uniform() ** 0.2
    return eps * D


def _param(x, eps):
    D = np.zeros((5, 6), dtype=complex)
    D[0, 0] = D[1, 1] = np.tanh(x[0])
    D[2, 2] = np.tanh(abs(x[1])) * np.exp(1j * x[2])
    F = (x[3:9] + 1j * x[9:15]).reshape(2, 3)
    n = np.linalg.norm(F, 2)
    D[3:5, 3:6] = F / n * np.tanh(n) if n > 0 else 0
    return eps * D


@pytest.mark.parametrize(("eps", "slack"), [(0.2, 2.0), (0.6, None)])
def test_mixed_structure_radius_holds_every_perturbation_tried(eps, slack):
    rng = np.random.default_rng(7)
    blk = [[-2, 0], [1, 0], [2, 3]]
    nz, nw = 6, 5
    N = _random_lft(rng, nz, nw, 2, 2, 3)
    r = DeviationBound(N, blk).radius(eps)
    assert np.all(np.isfinite(r))
    for k in range(N.shape[0]):
        worst = np.zeros((2, 2))
        for _ in range(200):
            worst = np.maximum(worst, np.abs(_deviation(N[k], nz, nw, _admissible(rng, eps))))
        for i in range(2):
            for j in range(2):
                res = optimize.minimize(lambda x, k=k, i=i, j=j: -abs(_deviation(N[k], nz, nw, _param(x, eps))[i, j]),
                                        rng.standard_normal(15), method="Nelder-Mead",
                                        options={"maxiter": 1500, "xatol": 1e-8, "fatol": 1e-10})
                worst[i, j] = max(worst[i, j], -res.fun)
        assert np.all(worst <= r[k]), (k, worst, r[k])
        # not vacuous: within a factor of what local search finds at the smaller set (real blocks
        # are bounded as complex ones and D is Osborne's; at eps = 0.6 the search finds 0.2-0.5 of it)
        if slack is not None:
            assert np.all(worst >= r[k] / slack), (k, worst / r[k])


def test_radius_is_inf_where_the_set_destabilises():
    # N11 = 2 on one complex scalar: det(1 - 2 delta) = 0 at delta = 0.5, inside the set at eps 0.6
    N = np.array([[[2.0, 1.0], [1.0, 0.5]]], dtype=complex)
    bound = DeviationBound(N, [[1, 0]])
    assert np.isinf(bound.radius(0.6)[0, 0, 0])
    # below 0.5 the loop is stable over the set and the exact worst case 0.4 / (1 - 0.8) is bounded
    assert bound.radius(0.4)[0, 0, 0] == pytest.approx(0.4 / (1 - 0.8), rel=1e-5)


def test_radius_grows_with_epsilon_and_vanishes_at_zero():
    rng = np.random.default_rng(3)
    N = _random_lft(rng, 6, 5, 1, 2, 8)
    bound = DeviationBound(N, [[-2, 0], [1, 0], [2, 3]])
    assert np.all(bound.radius(0.0) == 0)
    r = [bound.radius(e) for e in (0.05, 0.1, 0.2)]
    assert np.all(r[0] < r[1]) and np.all(r[1] < r[2])


def test_bad_input_names_the_argument():
    N = np.zeros((2, 3, 3), dtype=complex)
    with pytest.raises(DimensionError, match="N must be a stack"):
        DeviationBound(N[0], [[1, 0], [1, 0]])
    with pytest.raises(DimensionError, match="blk"):
        DeviationBound(N, [[1, 0], [1, 0], [1, 0]])
    bad = N.copy()
    bad[0, 0, 0] = np.nan
    with pytest.raises(ArgumentError, match="N must be finite"):
        DeviationBound(bad, [[1, 0], [1, 0]])
    with pytest.raises(ArgumentError, match="epsilon"):
        DeviationBound(N, [[1, 0], [1, 0]]).radius(-0.1)
