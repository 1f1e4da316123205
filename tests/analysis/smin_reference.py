"""Independent reference for the mixed-mu lower bound of scalar structures (tests and benchmarks only).

mu(M) >= beta exactly when some admissible Q (real scalars q_i in [-1, 1], complex scalars on the
unit circle, each repeated as in ``blk``) makes beta a real eigenvalue of Q M, i.e.
sigma_min(beta I - Q M) = 0; then Delta = Q / beta has sigma_max(Delta) = 1 / beta and
det(I - M Delta) = 0. This module maximises beta along that set by continuation: for a fixed beta,
L-BFGS-B minimises sigma_min(beta I - Q M)^2 over (q, theta) with its singular-vector gradient; beta
is raised while the minimum stays at zero (relative to ||M||). No eigenvalue tracking, no power
iteration, no code of the package: only numpy and scipy, so it can check the package's lower bounds.
"""

import numpy as np
from scipy.optimize import minimize

ZERO = 1e-7  # sigma_min(beta I - Q M) <= ZERO * ||M||_2 counts as singular


def channels(blk):
    """Parameter index of every channel (real blocks first in the parameter vector), nq, nt."""
    rows = [(int(r), int(c)) for r, c in blk]
    if any(c != 0 for _, c in rows):
        raise ValueError("smin_reference: scalar blocks only ([-k, 0] or [k, 0] rows)")
    real = [k for k, (r, _) in enumerate(rows) if r < 0]
    cplx = [k for k, (r, _) in enumerate(rows) if r > 0]
    param = {k: i for i, k in enumerate(real + cplx)}
    chan = np.concatenate([np.full(abs(r), param[k]) for k, (r, _) in enumerate(rows)])
    return chan, len(real), len(cplx)


def q_diagonal(v, chan, nq):
    """Diagonal of Q for the parameters v = [q | theta]."""
    return np.concatenate([v[:nq].astype(complex), np.exp(1j * v[nq:])])[chan]


def _sigma2(v, M, beta, chan, nq):
    """sigma_min(beta I - Q M)^2 and its gradient in v."""
    d = q_diagonal(v, chan, nq)
    A = beta * np.eye(M.shape[0]) - d[:, None] * M
    if not np.all(np.isfinite(A)):
        return np.inf, np.zeros(v.size)
    U, s, Vh = np.linalg.svd(A)
    u, w = U[:, -1], Vh[-1].conj()
    # d sigma = Re(u^H dA w) with dA = -diag(dd) M.
    p = -(u.conj() * (M @ w))
    g = np.zeros(v.size)
    real = chan < nq
    np.add.at(g, chan[real], p[real].real)
    np.add.at(g, chan[~real], np.real(1j * p[~real] * d[~real]))
    return s[-1] ** 2, 2.0 * s[-1] * g


def _feasible(M, beta, v0, chan, nq, nt):
    if not np.all(np.isfinite(v0)):
        return np.inf, v0
    res = minimize(
        _sigma2,
        v0,
        args=(M, beta, chan, nq),
        jac=True,
        method="L-BFGS-B",
        bounds=[(-1.0, 1.0)] * nq + [(None, None)] * nt,
        options=dict(maxiter=200, ftol=1e-30, gtol=1e-14),
    )
    if not (np.isfinite(res.fun) and np.all(np.isfinite(res.x))):
        return np.inf, v0
    return np.sqrt(max(res.fun, 0.0)), res.x


def continuation(M, blk, beta0, v0, grow=2e-3, min_step=1e-5):
    """Largest beta reached from (beta0, v0) with sigma_min(beta I - Q M) <= ZERO ||M||.

    v0 need not be feasible at beta0: it is first moved to the set at beta0. Returns (beta, v), or
    None when beta0 is not reached from v0.
    """
    if not beta0 > 0:
        raise ValueError(f"continuation: beta0 must be positive, got {beta0}")
    chan, nq, nt = channels(blk)
    tol = ZERO * np.linalg.norm(M, 2)
    s, v = _feasible(M, beta0, np.asarray(v0, dtype=float), chan, nq, nt)
    if s > tol:
        return None
    beta, step = beta0, grow
    cap = np.linalg.norm(M, 2)  # rho(Q M) <= ||Q|| ||M|| = ||M||
    while step > min_step and beta * (1.0 + min_step) < cap:
        step = min(step, cap / beta - 1.0)
        s, x = _feasible(M, beta * (1.0 + step), v, chan, nq, nt)
        if s <= tol:
            beta, v, step = beta * (1.0 + step), x, 2.0 * step
        else:
            step /= 2.0
    return beta, v


def smin_lower(M, blk, beta0, n_starts=10, seed=0, starts=()):
    """Best beta over continuations from ``starts`` (parameter vectors) and random parameters.

    Every start is first made singular at beta0 (a value below the expected maximum). Returns
    (beta, v, reached): the best (beta, v) and the list of the maxima reached, one per start that
    reached beta0.
    """
    chan, nq, nt = channels(blk)
    rng = np.random.default_rng(seed)
    starts = list(starts) + [
        np.concatenate([rng.uniform(-1.0, 1.0, nq), rng.uniform(0.0, 2.0 * np.pi, nt)])
        for _ in range(n_starts)
    ]
    best, reached = (0.0, None), []
    for v0 in starts:
        got = continuation(M, blk, beta0, v0)
        if got is None:
            continue
        reached.append(got[0])
        if got[0] > best[0]:
            best = got
    return best[0], best[1], reached


def delta_of(v, blk, beta):
    """The perturbation Delta = Q(v) / beta (diagonal, square scalar structure)."""
    chan, nq, _ = channels(blk)
    return np.diag(q_diagonal(np.asarray(v, dtype=float), chan, nq)) / beta
