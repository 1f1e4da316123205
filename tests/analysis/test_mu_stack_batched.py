"""The batched stack path of mu_bounds against independent references: the D-G LMI, closed forms,
brute force over the real parameters, random structured perturbations, finite differences and full
eigendecompositions."""

import numpy as np
import pytest
import scipy.linalg as sla
from test_mu import assert_certified, cmat, real_pair_mu

from flexreshape.analysis import mu_bounds
from flexreshape.analysis.mu_stack import StackUpperSolver
from flexreshape.analysis.mu_stack_lower import ScalarStructure, _track
from flexreshape.analysis.mu_structure import parse_blk
from flexreshape.analysis.mu_upper import UpperBoundSolver
from flexreshape.errors import DimensionError

MIXED = [[-2, 0], [-1, 0], [1, 0], [1, 0]]  # 5x5: repeated real, real, two complex scalars


def resonant_stack(n_freq, n, seed, zeta=0.02):
    """M(j w) = R / (1 - w^2 + 2 j zeta w) + D over w in [0.7, 1.3]: a resonance crossing the grid."""
    rng = np.random.default_rng(seed)
    w = np.linspace(0.7, 1.3, n_freq)
    g = 1.0 / (1.0 - w**2 + 2j * zeta * w)
    R = 0.05 * np.outer(cmat(rng, n, 1), cmat(rng, 1, n))
    return g[:, None, None] * R + 0.4 * cmat(rng, n)


def point(r, k):
    return type(r)(**{f: getattr(r, f)[k] for f in r.__dataclass_fields__})


def test_batched_upper_bounds_reach_the_lmi_optimum_along_a_resonance():
    from lmi_reference import lmi_mu_upper

    M = resonant_stack(24, 5, seed=1)
    r = mu_bounds(M, MIXED)
    for k in (0, 9, 11, 12, 17, 23):  # both flanks, the resonance, the ends
        ref = lmi_mu_upper(M[k], MIXED, rel_tol=1e-5)
        assert ref * (1 - 1e-4) <= r.upper[k] <= ref * 1.005
        assert_certified(M[k], MIXED, point(r, k))


def test_stack_bounds_contain_the_exact_mu_of_two_real_scalars():
    rng = np.random.default_rng(3)
    base, tilt = cmat(rng, 2), cmat(rng, 2)
    M = np.stack([base + t * tilt for t in np.linspace(0.0, 0.5, 30)])
    blk = [[-1, 0], [-1, 0]]
    r = mu_bounds(M, blk)
    for k in range(M.shape[0]):
        mu = real_pair_mu(M[k])
        assert r.lower[k] <= mu * (1 + 1e-9) and r.upper[k] >= mu * (1 - 1e-9)
        if mu > 0:
            assert r.lower[k] == pytest.approx(mu, rel=1e-6)
        assert_certified(M[k], blk, point(r, k))


def test_stack_bounds_contain_a_box_brute_force_over_three_real_scalars():
    # A small imaginary part: Q M has real eigenvalues and mu > 0 (for a generic complex M, mu over
    # three real scalars is often 0, and the check below would hold trivially).
    rng = np.random.default_rng(5)
    A, B, tilt = rng.standard_normal((3, 3)), rng.standard_normal((3, 3)), cmat(rng, 3)
    M = np.stack([A + 0.2j * B + t * tilt for t in np.linspace(0.0, 0.3, 6)])
    blk = [[-1, 0], [-1, 0], [-1, 0]]
    r = mu_bounds(M, blk)
    for k in range(M.shape[0]):
        best = np.inf
        for d1 in np.linspace(-3, 3, 1201):
            a = 1 - M[k, 0, 0] * d1
            if abs(a) < 1e-12:
                continue
            mu_rest = real_pair_mu(M[k, 1:, 1:] + np.outer(M[k, 1:, 0], M[k, 0, 1:]) * d1 / a)
            if mu_rest > 0:
                best = min(best, max(abs(d1), 1 / mu_rest))
        mu_grid = 1 / best  # attained by an explicit perturbation: mu >= mu_grid
        assert mu_grid > 0
        assert r.upper[k] >= mu_grid * (1 - 1e-9)
        assert r.lower[k] >= 0.98 * mu_grid


def test_random_structured_perturbations_never_exceed_the_stack_upper_bounds():
    rng = np.random.default_rng(6)
    M = resonant_stack(12, 5, seed=2)
    r = mu_bounds(M, MIXED)
    for k in range(M.shape[0]):
        worst = 0.0
        for _ in range(400):
            q1, q2 = rng.uniform(-1, 1, 2)
            c1, c2 = np.exp(2j * np.pi * rng.uniform(size=2))
            Delta = np.diag([q1, q1, q2, c1, c2])
            lam = np.linalg.eigvals(M[k] @ Delta)
            real = lam[np.abs(lam.imag) < 1e-9 * np.abs(lam)]
            worst = max([worst, *np.abs(real)])
        assert worst <= r.upper[k] * (1 + 1e-9)


