"""The D-G solver's BFGS (in-place BLAS update) against closed forms and the LMI optimum."""

import numpy as np
import pytest
from lmi_reference import lmi_mu_upper

from flexreshape.analysis import mu_bounds
from flexreshape.analysis.mu_upper import _bfgs


def _quadratic(rng, n):
    Q = rng.standard_normal((n, n))
    A = Q @ Q.T + 0.1 * np.eye(n)
    b = rng.standard_normal(n)
    return A, b, lambda x: (0.5 * x @ A @ x - b @ x, A @ x - b)


def test_bfgs_minimises_a_convex_quadratic_to_its_closed_form_minimiser():
    rng = np.random.default_rng(0)
    A, b, fg = _quadratic(rng, 40)
    x, H = _bfgs(fg, np.zeros(40), 400)
    assert np.allclose(x, np.linalg.solve(A, b), rtol=1e-6, atol=1e-6)
    # The returned inverse-Hessian approximation is a full symmetric positive definite matrix (the
    # BLAS update keeps only one triangle; callers pass it back as a warm start).
    assert np.allclose(H, H.T, rtol=0, atol=1e-12 * np.abs(H).max())
    assert np.linalg.eigvalsh(H)[0] > 0


def test_bfgs_inverse_hessian_satisfies_the_last_secant_condition():
    # After one step from a given H the update must map y = g1 - g0 to s = x1 - x0 exactly and
    # equal the textbook product form (I - rho s y^T) H (I - rho y s^T) + rho s s^T.
    rng = np.random.default_rng(1)
    n = 12
    A, b, fg = _quadratic(rng, n)
    x0 = rng.standard_normal(n)
    H0 = np.eye(n) * 0.5 + 0.01 * np.ones((n, n))
    x1, H1 = _bfgs(fg, x0, 1, H0.copy())
    s, y = x1 - x0, fg(x1)[1] - fg(x0)[1]
    rho = 1.0 / (s @ y)
    V = np.eye(n) - rho * np.outer(y, s)
    assert np.allclose(H1, V.T @ H0 @ V + rho * np.outer(s, s), rtol=1e-10, atol=1e-12)
    assert np.allclose(H1 @ y, s, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("seed", [0, 1])
def test_bound_with_a_fivefold_repeated_real_scalar_reaches_the_lmi_optimum(seed):
    # The pipeline's hard case: repeated real scalars (full Hermitian D and G blocks, 50 of the 67
    # parameters here), the structure where the dense BFGS update dominated the solver's time.
    rng = np.random.default_rng(10 + seed)
    blk = np.array([[-5, 0], [-2, 0], [1, 0], [1, 1]])
    n = 9
    M = rng.standard_normal((n, n)) + 1j * rng.standard_normal((n, n))
    ref = lmi_mu_upper(M, blk, rel_tol=1e-5)
    r = mu_bounds(M, blk, seed=seed)
    assert r.upper <= ref * (1 + 5e-3)
    assert r.upper >= ref * (1 - 1e-4)
    assert r.lower <= r.upper
