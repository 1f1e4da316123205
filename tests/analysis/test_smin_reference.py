"""The sigma_min continuation of smin_reference (the independent check of the lower bounds in
docs/performance.md) against a brute force over three real scalars, and its perturbations checked
with numpy alone."""

import numpy as np
from smin_reference import delta_of, smin_lower
from test_mu import cmat, real_pair_mu

from flexreshape.analysis import mu_bounds

REAL3 = [[-1, 0]] * 3


def real_dominant_family(seed=5, n_freq=6):
    """3 x 3 matrices with a small imaginary part: real eigenvalues of Q M exist, so mu > 0."""
    rng = np.random.default_rng(seed)
    A, B, T = rng.standard_normal((3, 3)), rng.standard_normal((3, 3)), cmat(rng, 3)
    return np.stack([A + 0.2j * B + t * T for t in np.linspace(0.0, 0.3, n_freq)])


def grid_mu(M):
    """Box brute force: d1 on a grid, the remaining real pair in closed form (an attained value)."""
    best = np.inf
    for d1 in np.linspace(-3, 3, 1201):
        a = 1 - M[0, 0] * d1
        if abs(a) < 1e-12:
            continue
        mu_rest = real_pair_mu(M[1:, 1:] + np.outer(M[1:, 0], M[0, 1:]) * d1 / a)
        if mu_rest > 0:
            best = min(best, max(abs(d1), 1 / mu_rest))
    return 1 / best


def test_sigma_min_continuation_reaches_the_brute_force_over_three_real_scalars():
    M = real_dominant_family()
    r = mu_bounds(M, REAL3)
    for k in (0, 3, 5):
        g = grid_mu(M[k])
        assert g > 0
        beta, _, reached = smin_lower(M[k], REAL3, 0.5 * g, n_starts=6, seed=k)
        assert reached
        # the grid value is attained, so the maximum is at least as large; mu bounds it above
        assert g * (1 - 1e-6) <= beta <= r.upper[k] * (1 + 1e-6)


def test_sigma_min_perturbation_is_admissible_and_singular():
    rng = np.random.default_rng(7)
    M = rng.standard_normal((4, 4)) + 0.3j * rng.standard_normal((4, 4))
    blk = [[-2, 0], [-1, 0], [1, 0]]  # a repeated real scalar, a real scalar, a complex scalar
    beta0 = 0.5 * mu_bounds(M, blk).upper
    beta, v, reached = smin_lower(M, blk, beta0, n_starts=6, seed=1)
    assert reached and beta > beta0
    Delta = delta_of(v, blk, beta)
    d = np.diag(Delta)
    assert np.count_nonzero(Delta - np.diag(d)) == 0
    assert d[0] == d[1] and d[0].imag == 0 and d[2].imag == 0
    assert max(abs(d[0]), abs(d[2])) <= (1 + 1e-12) / beta
    assert np.isclose(abs(d[3]), 1 / beta, rtol=1e-12)
    assert np.isclose(np.linalg.svd(Delta, compute_uv=False)[0], 1 / beta, rtol=1e-12)
    smin = np.linalg.svd(np.eye(4) - M @ Delta, compute_uv=False)[-1]
    assert smin <= 1e-6 * np.linalg.norm(M, 2) / beta
    scale = 1.0 + np.linalg.norm(M, 2) / beta
    assert abs(np.linalg.det(np.eye(4) - M @ Delta)) <= 1e-6 * scale**4
    # beta is (to the continuation's tolerance) an eigenvalue of Q M with Q = beta Delta
    lam = np.linalg.eigvals(np.diag(d * beta) @ M)
    assert np.min(np.abs(lam - beta)) <= 1e-5 * beta


def test_stack_lower_bounds_come_close_to_the_sigma_min_continuation_along_a_resonance():
    from test_mu_stack_batched import MIXED, resonant_stack

    M = resonant_stack(24, 5, seed=1)
    r = mu_bounds(M, MIXED)
    for k in (0, 9, 12, 15, 21):
        beta, _, _ = smin_lower(M[k], MIXED, 0.9 * r.lower[k], n_starts=6, seed=k)
        assert r.lower[k] >= 0.99 * beta