def test_stack_lower_bound_perturbations_are_structured_and_singular():
    M = resonant_stack(16, 5, seed=3)
    r = mu_bounds(M, MIXED)
    assert np.all(r.lower > 0)
    for k in range(M.shape[0]):
        D = r.delta[k]
        # Structure of MIXED: q1 I2 (real), q2 (real), two complex scalars; nothing off the diagonal.
        assert np.allclose(D, np.diag(np.diag(D)), atol=0)
        d = np.diag(D)
        assert d[0] == d[1] and abs(d[:3].imag).max() == 0
        assert abs(d).max() == pytest.approx(1 / r.lower[k], rel=1e-9)
        assert np.all(abs(d[3:]) == pytest.approx(1 / r.lower[k], rel=1e-9))
        assert abs(np.linalg.det(np.eye(5) - M[k] @ D)) < 1e-7


def test_stack_path_matches_the_single_matrix_path_along_a_resonance():
    M = resonant_stack(24, 5, seed=4)
    r = mu_bounds(M, MIXED)
    for k in range(0, 24, 4):
        one = mu_bounds(M[k], MIXED)
        assert r.upper[k] == pytest.approx(one.upper, rel=5e-3)
        assert r.lower[k] >= 0.97 * one.lower


def test_stack_with_full_blocks_is_certified():
    blk = [[-2, 0], [1, 0], [2, 2]]
    M = resonant_stack(10, 5, seed=5)
    r = mu_bounds(M, blk)
    for k in range(M.shape[0]):
        assert_certified(M[k], blk, point(r, k))


def test_batched_gradient_matches_finite_differences():
    rng = np.random.default_rng(7)
    st = parse_blk(MIXED, (5, 5))
    S = UpperBoundSolver(st)
    B = StackUpperSolver(S)
    M = st.pad(resonant_stack(3, 5, seed=6))
    X = 0.3 * rng.standard_normal((3, S.n_params))
    scale = B.lam_max(M, X)
    f, g = B.objective(M, X, 1e-2, scale)
    h = 1e-6
    for i in range(S.n_params):
        e = np.zeros(S.n_params)
        e[i] = h
        fp, _ = B.objective(M, X + e, 1e-2, scale)
        fm, _ = B.objective(M, X - e, 1e-2, scale)
        np.testing.assert_allclose(g[:, i], (fp - fm) / (2 * h), rtol=1e-4, atol=1e-7)


def test_batched_lambda_max_is_the_largest_eigenvalue_of_the_scaled_inequality():
    # lambda_max(Mh^H Mh + j(Gh Mh - Mh^H Gh)) equals the largest generalised eigenvalue of
    # (M^H D M + j(G M - M^H G), D) for D = E^H E, G = E^H Gh E.
    rng = np.random.default_rng(8)
    st = parse_blk(MIXED, (5, 5))
    S = UpperBoundSolver(st)
    B = StackUpperSolver(S)
    M = st.pad(resonant_stack(4, 5, seed=7))
    X = 0.3 * rng.standard_normal((4, S.n_params))
    lam = B.lam_max(M, X)
    for k in range(4):
        D, G = S.scalings(X[k])
        A = M[k].conj().T @ D @ M[k] + 1j * (G @ M[k] - M[k].conj().T @ G)
        ref = sla.eigh(0.5 * (A + A.conj().T), D, eigvals_only=True)[-1]
        assert lam[k] == pytest.approx(ref, rel=1e-10)


def test_tracked_eigenvalues_are_eigenpairs_of_each_matrix():
    rng = np.random.default_rng(9)
    A = cmat(rng, 6)[None] + 0.1 * np.stack([cmat(rng, 6) for _ in range(5)])
    lam_all = np.linalg.eigvals(A)
    target = lam_all[:, 2] * (1 + 1e-3)
    x0 = np.stack([cmat(rng, 6, 1)[:, 0] for _ in range(5)])
    lam, x, y, ok = _track(A, target, x0, x0.copy())
    assert ok.all()
    for k in range(5):
        assert np.min(np.abs(lam_all[k] - lam[k])) < 1e-10 * abs(lam[k])
        assert np.linalg.norm(A[k] @ x[k] - lam[k] * x[k]) < 1e-9
        assert np.linalg.norm(y[k].conj() @ A[k] - lam[k] * y[k].conj()) < 1e-9


def test_scalar_structure_refuses_full_blocks():
    with pytest.raises(DimensionError, match="full blocks"):
        ScalarStructure(parse_blk([[2, 2], [1, 0]], (3, 3)))
